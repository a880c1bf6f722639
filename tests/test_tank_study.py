"""`vsloco study tank` with a stand-in runner (in the sweep's worker processes) that writes a
small variable-mode log: a stiffness ramp at a held joint error, limited by the tank when the
configuration has the tank rows, not limited without them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from vsloco.formulations.stiffness_qp import tank_update
from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import LOG_NAME, RunLog
from vsloco.studies.experiments import tank_study
from vsloco.studies.config_io import load_config

DT, E_MAX, N = 0.005, 5.0, 400
KD = np.tile([40.0, 40.0, 20.0], 4)


def ramp_log(tank_rows: bool) -> RunLog:
    """Every pitch joint of leg LF holds a 0.1 rad error while the QP asks for the stiffness rate
    that draws 1 J per tick from the leg, from tick 100 to 300; the tank rows cap the rate at
    what the tank holds. The other legs stay still."""
    chans = {"t": (), "q": (20,), "q_des": (20,), "qd": (20,), "qd_des": (20,), "kd": (20,),
             "kp_dot": (12,), "e_tank": (4,), "storage_v": (4,), "tau_limit_slack": (12,)}
    log = RunLog(chans, N)
    pitch = np.array([leg * 5 + j for leg in range(4) for j in (1, 2, 3)])
    q_err = np.zeros(12)
    q_err[:3] = 0.1
    e = np.full(4, E_MAX)
    for k in range(N):
        kp_dot = np.zeros(12)
        if 100 <= k < 300:
            want = 1.0 / (0.5 * DT * np.sum(q_err[:3] ** 2))
            if tank_rows:  # Eq. 18e: 1/2 dt kp_dot sum(q_err^2) <= E
                want = min(want, e[0] / (0.5 * DT * np.sum(q_err[:3] ** 2)))
            kp_dot[:3] = want
        e = tank_update(e, q_err, np.zeros(12), kp_dot, KD, DT, E_MAX, 0.0 if tank_rows else -np.inf)
        q_des = np.zeros(20)
        q_des[pitch] = q_err
        log.append(t=k * DT, q=np.zeros(20), q_des=q_des, qd=np.zeros(20), qd_des=np.zeros(20),
                   kd=np.full(20, 40.0), kp_dot=kp_dot, e_tank=e, storage_v=np.zeros(4),
                   tau_limit_slack=np.zeros(12))
    return log


def fake_run(cfg, out_dir, progress=True):
    rows = cfg.stiffness_qp.tank_rows
    ramp_log(rows).save(out_dir / LOG_NAME)
    return {"fell": not rows, "duration_s": 1.5 if not rows else 2.0, "solver_failures": 0, "distance_m": 0.1,
            "min_tank_energy_J": 0.0}


def test_leg_metrics_show_the_injection_without_the_rows_and_the_bound_with_them():
    held = tank_study.leg_metrics(ramp_log(True), E_MAX, DT)
    free = tank_study.leg_metrics(ramp_log(False), E_MAX, DT)
    # without the rows: 200 ticks x 1 J injected into LF, the tank 195 J short
    assert free["LF"]["stiffness_injected_J"] == pytest.approx(200.0)
    assert free["LF"]["worst_window_injected_J"] == pytest.approx(200.0)
    assert free["LF"]["eq16_margin_J"] == free["LF"]["eq16_margin_worst_window_J"] == pytest.approx(-200.0)
    assert free["LF"]["min_tank_J"] == pytest.approx(E_MAX - 200.0)
    assert free["LF"]["eq16_with_tank_margin_J"] == pytest.approx(E_MAX - 200.0)
    assert free["LF"]["eq16_with_tank_failed_ticks"] == N - 105  # from the sixth joule on
    # with them: the tank's 5 J are spent, no more, and Eq. 16 with the tank holds at every tick
    assert held["LF"]["worst_window_injected_J"] == pytest.approx(E_MAX)
    assert held["LF"]["eq16_margin_J"] == held["LF"]["eq16_margin_worst_window_J"] == pytest.approx(-E_MAX)
    assert held["LF"]["eq16_with_tank_margin_J"] >= -1e-9 and held["LF"]["eq16_with_tank_failed_ticks"] == 0
    assert held["LF"]["min_tank_J"] == pytest.approx(0.0, abs=1e-12)
    for leg in ("RF", "LB", "RB"):
        assert held[leg]["stiffness_injected_J"] == free[leg]["stiffness_injected_J"] == 0.0
        assert held[leg]["min_tank_J"] == E_MAX


def test_tank_study_runs_both_variants_at_every_push_phase(tmp_path, monkeypatch):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    lines = []
    out = tank_study.run_tank_study(RunConfig(duration=6.0), tmp_path, log=lines.append, progress=False)
    rows, phases = out["rows"], tank_study.PUSH_PHASES_S
    assert list(rows) == [f"{v}-p{p:.2f}" for p in phases for v in ("tank", "no_tank")]
    assert "tank-p2.25" in rows and "no_tank-p3.75" in rows
    for phase in phases:
        for variant, rows_on in (("tank", True), ("no_tank", False)):
            label = f"{variant}-p{phase:.2f}"
            cfg = load_config(tmp_path / label / "config.toml")
            assert (cfg.scenario, cfg.mode, cfg.terrain, cfg.duration) == ("walk", "variable", "flat", 6.0)
            assert cfg.stiffness_qp.tank_rows is rows_on
            # every 2 s from the phase, each ending (after 0.3 s) a second before the run does
            times = [phase, phase + 2.0] if phase + 2.3 <= 5.0 else [phase]
            assert [p.t_s for p in cfg.sim.pushes] == times
            assert [p.force_N[1] for p in cfg.sim.pushes] == [tank_study.PUSH_FORCE_N, -tank_study.PUSH_FORCE_N][:len(times)]
            assert cfg.controller.cartesian_stiffness.switch_period_s == tank_study.SWITCH_PERIOD_S
            assert (rows[label]["variant"], rows[label]["phase_s"]) == (variant, phase)
            assert rows[label]["push_times_s"] == times
        assert rows[f"tank-p{phase:.2f}"]["upright"] is True and rows[f"no_tank-p{phase:.2f}"]["upright"] is False
    one = rows["no_tank-p2.50"]
    assert one["fell_at_s"] == 1.5 and rows["tank-p2.50"]["fell_at_s"] is None
    assert one["worst_window_injected_J"] == pytest.approx(200.0)
    summary = out["summary"]
    n = len(phases)
    assert summary["tank"]["runs"] == summary["no_tank"]["runs"] == n
    assert summary["tank"]["errors"] == summary["no_tank"]["errors"] == 0
    assert (summary["tank"]["upright"], summary["no_tank"]["upright"]) == (n, 0)
    assert (summary["tank"]["phases_eq16_with_tank_fails"], summary["no_tank"]["phases_eq16_with_tank_fails"]) == (0, n)
    assert summary["no_tank"]["eq16_with_tank_failed_ticks_total"] == n * 295
    assert summary["tank"]["eq16_with_tank_failed_ticks_total"] == 0
    assert summary["no_tank"]["worst_window_injected_median_J"] == pytest.approx(200.0)
    assert summary["tank"]["worst_window_injected_max_J"] == pytest.approx(E_MAX)
    assert summary["no_tank"]["min_tank_J"] == pytest.approx(E_MAX - 200.0)
    md = (tmp_path / "tank.md").read_text()
    assert "| no_tank | 8 | 0 | 0 of 8 | 8 of 8 | 200.00 | 200.00 | 2360 | -195.00 |" in md
    assert "| tank | 8 | 0 | 8 of 8 | 0 of 8 | 5.00 | 5.00 | 0 | 0.00 |" in md
    assert "| no_tank-p2.50 | 2.50 | no | ok | no | 1.50 |" in md
    assert "| no_tank-p3.25 | LF | -200.00 | -200.00 | -195.00 | 295 | 200.00 | 200.00 | -195.00 |" in md
    data = json.loads((tmp_path / "tank.json").read_text())
    assert data["e_max_J"] == 5.0 and data["phases_s"] == list(phases)
    assert len(data["runs"]) == 2 * n and data["summary"]["no_tank"]["phases_eq16_with_tank_fails"] == n
    assert data["runs"]["tank-p3.00"]["legs"]["LF"]["eq16_with_tank_failed_ticks"] == 0
    assert data["figure_phase_s"] in phases
    assert [p.name for p in out["files"]] == ["tank.md", "tank.json", "results.csv", "tank.png", "tank_phases.png"]
    assert all((tmp_path / name).stat().st_size > 1000 for name in ("tank.png", "tank_phases.png"))


def test_the_figure_shows_the_phase_of_the_largest_no_tank_injection():
    rows = {"no_tank-p2.00": {"variant": "no_tank", "phase_s": 2.0, "legs": {"LF": {}}, "worst_window_injected_J": 3.0},
            "tank-p2.50": {"variant": "tank", "phase_s": 2.5, "legs": {"LF": {}}, "worst_window_injected_J": 9.0},
            "no_tank-p2.50": {"variant": "no_tank", "phase_s": 2.5, "legs": None, "worst_window_injected_J": None},
            "no_tank-p3.00": {"variant": "no_tank", "phase_s": 3.0, "legs": {"LF": {}}, "worst_window_injected_J": 7.0}}
    assert tank_study.figure_phase(rows) == 3.0


def test_quick_and_short_walks_run_fewer_phases():
    assert list(tank_study.study_configs(RunConfig(), tank_study.QUICK_PHASES_S)) == [
        "tank-p2.00", "no_tank-p2.00", "tank-p3.00", "no_tank-p3.00"]
    # a 4.5 s walk: a first push must end by 3.5 s
    assert tank_study.study_phases(RunConfig(duration=4.5)) == (2.0, 2.25, 2.5, 2.75, 3.0)
    assert tank_study.study_phases(RunConfig(duration=2.0)) == (2.0,)  # none fits: one pushless phase


def test_the_configuration_keeps_its_own_disturbances():
    from vsloco.sim.config import Push
    base = load_config(None, {"sim.pushes": [{"t_s": 0.5, "force_N": [10.0, 0.0, 0.0]}],
                              "controller.cartesian_stiffness.switch_period_s": 0.5,
                              "controller.cartesian_stiffness.switch_kz": 2e4})
    cfg = tank_study.disturbed(base)
    assert cfg.sim.pushes == (Push(0.5, 0.1, (10.0, 0.0, 0.0)),)
    configs = tank_study.study_configs(base)  # one phase: its own pushes
    assert list(configs) == ["tank", "no_tank"]
    assert all(c.sim.pushes == cfg.sim.pushes for c in configs.values())
    cs = cfg.controller.cartesian_stiffness
    assert (cs.switch_period_s, cs.switch_kz, cfg.duration) == (0.5, 2e4, tank_study.DURATION_S)


def test_tank_study_refuses_its_swept_keys(capsys):
    from vsloco.studies import cli
    assert cli.main(["study", "tank", "--set", "stiffness_qp.tank_rows=false"]) == 2
    assert "stiffness_qp.tank_rows" in capsys.readouterr().err
    assert cli.main(["study", "tank", "--n", "3"]) == 2
    assert "--n" in capsys.readouterr().err
    assert cli.main(["study", "paper", "--quick"]) == 2
    assert "--quick" in capsys.readouterr().err


def test_quick_from_the_cli_runs_two_phases(tmp_path, monkeypatch):
    from vsloco.sim import runner
    from vsloco.studies import cli
    monkeypatch.setattr(runner, "run", fake_run)
    out = tmp_path / "study"
    assert cli.main(["study", "tank", "--quick", "--duration", "6", "--out", str(out), "--no-progress"]) == 0
    data = json.loads((out / "tank.json").read_text())
    assert list(data["runs"]) == ["tank-p2.00", "no_tank-p2.00", "tank-p3.00", "no_tank-p3.00"]
    assert data["phases_s"] == list(tank_study.QUICK_PHASES_S) and (out / "tank_phases.png").exists()


def test_a_short_real_study_keeps_eq16_with_the_tank(tmp_path):
    """Two 2 s walks under a push and the switching target: with the rows the audit finds no
    tick where Eq. 16 with the tank fails; both runs leave their folders and the study files."""
    pytest.importorskip("dartpy")
    from vsloco.studies.sweep import SweepOptions
    base = load_config(None, {"duration": 2.0,
                              "sim.pushes": [{"t_s": 0.5, "duration_s": 0.3, "force_N": [0.0, 150.0, 0.0]}]})
    out = tank_study.run_tank_study(base, tmp_path, progress=False, log=lambda s: None,
                                    sweep=SweepOptions(jobs=2, progress=False))
    rows = out["rows"]
    assert [rows[k]["status"] for k in ("tank", "no_tank")] == ["ok", "ok"]
    held = rows["tank"]
    assert held["eq16_with_tank_failed_ticks"] == 0 and held["min_tank_J"] >= -1e-9
    assert all(m["eq16_margin_worst_window_J"] >= -5.0 - 1e-6 for m in held["legs"].values())
    assert held["worst_window_injected_J"] > 0.0  # the stiffness did change at joint errors
    for label in rows:
        assert (tmp_path / label / LOG_NAME).exists() and (tmp_path / label / "summary.json").exists()
    assert (tmp_path / "tank.png").exists()


def test_the_figure_prefers_a_phase_where_both_variants_stayed_upright():
    def row(variant, phase, injected, upright):
        return {"variant": variant, "phase_s": phase, "legs": {"LF": {}}, "worst_window_injected_J": injected,
                "upright": upright}
    rows = {"tank-p2.25": row("tank", 2.25, 5.0, False), "no_tank-p2.25": row("no_tank", 2.25, 27.5, False),
            "tank-p3.50": row("tank", 3.5, 5.0, True), "no_tank-p3.50": row("no_tank", 3.5, 17.5, True)}
    assert tank_study.figure_phase(rows) == 3.5
    rows["tank-p3.50"]["upright"] = False  # no phase with both upright: the largest of all
    assert tank_study.figure_phase(rows) == 2.25
