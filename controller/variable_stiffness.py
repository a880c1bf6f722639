"""Variable-stiffness mode (Sec. 3.2, 4.1, 4.2.1): the stiffness-and-force QP of Eq. 18 at
200 Hz in place of the contact-force QP of Eq. 6, with one energy tank per leg (Eq. 23-24).

`VariableStiffness` owns the state the QP carries from tick to tick: the 12 pitch stiffnesses
kp_prev (starting at the high gains, `gains.kp_high` per leg) and the 4 tanks (starting full at
E_max). Per tick, `step` builds the QP's data from the measured state, calls the solver by name
(`stiffness_qp`), applies the tank update and returns the forces f (12) and the pitch stiffness
kp (12) for the impedance, plus log channels.

Data of the QP, and the choices behind them:

* a_p (Eq. 19-20 reduced to z, Sec. 4.1): row i holds, at leg i's pitch joints, the squared
  z-column entries of J_i^+, the pseudo-inverse of the 3x3 world-frame Jacobian of the leg's
  contact point w.r.t. its pitch joints (K^C_zz,i = sum_j (J_i^+)_{j,z}^2 kp_j). The three pitch
  axes are parallel, so J_i has rank 2 (the foot moves in the leg's pitch plane); the
  pseudo-inverse uses a relative cut-off `PINV_RCOND` well above round-off.
* kc_des (Sec. 4.2.1, Figure 7 A-D): `kz_late_swing` for the swing leg in the second half of its
  swing (swing progress >= 0.5, which includes the contact search that prolongs a late swing:
  the leg is still to touch down), `kz_stance` for every other leg and time.
* q_err = q_des - q, qd_err = qd_des - qd of the pitch joints (Eq. 9's sign), with q_des and
  qd_des the references the IK hands to the impedance at THIS tick: the impedance holds them
  over the next control period, so they are the ones the feedback torque kp q_err + kd qd_err
  of Eq. 18d is applied with and the ones the storage function of Eq. 14 is measured against.
  The previous tick's command lags the held reference by one IK step (dT qd_des, a few mrad in
  swing, the size of the tracking error itself): Eq. 18d would then bound a torque that is
  never applied. The walk controller therefore runs the IK before this QP.
* h_act = S h and J_c at the measured state (Eq. 8), as the contact-force QP.

A failed solve (`solved` false, or the solver reported an error) keeps kp (kp_dot = 0), still updates the tanks
with kp_dot = 0 (damping only charges them), counts the failure and returns f = None: the caller
then uses the contact-force QP or its last forces. NaN never reaches kp.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vsloco.controller import stiffness_native
from vsloco.controller.params import ControllerParams, derive_fields
from vsloco.controller.robots import RobotSpec, robot_spec
from vsloco.controller.solvers import solved
from vsloco.formulations import force_qp, stiffness_qp

PINV_RCOND = 1e-6
"""Relative singular-value cut-off of J_i^+ (the third singular value is ~1e-14 of the first)."""
_RCOND_SQ = PINV_RCOND ** 2  # the closed form's threshold on det / trace^2

SHARED_FORCE_FIELDS = ("n_feet", "n_act", "alpha1", "alpha2", "mu", "fz_min", "fz_max", "gravity", "f_reg",
                       "tangential_reg")
"""Fields of Eq. 18's Eq. 6 part ("exactly from the previous optimization Eq. 6", Sec. 3.2)."""

