"""The whole-body IK's task stack (Sec. 2.1.1, Eq. 2) and its internal reference model.

Level 1: CoM, base orientation, feet and shank pitch; level 2: posture. The IK integrates an
internal reference model q_ref (as CartesIO does) and hands q_des = q_ref, qd_des = qd to the
joint impedance; on every touchdown the walk re-syncs q_ref with the measured configuration
(`resync`). Closed-loop task references: xd = xd_ref + K (x_ref - x) (`WalkGains`).

A failed solve never reaches the joints: when only the posture level failed the level-1
solution is used, else zero velocity (hold the reference); the failure is counted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.solvers import solved

LIMIT_MARGIN = 1e-3
"""rad. The IK's reference is kept this far inside its joint ranges: with six joints 1e-4 rad
from their limits DAQP still failed the level-2 QP, at 1e-3 it solves it."""

REACH_DOWN_TAU = 0.05
"""s. Time constant with which the reach limit lowers the CoM height reference: within a few
ticks, smoothly enough for the IK's CoM task (gain 20/s)."""

@dataclass(frozen=True)
class WalkGains:
    """The IK's task stack: closed-loop gains of its task references (xd = xd_ref + K (x_ref -
    x)), its joint bounds, and the reach limit and terrain pitch of its CoM and base references
    (config `ik_tasks.*`)."""

    knee_min_bend: float = 0.35
    """rad. The IK keeps every knee at least this bent (on the side of its nominal bend): a
    straight knee is a singularity where the IK's least squares turns erratic. Range [0, 1.5]:
    the nominal stance bends the knees by 1.54 rad."""
    hip_yaw_max: float = 0.8
    """rad. |hip yaw| bound in the IK (a shift of 0.1 m sideways needs about 0.5 rad here).
    Range [0, 2]: the joints' own limits are about 2 rad."""
    ankle_yaw_max: float = 0.3
    """rad. |ankle yaw| bound in the IK: no task needs it, its gains are soft. Range [0, 2.5]: the
    joints' own limits are about 2.5 rad."""
    com: float = 20.0
    """1/s. CoM task gain. Range [0, 200]: the IK runs at 200 Hz, and a gain times its period
    above 1 overshoots."""
    base_orientation: float = 20.0
    """1/s. Base orientation task gain. Range [0, 200]: as com."""
    feet: float = 50.0
    """1/s. Feet task gain. Range [0, 200]: as com."""
    shank: float = 20.0
    """1/s. Shank pitch task gain. Range [0, 200]: as com."""
    posture: float = 2.0
    """1/s. Posture task gain (level 2). Range [0, 200]: as com."""
    reach_limit: bool = True
    """Lower the CoM height reference while a leg's hip-to-ankle distance would exceed its reach
    (our addition, `IKTaskStack.reach_drop`): a body moving forward over a hind foot far behind,
    or astride a step down, otherwise stretches that leg onto its straight-knee bound, where it
    can no longer push and unloads. Default true; off, the height is the paper's (the footholds'
    mean plus the nominal height)."""
    reach_knee: float = 0.6
    """rad. Knee bend at which a leg counts as at its reach: 0.25 rad more than knee_min_bend,
    0.479 m from hip to ankle on CENTAURO against 0.493 m at the bound and 0.366 m in the nominal
    stance. Default 0.6. Range [0, 1.5]: as knee_min_bend."""
    reach_drop_max: float = 0.05
    """m. Most the reach limit lowers the CoM height reference: a leg reaching far behind (or
    ahead) is helped little by a lower body, and a crouch deeper than this bends the other legs'
    knees to their bound. Default 0.05. Range [0, 0.3]: the legs' reach below the nominal
    stance."""
    reach_tau: float = 0.3
    """s. Time constant with which the height reference comes back up once the legs are inside
    their reach (it goes down at once). Default 0.3. Range [0.005, 10]: at least one control
    period."""
    terrain_pitch_tau: float = 0.5
    """s. Time constant with which the base pitch reference follows the slope of the footholds
    (front feet against back feet): on a step, a level base would leave the lower legs short of
    the ground (knees straight, feet in the air). 0 keeps the base level. Default 0.5. Range
    [0, 10]: as t_all_stance."""


def rot_error_floats(R: np.ndarray) -> tuple[float, float, float]:
    """Orientation error of R w.r.t. identity (world frame), small-angle: vee(R^T - R)/2, as
    floats (the differences without numpy's scalars; -0.5 is a power of two, so scaling before
    or after the vee gives the same numbers)."""
    r = R.tolist()
    return (-0.5 * (r[2][1] - r[1][2]), -0.5 * (r[0][2] - r[2][0]), -0.5 * (r[1][0] - r[0][1]))


def rot_error(R: np.ndarray) -> np.ndarray:
    """`rot_error_floats` as an array."""
    return np.array(rot_error_floats(R))


