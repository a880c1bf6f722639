"""The walk controller's parts, each with stand-in solvers: the CoM planning and its retries
(controller/com_plan.py), the IK task stack (ik_tasks.py), the feedforward (feedforward.py),
the contact-driven events (contact_events.py), and the Controller contract (command.py)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vsloco.controller import com_plan
from vsloco.controller.com_plan import CoMPlan
from vsloco.controller.contact_events import ContactEvents
from vsloco.controller.feedforward import ForceFeedforward, VariableFeedforward, force_inputs
from vsloco.controller.ik_tasks import N_TASK1, IKTaskStack, WalkGains, ik_limits


class Solver:
    """Answers each call with the next of `answers` (the last one repeated); keeps the inputs."""

    def __init__(self, *answers):
        self.answers, self.calls = list(answers), []

    def __call__(self, **inputs):
        self.calls.append(inputs)
        return self.answers[min(len(self.calls), len(self.answers)) - 1]


def ok(**outputs):
    return {"success": np.array([[1.0]]), **{k: np.asarray(v, float) for k, v in outputs.items()}}


FAILED = {"success": np.array([[0.0]])}


# -- CoM planning --------------------------------------------------------------------------------

SQUARE = np.array([[0.3, 0.2], [0.3, -0.2], [-0.3, 0.2], [-0.3, -0.2]])
THIN = np.array([[0.3, 0.01], [-0.3, 0.01], [0.0, -0.01]])   # centroid 1.3 cm from its edges at most


def planner(support, margin=0.02):
    """A stand-in planner with the same support polygon at every MPC step."""
    return SimpleNamespace(p=SimpleNamespace(polygon_margin=margin),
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


# -- IK task stack -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def robot():
    from vsloco.controller.model import RobotModel
    from vsloco.controller.params import ControllerParams
    from vsloco.controller.stance import nominal_stance
    model = RobotModel()
    c = ControllerParams()
    return model, nominal_stance(model, c.stand_height, feet_xy=c.stance_feet_xy())


def test_ik_limits_keep_knees_bent_on_their_own_side(robot):
    model, q0 = robot
    g = WalkGains()
    lo, hi = ik_limits(model, q0, g)
    for leg in range(4):
        knee = leg * 5 + 2
        if q0[7 + knee] > 0:
            assert lo[knee] == max(model.q_min[knee], g.knee_min_bend)
        else:
            assert hi[knee] == min(model.q_max[knee], -g.knee_min_bend)
        assert hi[leg * 5] <= g.hip_yaw_max and lo[leg * 5 + 4] >= -g.ankle_yaw_max


def test_a_failed_ik_solve_falls_back_to_level_one_then_to_holding(robot):
    model, q0 = robot
    qd1 = np.full((26, 1), 0.01)
    out_level1 = {"success": np.array([[0.0]]), "success1": np.array([[1.0]]), "qd1": qd1, "qd": qd1 * np.nan}
    out_none = {"success": np.array([[0.0]]), "success1": np.array([[0.0]]), "qd1": qd1, "qd": qd1}
    ik = IKTaskStack(model, Solver(out_level1, out_none, None), q0, 0.005)
    np.testing.assert_array_equal(ik.velocity(out_level1), qd1.ravel())
    np.testing.assert_array_equal(ik.velocity(out_none), np.zeros(26))
    np.testing.assert_array_equal(ik.velocity(None), np.zeros(26))
    assert ik.failures == 3
    assert ik.velocity(ok(qd=qd1)) is not None and ik.failures == 3


def test_an_ik_step_integrates_the_reference_model_and_resync_replaces_it(robot):
    model, q0 = robot
    qd = np.zeros((26, 1))
    qd[0] = 0.2  # base x velocity
    solver = Solver(ok(qd=qd))
    ik = IKTaskStack(model, solver, q0, 0.005)
    com = np.zeros((2, 3))
    feet = model.feet_positions()
    qd_out, com_ref = ik.step(com, 0.8, feet, np.zeros((4, 3)), feet)
    assert ik.q_ref[0] == pytest.approx(q0[0] + 0.001) and com_ref[2] == 0.8
    call = solver.calls[0]
    assert call["J1"].shape == (N_TASK1, 26) and call["J2"].shape == (20, 26)
    q = q0.copy()
    q[0] += 0.3
    ik.resync(q)
    np.testing.assert_array_equal(ik.q_ref, q)
    q[0] += 1.0
    assert ik.q_ref[0] == pytest.approx(q0[0] + 0.3)  # a copy, not the caller's array


def test_the_base_pitch_reference_follows_the_footholds_slope(robot):
    model, q0 = robot
    ik = IKTaskStack(model, Solver(FAILED), q0, 0.005, WalkGains(terrain_pitch_tau=0.5))
    feet = model.feet_positions()
    feet[:2, 2] += 0.1  # front feet 10 cm higher: nose up (negative pitch)
    for _ in range(1000):
        R = ik.base_rotation_ref(feet)
    slope = np.arctan2(0.1, feet[:2, 0].mean() - feet[2:, 0].mean())
    assert ik.base_pitch_ref == pytest.approx(-slope, rel=1e-3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


# -- feedforward ---------------------------------------------------------------------------------

def _inputs():
    return force_inputs(100.0, np.zeros((4, 3)), np.zeros(3), np.array([0.1, -0.1]), np.array([1, 1, 0, 1]))


def test_force_inputs_carry_the_planar_com_acceleration_and_mask():
    inp = _inputs()
    np.testing.assert_array_equal(inp["com_acc_des"], [0.1, -0.1, 0.0])
    np.testing.assert_array_equal(inp["contact_mask"], [1.0, 1.0, 0.0, 1.0])


def test_a_failed_force_solve_keeps_the_last_good_forces():
    f0, f1 = np.full(12, 1.0), np.arange(12.0)
    ff = ForceFeedforward(Solver(ok(f_contact=f1), FAILED, None), f0, np.ones(20), list(range(1, 13)))
    np.testing.assert_array_equal(ff.forces(_inputs(), np.zeros((12, 20))), f1)
    np.testing.assert_array_equal(ff.forces(_inputs(), np.zeros((12, 20))), f1)
    np.testing.assert_array_equal(ff.forces(_inputs(), np.zeros((12, 20))), f1)
    assert ff.failures_by_name() == {"force_qp": 2}


def test_variable_feedforward_falls_back_to_the_force_qp_and_sets_only_pitch_gains():
    pitch = np.array([leg * 5 + j for leg in range(4) for j in (1, 2, 3)])
    stiffness = SimpleNamespace(pitch=pitch, calls=[])

    def step(*args):
        stiffness.calls.append(args)
        failed = len(stiffness.calls) == 2
        return SimpleNamespace(failed=failed, f=None if failed else np.full(12, 7.0), kp=np.full(12, 900.0),
                               extra={"kc_z": np.ones(4)})
    stiffness.step = step
    force = ForceFeedforward(Solver(ok(f_contact=np.full(12, 3.0))), np.zeros(12), np.ones(20), pitch)
    base = np.full(20, 50.0)
    vf = VariableFeedforward(stiffness, force, base)
    extra = {}
    f, kp = vf.step(_inputs(), np.zeros((12, 20)), np.zeros(20), np.eye(26), np.zeros(12), np.zeros(12), 2, 0.7, extra)
    np.testing.assert_array_equal(f, 7.0)
    assert force.f_last is f  # the force QP's fallback starts from Eq. 18's forces
    np.testing.assert_array_equal(kp[pitch], 900.0)
    np.testing.assert_array_equal(np.delete(kp, pitch), 50.0)
    np.testing.assert_array_equal(base, 50.0)  # the fixed gains are not changed in place
    assert stiffness.calls[0][-2:] == (2, 0.7) and "kc_z" in extra
    f, _ = vf.step(_inputs(), np.zeros((12, 20)), np.zeros(20), np.eye(26), np.zeros(12), np.zeros(12), -1, 0.0, {})
    np.testing.assert_array_equal(f, 3.0)
    assert vf.failures_by_name() == {"force_qp": 0, "stiffness_qp": 1}


# -- contact-driven events -----------------------------------------------------------------------

class FakePlanner:
    def __init__(self):
        self.touchdowns, self.is_done, self.steps = [], False, []

    def step(self, t, contact, feet, base_x):
        self.steps.append((t, base_x))

    def done(self):
        return self.is_done


def test_a_new_touchdown_is_reported_once():
    p = FakePlanner()
    events = ContactEvents(p)
    assert events.step(0.0, np.ones(4), np.zeros((4, 3)), 0.1) is False
    p.touchdowns.append({"t": 0.4, "leg": np.int64(2), "kind": "late", "pos": np.array([0.1, 0.2, 0.0])})
    assert events.step(0.4, np.ones(4), np.zeros((4, 3)), 0.1) is True
    assert events.step(0.405, np.ones(4), np.zeros((4, 3)), 0.1) is False
    assert events.touchdowns() == [{"t": 0.4, "leg": 2, "kind": "late", "pos": [0.1, 0.2, 0.0]}]
    assert p.steps[-1] == (0.405, 0.1)


def test_the_walk_finishes_a_settle_time_after_the_planner():
    p = FakePlanner()
    events = ContactEvents(p, settle=1.0)
    assert not events.finished(5.0)
    p.is_done = True
    assert not events.finished(6.0) and not events.finished(6.99) and events.finished(7.0)


# -- the Controller contract ---------------------------------------------------------------------

def test_the_runner_reads_the_controller_only_through_its_report(tmp_path, monkeypatch):
    pytest.importorskip("dartpy")
    from vsloco.controller.command import Report
    from vsloco.controller.stand import StandController
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig

    class Reporting(StandController):
        def report(self):
            return Report(summary={"solver_failures": 3, "solver_failures_by_name": {"x": 3}, "mpc_retries": 5,
                                   "mpc_reanchors": 1, "mpc_polygon_growth_max_m": 0.05})
    monkeypatch.setattr(runner, "StandController", Reporting)
    summary = runner.run(RunConfig(scenario="stand", duration=0.05), tmp_path, progress=False)
    assert (summary["solver_failures"], summary["mpc_retries"], summary["mpc_reanchors"]) == (3, 5, 1)
    assert summary["solver_failures_by_name"] == {"x": 3} and summary["mpc_polygon_growth_max_m"] == 0.05


def test_the_stand_controller_keeps_the_controller_contract(robot):
    from vsloco.controller.command import Controller
    from vsloco.controller.params import ControllerParams
    from vsloco.controller.stand import StandController
    model, q0 = robot
    stand = StandController(model, ControllerParams(), q0)
    assert isinstance(stand, Controller)
    report = stand.report()
    assert report.summary["solver_failures"] == 0 and report.touchdowns == [] and report.solvers == {}


@pytest.mark.parametrize("mode", ["high", "variable"])
def test_the_walk_composes_its_parts_into_one_command(robot, mode):
    from vsloco.controller.command import Controller, least_squares_forces
    from vsloco.controller.params import ControllerParams
    from vsloco.controller.planner import PlannerParams
    from vsloco.controller.variable_stiffness import shared_params
    from vsloco.controller.walk import WalkController
    from vsloco.formulations import force_qp, jerk_mpc, stiffness_qp
    model, q0 = robot
    ctrl = ControllerParams()
    model.update(q0, np.zeros(26))
    f_ls = least_squares_forces(model)
    kp = np.tile(ctrl.gains.kp_high, 4)
    solvers = {"jerk_mpc": Solver(ok(jerk=np.zeros((60, 2)))), "ik_cascade": Solver(ok(qd=np.zeros((26, 1)))),
               "force_qp": Solver(ok(f_contact=f_ls)),
               "stiffness_qp": Solver(ok(f_contact=f_ls, kp_dot=np.zeros(12), kp_pitch=kp,
                                         tau_limit_slack=np.zeros(12)))}
    sqp = shared_params(stiffness_qp.Params(), force_qp.Params(), ctrl)
    walk = WalkController(model, ctrl, PlannerParams(), q0, mode, solvers, goal_x=1.0,
                          mpc_params=jerk_mpc.Params(), stiffness_params=sqp)
    assert isinstance(walk, Controller)
    walk.planner_tick(0.0)
    cmd = walk.tick(0.0, q0, np.zeros(26), np.ones(4, dtype=bool))
    model.update(q0, np.zeros(26))
    expected = model.nonlinear_effects()[6:] - model.contact_jacobian()[:, 6:].T @ f_ls
    np.testing.assert_allclose(cmd.tau_ff, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(cmd.q_des, q0[7:])  # zero IK velocity: the reference stays
    assert set(cmd.extra) <= set(walk.LOG_CHANNELS) and "kc_z" in cmd.extra
    assert ("e_tank" in walk.LOG_CHANNELS) == (mode == "variable")
    report = walk.report()
    assert report.summary["solver_failures"] == 0 and report.goal_x == 1.0
    assert set(report.summary["solver_failures_by_name"]) == ({"jerk_mpc", "ik_cascade", "force_qp"}
                                                              | ({"stiffness_qp"} if mode == "variable" else set()))