def log_channels(spec: RobotSpec) -> dict:
    """Eq. 18's log channels for robot `spec`: name -> (per-row shape, unit, description, column
    labels)."""
    pitch, legs = tuple(spec.pitch_joint_labels()), tuple(spec.leg_labels())
    n_pitch, n_legs = len(pitch), len(legs)
    joints = ", ".join(j.replace("_", " ") for j in spec.variable_stiffness)
    return {
        "kp_pitch": ((n_pitch,), "Nm/rad", f"pitch-joint stiffness in use, legs {' '.join(spec.legs)} x ({joints}) "
                     "(Eq. 18)", pitch),
        "kp_dot": ((n_pitch,), "Nm/rad/s", "pitch-joint stiffness rate applied this tick (Eq. 18; 0 after a failed "
                   "solve)", pitch),
        "kc_z": ((n_legs,), "N/m", "Cartesian z-stiffness per leg from the stiffness in use, a_p kp (Eq. 19-20)",
                 legs),
        "kc_z_des": ((n_legs,), "N/m", "desired Cartesian z-stiffness per leg (Sec. 4.2.1)", legs),
        "e_tank": ((n_legs,), "J", "tank energy per leg after this tick's update (Eq. 23-24)", legs),
        "tau_limit_slack": ((n_pitch,), "-", "torque-limit slack epsilon of the pitch joints, |tau| <= (1 + eps) "
                            "tau_c (Eq. 18d); NaN after a failed solve", pitch),
        "storage_v": ((n_legs,), "J", "storage function per leg, Eq. 14, over the pitch joints: 1/2 qd_err' M_i "
                      "qd_err + 1/2 q_err' Kp_i q_err, M_i the leg's pitch block of the whole-body M", legs),
    }


LOG_CHANNELS = log_channels(robot_spec())
"""Eq. 18's log channels for the default robot (`log_channels`)."""


def z_stiffness_map(jc_act: np.ndarray, pitch_index, n_feet: int) -> np.ndarray:
    """A_p of Eq. 19-20 reduced to z (module docstring): (n_feet x n_pitch), row i nonzero on
    leg i's pitch joints (`pitch_index`, actuated indices leg by leg), so that A_p kp is each
    leg's Cartesian z-stiffness K^C_zz for pitch stiffness kp. `jc_act`: the contact Jacobian's
    actuated columns (3 n_feet rows).

    Three pitch joints per leg: each leg's rank-2 block is inverted in closed form in its column
    plane (`_plane_z_column`, within round-off of the pseudo-inverse: 1e-12 relative); other
    shapes, and a block whose second singular value is below `PINV_RCOND` of the first, take
    the pseudo-inverse (`z_stiffness_map_pinv`). The closed form runs in C where it could be
    built (`stiffness_native`, bit for bit `z_stiffness_map_floats`)."""
    pitch = np.asarray(pitch_index)
    if len(pitch) != 3 * n_feet:
        return z_stiffness_map_pinv(jc_act, pitch, n_feet)
    native = stiffness_native.load()
    if native is not None and jc_act.shape[0] == 3 * n_feet and jc_act.dtype == np.float64:
        sub, a, sub_ptr, a_ptr = _native_buffers(n_feet)  # the same operations in C
        np.take(jc_act, pitch, axis=1, out=sub)
        if native(n_feet, sub_ptr, _RCOND_SQ, a_ptr) == 0:
            return a.copy()
        return z_stiffness_map_pinv(jc_act, pitch, n_feet)
    return z_stiffness_map_floats(jc_act, pitch, n_feet, np.zeros((n_feet, 3 * n_feet)))


_BUFFERS: dict[int, tuple] = {}


def _native_buffers(n_feet: int) -> tuple:
    """The C kernel's input (pitch columns) and output buffers for `n_feet` legs and their
    addresses, made once per process (so `z_stiffness_map` is not reentrant across threads;
    the project runs in processes); the kernel writes every nonzero of the output, whose zeros
    stay, and callers get a copy."""
    bufs = _BUFFERS.get(n_feet)
    if bufs is None:
        sub, a = np.zeros((3 * n_feet, 3 * n_feet)), np.zeros((n_feet, 3 * n_feet))
        bufs = _BUFFERS[n_feet] = (sub, a, sub.ctypes.data, a.ctypes.data)
    return bufs


def z_stiffness_map_floats(jc_act: np.ndarray, pitch: np.ndarray, n_feet: int, a: np.ndarray) -> np.ndarray:
    """`z_stiffness_map`'s closed form in Python floats, into the zeros `a` (n_feet x 3 n_feet)."""
    rows = jc_act[:, pitch].tolist()
    for i in range(n_feet):
        z = _plane_z_column([r[3 * i:3 * i + 3] for r in rows[3 * i:3 * i + 3]])
        if z is None:
            return z_stiffness_map_pinv(jc_act, pitch, n_feet)
        a[i, 3 * i:3 * i + 3] = z
    return a


