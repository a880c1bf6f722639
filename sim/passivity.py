"""Passivity audit of a variable-stiffness run (Sec. 3.1-3.2, Eq. 14-17, 23-24), from its log.

numpy only. Reads the log through `log[name]` (the runner's `RunLog` or a `load_log` dict):
standard channels q, q_des, qd, qd_des, kd (actuated joints) and the variable mode's kp_dot,
e_tank, storage_v and tau_limit_slack (controller/variable_stiffness.py).

Per leg i, over its pitch joints, with the errors of Eq. 13 (q~ = q - q_d, q~' = qd - qd_d; the
squares below do not depend on the sign), tick k holding its command for one period dt:

    V_i[k]  storage function, Eq. 14 (logged by the controller, which has the mass matrix)
    P_i[k]  = 1/2 q~' Kp_dot_i q~ - q~'' Kd_i q~'   the bracket of Eq. 15, W: the power the
              stiffness change injects minus what the damping dissipates, recomputed here from
              the logged errors, kp_dot and kd (not from the tank channel)
    W_i[k]  = dt sum_{j<=k} P_i[j]                   net injected energy to the end of tick k's
                                                     period (W_i[-1] = 0)
    S_i[k]  = V_i[k] - V_i[0] - W_i[k-1]             supply integral of Eq. 16 over [t_0, t_k],
                                                     int q~'' tau~_e dt

The port torque tau~_e of Eq. 13 is not observable on its own in the simulation (a leg is not
the isolated chain of Eq. 11: base coupling, reference accelerations and the held references
all enter it), so S_i is the supply that Eq. 15 implies. Eq. 16 on the window [t_s, t_k]
(ticks s .. k-1) reads V_i[k] - V_i[s] <= S_i(s, k) and leaves the margin

    M_i(s, k) = S_i(s, k) - (V_i[k] - V_i[s]) = -(W_i[k-1] - W_i[s-1])     (J)

which fixed gains keep >= 0 (Eq. 17); variable stiffness may make it negative, and the tank
(Eq. 18e, 23-24) bounds that by the energy it held when the window opened:
M_i(s, k) >= -E_i(s^-) >= -E_max, E_i(s^-) the tank before tick s's update. The series
`tank_margin_J` is min over s <= k of E_i(s^-) + M_i(s, k + 1): Eq. 16 with the tank's energy
as the reserve, >= 0 at every tick when the tank did its job. Reported:

- `eq16_margin_J`: min over legs and k of M_i(0, k) (from the start of the run, <= 0);
- `passivity_margin_J`: E_max + min over legs and windows of M_i(s, k) (the empty window, 0,
  included), i.e. E_max minus the most net energy the stiffness variation injected into one leg
  over any window; in [0, E_max] when the tanks did their job (E_max if it never injected any).

Flags (each beyond `tol`): a tank outside [0, E_max]; a window that injected more than the tank
held when it opened, W_i[k] - W_i[s-1] > E_i(s^-) for some s <= k; a tank that rose by more than
the damping dissipated, E_i[k] > E_i(k^-) - dt P_i[k] (energy from nowhere: the cap only discards).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from vsloco.sim.runlog import log_spec


def log_pitch(log: Any, pitch: Sequence[int] | None = None) -> tuple[int, ...]:
    """`pitch`, else the actuated indices of the pitch joints of the log's robot, leg by leg."""
    return tuple(log_spec(log).pitch_indices()) if pitch is None else tuple(pitch)
TOL_J = 1e-6
"""J. Tolerance of the audit's inequalities (the QP's tank rows hold to the solver's tolerance)."""


def _per_leg_sum(x: np.ndarray, n_legs: int) -> np.ndarray:
    return x.reshape(len(x), n_legs, -1).sum(axis=2)


def stiffness_power(log: Any, pitch: Sequence[int] | None = None) -> np.ndarray:
    """(N, legs) 1/2 q~' Kp_dot_i q~ in W: the stiffness term of Eq. 15's bracket alone (what
    the stiffness variation injects, negative where it takes energy out), from q, q_des and kp_dot."""
    p = np.asarray(log_pitch(log, pitch), dtype=int)
    q_err = np.asarray(log["q_des"])[:, p] - np.asarray(log["q"])[:, p]
    return _per_leg_sum(0.5 * np.asarray(log["kp_dot"]) * q_err ** 2, np.asarray(log["e_tank"]).shape[1])


