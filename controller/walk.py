"""The blind crawl controller (Sec. 2): planner + jerk MPC at 10 Hz, whole-body IK and torque
feedforward at 200 Hz.

- CoM reference: the jerk MPC (Eq. 1) solved at every planner tick from the reference CoM state;
  between ticks the CoM reference is the MPC's triple integrator evaluated at the control time.
- Whole-body IK (Eq. 2): level 1 = CoM, base orientation, feet; level 2 = posture. The IK
  integrates an internal reference model q_ref (as CartesIO does) and hands q_des = q_ref,
  qd_des = qd to the joint impedance. On every touchdown the internal model is re-synced with
  the measured configuration (Sec. 2.1.1).
- Feedforward (Eq. 6-8): the contact-force QP at the measured state, tau_ff = S (h - Jc^T f_d).
  In mode "variable" the stiffness-and-force QP (Eq. 18, `variable_stiffness`) replaces it and
  also sets the 12 pitch stiffnesses; it runs after the IK, on the references the IK hands to the
  impedance for the next period (the yaw joints keep their fixed gains).

A failed solve never reaches the joints: the controller keeps the last good solution (IK: the
level-1 solution when only the posture level failed, else zero velocity, i.e. hold the
reference; forces: the last good forces, or the least-squares split if none; jerk MPC: the
previous plan, after the retries of `planner_tick`), counts the failure and the run reports it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.params import IK_LEVEL1_ROWS, ControllerParams
from vsloco.controller.planner import CrawlPlanner, PlannerParams, convex_halfplanes
from vsloco.controller.solvers import solved
from vsloco.controller.stand import Command, least_squares_forces, pitch_gains
from vsloco.controller import variable_stiffness


def _rot_error(R: np.ndarray) -> np.ndarray:
    """Orientation error of R w.r.t. identity (world frame), small-angle: vee(R^T - R)/2."""
    return -0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])


@dataclass(frozen=True)
class WalkGains:
    """Closed-loop gains of the IK's task references (xd = xd_ref + K (x_ref - x)), 1/s."""

    knee_min_bend: float = 0.35
    """rad. The IK keeps every knee at least this bent (on the side of its nominal bend): a
    straight knee is a singularity where the IK's least squares turns erratic."""
    hip_yaw_max: float = 0.8
    """rad. |hip yaw| bound in the IK (a shift of 0.1 m sideways needs about 0.5 rad here)."""
    ankle_yaw_max: float = 0.3
    """rad. |ankle yaw| bound in the IK: no task needs it, its gains are soft."""
    com: float = 20.0
    base_orientation: float = 20.0
    feet: float = 50.0
    shank: float = 20.0
    posture: float = 2.0
    terrain_pitch_tau: float = 0.5
    """s. Time constant with which the base pitch reference follows the slope of the footholds
    (front feet against back feet): on a step, a level base would leave the lower legs short of
    the ground (knees straight, feet in the air). 0 keeps the base level. Default 0.5."""


