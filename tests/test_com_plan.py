"""CoM planning (controller/com_plan.py) with a stand-in jerk MPC: the margin, the plan's
reference between ticks, the retries in turn and what they count."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from stand_ins import FAILED, Solver, ok
from vsloco.controller import com_plan
from vsloco.controller.com_plan import CoMPlan


SQUARE = np.array([[0.3, 0.2], [0.3, -0.2], [-0.3, 0.2], [-0.3, -0.2]])
THIN = np.array([[0.3, 0.01], [-0.3, 0.01], [0.0, -0.01]])   # centroid 1.3 cm from its edges at most


def planner(support, margin=0.02, anchor=np.inf):
    """A stand-in planner with the same support polygon at every MPC step."""
    return SimpleNamespace(p=SimpleNamespace(polygon_margin=margin, com_anchor_radius=anchor),
                           horizon_support=lambda t, dt, n: [(support, SQUARE, support.mean(axis=0))] * n)


def plan(solver, n=6):
    return CoMPlan(solver, np.zeros(2), 0.8, np.zeros(2), dt=0.1, horizon=n, halfplanes=4)


def test_the_margin_shrinks_each_polygon_by_at_most_half_its_depth():
    args = plan(Solver(FAILED)).inputs(0.0, planner(SQUARE))
    b = args["polygon_b"][:4]
    # the square's edges are 0.2 and 0.3 m from its centre: each moves in by the 2 cm margin
    np.testing.assert_allclose(np.sort(b), [0.18, 0.18, 0.28, 0.28], rtol=1e-12)
    assert args["margin"] == 0.0  # applied here, per polygon

    def depth(margin):
        args = plan(Solver(FAILED)).inputs(0.0, planner(THIN, margin))
        a, b = args["polygon_a"][:4], args["polygon_b"][:4]
        edges = np.any(a != 0.0, axis=1)
        return np.min(b[edges] - a[edges] @ THIN.mean(axis=0))
    assert 0.0 < depth(0.0) < 0.02
    assert depth(0.02) == pytest.approx(0.5 * depth(0.0), rel=1e-9)  # a thin triangle keeps half


def test_a_solved_plan_is_followed_by_its_triple_integrator():
    jerk = np.tile([1.0, -2.0], (6, 1))
    c = plan(Solver(ok(jerk=jerk)))
    c.replan(0.0, planner(SQUARE), np.zeros(3))
    x = c.reference(0.1)
    np.testing.assert_allclose(x[:, 0], [0.1 ** 3 / 6, -2 * 0.1 ** 3 / 6])
    np.testing.assert_allclose(x[:, 2], [0.1, -0.2])
    assert (c.retries, c.failures) == (0, 0)


def test_retries_grow_the_polygons_then_reanchor_then_drop_later_polygons():
    calls = Solver(FAILED)
    c = plan(calls)
    c.jerk[:] = 1.0
    c.replan(0.5, planner(SQUARE), np.array([0.05, -0.02, 0.9]))
    base = calls.calls[0]
    edges = np.any(base["polygon_a"] != 0.0, axis=1)
    grows = [float(np.max(k["polygon_b"][edges] - base["polygon_b"][edges])) for k in calls.calls[1:]]
    n_grow = len(com_plan.RETRY_GROWTH)
    np.testing.assert_allclose(grows[:n_grow], com_plan.RETRY_GROWTH)
    np.testing.assert_allclose(grows[n_grow:2 * n_grow + 1], (0.0, *com_plan.RETRY_GROWTH))
    at_rest = np.array([[0.05, 0.0, 0.0], [-0.02, 0.0, 0.0]])
    for k in calls.calls[n_grow + 1:2 * n_grow + 2]:
        np.testing.assert_array_equal(k["x0"], at_rest)
    dropped = [int(np.sum(np.any(k["polygon_a"] != 0.0, axis=1))) for k in calls.calls[2 * n_grow + 2:]]
    assert dropped == [3 * 4, 2 * 4, 1 * 4]  # half, a third, a sixth of the 6 polygons kept
    assert c.retries == len(calls.calls) - 1 and c.failures == 1 and c.reanchors == 0
    np.testing.assert_array_equal(c.jerk, 1.0)  # the previous plan is kept


def test_an_accepted_reanchor_is_counted_with_its_growth():
    n_grow = len(com_plan.RETRY_GROWTH)
    c = plan(Solver(*[FAILED] * (n_grow + 2), ok(jerk=np.zeros((6, 2)))))
    c.replan(0.0, planner(SQUARE), np.array([0.05, -0.02, 0.9]))
    assert (c.retries, c.reanchors, c.failures) == (n_grow + 2, 1, 0)
    assert c.growth_max == com_plan.RETRY_GROWTH[0]
    np.testing.assert_array_equal(c.state[:, 0], [0.05, -0.02])


def test_a_pushed_or_sunk_robot_is_replanned_from_where_it_is():
    """The reference ran 10 cm ahead of the robot (a push, a stall): the next plan starts within
    the anchor radius of the measured CoM, on the line toward the reference, with the
    reference's velocity and acceleration; within the radius the reference is kept as it is."""
    calls = Solver(ok(jerk=np.zeros((6, 2))))
    c = plan(calls)
    c.state[:] = [[0.10, 0.2, 0.5], [0.0, -0.1, 0.0]]   # reference [pos, vel, acc] per axis
    measured = np.array([0.0, 0.0, 0.8])
    c.replan(0.0, planner(SQUARE, anchor=0.03), measured)
    x0 = calls.calls[-1]["x0"]
    np.testing.assert_allclose(x0[:, 0], [0.03, 0.0], atol=1e-12)
    np.testing.assert_array_equal(x0[:, 1:], [[0.2, 0.5], [-0.1, 0.0]])
    np.testing.assert_array_equal(c.state, x0)        # the plan now starts there
    near = plan(Solver(ok(jerk=np.zeros((6, 2)))))
    near.state[:] = [[0.02, 0.2, 0.5], [0.01, -0.1, 0.0]]
    near.replan(0.0, planner(SQUARE, anchor=0.03), measured)
    np.testing.assert_array_equal(near.solver.calls[-1]["x0"], [[0.02, 0.2, 0.5], [0.01, -0.1, 0.0]])
