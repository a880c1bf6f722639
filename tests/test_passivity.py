"""The passivity audit (sim/passivity.py) on synthetic logs whose answer is known by hand, one
cross-checked by brute force over every window, and logs it must flag."""
from __future__ import annotations

import numpy as np
import pytest

from vsloco.formulations.stiffness_qp import tank_update
from vsloco.controller.robots import robot_spec
from vsloco.sim.passivity import audit, audit_summary

PITCH = tuple(robot_spec().pitch_indices())

DT = 0.005
E_MAX = 5.0
KD = np.tile([40.0, 40.0, 20.0], 4)


def synthetic_log(kp_dot: np.ndarray, q_err: np.ndarray, qd_err: np.ndarray, e0: float = E_MAX,
                  e_tank: np.ndarray | None = None) -> dict:
    """A log with the audit's channels; the tanks follow Eq. 23-24 unless `e_tank` is given."""
    n = len(kp_dot)
    q = np.zeros((n, 20))
    q_des = np.zeros((n, 20))
    q_des[:, PITCH] = q_err
    qd = np.zeros((n, 20))
    qd_des = np.zeros((n, 20))
    qd_des[:, PITCH] = qd_err
    kd = np.zeros((n, 20))
    kd[:, PITCH] = KD
    if e_tank is None:
        e_tank, e = np.zeros((n, 4)), np.full(4, e0)
        for k in range(n):
            e = tank_update(e, q_err[k], qd_err[k], kp_dot[k], KD, DT, E_MAX)
            e_tank[k] = e
    return {"t": DT * np.arange(n), "q": q, "q_des": q_des, "qd": qd, "qd_des": qd_des, "kd": kd,
            "kp_dot": kp_dot, "e_tank": e_tank, "storage_v": np.ones((n, 4)),
            "tau_limit_slack": np.zeros((n, 12))}


def test_known_answer_draw_recharge_draw():
    """Leg LF's hip: q_err 0.1 rad, kp_dot +100 / -100 / +100 Nm/rad/s for 10 ticks each and no
    damping: each stiffening block injects 10 * dt * 1/2 * 100 * 0.01 = 0.025 J, the relaxing block
    gives it back, so the worst window holds 0.025 J and the tank bottoms at 4.975 J."""
    n = 30
    kp_dot = np.zeros((n, 12))
    kp_dot[:10, 0], kp_dot[10:20, 0], kp_dot[20:, 0] = 100.0, -100.0, 100.0
    q_err = np.zeros((n, 12))
    q_err[:, 0] = 0.1
    s = audit_summary(synthetic_log(kp_dot, q_err, np.zeros((n, 12))), E_MAX, DT)
    assert s["passivity_ok"]
    assert s["passivity_margin_J"] == pytest.approx(E_MAX - 0.025)
    assert s["min_tank_energy_J"] == pytest.approx(E_MAX - 0.025)
    assert s["eq16_margin_J"] == pytest.approx(-0.025)
    # storage constant at 1 J: the supply is what Eq. 15 implies, minus the energy injected so far
    assert s["supply_final_J"][0] == pytest.approx(-0.025 + 0.0025)  # W[k-1]: the last tick not yet


def test_margin_matches_brute_force_over_every_window():
    rng = np.random.default_rng(3)
    n = 120
    kp_dot = rng.normal(0.0, 400.0, (n, 12))
    q_err = rng.normal(0.0, 0.05, (n, 12))
    qd_err = rng.normal(0.0, 0.05, (n, 12))
    log = synthetic_log(kp_dot, q_err, qd_err, e0=1.0)
    a = audit(log, E_MAX, DT, e0=1.0)
    power = np.add.reduceat(0.5 * kp_dot * q_err ** 2 - KD * qd_err ** 2, np.arange(0, 12, 3), axis=1)
    worst = max(DT * power[s:k + 1, leg].sum() for leg in range(4) for s in range(n) for k in range(s, n))
    assert E_MAX - a["worst_window_J"].max() == pytest.approx(E_MAX - worst)
    # tanks following Eq. 23-24 whose draws the QP bounded would pass; these random draws were
    # not bounded by anything, so the floor at 0 hides overdrawn windows the audit must report
    overdrawn = any(DT * power[s:k + 1, leg].sum() > (1.0 if s == 0 else log["e_tank"][s - 1, leg]) + 1e-6
                    for leg in range(4) for s in range(n) for k in range(s, n))
    assert (a["overdrawn_window_ticks"] > 0) == overdrawn


def test_flags_stiffening_that_the_tank_did_not_pay_for():
    """The stiffness rises with a large error while the tank channel stays full."""
    n = 20
    kp_dot = np.zeros((n, 12))
    kp_dot[5:, 4] = 5000.0  # RF knee
    q_err = np.full((n, 12), 0.2)
    log = synthetic_log(kp_dot, q_err, np.zeros((n, 12)), e_tank=np.full((n, 4), E_MAX))
    s = audit_summary(log, E_MAX, DT)
    assert not s["passivity_ok"]
    assert s["tank_gain_ticks"] > 0            # the tank did not drop by what was drawn
    # 15 ticks * dt * 1/2 * 5000 * 0.04 = 7.5 J > E_max: more than any tank can lend
    assert s["passivity_margin_J"] == pytest.approx(E_MAX - 7.5)
    assert s["overdrawn_window_ticks"] > 0


def test_flags_a_tank_out_of_bounds():
    n = 10
    zeros = np.zeros((n, 12))
    e_tank = np.full((n, 4), E_MAX)
    e_tank[4, 2] = -0.01
    s = audit_summary(synthetic_log(zeros, zeros, zeros, e_tank=e_tank), E_MAX, DT)
    assert s["tank_out_of_bounds_ticks"] == 1 and not s["passivity_ok"]
    e_tank[4, 2] = E_MAX + 0.01
    assert audit_summary(synthetic_log(zeros, zeros, zeros, e_tank=e_tank), E_MAX, DT)["tank_out_of_bounds_ticks"] == 1


def test_damping_only_stays_passive_and_epsilon_stats_skip_failed_ticks():
    rng = np.random.default_rng(0)
    n = 50
    log = synthetic_log(np.zeros((n, 12)), rng.normal(0, 0.05, (n, 12)), rng.normal(0, 0.5, (n, 12)), e0=2.0)
    log["tau_limit_slack"][:, 0] = np.linspace(0.0, 0.2, n)
    log["tau_limit_slack"][7] = np.nan  # a failed solve
    s = audit_summary(log, E_MAX, DT, e0=2.0)
    assert s["passivity_ok"] and s["passivity_margin_J"] == pytest.approx(E_MAX)
    assert s["eq16_margin_J"] == pytest.approx(0.0)  # dissipation only: Eq. 16 holds with no tank
    assert s["max_epsilon"] == pytest.approx(0.2)
    assert s["epsilon_missing_ticks"] == 1
    assert s["mean_epsilon"] == pytest.approx(np.nanmean(log["tau_limit_slack"]))
