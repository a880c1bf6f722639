"""Contact-force estimation from measured joint torques, Eq. 10 (Sec. 2.4).

    f_i = J_{c,i}^{T+} (M qdd + h - S^T tau_r)

evaluated on leg i's own joint rows: the other feet's Jacobians are zero in those columns, so the
leg rows carry f_i alone, while the base rows mix all four feet. qdd is the finite difference of
the measured velocities between two estimator updates; the estimate is smoothed by a first-order
low-pass filter (20 Hz cut-off, Sec. 2.4).
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.params import EstimatorParams


class ContactEstimator:
    def __init__(self, model: RobotModel, params: EstimatorParams, dt: float) -> None:
        self.model = model
        self.params = params
        self.dt = dt
        # Discrete first-order low-pass: y += a (x - y), a = dt / (dt + 1 / (2 pi fc)).
        self.alpha = dt / (dt + 1.0 / (2.0 * np.pi * params.cutoff_hz))
        self.f_est = np.zeros(12)
        self._v_prev: np.ndarray | None = None
        self._leg_cols = [6 + leg * 5 + np.arange(5) for leg in range(4)]

    def reset(self, f0: np.ndarray | None = None) -> None:
        self.f_est = np.zeros(12) if f0 is None else np.array(f0, dtype=float)
        self._v_prev = None

    def update(self, q: np.ndarray, v: np.ndarray, tau_measured: np.ndarray) -> np.ndarray:
        """Advance one estimator period with the measured state and torques; returns f_est (12)."""
        m = self.model
        vdot = np.zeros_like(v) if self._v_prev is None else (v - self._v_prev) / self.dt
        self._v_prev = v.copy()
        m.update(q, v)
        r = m.mass_matrix() @ vdot + m.nonlinear_effects()
        r[6:] -= tau_measured
        raw = np.empty(12)
        for leg, cols in enumerate(self._leg_cols):
            Jt = m.foot_jacobian(leg)[:, cols].T  # 5x3
            raw[3 * leg:3 * leg + 3] = np.linalg.lstsq(Jt, r[cols], rcond=None)[0]
        self.f_est += self.alpha * (raw - self.f_est)
        return self.f_est.copy()

    def in_contact(self) -> np.ndarray:
        """Per foot: the estimated vertical force exceeds f_up (Sec. 2.1.1)."""
        return self.f_est.reshape(4, 3)[:, 2] > self.params.f_up
