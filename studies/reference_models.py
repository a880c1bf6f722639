"""Independent reference models (cvxpy + clarabel), written from the paper's equations.

The force QP (Eq. 5, 6, 6a, 7) and the stiffness-and-force QP (Eq. 18, 18a-e, 19-22) are
written here from the paper, not from the CasADi expressions: A_f and b_f are assembled in
numpy from Eq. 3-5, the friction cones as |f_x| <= mu f_z, the swing feet through their
normal-force bounds only, N from Eq. 21 with numpy's pseudo-inverse, the torque limit as
|tau| <= (1 + eps) tau_c and the tank row in its per-unit-time form of Eq. 18e. Each model is a
parameterized (DPP) cvxpy problem built once per Params and re-solved, so benchmarking it is
fair. The motion formulations' references live in ``reference_motion.py`` (other helper);
``solve_reference`` dispatches to them.

Every ``solve_reference(name, params, instance)`` returns a dict with the casadi Function's
output names for the solution pieces and ``cost``.
"""
from __future__ import annotations

import importlib
import importlib.util
import warnings
from functools import lru_cache

import cvxpy as cp
import numpy as np

from vsloco.formulations import force_qp, stiffness_qp

# Tight tolerances so that a 1e-5 comparison measures the models, not the solvers.
CLARABEL_OPTS = dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10,
                     max_iter=400)


class ReferenceError(RuntimeError):
    """The reference solver did not return an optimal solution."""


def centroidal_map(p_foot_com: np.ndarray, mass: float, com_acc: np.ndarray, gravity: float):
    """A_f and b_f of Eq. 5 with omega_b = omega_b_dot = 0."""
    feet = np.asarray(p_foot_com, float).reshape(-1, 3)
    cols = []
    for p in feet:
        cross = np.array([np.cross(p, e) for e in np.eye(3)]).T  # column k = p x e_k
        cols.append(np.vstack([np.eye(3), cross]))
    a_f = np.hstack(cols)
    g_c = np.array([0.0, 0.0, -gravity])
    b_f = np.concatenate([mass * (np.asarray(com_acc, float).ravel() - g_c), np.zeros(3)])
    return a_f, b_f


class _ForceModel:
    """Eq. 6-6a with the contact-force variables ``f`` for one stance pattern.

    Swing feet get f_i = 0 as an equality (Sec. 2.3); an interior-point solver cannot work
    with the equivalent pair of bounds 0 <= f_z <= 0, so each stance pattern is its own problem.
    """

    def __init__(self, params: force_qp.Params, stance: tuple[bool, ...]):
        n = params.n_feet
        self.params = params
        self.f = cp.Variable(3 * n)
        self.a_f = cp.Parameter((6, 3 * n))
        self.b_f = cp.Parameter(6)
        self.jt = cp.Parameter((params.n_act, 3 * n))   # (J_c S^T)^T
        f = self.f
        self.cost = (params.alpha1 * cp.sum_squares(self.a_f @ f - self.b_f)
                     + params.alpha2 * cp.sum_squares(self.jt @ f)   # ||f||_W^2, Eq. 7
                     + params.f_reg * cp.sum_squares(f)
                     + params.tangential_reg * sum(cp.square(f[3 * i]) + cp.square(f[3 * i + 1])
                                                   for i in range(n)))
        # affine rows e <= 0 (Eq. 6a: |f_x|, |f_y| <= mu f_z; fz_min <= f_z <= fz_max) and e == 0
        self.ineq: list[cp.Expression] = []
        self.eq: list[cp.Expression] = []
        for i, on in enumerate(stance):
            fx, fy, fz = f[3 * i], f[3 * i + 1], f[3 * i + 2]
            if on:
                self.ineq.append(cp.hstack([fx - params.mu * fz, -fx - params.mu * fz,
                                            fy - params.mu * fz, -fy - params.mu * fz,
                                            params.fz_min - fz, fz - params.fz_max]))
            else:
                self.eq.append(f[3 * i:3 * i + 3])  # swing foot: f_i = 0 (Sec. 2.3)

    def set(self, inst: dict) -> None:
        p = self.params
        a_f, b_f = centroidal_map(inst["p_foot_com"], float(np.ravel(inst["mass"])[0]),
                                  inst["com_acc_des"], p.gravity)
        self.a_f.value, self.b_f.value = a_f, b_f
        self.jt.value = np.asarray(inst["jc_act"], float).T


