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

Decision variables: the 2N jerks only (dynamics condensed), which gives a small dense QP
(120 variables, 240 rows at the defaults) suited to DAQP. The QP data are written out in
matrix form from constant condensed-LIP matrices (``declare(...).data``) rather than obtained
by differentiating the cost: the generated C is then under 1 MB and compiles in about a
second (differentiated SX data: 4.7 MB, two minutes of gcc -O2).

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
TERM_NAMES = ("jerk_cost", "zmp_cost", "base_cost")
OUTPUT_NAMES = TRAJ_OUTPUTS + TERM_NAMES + ("polygon_slack", "cost", "lam_g", "stationarity",
                                            "primal_infeasibility", "complementarity", "success")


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

    def __post_init__(self):
        qp_build.validate_fields(
            self, positive=("dt", "t_all_stance", "t_swing", "alpha", "beta", "gravity", "kkt_tol"),
            nonnegative=("gamma",), positive_int=("n_legs", "horizon", "n_halfplanes"))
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
    """(a_r . zmp_k, b_r - margin |a_r|) for every half-plane row r (inside when <=)."""
    a = p["polygon_a"]
    dot = a[:, 0] * ca.mtimes(cm.sel, zmp[:, 0]) + a[:, 1] * ca.mtimes(cm.sel, zmp[:, 1])
    return dot, p["polygon_b"] - p["margin"] * ca.sqrt(ca.sum2(a * a))


def _problem(params: Params, cm: _Condensed, p: dict, jerk):
    """Trajectories, named cost terms (Eq. 1) and polygon rows (Eq. 1a) for jerks ``jerk``."""
    tr = _trajectories(params, cm, p, jerk)
    terms = {
        "jerk_cost": 0.5 * params.alpha * ca.sumsqr(jerk),
        "zmp_cost": 0.5 * params.beta * ca.sumsqr(tr["zmp"] - p["zmp_ref"]),
        "base_cost": 0.5 * params.gamma * ca.sumsqr(tr["base_pos"] - p["xb_ref"]),
    }
    dot, ub = _polygon_rows(params, cm, p, tr["zmp"])
    return tr, terms, dot, ub


def _qp_data(params: Params, cm: _Condensed, p: dict) -> dict:
    """Explicit QP data of Eq. 1-1a over x = vec(jerk) (x-axis jerks, then y-axis jerks)."""
    n = params.horizon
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
    a_mat = ca.horzcat(ca.repmat(a[:, 0], 1, n) * smz, ca.repmat(a[:, 1], 1, n) * smz)
    dot0, ub = _polygon_rows(params, cm, p, free["zmp"])
    nx = 2 * n
    return {
        "h": ca.diagcat(h_axis, h_axis), "c": ca.vec(grad), "a": a_mat,
        "lba": -np.inf * ca.DM.ones(dot0.shape), "uba": ub - dot0,
        "lbx": -np.inf * ca.DM.ones(nx), "ubx": np.inf * ca.DM.ones(nx),
        "f0": 0.5 * beta * ca.sumsqr(e_zmp) + 0.5 * gamma * ca.sumsqr(e_base),
    }


def declare(params: Params) -> QpDeclaration:
    """Eq. 1 and 1a as a QP over the jerks (MX), parameters named as the Function's inputs;
    carries the explicit QP data (``data``) that ``build`` solves."""
    cm = _Condensed(params)
    shapes = params.input_shapes
    p = {name: ca.MX.sym(name, *shapes[name]) for name in INPUT_NAMES}
    x = ca.MX.sym("jerk", 2 * params.horizon)
    jerk = ca.reshape(x, params.horizon, 2)
    _, terms, dot, ub = _problem(params, cm, p, jerk)
    n = x.numel()
    return QpDeclaration(
        x=x, p=p, f=terms["jerk_cost"] + terms["zmp_cost"] + terms["base_cost"],
        g=dot, lbg=-np.inf * ca.DM.ones(dot.shape), ubg=ub,
        lbx=-np.inf * ca.DM.ones(n), ubx=np.inf * ca.DM.ones(n), terms=terms,
        data=_qp_data(params, cm, p))


def build(params: Params, solver: str = "daqp", solver_options: dict | None = None) -> ca.Function:
    """casadi Function ``jerk_mpc``: named inputs INPUT_NAMES, outputs the trajectories
    (N x 2 each), ``cost`` and its terms, ``lam_g`` (polygon multipliers), ``polygon_slack``
    (b - margin|a| - a.zmp per row, >= 0 inside), KKT residuals and ``success``."""
    decl = declare(params)
    cm = _Condensed(params)
    p_mx = decl.p_list()
    res = qp_build.solve_declared(decl, NAME, p_mx, solver, solver_options)
    jerk = ca.reshape(res.x, params.horizon, 2)
    tr, terms, dot, ub = _problem(params, cm, decl.p, jerk)
    out = {k: tr[k] for k in TRAJ_OUTPUTS}
    out.update({k: terms[k] for k in TERM_NAMES})
    out["polygon_slack"] = ub - dot
    out["cost"] = res.cost
    out["lam_g"] = res.lam_g
    out.update(qp_build.kkt_outputs(res, params.kkt_tol))
    return qp_build.function(NAME, decl.p, out, INPUT_NAMES, OUTPUT_NAMES)


def check_instance(params: Params, instance: dict) -> dict[str, np.ndarray]:
    """Shape-check an input dict; returns float arrays reshaped to the Function's shapes."""
    return qp_build.check_inputs(NAME, params.input_shapes, instance)


def random_instance(rng: np.random.Generator, params: Params) -> dict[str, np.ndarray]:
    """A random feasible crawl instance (see instances_motion.random_jerk_mpc_instance)."""
    from vsloco.formulations.instances_motion import random_jerk_mpc_instance

    return random_jerk_mpc_instance(rng, params)
