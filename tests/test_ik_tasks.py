"""The IK task stack (controller/ik_tasks.py) with a stand-in IK solver: joint ranges, the
fallbacks of a failed solve, the reference model and the base pitch reference."""
from __future__ import annotations

import numpy as np
import pytest

from stand_ins import FAILED, Solver, ok, robot  # noqa: F401  (robot: a fixture)
from vsloco.controller.ik_tasks import IKTaskStack, WalkGains, ik_limits
from vsloco.controller.robots import robot_spec

N_TASK1 = robot_spec().n_task1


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
    ik = IKTaskStack(model, solver, q0, 0.005, WalkGains(reach_limit=False))  # 0.8 m: past reach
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


def test_the_reach_limit_lowers_the_body_while_a_leg_is_stretched_and_lets_it_back_up(robot):
    """A hind foot reference 0.25 m further behind puts its hip-to-ankle distance past the
    reach (at 0.6 rad of knee bend): the CoM height reference comes down, by no more than
    reach_drop_max; in the nominal stance it is the reference as given, and once the foot is
    back the lowering decays with reach_tau."""
    from vsloco.controller.ik_tasks import leg_reach
    model, q0 = robot
    g = WalkGains()
    reach, ankle_above = leg_reach(model, q0, g.reach_knee)
    model.update(q0, np.zeros(26))
    assert 0.47 < reach < 0.49 and abs(float(np.linalg.norm(model.hip_positions()[0] - model.ankle_positions()[0])) - 0.366) < 0.01
    ik = IKTaskStack(model, Solver(ok(qd=np.zeros((26, 1)))), q0, 0.005)
    feet = model.feet_positions()
    z = model.com()[2]
    assert ik.step(np.zeros((2, 3)), z, feet, np.zeros((4, 3)), feet)[1][2] == pytest.approx(z, abs=1e-12)
    far = feet.copy()
    far[2, 0] -= 0.25
    for _ in range(40):
        _, com_ref = ik.step(np.zeros((2, 3)), z, far, np.zeros((4, 3)), far)
    assert z - g.reach_drop_max - 1e-9 <= com_ref[2] < z - 0.02
    low = com_ref[2]
    for _ in range(int(g.reach_tau / 0.005)):   # one time constant back in the stance
        _, com_ref = ik.step(np.zeros((2, 3)), z, feet, np.zeros((4, 3)), feet)
    assert low < com_ref[2] < z and (z - com_ref[2]) == pytest.approx((z - low) * np.exp(-1), rel=0.1)
