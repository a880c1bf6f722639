"""The walk's contact-driven events (controller/contact_events.py) over a stand-in planner."""
from __future__ import annotations

import numpy as np

from vsloco.controller.contact_events import ContactEvents


class FakePlanner:
    def __init__(self):
        self.touchdowns, self.is_done, self.steps = [], False, []

    def step(self, t, contact, feet, base_x, com_xy=None):
        self.steps.append((t, base_x, None if com_xy is None else tuple(com_xy)))

    def done(self):
        return self.is_done


def test_a_new_touchdown_is_reported_once():
    p = FakePlanner()
    events = ContactEvents(p)
    assert events.step(0.0, np.ones(4), np.zeros((4, 3)), 0.1) is False
    p.touchdowns.append({"t": 0.4, "leg": np.int64(2), "kind": "late", "pos": np.array([0.1, 0.2, 0.0])})
    assert events.step(0.4, np.ones(4), np.zeros((4, 3)), 0.1) is True
    assert events.step(0.405, np.ones(4), np.zeros((4, 3)), 0.1, com_xy=np.array([0.3, -0.1])) is False
    assert events.touchdowns() == [{"t": 0.4, "leg": 2, "kind": "late", "pos": [0.1, 0.2, 0.0]}]
    assert p.steps[-2] == (0.4, 0.1, None)
    assert p.steps[-1] == (0.405, 0.1, (0.3, -0.1))  # the measured CoM reaches the planner (lift guard)


def test_the_walk_finishes_a_settle_time_after_the_planner():
    p = FakePlanner()
    events = ContactEvents(p, settle=1.0)
    assert not events.finished(5.0)
    p.is_done = True
    assert not events.finished(6.0) and not events.finished(6.99) and events.finished(7.0)
