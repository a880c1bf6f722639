"""Walk metrics for summary.json: success, distance, touchdowns, impacts, tracking.

numpy only. Every function reads the log through `log[name]` (an array of rows), so it takes the
runner's in-memory `RunLog` (rows written so far) as well as a dict from `runlog.load_log`.

Touchdown force (Sec. 4.2.2.1, Figure 11): the paper compares the largest vertical force "at the
moment of contact". Here it is the ground truth, the largest vertical force on the foot over
the ticks with t_td <= t <= t_td + window after each touchdown of `leg` at t_td, in two forms:

- `peak_touchdown_force_N`: from `fz_true_mean`, the force averaged over each 5 ms control
  period (the impulse the ground gave in that period, divided by its length). Under the rigid
  contact model a single physics step's impact force scales with 1 / dt (halving the step
  doubles it), while the impulse over a fixed window does not; under the compliant model
  (default) the two agree to within a few percent.
- `peak_touchdown_force_step_N`: from `fz_true_peak`, the largest single-physics-step force.

And from the contact-force signal the paper's robot has: CENTAURO has no foot force sensors
(Sec. 2.4), so its Figure 11 forces are presumably the Eq. 10 estimate through the 20 Hz filter
(the paper does not say). `peak_touchdown_force_est_N` is that peak, from the controller's own
estimate (`f_est`, z rows), over the same windows.

`stance_kc_z_median_N_m`: the median Cartesian z-stiffness (`kc_z`, Eq. 19-20) of the legs not
in swing, in every mode (the variable mode's target is 3e4 N/m, Sec. 4.2.1).

`landing_force_median_N`: the median over landings (touchdowns other than the first contacts of
step-up reflexes) of each landing's peak (`fz_true_mean`, as `peak_landing_force_N`).

`stance_force_chatter`: the fraction of control ticks in which a leg that has been in stance for
at least `CHATTER_MARGIN_S` and will stay in stance for at least as long again (within the log)
reads a ground-truth vertical force (`f_true`) below `CHATTER_FORCE_N`: a settled stance foot
that loses its load, as rigid contacts' bounces do.

Logs without those channels fall back to the sampled vertical component of `f_true`.
"""
from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

TOUCHDOWN_WINDOW_S = 0.3
"""s. Window after a touchdown in which its impact force is looked for."""
GOAL_TOLERANCE_M = 0.05
"""m. The base may stop this far short of the goal x and still count as arrived."""
N_LEGS = 4
CHATTER_MARGIN_S = 0.3
"""s. A stance tick counts for `stance_force_chatter` this long after lift-off's end and before the next lift-off."""
CHATTER_FORCE_N = 20.0
"""N. A settled stance foot reading less than this vertical force is chattering."""
_TIME_EPS = 1e-9  # ticks land on multiples of dt: keep the window's closed ends robust to rounding


def channel(log: Any, name: str) -> np.ndarray | None:
    """`log[name]` as an array, or None when the log has no such channel (RunLog or dict)."""
    try:
        return np.asarray(log[name])
    except KeyError:
        return None


def vertical_peak_forces(log: Any, name: str = "fz_true_peak") -> np.ndarray:
    """N x 4 ground-truth vertical foot forces: channel `name`, else the z column of `f_true`."""
    fz = channel(log, name)
    if fz is not None:
        return fz
    f_true = channel(log, "f_true")
    if f_true is None:
        raise KeyError("log has neither 'fz_true_peak' nor 'f_true'")
    return f_true[:, 2::3]


def touchdown_peaks(t: np.ndarray, fz: np.ndarray, touchdowns: Iterable[dict],
                    window: float = TOUCHDOWN_WINDOW_S) -> list[tuple[float, float] | None]:
    """Per touchdown: (time, force) of the largest fz[:, leg] with t_td <= t <= t_td + window,
    or None when no logged tick falls in the window (a touchdown on the last tick of a run)."""
    t = np.asarray(t, dtype=float)
    out: list[tuple[float, float] | None] = []
    for event in touchdowns:
        t_td, leg = float(event["t"]), int(event["leg"])
        rows = np.flatnonzero((t >= t_td - _TIME_EPS) & (t <= t_td + window + _TIME_EPS))
        values = fz[rows, leg]
        finite = np.isfinite(values)
        if not finite.any():
            out.append(None)
            continue
        k = rows[finite][int(np.argmax(values[finite]))]
        out.append((float(t[k]), float(fz[k, leg])))
    return out


def tracking_rms(log: Any, joints: Sequence[int]) -> float | None:
    """RMS over time and `joints` of q_des - q (rad); rows with NaN are skipped."""
    q, q_des = channel(log, "q"), channel(log, "q_des")
    if q is None or q_des is None or len(q) == 0:
        return None
    err = (q_des - q)[:, np.asarray(joints, dtype=int)]
    err = err[np.isfinite(err).all(axis=1)]
    return float(np.sqrt(np.mean(err ** 2))) if err.size else None


