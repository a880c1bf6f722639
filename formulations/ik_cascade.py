"""Whole-body IK as a cascade of two QPs over the generalized velocity (Sec. 2.2, Eq. 2-2b).

Level i (i = 1, 2): qd_i* = argmin |J_i qd - xd_i|^2 + lambda |qd|^2            (Eq. 2)
                    s.t. joint position and velocity limits                     (Eq. 2a)
                         J_1 qd = J_1 qd_1*   (level 2 only)                    (Eq. 2b)

Tasks (Table 1): level 1 stacks CoM (3), base orientation (3) and the feet (4 x 3) = 18 rows;
level 2 is the posture. The paper's level-2 task regulates the upper body; this model's upper
body is lumped into the pelvis, so level 2 regulates the 20 leg joints toward a nominal
posture (J2 = [0 I], xd2 = gain (q_nom - q), formed by the caller).

Eq. 2a on both levels, joints only (base velocities unbounded):
    max(-qd_max, (q_min - q)/dt) <= qd_joint <= min(qd_max, (q_max - q)/dt)
i.e. joint position limits as velocity bounds over one control period ``dt``.

Eq. 2b is imposed by parametrizing level 2 over the null space of J1 (qd = qd1* + Z z, see
``declare``), an equivalent form, because DAQP fails on degenerate instances of
the equality form; qd1* is feasible for level 2 (z = 0), so level 2 is feasible whenever
level 1 is. One casadi Function solves both levels (two conic calls in one graph). The
verification model (studies/reference_motion.py) keeps Eq. 2b as written. Each level's QP
data are written out in matrix form (``declare(...)[i].data``) instead of 4 MB of
differentiated SX; the null-space basis is one scalar (SX) function, evaluated once per call
(`nullspace_function`): the generated C is 0.9 MB, about 9 s of gcc -O3, and its evaluation
a third of the matrix-valued form's (36 against 108 us on recorded walk inputs).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vsloco.formulations import qp_build
from vsloco.formulations.qp_build import FormulationError, QpDeclaration

NAME = "ik_cascade"

INPUT_NAMES = ("J1", "xd1", "J2", "xd2", "q_joint", "q_min", "q_max", "qd_max")
OUTPUT_NAMES = ("qd1", "qd", "task1_error", "task2_error", "level1_drift", "cost1", "cost2", "cost",
                "stationarity1", "primal_infeasibility1", "complementarity1", "stationarity2",
                "primal_infeasibility2", "complementarity2", "success1", "success2", "success")


@dataclass(frozen=True)
class Params:
    """Parameters of the IK cascade (Eq. 2, 2a, 2b)."""

    nv: int = 26
    """-, generalized velocity dimension 6 + n; default 26 (floating base + 20 leg joints,
    CENTAURO legs model, formulations contract). Range [7, 100]: derived from the robot model (26)
    at set-up."""
    n_base: int = 6
    """-, unactuated floating-base velocities (first entries of qd); default 6 (Sec. 2.2).
    Range [0, 6]: a floating base has six velocities (derived at set-up)."""
    n_task1: int = 18
    """-, level-1 task rows m_1: CoM 3 + base orientation 3 + feet 4x3; default 18 (Table 1).
    At most nv: with nv rows (a point-foot quadruped's 18) level 1 fixes every velocity and
    level 2 keeps its solution. Range [1, 100]: derived from the controller's task layout at
    set-up."""
    n_task2: int = 20
    """-, level-2 task rows m_2: posture of the 20 joints; default 20 (Table 1, see module doc).
    Range [1, 100]: derived from the robot model (20) at set-up."""
    dt: float = 0.005
    """s, control period over which joint position limits become velocity bounds (Eq. 2a);
    default 0.005 (IK at 200 Hz, Sec. 2.2). Range [1e-4, 0.1]: controller.control_dt's (derived at
    set-up)."""
    lam: float = 1e-4
    """-, velocity regularization lambda (Eq. 2); default 1e-4 (Sec. 2.2). Range [0, 1]: the tasks'
    rows are in metres and radians; a regularization above 1 outweighs them."""
    kkt_tol: float = 1e-6
    """-, KKT residual (inf-norm) under which ``success1``/``success2`` are 1; default 1e-6,
    project choice. Range [1e-12, 1e-2]: as the jerk MPC's kkt_tol."""

    def __post_init__(self):
        qp_build.validate_fields(self, positive=("dt", "lam", "kkt_tol"),
                                 positive_int=("nv", "n_task1", "n_task2"))
        if not isinstance(self.n_base, (int, np.integer)) or not 0 <= self.n_base < self.nv:
            raise ValueError(f"n_base: must be an integer in [0, nv), got {self.n_base!r}")
        if self.n_task1 > self.nv:
            raise ValueError(f"n_task1: level 1 can hold at most nv = {self.nv} rows, got {self.n_task1}")

    @property
    def n_joints(self) -> int:
        return self.nv - self.n_base

    @property
    def input_shapes(self) -> dict[str, tuple[int, int]]:
        nj = self.n_joints
        return {"J1": (self.n_task1, self.nv), "xd1": (self.n_task1, 1),
                "J2": (self.n_task2, self.nv), "xd2": (self.n_task2, 1),
                "q_joint": (nj, 1), "q_min": (nj, 1), "q_max": (nj, 1), "qd_max": (nj, 1)}