def ik_limits(model: RobotModel, q0: np.ndarray, g: WalkGains) -> tuple[np.ndarray, np.ndarray]:
    """Joint ranges for the IK: the model's limits, narrowed away from singular and useless
    configurations (knee straight, large yaws: the robot file's yaw joints, the first bounded by
    hip_yaw_max, the second by ankle_yaw_max). The knee's bend side comes from the nominal
    stance, never from a per-leg sign table."""
    lo, hi = model.q_min.copy(), model.q_max.copy()
    spec = model.spec
    n = len(spec.leg_joints)
    yaws = [(spec.leg_joints.index(j), bound) for j, bound in zip(spec.yaw_joints, (g.hip_yaw_max, g.ankle_yaw_max))]
    for leg in range(spec.n_legs):
        for k, bound in yaws:
            y = leg * n + k
            lo[y], hi[y] = max(lo[y], -bound), min(hi[y], bound)
        kn = leg * n + spec.in_leg("knee")
        if q0[7 + kn] > 0:
            lo[kn] = max(lo[kn], g.knee_min_bend)
        else:
            hi[kn] = min(hi[kn], -g.knee_min_bend)
    return lo, hi


def leg_reach(model: RobotModel, q0: np.ndarray, knee: float) -> tuple[float, np.ndarray]:
    """(hip-to-ankle distance of leg 0 with its knee bent by `knee` rad on the side of q0's
    bend [m], the ankle above the contact point in q0's stance, a vertical shank [m, 3])."""
    q = q0.copy()
    kn = 7 + model.spec.in_leg("knee")
    q[kn] = np.copysign(knee, q0[kn])
    model.update(q, np.zeros(model.model.nv))
    reach = float(np.linalg.norm(model.hip_positions()[0] - model.ankle_positions()[0]))
    model.update(q0, np.zeros(model.model.nv))
    return reach, model.ankle_positions()[0] - model.feet_positions()[0]


