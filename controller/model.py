"""The controller's robot model: a thin pinocchio wrapper in the paper's notation.

State convention (the one convention of the whole project; the simulator maps DART to it):

    q  in R^27 = [base position in world (3), base orientation quaternion x y z w (4), joints (20)]
    v  in R^26 = [base linear velocity (3), base angular velocity (3), joint velocities (20)]
                 base velocities expressed in the BASE frame (pinocchio's free-flyer)

Joints are ordered leg by leg (LF, RF, LB, RB), each [hip_yaw, hip_pitch, knee_pitch,
ankle_pitch, ankle_yaw]. Dynamics: M(q) vdot + h(q, v) = S^T tau + Jc^T f, h = C v + g,
S = [0_{20x6} I_20], f in R^12 the ground-reaction forces on the feet (world frame, LF RF LB RB).

The contact point of a foot is the lowest point of its wheel sphere (wheel centre minus the
wheel radius along world z); Jc is the Jacobian of those points' world velocities.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from vsloco.controller.robot_description import (
    LEG_NAMES, WHEEL_RADIUS, RobotParams, joint_names, pitch_joint_indices, urdf_for, wheel_link_names,
)

N_JOINTS = 20
NV = 26
NQ = 27


def _skew(d: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


class RobotModel:
    """Kinematics and dynamics of CENTAURO's legs for the controller (pinocchio only, no DART)."""

    def __init__(self, robot: RobotParams | None = None) -> None:
        self.model = pin.buildModelFromXML(urdf_for(robot), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        names = joint_names()
        # Pinocchio's joint order follows the URDF tree; map it to the project's, explicitly.
        idx_v = [self.model.joints[self.model.getJointId(n)].idx_v for n in names]
        if idx_v != list(range(6, NV)):
            raise RuntimeError("pinocchio joint order differs from the project's joint order")
        self.joint_names = names
        self.pitch = np.array(pitch_joint_indices())
        self.foot_frames = [self.model.getFrameId(w) for w in wheel_link_names()]
        self.base_frame = self.model.getFrameId("pelvis")
        self.mass = float(sum(i.mass for i in self.model.inertias))
        self.q_min = self.model.lowerPositionLimit[7:].copy()
        self.q_max = self.model.upperPositionLimit[7:].copy()
        self.qd_max = self.model.velocityLimit[6:].copy()
        self.tau_max = self.model.effortLimit[6:].copy()
        self.S = np.hstack([np.zeros((N_JOINTS, 6)), np.eye(N_JOINTS)])
        self.leg_names = LEG_NAMES
        self._hip_pitch = [self.model.getJointId(f"hip_pitch_{leg + 1}") for leg in range(4)]
        self._ankle_pitch = [self.model.getJointId(f"ankle_pitch_{leg + 1}") for leg in range(4)]
        self._lower_mask = np.tri(self.model.nv, k=-1, dtype=bool)
        self._state: tuple[bytes, bytes] | None = None
        self._cache: dict = {}
        # The contact point relative to the wheel centre, as the cross-product matrix.
        self._skew_contact = _skew(np.array([0.0, 0.0, -WHEEL_RADIUS]))

    # -- state ------------------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Compute everything the accessors below read. The estimator and the controller tick
        update at the same measured state: a state bit-identical to the last one computed is
        not computed again (the accessors' results are kept per state, `_cache`)."""
        state = (np.asarray(q, dtype=float).tobytes(), np.asarray(v, dtype=float).tobytes())
        if state == self._state:
            return
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, v)  # M, h (nle), Jacobians, CoM and its Jacobian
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
        pin.jacobianCenterOfMass(m, d, q, False)  # forward kinematics, the CoM and its Jacobian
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
        """M(q), 26x26. With ``copy`` False, the array kept for this state, which the caller must
        not modify."""
        M = self._cache.get("M")
        if M is None:  # the upper triangle as computed, mirrored (and -0.0 as +0.0, as triu + triu.T gave)
            M = self.data.M + 0.0
            np.copyto(M, M.T, where=self._lower_mask)  # numpy copies the overlapping source first
            self._cache["M"] = M
        return M.copy() if copy else M

    def nonlinear_effects(self) -> np.ndarray:
        """h = C(q, v) v + g(q)."""
        return self.data.nle.copy()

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
        """4x3 hip-pitch joint positions (world): where each leg's reach is measured from."""
        return self._joint_positions(self._hip_pitch)

    def ankle_positions(self) -> np.ndarray:
        """4x3 ankle-pitch joint positions (world): the end of the thigh and shin."""
        return self._joint_positions(self._ankle_pitch)

    def wheel_centres(self) -> np.ndarray:
        """4x3 wheel-centre positions (world)."""
        oMf, p = self.data.oMf, np.empty((4, 3))
        for i, f in enumerate(self.foot_frames):
            p[i] = oMf[f].translation
        return p

    def feet_positions(self) -> np.ndarray:
        """4x3 contact-point positions (world): the lowest point of each wheel sphere."""
        p = self.wheel_centres()
        p[:, 2] -= WHEEL_RADIUS  # x - 0.0 is x: the same numbers as subtracting [0, 0, r]
        return p

    def foot_jacobian(self, leg: int) -> np.ndarray:
        """3x26 Jacobian of leg `leg`'s contact-point velocity in the world frame."""
        return self._contact_jacobian()[3 * leg:3 * leg + 3].copy()

    def _wheel_jacobian(self, leg: int) -> np.ndarray:
        """6x26 Jacobian of leg `leg`'s wheel frame (LOCAL_WORLD_ALIGNED), kept per state (the
        foot and the wheel-angular Jacobians both read it). Not to be modified."""
        key = ("J6", leg)
        J6 = self._cache.get(key)
        if J6 is None:
            J6 = self._cache[key] = pin.getFrameJacobian(self.model, self.data, self.foot_frames[leg],
                                                         pin.LOCAL_WORLD_ALIGNED)
        return J6

    def wheel_rotation(self, leg: int) -> np.ndarray:
        return self.data.oMf[self.foot_frames[leg]].rotation.copy()

    def wheel_angular_jacobian(self, leg: int, copy: bool = True) -> np.ndarray:
        """3x26 map from v to the wheel's (hence the shank's) angular velocity, world frame. With
        ``copy`` False, a view of the array kept for this state, which the caller must not modify."""
        J = self._wheel_jacobian(leg)[3:]
        return J.copy() if copy else J

    def pitch_axis(self, leg: int) -> np.ndarray:
        """World direction of leg `leg`'s hip-pitch axis (the knee and ankle pitch axes are parallel)."""
        return self.data.oMi[self._hip_pitch[leg]].rotation[:, 2].copy()

    def contact_jacobian(self, copy: bool = True) -> np.ndarray:
        """Jc, 12x26: the four feet stacked LF, RF, LB, RB. With ``copy`` False, the array kept
        for this state, which the caller must not modify."""
        return self._contact_jacobian().copy() if copy else self._contact_jacobian()

    def _contact_jacobian(self) -> np.ndarray:
        """Jc kept per state (the estimator and the controller tick both read it at one state).
        Not to be modified."""
        Jc = self._cache.get("Jc")
        if Jc is None:
            Jc = self._cache["Jc"] = np.empty((12, self.model.nv))
            for leg in range(4):
                J6 = self._wheel_jacobian(leg)
                Jc[3 * leg:3 * leg + 3] = J6[:3] - self._skew_contact @ J6[3:]
        return Jc

    def com(self) -> np.ndarray:
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        """3x26 Jacobian of the CoM velocity in the world frame."""
        return self.data.Jcom.copy()

    def base_angular_jacobian(self) -> np.ndarray:
        """3x26 map from v to the base angular velocity in the world frame."""
        J6 = pin.getFrameJacobian(self.model, self.data, self.base_frame, pin.LOCAL_WORLD_ALIGNED)
        return J6[3:]

    def base_jacobian(self) -> np.ndarray:
        """6x26 map from v to the base [linear, angular] velocity in the world frame."""
        return pin.getFrameJacobian(self.model, self.data, self.base_frame, pin.LOCAL_WORLD_ALIGNED).copy()

    # -- helpers ----------------------------------------------------------------------------
    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        return pin.integrate(self.model, q, v * dt)

    def com_at(self, q: np.ndarray) -> np.ndarray:
        self.forget()  # the kinematics in `data` are now those of q
        return pin.centerOfMass(self.model, self.data, q).copy()
