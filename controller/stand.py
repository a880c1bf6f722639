"""Standing controller: hold the nominal stance with gravity-compensating feedforward.

Until the contact-force QP (Eq. 6) drives it, the feedforward uses a least-squares force split:
the forces f that balance the base rows of the dynamics, h_u = Jc_u^T f, with the smallest norm,
then tau_ff = S (h - Jc^T f) (Eq. 8). Fixed joint impedance (Eq. 9) holds the posture.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.params import ControllerParams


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


def pitch_gains(params: ControllerParams, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint (kp, kd), 20 each, for a fixed-stiffness mode ('high' or 'low')."""
    g = params.gains
    kp_pitch = {"high": g.kp_high, "low": g.kp_low}.get(mode)
    if kp_pitch is None:
        raise ValueError(f"mode: fixed gains exist for 'high' and 'low', not {mode!r}")
    kp_leg = np.array([g.kp_yaw[0], *kp_pitch, g.kp_yaw[1]])
    kd_leg = np.array([g.kd_yaw[0], *g.kd_pitch, g.kd_yaw[1]])
    return np.tile(kp_leg, 4), np.tile(kd_leg, 4)


def least_squares_forces(model: RobotModel) -> np.ndarray:
    """Minimum-norm foot forces balancing the base rows of the dynamics at the model's state."""
    Jc = model.contact_jacobian()
    h = model.nonlinear_effects()
    return np.linalg.lstsq(Jc[:, :6].T, h[:6], rcond=None)[0]


class StandController:
    LOG_CHANNELS: dict = {}
    """Extra log channels: name -> (per-row shape, unit, description)."""
    def __init__(self, model: RobotModel, params: ControllerParams, q_nominal: np.ndarray,
                 mode: str = "high") -> None:
        self.model = model
        self.q_des = q_nominal[7:].copy()
        # Standing has no stiffness QP: mode "variable" stands with the high gains, which is
        # where the walk's variable stiffness starts.
        self.kp, self.kd = pitch_gains(params, "high" if mode == "variable" else mode)

    total_solver_failures = 0

    def planner_tick(self, t: float) -> None:
        """Standing has no plan."""

    def finished(self, t: float) -> bool:
        return False

    def tick(self, t: float, q: np.ndarray, v: np.ndarray, contact: np.ndarray) -> Command:
        m = self.model
        m.update(q, v)
        f = least_squares_forces(m)
        tau_ff = m.nonlinear_effects()[6:] - m.contact_jacobian()[:, 6:].T @ f
        return Command(tau_ff=tau_ff, q_des=self.q_des, qd_des=np.zeros(20),
                       kp=self.kp, kd=self.kd, f_des=f)
