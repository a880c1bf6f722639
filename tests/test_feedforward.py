"""The walk's feedforward (controller/feedforward.py) with stand-in solvers: the force QP's
fallback, and Eq. 18 in place of Eq. 6 with Eq. 6 as its fallback."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from stand_ins import FAILED, Solver, ok
from vsloco.controller.feedforward import ForceFeedforward, VariableFeedforward, force_inputs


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