def joint_velocity_bounds(params: Params, p: dict):
    """Eq. 2a for the whole qd: base unbounded, joints by velocity and position limits."""
    lo = ca.fmax(-p["qd_max"], (p["q_min"] - p["q_joint"]) / params.dt)
    hi = ca.fmin(p["qd_max"], (p["q_max"] - p["q_joint"]) / params.dt)
    inf = np.inf * ca.DM.ones(params.n_base, 1)
    return ca.vertcat(-inf, lo), ca.vertcat(inf, hi)


def _task_cost(params: Params, j, xd, qd):
    """Eq. 2 objective: |J qd - xd|^2 + lambda |qd|^2."""
    return ca.sumsqr(ca.mtimes(j, qd) - xd) + params.lam * ca.sumsqr(qd)


def nullspace_basis(j1, eps: float = 1e-9):
    """Orthonormal Z (nv x (nv - m1)) with J1 Z = 0, by Householder QR of J1^T (SX/MX/DM).

    With J1^T = H_1 ... H_m1 R, the last nv - m1 columns of Q = H_1 ... H_m1 span null(J1)
    when J1 has full row rank; they are formed by applying the reflections, last first, to
    [0; I] (the full Q is never built). Without pivoting, a (near) rank-deficient column is
    skipped (identity reflection, ``eps``); Z then spans part of the null space: level 2 keeps
    J1 qd = J1 qd1* exactly but has less freedom.
    """
    m1, nv = j1.shape
    a = j1.T
    kind = type(a) if not isinstance(a, ca.DM) else ca.DM
    reflections = []
    for k in range(m1):
        x = a[k:, k]
        nx = ca.norm_2(x)
        sgn = ca.if_else(x[0] >= 0, 1, -1)
        v = ca.vertcat(x[0] + sgn * nx, x[1:])
        nv_ = ca.norm_2(v)
        v = ca.if_else(nv_ > eps, v / ca.fmax(nv_, eps), 0 * v)
        reflections.append(v)
        if k + 1 < m1:  # only the columns still to be reduced
            rest = a[k:, k + 1:]
            a[k:, k + 1:] = rest - 2 * ca.mtimes(v, ca.mtimes(v.T, rest))
    z = ca.vertcat(kind(m1, nv - m1), kind.eye(nv - m1))
    for k in reversed(range(m1)):
        v, rows = reflections[k], z[k:, :]
        z[k:, :] = rows - 2 * ca.mtimes(v, ca.mtimes(v.T, rows))
    return z


