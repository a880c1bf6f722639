"""Contact-force estimation from measured joint torques, Eq. 10 (Sec. 2.4).

    f_i = J_{c,i}^{T+} (M qdd + h - S^T tau_r)

evaluated on leg i's own joint rows: the other feet's Jacobians are zero in those columns, so the
leg rows carry f_i alone, while the base rows mix all four feet. qdd is the finite difference of
the measured velocities between two estimator updates; the estimate is smoothed by a first-order
low-pass filter (20 Hz cut-off, Sec. 2.4).

Each leg's least squares (J_i^T, 5x3, full column rank) is solved through its normal equations,
the four legs in one batched solve (`leg_forces`); with the legs' Jacobians as conditioned as a
bent knee keeps them, this agrees with an SVD least squares (`leg_forces_lstsq`) to 1e-12
relative.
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
        spec = model.spec
        n_legs, n = spec.n_legs, len(spec.leg_joints)
        self.n_legs = n_legs
        self.f_est = np.zeros(3 * n_legs)
        self._v_prev: np.ndarray | None = None
        self._leg_cols = [6 + leg * n + np.arange(n) for leg in range(n_legs)]
        cols = np.array(self._leg_cols)                      # (L, n): leg i's joint columns
        self._block_rows = (3 * np.arange(n_legs)[:, None] + np.arange(3))[:, :, None]  # (L, 3, 1)
        self._block_cols = cols[:, None, :]                  # (L, 1, n)
        self._cols = cols

    def reset(self, f0: np.ndarray | None = None) -> None:
        self.f_est = np.zeros(3 * self.n_legs) if f0 is None else np.array(f0, dtype=float)
        self._v_prev = None

    def update(self, q: np.ndarray, v: np.ndarray, tau_measured: np.ndarray) -> np.ndarray:
        """Advance one estimator period with the measured state and torques; returns f_est (3 a leg)."""
        m = self.model
        vdot = np.zeros_like(v) if self._v_prev is None else (v - self._v_prev) / self.dt
        self._v_prev = v.copy()
        m.update(q, v)
        r = m.mass_matrix() @ vdot + m.nonlinear_effects()
        r[6:] -= tau_measured
        raw = self.leg_forces(r)
        self.f_est += self.alpha * (raw - self.f_est)
        return self.f_est.copy()

    def leg_forces(self, r: np.ndarray) -> np.ndarray:
        """f_i = J_i^{T+} r_i for the legs (3 each) at the model's state: J_i (3 x n) leg i's
        contact Jacobian on its own joints, r_i the residual on those joints; by the normal
        equations (J_i J_i^T) f_i = J_i r_i, one batched solve."""
        J = self.model.contact_jacobian(copy=False)[self._block_rows, self._block_cols]   # (L, 3, n)
        rhs = (J @ r[self._cols][:, :, None])                                    # (L, 3, 1)
        return np.linalg.solve(J @ J.transpose(0, 2, 1), rhs).reshape(3 * self.n_legs)

    def leg_forces_lstsq(self, r: np.ndarray) -> np.ndarray:
        """`leg_forces` by numpy's SVD least squares, leg by leg."""
        raw = np.empty(3 * self.n_legs)
        for leg, cols in enumerate(self._leg_cols):
            Jt = self.model.foot_jacobian(leg)[:, cols].T  # n x 3
            raw[3 * leg:3 * leg + 3] = np.linalg.lstsq(Jt, r[cols], rcond=None)[0]
        return raw

    def in_contact(self) -> np.ndarray:
        """Per foot: the estimated vertical force exceeds f_up (Sec. 2.1.1)."""
        return self.f_est.reshape(self.n_legs, 3)[:, 2] > self.params.f_up
