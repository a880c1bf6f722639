"""Turning a declared QP (symbolic objective and constraints) into a solver call.

A declaration is the problem only: decision variables ``x``, named parameter symbols, a
quadratic objective ``f`` and linear constraints ``lbg <= g <= ubg``, ``lbx <= x <= ubx``.
This module extracts the QP data (H, c, A, bounds) as a function of the parameters, wraps a
casadi ``conic`` of the chosen plugin around it, and forms KKT residuals of the returned
primal/dual pair so that a Function can report an honest ``success`` flag (casadi's
``conic`` exposes its return status only through ``stats()``, which generated code lacks).

The formulation contract (``CONTRACT``): every formulation module has ``NAME``, a frozen
``Params``, ``declare(params)`` (the problem, no solver), ``build(params, solver,
solver_options)`` (the casadi Function), ``INPUT_NAMES`` and ``OUTPUT_NAMES`` (the Function's
inputs and outputs, in order), ``check_instance(params, instance)`` and ``random_instance(rng,
params)``. Every Function is assembled by ``function``, which holds it to its declared names;
``qp_function`` is the whole output assembly of a single declared QP. casadi + numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import casadi as ca
import numpy as np

#: solvers whose casadi interface can be code-generated (see shared/reference/README.md)
CODEGEN_SOLVERS = ("daqp", "osqp", "qrqp")

# Stand-in for an infinite bound gap inside complementarity products (0 * inf is nan).
_BIG = 1e20


CONTRACT = ("NAME", "Params", "declare", "build", "INPUT_NAMES", "OUTPUT_NAMES", "check_instance",
            "random_instance")
"""What every formulation module defines (module docstring)."""


class FormulationError(ValueError):
    """Bad input to a formulation (unknown solver, wrong shape); maps to CLI exit 2."""


def contract_gaps(module) -> list[str]:
    """The names of ``CONTRACT`` that `module` lacks (empty: it keeps the contract)."""
    return [name for name in CONTRACT if not hasattr(module, name)]


@dataclass
class QpDeclaration:
    """One QP, no solver: min f(x; p) s.t. lbg <= g(x; p) <= ubg, lbx <= x <= ubx.

    ``f`` must be quadratic and ``g`` affine in ``x``; bounds may depend on ``p`` only.
    ``p`` maps input names to symbols (their order is the Function's input order).
    ``terms`` maps names of objective terms (summing to ``f``) to expressions of (x, p).
    """

    x: ca.SX
    p: dict[str, ca.SX]
    f: ca.SX
    g: ca.SX
    lbg: ca.SX
    ubg: ca.SX
    lbx: ca.SX
    ubx: ca.SX
    terms: dict[str, ca.SX] = field(default_factory=dict)
    data: dict[str, ca.SX] | None = None
    """Optional explicit QP data (keys h, c, a, lba, uba, lbx, ubx, f0; expressions of p):
    ``f = x'hx/2 + c'x + f0``, ``lba <= a x <= uba``. When given it is used instead of
    differentiating ``f`` and ``g``, which keeps generated C small for structured problems
    (tests check it against the AD-derived data)."""
    outputs: dict[str, ca.SX] = field(default_factory=dict)
    """Further named expressions of (x, p), e.g. the physical solution behind a
    reparametrized decision variable."""

    def p_list(self) -> list[ca.SX]:
        return list(self.p.values())

    def p_names(self) -> list[str]:
        return list(self.p.keys())

    def p_vec(self) -> ca.SX:
        """All parameters stacked into one column (for nlpsol's ``p``)."""
        return ca.vertcat(*[ca.vec(s) for s in self.p.values()])

    def nlp(self) -> dict:
        """The problem as an nlpsol dict, with ``p`` stacked by ``p_vec``."""
        return {"x": self.x, "p": self.p_vec(), "f": self.f, "g": self.g}


_DATA_KEYS = ("h", "c", "a", "lba", "uba", "lbx", "ubx", "f0")


def qp_data_function(decl: QpDeclaration, name: str, from_ad: bool = False) -> ca.Function:
    """Function p -> (h, c, a, lba, uba, lbx, ubx, f0) with f = x'hx/2 + c'x + f0.

    Uses ``decl.data`` when present unless ``from_ad``; otherwise differentiates f and g."""
    if decl.data is not None and not from_ad:
        d = decl.data
        return ca.Function(name, decl.p_list(),
                           [ca.densify(d["h"]), d["c"], ca.densify(d["a"])]
                           + [d[k] for k in _DATA_KEYS[3:]], decl.p_names(), list(_DATA_KEYS))
    x = decl.x
    zero = ca.DM.zeros(x.shape)
    h, grad = ca.hessian(decl.f, x)
    c = ca.substitute(grad, x, zero)
    f0 = ca.substitute(decl.f, x, zero)
    a = ca.jacobian(decl.g, x)
    g0 = ca.substitute(decl.g, x, zero)
    for expr, what in ((h, "objective Hessian"), (a, "constraint Jacobian")):
        if ca.depends_on(expr, x):
            raise FormulationError(f"{name}: {what} depends on x (not a QP)")
    return ca.Function(
        name,
        decl.p_list(),
        [ca.densify(h), c, ca.densify(a), decl.lbg - g0, decl.ubg - g0, decl.lbx, decl.ubx, f0],
        decl.p_names(),
        list(_DATA_KEYS),
    )


def make_conic(name: str, nx: int, ng: int, solver: str, solver_options: dict | None) -> ca.Function:
    """A dense conic of the given plugin that never raises on a failed solve."""
    if not isinstance(solver, str) or not ca.has_conic(solver):
        raise FormulationError(f"solver: unknown casadi qpsol plugin {solver!r}")
    opts = {"error_on_fail": False}
    if solver == "daqp":
        # DAQP measures primal feasibility in its scaled space; at the default 1e-6 it returned
        # joint-velocity bounds violated by 5e-5 on ill-conditioned IK instances
        opts["daqp"] = {"primal_tol": 1e-9}
    elif solver == "osqp":
        # OSQP's defaults (1e-3) are far too loose for a 1e-5 comparison
        opts["osqp"] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polish": True,
                        "verbose": False}
    elif solver == "qrqp":
        opts["print_iter"] = False
        opts["print_header"] = False
    for key, val in (solver_options or {}).items():
        if isinstance(val, dict) and isinstance(opts.get(key), dict):
            opts[key] = {**opts[key], **val}
        else:
            opts[key] = val
    return ca.conic(name, solver, {"h": ca.Sparsity.dense(nx, nx), "a": ca.Sparsity.dense(ng, nx)},
                    opts)


def kkt_residuals(h, c, a, lba, uba, lbx, ubx, x, lam_a, lam_x):
    """Inf-norm KKT residuals of a QP solution in casadi's multiplier convention.

    casadi: grad f + A' lam_a + lam_x = 0, lam > 0 on an active upper bound, < 0 on a lower.
    Returns (stationarity, primal_infeasibility, complementarity) as scalar expressions.
    """
    ax = ca.mtimes(a, x)
    stat = ca.mtimes(h, x) + c + ca.mtimes(a.T, lam_a) + lam_x
    parts = [ca.DM(0)]
    for v, lo, hi in ((ax, lba, uba), (x, lbx, ubx)):
        if v.numel() > 0:
            parts += [ca.mmax(ca.fmax(lo - v, 0)), ca.mmax(ca.fmax(v - hi, 0))]
    primal = ca.mmax(ca.vertcat(*parts))
    # natural-residual complementarity: each multiplier is ~0 or its bound is ~active
    # (min(|lam|, gap) stays meaningful when degenerate active sets make multipliers large)
    comp_parts = [ca.DM(0)]
    for v, lo, hi, lam in ((ax, lba, uba, lam_a), (x, lbx, ubx, lam_x)):
        if v.numel() > 0:
            up = ca.fmin(ca.fmax(lam, 0), ca.fmin(ca.fabs(hi - v), _BIG))
            dn = ca.fmin(ca.fmax(-lam, 0), ca.fmin(ca.fabs(v - lo), _BIG))
            comp_parts += [ca.mmax(up), ca.mmax(dn)]
    comp = ca.mmax(ca.vertcat(*comp_parts))
    return ca.norm_inf(stat), primal, comp


@dataclass
class QpSolve:
    """Symbolic (MX) result of solving one declared QP inside a larger Function."""

    x: ca.MX
    lam_g: ca.MX
    lam_x: ca.MX
    cost: ca.MX
    stationarity: ca.MX
    primal_infeasibility: ca.MX
    complementarity: ca.MX


def solve_declared(decl: QpDeclaration, name: str, p_mx: list[ca.MX], solver: str,
                   solver_options: dict | None, polish_tol: float | None = None) -> QpSolve:
    """Insert data extraction, the conic call and the KKT check into an MX graph.

    With ``polish_tol`` a solution whose KKT residuals exceed it is polished on the solver's
    active set (`_polish`), and the polished pair is kept when its residuals meet it."""
    data = qp_data_function(decl, name + "_data")
    d = data.call(dict(zip(decl.p_names(), p_mx)))
    conic = make_conic(name + "_qp", decl.x.numel(), decl.g.numel(), solver, solver_options)
    sol = conic(h=d["h"], g=d["c"], a=d["a"], lba=d["lba"], uba=d["uba"], lbx=d["lbx"],
                ubx=d["ubx"])
    x, lam_a, lam_x = sol["x"], sol["lam_a"], sol["lam_x"]
    stat, primal, comp = kkt_residuals(d["h"], d["c"], d["a"], d["lba"], d["uba"], d["lbx"],
                                       d["ubx"], x, lam_a, lam_x)
    if polish_tol is not None:
        x, lam_a, lam_x, stat, primal, comp = _polished(d, x, lam_a, lam_x, stat, primal, comp, polish_tol,
                                                        name)
        cost = 0.5 * ca.dot(x, ca.mtimes(d["h"], x)) + ca.dot(d["c"], x) + d["f0"]
    else:
        cost = sol["cost"] + d["f0"]
    return QpSolve(x, lam_a, lam_x, cost, stat, primal, comp)


_POLISH_DELTA = 1e-10
"""Diagonal regularization of the active rows in the polish's factorization (see `_polish`)."""
_POLISH_REFINE = 1
"""Refinement steps of the polish's linear solve against the unregularized KKT system."""


def _polish(d, x, lam_a, lam_x):
    """The KKT point on the active set of (x, lam_a, lam_x): rows and bounds with a nonzero
    multiplier (or equal bounds) held at the bound the multiplier's sign names, the others'
    multipliers zero; a dense LDL' solve of that KKT system, refined. An active-set solver's
    answer is exact on its active set up to the accuracy of its factorizations; this restores
    what round-off in badly scaled problems takes away."""
    h, c, a = d["h"], d["c"], d["a"]
    n, m_a = h.size1(), a.size1()
    cmat = ca.vertcat(a, ca.MX.eye(n))
    lam = ca.vertcat(lam_a, lam_x)
    lo, hi = ca.vertcat(d["lba"], d["lbx"]), ca.vertcat(d["uba"], d["ubx"])
    act = ca.logic_or(lam != 0, lo == hi)
    target = ca.if_else(lam > 0, hi, lo)
    target = ca.if_else(act, target, 0)
    m = m_a + n
    s = ca.diag(act)
    kkt = ca.vertcat(ca.horzcat(h, cmat.T @ s), ca.horzcat(s @ cmat, ca.diag(1 - act)))
    # factorized with -delta on the active rows' diagonal: quasi-definite, so LDL' without
    # pivoting is stable even when the active rows are dependent (a swing foot's friction rows
    # and its zero-force bounds); refinement against the exact system removes the perturbation
    reg = kkt - ca.diagcat(ca.MX(n, n), ca.diag(_POLISH_DELTA * act))
    rhs = ca.vertcat(-c, target)
    sol = ca.solve(reg, rhs, "ldl")
    for _ in range(_POLISH_REFINE):
        sol = sol + ca.solve(reg, rhs - ca.mtimes(kkt, sol), "ldl")
    xp, lp = sol[:n], sol[n:n + m]
    return xp, lp[:m_a], lp[m_a:]


def _polished(d, x, lam_a, lam_x, stat, primal, comp, tol, name):
    """(x, lam_a, lam_x, residuals): the polished pair when the solver's misses ``tol`` and
    the polished one meets it, else the solver's. The polish runs only when the solver's pair
    misses ``tol`` (a conditional Function: its linear solve costs more than the QP)."""
    first = [x, lam_a, lam_x, stat, primal, comp]
    ins = [d[k] for k in _DATA_KEYS[:7]] + first
    sym = [ca.MX.sym(f"s{i}", v.sparsity()) for i, v in enumerate(ins)]
    dd = dict(zip(_DATA_KEYS[:7], sym[:7]))
    xp, lap, lxp = _polish(dd, *sym[7:10])
    rp = kkt_residuals(dd["h"], dd["c"], dd["a"], dd["lba"], dd["uba"], dd["lbx"], dd["ubx"], xp, lap, lxp)
    ok_p = ca.logic_and(ca.logic_and(rp[0] <= tol, rp[1] <= tol), rp[2] <= tol)
    kept = ca.Function(name + "_unpolished", sym, sym[7:])
    polished = ca.Function(name + "_polished", sym, [ca.if_else(ok_p, new, old)
                                                      for new, old in zip([xp, lap, lxp, *rp], sym[7:])])
    branch = ca.Function.conditional(name + "_polish", [kept], polished)
    ok_first = ca.logic_and(ca.logic_and(stat <= tol, primal <= tol), comp <= tol)
    return tuple(branch(ca.logic_not(ok_first), *ins))


def success_flag(res: QpSolve, tol: float) -> ca.MX:
    """1 when the returned point satisfies the KKT conditions to ``tol`` (scaled), else 0."""
    return ca.logic_and(ca.logic_and(res.stationarity <= tol, res.primal_infeasibility <= tol),
                        res.complementarity <= tol)


def kkt_outputs(res: QpSolve, tol: float, suffix: str = "") -> dict[str, ca.MX]:
    """The KKT residuals of a solve and its ``success`` flag, as outputs named with `suffix`."""
    return {f"stationarity{suffix}": res.stationarity,
            f"primal_infeasibility{suffix}": res.primal_infeasibility,
            f"complementarity{suffix}": res.complementarity, f"success{suffix}": success_flag(res, tol)}


def function(name: str, inputs: dict, outputs: dict, input_names, output_names) -> ca.Function:
    """The formulation's casadi Function from its input symbols and output expressions by name;
    FormulationError unless they are exactly ``input_names`` and ``output_names``, in order."""
    for what, given, declared in (("inputs", inputs, input_names), ("outputs", outputs, output_names)):
        if tuple(given) != tuple(declared):
            raise FormulationError(f"{name}: {what} {list(given)} differ from the declared {list(declared)}")
    return ca.Function(name, list(inputs.values()), [outputs[k] for k in output_names], list(input_names),
                       list(output_names))


def qp_function(name: str, decl: QpDeclaration, parts: dict[str, int], outputs: dict[str, ca.SX],
                kkt_tol: float, solver: str, solver_options: dict | None, output_names,
                polish: bool = False) -> ca.Function:
    """One casadi.Function for a declared QP: inputs are the declaration's parameters; outputs
    the decision pieces ``parts`` (name -> length, in the order of ``decl.x``; projected on the
    simple bounds), ``cost`` (the objective evaluated at that point), the cost terms,
    ``outputs`` (SX in x and the parameters), ``lam_x``, ``lam_g``, the KKT residuals
    ``stationarity``, ``primal_infeasibility``, ``complementarity`` and ``success`` (1 when all
    three are below ``kkt_tol``), all computed inside the Function so generated code reports
    them too. With ``polish`` an answer that misses ``kkt_tol`` is polished on its active set
    (`solve_declared`)."""
    p_mx = {k: ca.MX.sym(k, s.sparsity()) for k, s in decl.p.items()}
    res = solve_declared(decl, name, list(p_mx.values()), solver, solver_options,
                         polish_tol=kkt_tol if polish else None)
    # DAQP can leave a variable at an active bound off it by ~1e-13; projecting on the simple
    # bounds makes a swing foot's force exactly zero (its bounds are [0, 0]).
    bounds = ca.Function(name + "_bounds", decl.p_list(), [decl.lbx, decl.ubx])
    lbx, ubx = bounds(*p_mx.values())
    x = ca.fmin(ca.fmax(res.x, lbx), ubx)
    post_names = list(decl.terms) + list(outputs)
    post = ca.Function(name + "_post", [decl.x] + decl.p_list(),
                       [decl.f] + list(decl.terms.values()) + list(outputs.values()))
    post_out = post(x, *p_mx.values())
    out, k = {}, 0
    for part, size in parts.items():
        out[part] = x[k:k + size]
        k += size
    out["cost"] = post_out[0]  # the objective at x (no cancellation against its constant part)
    out.update(zip(post_names, post_out[1:]))
    out.update(lam_x=res.lam_x, lam_g=res.lam_g, **kkt_outputs(res, kkt_tol))
    return function(name, p_mx, out, decl.p_names(), output_names)


def check_inputs(name: str, shapes: dict[str, tuple[int, int]], instance: dict) -> dict[str, np.ndarray]:
    """Float arrays of the named inputs reshaped to ``shapes``; FormulationError if one is
    missing or has the wrong number of entries."""
    out = {}
    for key, shape in shapes.items():
        if key not in instance:
            raise FormulationError(f"{name}: missing input {key!r}")
        v = np.asarray(instance[key], dtype=float)
        if v.size != shape[0] * shape[1]:
            raise FormulationError(f"{name}: input {key!r} has {v.size} entries, expected shape {shape}")
        out[key] = v.reshape(shape)
    return out


def validate_fields(params, positive=(), nonnegative=(), positive_int=(), flags=()) -> None:
    """Params checks shared by the motion formulations: the ``flags`` fields bools, every other
    field a finite number (not a bool), the named ones > 0, >= 0, or positive integers.
    Raises ValueError("<field>: ...")."""
    for f in fields(params):
        v = getattr(params, f.name)
        if f.name in flags:
            if not isinstance(v, bool):
                raise ValueError(f"{f.name}: must be true or false, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
    for name in positive:
        if getattr(params, name) <= 0:
            raise ValueError(f"{name}: must be > 0, got {getattr(params, name)}")
    for name in nonnegative:
        if getattr(params, name) < 0:
            raise ValueError(f"{name}: must be >= 0, got {getattr(params, name)}")
    for name in positive_int:
        v = getattr(params, name)
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name}: must be a positive integer, got {v!r}")
