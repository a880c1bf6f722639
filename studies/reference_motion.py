"""Independent reference models of the motion formulations, written from the paper.

* ``solve_reference_jerk_mpc``: Eq. 1 and 1a in cvxpy with explicit state variables per step
  and the LIP dynamics as equality constraints (the CasADi model condenses them away).
* ``solve_reference_ik_cascade``: Eq. 2, 2a, 2b in cvxpy as two separate solves.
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

def solve_reference_jerk_mpc(params: jerk_mpc.Params, instance: dict) -> dict[str, np.ndarray]:
    """Eq. 1-1a: states s_k = [x, xd, xdd] per axis at t_{k0}, ..., t_{k0+N} as variables,
    triple-integrator dynamics over one period with constant jerk as equalities."""
    inst = jerk_mpc.check_instance(params, instance)
    n, dt, kh = params.horizon, params.dt, params.n_halfplanes
    pos = cp.Variable((n + 1, 2))
    vel = cp.Variable((n + 1, 2))
    acc = cp.Variable((n + 1, 2))
    jerk = cp.Variable((n, 2))
    z, g = float(inst["com_height"][0, 0]), params.gravity
    offset = inst["com_offset"].reshape(2)
    cons = [pos[0] == inst["x0"][:, 0], vel[0] == inst["x0"][:, 1], acc[0] == inst["x0"][:, 2]]
    # exact integration of a constant jerk over [t_k, t_k + dt]
    cons += [
        pos[1:] == pos[:-1] + dt * vel[:-1] + dt ** 2 / 2 * acc[:-1] + dt ** 3 / 6 * jerk,
        vel[1:] == vel[:-1] + dt * acc[:-1] + dt ** 2 / 2 * jerk,
        acc[1:] == acc[:-1] + dt * jerk,
    ]
    zmp = pos[1:] - (z / g) * acc[1:]  # LIP: x_zmp = x_com - z / g * xdd_com
    base = pos[1:] - np.ones((n, 1)) @ offset.reshape(1, 2)  # base centre = CoM - offset
    a = inst["polygon_a"].reshape(n, kh, 2)
    b = inst["polygon_b"].reshape(n, kh)
    margin = float(inst["margin"][0, 0])
    for k in range(n):
        # Eq. 1a: ZMP in the support polygon, each edge moved inwards by the margin
        cons.append(a[k] @ zmp[k] <= b[k] - margin * np.linalg.norm(a[k], axis=1))
    jerk_cost = params.alpha / 2 * cp.sum_squares(jerk)
    zmp_cost = params.beta / 2 * cp.sum_squares(zmp - inst["zmp_ref"])
    base_cost = params.gamma / 2 * cp.sum_squares(base - inst["xb_ref"])
    prob = cp.Problem(cp.Minimize(jerk_cost + zmp_cost + base_cost), cons)
    _solve(prob)
    zmp_v = pos.value[1:] - (z / g) * acc.value[1:]
    slack = np.concatenate([b[k] - margin * np.linalg.norm(a[k], axis=1) - a[k] @ zmp_v[k]
                            for k in range(n)])
    return {
        "com_pos": pos.value[1:], "com_vel": vel.value[1:], "com_acc": acc.value[1:],
        "jerk": jerk.value, "zmp": zmp_v, "base_pos": pos.value[1:] - offset,
        "jerk_cost": float(jerk_cost.value), "zmp_cost": float(zmp_cost.value),
        "base_cost": float(base_cost.value), "cost": float(prob.value),
        "polygon_slack": slack,
    }


# ---------------------------------------------------------------- IK cascade (Eq. 2-2b)

def _ik_bounds(params: ik_cascade.Params, inst: dict):
    """Eq. 2a: joint position limits over one control period, and joint velocity limits."""
    q, dt = inst["q_joint"].reshape(-1), params.dt
    lo = np.maximum(-inst["qd_max"].reshape(-1), (inst["q_min"].reshape(-1) - q) / dt)
    hi = np.minimum(inst["qd_max"].reshape(-1), (inst["q_max"].reshape(-1) - q) / dt)
    return lo, hi


def solve_reference_ik_cascade(params: ik_cascade.Params, instance: dict) -> dict[str, np.ndarray]:
    """Eq. 2 for i = 1, then Eq. 2 for i = 2 with Eq. 2b J1 qd2 = J1 qd1*; Eq. 2a on both."""
    inst = ik_cascade.check_instance(params, instance)
    lam = params.lam
    j1, xd1 = inst["J1"], inst["xd1"].reshape(-1)
    j2, xd2 = inst["J2"], inst["xd2"].reshape(-1)
    lo, hi = _ik_bounds(params, inst)
    n_base = params.nv - params.n_joints

    qd1 = cp.Variable(params.nv)
    cost1 = cp.sum_squares(j1 @ qd1 - xd1) + lam * cp.sum_squares(qd1)
    p1 = cp.Problem(cp.Minimize(cost1), [qd1[n_base:] >= lo, qd1[n_base:] <= hi])
    _solve(p1)
    qd1_star = qd1.value

    qd2 = cp.Variable(params.nv)
    cost2 = cp.sum_squares(j2 @ qd2 - xd2) + lam * cp.sum_squares(qd2)
    p2 = cp.Problem(cp.Minimize(cost2), [qd2[n_base:] >= lo, qd2[n_base:] <= hi,
                                         j1 @ qd2 == j1 @ qd1_star])
    _solve(p2)
    qd = qd2.value
    return {
        "qd1": qd1_star, "qd": qd,
        "task1_error": j1 @ qd - xd1, "task2_error": j2 @ qd - xd2,
        "cost1": float(p1.value), "cost2": float(p2.value), "cost": float(p2.value),
    }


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
    return {"jerk": x.reshape(params.horizon, 2, order="F"), "cost": f}


def solve_ipopt_ik_cascade(params: ik_cascade.Params, instance: dict) -> dict[str, np.ndarray]:
    inst = ik_cascade.check_instance(params, instance)
    level1, level2 = _ipopt_solvers(ik_cascade.NAME, params)
    qd1, f1 = _ipopt(level1, inst)
    p2 = {**inst, "qd1_star": qd1}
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
