"""CoM jerk MPC of the Cartesian motion planner (Sec. 2.1, Eq. 1 and 1a).

Linear inverted pendulum per horizontal axis, state [x, xd, xdd], input the CoM jerk held
constant over one planner period ``dt``. Both axes are in one QP because the support-polygon
half-planes (Eq. 1a) couple x and y.

Time convention: row ``k`` (0-based) of every trajectory output is the time t_{k0+k+1};
``jerk[k]`` is the jerk applied over (t_{k0+k}, t_{k0+k+1}], so the cost (Eq. 1) sums
k = k0+1 .. k0+N exactly as in the paper. The initial state ``x0`` is at t_{k0} and is not
constrained (it is measured).

Cost (Eq. 1): sum_k alpha/2 |jerk_k|^2 + beta/2 |zmp_k - zmp_ref_k|^2 + gamma/2 |x_b,k - x_b_ref,k|^2
with zmp = x_com - (com_height / g) * xdd_com (LIP) and x_b = x_com - com_offset
(the base geometric centre; the CENTAURO legs model has its CoM about 8.4 cm ahead of it,
shared/reference/README.md).

Constraint (Eq. 1a): the support polygon of step k as K half-planes a_r . zmp_k <= b_r,
shrunk by ``margin`` (a_r . zmp_k <= b_r - margin |a_r|). Unused rows are padded by the
caller with a zero normal and b_r >= 0 (always satisfied).

Soft support polygons (``soft_polygon``, an addition to the paper, default on). Every zmp_k
can be placed anywhere by jerk_{k-1}, so Eq. 1a is infeasible only when a shrunk polygon is
empty; but the LIP is unstable (time constant sqrt(z/g) = 0.27 s), and a CoM state moving
away from its support needs jerks growing like e^{t/0.27} over the 6 to 7 s horizon to keep
the ZMP inside: DAQP and clarabel then report such instances infeasible. With one slack
s_k >= 0 (m) per step, every row of step k reads a_r . zmp_k <= b_r - margin |a_r| + |a_r| s_k
(s_k is a distance: rows need not be unit normals), and the cost gains the term
``polygon_slack_cost`` = rho_1 sum_k s_k + rho_2/2 sum_k s_k^2. One slack per step rather
than per row: the QP has 2N + N variables instead of 2N + NK (180 instead of 360 at the
defaults; DAQP's work grows with the variables and with every slack bound it activates, see
"Solving"), and the penalty,
rho_1 sum_k max_r(violation_r, 0), is still exact: where Eq. 1a is feasible with
multipliers nu (of the unit-normal rows), the softened QP returns the hard optimum with
s = 0 whenever rho_1 exceeds max_k sum_{r in step k} nu_r (the dual norm of this l1-of-max
penalty). rho_2 keeps the Hessian positive definite on the slacks (DAQP needs it) and does
not change that condition (its gradient vanishes at s = 0). Padded rows (zero normal) do not
see the slack, which the penalty then holds at 0 where every real row is satisfied. Output
``zmp_violation`` is each row's violation in metres, max((a_r . zmp_k - bound_r)/|a_r|, 0)
(0 on a padded row), ``zmp_violation_max`` its largest value; ``zmp_slack`` the slacks
themselves (equal to each step's largest row violation at the optimum; zeros with
``soft_polygon`` off, which solves the paper's hard QP over the jerks alone).

Decision variables: the 2N jerks (dynamics condensed) and the N slacks, a small dense QP
(180 variables, 240 rows at the defaults) suited to DAQP. The QP data are written out in
matrix form from constant condensed-LIP matrices (``declare(...).data``) rather than obtained
by differentiating the cost: the generated C is then 1.4 MB (two conics, see "Solving") and
compiles in about a second (differentiated SX data of the hard QP alone: 4.7 MB, two minutes
of gcc -O2).

Solving (``build``). DAQP, a dual active-set solver, starts from the unconstrained optimum
(every slack at -rho_1/rho_2) and adds the constraints one at a time: on a feasible instance
all N slack bounds end active, and the softened QP took 4 to 7 times as long as the hard one
(generated, same instances). A first stage therefore solves the softened QP with one slack
shared by every row (N K rows, 2N + 1 variables, weight ``SCREEN_L1``), about as fast as the
hard QP and, unlike it, never infeasible (a generated conic that fails aborts the whole
Function, so the hard QP itself cannot be tried first). When its slack is 0 its jerks are the
hard QP's optimum, and with s = 0 they are the softened QP's optimum as well if, per step,
the multipliers' sum is within rho_1 (the slack bounds' multipliers rho_1 - sum nu are then
>= 0): that pair is returned. Otherwise the softened QP is solved (a conditional: only then).
The KKT residuals and ``success`` are always those of the softened QP at the returned pair.
Measured side by side in one process (generated, DAQP, interleaved on the same instances):
1.08 to 1.18 times the hard MPC's median solve time on random feasible instances (horizons 60
and 72), 1.05 to 1.15 times on 100 instances recorded in closed loop; 2.3 to 2.8 times on
instances only the softened QP solves (where the hard QP fails).

Weights: the paper gives no values for Eq. 1. Defaults alpha 1e-2 (a larger alpha smooths
the jerk at the cost of ZMP tracking, a smaller one lets the ZMP ride the shrunk polygon's
edge), beta 1, gamma 1 (the base-centre term, "to modulate the lower body away from leg
singularities", Sec. 2.1: it damps the CoM's sway between support triangles).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from vsloco.formulations import qp_build
from vsloco.formulations.qp_build import FormulationError, QpDeclaration

NAME = "jerk_mpc"

INPUT_NAMES = ("x0", "zmp_ref", "xb_ref", "com_height", "com_offset", "polygon_a",
               "polygon_b", "margin")
TRAJ_OUTPUTS = ("com_pos", "com_vel", "com_acc", "jerk", "zmp", "base_pos")
TERM_NAMES = ("jerk_cost", "zmp_cost", "base_cost", "polygon_slack_cost")
SLACK_OUTPUTS = ("zmp_slack", "zmp_violation", "zmp_violation_max")
OUTPUT_NAMES = TRAJ_OUTPUTS + TERM_NAMES + SLACK_OUTPUTS + (
    "cost", "lam_g", "lam_x", "stationarity", "primal_infeasibility", "complementarity", "success")


@dataclass(frozen=True)
class Params:
    """Parameters of the jerk MPC (Eq. 1, 1a)."""

    dt: float = 0.1
    """s, planner period; default 0.1 (planner runs at 10 Hz, Fig. 2 / Sec. 2.1). Range [1e-4, 1]: 1
    / sim.planner_rate_hz (derived at set-up), whose range is [1, 1000] Hz."""
    t_all_stance: float = 0.5
    """s, all-stance phase duration t_a (Sec. 2.1.1; the caption of Fig. 3 swaps the names);
    default 0.5, project choice (paper gives none). Used only to check that the horizon covers
    a crawl cycle (and by the instance generator). Range [0, 10]: planner.t_all_stance's (derived at
    set-up)."""
    t_swing: float = 1.0
    """s, swing phase duration t_s (Sec. 2.1.1); default 1.0, project choice (paper gives none).
    Range [0, 10]: planner.t_swing's (derived at set-up)."""
    n_legs: int = 4
    """-, legs swung one at a time in a crawl cycle; default 4 (quadruped, Sec. 2.1). Range [1, 8]:
    derived from the robot model (4) at set-up."""
    horizon: int = 60
    """steps, MPC horizon N; default 60 = one crawl cycle 4 (t_a + t_s) / dt: the
    horizon covers at least one full crawl cycle. Range [1, 300]: 300 steps make a QP of a few
    thousand variables, whose generated solver compiles in minutes, not hours."""
    n_halfplanes: int = 4
    """-, max half-planes K per step's support polygon; default 4 (quadrilateral, Eq. 1a).
    Range [3, 8]: a support triangle has three sides; eight cover any support polygon of four feet
    with room."""
    alpha: float = 1e-2
    """cost per (m/s^3)^2, weight on |jerk|^2 (Eq. 1); default 1e-2, project choice (paper
    gives none; see the module docstring for the measured trade-off). Range [0, 1e6]: weights and
    tolerances of the solvers are relative numbers; a ratio of 1e6 to the others is past what the
    solver's KKT tolerance tells apart."""
    beta: float = 1.0
    """cost per m^2, weight on ZMP tracking (Eq. 1); default 1.0, project choice. Range [0, 1e6]: as
    alpha."""
    gamma: float = 1.0
    """cost per m^2, weight on base-centre tracking (Eq. 1); default 1.0, project choice
    (measured in closed loop, see the module docstring): as strong as ZMP tracking, it keeps
    the base near the feet's centre and the legs away from their reach limits. Range [0, 1e6]: as
    alpha."""
    gravity: float = 9.81
    """m/s^2, gravity in the LIP ZMP relation zmp = x - z/g xdd; default 9.81. Range [0, 30]:
    derived from the simulated gravity (9.81) at set-up; 30 is above any planet's surface gravity we
    would walk on."""
    kkt_tol: float = 1e-6
    """-, KKT residual (inf-norm) under which the output ``success`` is 1; default 1e-6,
    project choice. Range [1e-12, 1e-2]: below 1e-12 lies under the round-off of these problems'
    data (metres, seconds, up to 1e3 N); above 1e-2 `success` says nothing."""
    soft_polygon: bool = True
    """Soften Eq. 1a with one slack per step (module docstring), an addition to the paper.
    Default True; False solves the paper's hard QP over the jerks alone (its infeasible
    instances fail), a different generated solver (the cache key covers this field)."""
    slack_l1: float = 100.0
    """cost per m, rho_1: weight of the sum of the slacks (the L1 penalty). Exact where it
    exceeds max_k sum_r nu_r, nu the multipliers of the hard problem's unit-normal rows (module
    docstring). Measured on feasible instances: at most 71 on 600 random instances
    (`random_instance`, two seeds), at most 3.5e2 on 800 instances recorded in closed loop
    (every solve of 40 s on the built-in steps, variable and high modes). Default 100: exact on
    the random instances; where a recorded instance's multiplier sum exceeds it, the plan leaves
    the shrunk polygon by (nu - rho_1) / rho_2, under 3 mm. Measured in closed loop (the
    robust-crawl round): with rho_1 = 1e4 (exact everywhere) the whole violation of an
    infeasible instance sits on the plan's first step, 0.17 to 0.47 m, and variable mode fell on
    4 of 4 population terrains (t000, t007, t009, t015 of seed 0) that it climbs with 100 and
    rho_2 = 1e5 (3 of 4), which spread the violation over the steps. Range [1, 1e8]: above 1e8
    the QP's data span more than DAQP's precision."""
    slack_l2: float = 1e5
    """cost per m^2, rho_2: weight of half the sum of the squared slacks. Default 1e5: above
    rho_1 / (1 mm), so a violation beyond a millimetre costs more spread over several steps than
    on one (see slack_l1); it also makes the Hessian positive definite on the slacks (DAQP needs
    it) and leaves the L1 term's exactness unchanged (its gradient vanishes at s = 0). Range
    [1e-6, 1e8]: positive (the Hessian), and as slack_l1 above."""

    def __post_init__(self):
        qp_build.validate_fields(
            self, positive=("dt", "t_all_stance", "t_swing", "alpha", "beta", "gravity", "kkt_tol",
                            "slack_l1", "slack_l2"),
            nonnegative=("gamma",), positive_int=("n_legs", "horizon", "n_halfplanes"),
            flags=("soft_polygon",))
        if self.n_halfplanes < 3:
            raise ValueError(f"n_halfplanes: a polygon needs >= 3 half-planes, got {self.n_halfplanes}")
        cycle = self.n_legs * (self.t_all_stance + self.t_swing)
        if self.horizon * self.dt < cycle - 1e-9:
            raise ValueError(f"horizon: {self.horizon} steps x {self.dt} s = {self.horizon * self.dt:g} s "
                             f"is shorter than one crawl cycle ({cycle:g} s)")

    @property
    def cycle_steps(self) -> int:
        """Planner steps in one crawl cycle n_legs (t_a + t_s) / dt."""
        return int(round(self.n_legs * (self.t_all_stance + self.t_swing) / self.dt))

    @property
    def n_slack(self) -> int:
        """Slack variables: one per step with ``soft_polygon``, else none."""
        return self.horizon if self.soft_polygon else 0

    @property
    def input_shapes(self) -> dict[str, tuple[int, int]]:
        n, k = self.horizon, self.n_halfplanes
        return {"x0": (2, 3), "zmp_ref": (n, 2), "xb_ref": (n, 2), "com_height": (1, 1),
                "com_offset": (2, 1), "polygon_a": (n * k, 2), "polygon_b": (n * k, 1),
                "margin": (1, 1)}


