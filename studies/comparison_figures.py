"""PNG figures comparing several runs (e.g. high / low / variable stiffness, Sec. 4.2.2).

`comparison_figures({label: log}, out_dir)` overlays runs for Figure 10 and Figure 11, adds a bar
chart of the two numbers the paper compares, and swing_landing_comparison.png: how the swing foot
follows its vertical reference through a swing (`log_analysis.swing_profiles`) and how hard it
lands against how fast it descends (`log_analysis.landing_speeds`). A `log` is as in
`log_analysis.as_log`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.figure import Figure

from vsloco.sim.metrics import TOUCHDOWN_WINDOW_S, tracking_rms, vertical_peak_forces
from vsloco.studies.log_analysis import (FORCE_CHANNEL, LANDING_CHANNELS, as_log, has_forces, layout,
                                         joint_index, landing_speeds, rms, run_peaks, swing_profiles)
from vsloco.studies.plotting import circle_largest, finish, save, touchdown_marks


def _compare_tracking(logs: Mapping[str, dict]) -> Figure:
    LEGS, JOINTS, PITCH = layout(next(iter(logs.values())))  # the log's robot
    fig = Figure(figsize=(13, 10), layout="constrained")
    axes = fig.subplots(len(LEGS), len(PITCH), sharex=True, squeeze=False)
    for k, (label, log) in enumerate(logs.items()):
        err = log["q_des"] - log["q"]
        for leg in range(len(LEGS)):
            for c, j in enumerate(PITCH):
                e = err[:, joint_index(leg, j, len(JOINTS))]
                axes[leg, c].plot(log["t"], e, color=f"C{k}", lw=0.9,
                                  label=f"{label} (rms {rms(e):.3g})")
    for leg in range(len(LEGS)):
        for c, j in enumerate(PITCH):
            axes[leg, c].set_title(f"{LEGS[leg]} {JOINTS[j]}", fontsize="small")
            axes[leg, c].legend(loc="best", fontsize="xx-small")
        axes[leg, 0].set_ylabel("q_des - q [rad]")
    finish(axes, "Pitch-joint tracking errors (Figure 10)", fig)
    return fig


def _compare_touchdowns(logs: Mapping[str, dict]) -> Figure:
    LEGS, JOINTS, PITCH = layout(next(iter(logs.values())))  # the log's robot
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for k, (label, log) in enumerate(logs.items()):
        fz = vertical_peak_forces(log, FORCE_CHANNEL)
        events, peaks = run_peaks(log)
        for leg, ax in enumerate(axes.ravel()):
            leg_peaks = [p for e, p in zip(events, peaks) if int(e["leg"]) == leg and p]
            best = max((p[1] for p in leg_peaks), default=None)
            tag = f"{label} (max {best:.0f} N)" if best is not None else label
            ax.plot(log["t"], fz[:, leg], color=f"C{k}", lw=0.8, label=tag)
            touchdown_marks(ax, events, peaks, leg, colour=f"C{k}", label_kinds=False)
            circle_largest(ax, leg_peaks)
    for leg, ax in enumerate(axes.ravel()):
        ax.set_title(LEGS[leg])
        ax.set_ylabel("f_z [N]")
        ax.legend(loc="best", fontsize="x-small")
    finish(axes, "Touchdown forces (Figure 11): ground truth, peak within "
                  f"{TOUCHDOWN_WINDOW_S:g} s of each touchdown", fig)
    return fig


def _compare_landings(logs: Mapping[str, dict]) -> Figure:
    LEGS, JOINTS, PITCH = layout(next(iter(logs.values())))  # the log's robot
    fig = Figure(figsize=(13, 4.2), layout="constrained")
    ax_z, ax_v, ax_f = fig.subplots(1, 3)
    t_swing = None
    for k, (label, log) in enumerate(logs.items()):
        times, z_err, vz_err = swing_profiles(log)
        t_swing = t_swing or ((log.get("meta") or {}).get("config") or {}).get("planner", {}).get("t_swing")
        for ax, err in ((ax_z, z_err), (ax_v, vz_err)):
            enough = np.sum(np.isfinite(err), axis=0) >= min(5, len(err))  # quartiles of a few swings
            if len(err) and enough.any():
                lo, mid, hi = np.nanpercentile(1000.0 * err[:, enough], (25, 50, 75), axis=0)
                ax.fill_between(times[enough], lo, hi, color=f"C{k}", alpha=0.15, lw=0)
                ax.plot(times[enough], mid, color=f"C{k}", lw=1.4, label=f"{label} ({len(err)} swings)")
        landings = landing_speeds(log)
        if landings:
            vz = np.array([e["vz"] for e in landings])
            force = np.array([e["force"] for e in landings])
            step_up = np.array([e["kind"] == "step-up" for e in landings])
            median = np.median(force[~step_up]) if (~step_up).any() else np.nan
            ax_f.scatter(-vz[~step_up], force[~step_up], s=14, color=f"C{k}",
                         label=f"{label} (median {median:.0f} N)")
            ax_f.scatter(-vz[step_up], force[step_up], s=22, color=f"C{k}", marker="x")
    ax_z.set_ylabel("foot z - reference [mm]")
    ax_v.set_ylabel("foot vz - reference [mm/s]")
    for ax in (ax_z, ax_v):
        ax.axhline(0.0, color="0.3", lw=0.6)
        if t_swing:
            ax.axvline(0.5 * t_swing, color="0.3", lw=0.6, ls=":")
            ax.axvline(t_swing, color="0.3", lw=0.6, ls="--")
        ax.set_xlabel("time since lift-off [s] (median, quartiles)")
    if t_swing:
        ax_z.set_title(f"dotted: t_s/2, the late-swing stiffness starts; dashed: t_s = {t_swing:g} s",
                       fontsize="small")
        for ax in (ax_z, ax_v):  # later only contact searches and step-up placements: few swings
            ax.set_xlim(0.0, 1.15 * t_swing)
    ax_f.set_xlabel("descent speed before touchdown [m/s]")
    ax_f.set_ylabel("touchdown force [N]")
    ax_f.set_title("x: first contacts of step-up reflexes", fontsize="small")
    for ax in (ax_z, ax_v, ax_f):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    fig.suptitle("Swing foot against its vertical reference, and landing speed against touchdown force")
    return fig


def _compare_bars(logs: Mapping[str, dict]) -> Figure:
    LEGS, JOINTS, PITCH = layout(next(iter(logs.values())))  # the log's robot
    labels = list(logs)
    peak, rms_values = [], []
    pitch = [joint_index(leg, j, len(JOINTS)) for leg in range(len(LEGS)) for j in PITCH]
    for log in logs.values():
        _, peaks = run_peaks(log)
        peak.append(max((p[1] for p in peaks if p), default=np.nan))
        value = tracking_rms(log, pitch)
        rms_values.append(np.nan if value is None else value)
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax_f, ax_e = fig.subplots(1, 2)
    colours = [f"C{k}" for k in range(len(labels))]
    for ax, values, ylabel, fmt in ((ax_f, peak, "largest touchdown force [N]", "{:.0f}"),
                                    (ax_e, rms_values, "pitch tracking rms [rad]", "{:.3g}")):
        bars = ax.bar(labels, values, color=colours)
        ax.bar_label(bars, labels=[fmt.format(v) for v in values], fontsize="small")
        ax.set_ylabel(ylabel)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Impact vs tracking (Sec. 4.2.2)")
    return fig


def comparison_figures(logs: Mapping[str, Any], out_dir: Path | str, dpi: int = 100) -> list[Path]:
    """Overlay runs labelled by the keys of `logs`: joint_tracking_comparison_fig10.png,
    touchdown_forces_comparison_fig11.png, comparison_bars.png and, for logs with the swing
    channels, swing_landing_comparison.png; return the paths."""
    if not logs:
        raise ValueError("comparison_figures: no logs given")
    loaded = {str(label): as_log(log) for label, log in logs.items()}
    for label, log in loaded.items():
        missing = [ch for ch in ("t", "q", "q_des") if ch not in log]
        if missing or not has_forces(log):
            raise ValueError(f"comparison_figures: log {label!r} lacks "
                             f"{', '.join(missing) or 'fz_true_peak / f_true'}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [save(_compare_tracking(loaded), out_dir / "joint_tracking_comparison_fig10.png", dpi),
             save(_compare_touchdowns(loaded), out_dir / "touchdown_forces_comparison_fig11.png", dpi),
             save(_compare_bars(loaded), out_dir / "comparison_bars.png", dpi)]
    if all(all(ch in log for ch in LANDING_CHANNELS) for log in loaded.values()):
        paths.append(landing_comparison_figure(loaded, out_dir, dpi))
    return paths


def landing_comparison_figure(logs: Mapping[str, Any], out_dir: Path | str, dpi: int = 100) -> Path:
    """swing_landing_comparison.png for the runs labelled by the keys of `logs`: each swing foot
    against its vertical reference through the swing, and touchdown force against descent speed."""
    loaded = {str(label): as_log(log) for label, log in logs.items()}
    for label, log in loaded.items():
        missing = [ch for ch in ("t", *LANDING_CHANNELS) if ch not in log]
        if missing:
            raise ValueError(f"landing_comparison_figure: log {label!r} lacks {', '.join(missing)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return save(_compare_landings(loaded), out_dir / "swing_landing_comparison.png", dpi)
