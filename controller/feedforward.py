"""Torque feedforward of the walk (Eq. 6-8 and, in mode "variable", Eq. 18).

`ForceFeedforward`: the contact-force QP (Eq. 6) at the measured state; on a failed solve the
last good forces (the least-squares split before the first). `VariableFeedforward`: the
stiffness-and-force QP (Eq. 18, `variable_stiffness`) in its place, which also sets the
pitch stiffnesses; a failed solve falls back to the contact-force QP. Both return the forces
and the joint stiffness for the impedance; tau_ff = S (h - Jc^T f) (Eq. 8) is the walk's.
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.robots import robot_spec
from vsloco.controller.solvers import solved
from vsloco.controller.variable_stiffness import VariableStiffness, z_stiffness_map
from vsloco.controller.variable_stiffness import log_channels as variable_log_channels


def force_inputs(mass: float, feet: np.ndarray, com: np.ndarray, com_acc_xy: np.ndarray,
                 contact_mask: np.ndarray) -> dict:
    """Inputs of the contact-force part (Eq. 5-6), shared by Eq. 6 and Eq. 18."""
    com_acc = np.zeros(3)
    com_acc[:2] = com_acc_xy
    return dict(p_foot_com=(feet - com).ravel(), mass=mass, com_acc_des=com_acc,
                contact_mask=contact_mask.astype(float))


class ForceFeedforward:
    """The contact-force QP (Eq. 6) with its fallback; fixed joint gains `kp`."""

    def __init__(self, solver, f_initial: np.ndarray, kp: np.ndarray, pitch_index, spec=None) -> None:
        self.LOG_CHANNELS = {"kc_z": variable_log_channels(spec or robot_spec())["kc_z"]}
        """The Cartesian z-stiffness the fixed gains give (Eq. 19-20), the quantity the variable
        mode tracks, so the modes compare on it."""
        self.solver = solver
        self.f_last = f_initial
        self.kp = kp
        self.pitch = np.asarray(pitch_index)
        self.kp_pitch = kp[self.pitch]
        self.failures = 0

    def forces(self, inputs: dict, jc_act: np.ndarray) -> np.ndarray:
        """Eq. 6's forces, or the last good ones after a failed solve (counted)."""
        out = self.solver(**inputs, jc_act=jc_act)
        if not solved(out, "f_contact"):
            self.failures += 1
            return self.f_last
        self.f_last = out["f_contact"].ravel()
        return self.f_last

    def kc_z(self, jc_act: np.ndarray) -> np.ndarray:
        """N/m. The Cartesian z-stiffness per leg that the fixed gains give (Eq. 19-20)."""
        return z_stiffness_map(jc_act, self.pitch, jc_act.shape[0] // 3) @ self.kp_pitch

    def failures_by_name(self) -> dict:
        return {"force_qp": self.failures}


class VariableFeedforward:
    """Eq. 18 in place of Eq. 6 (`VariableStiffness`), with Eq. 6 as its fallback. `base_kp`:
    the joint gains whose pitch entries Eq. 18 replaces (the yaw joints keep theirs)."""

    def __init__(self, stiffness: VariableStiffness, fallback: ForceFeedforward, base_kp: np.ndarray,
                 spec=None) -> None:
        self.LOG_CHANNELS = variable_log_channels(spec or robot_spec())
        self.stiffness = stiffness
        self.fallback = fallback
        self.base_kp = base_kp
        self.failures = 0

    def step(self, inputs: dict, jc_act: np.ndarray, h_act: np.ndarray, mass_matrix: np.ndarray,
             q_err: np.ndarray, qd_err: np.ndarray, swing_leg: int, swing_progress: float,
             extra: dict) -> tuple[np.ndarray, np.ndarray]:
        """(forces, kp) from one solve of Eq. 18 on the pitch joints' errors `q_err`, `qd_err`
        and the planner's phase; adds Eq. 18's channels to `extra`."""
        vs = self.stiffness
        step = vs.step(inputs, jc_act, h_act, mass_matrix, q_err, qd_err, swing_leg, swing_progress)
        if step.failed:
            self.failures += 1
            f = self.fallback.forces(inputs, jc_act)
        else:
            f = self.fallback.f_last = step.f
        kp = self.base_kp.copy()
        kp[vs.pitch] = step.kp
        extra.update(step.extra)
        return f, kp

    def failures_by_name(self) -> dict:
        return {"force_qp": self.fallback.failures, "stiffness_qp": self.failures}
