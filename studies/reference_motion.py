"""Independent reference models of the motion formulations, written from the paper.

* ``solve_reference_jerk_mpc``: Eq. 1 and 1a in cvxpy with explicit state variables per step
  and the LIP dynamics as equality constraints (the CasADi model condenses them away).
* ``solve_reference_ik_cascade``: Eq. 2, 2a, 2b in cvxpy as two separate solves, Eq. 2b as
  the equality it is (the CasADi model eliminates it through the null space of J1).

Each cvxpy model is parameterized (DPP), built once per Params and re-solved, so benchmarking
it against the generated solvers is fair.
* ``solve_ipopt_jerk_mpc`` / ``solve_ipopt_ik_cascade``: a third opinion, casadi nlpsol
  (Ipopt) on the formulation's own ``declare(params)``.

All return dicts with the same output names as the casadi Functions. Clarabel is run with
tight tolerances so that a 1e-5 relative comparison measures the models, not the solvers.
"""
from __future__ import annotations

import warnings
from functools import lru_cache

import casadi as ca
import cvxpy as cp
import numpy as np

from vsloco.formulations import ik_cascade, jerk_mpc

CLARABEL_OPTS = dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10,
                     max_iter=400)


def _solve(prob: cp.Problem) -> None:
    with warnings.catch_warnings():
        # "may be inaccurate" (ill-conditioned IK directions, lambda = 1e-4): the status is
        # checked below and the comparison measures the difference anyway
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=cp.CLARABEL, **CLARABEL_OPTS)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RuntimeError(f"clarabel: status {prob.status}")


# ---------------------------------------------------------------- jerk MPC (Eq. 1, 1a)

class JerkMpcReference:
    """Eq. 1-1a as a parameterized (DPP) cvxpy problem, built once per Params.

    States s_k = [x, xd, xdd] per axis at t_{k0}, ..., t_{k0+N} are variables, the exact
    integration of a constant jerk over one period is an equality per step, the ZMP is a
    variable tied to the LIP relation, and each polygon row is a . zmp_k <= b - margin |a|
    (+ |a| s_k with ``soft_polygon``: one nonnegative slack per step, in metres, penalized by
    slack_l1 sum(s) + slack_l2/2 sum(s^2)).
    """

    def __init__(self, params: jerk_mpc.Params):
        self.params = params
        n, dt, kh = params.horizon, params.dt, params.n_halfplanes
        self.pos, self.vel, self.acc = (cp.Variable((n + 1, 2)) for _ in range(3))
        self.jerk = cp.Variable((n, 2))
        self.zmp = cp.Variable((n, 2))
        self.s0 = cp.Parameter((3, 2))            # x0 transposed: rows pos, vel, acc
        self.z_over_g = cp.Parameter(nonneg=True)  # com_height / gravity
        self.offset = cp.Parameter((1, 2))         # CoM - base centre
        self.zmp_ref, self.xb_ref = cp.Parameter((n, 2)), cp.Parameter((n, 2))
        self.normals = cp.Parameter((n * kh, 2))
        self.bound = cp.Parameter(n * kh)          # b - margin |a|
        pos, vel, acc, jerk, zmp = self.pos, self.vel, self.acc, self.jerk, self.zmp
        cons = [pos[0] == self.s0[0], vel[0] == self.s0[1], acc[0] == self.s0[2]]
        # exact integration of a constant jerk over [t_k, t_k + dt]
        cons += [
            pos[1:] == pos[:-1] + dt * vel[:-1] + dt ** 2 / 2 * acc[:-1] + dt ** 3 / 6 * jerk,
            vel[1:] == vel[:-1] + dt * acc[:-1] + dt ** 2 / 2 * jerk,
            acc[1:] == acc[:-1] + dt * jerk,
            zmp == pos[1:] - self.z_over_g * acc[1:],  # LIP: x_zmp = x_com - z / g xdd_com
        ]
        # Eq. 1a: row r of the polygon constrains the ZMP of step r // K, softened (when
        # params.soft_polygon) by the slack of that step times |a_r|: s_k is a distance in metres
        step_of_row = np.kron(np.eye(n), np.ones((kh, 1)))
        self.row_norm = cp.Parameter(n * kh, nonneg=True)
        self.slack = cp.Variable(n, nonneg=True)
        rows = cp.sum(cp.multiply(self.normals, step_of_row @ zmp), axis=1)
        if params.soft_polygon:
            cons.append(rows <= self.bound + cp.multiply(self.row_norm, step_of_row @ self.slack))
        else:
            cons += [rows <= self.bound, self.slack == 0]
        base = pos[1:] - np.ones((n, 1)) @ self.offset  # base centre = CoM - offset
        self.terms = {
            "jerk_cost": params.alpha / 2 * cp.sum_squares(jerk),
            "zmp_cost": params.beta / 2 * cp.sum_squares(zmp - self.zmp_ref),
            "base_cost": params.gamma / 2 * cp.sum_squares(base - self.xb_ref),
            # exact L1 penalty plus a small quadratic term
            "polygon_slack_cost": params.slack_l1 * cp.sum(self.slack)
            + params.slack_l2 / 2 * cp.sum_squares(self.slack),
        }
        self.problem = cp.Problem(cp.Minimize(sum(self.terms.values())), cons)
        assert self.problem.is_dpp()

    def __call__(self, instance: dict) -> dict[str, np.ndarray]:
        inst = jerk_mpc.check_instance(self.params, instance)
        self.s0.value = inst["x0"].T
        self.z_over_g.value = float(inst["com_height"][0, 0]) / self.params.gravity
        self.offset.value = inst["com_offset"].reshape(1, 2)
        self.zmp_ref.value, self.xb_ref.value = inst["zmp_ref"], inst["xb_ref"]
        a = inst["polygon_a"]
        bound = inst["polygon_b"].ravel() - float(inst["margin"][0, 0]) * np.linalg.norm(a, axis=1)
        norm = np.linalg.norm(a, axis=1)
        self.normals.value, self.bound.value, self.row_norm.value = a, bound, norm
        _solve(self.problem)
        pos = self.pos.value[1:]
        zmp = pos - self.z_over_g.value * self.acc.value[1:]
        kh = self.params.n_halfplanes
        excess = np.sum(a * np.repeat(zmp, kh, axis=0), axis=1) - bound
        # metres outside each row's half-plane; a padded row (zero normal) is never violated
        violation = np.where(norm > 0, np.maximum(excess, 0.0) / np.where(norm > 0, norm, 1.0), 0.0)
        return {
            "com_pos": pos, "com_vel": self.vel.value[1:], "com_acc": self.acc.value[1:],
            "jerk": self.jerk.value, "zmp": zmp, "base_pos": pos - self.offset.value,
            **{k: float(t.value) for k, t in self.terms.items()},
            "cost": float(self.problem.value),
            "zmp_slack": np.maximum(self.slack.value, 0.0), "zmp_violation": violation,
            "zmp_violation_max": float(violation.max()),
        }