@functools.lru_cache(maxsize=None)
def nullspace_function(m1: int, nv: int) -> ca.Function:
    """``nullspace_basis`` as a scalar (SX) casadi Function J1 -> Z: in generated C a straight
    run of about 42,000 operations (7 us), where the matrix-valued (MX) reflections cost
    about ten times as much in copies of slices."""
    j1 = ca.SX.sym("J1", m1, nv)
    return ca.Function("ik_nullspace_basis", [j1], [nullspace_basis(j1)], ["J1"], ["Z"])


def declare(params: Params) -> tuple[QpDeclaration, QpDeclaration]:
    """The two levels (MX). Level 1: Eq. 2 + 2a over qd. Level 2: Eq. 2 + 2a + 2b, with Eq. 2b
    eliminated by qd = qd1* + Z z (Z = nullspace_basis(J1), as `nullspace_function`); its
    decision variable is z.

    Both take INPUT_NAMES; level 2 also takes ``qd1_star`` and ``z_basis``, the null-space basis
    Z of J1 (`nullspace_function`), a parameter so that one evaluation serves the level's data
    and its map from z to qd (`build`). ``level2_qd(decl2)`` maps z to qd.
    Why the null-space form: DAQP, given Eq. 2b as equality rows, reports infeasibility on
    about 1% of random instances where level 1 ends with more than nv - m1 active joint
    bounds (a degenerate vertex: 18 equalities plus > 8 bounds on 26 variables); over z the
    same instances solve. Each level carries its explicit QP data (``data``).
    """
    shapes = params.input_shapes
    nv, nb, lam = params.nv, params.n_base, params.lam
    p = {name: ca.MX.sym(name, *shapes[name]) for name in INPUT_NAMES}
    j1, xd1, j2, xd2 = p["J1"], p["xd1"], p["J2"], p["xd2"]
    lbx, ubx = joint_velocity_bounds(params, p)
    qd = ca.MX.sym("qd", nv)
    cost1 = _task_cost(params, j1, xd1, qd)
    none = ca.DM(0, 1)
    level1 = QpDeclaration(
        x=qd, p=dict(p), f=cost1, g=ca.MX(0, 1), lbg=none, ubg=none, lbx=lbx, ubx=ubx,
        terms={"cost1": cost1},
        data={"h": 2 * (ca.mtimes(j1.T, j1) + lam * ca.DM.eye(nv)),
              "c": -2 * ca.mtimes(j1.T, xd1), "a": ca.DM(0, nv), "lba": none, "uba": none,
              "lbx": lbx, "ubx": ubx, "f0": ca.sumsqr(xd1)})

    qd1_star = ca.MX.sym("qd1_star", nv)
    nz = nv - params.n_task1
    z = ca.MX.sym("z", nz)
    zb = ca.MX.sym("z_basis", nv, nz)  # nullspace_basis(J1)
    qd2 = qd1_star + ca.mtimes(zb, z)  # J1 qd2 = J1 qd1* (Eq. 2b)
    cost2 = _task_cost(params, j2, xd2, qd2)
    m = ca.mtimes(j2, zb)
    r0 = ca.mtimes(j2, qd1_star) - xd2  # level-2 task residual at z = 0
    free = -np.inf * ca.DM.ones(nz), np.inf * ca.DM.ones(nz)
    level2 = QpDeclaration(
        x=z, p=dict(p, qd1_star=qd1_star, z_basis=zb), f=cost2, g=qd2[nb:], lbg=lbx[nb:], ubg=ubx[nb:],
        lbx=free[0], ubx=free[1], terms={"cost2": cost2}, outputs={"qd": qd2},
        data={"h": 2 * (ca.mtimes(m.T, m) + lam * ca.mtimes(zb.T, zb)),
              "c": 2 * (ca.mtimes(m.T, r0) + lam * ca.mtimes(zb.T, qd1_star)),
              "a": zb[nb:, :], "lba": lbx[nb:] - qd1_star[nb:], "uba": ubx[nb:] - qd1_star[nb:],
              "lbx": free[0], "ubx": free[1],
              "f0": ca.sumsqr(r0) + lam * ca.sumsqr(qd1_star)})
    return level1, level2


