"""Analysis of a run's log (`vsloco.sim.runlog` schema), without plotting: joint indices,
swing periods, touchdowns, peak forces, and how the swing foot follows its reference and lands.

A `log` is a log.npz path, a dict from `load_log`, or the runner's `RunLog` (`as_log`).
Touchdowns come from meta["touchdowns"]; a log without them gets them from the ends of the
`swing_leg` periods (kind "unknown").
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vsloco.sim.metrics import touchdown_peaks, vertical_peak_forces
from vsloco.sim.runlog import JOINTS, load_log

PITCH = (1, 2, 3)
"""Hip, knee and ankle pitch within a leg's five actuated joints."""
Z = 2
"""The vertical component within a per-leg 3-vector."""
WALK_CHANNELS = ("swing_leg",)
"""Channels that mark a log as a walk log (figures.make_figures dispatches on them)."""
FORCE_CHANNEL = "fz_true_mean"
"""Ground-truth vertical force drawn and peaked: the force averaged over each 5 ms control
period, which is what summary.json's peak_touchdown_force_N reports."""
LANDING_CHANNELS = ("swing_leg", "feet_pos", "feet_des")
"""Channels `swing_profiles` and `landing_speeds` read (with the forces and touchdowns)."""


def joint_index(leg: int, joint: int, joints_per_leg: int | None = None) -> int:
    """Actuated joint index of joint `joint` of leg `leg` (`joints_per_leg` a leg; default the
    default robot's)."""
    return leg * (len(JOINTS) if joints_per_leg is None else joints_per_leg) + joint


def layout(log: Any) -> tuple[tuple[str, ...], tuple[str, ...], tuple[int, ...]]:
    """(legs, the joints of a leg as figure labels, the pitch joints' indices in a leg) of the
    log's robot (its meta's `robot`, `vsloco.sim.runlog.log_spec`)."""
    from vsloco.sim.runlog import joint_names_in_leg, log_spec
    spec = log_spec(log)
    return spec.legs, joint_names_in_leg(log), spec.pitch_in_leg


def swing_intervals(t: np.ndarray, contact_leg: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times where a leg is in swing (contact < 0.5)."""
    swing = np.nan_to_num(contact_leg, nan=1.0) < 0.5
    if not swing.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], swing.astype(np.int8), [0]))))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return [(float(t[a]), float(t[b - 1]) + dt) for a, b in zip(edges[::2], edges[1::2])]


def as_log(log: Any) -> dict[str, Any]:
    """A log as a dict of arrays with "meta": from a path, a `load_log` dict or a `RunLog`."""
    if isinstance(log, (str, Path)):
        return load_log(log)
    if hasattr(log, "shapes"):  # RunLog: the rows written so far
        return {**{name: log[name] for name in log.shapes}, "meta": dict(log.meta)}
    return dict(log)


def swing_spans(log: Mapping[str, Any], leg: int) -> list[tuple[float, float]]:
    """[start, end) times of the leg's swings (swing and contact search), from `swing_leg`."""
    sl = log["swing_leg"]
    not_swinging = np.where(np.isfinite(sl), sl != leg, True).astype(float)
    return swing_intervals(log["t"], not_swinging)


def log_touchdowns(log: Mapping[str, Any]) -> list[dict]:
    """meta["touchdowns"], or touchdowns at the ends of the swing_leg periods (kind unknown)."""
    events = (log.get("meta") or {}).get("touchdowns")
    if events is not None:
        return list(events)
    if "swing_leg" not in log:
        return []
    t, sl = log["t"], np.nan_to_num(log["swing_leg"], nan=-1.0)
    ends = np.flatnonzero((sl[:-1] >= 0) & (sl[1:] != sl[:-1])) + 1
    return [{"t": float(t[k]), "leg": int(sl[k - 1]), "kind": "unknown"} for k in ends]


def has_forces(log: Mapping[str, Any]) -> bool:
    """The log has a ground-truth vertical force channel."""
    return FORCE_CHANNEL in log or "fz_true_peak" in log or "f_true" in log


def rms(err: np.ndarray) -> float:
    """Root mean square of the finite entries (NaN if none)."""
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")


def run_peaks(log: dict) -> tuple[list[dict], list]:
    """(touchdowns, their peak (t, force) within the touchdown window, or None), as summary.json."""
    events = log_touchdowns(log)
    return events, touchdown_peaks(log["t"], vertical_peak_forces(log, FORCE_CHANNEL), events)


SWING_PROFILE_STEP_S = 0.025
"""s. Spacing of the times since lift-off at which `swing_profiles` reads every swing."""


def leg_swings(log: Mapping[str, Any]):
    """(leg, first row, end row) of every swing (contact search included), in time order."""
    sl = np.nan_to_num(np.asarray(log["swing_leg"], dtype=float), nan=-1.0)
    edges = np.flatnonzero(np.diff(sl) != 0) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(sl)]
    return [(int(sl[a]), int(a), int(b)) for a, b in zip(starts, ends) if sl[a] >= 0 and b - a >= 3]


def swing_profiles(log: Mapping[str, Any], step: float = SWING_PROFILE_STEP_S):
    """Per swing, the swing foot's vertical tracking against the time since lift-off:
    (time (n,) in s, z_err (swings, n) in m, vz_err (swings, n) in m/s), errors measured minus
    reference (`feet_pos` - `feet_des`; positive: the foot is above or rises faster than its
    reference), NaN after the swing's end. A swing runs while `swing_leg` names the leg: contact
    search and a step-up reflex's second placement included. Swings cut by the log's ends are
    left out. `log` as in `as_log`."""
    log = as_log(log)
    t = np.asarray(log["t"], dtype=float)
    swings = [(leg, a, b) for leg, a, b in leg_swings(log) if a > 0 and b < len(t)]
    if not swings:
        return np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0))
    dt = float(np.median(np.diff(t)))
    times = np.arange(0.0, max(t[b - 1] - t[a] for _, a, b in swings) + dt / 2, step)
    z_err = np.full((len(swings), len(times)), np.nan)
    vz_err = np.full_like(z_err, np.nan)
    for k, (leg, a, b) in enumerate(swings):
        z = np.asarray(log["feet_pos"])[a:b, 3 * leg + 2]
        z_des = np.asarray(log["feet_des"])[a:b, 3 * leg + 2]
        rows = np.rint(times / dt).astype(int)
        inside = rows < b - a
        z_err[k, inside] = (z - z_des)[rows[inside]]
        vz_err[k, inside] = (np.gradient(z, t[a:b]) - np.gradient(z_des, t[a:b]))[rows[inside]]
    return times, z_err, vz_err


def landing_speeds(log: Mapping[str, Any]) -> list[dict]:
    """Per touchdown: leg, kind, the foot's vertical velocity between the two logged ticks before
    the touchdown tick (m/s, negative when descending) and its peak force (as summary.json).
    `log` as in `as_log`."""
    log = as_log(log)
    t = np.asarray(log["t"], dtype=float)
    feet = np.asarray(log["feet_pos"])
    events, peaks = run_peaks(log)
    out = []
    for event, peak in zip(events, peaks):
        k = int(np.searchsorted(t, float(event["t"]) - 1e-9))
        if peak is None or k < 2:
            continue
        leg = int(event["leg"])
        vz = (feet[k - 1, 3 * leg + 2] - feet[k - 2, 3 * leg + 2]) / (t[k - 1] - t[k - 2])
        out.append({"leg": leg, "kind": str(event["kind"]), "vz": float(vz), "force": float(peak[1])})
    return out
