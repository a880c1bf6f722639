"""Stance footholds that follow the feet (our addition to Sec. 2.1.1, `planner.foothold_tracking`).

The paper's planner takes a foothold once, at touchdown. A blind wheel can touch down on the
corner of a step down and roll off it later, or sink: the planner's foothold is then stale, the
IK keeps that leg short (its stance target is the old foothold), the body rolls onto the
diagonal pair, and a support foot unloads. This part watches every stance foot at the control
rate:

- a stance foot is *settled* when it has contact and has stayed within `SETTLE_RADIUS_M` of one
  point for `settle_time` seconds;
- a settled stance foot more than `foothold_drift` from its foothold gets the measured position
  as its new foothold (a *re-sync*): the IK's stance target, the body's height (the mean of the
  footholds) and pitch (front against back footholds) follow it;
- a stance foot that has lost its contact for `support_loss_time` while no swing is under way
  searches downward (its foothold lowered at `abort_speed`: a wheel that rolled off a corner
  leaves the body tipping onto its diagonal within a second, at most `stance_search_depth`
  below where it was), so the leg pushes down until it carries load again, and is re-synced once
  settled;
- the next swing does not start while a support foot is unsettled or searching (the planner
  asks `ready`), at most `support_wait` longer than the all-stance phase.

The swing leg is not watched: its foothold is the planner's swing target until its touchdown.
"""
from __future__ import annotations

import numpy as np

SETTLE_RADIUS_M = 0.005
"""m. A foot that stays within this distance of one point for `settle_time` is settled (the
measured contact point of a loaded wheel at rest moves by well under a millimetre a tick)."""


class StanceFootholds:
    """Re-syncs the planner's stance footholds with settled feet (module docstring). `feet` is
    the planner's foothold array (4 x 3), modified in place; `params` the PlannerParams.

    The per-foot state is kept in Python lists: this runs every control tick on four feet,
    where numpy's per-call overhead would cost more than the arithmetic."""

    def __init__(self, params, feet: np.ndarray) -> None:
        self.p = params
        self.feet = feet
        n = len(feet)
        self._anchor: list[list[float]] = np.array(feet, dtype=float).tolist()  # per foot, the point it has stayed near
        self._anchor_t = [0.0] * n                  # since when
        self._lost_t: list[float | None] = [None] * n       # since when a stance foot has had no contact
        self._search_from: list[float | None] = [None] * n  # foothold z where a stance search began
        self.events: list[dict] = []
        """Re-syncs: t [s], leg, kind ("resync" or "search"), the new foothold (world, m), and
        its change (m)."""

    def counts(self) -> dict:
        """Summary entries: re-syncs of settled feet and stance searches that found the ground."""
        kinds = [e["kind"] for e in self.events]
        return {"foothold_resyncs": kinds.count("resync"), "stance_searches": kinds.count("search")}

    def settled(self, leg: int, t: float, contact: bool) -> bool:
        return bool(contact) and t - self._anchor_t[leg] >= self.p.settle_time - 1e-9

    def searching(self, leg: int) -> bool:
        return self._search_from[leg] is not None

    def ready(self, legs, t: float, contact: np.ndarray) -> bool:
        """Every leg of `legs` settled on its foothold and none searching: a swing may start."""
        return all(self.settled(i, t, contact[i]) and not self.searching(i) for i in legs)

    def restart(self, leg: int, t: float, foot: np.ndarray) -> None:
        """A touchdown of `leg` at `foot`: its settling starts over from there."""
        self._anchor[leg], self._anchor_t[leg] = [float(c) for c in foot], t
        self._lost_t[leg], self._search_from[leg] = None, None

    def update(self, t: float, dt: float, contact: np.ndarray, measured: np.ndarray, swing_leg: int) -> None:
        """One control tick: settle, re-sync and search every stance foot (module docstring)."""
        settle_r2 = SETTLE_RADIUS_M * SETTLE_RADIUS_M
        for leg, (foot, anchor, touching) in enumerate(zip(np.asarray(measured).tolist(), self._anchor,
                                                                np.asarray(contact).tolist())):
            if leg == swing_leg:
                continue
            dx, dy, dz = foot[0] - anchor[0], foot[1] - anchor[1], foot[2] - anchor[2]
            if dx * dx + dy * dy + dz * dz > settle_r2:
                self._anchor[leg], self._anchor_t[leg] = foot, t
            if touching:
                self._lost_t[leg] = None
                if self.settled(leg, t, True):
                    self._resync(t, leg, foot)
            elif swing_leg < 0:
                self._search(t, dt, leg)

    def _resync(self, t: float, leg: int, foot: list[float]) -> None:
        searched = self.searching(leg)
        self._search_from[leg] = None
        old = self.feet[leg].tolist()
        change = [foot[0] - old[0], foot[1] - old[1], foot[2] - old[2]]
        drift = self.p.foothold_drift
        if searched or change[0] * change[0] + change[1] * change[1] + change[2] * change[2] > drift * drift:
            self.feet[leg] = foot
            self.events.append({"t": t, "leg": leg, "kind": "search" if searched else "resync",
                                "pos": list(foot), "change": change})

    def _search(self, t: float, dt: float, leg: int) -> None:
        if self._lost_t[leg] is None:
            self._lost_t[leg] = t
        if t - self._lost_t[leg] < self.p.support_loss_time - 1e-9:
            return
        if self._search_from[leg] is None:
            self._search_from[leg] = float(self.feet[leg, 2])
        floor = self._search_from[leg] - self.p.stance_search_depth
        self.feet[leg, 2] = max(self.feet[leg, 2] - self.p.abort_speed * dt, floor)