def lip_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete triple integrator x_{k+1} = Ad x_k + Bd jerk_k, state [pos, vel, acc]."""
    ad = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    bd = np.array([dt ** 3 / 6, dt * dt / 2, dt])
    return ad, bd


def condensed_matrices(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """F (3 x N x 3), M (3 x N x N): per axis, state row r (pos, vel, acc) at t_{k0+k+1} is
    F[r, k] @ s0 + M[r, k] @ u, u the N jerks, s0 = [x, xd, xdd] at t_{k0}."""
    n = params.horizon
    ad, bd = lip_matrices(params.dt)
    powers = [np.eye(3)]
    for _ in range(n):
        powers.append(ad @ powers[-1])
    f = np.zeros((3, n, 3))
    m = np.zeros((3, n, n))
    for k in range(n):
        f[:, k, :] = powers[k + 1]
        for j in range(k + 1):
            m[:, k, j] = powers[k - j] @ bd
    return f, m


class _Condensed:
    """Constant matrices of the condensed LIP over the horizon (numpy -> casadi DM)."""

    def __init__(self, params: Params):
        f, m = condensed_matrices(params)
        n, k = params.horizon, params.n_halfplanes
        self.f = [ca.DM(f[r]) for r in range(3)]
        self.m = [ca.DM(m[r]) for r in range(3)]
        mp, ma = m[0], m[2]
        self.mptmp, self.cross, self.matma = ca.DM(mp.T @ mp), ca.DM(mp.T @ ma + ma.T @ mp), ca.DM(ma.T @ ma)
        # selection (N K x N): polygon row r belongs to step r // K
        self.sel = ca.DM(ca.Sparsity(n * k, n, [j * k for j in range(n + 1)], list(range(n * k))), 1.0)


def _trajectories(params: Params, cm: _Condensed, p: dict, jerk):
    """pos, vel, acc, zmp, base (N x 2 each, axes as columns) from jerks (N x 2)."""
    s0 = p["x0"].T  # 3 x 2: rows pos, vel, acc
    pos, vel, acc = (ca.mtimes(cm.f[r], s0) + ca.mtimes(cm.m[r], jerk) for r in range(3))
    zmp = pos - (p["com_height"] / params.gravity) * acc  # LIP ZMP
    base = pos - ca.repmat(p["com_offset"].T, params.horizon, 1)
    return {"com_pos": pos, "com_vel": vel, "com_acc": acc, "jerk": jerk, "zmp": zmp,
            "base_pos": base}


def _polygon_rows(params: Params, cm: _Condensed, p: dict, zmp):
    """(a_r . zmp_k, b_r - margin |a_r|, |a_r|) for every half-plane row r (inside when <=)."""
    a = p["polygon_a"]
    dot = a[:, 0] * ca.mtimes(cm.sel, zmp[:, 0]) + a[:, 1] * ca.mtimes(cm.sel, zmp[:, 1])
    norm = ca.sqrt(ca.sum2(a * a))
    return dot, p["polygon_b"] - p["margin"] * norm, norm


def _slack_columns(params: Params, cm: _Condensed, norm):
    """(N K x n_slack): the slack of step k enters row r of step k scaled by |a_r|."""
    if not params.soft_polygon:
        return ca.MX(params.horizon * params.n_halfplanes, 0)
    return ca.repmat(norm, 1, params.horizon) * cm.sel


def _problem(params: Params, cm: _Condensed, p: dict, jerk, slack):
    """Trajectories, named cost terms (Eq. 1 and the slack penalty) and the polygon rows
    (Eq. 1a) g <= ub with g = a . zmp - |a| s, for jerks ``jerk`` and slacks ``slack``."""
    tr = _trajectories(params, cm, p, jerk)
    terms = {
        "jerk_cost": 0.5 * params.alpha * ca.sumsqr(jerk),
        "zmp_cost": 0.5 * params.beta * ca.sumsqr(tr["zmp"] - p["zmp_ref"]),
        "base_cost": 0.5 * params.gamma * ca.sumsqr(tr["base_pos"] - p["xb_ref"]),
        "polygon_slack_cost": (params.slack_l1 * ca.sum1(slack) + 0.5 * params.slack_l2 * ca.sumsqr(slack)
                               if params.soft_polygon else ca.MX(0.0)),
    }
    dot, ub, norm = _polygon_rows(params, cm, p, tr["zmp"])
    g = dot - ca.mtimes(_slack_columns(params, cm, norm), slack) if params.soft_polygon else dot
    return tr, terms, g, ub


def _violation(dot, ub, norm):
    """Per row, metres: max((a . zmp - bound) / |a|, 0); 0 on a padded (zero-normal) row."""
    return ca.if_else(norm > 0, ca.fmax(dot - ub, 0) / norm, 0)


def _qp_data(params: Params, cm: _Condensed, p: dict) -> dict:
    """Explicit QP data of Eq. 1-1a over x = [vec(jerk); s] (x-axis jerks, y-axis jerks,
    then the slacks when ``soft_polygon``)."""
    n, ns = params.horizon, params.n_slack
    c = p["com_height"] / params.gravity
    alpha, beta, gamma = params.alpha, params.beta, params.gamma
    free = _trajectories(params, cm, p, ca.DM.zeros(n, 2))  # the response to x0 alone
    mz = cm.m[0] - c * cm.m[2]
    # Mz'Mz expanded in c so that only three constant matrices enter the generated code
    h_axis = (alpha * ca.DM.eye(n) + (beta + gamma) * cm.mptmp - beta * c * cm.cross
              + beta * c * c * cm.matma)
    e_zmp = free["zmp"] - p["zmp_ref"]
    e_base = free["base_pos"] - p["xb_ref"]
    grad = beta * ca.mtimes(mz.T, e_zmp) + gamma * ca.mtimes(cm.m[0].T, e_base)
    smz = ca.mtimes(cm.sel, mz)
    a = p["polygon_a"]
    dot0, ub, norm = _polygon_rows(params, cm, p, free["zmp"])
    a_mat = ca.horzcat(ca.repmat(a[:, 0], 1, n) * smz, ca.repmat(a[:, 1], 1, n) * smz,
                       -_slack_columns(params, cm, norm))
    nx = 2 * n + ns
    return {
        "h": ca.diagcat(h_axis, h_axis, params.slack_l2 * ca.DM.eye(ns)),
        "c": ca.vertcat(ca.vec(grad), params.slack_l1 * ca.DM.ones(ns)), "a": a_mat,
        "lba": -np.inf * ca.DM.ones(dot0.shape), "uba": ub - dot0,
        "lbx": ca.vertcat(-np.inf * ca.DM.ones(2 * n), ca.DM.zeros(ns)), "ubx": np.inf * ca.DM.ones(nx),
        "f0": 0.5 * beta * ca.sumsqr(e_zmp) + 0.5 * gamma * ca.sumsqr(e_base),
    }


def _split(params: Params, x):
    """(jerk N x 2, slacks n_slack x 1) from the decision vector."""
    n = params.horizon
    return ca.reshape(x[:2 * n], n, 2), x[2 * n:]


def declare(params: Params) -> QpDeclaration:
    """Eq. 1 and 1a (softened with ``soft_polygon``) as a QP over the jerks and the slacks (MX),
    parameters named as the Function's inputs; carries the explicit QP data (``data``) that
    ``build`` solves."""
    cm = _Condensed(params)
    shapes = params.input_shapes
    p = {name: ca.MX.sym(name, *shapes[name]) for name in INPUT_NAMES}
    n, ns = 2 * params.horizon, params.n_slack
    x = ca.MX.sym("x", n + ns)
    jerk, slack = _split(params, x)
    _, terms, g, ub = _problem(params, cm, p, jerk, slack)
    return QpDeclaration(
        x=x, p=p, f=sum(terms.values()),
        g=g, lbg=-np.inf * ca.DM.ones(g.shape), ubg=ub,
        lbx=ca.vertcat(-np.inf * ca.DM.ones(n), ca.DM.zeros(ns)), ubx=np.inf * ca.DM.ones(n + ns),
        terms=terms, data=_qp_data(params, cm, p))


_QP_KEYS = ("h", "c", "a", "lba", "uba", "lbx", "ubx")

SCREEN_L1 = 1e6
"""cost per m: weight of the first stage's single slack (module docstring, "Solving"). Its
answer is used only when that slack is 0, so it sets which instances take the fast path, not
the answer. Exact for that stage where it exceeds the sum of the hard multipliers over the
whole horizon: at most 1.1e3 on the 800 closed-loop instances of `Params.slack_l1`."""


def _screen(params: Params, d: dict, solver: str, solver_options: dict | None):
    """The first stage: the softened QP ``d`` with one slack shared by every row (its column
    the sum of the per-step ones), weighted by SCREEN_L1. Returns its answer as a pair of the
    softened QP with s = 0, and whether that pair may be taken (its slack is 0, and per step
    the multipliers' sum is within slack_l1)."""
    n, ns = 2 * params.horizon, params.n_slack
    a = ca.horzcat(d["a"][:, :n], ca.sum2(d["a"][:, n:]))
    h = ca.diagcat(d["h"][:n, :n], ca.MX(params.slack_l2))
    conic = qp_build.make_conic(NAME + "_screen_qp", n + 1, d["a"].size1(), solver, solver_options)
    sol = conic(h=h, g=ca.vertcat(d["c"][:n], SCREEN_L1), a=a, lba=d["lba"], uba=d["uba"],
                lbx=ca.vertcat(d["lbx"][:n], 0), ubx=d["ubx"][:n + 1])
    # per step, the sum of |a_r| lam_r: the multipliers of the unit-normal rows (slack columns -|a_r|)
    nu = -ca.mtimes(d["a"][:, n:].T, sol["lam_a"])
    ok = ca.logic_and(sol["x"][n] <= 0, ca.mmax(nu) <= params.slack_l1)
    pair = [ca.vertcat(sol["x"][:n], ca.MX.zeros(ns)), sol["lam_a"],
            ca.vertcat(sol["lam_x"][:n], nu - params.slack_l1)]
    return pair, ok


def _solve_screened(params: Params, d: dict, solver: str, solver_options: dict | None):
    """(x, lam_a, lam_x) of the softened QP with data ``d``: the first stage's pair when it
    may be taken (`_screen`), else the softened QP solved (module docstring, "Solving")."""
    pair, ok = _screen(params, d, solver, solver_options)
    sym = [ca.MX.sym(k, d[k].sparsity()) for k in _QP_KEYS] + [ca.MX.sym(f"screen{i}", v.sparsity())
                                                               for i, v in enumerate(pair)]
    conic = qp_build.make_conic(NAME + "_qp", d["h"].size1(), d["a"].size1(), solver, solver_options)
    soft = conic(**dict(zip(("h", "g", "a", "lba", "uba", "lbx", "ubx"), sym[:7])))
    kept = ca.Function(NAME + "_screened", sym, sym[7:])
    solved = ca.Function(NAME + "_soft", sym, [soft["x"], soft["lam_a"], soft["lam_x"]])
    branch = ca.Function.conditional(NAME + "_soften", [kept], solved)
    return branch(ca.logic_not(ok), *(d[k] for k in _QP_KEYS), *pair)


def _solve(params: Params, decl: QpDeclaration, p_mx: list, solver: str, solver_options: dict | None,
           screened: bool) -> qp_build.QpSolve:
    """The declared QP solved inside the Function; residuals and cost of the declared QP."""
    if not (params.soft_polygon and screened):
        return qp_build.solve_declared(decl, NAME, p_mx, solver, solver_options)
    d = qp_build.qp_data_function(decl, NAME + "_data").call(dict(zip(decl.p_names(), p_mx)))
    x, lam_a, lam_x = _solve_screened(params, d, solver, solver_options)
    residuals = qp_build.kkt_residuals(*(d[k] for k in _QP_KEYS), x, lam_a, lam_x)
    cost = 0.5 * ca.dot(x, ca.mtimes(d["h"], x)) + ca.dot(d["c"], x) + d["f0"]
    return qp_build.QpSolve(x, lam_a, lam_x, cost, *residuals)


def build(params: Params, solver: str = "daqp", solver_options: dict | None = None,
          screened: bool = True) -> ca.Function:
    """casadi Function ``jerk_mpc``: named inputs INPUT_NAMES, outputs the trajectories
    (N x 2 each), ``cost`` and its terms, the slack outputs (SLACK_OUTPUTS, module docstring),
    ``lam_g`` (polygon multipliers), ``lam_x`` (bound multipliers: zero on the jerks, the
    slacks' lower bounds), KKT residuals and ``success`` of the declared QP. ``screened``
    (with ``soft_polygon``): a first stage returns the hard QP's optimum when it exists (module
    docstring, "Solving"); False solves the softened QP directly (the same answer, slower; for
    tests and benchmarks)."""
    decl = declare(params)
    cm = _Condensed(params)
    res = _solve(params, decl, decl.p_list(), solver, solver_options, screened)
    # DAQP can leave a variable at an active bound off it by ~1e-13: the slacks are projected
    # on s >= 0 (an inactive slack then reads exactly 0)
    jerk, slack = _split(params, res.x)
    slack = ca.fmax(slack, 0)
    tr, terms, _, ub = _problem(params, cm, decl.p, jerk, slack)
    dot, _, norm = _polygon_rows(params, cm, decl.p, tr["zmp"])
    out = {k: tr[k] for k in TRAJ_OUTPUTS}
    out.update({k: terms[k] for k in TERM_NAMES})
    violation = _violation(dot, ub, norm)
    out["zmp_slack"] = slack if params.soft_polygon else ca.MX.zeros(params.horizon, 1)
    out["zmp_violation"] = violation
    out["zmp_violation_max"] = ca.mmax(violation)
    out["cost"] = sum(terms.values())  # the objective at the answer (no cancellation against f0)
    out["lam_g"] = res.lam_g
    out["lam_x"] = res.lam_x
    out.update(qp_build.kkt_outputs(res, params.kkt_tol))
    return qp_build.function(NAME, decl.p, out, INPUT_NAMES, OUTPUT_NAMES)


def check_instance(params: Params, instance: dict) -> dict[str, np.ndarray]:
    """Shape-check an input dict; returns float arrays reshaped to the Function's shapes."""
    return qp_build.check_inputs(NAME, params.input_shapes, instance)


def random_instance(rng: np.random.Generator, params: Params) -> dict[str, np.ndarray]:
    """A random feasible crawl instance (see instances_motion.random_jerk_mpc_instance)."""
    from vsloco.formulations.instances_motion import random_jerk_mpc_instance

    return random_jerk_mpc_instance(rng, params)


def random_infeasible_instance(rng: np.random.Generator, params: Params) -> dict[str, np.ndarray]:
    """A random instance that only the softened QP solves (instances_motion.random_infeasible_jerk_mpc_instance);
    `vsloco verify` adds some to the random feasible ones."""
    from vsloco.formulations.instances_motion import random_infeasible_jerk_mpc_instance

    return random_infeasible_jerk_mpc_instance(rng, params)