class WalkController:
    """One crawl: `planner_tick` at 10 Hz, `tick` at 200 Hz. Solvers are callables by name."""

    MPC_RETRY_GROWTH = (0.02, 0.05, 0.1)
    """m. Enlargements of every support polygon tried, in turn, when the jerk MPC is infeasible."""

    IK_LIMIT_MARGIN = 1e-3
    """rad. The IK's reference is kept this far inside its joint ranges (see `_ik`): with six
    joints 1e-4 rad from their limits DAQP still failed the level-2 QP, at 1e-3 it solves it."""

    N_TASK1 = IK_LEVEL1_ROWS
    """Level-1 rows of the IK: CoM 3 + base orientation 3 + feet 12 + shank pitch 4."""

    LOG_CHANNELS = {
        "feet_pos": ((12,), "m", "measured contact points, world frame, LF RF LB RB"),
        "feet_des": ((12,), "m", "planner's foot references, world frame"),
        "com_pos": ((3,), "m", "measured CoM, world frame"),
        "com_des": ((3,), "m", "CoM reference (jerk MPC, Eq. 1), world frame"),
        "phase": ((), "-", "planner phase: 0 all-stance, 1 swing, 2 contact search, 3 done"),
        "swing_leg": ((), "-", "leg in swing (0 LF, 1 RF, 2 LB, 3 RB), -1 none"),
        "solver_failures": ((), "-", "failed solves so far, all solvers (each fell back safely)"),
    }
    VARIABLE_LOG_CHANNELS = variable_stiffness.LOG_CHANNELS
    """Added to the instance's LOG_CHANNELS in mode "variable"."""
    FIXED_LOG_CHANNELS = {"kc_z": variable_stiffness.LOG_CHANNELS["kc_z"]}
    """Added in the fixed modes: the Cartesian z-stiffness their gains give (Eq. 19-20), the
    quantity the variable mode tracks, so the modes compare on it."""

    def __init__(self, model: RobotModel, params: ControllerParams, planner_params: PlannerParams,
                 q0: np.ndarray, mode: str, solvers: dict, goal_x: float,
                 mpc_dt: float = 0.1, mpc_horizon: int = 60, mpc_halfplanes: int = 4,
                 gains: WalkGains = WalkGains()) -> None:
        self.model = model
        self.params = params
        self.dt = params.control_dt
        self.solvers = solvers
        self.mode = mode
        self.kp, self.kd = pitch_gains(params, mode if mode != "variable" else "high")
        self.gains = gains
        self.q_nom = q0[7:].copy()
        model.update(q0, np.zeros(26))
        self.wheel_rot_nom = [model.wheel_rotation(i) for i in range(4)]
        self.q_min_ik, self.q_max_ik = self._ik_limits(model, q0, gains)
        self._q_ref_range = (self.q_min_ik + self.IK_LIMIT_MARGIN, self.q_max_ik - self.IK_LIMIT_MARGIN)
        self.q_ref = q0.copy()
        self.base_pitch_ref = 0.0
        """rad. Base pitch reference (rotation about world y; negative is nose up)."""
        self.J2 = np.hstack([np.zeros((20, 6)), np.eye(20)])  # posture task: the joints
        feet = model.feet_positions()
        self.com_height = model.com()[2] - feet[:, 2].mean()
        self.com_offset = model.com()[:2] - feet[:, :2].mean(axis=0)
        self.planner = CrawlPlanner(planner_params, feet, goal_x)
        self.goal_base_x = goal_x
        """Base x at which the walk counts as arrived (the planner stops there: see tick)."""
        self.mpc_dt, self.mpc_n, self.mpc_k = mpc_dt, mpc_horizon, mpc_halfplanes
        self.com_state = np.zeros((2, 3))   # [x, xd, xdd] per horizontal axis, reference
        self.com_state[:, 0] = model.com()[:2]
        self.mpc_t0 = 0.0
        self.mpc_jerk = np.zeros((mpc_horizon, 2))
        self.f_last = least_squares_forces(model)
        self.solver_failures = {"jerk_mpc": 0, "ik_cascade": 0, "force_qp": 0}
        self.stiffness = None
        if mode == "variable":  # the solver's Params are the resolved ones (variable_stiffness.shared_params)
            self.stiffness = variable_stiffness.VariableStiffness(solvers["stiffness_qp"].params, params,
                                                                  solvers["stiffness_qp"])
            self.solver_failures["stiffness_qp"] = 0
            self.LOG_CHANNELS = {**self.LOG_CHANNELS, **self.VARIABLE_LOG_CHANNELS}
        else:
            self.LOG_CHANNELS = {**self.LOG_CHANNELS, **self.FIXED_LOG_CHANNELS}
        self._kp_pitch = self.kp[model.pitch]  # a fixed mode's pitch gains, for its kc_z channel
        self.mpc_retries = 0
        self.mpc_reanchors = 0
        self.mpc_growth_max = 0.0
        """m. Largest polygon enlargement of an accepted MPC retry (summary: mpc_polygon_growth_max_m)."""
        self._com_measured = model.com()
        self._n_touchdowns = 0
        self._done_t: float | None = None

    @staticmethod
    def _ik_limits(model: RobotModel, q0: np.ndarray, g: WalkGains) -> tuple[np.ndarray, np.ndarray]:
        """Joint ranges for the IK: the model's limits, narrowed away from singular and
        useless configurations (knee straight, large yaws). The knee's bend side comes from the
        nominal stance, never from a per-leg sign table."""
        lo, hi = model.q_min.copy(), model.q_max.copy()
        for leg in range(4):
            hy, kn, ay = leg * 5, leg * 5 + 2, leg * 5 + 4
            lo[hy], hi[hy] = max(lo[hy], -g.hip_yaw_max), min(hi[hy], g.hip_yaw_max)
            lo[ay], hi[ay] = max(lo[ay], -g.ankle_yaw_max), min(hi[ay], g.ankle_yaw_max)
            if q0[7 + kn] > 0:
                lo[kn] = max(lo[kn], g.knee_min_bend)
            else:
                hi[kn] = min(hi[kn], -g.knee_min_bend)
        return lo, hi

    # -- references ---------------------------------------------------------------------------
    def _com_at(self, t: float) -> np.ndarray:
        """Reference CoM [pos, vel, acc] (2x3) at t from the last MPC solution."""
        x = self.com_state.copy()
        tau = t - self.mpc_t0
        k = 0
        while tau > 1e-12 and k < self.mpc_n:
            h = min(tau, self.mpc_dt)
            j = self.mpc_jerk[k]
            x = np.stack([x[:, 0] + h * x[:, 1] + h * h / 2 * x[:, 2] + h**3 / 6 * j,
                          x[:, 1] + h * x[:, 2] + h * h / 2 * j,
                          x[:, 2] + h * j], axis=1)
            tau -= h
            k += 1
        return x

    def planner_tick(self, t: float) -> None:
        """10 Hz: solve the jerk MPC (Eq. 1) over the gait schedule from the reference CoM state."""
        x0 = self._com_at(t)
        support = self.planner.horizon_support(t, self.mpc_dt, self.mpc_n)
        n, k = self.mpc_n, self.mpc_k
        A = np.zeros((n * k, 2))
        b = np.zeros(n * k)
        zmp_ref = np.zeros((n, 2))
        xb_ref = np.zeros((n, 2))
        margin = self.planner.p.polygon_margin
        for i, (sup, feet, ref) in enumerate(support):
            Ai, bi = convex_halfplanes(sup, k)
            # The margin (Eq. 1a) shrinks each polygon, but never by more than half the centroid's
            # distance to its nearest edge: a thin triangle (feet that landed inward) would
            # otherwise vanish and leave the MPC infeasible.
            edges = np.any(Ai != 0.0, axis=1)
            depth = np.min(bi[edges] - Ai[edges] @ sup.mean(axis=0))
            bi[edges] -= min(margin, 0.5 * depth)
            A[i * k:(i + 1) * k], b[i * k:(i + 1) * k] = Ai, bi
            zmp_ref[i] = ref
            xb_ref[i] = feet.mean(axis=0)
        args = dict(x0=x0, zmp_ref=zmp_ref, xb_ref=xb_ref, com_height=self.com_height,
                    com_offset=self.com_offset, polygon_a=A, polygon_b=b, margin=0.0)  # margin: above
        out = self.solvers["jerk_mpc"](**args)
        if not solved(out, "jerk"):
            # The LIP is unstable (time constant sqrt(z/g) = 0.27 s): when the schedule changes
            # late (a late touchdown, a step-up reflex) the reference CoM may be moving too fast
            # to stay in its polygon, and over a 7 s horizon DAQP and clarabel also call some
            # feasible instances infeasible. Retries, counted as such (not as failures), in turn:
            # every polygon enlarged (the plan stays close to the support instead of leaving it);
            # the plan re-anchored at the measured CoM at rest (a reference that ran away from
            # the robot is dropped; counted in mpc_reanchors too); the later polygons dropped.
            edges = np.any(A != 0.0, axis=1)
            at_rest = np.zeros((2, 3))
            at_rest[:, 0] = self._com_measured[:2]
            attempts = [(x0, np.where(edges, b + grow, b), A, grow) for grow in self.MPC_RETRY_GROWTH]
            attempts += [(at_rest, np.where(edges, b + grow, b), A, grow)
                         for grow in (0.0, *self.MPC_RETRY_GROWTH)]
            for keep in (n // 2, n // 3, n // 6):
                A2, b2 = A.copy(), b.copy()
                A2[keep * k:], b2[keep * k:] = 0.0, 1.0
                attempts.append((x0, b2, A2, 0.0))
            for x_start, b_try, a_try, grow in attempts:
                out = self.solvers["jerk_mpc"](**{**args, "x0": x_start, "polygon_a": a_try, "polygon_b": b_try})
                self.mpc_retries += 1
                if solved(out, "jerk"):
                    if x_start is at_rest:
                        self.mpc_reanchors += 1
                    # the plan's ZMP may leave the real polygon by this much (Eq. 1a relaxed)
                    self.mpc_growth_max = max(self.mpc_growth_max, grow)
                    x0 = x_start
                    break
        if not solved(out, "jerk"):
            self.solver_failures["jerk_mpc"] += 1
            return  # keep following the previous plan
        self.com_state, self.mpc_t0, self.mpc_jerk = x0, t, out["jerk"].reshape(n, 2)

    # -- 200 Hz -------------------------------------------------------------------------------
    def tick(self, t: float, q: np.ndarray, v: np.ndarray, contact: np.ndarray) -> Command:
        m = self.model
        m.update(q, v)
        measured_feet = m.feet_positions()
        self.planner.step(t, contact, measured_feet, base_x=q[0])
        if len(self.planner.touchdowns) != self._n_touchdowns:
            self._n_touchdowns = len(self.planner.touchdowns)
            self.q_ref = q.copy()  # re-sync the internal model with the measured configuration
        # Feedforward at the measured state (Eq. 6-8), before the IK moves the model to q_ref.
        com_measured = self._com_measured = m.com()
        jc_act = m.contact_jacobian()[:, 6:]
        h = m.nonlinear_effects()
        vs = self.stiffness
        mass_matrix = m.mass_matrix() if vs is not None else None
        f = self._forces(m, t, measured_feet, com_measured, jc_act) if vs is None else None
        qd_cmd, feet_ref, com_ref = self._ik(t)
        extra = {"feet_pos": measured_feet.ravel(), "feet_des": feet_ref.ravel(), "com_pos": com_measured,
                 "com_des": com_ref, "phase": self.planner.phase, "swing_leg": self.planner.swing_leg,
                 "solver_failures": self.total_solver_failures}
        kp = self.kp
        if vs is not None:  # Eq. 18 on the references held over the next period (variable_stiffness)
            p = vs.pitch
            step = vs.step(self._force_inputs(m, t, measured_feet, com_measured), jc_act, h[6:], mass_matrix,
                           self.q_ref[7:][p] - q[7:][p], qd_cmd[6:][p] - v[6:][p],
                           vs.desired_z_stiffness(self.planner.swing_leg, self.planner.swing_progress(t)))
            if step.failed:
                self.solver_failures["stiffness_qp"] += 1
                f = self._forces(m, t, measured_feet, com_measured, jc_act)
            else:
                f = self.f_last = step.f
            kp = self.kp.copy()
            kp[p] = step.kp
            extra.update(step.extra)
        else:
            extra["kc_z"] = variable_stiffness.z_stiffness_map(jc_act, m.pitch, 4) @ self._kp_pitch
        tau_ff = h[6:] - jc_act.T @ f
        return Command(tau_ff=tau_ff, q_des=self.q_ref[7:].copy(), qd_des=qd_cmd[6:].copy(),
                       kp=kp, kd=self.kd, f_des=f, extra=extra)

    def _ik(self, t: float) -> np.ndarray:
        m, g = self.model, self.gains
        m.update(self.q_ref, np.zeros(26))
        com = self._com_at(t)
        feet_ref, feet_vel = self.planner.feet_reference(t)
        ground = self.planner.feet[:, 2].mean()
        com_z_ref = ground + self.com_height
        com_now = m.com()
        com_pos_ref = np.array([com[0, 0], com[1, 0], com_z_ref])
        com_vel_ref = np.array([com[0, 1], com[1, 1], 0.0])
        _, R = m.base_pose()
        # Shank pitch held at the nominal: a locked wheel rolls when its shank turns, so a
        # free shank angle would move the real contact point while the model's stays put.
        axes = [m.pitch_axis(i) for i in range(4)]
        J_shank = np.vstack([a @ m.wheel_angular_jacobian(i) for i, a in enumerate(axes)])
        shank_err = np.array([a @ _rot_error(m.wheel_rotation(i) @ self.wheel_rot_nom[i].T)
                              for i, a in enumerate(axes)])
        J1 = np.vstack([m.com_jacobian(), m.base_angular_jacobian(), m.contact_jacobian(), J_shank])
        xd1 = np.concatenate([
            com_vel_ref + g.com * (com_pos_ref - com_now),
            g.base_orientation * _rot_error(R @ self._base_rotation_ref().T),
            (feet_vel + g.feet * (feet_ref - m.feet_positions())).ravel(),
            g.shank * shank_err,
        ])
        xd2 = g.posture * (self.q_nom - self.q_ref[7:])
        # A reference past a limit (after a re-sync) would make the limit rows ill-posed, and one
        # exactly on it gives a zero-width velocity bound on which DAQP can fail (seen in the
        # level-2 QP with six joints on their limits): clamp just inside.
        np.clip(self.q_ref[7:], *self._q_ref_range, out=self.q_ref[7:])
        out = self.solvers["ik_cascade"](J1=J1, xd1=xd1, J2=self.J2, xd2=xd2, q_joint=self.q_ref[7:],
                                         q_min=self.q_min_ik, q_max=self.q_max_ik, qd_max=m.qd_max)
        if solved(out, "qd"):
            qd = out["qd"].ravel()
        else:
            self.solver_failures["ik_cascade"] += 1
            if (out is not None and float(out["success1"][0, 0]) > 0.5
                    and np.all(np.isfinite(out["qd1"]))):
                qd = out["qd1"].ravel()  # level 1 solved (tasks and limits): drop the posture only
            else:
                qd = np.zeros(26)  # hold the reference where it is
        self.q_ref = m.integrate(self.q_ref, qd, self.dt)
        return qd, feet_ref, com_pos_ref

    def _force_inputs(self, m: RobotModel, t: float, feet: np.ndarray, com: np.ndarray) -> dict:
        """Inputs of the contact-force part (Eq. 5-6), shared by Eq. 6 and Eq. 18."""
        com_acc = np.zeros(3)
        com_acc[:2] = self._com_at(t)[:, 2]
        return dict(p_foot_com=(feet - com).ravel(), mass=m.mass, com_acc_des=com_acc,
                    contact_mask=self.planner.contact_mask.astype(float))

    def _base_rotation_ref(self) -> np.ndarray:
        """Base orientation reference: level in roll and yaw, pitched like the footholds (front
        pair against back pair), low-pass filtered (WalkGains.terrain_pitch_tau)."""
        tau = self.gains.terrain_pitch_tau
        if tau > 0:
            f = self.planner.feet
            target = -np.arctan2(f[:2, 2].mean() - f[2:, 2].mean(), f[:2, 0].mean() - f[2:, 0].mean())
            self.base_pitch_ref += min(self.dt / tau, 1.0) * (target - self.base_pitch_ref)
        c, s = np.cos(self.base_pitch_ref), np.sin(self.base_pitch_ref)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def _forces(self, m: RobotModel, t: float, feet: np.ndarray, com: np.ndarray,
                jc_act: np.ndarray) -> np.ndarray:
        out = self.solvers["force_qp"](**self._force_inputs(m, t, feet, com), jc_act=jc_act)
        if not solved(out, "f_contact"):
            self.solver_failures["force_qp"] += 1
            return self.f_last
        self.f_last = out["f_contact"].ravel()
        return self.f_last

    def touchdown_events(self) -> list[dict]:
        """Touchdowns as plain data: t [s], leg (0 LF, 1 RF, 2 LB, 3 RB), kind (early, nominal,
        late, blind, step-up: a reflex's first contact, abort: an aborted swing's landing) and
        the foothold taken (world, m)."""
        return [{"t": e["t"], "leg": int(e["leg"]), "kind": e["kind"], "pos": np.asarray(e["pos"]).tolist()}
                for e in self.planner.touchdowns]

    def finished(self, t: float, settle: float = 1.0) -> bool:
        """The planner reached its goal and the robot had `settle` seconds to come to rest."""
        if not self.planner.done():
            return False
        if self._done_t is None:
            self._done_t = t
        return t - self._done_t >= settle

    @property
    def total_solver_failures(self) -> int:
        return int(sum(self.solver_failures.values()))
