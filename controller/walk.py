"""The blind crawl controller (Sec. 2): planner + jerk MPC at 10 Hz, whole-body IK and torque
feedforward at 200 Hz, composed of named parts:

- `com`: the CoM planning (`com_plan.CoMPlan`, Eq. 1-1a) and its ZMP-violation counters;
- `ik`: the whole-body IK's task stack and internal reference model (`ik_tasks.IKTaskStack`,
  Eq. 2), re-synced with the measured configuration on every touchdown (Sec. 2.1.1);
- `feedforward`: the contact-force QP at the measured state (Eq. 6-8), or in mode "variable"
  the stiffness-and-force QP (Eq. 18) that also sets the 12 pitch stiffnesses
  (`feedforward`); Eq. 18 runs after the IK, on the references the IK hands to the impedance
  for the next period (the yaw joints keep their fixed gains);
- `events`: the contact-driven events, touchdowns and the walk's end (`contact_events`).

A failed solve never reaches the joints: each part keeps its last good solution or falls back
(see its module), counts the failure, and the run reports it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsloco.controller.com_plan import CoMPlan
from vsloco.controller.command import Command, Report, least_squares_forces, pitch_gains
from vsloco.controller.contact_events import ContactEvents
from vsloco.controller.feedforward import ForceFeedforward, VariableFeedforward, force_inputs
from vsloco.controller.ik_tasks import IKTaskStack, WalkGains
from vsloco.controller.model import RobotModel
from vsloco.controller.params import ControllerParams
from vsloco.controller.planner import CrawlPlanner, PlannerParams
from vsloco.controller.robots import RobotSpec, robot_spec
from vsloco.controller.variable_stiffness import VariableStiffness

AXES = ("x", "y", "z")


def log_channels(spec: RobotSpec) -> dict:
    """The walk's log channels for robot `spec`, name -> (per-row shape, unit, description[,
    column labels]); its feedforward adds its own (`feedforward`)."""
    feet, legs = tuple(spec.leg_axis_labels()), " ".join(spec.legs)
    numbered = ", ".join(f"{i} {leg}" for i, leg in enumerate(spec.legs))
    return {
        "feet_pos": ((len(feet),), "m", f"measured contact points, world frame, {legs}", feet),
        "feet_des": ((len(feet),), "m", "planner's foot references, world frame", feet),
        "com_pos": ((3,), "m", "measured CoM, world frame", AXES),
        "com_des": ((3,), "m", "CoM reference (jerk MPC, Eq. 1), world frame", AXES),
        "phase": ((), "-", "planner phase: 0 all-stance, 1 swing, 2 contact search, 3 done"),
        "swing_leg": ((), "-", f"leg in swing ({numbered}), -1 none"),
        "solver_failures": ((), "-", "failed solves so far, all solvers (each fell back safely)"),
    }


LOG_CHANNELS = log_channels(robot_spec())
"""The walk's log channels for the default robot (`log_channels`)."""


@dataclass
class WalkParts:
    """The walk's named parts (module docstring) and the joint damping they share."""

    planner: CrawlPlanner
    com: CoMPlan
    ik: IKTaskStack
    feedforward: ForceFeedforward | VariableFeedforward
    events: ContactEvents
    kd: np.ndarray
    com_xyz: np.ndarray
    """m. The CoM in the nominal stance q0."""


def build_parts(model: RobotModel, params: ControllerParams, planner_params: PlannerParams, q0: np.ndarray,
                mode: str, solvers: dict, goal_x: float, mpc_params, stiffness_params=None,
                gains: WalkGains = WalkGains()) -> WalkParts:
    """The walk's parts from the nominal stance q0 (module docstring). `solvers` by formulation
    name; `mpc_params`: the jerk MPC's Params (dt, horizon, n_halfplanes); `stiffness_params`:
    the stiffness QP's Params, needed in mode "variable" only."""
    kp, kd = pitch_gains(params, mode if mode != "variable" else "high", model.spec)
    ik = IKTaskStack(model, solvers["ik_cascade"], q0, params.control_dt, gains)  # model at q0
    feet = model.feet_positions()
    com = model.com()
    planner = CrawlPlanner(planner_params, feet, goal_x)
    com_plan = CoMPlan(solvers["jerk_mpc"], com[:2], com[2] - feet[:, 2].mean(),
                       com[:2] - feet[:, :2].mean(axis=0), mpc_params.dt, mpc_params.horizon,
                       mpc_params.n_halfplanes)
    forces = ForceFeedforward(solvers["force_qp"], least_squares_forces(model), kp, model.pitch, model.spec)
    feedforward = forces
    if mode == "variable":
        stiffness = VariableStiffness(stiffness_params, params, solvers["stiffness_qp"],
                                      jc_act_nominal=model.contact_jacobian()[:, 6:])  # model at q0
        feedforward = VariableFeedforward(stiffness, forces, kp, model.spec)
    return WalkParts(planner, com_plan, ik, feedforward, ContactEvents(planner), kd, com)


