"""`vsloco study allocation`: the drift measure, and the study with a stand-in runner that writes
real logs."""
from __future__ import annotations

import json

import numpy as np
import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import RunLog
from vsloco.studies.experiments import allocation_study as study
from vsloco.studies.config_io import load_config


def _kp(t, drift_per_s):
    base = np.tile([2000.0, 2000.0, 1000.0], 4)
    return base[None, :] * (1.0 + drift_per_s * t[:, None])


def test_allocation_drift_measures_the_change_between_the_windows():
    t = np.arange(0.0, 70.0, 0.005)
    still = study.allocation_drift(t, _kp(t, 0.0))
    assert still["max_abs_change"] == 0.0 and still["ankle_over_hip_late"] == [0.5] * 4
    d = study.allocation_drift(t, _kp(t, -0.01))
    early_mean, late_mean = 1.0 - 0.01 * 15.0, 1.0 - 0.01 * (70.0 - 10.0 - 0.0025)
    assert d["early_Nm_rad"][0][0] == pytest.approx(2000.0 * early_mean, rel=1e-4)
    assert d["late_Nm_rad"][3][2] == pytest.approx(1000.0 * late_mean, rel=1e-4)
    assert d["max_abs_change"] == pytest.approx(1.0 - late_mean / early_mean, rel=1e-3)
    assert study.allocation_drift(t[:4000], _kp(t[:4000], 0.0))["max_abs_change"] is None  # 20 s: too short


def fake_run(cfg, out_dir, progress=True):
    """A log whose stiffness drifts under the paper's target and stays under the shape's."""
    from vsloco.sim.runlog import LOG_NAME
    t = np.arange(0.0, 50.0, 0.05)
    drift = -0.01 if cfg.stiffness_qp.null_space_target == "paper" else 0.0
    log = RunLog({"t": (), "kp_pitch": (12,), "swing_leg": ()}, len(t))
    for k, tk in enumerate(t):
        log.append(t=tk, kp_pitch=_kp(np.array([tk]), drift)[0], swing_leg=float(k // 200 % 5 - 1))
    log.save(out_dir / LOG_NAME)
    return {"success": True, "fell": False, "peak_landing_force_N": 900.0, "joint_tracking_rms_rad": 0.01,
            "solver_failures": 0}


def test_allocation_study_runs_both_targets_and_reports_the_drift(tmp_path, monkeypatch):
    from vsloco.controller.params import CartesianStiffnessParams, ControllerParams
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    base = RunConfig(duration=50.0, controller=ControllerParams(
        cartesian_stiffness=CartesianStiffnessParams(target="relative")))
    out = study.run_allocation(base, tmp_path, log=lambda s: None, progress=False)
    rows = out["rows"]
    assert list(rows) == ["paper", "high_gain_shape"]
    for label in rows:
        cfg = load_config(tmp_path / label / "config.toml")
        assert (cfg.mode, cfg.terrain, cfg.stiffness_qp.null_space_target) == ("variable", "steps", label)
        assert cfg.controller.cartesian_stiffness.target == "relative"
    assert rows["high_gain_shape"]["drift"]["max_abs_change"] == 0.0
    assert rows["paper"]["drift"]["max_abs_change"] > 0.2
    md = (tmp_path / "allocation.md").read_text()
    assert "Stance target: relative" in md and "| high_gain_shape | LF | 2000 -> 2000 (+0%)" in md
    assert json.loads((tmp_path / "allocation.json").read_text())["runs"]["paper"]["success"] is True
    assert (tmp_path / "allocation.png").stat().st_size > 1000
