"""CoM planning (controller/com_plan.py) with a stand-in jerk MPC: the margin, the plan's
reference between ticks, a failed solve, and the ZMP-violation counters."""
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


def solved_plan(jerk, violation=None):
    """A stand-in MPC answer over 6 steps of 4 rows, its ZMP violation per row (m)."""
    return ok(jerk=jerk, zmp_violation=np.zeros(24) if violation is None else violation)


def test_a_solved_plan_is_followed_by_its_triple_integrator():
    jerk = np.tile([1.0, -2.0], (6, 1))
    c = plan(Solver(solved_plan(jerk)))
    c.replan(0.0, planner(SQUARE), np.zeros(3))
    x = c.reference(0.1)
    np.testing.assert_allclose(x[:, 0], [0.1 ** 3 / 6, -2 * 0.1 ** 3 / 6])
    np.testing.assert_allclose(x[:, 2], [0.1, -0.2])
    assert (c.solves, c.failures, c.slack_active, c.violation_max) == (1, 0, 0, 0.0)


def test_a_failed_solve_keeps_the_previous_plan_and_counts_one_failure():
    calls = Solver(solved_plan(np.ones((6, 2))), FAILED)
    c = plan(calls)
    c.replan(0.0, planner(SQUARE), np.zeros(3))
    c.replan(0.1, planner(SQUARE), np.array([0.05, -0.02, 0.9]))
    assert len(calls.calls) == 2  # no retry
    assert (c.solves, c.failures) == (2, 1)
    np.testing.assert_array_equal(c.jerk, 1.0)  # the previous plan is kept
    assert c.t0 == 0.0


def test_a_pushed_or_sunk_robot_is_replanned_from_where_it_is():
    """The reference ran 10 cm ahead of the robot (a push, a stall): the next plan starts within
    the anchor radius of the measured CoM, on the line toward the reference, with the
    reference's velocity and acceleration; within the radius the reference is kept as it is."""
    calls = Solver(solved_plan(np.zeros((6, 2))))
    c = plan(calls)
    c.state[:] = [[0.10, 0.2, 0.5], [0.0, -0.1, 0.0]]   # reference [pos, vel, acc] per axis
    measured = np.array([0.0, 0.0, 0.8])
    c.replan(0.0, planner(SQUARE, anchor=0.03), measured)
    x0 = calls.calls[-1]["x0"]
    np.testing.assert_allclose(x0[:, 0], [0.03, 0.0], atol=1e-12)
    np.testing.assert_array_equal(x0[:, 1:], [[0.2, 0.5], [-0.1, 0.0]])
    np.testing.assert_array_equal(c.state, x0)        # the plan now starts there
    near = plan(Solver(solved_plan(np.zeros((6, 2)))))
    near.state[:] = [[0.02, 0.2, 0.5], [0.01, -0.1, 0.0]]
    near.replan(0.0, planner(SQUARE, anchor=0.03), measured)
    np.testing.assert_array_equal(near.solver.calls[-1]["x0"], [[0.02, 0.2, 0.5], [0.01, -0.1, 0.0]])


def test_the_violation_counters_keep_the_largest_first_step_and_horizon_values():
    first = np.zeros(24)
    first[2] = 0.03       # step 0 (rows 0-3): 3 cm outside one edge
    first[13] = 0.08      # step 3: 8 cm
    later = np.zeros(24)
    later[20] = 0.05      # only beyond the first step
    tiny = np.full(24, 5e-7)  # within SLACK_ACTIVE_M: not counted as active
    c = plan(Solver(solved_plan(np.zeros((6, 2)), first), solved_plan(np.zeros((6, 2)), later),
                    solved_plan(np.zeros((6, 2)), tiny), FAILED))
    for k in range(4):
        c.replan(0.1 * k, planner(SQUARE), np.zeros(3))
    assert c.violation_max == pytest.approx(0.03)
    assert c.violation_horizon_max == pytest.approx(0.08)
    assert (c.solves, c.slack_active, c.failures) == (4, 2, 1)
    assert c.slack_active_fraction == pytest.approx(0.5)
    assert 5e-7 < com_plan.SLACK_ACTIVE_M