# ---------------------------------------------------------------- IK cascade (Eq. 2-2b)

def _ik_bounds(params: ik_cascade.Params, inst: dict):
    """Eq. 2a: joint position limits over one control period, and joint velocity limits."""
    q, dt = inst["q_joint"].reshape(-1), params.dt
    lo = np.maximum(-inst["qd_max"].reshape(-1), (inst["q_min"].reshape(-1) - q) / dt)
    hi = np.minimum(inst["qd_max"].reshape(-1), (inst["q_max"].reshape(-1) - q) / dt)
    return lo, hi


def polish_least_squares(j, xd, lam, n_base, lo, hi, x, dual_lo, dual_hi, eq=None):
    """Exact active-set refinement of an interior-point solution of
    min |J x - xd|^2 + lam |x|^2  s.t.  lo <= x[n_base:] <= hi  (and E x = e if ``eq``).

    With lambda = 1e-4 the IK objective is ill-conditioned (curvature 2e-4 along the null
    space of J1) and clarabel, even at 1e-12 tolerances, returns points up to ~1e-5 away from
    the optimum there. Starting from the bounds clarabel reports active (positive multiplier),
    solve the KKT equations exactly, move violated bounds in and wrong-signed ones out (a few
    rounds); accept only a point satisfying every KKT condition, else return ``x`` unchanged.
    Returns (x, polished?).
    """
    nv = j.shape[1]
    h2 = 2.0 * (j.T @ j + lam * np.eye(nv))
    g2 = 2.0 * j.T @ xd
    e_mat, e_rhs = eq if eq is not None else (np.zeros((0, nv)), np.zeros(0))
    scale = max(1.0, float(np.max(np.abs(dual_lo), initial=0)), float(np.max(np.abs(dual_hi), initial=0)))
    act_lo = dual_lo > 1e-7 * scale
    act_hi = (dual_hi > 1e-7 * scale) & ~act_lo
    tol = 1e-10 * max(1.0, float(np.max(np.abs(x))))
    for _ in range(5):
        idx = np.concatenate([np.where(act_lo)[0], np.where(act_hi)[0]])
        rows = np.zeros((len(idx), nv))
        rows[np.arange(len(idx)), n_base + idx] = 1.0
        c = np.vstack([e_mat, rows])
        d = np.concatenate([e_rhs, lo[act_lo], hi[act_hi]])
        kkt = np.block([[h2, c.T], [c, np.zeros((len(d), len(d)))]])
        # (no rows: full rank; numpy 2.0's matrix_rank raises on an empty matrix)
        if len(d) and np.linalg.matrix_rank(c) < len(d):
            return x, False  # degenerate active set: multipliers not unique
        sol = np.linalg.solve(kkt, np.concatenate([g2, d]))
        xp, nu = sol[:nv], sol[nv:][len(e_rhs):]
        n_lo = int(act_lo.sum())
        # Lagrangian f + nu' (C x - d): nu <= 0 on an active lower bound, >= 0 on an upper
        wrong_lo = np.zeros_like(act_lo)
        wrong_lo[np.where(act_lo)[0]] = nu[:n_lo] > 1e-9 * scale
        wrong_hi = np.zeros_like(act_hi)
        wrong_hi[np.where(act_hi)[0]] = nu[n_lo:] < -1e-9 * scale
        qj = xp[n_base:]
        viol_lo, viol_hi = qj < lo - tol, qj > hi + tol
        if not (wrong_lo.any() or wrong_hi.any() or viol_lo.any() or viol_hi.any()):
            return xp, True
        act_lo = (act_lo & ~wrong_lo) | viol_lo
        act_hi = (act_hi & ~wrong_hi) | viol_hi
    return x, False


