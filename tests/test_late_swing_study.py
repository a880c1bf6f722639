"""`vsloco study late-swing` with a stand-in runner that writes a small walk log per run."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import LOG_NAME, RunLog
from vsloco.studies.experiments import late_swing_study

DT = 0.005


def landing_log(descent: float, force: float) -> RunLog:
    """LF swings for 0.2 s, descends at `descent` m/s for its last 0.1 s and lands with `force`;
    then RF makes a step-up first contact of 2000 N, which is not a landing."""
    n, td = 120, 50
    log = RunLog({"t": (), "swing_leg": (), "feet_pos": (12,), "feet_des": (12,), "fz_true_mean": (4,)}, n)
    for i in range(n):
        feet = np.zeros(12)
        feet[2] = descent * DT * max(td - i, 0) if i >= td - 20 else descent * DT * 20
        fz = np.full(4, 280.0)
        fz[0] = force if i == td else (0.0 if i < td else 280.0)
        fz[1] = 2000.0 if i == 100 else 280.0
        log.append(t=i * DT, swing_leg=0.0 if 10 <= i < td else (1.0 if 80 <= i < 100 else -1.0),
                   feet_pos=feet, feet_des=feet, fz_true_mean=fz)
    log.meta["touchdowns"] = [{"t": td * DT, "leg": 0, "kind": "early"},
                              {"t": 100 * DT, "leg": 1, "kind": "step-up"}]
    return log


def test_landing_medians_leave_out_step_up_contacts():
    medians = late_swing_study.landing_medians(landing_log(0.25, 640.0))
    assert medians == {"median_landing_force_N": 640.0, "median_landing_descent_m_s": pytest.approx(0.25)}


def test_late_swing_study_sweeps_the_late_swing_stiffness(tmp_path, monkeypatch):
    from vsloco.sim import runner
    from vsloco.studies.config_io import load_config

    def fake_run(cfg, out_dir, progress=True):  # runs in a sweep worker process
        kz = cfg.controller.cartesian_stiffness.kz_late_swing
        # a stand-in whose landings get faster and harder as the late swing gets softer
        descent = 0.1 if cfg.mode == "high" else 0.1 + 3e4 / kz * 0.03
        landing_log(descent, 300.0 + 1000.0 * descent).save(out_dir / LOG_NAME)
        return {"success": True, "fell": False, "peak_touchdown_force_N": 2000.0,
                "joint_tracking_rms_rad": 0.01}

    monkeypatch.setattr(runner, "run", fake_run)
    base = RunConfig(terrain="flat")
    out = late_swing_study.run_late_swing(base, tmp_path, log=lambda s: None, progress=False)
    rows = out["rows"]
    assert list(rows) == ["variable_kz1e4", "variable_kz2e4", "variable_kz3e4", "high"]
    seen = [load_config(tmp_path / label / "config.toml") for label in rows]
    assert [(c.mode, c.controller.cartesian_stiffness.kz_late_swing, c.terrain) for c in seen] == [
        ("variable", 1e4, "flat"), ("variable", 2e4, "flat"), ("variable", 3e4, "flat"),
        ("high", base.controller.cartesian_stiffness.kz_late_swing, "flat")]
    assert rows["variable_kz1e4"]["median_landing_descent_m_s"] == pytest.approx(0.19)
    assert rows["variable_kz1e4"]["median_landing_force_N"] == pytest.approx(490.0)
    assert rows["high"]["kz_late_swing"] is None
    assert [p.name for p in out["files"]] == ["late_swing.md", "late_swing.json", "swing_landing_comparison.png",
                                              "results.csv"]
    md = (tmp_path / "late_swing.md").read_text()
    assert "| variable_kz1e4 | 10000 | yes | no | 2000 |" in md and "terrain flat" in md
    assert json.loads((tmp_path / "late_swing.json").read_text())["runs"]["high"]["median_landing_force_N"] == 400.0


def test_late_swing_study_refuses_to_have_its_swept_key_set(capsys):
    from vsloco.studies import cli
    assert cli.main(["study", "late-swing", "--set", "controller.cartesian_stiffness.kz_late_swing=5000"]) == 2
    assert "the study sets it" in capsys.readouterr().err


def test_late_swing_study_keeps_the_absolute_target(capsys):
    """It sweeps kz_late_swing in N/m, which only the absolute target reads."""
    from vsloco.studies import cli
    assert cli.main(["study", "late-swing", "--set", "controller.cartesian_stiffness.target=relative"]) == 2
    assert "controller.cartesian_stiffness.target" in capsys.readouterr().err
    base = RunConfig(terrain="flat")
    from vsloco.controller.params import CartesianStiffnessParams, ControllerParams
    base = dataclasses.replace(base, controller=ControllerParams(
        cartesian_stiffness=CartesianStiffnessParams(target="relative")))
    configs = late_swing_study.study_configs(base)
    assert {c.controller.cartesian_stiffness.target for k, c in configs.items() if k != "high"} == {"absolute"}
