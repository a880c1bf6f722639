"""The nominal bent-knee stance: joint angles that put the pelvis at a given height."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from vsloco.controller.model import RobotModel
from vsloco.controller.robot_description import JOINTS_PER_LEG


def nominal_stance(model: RobotModel, base_height: float, knee_bend: float = 1.0,
                   feet_xy: np.ndarray | None = None) -> np.ndarray:
    """Configuration q (27) with the pelvis at `base_height` above flat ground (z = 0), level,
    the contact points at `feet_xy` (4x2; default: under the wheel centres of the zero posture)
    and each shank vertical (the leg's pitch rotations about world y sum to zero).

    `knee_bend` (rad, sign picks the branch) is the initial guess of the knee's rotation about world
    y; the sign of each joint is derived from the model's axes, never hard-coded per leg.
    """
    q = model.neutral()
    model.update(q, np.zeros(model.model.nv))
    if feet_xy is None:
        feet_xy = model.feet_positions()[:, :2].copy()
    feet_xy = np.asarray(feet_xy, dtype=float)
    q[2] = base_height
    n = len(JOINTS_PER_LEG)
    for leg in range(4):
        pitch = [7 + leg * n + k for k in (1, 2, 3)]
        vcol = [6 + leg * n + k for k in (1, 2, 3)]
        qcols = [7 + leg * n + k for k in (0, 1, 2, 3)]  # hip yaw and the pitch joints
        vcols = [6 + leg * n + k for k in (0, 1, 2, 3)]
        # Each pitch axis's direction about world y (they alternate along the chain and mirror
        # between sides), so "shank vertical" and "knee bend" mean the same on every leg.
        J6 = pin.getFrameJacobian(model.model, model.data, model.foot_frames[leg], pin.LOCAL_WORLD_ALIGNED)
        s = np.sign(J6[4, vcol])
        q[pitch] = knee_bend * s * np.array([0.5, -1.0, 0.5])
        for _ in range(200):
            model.update(q, np.zeros(model.model.nv))
            p = model.feet_positions()[leg]
            J = model.foot_jacobian(leg)[:, vcols]
            err = np.array([feet_xy[leg, 0] - p[0], feet_xy[leg, 1] - p[1], 0.0 - p[2], 0.0 - s @ q[pitch]])
            A = np.vstack([J, np.concatenate([[0.0], s])[None, :]])
            dq = np.linalg.solve(A, err)
            q[qcols] += np.clip(dq, -0.1, 0.1)  # damped: stay on the branch of the guess
            if np.abs(err).max() < 1e-10:
                break
        else:
            raise RuntimeError(f"nominal_stance: leg {leg} did not converge (height {base_height} m)")
    model.update(q, np.zeros(model.model.nv))
    return q