def _stance(inst: dict) -> tuple[bool, ...]:
    return tuple(bool(m > 0.5) for m in np.asarray(inst["contact_mask"], float).ravel())


def _clarabel(prob: cp.Problem) -> None:
    """Clarabel at tight tolerances, relaxed in two steps if it stalls before reaching them."""
    last = None
    for tol in (1e-12, 1e-10, 1e-9):
        opts = dict(CLARABEL_OPTS, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        try:
            with warnings.catch_warnings():  # an inaccurate status is handled below
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=cp.CLARABEL, **opts)
        except cp.error.SolverError as exc:
            last = str(exc)
            continue
        if prob.status == cp.OPTIMAL:
            return
        last = prob.status
    raise ReferenceError(f"clarabel: {last}")


def _problem(cost, ineq, eq) -> cp.Problem:
    return cp.Problem(cp.Minimize(cost), [e <= 0 for e in ineq] + [e == 0 for e in eq])


def _solve_polished(prob: cp.Problem, cost, ineq, eq, feas_tol: float = 1e-9) -> bool:
    """Solve with clarabel, then polish on its active set (as OSQP's polish does).

    The stiffness QP's force directions are weakly curved (alpha2 W ~ 1e-5) next to
    alpha6 = 1e6, so an interior-point solution is only accurate to about 1e-4 there. The
    polish re-solves with the rows the interior-point solution marks active (multiplier larger
    than slack, or slack below 1e-7) as equalities and the others dropped (an
    equality-constrained QP, solved to machine precision), and keeps that point only if it
    satisfies every dropped row and every kept row's multiplier has the sign of an
    inequality. Returns whether a polished point was kept.
    """
    _clarabel(prob)
    variables = prob.variables()
    saved = [v.value.copy() for v in variables]
    value = float(prob.value)
    slack = [-np.ravel(e.value) for e in ineq]
    lam = [np.ravel(c.dual_value) for c in prob.constraints[:len(ineq)]]
    candidates = [
        [np.flatnonzero(l > s) for s, l in zip(slack, lam)],
        [np.flatnonzero(s <= 1e-7 * (1.0 + np.abs(s))) for s in slack],
    ]
    for active in candidates:
        if _try_active_set(cost, ineq, eq, active, value, feas_tol):
            return True
    for v, val in zip(variables, saved):
        v.value = val
    return False


def _try_active_set(cost, ineq, eq, active, value, feas_tol) -> bool:
    rows = [e[idx] for e, idx in zip(ineq, active) if idx.size]
    eq_prob = cp.Problem(cp.Minimize(cost), [r == 0 for r in rows] + [e == 0 for e in eq])
    try:
        eq_prob.solve(solver=cp.CLARABEL, **CLARABEL_OPTS)
    except cp.error.SolverError:
        return False
    if eq_prob.status != cp.OPTIMAL:
        return False
    feasible = all(np.all(np.ravel(e.value) <= feas_tol * (1.0 + np.abs(np.ravel(e.value))))
                   for e in ineq)
    duals = [np.ravel(c.dual_value) for c in eq_prob.constraints[:len(rows)]]
    signs = all(np.all(d >= -1e-6 * (1.0 + np.max(np.abs(d), initial=0.0))) for d in duals)
    return feasible and signs and float(eq_prob.value) <= value + 1e-9 * (1.0 + abs(value))


class _PerStance:
    """Builds one parameterized problem per stance pattern, lazily."""

    def __init__(self, params):
        self.params = params
        self._models: dict = {}

    def model(self, inst: dict):
        key = _stance(inst)
        if key not in self._models:
            self._models[key] = self._make(key)
        return self._models[key]


class ForceQPReference(_PerStance):
    """Eq. 6 / 6a as parameterized cvxpy problems."""

    def _make(self, stance):
        m = _ForceModel(self.params, stance)
        m.problem = _problem(m.cost, m.ineq, m.eq)
        return m

    def __call__(self, inst: dict, polish: bool = True) -> dict[str, np.ndarray]:
        m = self.model(inst)
        m.set(inst)
        if polish:
            _solve_polished(m.problem, m.cost, m.ineq, m.eq)
        else:
            _clarabel(m.problem)
        return {"f_contact": m.f.value.copy(), "cost": float(m.cost.value)}


