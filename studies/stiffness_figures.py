"""PNG figures of a variable-stiffness walk (Sec. 4.2.1, Figures 7, 8 and 9), from its log.

`make_stiffness_figures(log, out_dir)` draws, when the log has the variable mode's channels
(controller/variable_stiffness.py LOG_CHANNELS):
- stiffness_fig7.png: per leg the desired (dashed red) and actual Cartesian z-stiffness
  (Figure 7 A-D) and, below, the stiffness of the three pitch joints (Figure 7 E-H);
- epsilon_fig8.png: per leg the torque-limit slacks epsilon of the pitch joints (Figure 8);
- tank_energy_fig9.png: per leg the tank energy with E_max, swing periods in dashed boxes
  (Figure 9), and the passivity audit's numbers in the title (sim/passivity.py).
Swing periods come from `swing_leg` (contact search counts as swing), as in the walk figures.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.figure import Figure

from vsloco.studies.log_analysis import as_log, layout, swing_spans
from vsloco.studies.plotting import finish, save, shade

STIFFNESS_CHANNELS = ("kc_z", "kc_z_des", "kp_pitch", "tau_limit_slack", "e_tank", "swing_leg")
"""Channels that mark a log as a variable-stiffness walk log."""


def _spans(log: Mapping[str, Any], leg: int):
    return swing_spans(log, leg) if "swing_leg" in log else []


def fig7_stiffness(log: Mapping[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t = log["t"]
    fig = Figure(figsize=(16, 7), layout="constrained")
    axes = fig.subplots(2, 4, sharex=True)
    for leg in range(len(LEGS)):
        top, bottom = axes[0, leg], axes[1, leg]
        for ax in (top, bottom):
            shade(ax, _spans(log, leg))
        top.plot(t, log["kc_z_des"][:, leg], "r--", lw=1.4, label="desired")
        top.plot(t, log["kc_z"][:, leg], color="C0", lw=1.0, label="actual (Eq. 19)")
        for c, j in enumerate(PITCH):
            bottom.plot(t, log["kp_pitch"][:, leg * len(PITCH) + c], lw=1.0, label=JOINTS[j])
        for ax, panels, what, ylabel in ((top, "ABCD", "Cartesian z-stiffness", "K_z [N/m]"),
                                         (bottom, "EFGH", "joint stiffness", "k_p [Nm/rad]")):
            ax.set_title(f"({panels[leg]}) {LEGS[leg]}: {what}")
            ax.set_ylabel(ylabel)
    for ax in axes[:, 0]:
        ax.legend(loc="best", fontsize="small")
    finish(axes, "Cartesian and joint stiffness (Figure 7; dashed boxes: swing)", fig)
    return fig


def fig8_epsilon(log: Mapping[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, eps = log["t"], log["tau_limit_slack"]
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for leg, ax in enumerate(axes.ravel()):
        shade(ax, _spans(log, leg))
        for c, j in enumerate(PITCH):
            e = eps[:, leg * len(PITCH) + c]
            peak = np.nanmax(e) if np.isfinite(e).any() else np.nan
            ax.plot(t, e, lw=1.0, label=f"{JOINTS[j]} (max {peak:.3g})")
        ax.set_title(f"({'ABCD'[leg]}) {LEGS[leg]}")
        ax.set_ylabel("epsilon [-]")
        ax.legend(loc="best", fontsize="small")
    finite = eps[np.isfinite(eps)]
    stats = f"max {finite.max():.3g}, mean {finite.mean():.2g}" if finite.size else "no solution"
    finish(axes, f"Torque-limit slack epsilon, |tau| <= (1 + eps) tau_c (Figure 8): {stats}", fig)
    return fig


def fig9_tank_energy(log: Mapping[str, Any], e_max: float | None = None) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, e = log["t"], log["e_tank"]
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for leg, ax in enumerate(axes.ravel()):
        shade(ax, _spans(log, leg))
        ax.plot(t, e[:, leg], color="C0", lw=1.1, label="E_tank")
        if e_max is not None:
            ax.axhline(e_max, color="r", ls="--", lw=0.9, label=f"E_max = {e_max:g} J")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"({'ABCD'[leg]}) {LEGS[leg]}: min {np.nanmin(e[:, leg]):.4g} J")
        ax.set_ylabel("E [J]")
        ax.legend(loc="best", fontsize="small")
    title = "Tank energy (Figure 9; dashed boxes: swing)"
    audit = _audit_line(log, e_max)
    finish(axes, f"{title}{audit}", fig)
    return fig


def _audit_line(log: Mapping[str, Any], e_max: float | None) -> str:
    needs = ("q", "q_des", "qd", "qd_des", "kd", "kp_dot", "storage_v")
    if e_max is None or not all(ch in log for ch in needs):
        return ""
    from vsloco.sim.passivity import audit_summary
    dt = float(np.median(np.diff(log["t"]))) if len(log["t"]) > 1 else 0.0
    s = audit_summary(log, e_max=e_max, dt=dt)
    ok = "passive" if s.get("passivity_ok") else "VIOLATION"
    return f"\naudit: {ok}, passivity margin {s['passivity_margin_J']:.3g} J (smallest over legs and windows)"


def _e_max(log: Mapping[str, Any]) -> float | None:
    cfg = (log.get("meta") or {}).get("config") or {}
    value = (cfg.get("stiffness_qp") or {}).get("e_max")
    return float(value) if value is not None else None


def make_stiffness_figures(log: Any, out_dir: Path | str, dpi: int = 100) -> list[Path]:
    """Draw Figures 7, 8, 9 if the log is a variable-stiffness walk log; return the PNG paths."""
    log = as_log(log)
    if len(log.get("t", ())) == 0 or not all(ch in log for ch in STIFFNESS_CHANNELS):
        return []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [save(fig7_stiffness(log), out_dir / "stiffness_fig7.png", dpi),
            save(fig8_epsilon(log), out_dir / "epsilon_fig8.png", dpi),
            save(fig9_tank_energy(log, _e_max(log)), out_dir / "tank_energy_fig9.png", dpi)]