def passivity_power(log: Any, pitch: Sequence[int] | None = None) -> np.ndarray:
    """(N, legs) P_i of Eq. 15's bracket in W, from q, q_des, qd, qd_des, kd and kp_dot."""
    p = np.asarray(log_pitch(log, pitch), dtype=int)
    q_err = np.asarray(log["q_des"])[:, p] - np.asarray(log["q"])[:, p]
    qd_err = np.asarray(log["qd_des"])[:, p] - np.asarray(log["qd"])[:, p]
    kd = np.asarray(log["kd"])[:, p]
    kp_dot = np.asarray(log["kp_dot"])
    return _per_leg_sum(0.5 * kp_dot * q_err ** 2 - kd * qd_err ** 2, np.asarray(log["e_tank"]).shape[1])


def audit(log: Any, e_max: float, dt: float, e0: float | None = None, pitch: Sequence[int] | None = None,
          tol: float = TOL_J) -> dict[str, Any]:
    """The audit's time series (N x legs) and flags (module docstring). `e0` is the tanks'
    energy before the first tick (default: full, e_max)."""
    e0 = float(e_max if e0 is None else e0)
    e_tank = np.asarray(log["e_tank"], dtype=float)
    power = passivity_power(log, pitch)
    zero = np.zeros((1, power.shape[1]))
    injected = dt * np.cumsum(power, axis=0)                 # W_i[k]
    before = np.vstack([zero, injected[:-1]])                # W_i[k-1], W_i[-1] = 0
    e_before = np.vstack([zero + e0, e_tank[:-1]])           # E_i(k^-): the tank when tick k starts
    storage = np.asarray(log["storage_v"], dtype=float)
    supply = storage - storage[0] - before
    # worst window ending at t: the smallest W_i[s-1] (most injected) / E_i(s^-) + W_i[s-1] over s <= t
    worst_window = injected - np.minimum.accumulate(before, axis=0)
    window_bound = np.minimum.accumulate(e_before + before, axis=0)
    out_of_bounds = (e_tank < -tol) | (e_tank > e_max + tol) | ~np.isfinite(e_tank)
    overdrawn = injected > window_bound + tol
    from_nowhere = e_tank > e_before - dt * power + tol
    flags = {"tank_out_of_bounds_ticks": out_of_bounds, "overdrawn_window_ticks": overdrawn,
             "tank_gain_ticks": from_nowhere}
    bad = np.zeros(len(e_tank), dtype=bool)
    for mask in flags.values():
        bad |= mask.any(axis=1)
    t = np.asarray(log["t"], dtype=float)
    return {
        "power_W": power, "injected_J": injected, "storage_J": storage, "supply_J": supply,
        "eq16_margin_J": -before, "worst_window_J": worst_window,
        "tank_margin_J": window_bound - injected,
        **{name: int(mask.any(axis=1).sum()) for name, mask in flags.items()},
        "first_violation_s": float(t[np.argmax(bad)]) if bad.any() else None,
        "passive": not bool(bad.any()),
    }


def _finite_stat(x: np.ndarray, fn) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else None


def audit_summary(log: Any, e_max: float, dt: float, e0: float | None = None,
                  pitch: Sequence[int] | None = None, tol: float = TOL_J) -> dict[str, Any]:
    """The audit's entries of summary.json: tank range, passivity margin (smallest over legs and
    ticks), Eq. 16's own margin without the tank, storage and supply at the end, epsilon stats
    (over the ticks with a solution), and the violation counts."""
    if len(np.asarray(log["t"])) == 0:
        return {}
    a = audit(log, e_max, dt, e0, pitch, tol)
    e_tank = np.asarray(log["e_tank"], dtype=float)
    eps = np.asarray(log["tau_limit_slack"], dtype=float)
    return {
        "min_tank_energy_J": _finite_stat(e_tank, np.min),
        "max_tank_energy_J": _finite_stat(e_tank, np.max),
        "passivity_margin_J": float(e_max - max(0.0, a["worst_window_J"].max())),  # empty window: 0
        "eq16_margin_J": float(a["eq16_margin_J"].min()),
        "storage_final_J": a["storage_J"][-1].tolist(),
        "supply_final_J": a["supply_J"][-1].tolist(),
        "max_epsilon": _finite_stat(eps, np.max),
        "mean_epsilon": _finite_stat(eps, np.mean),
        "epsilon_missing_ticks": int((~np.isfinite(eps)).any(axis=1).sum()),
        "tank_out_of_bounds_ticks": a["tank_out_of_bounds_ticks"],
        "overdrawn_window_ticks": a["overdrawn_window_ticks"],
        "tank_gain_ticks": a["tank_gain_ticks"],
        "passivity_ok": a["passive"],
    }
