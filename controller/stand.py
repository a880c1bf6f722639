"""Standing controller: hold the nominal stance with gravity-compensating feedforward.

The feedforward uses a least-squares force split: the forces f that balance the base rows of
the dynamics, h_u = Jc_u^T f, with the smallest norm, then tau_ff = S (h - Jc^T f) (Eq. 8).
Fixed joint impedance (Eq. 9) holds the posture.
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.command import Command, Report, least_squares_forces, no_failures_summary, pitch_gains
from vsloco.controller.model import RobotModel
from vsloco.controller.params import ControllerParams


class StandController:
    """A `Controller` (`vsloco.controller.command`) without plan or solvers."""

    LOG_CHANNELS: dict = {}
    """Extra log channels: name -> (per-row shape, unit, description[, column labels])."""

    def __init__(self, model: RobotModel, params: ControllerParams, q_nominal: np.ndarray,
                 mode: str = "high") -> None:
        self.model = model
        self.q_des = q_nominal[7:].copy()
        # Standing has no stiffness QP: mode "variable" stands with the high gains, which is
        # where the walk's variable stiffness starts.
        self.kp, self.kd = pitch_gains(params, "high" if mode == "variable" else mode, model.spec)

    def planner_tick(self, t: float) -> None:
        """Standing has no plan."""

    def finished(self, t: float) -> bool:
        return False

    def report(self) -> Report:
        return Report(summary=no_failures_summary())

    def tick(self, t: float, q: np.ndarray, v: np.ndarray, contact: np.ndarray) -> Command:
        m = self.model
        m.update(q, v)
        f = least_squares_forces(m)
        tau_ff = m.nonlinear_effects()[6:] - m.contact_jacobian()[:, 6:].T @ f
        return Command(tau_ff=tau_ff, q_des=self.q_des, qd_des=np.zeros(len(self.q_des)),
                       kp=self.kp, kd=self.kd, f_des=f)
