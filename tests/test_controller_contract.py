"""The Controller contract (controller/command.py): the runner reads a controller only
through it, the stand and the walk keep it, and the walk composes its parts into one command."""
from __future__ import annotations

import numpy as np
import pytest

from stand_ins import Solver, ok, robot  # noqa: F401  (robot: a fixture)


def test_the_runner_reads_the_controller_only_through_its_report(tmp_path, monkeypatch):
    pytest.importorskip("dartpy")
    from vsloco.controller.command import Report
    from vsloco.controller.stand import StandController
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig

    class Reporting(StandController):
        def report(self):
            return Report(summary={"solver_failures": 3, "solver_failures_by_name": {"x": 3},
                                   "mpc_zmp_violation_max_m": 0.05, "mpc_zmp_violation_horizon_max_m": 0.07,
                                   "mpc_slack_active_fraction": 0.25})
    monkeypatch.setattr(runner, "StandController", Reporting)
    summary = runner.run(RunConfig(scenario="stand", duration=0.05), tmp_path, progress=False)
    assert (summary["solver_failures"], summary["mpc_slack_active_fraction"]) == (3, 0.25)
    assert summary["solver_failures_by_name"] == {"x": 3} and summary["mpc_zmp_violation_max_m"] == 0.05
    assert summary["mpc_zmp_violation_horizon_max_m"] == 0.07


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
    solvers = {"jerk_mpc": Solver(ok(jerk=np.zeros((60, 2)), zmp_violation=np.zeros(240))),
               "ik_cascade": Solver(ok(qd=np.zeros((26, 1)))),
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
    assert (report.summary["mpc_zmp_violation_max_m"], report.summary["mpc_slack_active_fraction"]) == (0.0, 0.0)
    assert set(report.summary["solver_failures_by_name"]) == ({"jerk_mpc", "ik_cascade", "force_qp"}
                                                              | ({"stiffness_qp"} if mode == "variable" else set()))
