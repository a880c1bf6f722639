"""PNG figures of one walk run (Sec. 4.2, Figures 6, 10 and 11).

`make_walk_figures(log, out_dir)` draws, from one walk log (`vsloco.sim.runlog` schema plus the
walk controller's channels `swing_leg`, `feet_pos`, `feet_des`, `com_pos`, `com_des` and the
runner's `fz_true_mean`, the ground-truth force averaged over each 5 ms control period, which is
what summary.json's peak_touchdown_force_N reports):
- contact_forces_fig6.png: per leg the desired, estimated and ground-truth vertical contact force
  (Figure 6 A-D) and, below, the feedforward torques of the three pitch joints (Figure 6 E-H),
  swing periods (from `swing_leg`, so contact search counts as swing) in dashed boxes;
- joint_tracking_fig10.png: per leg the pitch-joint tracking errors q_des - q (Figure 10);
- touchdown_forces_fig11.png: per leg the ground-truth vertical force with each touchdown marked
  and its peak within 0.3 s annotated, the largest circled (Figure 11);
- feet_and_com.png: foot heights, reference vs measured, and CoM x, y, reference vs measured.
A `log` is as in `log_analysis.as_log`. Comparisons of several runs: `comparison_figures`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from matplotlib.figure import Figure

from vsloco.sim.metrics import TOUCHDOWN_WINDOW_S, touchdown_peaks, tracking_rms, vertical_peak_forces
from vsloco.studies.log_analysis import (FORCE_CHANNEL, Z, as_log, has_forces, joint_index, layout,
                                         log_touchdowns, rms, swing_spans)
from vsloco.studies.plotting import circle_largest, dedup_legend, finish, save, shade, touchdown_marks


FORCE_STYLES = (("f_des", "desired", "-", 1.4), ("f_est", "estimated", "--", 1.2),
           ("f_true", "ground truth", "-", 0.7))


def fig6_contact_forces(log: Mapping[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t = log["t"]
    fig = Figure(figsize=(16, 7), layout="constrained")
    axes = fig.subplots(2, 4, sharex=True)
    for leg in range(len(LEGS)):
        spans = swing_spans(log, leg)
        top, bottom = axes[0, leg], axes[1, leg]
        shade(top, spans)
        shade(bottom, spans)
        for name, label, style, width in FORCE_STYLES:
            if name in log:
                top.plot(t, log[name][:, leg * 3 + Z], style, lw=width, label=label)
        for j in PITCH:
            bottom.plot(t, log["tau_ff"][:, joint_index(leg, j, len(JOINTS))], lw=1.0, label=JOINTS[j])
        top.set_title(f"({'ABCD'[leg]}) {LEGS[leg]}: vertical contact force")
        bottom.set_title(f"({'EFGH'[leg]}) {LEGS[leg]}: feedforward torques")
        top.set_ylabel("f_z [N]")
        bottom.set_ylabel("tau_ff [Nm]")
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[1, 0].legend(loc="best", fontsize="small")
    finish(axes, "Contact forces and feedforward torques (Figure 6; dashed boxes: swing)", fig)
    return fig


def fig10_joint_tracking(log: Mapping[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, err = log["t"], log["q_des"] - log["q"]
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for leg, ax in enumerate(axes.ravel()):
        if "swing_leg" in log:
            shade(ax, swing_spans(log, leg))
        for j in PITCH:
            e = err[:, joint_index(leg, j, len(JOINTS))]
            ax.plot(t, e, lw=1.0, label=f"{JOINTS[j]} (rms {rms(e):.3g})")
        ax.set_title(LEGS[leg])
        ax.set_ylabel("q_des - q [rad]")
        ax.legend(loc="best", fontsize="small")
    pitch = [joint_index(leg, j, len(JOINTS)) for leg in range(len(LEGS)) for j in PITCH]
    overall = tracking_rms(log, pitch)
    finish(axes, f"Pitch-joint tracking errors (Figure 10), rms over all {overall:.4g} rad", fig)
    return fig


def fig11_touchdown_forces(log: Mapping[str, Any], window: float = TOUCHDOWN_WINDOW_S) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, fz = log["t"], vertical_peak_forces(log, FORCE_CHANNEL)
    events = log_touchdowns(log)
    peaks = touchdown_peaks(t, fz, events, window)
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    overall = max((p[1] for p in peaks if p is not None), default=None)
    for leg, ax in enumerate(axes.ravel()):
        ax.plot(t, fz[:, leg], color="C0", lw=0.9, label="ground truth f_z (5 ms mean)")
        for event in events:
            if int(event["leg"]) == leg:
                ax.axvspan(float(event["t"]), float(event["t"]) + window, color="C1", alpha=0.12,
                           lw=0, zorder=0)
        touchdown_marks(ax, events, peaks, leg)
        circle_largest(ax, [p for e, p in zip(events, peaks) if int(e["leg"]) == leg and p])
        ax.set_title(LEGS[leg])
        ax.set_ylabel("f_z [N]")
        ax.margins(y=0.12)
        dedup_legend(ax)
    peak_text = "no touchdowns" if overall is None else f"largest {overall:.0f} N"
    finish(axes, f"Touchdown forces (Figure 11): peak within {window:g} s of each touchdown, "
                  f"{peak_text}", fig)
    return fig


def fig_feet_and_com(log: Mapping[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t = log["t"]
    fig = Figure(figsize=(11, 9), layout="constrained")
    axes = fig.subplots(3, 2, sharex=True)
    for leg, ax in enumerate(axes[:2].ravel()):
        if "swing_leg" in log:
            shade(ax, swing_spans(log, leg))
        ax.plot(t, log["feet_des"][:, leg * 3 + Z], "--", label="reference")
        ax.plot(t, log["feet_pos"][:, leg * 3 + Z], lw=1.0, label="measured")
        ax.set_title(f"{LEGS[leg]} foot height")
        ax.set_ylabel("z [m]")
    for i, ax in enumerate(axes[2]):
        ax.plot(t, log["com_des"][:, i], "--", label="reference")
        ax.plot(t, log["com_pos"][:, i], lw=1.0, label="measured")
        ax.set_title(f"CoM {'xy'[i]}")
        ax.set_ylabel(f"{'xy'[i]} [m]")
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[2, 0].legend(loc="best", fontsize="small")
    finish(axes, "Feet and CoM: reference vs measured", fig)
    return fig


# name -> (channels needed, builder)
WALK_FIGURES = {
    "contact_forces_fig6": (("swing_leg", "tau_ff"), fig6_contact_forces),
    "joint_tracking_fig10": (("q", "q_des"), fig10_joint_tracking),
    "touchdown_forces_fig11": (("t",), fig11_touchdown_forces),
    "feet_and_com": (("feet_pos", "feet_des", "com_pos", "com_des"), fig_feet_and_com),
}


def make_walk_figures(log: Any, out_dir: Path | str, dpi: int = 100) -> list[Path]:
    """Draw the walk figures whose channels the log has; return the PNG paths written."""
    log = as_log(log)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if len(log.get("t", ())) == 0:
        return []
    written = []
    for name, (needs, build) in WALK_FIGURES.items():
        if not all(ch in log for ch in needs):
            continue
        if build is fig11_touchdown_forces and not has_forces(log):
            continue
        written.append(save(build(log), out_dir / f"{name}.png", dpi))
    return written
