"""Fall report: what the log shows in the second before a run fell.

numpy only; reads the log through `log[name]` like `vsloco.sim.metrics`, so it takes the
runner's in-memory `RunLog` as well as a dict from `runlog.load_log` (an existing run folder).

The fall is the last logged tick (the runner stops on the tick whose fall check fails). Over
the window of `WINDOW_S` before it, the report gives:

- `first_leg_unloaded`: the first leg to lose support. A leg supports while its ground-truth
  vertical force (`fz_true_mean`, else the z rows of `f_true`) is at least `SUPPORT_FORCE_N`.
  A leg loses support at the first tick of its last unloaded stretch that reaches the fall
  (it never carries load again), counted only when it was not the planner's swing leg at that
  tick (a swing foot is unloaded on purpose). The leg whose loss comes first is reported, with
  its time before the fall; none when every stance leg kept its load to the end.
- the planner phase and swing leg at that loss and at the fall;
- joint tracking error of the pitch joints (RMS over the window, and the largest with its leg);
- stiffness: the smallest and largest pitch stiffness and each leg's Cartesian z-stiffness
  (`kc_z`) against its target (`kc_z_des`) at the loss, when logged (variable mode);
- tanks: the lowest energy per leg, when logged;
- torque: the largest |tau| / tau_c of the pitch joints (the applied torques against the
  continuous limits of Eq. 18d, in every mode), and, when logged, the largest torque-limit
  slack epsilon and the ticks with a NaN slack (a failed stiffness solve);
- solver status: failed solves of all solvers within the window (`solver_failures` counts).

`cause` names what went wrong, first match of (torque and tracking judged on the lead-up: from
the window's start to the support loss, or to the fall when no leg lost support, so that what
the tipping itself does is not taken for its cause):
  "solver failures"  - a solve failed in the window;
  "torque limit"     - a pitch torque over its continuous limit by more than `TORQUE_CAUSE`;
  "tracking loss"    - a pitch joint further than `TRACKING_CAUSE_RAD` from its reference;
  "support loss"     - a stance leg lost its load for good before the fall;
  "tipped"           - none of the above: the base tipped with its stance feet loaded.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vsloco.controller.planner import PHASE_NAMES
from vsloco.formulations import stiffness_qp
from vsloco.sim.metrics import CHATTER_FORCE_N, channel
from vsloco.sim.runlog import log_spec

WINDOW_S = 1.0
"""s. The report looks at this long before the fall."""
SUPPORT_FORCE_N = CHATTER_FORCE_N
"""N. A foot carrying less vertical force than this supports nothing (`metrics.CHATTER_FORCE_N`)."""
TORQUE_CAUSE = 1.5
"""-. |tau| / tau_c above which the fall is put on the torque limits."""
TAU_C_LEG = stiffness_qp.Params().tau_c_leg
"""Nm. Continuous pitch torque limits per leg (hip, knee, ankle), the default of
`stiffness_qp.Params.tau_c_leg` (the runner passes the run's own)."""
TRACKING_CAUSE_RAD = 0.2
"""rad. Pitch-joint tracking error above which the fall is put on tracking."""
CAUSES = ("solver failures", "torque limit", "tracking loss", "support loss", "tipped")
"""The values of `cause`, in the order they are tested."""
def _pitch(log: Any) -> list[int]:
    """Actuated indices of the pitch joints of the log's robot, leg by leg (the controller's
    joint order)."""
    return log_spec(log).pitch_indices()


def _get(log: Any, name: str) -> np.ndarray | None:
    values = channel(log, name)
    return None if values is None else values.astype(float)


def _leg(log: Any, i: int) -> str | None:
    """The name of leg `i` of the log's robot (None for no leg)."""
    legs = log_spec(log).legs
    return legs[i] if 0 <= i < len(legs) else None


def _phase(v: float) -> str:
    return PHASE_NAMES.get(int(round(v)), "unknown") if np.isfinite(v) else "unknown"


def _support_loss(fz: np.ndarray, swing: np.ndarray | None, lo: int) -> tuple[int | None, int | None]:
    """(leg, tick) of the first support loss in rows lo.. (see the module doc), or (None, None)."""
    best = (None, None)
    n = fz.shape[0]
    for leg in range(fz.shape[1]):
        loaded = np.flatnonzero(fz[:, leg] >= SUPPORT_FORCE_N)
        start = int(loaded[-1]) + 1 if loaded.size else 0
        if start >= n:
            continue  # loaded at the fall
        if swing is not None and int(swing[start]) == leg:
            continue
        if best[1] is None or start < best[1]:
            best = (leg, start)
    return best


def fall_report(log: Any, window_s: float = WINDOW_S, tau_c_leg=TAU_C_LEG) -> dict[str, Any]:
    """The fall report of a log that ends in a fall (see the module doc). JSON-ready values.
    A support loss may start before the window (the leg never reloaded); it is reported with
    its own time."""
    t = _get(log, "t")
    if t is None or t.size == 0:
        return {}
    end = t.size - 1
    lo = int(np.searchsorted(t, t[end] - window_s - 1e-9))
    rep: dict[str, Any] = {"t_fall_s": float(t[end]), "window_s": float(t[end] - t[lo])}
    leg, k = _support(log, t, lo, end, rep)
    at = k if k is not None else end
    lead = slice(lo, max(at, lo) + 1)  # the lead-up: the window up to the support loss
    sl = slice(lo, end + 1)
    lead_err = _tracking(log, sl, lead, rep)
    _stiffness_and_tanks(log, sl, at, rep)
    lead_ratio = _torque(log, sl, lead, np.tile(np.asarray(tau_c_leg, float), log_spec(log).n_legs), rep)
    fails = _get(log, "solver_failures")
    n_fail = 0
    if fails is not None:
        before = fails[lo - 1] if lo > 0 else 0.0
        n_fail = int(round(fails[end] - before))
        rep["solver_failures_in_window"] = n_fail
    rpy = _get(log, "base_rpy")
    if rpy is not None:
        rep["base_roll_pitch_at_fall_deg"] = [float(np.degrees(v)) for v in rpy[end, :2]]
    if n_fail > 0:
        cause = "solver failures"
    elif lead_ratio > TORQUE_CAUSE:
        cause = "torque limit"
    elif lead_err > TRACKING_CAUSE_RAD:
        cause = "tracking loss"
    elif leg is not None:
        cause = "support loss"
    else:
        cause = "tipped"
    rep["cause"] = cause
    return rep


def _support(log, t, lo: int, end: int, rep: dict) -> tuple[int | None, int | None]:
    """First support loss, phase and swing leg at it and at the fall, into `rep`."""
    fz = _get(log, "fz_true_mean")
    if fz is None and _get(log, "f_true") is not None:
        fz = _get(log, "f_true")[:, 2::3]
    phase, swing = _get(log, "phase"), _get(log, "swing_leg")
    leg, k = _support_loss(fz, swing, lo) if fz is not None else (None, None)
    at = k if k is not None else end
    rep["first_leg_unloaded"] = _leg(log, leg) if leg is not None else None
    rep["unloaded_before_fall_s"] = float(t[end] - t[k]) if k is not None else None
    if phase is not None:
        rep["phase_at_unloading"] = _phase(phase[at])
        rep["phase_at_fall"] = _phase(phase[end])
    if swing is not None:
        rep["swing_leg_at_unloading"] = _leg(log, int(swing[at]))
        rep["swing_leg_at_fall"] = _leg(log, int(swing[end]))
    if fz is not None:
        rep["fz_at_fall_N"] = [float(v) for v in fz[end]]
    return leg, k


def _tracking(log, sl: slice, lead: slice, rep: dict) -> float:
    """Pitch-joint tracking errors into `rep`; returns the largest over the lead-up."""
    q, q_des = _get(log, "q"), _get(log, "q_des")
    if q is None or q_des is None:
        return 0.0
    spec = log_spec(log)
    pitch = spec.pitch_indices()
    err = np.abs(q_des[sl][:, pitch] - q[sl][:, pitch])
    rep["tracking_rms_rad"] = float(np.sqrt(np.mean(err ** 2)))
    rep["tracking_max_rad"] = float(err.max())
    rep["tracking_max_leg"] = spec.legs[int(np.argmax(err.max(axis=0))) // len(spec.pitch_in_leg)]
    lead_err = float(np.max(np.abs(q_des[lead][:, pitch] - q[lead][:, pitch])))
    rep["tracking_max_lead_up_rad"] = lead_err
    return lead_err


def _stiffness_and_tanks(log, sl: slice, at: int, rep: dict) -> None:
    kp = _get(log, "kp_pitch")
    if kp is None and _get(log, "kp") is not None:
        kp = _get(log, "kp")[:, _pitch(log)]
    if kp is not None:
        rep["kp_pitch_min_Nm_rad"] = float(np.min(kp[sl]))
        rep["kp_pitch_max_Nm_rad"] = float(np.max(kp[sl]))
    kc, kc_des = _get(log, "kc_z"), _get(log, "kc_z_des")
    if kc is not None:
        rep["kc_z_at_unloading_N_m"] = [float(v) for v in kc[at]]
    if kc_des is not None:
        rep["kc_z_des_at_unloading_N_m"] = [float(v) for v in kc_des[at]]
    tank = _get(log, "e_tank")
    if tank is not None:
        rep["tank_min_J"] = [float(v) for v in np.min(tank[sl], axis=0)]


def _torque(log, sl: slice, lead: slice, tau_c: np.ndarray, rep: dict) -> float:
    """Pitch torques against tau_c and the slacks into `rep`; returns the lead-up's largest ratio."""
    lead_ratio = 0.0
    tau = _get(log, "tau")
    if tau is not None:
        rep["torque_ratio_max"] = float(np.max(np.abs(tau[sl][:, _pitch(log)]) / tau_c))
        lead_ratio = float(np.max(np.abs(tau[lead][:, _pitch(log)]) / tau_c))
        rep["torque_ratio_max_lead_up"] = lead_ratio
    slack = _get(log, "tau_limit_slack")
    if slack is not None:
        s = slack[sl]
        finite = s[np.isfinite(s)]
        rep["slack_max"] = float(finite.max()) if finite.size else 0.0
        rep["slack_nan_ticks"] = int(np.sum(~np.all(np.isfinite(s), axis=1)))
    return lead_ratio