class _StiffnessModel:
    """Eq. 18 / 18a-18e for one stance pattern (kp = kp_prev + dT kp_dot)."""

    def __init__(self, p: stiffness_qp.Params, stance: tuple[bool, ...]):
        n, npl, m = p.n_feet, len(p.pitch_joints), p.n_pitch
        self.force = _ForceModel(p, stance)
        f = self.force.f
        self.kp_dot = cp.Variable(m)
        self.eps = cp.Variable(m)
        self.a_p = cp.Parameter((n, m))
        self.c_cart = cp.Parameter(n)        # A_p kp_prev - kc_des
        self.null = cp.Parameter((m, m))     # N of Eq. 21
        self.c_null = cp.Parameter(m)        # N kp_prev - beta q_err^2
        self.jt_pitch = cp.Parameter((m, 3 * n))  # pitch rows of (J_c S^T)^T
        self.tau0 = cp.Parameter(m)          # tau at f = 0, kp_dot = 0
        self.q_err = cp.Parameter(m)
        self.q_err_sq = cp.Parameter(m, nonneg=True)
        self.kp_lo = cp.Parameter(m)         # kp_min - kp_prev
        self.budget = cp.Parameter(n)        # sum kd qd_err^2 + E / dT per leg
        dt = p.dt
        self.tau = self.tau0 - self.jt_pitch @ f + dt * cp.multiply(self.q_err, self.kp_dot)
        cost = (self.force.cost
                + p.alpha3 * cp.sum_squares(dt * self.a_p @ self.kp_dot + self.c_cart)
                + p.alpha4 * cp.sum_squares(dt * self.null @ self.kp_dot + self.c_null)
                + p.alpha5 * cp.sum_squares(self.kp_dot)
                + p.alpha6 * cp.sum_squares(self.eps))
        tank_power = 0.5 * cp.multiply(self.q_err_sq, self.kp_dot)
        lim = cp.multiply(p.tau_c, 1 + self.eps)
        tank = [cp.hstack([cp.sum(tank_power[i * npl:(i + 1) * npl]) for i in range(n)])
                - self.budget] if p.tank_rows else []                   # Eq. 18e per leg, unless off
        self.ineq = list(self.force.ineq) + [
            self.kp_lo - dt * self.kp_dot,                              # Eq. 18b
            -self.eps,                                                  # Eq. 18c
            self.tau - lim, -self.tau - lim,                            # Eq. 18d, |tau| split
            *tank,
        ]
        self.eq = list(self.force.eq)
        self.cost = cost
        self.problem = _problem(cost, self.ineq, self.eq)
        # Stage 2 (see StiffnessQPReference): f and eps with kp_dot fixed at its stage-1 value.
        self.tau_fixed = cp.Parameter(m)     # tau0 + dT q_err * kp_dot
        tau2 = self.tau_fixed - self.jt_pitch @ f
        self.cost2 = self.force.cost + p.alpha6 * cp.sum_squares(self.eps)
        self.ineq2 = list(self.force.ineq) + [-self.eps, tau2 - lim, -tau2 - lim]
        self.problem2 = _problem(self.cost2, self.ineq2, self.eq)


