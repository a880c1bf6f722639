"""The nominal bent-knee stance: joint angles that put the base at a given height."""
from __future__ import annotations

import numpy as np

from vsloco.controller.model import RobotModel
from vsloco.controller.robots import RobotFileError


def _pattern(n_pitch: int) -> np.ndarray:
    """Initial guess of the pitch joints' rotations about world y per unit of knee bend: the hip
    half the knee's the other way (and, with an ankle, the ankle the other half)."""
    return np.array([0.5, -1.0, 0.5][:n_pitch] if n_pitch <= 3 else [0.5, -1.0] + [0.5 / (n_pitch - 2)] * (n_pitch - 2))


def _free_joints(model: RobotModel) -> list[int]:
    """The joints (indices in a leg) a leg's stance is solved with: with a shank task the first
    yaw joint and the pitch joints (shank vertical as the fourth equation), else all three."""
    spec = model.spec
    free = ([spec.leg_joints.index(spec.yaw_joints[0])] + list(spec.pitch_in_leg) if spec.shank_task
            else list(range(len(spec.leg_joints))))
    if len(free) != 3 + spec.shank_task:
        raise RobotFileError(f"nominal_stance: robot {spec.name!r}: {len(free)} joints to solve a leg's stance, "
                           f"{3 + spec.shank_task} equations")
    return free


def _solve_leg(model: RobotModel, q: np.ndarray, leg: int, foot_xy, bend: float, free: list[int]) -> bool:
    """Newton steps on leg `leg`'s joints of q (in place) from the guess of knee bend `bend`
    until its contact point is at `foot_xy` on z = 0 (and its shank vertical); True when it
    converged."""
    spec = model.spec
    n, nv = len(spec.leg_joints), model.model.nv
    pitch = [7 + leg * n + k for k in spec.pitch_in_leg]
    vcol = [6 + leg * n + k for k in spec.pitch_in_leg]
    qcols = [7 + leg * n + k for k in free]
    vcols = [6 + leg * n + k for k in free]
    model.update(q, np.zeros(nv))
    # Each pitch axis's direction about world y (they alternate along the chain and mirror
    # between sides), so "shank vertical" and "knee bend" mean the same on every leg.
    s = np.sign(model.foot_frame_jacobian(leg)[4, vcol])
    q[pitch] = bend * s * _pattern(len(pitch))
    for _ in range(200):
        model.update(q, np.zeros(nv))
        p = model.feet_positions()[leg]
        J = model.foot_jacobian(leg)[:, vcols]
        err = np.array([foot_xy[0] - p[0], foot_xy[1] - p[1], 0.0 - p[2]])
        if spec.shank_task:
            err = np.append(err, 0.0 - s @ q[pitch])
            J = np.vstack([J, np.concatenate([[0.0], s])[None, :]])
        dq = np.linalg.solve(J, err)
        q[qcols] += np.clip(dq, -0.1, 0.1)  # damped: stay on the branch of the guess
        if np.abs(err).max() < 1e-10:
            return True
    return False


def nominal_stance(model: RobotModel, base_height: float, knee_bend: float | None = None,
                   feet_xy: np.ndarray | None = None) -> np.ndarray:
    """Configuration q with the base at `base_height` above flat ground (z = 0), level, the
    contact points at `feet_xy` (Lx2; default: under the foot links of the zero posture) and,
    on a robot whose IK holds its shanks (`RobotSpec.shank_task`), each shank vertical (the leg's
    pitch rotations about world y sum to zero, solved with the first yaw joint). A leg without
    shank task solves its foot position with all its joints.

    `knee_bend` (rad, sign picks the branch; default the robot file's, per leg) is the initial
    guess of the knee's rotation about world y; the sign of each joint is derived from the model's
    axes, never hard-coded per leg. The joint limits are checked by the caller
    (`vsloco.sim.runner.build_initial_state`).
    """
    spec = model.spec
    bends = spec.knee_bend if knee_bend is None else (knee_bend,) * spec.n_legs
    q = model.neutral()
    model.update(q, np.zeros(model.model.nv))
    if feet_xy is None:
        feet_xy = model.feet_positions()[:, :2].copy()
    feet_xy = np.asarray(feet_xy, dtype=float)
    q[2] = base_height
    free = _free_joints(model)
    for leg in range(spec.n_legs):
        if not _solve_leg(model, q, leg, feet_xy[leg], bends[leg], free):
            raise RuntimeError(f"nominal_stance: leg {spec.legs[leg]} did not converge (height {base_height} m)")
    model.update(q, np.zeros(model.model.nv))
    return q
