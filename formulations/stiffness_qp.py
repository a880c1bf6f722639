"""Stiffness-and-force QP, Eq. 18, 18a-18e, 19-22, and the tank update Eq. 23-24
(Zhao et al. 2022, Section 3.2, reduced to the 12 pitch joints and the z axis as in Sec. 4.1).

Decision variables (Sec. 4.1): contact forces ``f_contact`` (12), stiffness rates ``kp_dot``
(12 pitch joints, Nm/rad/s) and torque-limit slacks ``tau_limit_slack`` = epsilon (12).
The stiffness used in every term is kp = kp_prev + dT kp_dot (Sec. 3.2).

Objective (Eq. 18)::

    alpha1 ||A_f f - b_f||^2 + alpha2 ||f||_W^2            (Eq. 6 part, see force_qp)
  + alpha3 ||A_p kp - kc_des||^2                           (Eq. 19-20, z axis per leg)
  + alpha4 ||N kp - beta q_err^2||^2,  N = I - A_p^+ A_p   (Eq. 21-22)
  + alpha5 ||kp_dot||^2 + alpha6 ||epsilon||^2

Choices where the extracted text is ambiguous, and why:

* alpha5 regularizes ``kp_dot`` (not kp). Eq. 18 prints ||k_p||^2, but Sec. 4.1 states that the
  decision variables are f, K_p_dot and epsilon, and Sec. 3.2 says alpha5 is there "to
  regularize and smooth the stiffness profiles": smoothing is a penalty on the rate. A penalty
  on kp itself would pull every stiffness towards kp_min even when all stiffness tasks are
  met; with the rate penalty the stiffness holds its value when the tasks are met
  (``tests/test_stiffness_qp.py`` checks that property).
* Cartesian stiffness (Eq. 19 reduced to z, Sec. 4.1): K^C_zz,i = sum_j (J_i^+)_{j,z}^2 kp_j for
  leg i, linear in kp: A_p kp with A_p (4 x 12) whose row i is nonzero only on leg i's three
  pitch joints. The controller computes the entries from J^+ of each leg and passes ``a_p``;
  entries outside the leg blocks are ignored (masked), so A_p and N stay consistent.
  Because A_p is block diagonal with one row a_i per leg, N = blockdiag(I3 - a_i a_i'/(a_i'a_i))
  exactly (Eq. 21), which keeps N symbolic; ``a_p_eps`` guards a zero row.
* Torque (Eq. 8, 9, 18d), pitch rows only and linear in the decision variables:
  tau = h_act[pitch] - (J_c S^T)[:, pitch]' f + kp * q_err + kd * qd_err, with the controller's
  sign convention q_err = q_d - q and qd_err = qd_d - qd (Eq. 9: feedback torque
  K_P (q_d - q)). |tau| <= (1 + epsilon) tau_c is written as two one-sided rows per joint.
* Tank rows (Eq. 18e): derived from Eq. 14-15. With V = 1/2 qd_err' M qd_err + 1/2 q_err' Kp q_err,
  dV/dt = qd_err' tau_e + 1/2 q_err' Kp_dot q_err - qd_err' Kd qd_err (the PDF's
  "1/2 qd' Kp qd" is an extraction artifact: it is dimensionally a power only with q_err on
  both sides). Over one servo step dT the non-passive energy must be covered by the tank:
      1/2 dT sum_j kp_dot_j q_err_j^2 - dT sum_j kd_j qd_err_j^2 <= E_i        (per leg i)
  i.e. Eq. 18e multiplied by dT, so the row is in joules. The errors enter squared, so the
  row does not depend on the sign convention of q_err. Output ``tank_rows`` is the row's
  left side minus E_i (<= 0 when satisfied); the solver sees the row divided by the norm of its
  coefficients (so ``lam_g`` of the tank rows is per unit of that scaled row).
* The tank update (Eq. 23-24) is the plain function :func:`tank_update`, consistent with the row.
* The nullspace target (``null_space_target``). "paper" is Eq. 22, kp_track = beta q_err^2. With
  Table 2's beta = 1e5 and walking errors of a few mrad, beta q_err^2 is about 1 Nm/rad against
  stiffnesses of 100 to 2000, so the term asks N kp = 0: each leg's kp is pulled onto its own
  A_p row a_i, whose shape (J^+ entries squared) changes with the leg's configuration. The
  stiffness-rate term slows the pull: per tick the nullspace error shrinks by
  alpha4 / (alpha4 + alpha5 / dT^2), about 1/4000 with Table 2's weights, a time constant of
  about 20 s, as long as a stretch of the walk. So the allocation drifts for the whole walk from
  the initial gains towards the shape of a_i (ankle pitch up, hip pitch down), and on its way
  the ankle pitch, with a third of the torque capacity, ends up carrying as much stiffness as
  the hip. "high_gain_shape" keeps the stiffness the Cartesian task leaves free in the shape of
  the nominal high gains ``kp_nominal_leg`` (Sec. 4.2.2.1), scaled per leg to the Cartesian
  target: kp_track,i = N_i s_i kp_nom,i + beta q_err_i^2 with s_i = kc_des,i / (a_i' kp_nom,i),
  so kp = s_i kp_nom,i meets both terms, the allocation is stationary wherever a_i is, and
  Eq. 22's error term is kept on top. The weights, rows and bounds are the paper's.
* Solver numerics (not the problem): DAQP runs at ``DAQP_PRIMAL_TOL`` and an answer that misses
  ``kkt_tol`` is polished on its active set (``qp_build.qp_function(..., polish=True)``); the
  optimum is the same, the polish only removes round-off (``tests/test_stiffness_qp.py``, the
  stress set).

Feasibility: kp_dot = 0, f = 0 and a large epsilon satisfy every row whenever
kp_prev >= kp_min and e_tank >= 0, so the QP is always feasible for valid inputs.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import force_qp, qp_build
from .qp_build import QpDeclaration

NAME = "stiffness_qp"

INPUT_NAMES = force_qp.INPUT_NAMES + ("h_act", "kp_prev", "q_err", "qd_err", "a_p", "kc_des", "e_tank")
OUTPUT_NAMES = ("f_contact", "kp_dot", "tau_limit_slack", "cost", "cost_wrench", "cost_torque_reg", "cost_f_reg",
                "cost_tangential", "cost_cart_stiffness", "cost_null_stiffness", "cost_stiffness_rate",
                "cost_tau_slack", "kp_pitch", "tau_pitch", "kc_z", "tank_rows", "wrench_residual", "lam_x",
                "lam_g", "stationarity", "primal_infeasibility", "complementarity", "success")


NULL_SPACE_TARGETS = ("paper", "high_gain_shape")
"""Choices of `Params.null_space_target` (module docstring)."""


def _nonneg_tuple(name: str, value, n: int) -> None:
    arr = np.asarray(value, float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name}: must be {n} finite positive numbers, got {value!r}")


@dataclass(frozen=True)
class Params(force_qp.Params):
    """Parameters of the stiffness-and-force QP (Eq. 18); force fields are as in force_qp."""

    joints_per_leg: int = 5
    """actuated joints per leg, ordered hip_yaw, hip_pitch, knee_pitch, ankle_pitch, ankle_yaw.
    Range [1, 10]: derived from the robot model (5) at set-up."""
    pitch_joints: tuple[int, ...] = (1, 2, 3)
    """indices of the modulated pitch joints inside a leg (Sec. 4.1, Fig. 4). Range [0, 9]: every
    entry: an index inside a leg (derived at set-up)."""
    alpha3: float = 1.0
    """weight of the Cartesian z-stiffness tracking term, Table 2. Range [0, 1e9]: weights and
    tolerances of the solvers are relative numbers; a thousand times Table 2's largest (alpha6,
    1e6)."""
    alpha4: float = 1.0
    """weight of the nullspace stiffness term, Table 2. Range [0, 1e9]: as alpha3."""
    alpha5: float = 0.1
    """weight of the stiffness-rate regularization ||kp_dot||^2, Table 2 (see module docstring).
    Range [0, 1e9]: as alpha3."""
    alpha6: float = 1e6
    """weight of the torque-limit slacks ||epsilon||^2, Table 2. Range [0, 1e9]: as alpha3."""
    beta: float = 1e5
    """Nm/rad^3, gain of the nullspace target kp_track = beta q_err^2 (Eq. 22), Table 2.
    Range [0, 1e8]: a thousand times Table 2's value."""
    kp_min: float = 100.0
    """Nm/rad, lower bound of every pitch stiffness (Eq. 18b), Table 2. Range [0, 1e5]: as
    controller.gains.kp_high's range."""
    dt: float = 0.005
    """s, servo period Delta T (Sec. 3.2, Table 2). Range [1e-4, 0.1]: controller.control_dt's
    (derived at set-up)."""
    e_max: float = 5.0
    """J, tank capacity E_max (Eq. 23), Table 2. Range [0, 1e4]: the robot's potential energy nine
    metres up."""
    tau_c_leg: tuple[float, ...] = (123.0, 123.0, 46.0)
    """Nm, continuous torque limit per leg (hip pitch, knee pitch, ankle pitch), Sec. 4.1.
    Range [0, 304]: every entry: up to the joints' peak effort (304 Nm, reference description)."""
    kd_leg: tuple[float, ...] = (40.0, 40.0, 20.0)
    """Nms/rad, constant pitch damping per leg (Sec. 4.1). Range [0, 1e3]:
    controller.gains.kd_pitch's (derived at set-up)."""
    a_p_eps: float = 1e-9
    """(N/m / (Nm/rad))^2, guard of a_i'a_i in N = I - a a'/(a'a) for an all-zero A_p row.
    Range [0, 1]: a guard against zero rows, far below the entries' scale."""
    tank_row_eps: float = 1e-12
    """J/(Nm/rad/s), guard of the tank-row normalization when a leg's q_err is all zero.
    Range [0, 1]: a guard against zero rows, far below the entries' scale."""
    tank_rows: bool = True
    """Impose the tank rows of Eq. 18e. Default True (the paper). False keeps the rows, with an
    infinite upper bound, so that they never constrain while the row count, ``row_groups``,
    ``lam_g`` and the ``tank_rows`` output (the would-be row, > 0 where the tank would be
    overdrawn) keep their shapes; it is a different generated solver (the cache key covers
    this field). It exists to show what the rows prevent (`vsloco study tank`)."""
    null_space_target: str = "high_gain_shape"
    """nullspace target of Eq. 21-22 (module docstring): "paper" (Eq. 22, beta q_err^2) or
    "high_gain_shape" (the nominal high gains' shape scaled to the Cartesian target, plus
    beta q_err^2). Default "high_gain_shape": over the 20 terrains of `vsloco study population`
    the variable mode climbed 5 with it and 3 with Eq. 22's (README, "The stiffness allocation")."""
    kp_nominal_leg: tuple[float, ...] = (2000.0, 2000.0, 1000.0)
    """Nm/rad, the nominal allocation per leg of "high_gain_shape": the fixed high gains
    (Sec. 4.2.2.1), derived from controller.gains.kp_high at set-up. Default (2000, 2000, 1000).
    Range [0, 1e5]: controller.gains.kp_high's (derived at set-up)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        force_qp._positive_int("joints_per_leg", self.joints_per_leg)
        if self.n_act != self.n_feet * self.joints_per_leg:
            raise ValueError(f"n_act: must equal n_feet * joints_per_leg, got {self.n_act!r}")
        pj = tuple(self.pitch_joints)
        if not pj or len(set(pj)) != len(pj) or any(not (0 <= j < self.joints_per_leg) for j in pj):
            raise ValueError(f"pitch_joints: must be distinct indices in [0, joints_per_leg), got {pj!r}")
        for name in ("alpha3", "alpha4", "alpha5", "alpha6", "beta", "kp_min", "dt", "e_max", "a_p_eps",
                     "tank_row_eps"):
            force_qp._positive(name, getattr(self, name))
        _nonneg_tuple("tau_c_leg", self.tau_c_leg, len(pj))
        _nonneg_tuple("kd_leg", self.kd_leg, len(pj))
        _nonneg_tuple("kp_nominal_leg", self.kp_nominal_leg, len(pj))
        if self.null_space_target not in NULL_SPACE_TARGETS:
            raise ValueError(f"null_space_target: must be one of {', '.join(NULL_SPACE_TARGETS)}, "
                             f"got {self.null_space_target!r}")

    @property
    def n_pitch(self) -> int:
        return self.n_feet * len(self.pitch_joints)

    @property
    def pitch_index(self) -> list[int]:
        """Actuated indices of the pitch joints, leg by leg (contract: leg*5 + [1, 2, 3])."""
        return [leg * self.joints_per_leg + j for leg in range(self.n_feet) for j in self.pitch_joints]

    @property
    def tau_c(self) -> np.ndarray:
        return np.tile(np.asarray(self.tau_c_leg, float), self.n_feet)

    @property
    def kd(self) -> np.ndarray:
        return np.tile(np.asarray(self.kd_leg, float), self.n_feet)


def _symbols(p: Params) -> dict[str, ca.SX]:
    n, npitch = p.n_feet, p.n_pitch
    sym = force_qp.force_symbols(p)
    sym.update({
        "h_act": ca.SX.sym("h_act", p.n_act),        # Nm, S h (nonlinear effects, actuated rows)
        "kp_prev": ca.SX.sym("kp_prev", npitch),     # Nm/rad, stiffness of the previous step
        "q_err": ca.SX.sym("q_err", npitch),         # rad, q_d - q of the pitch joints
        "qd_err": ca.SX.sym("qd_err", npitch),       # rad/s, qd_d - qd of the pitch joints
        "a_p": ca.SX.sym("a_p", n, npitch),          # (N/m)/(Nm/rad), Eq. 20 z rows
        "kc_des": ca.SX.sym("kc_des", n),            # N/m, desired z stiffness per leg
        "e_tank": ca.SX.sym("e_tank", n),            # J, tank energy per leg
    })
    return sym


def _problem(p: Params, x: ca.SX, sym: dict[str, ca.SX]):
    """Terms, rows, bounds and extra outputs of Eq. 18 for x = [f, kp_dot, epsilon]."""
    n, npl, npitch = p.n_feet, len(p.pitch_joints), p.n_pitch
    f, kp_dot, eps = x[:3 * n], x[3 * n:3 * n + npitch], x[3 * n + npitch:]
    blk = force_qp.contact_force_block(p, f, sym)
    kp = sym["kp_prev"] + p.dt * kp_dot

    # A_p restricted to its leg blocks, and N (Eq. 21) per block.
    a_rows, n_blocks = [], []
    for i in range(n):
        a_i = sym["a_p"][i, i * npl:(i + 1) * npl].T
        a_rows.append(ca.horzcat(ca.DM.zeros(1, i * npl), a_i.T, ca.DM.zeros(1, (n - 1 - i) * npl)))
        n_blocks.append(ca.SX.eye(npl) - (a_i @ a_i.T) / (ca.dot(a_i, a_i) + p.a_p_eps))
    a_p = ca.vertcat(*a_rows)
    null_proj = ca.diagcat(*n_blocks)
    kc_z = a_p @ kp
    kp_track = p.beta * sym["q_err"] ** 2
    if p.null_space_target == "high_gain_shape":
        kp_nom = ca.DM(np.asarray(p.kp_nominal_leg, float))
        shaped = []
        for i in range(n):
            a_i = sym["a_p"][i, i * npl:(i + 1) * npl].T
            scale = sym["kc_des"][i] / (ca.dot(a_i, kp_nom) + p.a_p_eps)
            shaped.append(n_blocks[i] @ (scale * kp_nom))
        kp_track = kp_track + ca.vertcat(*shaped)

    terms = dict(blk["terms"])
    terms["cost_cart_stiffness"] = p.alpha3 * ca.sumsqr(kc_z - sym["kc_des"])
    terms["cost_null_stiffness"] = p.alpha4 * ca.sumsqr(null_proj @ kp - kp_track)
    terms["cost_stiffness_rate"] = p.alpha5 * ca.sumsqr(kp_dot)
    terms["cost_tau_slack"] = p.alpha6 * ca.sumsqr(eps)

    pidx = p.pitch_index
    kd, tau_c = ca.DM(p.kd), ca.DM(p.tau_c)
    tau = (sym["h_act"][pidx] - sym["jc_act"][:, pidx].T @ f
           + kp * sym["q_err"] + kd * sym["qd_err"])
    # tank: energy drawn by the stiffness change minus damping dissipation, per leg, in J
    draw = 0.5 * p.dt * kp_dot * sym["q_err"] ** 2 - p.dt * kd * sym["qd_err"] ** 2
    tank_lhs = ca.vertcat(*[ca.sum1(draw[i * npl:(i + 1) * npl]) for i in range(n)])
    # The row's coefficients 1/2 dT q_err^2 are ~1e-6 for small errors, below DAQP's pivot
    # tolerance (1e-6), which would then skip the row: the solver sees it scaled to unit norm.
    coef = 0.5 * p.dt * sym["q_err"] ** 2
    row_norm = ca.vertcat(*[ca.norm_2(coef[i * npl:(i + 1) * npl]) for i in range(n)]) + p.tank_row_eps

    inf_t = ca.inf * ca.DM.ones(npitch)
    inf_n = ca.inf * ca.DM.ones(n)
    prob = {
        "terms": terms,
        "g": ca.vertcat(blk["g"], tau - tau_c * eps, tau + tau_c * eps, tank_lhs / row_norm),
        "lbg": ca.vertcat(blk["lbg"], -inf_t, -tau_c, -inf_n),
        "ubg": ca.vertcat(blk["ubg"], tau_c, inf_t, sym["e_tank"] / row_norm if p.tank_rows else inf_n),
        "lbx": ca.vertcat(blk["lbx"], (p.kp_min - sym["kp_prev"]) / p.dt, ca.DM.zeros(npitch)),
        "ubx": ca.vertcat(blk["ubx"], inf_t, inf_t),
    }
    outputs = {"kp_pitch": kp, "tau_pitch": tau, "kc_z": kc_z,
               "tank_rows": tank_lhs - sym["e_tank"], "wrench_residual": blk["wrench_residual"]}
    return prob, outputs


def row_groups(params: Params | None = None) -> dict[str, slice]:
    """Named blocks of the constraint rows (and of ``lam_g``)."""
    p = params or Params()
    nf, npitch = 4 * p.n_feet, p.n_pitch
    return {"friction": slice(0, nf), "tau_limit_upper": slice(nf, nf + npitch),
            "tau_limit_lower": slice(nf + npitch, nf + 2 * npitch),
            "tank_rows": slice(nf + 2 * npitch, nf + 2 * npitch + p.n_feet)}


def declare(params: Params) -> QpDeclaration:
    """The QP of Eq. 18 / 18a-18e as a declaration (no solver); x = [f, kp_dot, epsilon]."""
    p = params
    x = ca.SX.sym("x", 3 * p.n_feet + 2 * p.n_pitch)
    sym = _symbols(p)
    prob, _ = _problem(p, x, sym)
    return QpDeclaration(x=x, p=sym, f=sum(prob["terms"].values()), g=prob["g"], lbg=prob["lbg"],
                         ubg=prob["ubg"], lbx=prob["lbx"], ubx=prob["ubx"], terms=prob["terms"])


DAQP_PRIMAL_TOL = 1e-7
"""DAQP's primal tolerance for this QP. Its curvatures span 1e-8 (f_reg, on the forces that
the wrench leaves free) to 2e6 (2 alpha6, the slacks); at the 1e-9 of the other QPs DAQP reported
about a sixth of the stress set (`tests/test_stiffness_qp.py`) infeasible or cycling, all of
them solved by clarabel. Solutions it returns at 1e-7 that miss `kkt_tol` are polished on
their active set (`qp_build.qp_function`, ``polish``)."""


def build(params: Params, solver: str = "daqp", solver_options: dict | None = None) -> ca.Function:
    """casadi.Function ``stiffness_qp``: inputs INPUT_NAMES; outputs OUTPUT_NAMES: the decision
    pieces f_contact, kp_dot, tau_limit_slack, cost, the cost_* terms, kp_pitch, tau_pitch, kc_z,
    tank_rows, wrench_residual, multipliers, KKT residuals and success (`qp_build.qp_function`)."""
    p = params
    decl = declare(p)
    _, outputs = _problem(p, decl.x, decl.p)
    parts = {"f_contact": 3 * p.n_feet, "kp_dot": p.n_pitch, "tau_limit_slack": p.n_pitch}
    if solver == "daqp":
        solver_options = {"daqp": {"primal_tol": DAQP_PRIMAL_TOL}, **(solver_options or {})}
    return qp_build.qp_function(NAME, decl, parts, outputs, p.kkt_tol, solver, solver_options, OUTPUT_NAMES,
                                polish=True)


def check_instance(params: Params, instance: dict) -> dict[str, np.ndarray]:
    """Shape-check an input dict; returns float arrays reshaped to the Function's shapes."""
    return qp_build.check_inputs(NAME, {k: s.shape for k, s in _symbols(params).items()}, instance)