class StiffnessQPReference(_PerStance):
    """Eq. 18 / 18a-18e as parameterized cvxpy problems, solved in two clarabel stages.

    Stage 1 solves the whole QP. Its objective is of order 1e8 (Cartesian stiffness errors of
    thousands of N/m squared), so clarabel's relative gap leaves the weakly curved force
    directions (alpha2 W ~ 1e-5) and the slacks inaccurate by about 1e-4, while kp_dot, which
    alpha5 curves strongly, is accurate to about 1e-10. Stage 2 fixes kp_dot at that value and
    re-solves for (f, eps), an objective of order 1..1e4, then polishes on the active set.
    Because the QP is strictly convex, the minimizer over (f, eps) at the optimal kp_dot is the
    optimal (f, eps).
    """

    def _make(self, stance):
        return _StiffnessModel(self.params, stance)

    def __call__(self, inst: dict, polish: bool = True) -> dict[str, np.ndarray]:
        p = self.params
        m = self.model(inst)
        m.force.set(inst)
        n, npl = p.n_feet, len(p.pitch_joints)
        a_p = np.asarray(inst["a_p"], float).reshape(n, p.n_pitch)
        kp_prev = np.asarray(inst["kp_prev"], float).ravel()
        q_err = np.asarray(inst["q_err"], float).ravel()
        qd_err = np.asarray(inst["qd_err"], float).ravel()
        null = np.eye(p.n_pitch) - np.linalg.pinv(a_p) @ a_p        # Eq. 21
        kp_track = p.beta * q_err ** 2                              # Eq. 22
        if p.null_space_target == "high_gain_shape":               # the nominal shape, scaled
            kp_nom = np.tile(np.asarray(p.kp_nominal_leg, float), n)
            kc_nom = a_p @ kp_nom                                   # one entry per leg
            scale = np.repeat(np.asarray(inst["kc_des"], float).ravel() / kc_nom, npl)
            kp_track = kp_track + null @ (scale * kp_nom)
        jc = np.asarray(inst["jc_act"], float)
        pidx = p.pitch_index
        h_pitch = np.asarray(inst["h_act"], float).ravel()[pidx]
        m.a_p.value = a_p
        m.c_cart.value = a_p @ kp_prev - np.asarray(inst["kc_des"], float).ravel()
        m.null.value = null
        m.c_null.value = null @ kp_prev - kp_track
        m.jt_pitch.value = jc[:, pidx].T
        m.tau0.value = h_pitch + kp_prev * q_err + p.kd * qd_err    # Eq. 8-9 at f = 0
        m.q_err.value = q_err
        m.q_err_sq.value = q_err ** 2
        m.kp_lo.value = p.kp_min - kp_prev
        diss = (p.kd * qd_err ** 2).reshape(n, npl).sum(axis=1)
        m.budget.value = diss + np.asarray(inst["e_tank"], float).ravel() / p.dt
        _clarabel(m.problem)
        kp_dot = m.kp_dot.value.copy()
        if polish:
            m.tau_fixed.value = m.tau0.value + p.dt * q_err * kp_dot
            _solve_polished(m.problem2, m.cost2, m.ineq2, m.eq)
        return {"f_contact": m.force.f.value.copy(), "kp_dot": kp_dot,
                "tau_limit_slack": m.eps.value.copy(), "kp_pitch": kp_prev + p.dt * kp_dot,
                "tau_pitch": np.asarray(m.tau.value).ravel().copy(),
                "cost": float(m.cost.value)}


_OWN = {"force_qp": ForceQPReference, "stiffness_qp": StiffnessQPReference}
PARAMETERIZED = frozenset(_OWN)  # references built once and re-solved (DPP parameters)


def _motion_module():
    if importlib.util.find_spec("vsloco.studies.reference_motion") is None:
        return None
    return importlib.import_module("vsloco.studies.reference_motion")


@lru_cache(maxsize=16)
def reference_solver(name: str, params):
    """A callable instance -> reference outputs for formulation ``name`` (built once per params)."""
    if name in _OWN:
        return _OWN[name](params)
    motion = _motion_module()
    if motion is not None and name in getattr(motion, "REFERENCES", {}):
        fn = motion.REFERENCES[name]
        return lambda inst: fn(params, inst)
    raise KeyError(f"no reference model for formulation {name!r}")


def third_opinion(name: str, params):
    """Ipopt (casadi nlpsol) solver callable for the MPC and the IK, or None."""
    motion = _motion_module()
    table = getattr(motion, "IPOPT", {}) if motion is not None else {}
    if name not in table:
        return None
    fn = table[name]
    return lambda inst: fn(params, inst)


def bench_reference(name: str, params):
    """The reference callable as benchmarked: clarabel on the parameterized problem only
    (no polishing stage) for the QPs of this file, the other helper's model otherwise."""
    if name in _OWN:
        ref = reference_solver(name, params)
        return lambda inst: ref(inst, polish=False)
    motion = _motion_module()
    bench = getattr(motion, "BENCH_REFERENCES", {}) if motion is not None else {}
    if name in bench:
        fn = bench[name]
        return lambda inst: fn(params, inst)
    return reference_solver(name, params)


def solve_reference(name: str, params, instance: dict) -> dict[str, np.ndarray]:
    """Reference solution of ``name`` on one instance (same output names as the Function)."""
    return reference_solver(name, params)(instance)
