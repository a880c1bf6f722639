"""What every controller hands to the joint impedance and to the runner.

- `Command`: the 200 Hz output held by the impedance until the next tick (Eq. 8-9).
- `Controller`: the contract the runner drives (`vsloco.sim.runner`): `planner_tick` at the
  planner rate, `tick` at the control rate, `finished`, and `report` at the end of the run.
- `Report`: what a controller tells the run's summary: its fields, its touchdown events and the
  solvers whose recorded calls the run folder keeps for `vsloco verify --run`.
- `pitch_gains`, `least_squares_forces`: the fixed joint gains and the minimum-norm force split
  that the stand and the walk share.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.params import ControllerParams
from vsloco.controller.robots import robot_spec


@dataclass
class Command:
    """What the 200 Hz controller hands to the joint impedance, held until the next tick."""

    tau_ff: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    f_des: np.ndarray
    extra: dict = field(default_factory=dict)
    """Diagnostics by log channel name (see the controller's LOG_CHANNELS)."""


@dataclass
class Report:
    """A controller's account of its run, read once by the runner after the loop."""

    summary: dict
    """summary.json fields: solver_failures, solver_failures_by_name, mpc_zmp_violation_max_m
    (m, the largest ZMP violation of an accepted plan's first step, beyond the margin-shrunk
    support polygon), mpc_zmp_violation_horizon_max_m
    (m, the same over whole horizons), mpc_slack_active_fraction (planner solves whose plan used
    its slack)."""
    touchdowns: list[dict] = field(default_factory=list)
    """Touchdowns as plain data (t, leg, kind, pos), saved in the log's meta."""
    solvers: dict = field(default_factory=dict)
    """Solvers by formulation name whose recorded calls the run folder keeps (empty: none)."""
    goal_x: float | None = None
    """m. Base x at which a walk counts as arrived (None: no goal)."""


@runtime_checkable
class Controller(Protocol):
    """The contract between a controller and the multi-rate loop."""

    LOG_CHANNELS: dict
    """Extra log channels: name -> (per-row shape, unit, description[, column labels]): the
    labels name a channel's components in the log's schema (`vsloco.sim.runlog`)."""

    def planner_tick(self, t: float) -> None:
        """Planner rate (10 Hz): replan."""

    def tick(self, t: float, q: np.ndarray, v: np.ndarray, contact: np.ndarray) -> Command:
        """Control rate (200 Hz): the command from the measured state and contact estimate."""

    def finished(self, t: float) -> bool:
        """True once the run has nothing left to do."""

    def report(self) -> Report:
        """Summary fields, touchdown events and solvers with recorded calls."""


def no_failures_summary() -> dict:
    """The report's summary fields of a controller without solvers."""
    return {"solver_failures": 0, "solver_failures_by_name": {}, "mpc_zmp_violation_max_m": 0.0,
            "mpc_zmp_violation_horizon_max_m": 0.0, "mpc_slack_active_fraction": 0.0}


def pitch_gains(params: ControllerParams, mode: str, spec=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint (kp, kd), one each per actuated joint, for a fixed-stiffness mode ('high' or
    'low'): the pitch tuples on the robot's variable-stiffness joints, the yaw tuples on the
    others, in leg order (`GainParams`). `spec`: the robot (`RobotSpec`; default the default robot)."""
    spec = robot_spec() if spec is None else spec
    g = params.gains
    kp_pitch = {"high": g.kp_high, "low": g.kp_low}.get(mode)
    if kp_pitch is None:
        raise ValueError(f"mode: fixed gains exist for 'high' and 'low', not {mode!r}")
    vs = set(spec.pitch_in_leg)
    if len(kp_pitch) != len(vs) or len(g.kp_yaw) != len(spec.leg_joints) - len(vs):
        raise ValueError(f"controller.gains: {len(kp_pitch)} pitch and {len(g.kp_yaw)} other values, robot "
                         f"{spec.name!r} has {len(vs)} and {len(spec.leg_joints) - len(vs)} joints a leg")
    kp_leg, kd_leg = [], []
    pitch, other = iter(zip(kp_pitch, g.kd_pitch)), iter(zip(g.kp_yaw, g.kd_yaw))
    for k in range(len(spec.leg_joints)):
        kp_k, kd_k = next(pitch) if k in vs else next(other)
        kp_leg.append(kp_k)
        kd_leg.append(kd_k)
    return np.tile(np.array(kp_leg), spec.n_legs), np.tile(np.array(kd_leg), spec.n_legs)


def least_squares_forces(model: RobotModel) -> np.ndarray:
    """Minimum-norm foot forces balancing the base rows of the dynamics at the model's state."""
    Jc = model.contact_jacobian()
    h = model.nonlinear_effects()
    return np.linalg.lstsq(Jc[:, :6].T, h[:6], rcond=None)[0]
