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
    the planner's foothold array (4 x 3), modified in place; `params` the PlannerParams."""

    def __init__(self, params, feet: np.ndarray) -> None:
        self.p = params
        self.feet = feet
        self._anchor = np.array(feet, dtype=float)  # per foot, the point it has stayed near
        self._anchor_t = np.zeros(len(feet))        # since when
        self._lost_t = np.full(len(feet), np.nan)   # since when a stance foot has had no contact
        self._search_from = np.full(len(feet), np.nan)  # foothold z where a stance search began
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
        return not np.isnan(self._search_from[leg])

    def ready(self, legs, t: float, contact: np.ndarray) -> bool:
        """Every leg of `legs` settled on its foothold and none searching: a swing may start."""
        return all(self.settled(i, t, contact[i]) and not self.searching(i) for i in legs)

    def restart(self, leg: int, t: float, foot: np.ndarray) -> None:
        """A touchdown of `leg` at `foot`: its settling starts over from there."""
        self._anchor[leg], self._anchor_t[leg] = foot, t
        self._lost_t[leg], self._search_from[leg] = np.nan, np.nan

    def update(self, t: float, dt: float, contact: np.ndarray, measured: np.ndarray, swing_leg: int) -> None:
        """One control tick: settle, re-sync and search every stance foot (module docstring)."""
        moved = np.linalg.norm(measured - self._anchor, axis=1) > SETTLE_RADIUS_M
        for leg in range(len(self.feet)):
            if leg == swing_leg:
                continue
            foot = measured[leg]
            if moved[leg]:
                self._anchor[leg], self._anchor_t[leg] = foot, t
            if contact[leg]:
                self._lost_t[leg] = np.nan
                if self.settled(leg, t, True):
                    self._resync(t, leg, foot)
            elif swing_leg < 0:
                self._search(t, dt, leg)

    def _resync(self, t: float, leg: int, foot: np.ndarray) -> None:
        change = foot - self.feet[leg]
        searched = self.searching(leg)
        if searched or np.linalg.norm(change) > self.p.foothold_drift:
            self.feet[leg] = foot
            self.events.append({"t": t, "leg": leg, "kind": "search" if searched else "resync",
                                "pos": foot.tolist(), "change": change.tolist()})
        self._search_from[leg] = np.nan

    def _search(self, t: float, dt: float, leg: int) -> None:
        if np.isnan(self._lost_t[leg]):
            self._lost_t[leg] = t
        if t - self._lost_t[leg] < self.p.support_loss_time - 1e-9:
            return
        if not self.searching(leg):
            self._search_from[leg] = self.feet[leg, 2]
        floor = self._search_from[leg] - self.p.stance_search_depth
        self.feet[leg, 2] = max(self.feet[leg, 2] - self.p.abort_speed * dt, floor)
