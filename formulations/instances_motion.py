"""Seeded random FEASIBLE instances for the motion formulations (jerk MPC, IK cascade).

Each generator returns a dict keyed by the casadi Function's input names; the modules'
``random_instance`` (reached through instances.random_instance) call them.
"""
from __future__ import annotations

import numpy as np

#: legs in the contract's order LF, RF, LB, RB; the paper's swing order (Sec. 2.1)
SWING_ORDER = (0, 3, 1, 2)  # LF -> RB -> RF -> LB
#: counter-clockwise order of the feet around the body: LF, LB, RB, RF
CCW_ORDER = (0, 2, 3, 1)
#: nominal foot positions (m, body frame), roughly CENTAURO's crawl stance
NOMINAL_FEET = np.array([[0.35, 0.25], [0.35, -0.25], [-0.35, 0.25], [-0.35, -0.25]])


def polygon_halfplanes(vertices: np.ndarray, k_rows: int, pad_b: float = 1.0):
    """Half-planes a_r . z <= b_r of a convex CCW polygon, padded to ``k_rows`` rows with a
    zero normal and b = pad_b (always satisfied). Normals are unit length."""
    v = np.asarray(vertices, dtype=float)
    n_v = len(v)
    if n_v > k_rows:
        raise ValueError(f"polygon has {n_v} edges, more than k_rows={k_rows}")
    a = np.zeros((k_rows, 2))
    b = np.full(k_rows, pad_b)
    for i in range(n_v):
        e = v[(i + 1) % n_v] - v[i]
        nrm = np.array([e[1], -e[0]]) / np.linalg.norm(e)  # outward for CCW
        a[i] = nrm
        b[i] = nrm @ v[i]
    return a, b


def crawl_schedule(params, start: int, feet0: np.ndarray, step: np.ndarray):
    """Support feet and foot positions at steps start+1 .. start+N of a periodic crawl.

    Each leg, in SWING_ORDER, gets an all-stance phase of round(t_a/dt) steps then a swing of
    round(t_s/dt) steps that moves its foot by ``step`` (linearly interpolated while in the
    air). Returns (support: list of index tuples, feet: N x 4 x 2 positions).
    """
    n_a = max(1, int(round(params.t_all_stance / params.dt)))
    n_s = max(1, int(round(params.t_swing / params.dt)))
    timeline = []  # (swing leg or None, fraction of swing done)
    for leg in SWING_ORDER[: params.n_legs]:
        timeline += [(None, 0.0)] * n_a
        timeline += [(leg, (j + 1) / n_s) for j in range(n_s)]
    feet = np.array(feet0, dtype=float)
    support, positions = [], []
    for t in range(start + params.horizon + 1):
        leg, frac = timeline[t % len(timeline)]
        now = feet.copy()
        if leg is not None:
            now[leg] = feet[leg] + frac * step
            if frac >= 1.0:
                feet[leg] = feet[leg] + step
        if t > start:
            positions.append(now)
            swinging = leg is not None and frac < 1.0
            support.append(tuple(i for i in CCW_ORDER if not (swinging and i == leg)))
    return support, np.array(positions)


def random_jerk_mpc_instance(rng: np.random.Generator, params) -> dict[str, np.ndarray]:
    """A crawl over a random part of the gait cycle with perturbed feet, rotated and shifted.

    Feasible by construction: every step's zmp can be placed anywhere by that step's jerk
    (its coefficient dt^3/6 - z/g dt is nonzero), and every shrunk support polygon has a
    nonempty interior (margin <= 3 cm, triangles' inradius is about 15 cm).
    """
    n, k_rows = params.horizon, params.n_halfplanes
    yaw = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    shift = rng.uniform(-1.0, 1.0, 2)
    feet0 = NOMINAL_FEET + rng.uniform(-0.03, 0.03, (4, 2))
    step = np.array([rng.uniform(0.0, 0.15), rng.uniform(-0.03, 0.03)])
    start = int(rng.integers(0, max(params.cycle_steps, 1)))
    support, feet = crawl_schedule(params, start, feet0, step)
    feet = feet @ rot.T + shift
    poly_a = np.zeros((n * k_rows, 2))
    poly_b = np.zeros(n * k_rows)
    zmp_ref = np.zeros((n, 2))
    xb_ref = feet.mean(axis=1)  # centre of all feet regardless of contact (Sec. 2.1)
    for k in range(n):
        verts = feet[k][list(support[k])]
        a, b = polygon_halfplanes(verts, k_rows)
        scale = rng.uniform(0.5, 2.0, k_rows)  # unnormalized rows exercise margin * |a|
        poly_a[k * k_rows:(k + 1) * k_rows] = a * scale[:, None]
        poly_b[k * k_rows:(k + 1) * k_rows] = b * scale
        zmp_ref[k] = verts.mean(axis=0)  # centre of the support polygon (Sec. 2.1)
    com_offset = rot @ np.array([0.084 + rng.uniform(-0.02, 0.02), rng.uniform(-0.01, 0.01)])
    x0 = np.zeros((2, 3))
    x0[:, 0] = zmp_ref[0] + rng.uniform(-0.03, 0.03, 2)
    x0[:, 1] = rng.uniform(-0.05, 0.05, 2)
    x0[:, 2] = rng.uniform(-0.1, 0.1, 2)
    return {
        "x0": x0,
        "zmp_ref": zmp_ref,
        "xb_ref": xb_ref,
        "com_height": np.array([[rng.uniform(0.7, 0.9)]]),
        "com_offset": com_offset.reshape(2, 1),
        "polygon_a": poly_a,
        "polygon_b": poly_b.reshape(-1, 1),
        "margin": np.array([[rng.uniform(0.0, 0.03)]]),
    }


