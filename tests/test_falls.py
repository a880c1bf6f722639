"""Fall reports (`vsloco.sim.falls`) on hand-made logs, and `vsloco falls` on run folders."""
import json

import numpy as np
import pytest

from vsloco.controller.robots import robot_spec
from vsloco.sim.falls import SUPPORT_FORCE_N, fall_report

PITCH = robot_spec().pitch_indices()
from vsloco.studies import cli


def _log(n=400, dt=0.005):
    """A standing log: every foot loaded, references tracked, no failures."""
    t = np.arange(n) * dt
    q = np.zeros((n, 20))
    return {"t": t, "fz_true_mean": np.full((n, 4), 300.0), "phase": np.zeros(n), "swing_leg": np.full(n, -1.0),
            "q": q, "q_des": q.copy(), "tau": np.zeros((n, 20)), "solver_failures": np.zeros(n),
            "kp_pitch": np.full((n, 12), 1000.0), "kc_z": np.full((n, 4), 3e4), "kc_z_des": np.full((n, 4), 3e4),
            "e_tank": np.full((n, 4), 5.0), "tau_limit_slack": np.zeros((n, 12)), "base_rpy": np.zeros((n, 3))}


def test_the_first_stance_leg_to_unload_for_good_is_named_with_phase_and_swing_leg():
    log = _log()
    log["phase"][-150:] = 1.0
    log["swing_leg"][-150:] = 0.0                    # LF swings, unloaded on purpose
    log["fz_true_mean"][-150:, 0] = 0.0
    log["fz_true_mean"][-100:-90, 1] = 0.0           # RF unloads briefly and reloads: not a loss
    log["fz_true_mean"][-60:, 3] = SUPPORT_FORCE_N / 2  # RB unloads for good 0.3 s before the fall
    log["fz_true_mean"][-20:, 2] = 0.0               # LB later
    rep = fall_report(log)
    assert rep["first_leg_unloaded"] == "RB"
    assert rep["unloaded_before_fall_s"] == pytest.approx(59 * 0.005)
    assert rep["phase_at_unloading"] == "swing" and rep["swing_leg_at_unloading"] == "LF"
    assert rep["cause"] == "support loss" and rep["solver_failures_in_window"] == 0


def test_causes_in_order_solver_failures_torque_tracking_tipped():
    log = _log()
    assert fall_report(log)["cause"] == "tipped" and fall_report(log)["first_leg_unloaded"] is None
    log["q_des"][-10:, PITCH[4]] = 0.3               # a knee 0.3 rad off its reference
    rep = fall_report(log)
    assert rep["cause"] == "tracking loss" and rep["tracking_max_leg"] == "RF"
    assert rep["tracking_max_rad"] == pytest.approx(0.3)
    log["tau"][-5:, PITCH[2]] = 2.0 * 46.0           # an ankle at twice its continuous limit
    assert fall_report(log)["cause"] == "torque limit"
    log["solver_failures"][-30:] = 2.0                # two failed solves in the last second
    log["solver_failures"][:50] = 0.0
    rep = fall_report(log)
    assert rep["cause"] == "solver failures" and rep["solver_failures_in_window"] == 2
    log["solver_failures"][:] = 2.0                   # failures before the window do not count
    assert fall_report(log)["solver_failures_in_window"] == 0


def test_torque_and_tracking_after_the_support_loss_are_not_its_cause():
    log = _log()
    log["fz_true_mean"][-40:, 1] = 0.0               # RF unloads, then the robot tips
    log["tau"][-20:, PITCH[0]] = 3 * 123.0
    log["q_des"][-20:, PITCH[0]] = 0.5
    rep = fall_report(log)
    assert rep["cause"] == "support loss" and rep["torque_ratio_max"] == pytest.approx(3.0)
    assert rep["torque_ratio_max_lead_up"] == 0.0


def test_vsloco_falls_writes_the_table_of_causes_from_run_folders(tmp_path, capsys):
    for name, fell in (("variable-t000", True), ("variable-t001", False), ("high-t000", True)):
        run = tmp_path / "study" / name
        run.mkdir(parents=True)
        log = _log()
        log["fz_true_mean"][-40:, 2] = 0.0
        np.savez(run / "log.npz", **log)
        (run / "summary.json").write_text(json.dumps({"mode": name.split("-")[0], "fell": fell}))
    out = tmp_path / "out"
    assert cli.main(["falls", str(tmp_path / "study"), "--out", str(out)]) == 0
    text = (out / "falls.md").read_text()
    assert "high: 1 of 1 runs fell, variable: 1 of 2 runs fell" in text
    assert "| support loss | 1 | 1 |" in text and "| LB | 1 | 1 |" in text
    data = json.loads((out / "falls.json").read_text())
    assert [r["report"]["first_leg_unloaded"] for r in data["runs"]] == ["LB", "LB"]


def test_vsloco_falls_bad_folder_is_one_line_exit_2(tmp_path, capsys):
    assert cli.main(["falls", str(tmp_path / "missing")]) == 2
    assert cli.main(["falls", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("vsloco: error: DIR:") for e in err)