def touchdown_force(t: np.ndarray, fz: np.ndarray, touchdowns: Sequence[dict],
                    window: float) -> tuple[float | None, list[float | None] | None]:
    """(largest over all touchdowns, largest per leg) of the N x 4 vertical forces `fz` in the
    touchdowns' windows."""
    if not touchdowns:
        return None, None
    per_leg: list[float | None] = [None] * N_LEGS
    for event, p in zip(touchdowns, touchdown_peaks(t, fz, touchdowns, window)):
        if p is None:
            continue
        leg = int(event["leg"])
        per_leg[leg] = p[1] if per_leg[leg] is None else max(per_leg[leg], p[1])
    found = [v for v in per_leg if v is not None]
    return (max(found) if found else None), per_leg


def stance_z_stiffness(log: Any) -> float | None:
    """Median over ticks and stance legs (legs not in `swing_leg`) of the Cartesian z-stiffness
    channel `kc_z` (N/m, Eq. 19-20), None without that channel."""
    kc, swing = channel(log, "kc_z"), channel(log, "swing_leg")
    if kc is None or swing is None or len(kc) == 0:
        return None
    stance = np.arange(kc.shape[1])[None, :] != np.nan_to_num(swing, nan=-1.0)[:, None]
    values = kc[stance & np.isfinite(kc)]
    return float(np.median(values)) if values.size else None


def stance_force_chatter(log: Any, margin: float = CHATTER_MARGIN_S,
                         threshold: float = CHATTER_FORCE_N) -> float | None:
    """The fraction of settled stance ticks whose true vertical force is below `threshold`
    (module docstring); None without the channels or without a settled stance tick."""
    t, swing, f_true = channel(log, "t"), channel(log, "swing_leg"), channel(log, "f_true")
    if t is None or swing is None or f_true is None or len(t) < 2:
        return None
    dt = float(np.median(np.diff(t)))
    m = int(round(margin / dt))
    fz = f_true[:, 2::3]
    swing = np.nan_to_num(np.asarray(swing, dtype=float), nan=-1.0)
    settled, low = 0, 0
    for leg in range(fz.shape[1]):
        stance = (swing != leg).astype(int)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], stance, [0]])))
        for start, end in zip(edges[::2], edges[1::2]):
            a, e = start + m, end - m  # ticks i with i - start >= m and end - 1 - i >= m
            if e > a:
                values = fz[a:e, leg]
                settled += len(values)
                low += int(np.count_nonzero(values < threshold))
    return low / settled if settled else None


def walk_summary(log: Any, touchdowns: Sequence[dict], goal_x: float, fell: bool,
                 pitch_joints: Sequence[int], window: float = TOUCHDOWN_WINDOW_S) -> dict[str, Any]:
    """The walk's entries of summary.json.

    success: the final base x is within GOAL_TOLERANCE_M of `goal_x` (or past it) and the robot
    did not fall. distance_m / base_height_gain_m: final minus initial base x / z.
    peak_touchdown_force_N: max over touchdowns of the impact force (module docstring), None with
    no touchdowns; peak_touchdown_force_per_leg_N: the same per leg (None for a leg that never
    touched down). joint_tracking_rms_rad: `tracking_rms` over `pitch_joints`. touchdowns counts
    every touchdown event, the first contacts of step-up reflexes (step_up_reflexes, see the
    planner) included: their impacts count in the peak force too.
    """
    base = channel(log, "base_pos")
    if base is None or len(base) == 0:
        raise ValueError("walk_summary: the log has no base_pos rows")
    t = channel(log, "t")
    start, end = base[0], base[-1]
    kinds = [str(e["kind"]) for e in touchdowns]
    fz_mean = vertical_peak_forces(log, "fz_true_mean") if touchdowns else None
    fz_step = vertical_peak_forces(log, "fz_true_peak") if touchdowns else None
    f_est = channel(log, "f_est")
    peak, per_leg = touchdown_force(t, fz_mean, touchdowns, window)
    landings = [e for e in touchdowns if str(e["kind"]) != "step-up"]
    landing_peak, _ = touchdown_force(t, fz_mean, landings, window)
    landing_peaks = [p[1] for p in touchdown_peaks(t, fz_mean, landings, window) if p is not None] if landings else []
    step_peak, _ = touchdown_force(t, fz_step, touchdowns, window)
    est_peak = None if f_est is None else touchdown_force(t, f_est[:, 2::3], touchdowns, window)[0]
    return {
        "success": bool(float(end[0]) >= goal_x - GOAL_TOLERANCE_M and not fell),
        "goal_x": float(goal_x),
        "distance_m": float(end[0] - start[0]),
        "base_height_gain_m": float(end[2] - start[2]),
        "touchdowns": len(touchdowns),
        "early_touchdowns": kinds.count("early"),
        "late_touchdowns": kinds.count("late"),
        "step_up_reflexes": kinds.count("step-up"),
        "swing_aborts": kinds.count("abort"),
        "peak_touchdown_force_N": peak,
        "peak_touchdown_force_per_leg_N": per_leg,
        "peak_touchdown_force_step_N": step_peak,
        "peak_touchdown_force_est_N": est_peak,
        "peak_landing_force_N": landing_peak,
        "landing_force_median_N": float(np.median(landing_peaks)) if landing_peaks else None,
        "stance_force_chatter": stance_force_chatter(log),
        "joint_tracking_rms_rad": tracking_rms(log, pitch_joints),
        "stance_kc_z_median_N_m": stance_z_stiffness(log),
    }