class IKTaskStack:
    """The reference model q_ref and one IK step per control tick. `solver`: the IK cascade by
    input name; `q0`: the nominal stance (posture target and knee bend sides)."""

    def __init__(self, model: RobotModel, solver, q0: np.ndarray, control_dt: float,
                 gains: WalkGains = WalkGains()) -> None:
        self.model = model
        self.solver = solver
        self.dt = control_dt
        self.gains = gains
        self.q_nom = q0[7:].copy()
        model.update(q0, np.zeros(model.model.nv))
        self.n_task1 = model.spec.n_task1
        self.n_legs = model.spec.n_legs
        self.shank = model.spec.shank_task
        self.foot_rot_nom = [model.foot_rotation(i) for i in range(self.n_legs)]
        self.foot_rot_nom_T = [r.T for r in self.foot_rot_nom]
        self.q_min, self.q_max = ik_limits(model, q0, gains)
        self.q_ref_range = (self.q_min + LIMIT_MARGIN, self.q_max - LIMIT_MARGIN)
        self.q_ref = q0.copy()
        self.base_pitch_ref = 0.0
        """rad. Base pitch reference (rotation about world y; negative is nose up)."""
        n_act = model.n_joints
        self.J2 = np.hstack([np.zeros((n_act, 6)), np.eye(n_act)])  # posture task: the joints
        self.failures = 0
        self.reach, self.ankle_above_foot = leg_reach(model, q0, gains.reach_knee)
        self.drop = 0.0
        """m. The CoM height reference's current lowering by the reach limit."""

    def resync(self, q: np.ndarray) -> None:
        """Re-sync the internal model with the measured configuration (Sec. 2.1.1)."""
        self.q_ref = q.copy()

    def base_rotation_ref(self, footholds: np.ndarray) -> np.ndarray:
        """Base orientation reference: level in roll and yaw, pitched like the footholds (front
        pair against back pair), low-pass filtered (WalkGains.terrain_pitch_tau)."""
        tau = self.gains.terrain_pitch_tau
        if tau > 0:
            f = footholds.tolist()
            # numpy's mean of two, in floats: its sum starts from +0.0, then divides
            dz = (0.0 + f[0][2] + f[1][2]) / 2 - (0.0 + f[2][2] + f[3][2]) / 2
            dx = (0.0 + f[0][0] + f[1][0]) / 2 - (0.0 + f[2][0] + f[3][0]) / 2
            target = -np.arctan2(dz, dx)
            self.base_pitch_ref += min(self.dt / tau, 1.0) * (target - self.base_pitch_ref)
        c, s = np.cos(self.base_pitch_ref), np.sin(self.base_pitch_ref)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def level1(self, com_pos_ref: np.ndarray, com_vel_ref: np.ndarray, feet_ref: np.ndarray,
               feet_vel: np.ndarray, footholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J1, xd1) of level 1 at the model's state (q_ref)."""
        m, g = self.model, self.gains
        _, R = m.base_pose()
        J1, xd1 = np.empty((self.n_task1, m.model.nv)), np.empty(self.n_task1)  # the tasks stacked in place
        nf = 6 + 3 * self.n_legs  # the rows after the feet: the shanks'
        if self.shank:
            # Shank pitch held at the nominal (`RobotSpec.shank_task`): a locked wheel rolls when
            # its shank turns, so a free shank angle would move the real contact point while the
            # model's stays put.
            for i in range(self.n_legs):  # a . rot_error(R R_nom^T), in floats
                a = m.pitch_axis(i)
                J1[nf + i] = a @ m.foot_angular_jacobian(i, copy=False)
                ex, ey, ez = rot_error_floats(m.foot_rotation(i) @ self.foot_rot_nom_T[i])
                ax, ay, az = a.tolist()
                xd1[nf + i] = ax * ex + ay * ey + az * ez
            xd1[nf:] *= g.shank
        J1[:3], J1[3:6], J1[6:nf] = m.com_jacobian(), m.base_angular_jacobian(), m.contact_jacobian(copy=False)
        xd1[:3] = com_vel_ref + g.com * (com_pos_ref - m.com())
        xd1[3:6] = g.base_orientation * rot_error(R @ self.base_rotation_ref(footholds).T)
        xd1[6:nf] = (feet_vel + g.feet * (feet_ref - m.feet_positions())).ravel()
        return J1, xd1

    def reach_drop(self, feet_ref: np.ndarray, com_z_ref: float) -> float:
        """m. How far the CoM height reference `com_z_ref` must come down for every leg's hip to
        be within `reach` of its ankle's target (the shank vertical above the foot reference).
        The hips are the model's (q_ref) moved with the body to that height. Filtered: down
        within a few ticks, back up with `reach_tau`."""
        lift = com_z_ref - self.model.com()[2]
        ankles = feet_ref + self.ankle_above_foot
        reach2, need = self.reach * self.reach, 0.0
        for hip, ankle in zip(self.model.hip_positions().tolist(), ankles.tolist()):
            dx, dy, dz = hip[0] - ankle[0], hip[1] - ankle[1], (hip[2] + lift) - ankle[2]
            need = max(need, dz - math.sqrt(max(reach2 - dx * dx - dy * dy, 0.0)))
        need = min(need, self.gains.reach_drop_max)
        tau = REACH_DOWN_TAU if need > self.drop else self.gains.reach_tau
        self.drop += min(self.dt / tau, 1.0) * (need - self.drop)
        return self.drop

    def step(self, com: np.ndarray, com_z_ref: float, feet_ref: np.ndarray, feet_vel: np.ndarray,
             footholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One IK step: `com` the planar CoM reference [pos, vel, acc] (2x3), `com_z_ref` its
        height; returns (qd, the CoM position reference) and advances q_ref by dt qd."""
        m = self.model
        m.update_kinematics(self.q_ref)  # the IK reads no dynamics
        if self.gains.reach_limit:
            com_z_ref = com_z_ref - self.reach_drop(feet_ref, com_z_ref)
        com_pos_ref = np.array([com[0, 0], com[1, 0], com_z_ref])
        com_vel_ref = np.array([com[0, 1], com[1, 1], 0.0])
        J1, xd1 = self.level1(com_pos_ref, com_vel_ref, feet_ref, feet_vel, footholds)
        xd2 = self.gains.posture * (self.q_nom - self.q_ref[7:])
        # A reference past a limit (after a re-sync) would make the limit rows ill-posed, and one
        # exactly on it gives a zero-width velocity bound on which DAQP can fail (seen in the
        # level-2 QP with six joints on their limits): clamp just inside.
        joints = self.q_ref[7:]  # np.clip's arithmetic (max, then min) without its wrapper
        np.minimum(np.maximum(joints, self.q_ref_range[0], out=joints), self.q_ref_range[1], out=joints)
        out = self.solver(J1=J1, xd1=xd1, J2=self.J2, xd2=xd2, q_joint=self.q_ref[7:],
                          q_min=self.q_min, q_max=self.q_max, qd_max=m.qd_max)
        qd = self.velocity(out)
        self.q_ref = m.integrate(self.q_ref, qd, self.dt)
        return qd, com_pos_ref

    def velocity(self, out) -> np.ndarray:
        """The solve's joint velocity, or its fallback (module docstring)."""
        if solved(out, "qd"):
            return out["qd"].ravel()
        self.failures += 1
        if out is not None and float(out["success1"][0, 0]) > 0.5 and np.all(np.isfinite(out["qd1"])):
            return out["qd1"].ravel()  # level 1 solved (tasks and limits): drop the posture only
        return np.zeros(self.model.model.nv)  # hold the reference where it is
