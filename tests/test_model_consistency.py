"""The controller's pinocchio model and the simulator's DART model agree on the same physical state.

The two libraries order and express the floating base differently (sim/world.py): this test
goes through the explicit mapping, so a wrong mapping fails here.
"""
import numpy as np
import pytest

from vsloco.controller.model import RobotModel
from vsloco.controller.robots import RobotFileError, robot_names, robot_spec
from vsloco.sim.terrain import flat
from vsloco.sim.world import World, matrix_to_quat, quat_to_matrix, velocity_map

N_STATES = 20


@pytest.fixture(scope="module", params=robot_names())
def pair(request):
    """The controller's model and the world of every robot with a robot file (those of
    example-robot-data when it is installed)."""
    try:
        return RobotModel(spec=request.param), World(flat(), spec=request.param)
    except RobotFileError as exc:
        if robot_spec(request.param).description == "example-robot-data":
            pytest.skip(str(exc))
        raise


def random_state(rng, model):
    q = model.neutral()
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(model.q_min, model.q_max) * 0.8
    v = rng.normal(size=model.model.nv)
    return q, v


def test_state_mapping_round_trip(pair):
    model, world = pair
    rng = np.random.default_rng(1)
    for _ in range(N_STATES):
        q, v = random_state(rng, model)
        world.set_state(q, v)
        q2, v2 = world.state()
        if q2[3:7] @ q[3:7] < 0:
            q2[3:7] *= -1
        assert np.allclose(q2, q, atol=1e-10)
        assert np.allclose(v2, v, atol=1e-10)


def test_dynamics_and_kinematics_agree_with_dart(pair):
    model, world = pair
    rng = np.random.default_rng(0)
    for _ in range(N_STATES):
        q, v = random_state(rng, model)
        world.set_state(q, v)
        model.update(q, v)
        R = quat_to_matrix(q[3:7])
        nv = model.model.nv
        T = velocity_map(R, nv)
        P = np.zeros((nv, nv))  # DART dof index -> project index, for the joints
        P[:6, :6] = np.eye(6)
        P[world.joint_dofs, 6 + np.arange(nv - 6)] = 1.0
        Tp = P @ T
        # v_dart = Tp v_pin; with omega_base = v[3:6], dT/dt = R [omega]x on both blocks.
        Tdot = np.zeros((nv, nv))
        Rd = R @ np.array([[0, -v[5], v[4]], [v[5], 0, -v[3]], [-v[4], v[3], 0]])
        Tdot[0:3, 3:6] = Rd
        Tdot[3:6, 0:3] = Rd
        Md = world.skel.getMassMatrix()
        hd = world.skel.getCoriolisAndGravityForces()
        assert np.abs(Tp.T @ Md @ Tp - model.mass_matrix()).max() < 1e-8
        h_from_dart = Tp.T @ (hd + Md @ (P @ Tdot) @ v)
        assert np.abs(h_from_dart - model.nonlinear_effects()).max() < 1e-8
        feet_dart = np.array([w.getWorldTransform().translation() for w in world.feet])
        assert np.abs(feet_dart - model.foot_origins()).max() < 1e-8
        radius = model.spec.contact_radius
        assert np.abs(feet_dart - np.array([0, 0, radius]) - model.feet_positions()).max() < 1e-8
        Jc_dart = world._contact_jacobian_dart()
        assert np.abs(Jc_dart @ Tp - model.contact_jacobian()).max() < 1e-8
        assert np.abs(world.skel.getCOM() - model.com()).max() < 1e-8


def test_pitch_axes_mirror_between_sides():
    model = RobotModel()
    q = model.neutral()
    model.update(q, np.zeros(26))
    J = model.contact_jacobian()
    # Same joint on mirrored legs: foot x velocity opposite in joint terms (mirrored axes).
    for a, b in ((0, 1), (2, 3)):
        for k in (1, 2, 3):
            ja, jb = 6 + a * 5 + k, 6 + b * 5 + k
            assert np.isclose(J[3 * a, ja], -J[3 * b, jb], atol=1e-12)
            assert abs(J[3 * a, ja]) > 1e-3


def test_the_kinematics_only_update_gives_the_full_updates_kinematics_and_never_stale_dynamics():
    """`update_kinematics` (the IK's, at q_ref) against `update` on the same q: the quantities the
    IK reads agree to 1e-12; a full update at that q afterwards computes the dynamics again."""
    full, kin = RobotModel(), RobotModel()
    rng = np.random.default_rng(5)
    for _ in range(N_STATES):
        q, _v = random_state(rng, full)
        full.update(q, np.zeros(26))
        kin.update(q + 0.0, rng.normal(size=26))  # some other state's dynamics left in `data`
        kin.update_kinematics(q)
        pairs = [(full.com(), kin.com()), (full.com_jacobian(), kin.com_jacobian()),
                 (full.contact_jacobian(), kin.contact_jacobian()), (full.feet_positions(), kin.feet_positions()),
                 (full.hip_positions(), kin.hip_positions()),
                 (full.base_angular_jacobian(), kin.base_angular_jacobian())]
        pairs += [(full.foot_angular_jacobian(i), kin.foot_angular_jacobian(i, copy=False)) for i in range(4)]
        pairs += [(full.foot_rotation(i), kin.foot_rotation(i)) for i in range(4)]
        for a, b in pairs:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
        kin.update(q, np.zeros(26))  # the kinematics-only state is not taken for this full one
        np.testing.assert_allclose(kin.mass_matrix(), full.mass_matrix(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(kin.nonlinear_effects(), full.nonlinear_effects(), rtol=0, atol=1e-9)
