"""Two closed-loop runs compared channel by channel: a numerical change (a closed form, a C kernel,
another CPU or BLAS build) keeps the discrete channels and stays within a tolerance elsewhere."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vsloco.sim import runner
from vsloco.sim.config import RunConfig

DISCRETE = ("contact", "phase", "swing_leg", "solver_failures", "t", "kc_z_des", "kd")
"""Channels that must be equal: contact flags, planner phases, counters, time, set-points."""


def walk_log(tmp_path, name: str, duration: float) -> dict:
    """The log channels of a variable-mode walk up the steps of `duration` s, run into tmp_path/name."""
    runner.run(RunConfig(scenario="walk", terrain="steps", duration=duration, mode="variable"), tmp_path / name,
               progress=False)
    with np.load(tmp_path / name / "log.npz") as data:
        return {k: data[k] for k in data.files if k not in ("meta", "schema")}


def scale(channel: np.ndarray) -> float:
    """A channel's scale in its own unit: its largest magnitude, at least 1."""
    finite = np.abs(channel[np.isfinite(channel)])
    return max(float(finite.max()) if finite.size else 0.0, 1.0)


def channel_difference(new: np.ndarray, old: np.ndarray) -> float:
    """The largest |new - old| over `scale(old)`; inf where a NaN is not matched by a NaN."""
    if not np.array_equal(np.isnan(new), np.isnan(old)):
        return float("inf")
    both = ~np.isnan(old)
    return float(np.max(np.abs(new[both] - old[both]), initial=0.0)) / scale(old)


def _discrete_mismatch(new: np.ndarray, old: np.ndarray) -> str:
    rows = np.flatnonzero(np.any((new != old).reshape(len(old), -1), axis=1))
    return f"differs at {len(rows)} of {len(old)} rows, first at row {rows[0]}"


def assert_walks_agree(new: Mapping, old: Mapping, rel: float = 1e-6, *,
                       tolerances: Mapping[str, float] | None = None, must_differ: bool = True,
                       hint: str = "") -> None:
    """Same channels and shapes; DISCRETE equal; every other channel within its tolerance (in
    `tolerances`, else `rel`) times its scale (the default 1e-6: DAQP's tolerances are 1e-6 and
    finer, and two paths' walks differ by round-off, grown). One failure message lists every channel out of
    tolerance with its difference, then `hint`. With `must_differ`, the two logs must differ
    somewhere (both paths ran)."""
    assert sorted(new) == sorted(old), f"channels differ: {sorted(set(new) ^ set(old))}. {hint}"
    if must_differ:
        assert not all(np.array_equal(new[k], old[k]) for k in new)  # the two paths did run
    failures = []
    for name in sorted(old):
        a, b = np.asarray(new[name], dtype=float), np.asarray(old[name], dtype=float)
        if a.shape != b.shape:
            failures.append(f"{name}: shape {a.shape}, expected {b.shape}")
        elif name in DISCRETE:
            if not np.array_equal(a, b, equal_nan=True):
                failures.append(f"{name} (discrete): {_discrete_mismatch(a, b)}")
        else:
            allowed = (tolerances or {}).get(name, rel)
            diff = channel_difference(a, b)
            if not diff <= allowed:
                failures.append(f"{name}: max |diff| = {diff:.3g} of its scale {scale(b):.4g}, allowed {allowed:.0e}")
    assert not failures, "\n  ".join(["channels out of tolerance:", *failures, hint])