class WalkController:
    """One crawl (a `Controller`, `vsloco.controller.command`): `planner_tick` at 10 Hz, `tick`
    at 200 Hz. `goal_x`: base x at which the walk counts as arrived (the planner stops there)."""

    def __init__(self, model: RobotModel, params: ControllerParams, planner_params: PlannerParams,
                 q0: np.ndarray, mode: str, solvers: dict, goal_x: float, mpc_params,
                 stiffness_params=None, gains: WalkGains = WalkGains()) -> None:
        parts = build_parts(model, params, planner_params, q0, mode, solvers, goal_x, mpc_params,
                            stiffness_params, gains)
        self.model, self.params, self.mode, self.solvers, self.goal_x = model, params, mode, solvers, goal_x
        self.planner, self.com, self.ik = parts.planner, parts.com, parts.ik
        self.feedforward, self.events, self.kd = parts.feedforward, parts.events, parts.kd
        self.com_measured = parts.com_xyz
        """m. The CoM at the last tick's measured state (the MPC's re-anchor point)."""
        self.LOG_CHANNELS = {**log_channels(model.spec), **self.feedforward.LOG_CHANNELS}

    def planner_tick(self, t: float) -> None:
        """10 Hz: solve the jerk MPC (Eq. 1) over the gait schedule from the reference CoM state."""
        self.com.replan(t, self.planner, self.com_measured)

    def tick(self, t: float, q: np.ndarray, v: np.ndarray, contact: np.ndarray) -> Command:
        """200 Hz: events, feedforward at the measured state, IK, and Eq. 18 in mode variable."""
        m, ff = self.model, self.feedforward
        m.update(q, v)
        measured_feet = m.feet_positions()
        com_measured = self.com_measured = m.com()
        if self.events.step(t, contact, measured_feet, base_x=q[0], com_xy=com_measured[:2]):
            self.ik.resync(q)
        # Feedforward at the measured state (Eq. 6-8), before the IK moves the model to q_ref.
        jc_act = m.contact_jacobian(copy=False)[:, 6:]  # read only
        h = m.nonlinear_effects()
        com_ref = self.com.reference(t)
        inputs = force_inputs(m.mass, measured_feet, com_measured, com_ref[:, 2], self.planner.contact_mask)
        variable = isinstance(ff, VariableFeedforward)
        mass_matrix = m.mass_matrix(copy=False) if variable else None  # read only
        f = None if variable else ff.forces(inputs, jc_act)
        feet_ref, feet_vel = self.planner.feet_reference(t)
        qd_cmd, com_pos_ref = self.ik.step(com_ref, self.planner.feet[:, 2].mean() + self.com.com_height,
                                           feet_ref, feet_vel, self.planner.feet)
        extra = {"feet_pos": measured_feet.ravel(), "feet_des": feet_ref.ravel(), "com_pos": com_measured,
                 "com_des": com_pos_ref, "phase": self.planner.phase, "swing_leg": self.planner.swing_leg,
                 "solver_failures": self.total_solver_failures()}
        if variable:  # Eq. 18 on the references held over the next period (variable_stiffness)
            p = ff.stiffness.pitch
            f, kp = ff.step(inputs, jc_act, h[6:], mass_matrix, self.ik.q_ref[7:][p] - q[7:][p],
                            qd_cmd[6:][p] - v[6:][p], self.planner.swing_leg, self.planner.swing_progress(t),
                            extra)
        else:
            kp = ff.kp
            extra["kc_z"] = ff.kc_z(jc_act)
        tau_ff = h[6:] - jc_act.T @ f
        return Command(tau_ff=tau_ff, q_des=self.ik.q_ref[7:].copy(), qd_des=qd_cmd[6:].copy(),
                       kp=kp, kd=self.kd, f_des=f, extra=extra)

    def finished(self, t: float) -> bool:
        return self.events.finished(t)

    def failures_by_name(self) -> dict:
        return {"jerk_mpc": self.com.failures, "ik_cascade": self.ik.failures,
                **self.feedforward.failures_by_name()}

    def total_solver_failures(self) -> int:
        return int(sum(self.failures_by_name().values()))

    def report(self) -> Report:
        summary = {"solver_failures": self.total_solver_failures(),
                   "solver_failures_by_name": self.failures_by_name(),
                   "mpc_zmp_violation_max_m": self.com.violation_max,
                   "mpc_zmp_violation_horizon_max_m": self.com.violation_horizon_max,
                   "mpc_slack_active_fraction": self.com.slack_active_fraction,
                   **self.planner.stance.counts()}
        return Report(summary=summary, touchdowns=self.events.touchdowns(), solvers=self.solvers,
                      goal_x=self.goal_x)
