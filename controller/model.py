"""The controller's robot model: a thin pinocchio wrapper in the paper's notation.

State convention (the one convention of the whole project; the simulator maps DART to it), for
n actuated joints and L legs (the robot file, `vsloco.controller.robots`):

    q  in R^(7+n) = [base position in world (3), base orientation quaternion x y z w (4), joints (n)]
    v  in R^(6+n) = [base linear velocity (3), base angular velocity (3), joint velocities (n)]
                    base velocities expressed in the BASE frame (pinocchio's free-flyer)

Joints are ordered leg by leg in the robot file's leg order, each leg in its `leg_joints` order.
Dynamics: M(q) vdot + h(q, v) = S^T tau + Jc^T f, h = C v + g, S = [0_{n x 6} I_n], f in R^(3L)
the ground-reaction forces on the feet (world frame, in leg order).

The contact point of a foot is the lowest point of the sphere of the robot file's contact radius
at the foot link's origin (that origin minus the radius along world z; a point foot has radius
0); Jc is the Jacobian of those points' world velocities.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from vsloco.controller.robot_description import RobotParams
from vsloco.controller.robots import RobotFileError, RobotSpec, check_layout, description_text, robot_spec


def _joint_axis(joint) -> int | np.ndarray:
    """A revolute joint's axis in its own frame: the index of the frame's column it lies along
    (up to sign: the shank rows of the IK do not depend on it), else the unit axis."""
    short = joint.shortname()
    for suffix, k in (("RX", 0), ("RY", 1), ("RZ", 2)):
        if short.endswith(suffix):
            return k
    if "Unaligned" in short:
        axis = np.array(joint.extract().axis, dtype=float)
        k = int(np.argmax(np.abs(axis)))
        return k if abs(abs(axis[k]) - 1.0) < 1e-12 else axis / np.linalg.norm(axis)
    raise RuntimeError(f"joint model {short}: not a revolute joint")


def _skew(d: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


class RobotModel:
    """Kinematics and dynamics of a robot's legs for the controller (pinocchio only, no DART).
    `spec`: the robot (a name or its `RobotSpec`, default the shipped one); `robot`: the table's
    mass knobs (model mismatch, shipped table only)."""

    def __init__(self, robot: RobotParams | None = None, spec: RobotSpec | str | None = None,
                 visuals: bool = False) -> None:
        spec = robot_spec() if spec is None else robot_spec(spec) if isinstance(spec, str) else spec
        check_layout(spec)
        self.spec = spec
        # visuals: the description the replay draws (every visual link a frame; the same joints)
        self.model = pin.buildModelFromXML(description_text(spec, robot, visuals), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        names = spec.joint_names()
        n_joints = len(names)
        # Pinocchio's joint order follows the URDF tree; map it to the project's, explicitly.
        missing = [n for n in names if not self.model.existJointName(n)]
        if missing:
            raise RobotFileError(f"robot {spec.name!r}: the description has no joint {missing[0]!r}")
        if (self.model.nv != 6 + n_joints or self.model.nq != 7 + n_joints
                or any(self.model.joints[self.model.getJointId(n)].nv != 1
                       or self.model.joints[self.model.getJointId(n)].nq != 1 for n in names)):
            raise RobotFileError(f"robot {spec.name!r}: the description has {self.model.nv - 6} joint velocities, "
                                 f"the robot file names {n_joints} revolute joints (lock the others)")
        for link in (spec.base_link, *spec.foot_links()):
            if not self.model.existFrame(link):
                raise RobotFileError(f"robot {spec.name!r}: the description has no link {link!r}")
        idx_v = [self.model.joints[self.model.getJointId(n)].idx_v for n in names]
        idx_q = [self.model.joints[self.model.getJointId(n)].idx_q for n in names]
        # Pinocchio orders joints by the URDF tree (children by joint name); the controller's
        # order is the robot file's. `_pv`, `_pq`: pinocchio's index of each of the controller's
        # velocity and configuration entries (None when the two orders agree: no copies then).
        self._pv = self._pq = None
        if idx_v != list(range(6, 6 + n_joints)):
            self._pv = np.array(list(range(6)) + idx_v)
            self._pq = np.array(list(range(7)) + idx_q)
            self._pv_inv = np.argsort(self._pv)
        self.joint_names = names
        self.n_joints = n_joints
        self.pitch = np.array(spec.pitch_indices())
        self.foot_frames = [self.model.getFrameId(w) for w in spec.foot_links()]
        self.base_frame = self.model.getFrameId(spec.base_link)
        self.contact_radius = spec.contact_radius
        self.mass = float(sum(i.mass for i in self.model.inertias))
        self.q_min = self._q_out(self.model.lowerPositionLimit)[7:].copy()
        self.q_max = self._q_out(self.model.upperPositionLimit)[7:].copy()
        self.qd_max = self._v_out(self.model.velocityLimit)[6:].copy()
        self.tau_max = self._v_out(self.model.effortLimit)[6:].copy()
        self.S = np.hstack([np.zeros((n_joints, 6)), np.eye(n_joints)])
        self.leg_names = spec.legs
        self._reach_from = [self.model.getJointId(spec.joint(spec.reach_from, leg)) for leg in range(spec.n_legs)]
        self._reach_to = (None if spec.reach_to == "foot" else
                             [self.model.getJointId(spec.joint(spec.reach_to, leg)) for leg in range(spec.n_legs)])
        # The rotation axis of each leg's reach_from joint in its joint frame (pinocchio's RX,
        # RY, RZ joints; an unaligned joint carries its own axis).
        self._pitch_axis_local = [_joint_axis(self.model.joints[j]) for j in self._reach_from]
        self._lower_mask = np.tri(self.model.nv, k=-1, dtype=bool)
        self._state: tuple[bytes, bytes] | None = None
        self._cache: dict = {}
        # The contact point relative to the foot link's origin, as the cross-product matrix.
        self._skew_contact = _skew(np.array([0.0, 0.0, -spec.contact_radius]))

    # -- the controller's order and pinocchio's ------------------------------------------------
    def _q_in(self, q: np.ndarray) -> np.ndarray:
        """A configuration in pinocchio's order."""
        if self._pq is None:
            return q
        out = np.empty(len(self._pq))
        out[self._pq] = q
        return out

    def _q_out(self, q: np.ndarray) -> np.ndarray:
        return q if self._pq is None else q[self._pq]

    def _v_in(self, v: np.ndarray) -> np.ndarray:
        return v if self._pv is None else v[self._pv_inv]

    def _v_out(self, v: np.ndarray) -> np.ndarray:
        """A velocity-space vector (or the last axis of an array) in the controller's order."""
        return v if self._pv is None else v[..., self._pv]

    # -- state ------------------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        return self._q_out(pin.neutral(self.model))

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Compute everything the accessors below read. The estimator and the controller tick
        update at the same measured state: a state bit-identical to the last one computed is
        not computed again (the accessors' results are kept per state, `_cache`)."""
        state = (np.asarray(q, dtype=float).tobytes(), np.asarray(v, dtype=float).tobytes())
        if state == self._state:
            return
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, self._q_in(q), self._v_in(v))  # M, h (nle), Jacobians, CoM and its Jacobian
        pin.updateFramePlacements(m, d)
        self._state = state
        self._cache = {}

    def update_kinematics(self, q: np.ndarray) -> None:
        """Only what the IK reads at its reference q (joint and frame placements, joint
        Jacobians, the CoM and its Jacobian), not the dynamics: about a third of `update`'s cost.
        The mass matrix and the nonlinear effects are then not those of q; the next `update`
        computes everything again (this state is never taken for a full one)."""
        state = ("kinematics", np.asarray(q, dtype=float).tobytes())
        if state == self._state:
            return
        m, d = self.model, self.data
        pin.jacobianCenterOfMass(m, d, self._q_in(q), False)  # forward kinematics, the CoM and its Jacobian
        pin.computeJointJacobians(m, d)            # at the placements just computed
        pin.updateFramePlacements(m, d)
        self._state = state
        self._cache = {}

    def forget(self) -> None:
        """Drop the kept state: code that computes into `data` itself calls this, so the next
        `update` computes again whatever its state."""
        self._state, self._cache = None, {}

    # -- dynamics ---------------------------------------------------------------------------
    def mass_matrix(self, copy: bool = True) -> np.ndarray:
        """M(q), nv x nv. With ``copy`` False, the array kept for this state, which the caller must
        not modify."""
        M = self._cache.get("M")
        if M is None:  # the upper triangle as computed, mirrored (and -0.0 as +0.0, as triu + triu.T gave)
            M = self.data.M + 0.0
            np.copyto(M, M.T, where=self._lower_mask)  # numpy copies the overlapping source first
            if self._pv is not None:
                M = M[np.ix_(self._pv, self._pv)]
            self._cache["M"] = M
        return M.copy() if copy else M

    def nonlinear_effects(self) -> np.ndarray:
        """h = C(q, v) v + g(q)."""
        return self._v_out(self.data.nle).copy()

    # -- kinematics -------------------------------------------------------------------------
    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Base position (3) and rotation matrix (3x3) in the world."""
        oMb = self.data.oMf[self.base_frame]
        return oMb.translation.copy(), oMb.rotation.copy()

    def _joint_positions(self, joints) -> np.ndarray:
        oMi, p = self.data.oMi, np.empty((len(joints), 3))
        for i, j in enumerate(joints):
            p[i] = oMi[j].translation
        return p

    def hip_positions(self) -> np.ndarray:
        """Lx3 positions (world) of the joint each leg's reach is measured from (roles.reach_from)."""
        return self._joint_positions(self._reach_from)

    def ankle_positions(self) -> np.ndarray:
        """Lx3 positions (world) of the joint each leg's reach is measured to (roles.reach_to;
        "foot": the foot link's origin)."""
        if self._reach_to is None:
            return self.foot_origins()
        return self._joint_positions(self._reach_to)

    def foot_origins(self) -> np.ndarray:
        """Lx3 foot-link origins (world): the centres of the contact spheres."""
        oMf, p = self.data.oMf, np.empty((len(self.foot_frames), 3))
        for i, f in enumerate(self.foot_frames):
            p[i] = oMf[f].translation
        return p

    def feet_positions(self) -> np.ndarray:
        """Lx3 contact-point positions (world): the lowest point of each contact sphere."""
        p = self.foot_origins()
        p[:, 2] -= self.contact_radius  # x - 0.0 is x: the same numbers as subtracting [0, 0, r]
        return p

    def foot_jacobian(self, leg: int) -> np.ndarray:
        """3 x nv Jacobian of leg `leg`'s contact-point velocity in the world frame."""
        return self._contact_jacobian()[3 * leg:3 * leg + 3].copy()

    def _foot_frame_jacobian(self, leg: int) -> np.ndarray:
        """6 x nv Jacobian of leg `leg`'s foot frame (LOCAL_WORLD_ALIGNED), kept per state (the
        contact and the foot-angular Jacobians both read it). Not to be modified."""
        key = ("J6", leg)
        J6 = self._cache.get(key)
        if J6 is None:
            J6 = self._cache[key] = self._v_out(pin.getFrameJacobian(self.model, self.data, self.foot_frames[leg],
                                                                     pin.LOCAL_WORLD_ALIGNED))
        return J6

    def foot_frame_jacobian(self, leg: int) -> np.ndarray:
        """6 x nv Jacobian [linear; angular] of leg `leg`'s foot frame, world-aligned, a copy."""
        return self._foot_frame_jacobian(leg).copy()

    def foot_rotation(self, leg: int) -> np.ndarray:
        return self.data.oMf[self.foot_frames[leg]].rotation.copy()

    def foot_angular_jacobian(self, leg: int, copy: bool = True) -> np.ndarray:
        """3 x nv map from v to the foot link's (on a wheeled leg the shank's) angular velocity, world frame. With
        ``copy`` False, a view of the array kept for this state, which the caller must not modify."""
        J = self._foot_frame_jacobian(leg)[3:]
        return J.copy() if copy else J

    def pitch_axis(self, leg: int) -> np.ndarray:
        """World direction of leg `leg`'s reach_from joint axis, up to sign (the leg's pitch axes
        are parallel)."""
        axis = self._pitch_axis_local[leg]
        R = self.data.oMi[self._reach_from[leg]].rotation
        return R[:, axis].copy() if isinstance(axis, int) else R @ axis

    def contact_jacobian(self, copy: bool = True) -> np.ndarray:
        """Jc, 3L x nv: the feet stacked in leg order. With ``copy`` False, the array kept
        for this state, which the caller must not modify."""
        return self._contact_jacobian().copy() if copy else self._contact_jacobian()

    def _contact_jacobian(self) -> np.ndarray:
        """Jc kept per state (the estimator and the controller tick both read it at one state).
        Not to be modified."""
        Jc = self._cache.get("Jc")
        if Jc is None:
            Jc = self._cache["Jc"] = np.empty((3 * len(self.foot_frames), self.model.nv))
            for leg in range(len(self.foot_frames)):
                J6 = self._foot_frame_jacobian(leg)
                Jc[3 * leg:3 * leg + 3] = J6[:3] - self._skew_contact @ J6[3:]
        return Jc

    def com(self) -> np.ndarray:
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        """3 x nv Jacobian of the CoM velocity in the world frame."""
        return self._v_out(self.data.Jcom).copy()

    def base_angular_jacobian(self) -> np.ndarray:
        """3 x nv map from v to the base angular velocity in the world frame."""
        J6 = pin.getFrameJacobian(self.model, self.data, self.base_frame, pin.LOCAL_WORLD_ALIGNED)
        return self._v_out(J6[3:])

    def base_jacobian(self) -> np.ndarray:
        """6 x nv map from v to the base [linear, angular] velocity in the world frame."""
        return self._v_out(pin.getFrameJacobian(self.model, self.data, self.base_frame, pin.LOCAL_WORLD_ALIGNED)).copy()

    # -- helpers ----------------------------------------------------------------------------
    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        if self._pq is None:
            return pin.integrate(self.model, q, v * dt)
        return self._q_out(pin.integrate(self.model, self._q_in(q), self._v_in(v * dt)))

    def com_at(self, q: np.ndarray) -> np.ndarray:
        self.forget()  # the kinematics in `data` are now those of q
        return pin.centerOfMass(self.model, self.data, self._q_in(q)).copy()