class IkCascadeReference:
    """Eq. 2 for i = 1, then Eq. 2 for i = 2 with Eq. 2b J1 qd2 = J1 qd1* (the equality as
    written); Eq. 2a on both. Two parameterized (DPP) cvxpy problems, solved one after the
    other by clarabel, built once per Params; each clarabel solution is refined by
    ``polish_least_squares`` (counts in ``self.polished`` / ``self.raw``)."""

    def __init__(self, params: ik_cascade.Params):
        self.params = params
        nv, nj, nb, lam = params.nv, params.n_joints, params.n_base, params.lam
        self.j1, self.xd1 = cp.Parameter((params.n_task1, nv)), cp.Parameter(params.n_task1)
        self.j2, self.xd2 = cp.Parameter((params.n_task2, nv)), cp.Parameter(params.n_task2)
        self.lo, self.hi = cp.Parameter(nj), cp.Parameter(nj)
        self.keep = cp.Parameter(params.n_task1)  # J1 qd1*
        self.qd1, self.qd2 = cp.Variable(nv), cp.Variable(nv)
        self.polished = self.raw = 0

        def level(j, xd, qd, extra):
            cost = cp.sum_squares(j @ qd - xd) + lam * cp.sum_squares(qd)  # Eq. 2
            cons = [qd[nb:] >= self.lo, qd[nb:] <= self.hi] + extra          # Eq. 2a
            return cp.Problem(cp.Minimize(cost), cons)

        self.p1 = level(self.j1, self.xd1, self.qd1, [])
        self.p2 = level(self.j2, self.xd2, self.qd2, [self.j1 @ self.qd2 == self.keep])  # Eq. 2b
        assert self.p1.is_dpp() and self.p2.is_dpp()

    def _solve_level(self, prob, qd, j, xd, lo, hi, eq=None):
        _solve(prob)
        x, ok = polish_least_squares(j, xd, self.params.lam, self.params.n_base, lo, hi, qd.value,
                                     prob.constraints[0].dual_value, prob.constraints[1].dual_value,
                                     eq)
        self.polished += ok
        self.raw += not ok
        cost = float(np.sum((j @ x - xd) ** 2) + self.params.lam * np.sum(x ** 2))
        return x, cost

    def __call__(self, instance: dict) -> dict[str, np.ndarray]:
        inst = ik_cascade.check_instance(self.params, instance)
        j1, xd1 = inst["J1"], inst["xd1"].reshape(-1)
        j2, xd2 = inst["J2"], inst["xd2"].reshape(-1)
        lo, hi = _ik_bounds(self.params, inst)
        self.j1.value, self.xd1.value, self.j2.value, self.xd2.value = j1, xd1, j2, xd2
        self.lo.value, self.hi.value = lo, hi
        qd1, cost1 = self._solve_level(self.p1, self.qd1, j1, xd1, lo, hi)
        self.keep.value = j1 @ qd1
        qd, cost2 = self._solve_level(self.p2, self.qd2, j2, xd2, lo, hi, (j1, j1 @ qd1))
        return {
            "qd1": qd1, "qd": qd,
            "task1_error": j1 @ qd - xd1, "task2_error": j2 @ qd - xd2,
            "cost1": cost1, "cost2": cost2, "cost": cost2,
        }


