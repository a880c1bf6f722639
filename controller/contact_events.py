"""The walk's contact-driven events: the planner's touchdowns (Sec. 2.2) and the end of the walk.

Each control tick hands the estimated contact state to the planner (`CrawlPlanner.step`); a new
touchdown re-syncs the IK's internal model with the measured configuration (Sec. 2.1.1). The
walk is finished once the planner has reached its goal and the robot had `settle` seconds to
come to rest.
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.planner import CrawlPlanner


class ContactEvents:
    """Touchdown detection and the walk's end, over one `CrawlPlanner`."""

    def __init__(self, planner: CrawlPlanner, settle: float = 1.0) -> None:
        self.planner = planner
        self.settle = settle
        """s. Time the robot is given to come to rest after the planner is done."""
        self._n_touchdowns = 0
        self._done_t: float | None = None

    def step(self, t: float, contact: np.ndarray, measured_feet: np.ndarray, base_x: float,
             com_xy: np.ndarray | None = None) -> bool:
        """Advance the planner on the estimated contacts (and the measured CoM, for its lift
        guard); True on a new touchdown."""
        self.planner.step(t, contact, measured_feet, base_x=base_x, com_xy=com_xy)
        n = len(self.planner.touchdowns)
        new = n != self._n_touchdowns
        self._n_touchdowns = n
        return new

    def finished(self, t: float) -> bool:
        """The planner reached its goal and the robot had `settle` seconds to come to rest."""
        if not self.planner.done():
            return False
        if self._done_t is None:
            self._done_t = t
        return t - self._done_t >= self.settle

    def touchdowns(self) -> list[dict]:
        """Touchdowns as plain data: t [s], leg (0 LF, 1 RF, 2 LB, 3 RB), kind (early, nominal,
        late, blind, step-up: a reflex's first contact, abort: an aborted swing's landing) and
        the foothold taken (world, m)."""
        return [{"t": e["t"], "leg": int(e["leg"]), "kind": e["kind"], "pos": np.asarray(e["pos"]).tolist()}
                for e in self.planner.touchdowns]
