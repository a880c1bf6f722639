"""The compliant step's C kernel (`sim.physics_native`) against DART: its forward kinematics
gives the wheels' centres and spatial velocities DART gives, its generalized forces are DART's
contact-point Jacobians transposed times the forces, a step with it is a step with DART's
external forces up to round-off, and a closed-loop walk with it is the walk without it up to
round-off."""
import dartpy as dart
import numpy as np
import pytest

from vsloco.formulations import native
from vsloco.sim import runner
from vsloco.sim.config import RunConfig
from vsloco.sim.terrain import get_terrain
from vsloco.sim.world import World
from walk_compare import assert_walks_agree, walk_log

WORLD = dart.dynamics.Frame.World()


def _world():
    w = World(get_terrain("steps"))
    if w.physics is None:
        pytest.skip("no C compiler: the Python path serves")
    return w


def _random_states(skel, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = skel.getPositionLowerLimits(), skel.getPositionUpperLimits()
    for k in range(n):
        pos = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
        # the base's rotation vector; DART's exp map switches formulas below 1e-3 rad
        pos[0:3] = rng.normal(0.0, 1.0, 3) * (1e-4 if k % 3 == 0 else 1.0)
        pos[3:6] = rng.normal(0.0, 1.0, 3)
        yield pos, rng.normal(0.0, 2.0, 26), rng


def test_foot_origins_and_velocities_are_dart_s():
    w = _world()
    ph = w.physics
    for pos, vel, _ in _random_states(w.skel, 30, 1):
        w.skel.setPositions(pos)
        w.skel.setVelocities(vel)
        ph.fk(pos, vel)
        for i, wheel in enumerate(w.feet):
            np.testing.assert_allclose(ph.centres[i], wheel.getTransform().translation(), rtol=0, atol=1e-12)
            np.testing.assert_allclose(ph.spatial[i], wheel.getSpatialVelocity(WORLD, WORLD), rtol=0, atol=1e-12)


def test_generalized_forces_are_the_contact_jacobians_transposed():
    w = _world()
    ph = w.physics
    ph.base[:] = np.arange(26.0)  # the joint torques the contact forces are added to
    for pos, vel, rng in _random_states(w.skel, 30, 2):
        w.skel.setPositions(pos)
        ph.fk(pos, vel)
        which = rng.permutation(4)[:rng.integers(1, 5)]
        which = np.concatenate([which, which[:1]])  # two contacts on one wheel
        points = ph.centres[which] + rng.normal(0.0, 0.08, (len(which), 3))
        forces = rng.normal(0.0, 200.0, (len(which), 3))
        expected = ph.base.copy()
        for i, p, f in zip(which, points, forces):
            wheel = w.feet[i]
            tf = wheel.getTransform()
            offset = tf.rotation().T @ (p - tf.translation())
            expected += w.skel.getLinearJacobian(wheel, offset, WORLD).T @ f
        got = ph.jtf(which, forces, points)
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def test_a_step_with_the_kernel_is_a_step_with_dart_s_external_forces():
    from vsloco.controller.model import RobotModel
    q0 = runner.build_initial_state(RobotModel(), RunConfig(), 0.0)
    worlds = [_world() for _ in range(2)]
    worlds[1].physics = None  # DART's wheel state and addExtForce
    rng = np.random.default_rng(3)
    for w in worlds:
        w.set_state(q0, np.zeros(26))
    ph = worlds[0].physics
    returns, step = [], ph.step
    ph.step = lambda *args: returns.append(step(*args)) or returns[-1]
    arrays, forces_arrays = [], worlds[0].contact.forces_arrays
    worlds[0].contact.forces_arrays = lambda *args, **kw: arrays.append(1) or forces_arrays(*args, **kw)
    touching = 0
    for k in range(300):  # the legs buckle under random torques: landings, slips, lift-offs
        tau = rng.normal(0.0, 30.0, 20)
        a, b = worlds
        if k in (100, 200):  # the base pushed down: wheel centres inside the ground (the array path)
            q, v = a.state()
            q[2] -= 0.12
            a.set_state(q, v)
        # from the same state each time, so the comparison is of one step, not of a drift
        b.skel.setPositions(a.skel.getPositions())
        b.skel.setVelocities(a.skel.getVelocities())
        b.contact.bristle[:] = a.contact.bristle
        for w in worlds:
            w.step(tau)
        touching += np.count_nonzero(a.f_true[2::3])
        np.testing.assert_allclose(a.f_true, b.f_true, rtol=1e-9, atol=1e-9 * max(np.abs(b.f_true).max(), 1.0))
        for x, y in ((a.skel.getPositions(), b.skel.getPositions()), (a.skel.getVelocities(), b.skel.getVelocities())):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9 * max(np.abs(y).max(), 1.0))
    assert touching > 300  # the wheels were on the ground most of the time
    # the kernel's pair loop served most steps, and left to the Python paths the broad phase
    # (-2) and the centres inside a box (the array path)
    assert len(arrays) >= 2 and -2 in returns and sum(m >= 0 for m in returns) > 150, (len(arrays), returns)