@lru_cache(maxsize=16)
def reference_model(name: str, params):
    """The cvxpy model of ``name`` for ``params`` (built once, re-solved per instance)."""
    return {"jerk_mpc": JerkMpcReference, "ik_cascade": IkCascadeReference}[name](params)


def solve_reference_jerk_mpc(params: jerk_mpc.Params, instance: dict) -> dict[str, np.ndarray]:
    """Eq. 1-1a solved by clarabel (see JerkMpcReference)."""
    return reference_model(jerk_mpc.NAME, params)(instance)


def solve_reference_ik_cascade(params: ik_cascade.Params, instance: dict) -> dict[str, np.ndarray]:
    """Eq. 2-2b solved by clarabel (see IkCascadeReference)."""
    return reference_model(ik_cascade.NAME, params)(instance)


# ---------------------------------------------------------------- Ipopt third opinion

@lru_cache(maxsize=16)
def _ipopt_solvers(name: str, params):
    """Per (formulation, params): [(declaration, nlpsol, bounds Function)] for each level."""
    decls = jerk_mpc.declare(params) if name == "jerk_mpc" else ik_cascade.declare(params)
    decls = decls if isinstance(decls, tuple) else (decls,)
    out = []
    for k, decl in enumerate(decls):
        solver = ca.nlpsol(f"{name}_ipopt{k}", "ipopt", decl.nlp(), {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12,
            "ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes",
            "ipopt.jac_d_constant": "yes", "ipopt.mu_strategy": "adaptive",
            # no bound relaxation (default 1e-8): the MPC's slacks (s >= 0, weighted 1e4 per m)
            # would otherwise sit at -1e-8 and shift the cost by 1e-3
            "ipopt.bound_relax_factor": 0.0,
            # no parameter multipliers: they are not compared, and the slack columns' |a_r| has no
            # derivative on a padded (zero-normal) row
            "calc_lam_p": False,
        })
        bounds = ca.Function("bounds", [decl.p_vec()], [decl.lbg, decl.ubg, decl.lbx, decl.ubx])
        out.append((decl, solver, bounds))
    return out


def _ipopt(level, values: dict):
    """Solve one declared QP with Ipopt; parameters stacked in declaration order."""
    decl, solver, bounds = level
    # column-major, as casadi's vec stacks each parameter matrix
    pv = np.concatenate([np.asarray(values[k], float).reshape(s.shape).ravel(order="F")
                         for k, s in decl.p.items()])
    lbg, ubg, lbx, ubx = (np.array(v).ravel() for v in bounds(pv))
    sol = solver(p=pv, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
    if not solver.stats()["success"]:
        raise RuntimeError(f"ipopt: {solver.stats()['return_status']}")
    return np.array(sol["x"]).ravel(), float(sol["f"])


def solve_ipopt_jerk_mpc(params: jerk_mpc.Params, instance: dict) -> dict[str, np.ndarray]:
    inst = jerk_mpc.check_instance(params, instance)
    (level,) = _ipopt_solvers(jerk_mpc.NAME, params)
    x, f = _ipopt(level, inst)
    n = params.horizon
    return {"jerk": x[:2 * n].reshape(n, 2, order="F"), "zmp_slack": x[2 * n:] if params.soft_polygon else np.zeros(n),
            "cost": f}


def solve_ipopt_ik_cascade(params: ik_cascade.Params, instance: dict) -> dict[str, np.ndarray]:
    inst = ik_cascade.check_instance(params, instance)
    level1, level2 = _ipopt_solvers(ik_cascade.NAME, params)
    qd1, f1 = _ipopt(level1, inst)
    p2 = {**inst, "qd1_star": qd1,
          "z_basis": np.array(ik_cascade.nullspace_function(params.n_task1, params.nv)(inst["J1"]))}
    z, f2 = _ipopt(level2, p2)
    d2 = level2[0]
    qd = np.array(ik_cascade.level2_qd(d2)(z, *[p2[k] for k in d2.p_names()])).ravel()
    return {"qd1": qd1, "qd": qd, "cost1": f1, "cost2": f2, "cost": f2}


REFERENCES = {"jerk_mpc": solve_reference_jerk_mpc, "ik_cascade": solve_reference_ik_cascade}
IPOPT = {"jerk_mpc": solve_ipopt_jerk_mpc, "ik_cascade": solve_ipopt_ik_cascade}


def solve_reference(name: str, params, instance: dict) -> dict[str, np.ndarray]:
    """cvxpy + clarabel model of formulation ``name`` (keys of REFERENCES)."""
    return REFERENCES[name](params, instance)


def solve_ipopt(name: str, params, instance: dict) -> dict[str, np.ndarray]:
    """Ipopt (casadi nlpsol) on formulation ``name``'s own declaration (keys of IPOPT)."""
    return IPOPT[name](params, instance)