def tank_update(e_tank, q_err, qd_err, kp_dot, kd, dt: float, e_max: float, floor: float = 0.0) -> np.ndarray:
    """Energy tanks after one step, Eq. 23-24 (per leg), consistent with the tank rows.

    E0_i = E_i + dt (qd_err_i' Kd_i qd_err_i - 1/2 q_err_i' Kp_dot_i q_err_i); E_i <- min(E0_i, e_max).
    The printed Eq. 24 has "qd' Kp qd"; like Eq. 18e it is read as q_err' Kp_dot q_err (Eq. 15).
    Arrays q_err, qd_err, kp_dot, kd have one entry per modulated joint, leg by leg; e_tank one
    per leg. E0 is also floored at 0: the tank row keeps E0 >= 0 up to the solver's primal
    tolerance, and a negative tank would make the next QP's row unsatisfiable. ``floor`` -inf
    keeps the deficit instead: the would-be tank of a QP without the rows (``tank_rows`` False).
    """
    e = np.asarray(e_tank, float)
    n = e.shape[0]
    q, qd, kd_, kpd = (np.asarray(v, float).ravel() for v in (q_err, qd_err, kd, kp_dot))
    npl = q.size // n if n else 0
    if not (npl > 0 and q.size == qd.size == kd_.size == kpd.size == n * npl):
        raise ValueError(f"tank_update: q_err, qd_err, kd and kp_dot need the same number of "
                         f"entries, a positive multiple of the {n} tanks; got {q.size}, {qd.size}, "
                         f"{kd_.size}, {kpd.size}")
    if npl >= 8:  # numpy sums eight or more terms pairwise
        q, qd, kd_, kpd = (v.reshape(n, npl) for v in (q, qd, kd_, kpd))
        e0 = e + dt * (np.sum(kd_ * qd ** 2, axis=1) - 0.5 * np.sum(kpd * q ** 2, axis=1))
        return np.clip(e0, floor, e_max)
    # In floats, numpy's operations in numpy's order (a short row sums left to right): the
    # same numbers in a fraction of the time of a dozen small array operations.
    q, qd, kd_, kpd = q.tolist(), qd.tolist(), kd_.tolist(), kpd.tolist()
    out = e.tolist()
    for i in range(n):
        j = i * npl
        damping, rate = kd_[j] * (qd[j] * qd[j]), kpd[j] * (q[j] * q[j])
        for j in range(j + 1, j + npl):
            damping, rate = damping + kd_[j] * (qd[j] * qd[j]), rate + kpd[j] * (q[j] * q[j])
        e0 = out[i] + dt * (damping - 0.5 * rate)
        out[i] = e0 if e0 != e0 else min(max(e0, floor), e_max)  # NaN stays NaN, as in np.clip
    return np.array(out)


def random_instance(rng: np.random.Generator, params: Params) -> dict[str, np.ndarray]:
    """A seeded random feasible instance (see instances.py)."""
    from .instances import stiffness_qp_instance
    return stiffness_qp_instance(rng, params)
