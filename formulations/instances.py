"""Seeded random FEASIBLE instances, one generator per formulation.

``random_instance(name, rng, params)`` returns a dict keyed by the formulation Function's input
names. The data imitate a quadruped in quasi-static stance (3 or 4 feet in contact, bent legs,
small tracking errors) so the instances exercise the constraints the way the controller does:
some torque limits and tank rows active, some not. Helper modules for other formulations
(instances_motion.py) provide their own generators through each module's ``random_instance``.
"""
from __future__ import annotations

import numpy as np

THIGH, SHANK, FOOT = 0.40, 0.40, 0.08  # m, nominal sagittal leg segments of the generator


def _leg_jacobian(rng: np.random.Generator, side: float) -> np.ndarray:
    """3 x 5 foot Jacobian of a random bent leg [hip_yaw, hip_pitch, knee, ankle_pitch, ankle_yaw].

    Pitch joints rotate about +-y (mirrored axes on the two sides, as on CENTAURO); the yaw
    joints rotate about z and move the foot sideways/forwards through a lateral offset.
    """
    th_hip = rng.uniform(-0.6, 0.2)
    th_knee = rng.uniform(0.4, 1.4)
    th_ank = -(th_hip + th_knee) + rng.uniform(-0.2, 0.2)
    angles = np.cumsum([th_hip, th_knee, th_ank])
    seg = np.array([THIGH, SHANK, FOOT])
    # foot position relative to each pitch joint, in the sagittal (x, z) plane
    dx = np.array([np.sum(seg[k:] * np.sin(angles[k:])) for k in range(3)])
    dz = np.array([-np.sum(seg[k:] * np.cos(angles[k:])) for k in range(3)])
    j = np.zeros((3, 5))
    for k in range(3):
        # omega = side * e_y; v = omega x r = side * (r_z, 0, -r_x)
        j[:, 1 + k] = side * np.array([dz[k], 0.0, -dx[k]])
    lat = rng.uniform(0.03, 0.12)
    j[:, 0] = [-side * lat, dx[0], 0.0]           # hip yaw about z
    j[:, 4] = [-side * 0.02, 0.05, 0.0]           # ankle yaw about z, short lever (wheel)
    return j


def _stance(rng: np.random.Generator, n_feet: int) -> np.ndarray:
    mask = np.ones(n_feet)
    if rng.random() < 0.5:
        mask[rng.integers(n_feet)] = 0.0  # one swing leg (quasi-static gait: 3 or 4 contacts)
    return mask


def force_qp_instance(rng: np.random.Generator, params) -> dict[str, np.ndarray]:
    """Eq. 6 data: feet around a 0.7 m x 0.5 m rectangle 0.8 m under the CoM, 3-4 contacts."""
    n, na = params.n_feet, params.n_act
    jpl = na // n
    nominal = np.array([[0.35, 0.25, -0.8], [0.35, -0.25, -0.8], [-0.35, 0.25, -0.8],
                        [-0.35, -0.25, -0.8]])
    feet = np.array([nominal[i % 4] for i in range(n)]) + rng.normal(0.0, 0.04, (n, 3))
    jc = np.zeros((3 * n, na))
    for i in range(n):
        side = 1.0 if feet[i, 1] > 0 else -1.0
        leg = _leg_jacobian(rng, side)
        cols = min(jpl, 5)
        jc[3 * i:3 * i + 3, i * jpl:i * jpl + cols] = leg[:, :cols] + rng.normal(0.0, 0.01, (3, cols))
    return {
        "p_foot_com": feet.ravel(),
        "mass": np.array([rng.uniform(100.0, 120.0)]),
        "com_acc_des": rng.normal(0.0, [0.4, 0.4, 0.3]),
        "jc_act": jc,
        "contact_mask": _stance(rng, n),
    }


def stiffness_qp_instance(rng: np.random.Generator, params) -> dict[str, np.ndarray]:
    """Eq. 18 data on top of an Eq. 6 instance: gains, errors, A_p from each leg's J^+, tanks."""
    inst = force_qp_instance(rng, params)
    n, npl = params.n_feet, len(params.pitch_joints)
    pidx = params.pitch_index
    jc = inst["jc_act"]
    mask = inst["contact_mask"]
    # static force split over the stance feet; h_act about J'f plus a random torque demand
    f_static = np.zeros(3 * n)
    f_static[2::3] = mask * inst["mass"][0] * params.gravity / max(mask.sum(), 1.0)
    h_act = jc.T @ f_static + rng.normal(0.0, rng.uniform(5.0, 50.0), params.n_act)
    a_p = np.zeros((n, params.n_pitch))
    for i in range(n):
        cols = pidx[i * npl:(i + 1) * npl]
        j_xz = jc[3 * i:3 * i + 3, cols][[0, 2], :]
        jp = np.linalg.pinv(j_xz)          # (npl x 2), Eq. 19 J^+
        a_p[i, i * npl:(i + 1) * npl] = jp[:, 1] ** 2  # K^C_zz = sum_j (J^+_{j,z})^2 kp_j
    kp_prev = rng.uniform(params.kp_min, 8.0 * params.kp_min, params.n_pitch)
    e_tank = rng.uniform(0.0, params.e_max, n)
    e_tank[rng.random(n) < 0.2] = 0.0
    inst.update({
        "h_act": h_act,
        "kp_prev": kp_prev,
        "q_err": rng.normal(0.0, 0.02, params.n_pitch),
        "qd_err": rng.normal(0.0, 0.1, params.n_pitch),
        "a_p": a_p,
        "kc_des": (a_p @ kp_prev) * rng.uniform(0.5, 2.0, n),
        "e_tank": e_tank,
    })
    return inst


def random_instance(name: str, rng: np.random.Generator, params=None) -> dict[str, np.ndarray]:
    """A feasible instance of formulation ``name`` (dispatches to the module's generator)."""
    from .registry import get
    module = get(name)
    return module.random_instance(rng, params if params is not None else module.Params())