def test_a_walk_with_the_kernel_is_the_walk_without_it_up_to_round_off(tmp_path, monkeypatch):
    if _world().physics is None:
        pytest.skip("no C compiler")
    new = walk_log(tmp_path, "kernel", 1.5)
    monkeypatch.setenv("VSLOCO_PHYSICS_NATIVE", "0")
    monkeypatch.delitem(native._loaded, "physics_native")  # the loader caches per process
    assert World(get_terrain("flat")).physics is None
    assert_walks_agree(new, walk_log(tmp_path, "dart", 1.5))


def test_the_step_reuses_joint_state_s_read_only_while_it_is_current():
    from vsloco.controller.model import RobotModel
    q0 = runner.build_initial_state(RobotModel(), RunConfig(), 0.0)
    a, b = _world(), _world()
    q1 = q0.copy()
    q1[2] -= 0.003  # pressed into the ground
    tau = np.full(20, 3.0)
    for w in (a, b):
        w.set_state(q0, np.zeros(26))
        w.step(tau)
    a.joint_state()  # read, then the state changes: the step must not use the read
    for w in (a, b):
        w.set_state(q1, np.full(26, 0.1))
        w.step(tau)
    a.joint_state()  # read, then stepped as the loop does
    a.step(tau)
    b.step(tau)
    assert a.skel.getPositions().tobytes() == b.skel.getPositions().tobytes()
    assert a.skel.getVelocities().tobytes() == b.skel.getVelocities().tobytes()
    assert a.f_true.tobytes() == b.f_true.tobytes() and a.f_true.any()


def test_a_read_left_stale_by_a_direct_dart_step_is_not_reused():
    from vsloco.controller.model import RobotModel
    q0 = runner.build_initial_state(RobotModel(), RunConfig(), 0.0)
    a, b = _world(), _world()
    tau = np.full(20, 3.0)
    for w in (a, b):
        w.set_state(q0, np.zeros(26))
        w.step(tau)
    a.joint_state()  # read, then DART steps on its own: the read is of an earlier time
    for w in (a, b):
        w.world.step()
    a.step(tau)
    b.step(tau)
    assert a.skel.getPositions().tobytes() == b.skel.getPositions().tobytes()


def test_bad_contact_arrays_are_refused_before_the_c_code_reads_them():
    ph = _world().physics
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        ph.jtf([0, 1], [[0.0, 0.0, 100.0]], [[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="foot indices"):
        ph.jtf([4], [[0.0, 0.0, 100.0]], [[0.0, 0.0, 0.0]])


def test_a_cache_moved_after_the_first_world_does_not_break_the_next(monkeypatch, tmp_path):
    _world()
    monkeypatch.setenv("VSLOCO_CACHE", str(tmp_path / "elsewhere"))
    assert World(get_terrain("flat")).physics is not None  # the library loaded once serves