def random_infeasible_jerk_mpc_instance(rng: np.random.Generator, params) -> dict[str, np.ndarray]:
    """A crawl instance (`random_jerk_mpc_instance`) that Eq. 1a's hard rows cannot satisfy:
    the CoM starts at 1.5 to 2.5 m/s in a random direction (keeping the ZMP inside would need
    jerks growing like e^{t/0.27}), and a run of 3 to 8 steps has its polygon moved in by
    0.3 m on every edge, which empties it (the triangles' inradius is about 15 cm). Only the
    softened jerk MPC (`jerk_mpc.Params.soft_polygon`) has a solution."""
    inst = random_jerk_mpc_instance(rng, params)
    heading = rng.uniform(-np.pi, np.pi)
    inst["x0"][:, 1] = rng.uniform(1.5, 2.5) * np.array([np.cos(heading), np.sin(heading)])
    n, k_rows = params.horizon, params.n_halfplanes
    length = int(rng.integers(3, 9))
    first = int(rng.integers(0, n - length + 1))
    rows = slice(first * k_rows, (first + length) * k_rows)
    norms = np.linalg.norm(inst["polygon_a"][rows], axis=1)
    inst["polygon_b"][rows, 0] -= 0.3 * norms   # padded rows (zero normal) stay as they are
    return inst


def _skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _floating_base_jacobian(rng, nv: int, m1: int):
    """Task Jacobian shaped like a quadruped's: CoM (3), base orientation (3), feet (3 each).

    Columns: base linear (3), base angular (3), joints split evenly into one block per foot.
    Falls back to a dense random matrix when the dimensions do not split that way.
    """
    nj = nv - 6
    n_feet = (m1 - 6) // 3
    if m1 < 6 or (m1 - 6) % 3 or n_feet == 0 or nj % n_feet:
        return rng.normal(size=(m1, nv))
    per_leg = nj // n_feet
    j = np.zeros((m1, nv))
    j[0:3, 0:3] = np.eye(3)
    j[0:3, 3:6] = _skew(rng.normal(0.0, 0.05, 3))
    j[0:3, 6:] = rng.normal(0.0, 0.05, (3, nj))  # CoM moves a little with every joint
    j[3:6, 3:6] = np.eye(3)
    for f in range(n_feet):
        rows = slice(6 + 3 * f, 9 + 3 * f)
        foot = np.array([rng.choice([-1, 1]) * 0.35, rng.choice([-1, 1]) * 0.25, -0.8])
        j[rows, 0:3] = np.eye(3)
        j[rows, 3:6] = -_skew(foot + rng.normal(0.0, 0.03, 3))
        j[rows, 6 + per_leg * f:6 + per_leg * (f + 1)] = rng.normal(0.0, 0.4, (3, per_leg))
    return j


def random_ik_cascade_instance(rng: np.random.Generator, params) -> dict[str, np.ndarray]:
    """Quadruped-like J1 (cond < 1e3), posture J2 = [0 I], q strictly inside its limits with
    some joints within 2 cm of a limit (so position bounds over dt bind), random task
    velocities large enough that some velocity bounds are active."""
    nv, m1, m2 = params.nv, params.n_task1, params.n_task2
    nj = nv - 6
    for _ in range(100):
        j1 = _floating_base_jacobian(rng, nv, m1)
        if np.linalg.cond(j1) < 1e3:
            break
    if m2 == nj:
        j2 = np.hstack([np.zeros((nj, 6)), np.eye(nj)])
    else:
        j2 = rng.normal(size=(m2, nv))
    q_min = rng.uniform(-2.5, -0.5, nj)
    q_max = rng.uniform(0.5, 2.5, nj)
    q = rng.uniform(q_min + 0.05, q_max - 0.05)
    near = rng.random(nj) < 0.3
    gap = rng.uniform(1e-4, 0.02, nj)
    side = rng.random(nj) < 0.5
    q = np.where(near & side, q_min + gap, np.where(near, q_max - gap, q))
    q_nom = rng.uniform(q_min, q_max)
    return {
        "J1": j1,
        "xd1": rng.normal(0.0, rng.uniform(0.1, 1.5), m1),
        "J2": j2,
        "xd2": rng.uniform(0.5, 5.0) * (j2[:, 6:] @ q_nom - j2[:, 6:] @ q) if m2 == nj
        else rng.normal(0.0, 1.0, m2),
        "q_joint": q,
        "q_min": q_min,
        "q_max": q_max,
        "qd_max": rng.uniform(2.0, 9.0, nj),
    }