def _plane_z_column(block: list) -> list | None:
    """The squared z column of the pseudo-inverse of a 3x3 block (rows of floats) whose columns
    lie in a plane: with u1, u2 an orthonormal basis of the plane and C = [u1 u2]^T J (2x3),
    J^+ e_z = C^T (C C^T)^-1 [u1_z, u2_z]. None when the columns do not span the plane
    (second singular value below PINV_RCOND of the first)."""
    c = list(zip(*block))  # the columns
    best, normal = -1.0, None
    for p, q in ((0, 1), (0, 2), (1, 2)):  # the plane's normal from its best-spanning pair
        (px, py, pz), (qx, qy, qz) = c[p], c[q]
        n = (py * qz - pz * qy, pz * qx - px * qz, px * qy - py * qx)
        size = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
        if size > best:
            best, normal = size, n
    lengths = [x * x + y * y + z * z for x, y, z in c]
    k = lengths.index(max(lengths))
    if not (best > 0.0 and lengths[k] > 0.0):
        return None
    na = math.sqrt(best)
    ax, ay, az = normal[0] / na, normal[1] / na, normal[2] / na
    nk = math.sqrt(lengths[k])
    ux, uy, uz = c[k][0] / nk, c[k][1] / nk, c[k][2] / nk
    vx, vy, vz = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
    c1 = [ux * x + uy * y + uz * z for x, y, z in c]
    c2 = [vx * x + vy * y + vz * z for x, y, z in c]
    g00 = c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2]
    g01 = c1[0] * c2[0] + c1[1] * c2[1] + c1[2] * c2[2]
    g11 = c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2]
    det = g00 * g11 - g01 * g01
    trace = g00 + g11
    if not det > _RCOND_SQ * trace * trace:  # s2^2 / s1^2 is about det / trace^2
        return None
    y0, y1 = (g11 * uz - g01 * vz) / det, (g00 * vz - g01 * uz) / det
    return [(c1[j] * y0 + c2[j] * y1) ** 2 for j in range(3)]


def z_stiffness_map_pinv(jc_act: np.ndarray, pitch_index, n_feet: int) -> np.ndarray:
    """`z_stiffness_map` by the pseudo-inverse (numpy's SVD, relative cut-off `PINV_RCOND`)."""
    pitch = np.asarray(pitch_index)
    npl = len(pitch) // n_feet
    blocks = np.stack([jc_act[3 * i:3 * i + 3, pitch[i * npl:(i + 1) * npl]] for i in range(n_feet)])
    z_col = np.linalg.pinv(blocks, rcond=PINV_RCOND)[:, :, 2] ** 2   # (n, npl): (J_i^+)_{j,z}^2
    a = np.zeros((n_feet, n_feet * npl))
    for i in range(n_feet):
        a[i, i * npl:(i + 1) * npl] = z_col[i]
    return a


def switched_z_stiffness(kc_des: np.ndarray, swing_leg: int, t: float, period_s: float,
                         kz_switch: float) -> np.ndarray:
    """kc_des with the fast-switching target (`CartesianStiffnessParams.switch_period_s`, a
    disturbance, not the paper's pattern): in the second half of every period of `period_s`
    (s), every leg but the swing leg (-1: none) wants `kz_switch` (N/m). Off (kc_des as it
    is) for a period of 0."""
    if period_s <= 0:
        return kc_des
    half = period_s / 2
    if int(np.floor(t / half + 1e-9)) % 2 == 0:
        return kc_des
    kc = np.full_like(kc_des, kz_switch)
    if swing_leg >= 0:
        kc[swing_leg] = kc_des[swing_leg]
    return kc


def shared_sources(fqp: force_qp.Params, ctrl: ControllerParams) -> dict[str, tuple]:
    """Where the stiffness QP's shared fields come from: the Eq. 6 part from `fqp`, the pitch
    damping kd_leg from `ctrl.gains.kd_pitch` (Sec. 4.1), the nominal allocation kp_nominal_leg from
    `ctrl.gains.kp_high` (Sec. 4.2.2.1) and the servo period dt from
    `ctrl.control_dt` (Table 2); {field: (value, dotted source key)}."""
    sources = {name: (getattr(fqp, name), f"force_qp.{name}") for name in SHARED_FORCE_FIELDS}
    sources["kd_leg"] = (tuple(float(k) for k in ctrl.gains.kd_pitch), "controller.gains.kd_pitch")
    sources["kp_nominal_leg"] = (tuple(float(k) for k in ctrl.gains.kp_high), "controller.gains.kp_high")
    sources["dt"] = (float(ctrl.control_dt), "controller.control_dt")
    return sources