def level2_qd(level2: QpDeclaration) -> ca.Function:
    """Function (z, *level-2 parameters) -> qd for the level-2 declaration."""
    return ca.Function("level2_qd", [level2.x] + level2.p_list(), [level2.outputs["qd"]])


def build(params: Params, solver: str = "daqp", solver_options: dict | None = None) -> ca.Function:
    """casadi Function ``ik_cascade``: inputs INPUT_NAMES; outputs ``qd1`` (level 1),
    ``qd`` (final), ``task1_error``/``task2_error`` (J qd - xd at the final qd),
    ``level1_drift`` (|J1 (qd - qd1)|_inf, Eq. 2b), ``cost1``, ``cost2``, ``cost`` (= cost2),
    per-level KKT residuals, ``success1``, ``success2`` and ``success``."""
    level1, level2 = declare(params)
    shapes = params.input_shapes
    p_mx = {name: ca.MX.sym(name, *shapes[name]) for name in INPUT_NAMES}
    r1 = qp_build.solve_declared(level1, NAME + "_level1", list(p_mx.values()), solver,
                                 solver_options)
    qd1 = r1.x
    if params.n_task1 < params.nv:
        z_basis = nullspace_function(params.n_task1, params.nv)(p_mx["J1"])  # once for both uses
        p2 = list(p_mx.values()) + [r1.x, z_basis]
        r2 = qp_build.solve_declared(level2, NAME + "_level2", p2, solver, solver_options)
        qd = level2_qd(level2)(r2.x, *p2)
    else:  # level 1 fixes every velocity (nv rows, point-foot legs): level 2 has nothing to choose
        zero = ca.MX(0.0)
        r2 = qp_build.QpSolve(x=ca.MX(0, 1), lam_g=ca.MX(0, 1), lam_x=ca.MX(0, 1),
                              cost=_task_cost(params, p_mx["J2"], p_mx["xd2"], qd1),
                              stationarity=zero, primal_infeasibility=zero, complementarity=zero)
        qd = qd1
    j1, j2 = p_mx["J1"], p_mx["J2"]
    s1 = qp_build.success_flag(r1, params.kkt_tol)
    s2 = qp_build.success_flag(r2, params.kkt_tol)
    out = {
        "qd1": qd1,
        "qd": qd,
        "task1_error": ca.mtimes(j1, qd) - p_mx["xd1"],
        "task2_error": ca.mtimes(j2, qd) - p_mx["xd2"],
        "level1_drift": ca.norm_inf(ca.mtimes(j1, qd - qd1)),
        "cost1": r1.cost,
        "cost2": r2.cost,
        "cost": r2.cost,
        "stationarity1": r1.stationarity,
        "primal_infeasibility1": r1.primal_infeasibility,
        "complementarity1": r1.complementarity,
        "stationarity2": r2.stationarity,
        "primal_infeasibility2": r2.primal_infeasibility,
        "complementarity2": r2.complementarity,
        "success1": s1,
        "success2": s2,
        "success": ca.logic_and(s1, s2),
    }
    return qp_build.function(NAME, p_mx, out, INPUT_NAMES, OUTPUT_NAMES)


def check_instance(params: Params, instance: dict) -> dict[str, np.ndarray]:
    """Shape-check an input dict; returns float arrays reshaped to the Function's shapes."""
    return qp_build.check_inputs(NAME, params.input_shapes, instance)


def random_instance(rng: np.random.Generator, params: Params) -> dict[str, np.ndarray]:
    """A random feasible instance (see instances_motion.random_ik_cascade_instance)."""
    from vsloco.formulations.instances_motion import random_ik_cascade_instance

    return random_ik_cascade_instance(rng, params)