def shared_params(sqp: stiffness_qp.Params, fqp: force_qp.Params, ctrl: ControllerParams,
                  given=None) -> stiffness_qp.Params:
    """The stiffness QP's parameters with one source for what it shares (`shared_sources`). A
    shared field given otherwise (see `derive_fields`) is a contradiction: ValueError naming it
    and where to set it."""
    return derive_fields(sqp, "stiffness_qp", shared_sources(fqp, ctrl), given)


@dataclass
class StiffnessStep:
    """One tick's result: forces (None after a failed solve), pitch stiffness, log channels."""

    f: np.ndarray | None
    kp: np.ndarray
    extra: dict = field(default_factory=dict)
    failed: bool = False


class VariableStiffness:
    """Pitch stiffness and tanks across ticks; `step` is one 200 Hz solve of Eq. 18."""

    def __init__(self, params: stiffness_qp.Params, ctrl: ControllerParams, solver,
                 jc_act_nominal: np.ndarray | None = None) -> None:
        self.p = params
        self.solver = solver
        n, npl = params.n_feet, len(params.pitch_joints)
        if len(ctrl.gains.kp_high) != npl:
            raise ValueError(f"gains.kp_high: needs one value per pitch joint ({npl})")
        self.pitch = np.array(params.pitch_index)
        """Actuated indices of the modulated joints, leg by leg."""
        self.kp = np.tile(np.asarray(ctrl.gains.kp_high, float), n)
        if np.any(self.kp < params.kp_min):
            raise ValueError(f"gains.kp_high: the initial stiffness is below kp_min = {params.kp_min}")
        self.kd = params.kd
        cols = (6 + self.pitch).reshape(n, npl)  # velocity indices: 6 base dofs first
        self._block_rows, self._block_cols = cols[:, :, None], cols[:, None, :]
        """Index arrays of each leg's pitch block of the mass matrix (`storage`)."""
        self.e_tank = np.full(n, float(params.e_max))
        cs = ctrl.cartesian_stiffness
        self.kz_stance, self.kz_late_swing = np.full(n, cs.kz_stance), np.full(n, cs.kz_late_swing)
        """N/m per leg: the pattern's two targets (Sec. 4.2.1)."""
        self.kc_high_nominal = None
        """N/m per leg: the high gains' z-stiffness at the nominal stance (target "relative")."""
        if cs.target == "relative":
            if jc_act_nominal is None:
                raise ValueError("cartesian_stiffness.target = 'relative' needs the nominal stance's Jacobian")
            self.kc_high_nominal = self.a_p(jc_act_nominal) @ self.kp
            self.kz_stance = cs.kz_stance_ratio * self.kc_high_nominal
            self.kz_late_swing = cs.kz_late_swing_ratio * self.kc_high_nominal
        self.switch = (ctrl.cartesian_stiffness.switch_period_s, ctrl.cartesian_stiffness.switch_kz)
        self.ticks = 0
        """Ticks stepped so far: the walk steps once per control tick from t = 0."""
        # without the tank rows, the would-be tank keeps its deficit (stiffness_qp.tank_update)
        self.tank_floor = 0.0 if params.tank_rows else -np.inf
        self.failures = 0

    def desired_z_stiffness(self, swing_leg: int, swing_progress: float) -> np.ndarray:
        """kc_des per leg (Sec. 4.2.1): low in the second half of the swing leg's swing."""
        kc = self.kz_stance.copy()
        if swing_leg >= 0 and swing_progress >= 0.5:
            kc[swing_leg] = self.kz_late_swing[swing_leg]
        return kc

    def a_p(self, jc_act: np.ndarray) -> np.ndarray:
        """Eq. 19-20 reduced to z: (n_feet x n_pitch), leg i's row nonzero on its pitch joints."""
        return z_stiffness_map(jc_act, self.pitch, self.p.n_feet)

    def storage(self, mass_matrix: np.ndarray, q_err: np.ndarray, qd_err: np.ndarray) -> np.ndarray:
        """Eq. 14 per leg over the pitch joints. M_i is the leg's pitch block of the whole-body
        mass matrix (the leg's own inertia as seen by its joints, base coupling left out: Eq. 11
        treats a limb as a chain of its own)."""
        n, npl = self.p.n_feet, len(self.p.pitch_joints)
        m_blocks = mass_matrix[self._block_rows, self._block_cols]       # (n, npl, npl)
        if npl >= 8:  # numpy sums eight or more terms pairwise
            qd = qd_err.reshape(n, npl)
            kinetic = 0.5 * np.einsum("li,lij,lj->l", qd, m_blocks, qd)
            return kinetic + 0.5 * np.sum((self.kp * q_err ** 2).reshape(n, npl), axis=1)
        # In floats, in the order of the array version's operations (einsum's sum of products
        # and a short row's sum run left to right): the same numbers, a fraction of the time.
        blocks, qd, q, kp = m_blocks.tolist(), qd_err.tolist(), q_err.tolist(), self.kp.tolist()
        out = []
        for leg in range(n):
            o, m = leg * npl, blocks[leg]
            kinetic = 0.0
            for i in range(npl):
                for j in range(npl):
                    kinetic += qd[o + i] * m[i][j] * qd[o + j]
            potential = kp[o] * (q[o] * q[o])
            for j in range(o + 1, o + npl):
                potential = potential + kp[j] * (q[j] * q[j])
            out.append(0.5 * kinetic + 0.5 * potential)
        return np.array(out)

    def step(self, force_inputs: dict, jc_act: np.ndarray, h_act: np.ndarray, mass_matrix: np.ndarray,
             q_err: np.ndarray, qd_err: np.ndarray, swing_leg: int, swing_progress: float) -> StiffnessStep:
        """One solve of Eq. 18 and the tank update. `force_inputs`: the contact-force part's inputs
        (p_foot_com, mass, com_acc_des, contact_mask); `jc_act`, `h_act` at the measured state;
        q_err / qd_err over the pitch joints (module docstring); the planner's phase: the leg in
        swing (-1 none) and its swing progress, which set kc_des (`desired_z_stiffness`)."""
        p = self.p
        kc_des = switched_z_stiffness(self.desired_z_stiffness(swing_leg, swing_progress), swing_leg,
                                      self.ticks * p.dt, *self.switch)
        self.ticks += 1
        a_p = self.a_p(jc_act)
        out = self.solver(**force_inputs, jc_act=jc_act, h_act=h_act, kp_prev=self.kp, q_err=q_err,
                          qd_err=qd_err, a_p=a_p, kc_des=kc_des, e_tank=self.e_tank)
        ok = solved(out, "f_contact", "kp_dot", "kp_pitch", "tau_limit_slack")
        if ok:
            kp = np.maximum(out["kp_pitch"].ravel(), p.kp_min)  # solver tolerance below the bound
            kp_dot = (kp - self.kp) / p.dt                      # the rate actually applied
            f = out["f_contact"].ravel().copy()
            slack = out["tau_limit_slack"].ravel().copy()
        else:
            self.failures += 1
            kp, kp_dot, f = self.kp.copy(), np.zeros_like(self.kp), None
            slack = np.full_like(self.kp, np.nan)
        self.e_tank = stiffness_qp.tank_update(self.e_tank, q_err, qd_err, kp_dot, self.kd, p.dt, p.e_max,
                                               self.tank_floor)
        self.kp = kp
        extra = {"kp_pitch": kp, "kp_dot": kp_dot, "kc_z": a_p @ kp, "kc_z_des": kc_des,
                 "e_tank": self.e_tank.copy(), "tau_limit_slack": slack,
                 "storage_v": self.storage(mass_matrix, q_err, qd_err)}
        return StiffnessStep(f=f, kp=kp.copy(), extra=extra, failed=not ok)
