"""PNG figures of a walk run (Sec. 4.2, Figures 6, 10 and 11) and comparisons of several runs.

`make_walk_figures(log, out_dir)` draws, from one walk log (`vsloco.sim.runlog` schema plus the
walk controller's channels `swing_leg`, `feet_pos`, `feet_des`, `com_pos`, `com_des` and the
runner's `fz_true_mean`, the ground-truth force averaged over each 5 ms control period, which is
what summary.json's peak_touchdown_force_N reports; a single 0.5 ms step of DART's rigid contact
scales with 1/dt):
- contact_forces_fig6.png: per leg the desired, estimated and ground-truth vertical contact force
  (Figure 6 A-D) and, below, the feedforward torques of the three pitch joints (Figure 6 E-H),
  swing periods (from `swing_leg`, so contact search counts as swing) in dashed boxes;
- joint_tracking_fig10.png: per leg the pitch-joint tracking errors q_des - q (Figure 10);
- touchdown_forces_fig11.png: per leg the ground-truth vertical force with each touchdown marked
  and its peak within 0.3 s annotated, the largest circled (Figure 11);
- feet_and_com.png: foot heights, reference vs measured, and CoM x, y, reference vs measured.

`comparison_figures({label: log}, out_dir)` overlays runs (e.g. high / low / variable stiffness,
Sec. 4.2.2) for Figure 10 and Figure 11, adds a bar chart of the two numbers the paper
compares, and swing_landing_comparison.png: how the swing foot follows its vertical reference
through a swing (`swing_profiles`) and how hard it lands against how fast it descends
(`landing_speeds`). A `log` is a log.npz path, a dict from `load_log`, or the runner's `RunLog`.
Touchdowns come from meta["touchdowns"]; a log without them gets them from the ends of the
`swing_leg` periods (kind "unknown").
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsloco.sim.metrics import (TOUCHDOWN_WINDOW_S, touchdown_peaks, tracking_rms,
                                vertical_peak_forces)
from vsloco.sim.runlog import JOINTS, LEGS, load_log
from vsloco.studies.figures import PITCH, Z, _joint_index, _swing_intervals

WALK_CHANNELS = ("swing_leg",)
"""Channels that mark a log as a walk log (figures.make_figures dispatches on them)."""
KIND_COLOURS = {"early": "C2", "nominal": "C0", "late": "C3", "blind": "C4", "step-up": "C1",
                "unknown": "0.4"}
FORCE_CHANNEL = "fz_true_mean"
"""Ground-truth vertical force drawn and peaked, as in summary.json (module docstring)."""


def as_log(log: Any) -> dict[str, Any]:
    """A log as a dict of arrays with "meta": from a path, a `load_log` dict or a `RunLog`."""
    if isinstance(log, (str, Path)):
        return load_log(log)
    if hasattr(log, "shapes"):  # RunLog: the rows written so far
        return {**{name: log[name] for name in log.shapes}, "meta": dict(log.meta)}
    return dict(log)


def swing_spans(log: Mapping[str, Any], leg: int) -> list[tuple[float, float]]:
    """[start, end) times of the leg's swings (swing and contact search), from `swing_leg`."""
    sl = log["swing_leg"]
    not_swinging = np.where(np.isfinite(sl), sl != leg, True).astype(float)
    return _swing_intervals(log["t"], not_swinging)


def log_touchdowns(log: Mapping[str, Any]) -> list[dict]:
    """meta["touchdowns"], or touchdowns at the ends of the swing_leg periods (kind unknown)."""
    events = (log.get("meta") or {}).get("touchdowns")
    if events is not None:
        return list(events)
    if "swing_leg" not in log:
        return []
    t, sl = log["t"], np.nan_to_num(log["swing_leg"], nan=-1.0)
    ends = np.flatnonzero((sl[:-1] >= 0) & (sl[1:] != sl[:-1])) + 1
    return [{"t": float(t[k]), "leg": int(sl[k - 1]), "kind": "unknown"} for k in ends]


def _shade(ax, spans) -> None:
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, facecolor="0.92", edgecolor="0.45", linestyle="--", linewidth=0.8,
                   zorder=0, label="swing" if k == 0 else None)


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    FigureCanvasAgg(fig)  # no pyplot: the figure is freed with `fig`
    fig.savefig(path, dpi=dpi)
    return path


def _finish(axes, title: str, fig: Figure) -> None:
    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
    for ax in np.atleast_2d(axes)[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title)


_FORCES = (("f_des", "desired", "-", 1.4), ("f_est", "estimated", "--", 1.2),
           ("f_true", "ground truth", "-", 0.7))


def fig6_contact_forces(log: Mapping[str, Any]) -> Figure:
    t = log["t"]
    fig = Figure(figsize=(16, 7), layout="constrained")
    axes = fig.subplots(2, 4, sharex=True)
    for leg in range(4):
        spans = swing_spans(log, leg)
        top, bottom = axes[0, leg], axes[1, leg]
        _shade(top, spans)
        _shade(bottom, spans)
        for name, label, style, width in _FORCES:
            if name in log:
                top.plot(t, log[name][:, leg * 3 + Z], style, lw=width, label=label)
        for j in PITCH:
            bottom.plot(t, log["tau_ff"][:, _joint_index(leg, j)], lw=1.0, label=JOINTS[j])
        top.set_title(f"({'ABCD'[leg]}) {LEGS[leg]}: vertical contact force")
        bottom.set_title(f"({'EFGH'[leg]}) {LEGS[leg]}: feedforward torques")
        top.set_ylabel("f_z [N]")
        bottom.set_ylabel("tau_ff [Nm]")
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[1, 0].legend(loc="best", fontsize="small")
    _finish(axes, "Contact forces and feedforward torques (Figure 6; dashed boxes: swing)", fig)
    return fig


def _rms(err: np.ndarray) -> float:
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")


def fig10_joint_tracking(log: Mapping[str, Any]) -> Figure:
    t, err = log["t"], log["q_des"] - log["q"]
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for leg, ax in enumerate(axes.ravel()):
        if "swing_leg" in log:
            _shade(ax, swing_spans(log, leg))
        for j in PITCH:
            e = err[:, _joint_index(leg, j)]
            ax.plot(t, e, lw=1.0, label=f"{JOINTS[j]} (rms {_rms(e):.3g})")
        ax.set_title(LEGS[leg])
        ax.set_ylabel("q_des - q [rad]")
        ax.legend(loc="best", fontsize="small")
    pitch = [_joint_index(leg, j) for leg in range(4) for j in PITCH]
    rms = tracking_rms(log, pitch)
    _finish(axes, f"Pitch-joint tracking errors (Figure 10), rms over all {rms:.4g} rad", fig)
    return fig


def _touchdown_marks(ax, events, peaks, leg: int, colour=None, label_kinds=True) -> None:
    for event, peak in zip(events, peaks):
        if int(event["leg"]) != leg:
            continue
        kind = str(event.get("kind", "unknown"))
        ax.axvline(float(event["t"]), color=colour or KIND_COLOURS.get(kind, "0.4"), lw=0.9,
                   ls=":", label=f"touchdown ({kind})" if label_kinds else None)
        if peak is not None:
            ax.plot(*peak, "v", color=colour or "k", ms=5)
            ax.annotate(f"{peak[1]:.0f} N", peak, textcoords="offset points", xytext=(11, -3),
                        fontsize="x-small", color=colour or "k")


def _dedup_legend(ax) -> None:
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    if unique:
        ax.legend(unique.values(), unique.keys(), loc="best", fontsize="x-small")


def _circle_largest(ax, peaks_leg: list[tuple[float, float]]) -> None:
    if peaks_leg:
        tp, fp = max(peaks_leg, key=lambda p: p[1])
        ax.plot(tp, fp, "o", ms=16, mfc="none", mec="red", mew=1.5)


def fig11_touchdown_forces(log: Mapping[str, Any], window: float = TOUCHDOWN_WINDOW_S) -> Figure:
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
        _touchdown_marks(ax, events, peaks, leg)
        _circle_largest(ax, [p for e, p in zip(events, peaks) if int(e["leg"]) == leg and p])
        ax.set_title(LEGS[leg])
        ax.set_ylabel("f_z [N]")
        ax.margins(y=0.12)
        _dedup_legend(ax)
    peak_text = "no touchdowns" if overall is None else f"largest {overall:.0f} N"
    _finish(axes, f"Touchdown forces (Figure 11): peak within {window:g} s of each touchdown, "
                  f"{peak_text}", fig)
    return fig


def fig_feet_and_com(log: Mapping[str, Any]) -> Figure:
    t = log["t"]
    fig = Figure(figsize=(11, 9), layout="constrained")
    axes = fig.subplots(3, 2, sharex=True)
    for leg, ax in enumerate(axes[:2].ravel()):
        if "swing_leg" in log:
            _shade(ax, swing_spans(log, leg))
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
    _finish(axes, "Feet and CoM: reference vs measured", fig)
    return fig


# name -> (channels needed, builder)
WALK_FIGURES = {
    "contact_forces_fig6": (("swing_leg", "tau_ff"), fig6_contact_forces),
    "joint_tracking_fig10": (("q", "q_des"), fig10_joint_tracking),
    "touchdown_forces_fig11": (("t",), fig11_touchdown_forces),
    "feet_and_com": (("feet_pos", "feet_des", "com_pos", "com_des"), fig_feet_and_com),
}


def _has_forces(log: Mapping[str, Any]) -> bool:
    return FORCE_CHANNEL in log or "fz_true_peak" in log or "f_true" in log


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
        if build is fig11_touchdown_forces and not _has_forces(log):
            continue
        written.append(_save(build(log), out_dir / f"{name}.png", dpi))
    return written


# --------------------------------------------------------------------------- comparisons


def _compare_tracking(logs: Mapping[str, dict]) -> Figure:
    fig = Figure(figsize=(13, 10), layout="constrained")
    axes = fig.subplots(4, 3, sharex=True)
    for k, (label, log) in enumerate(logs.items()):
        err = log["q_des"] - log["q"]
        for leg in range(4):
            for c, j in enumerate(PITCH):
                e = err[:, _joint_index(leg, j)]
                axes[leg, c].plot(log["t"], e, color=f"C{k}", lw=0.9,
                                  label=f"{label} (rms {_rms(e):.3g})")
    for leg in range(4):
        for c, j in enumerate(PITCH):
            axes[leg, c].set_title(f"{LEGS[leg]} {JOINTS[j]}", fontsize="small")
            axes[leg, c].legend(loc="best", fontsize="xx-small")
        axes[leg, 0].set_ylabel("q_des - q [rad]")
    _finish(axes, "Pitch-joint tracking errors (Figure 10)", fig)
    return fig


def _run_peaks(log: dict) -> tuple[list[dict], list]:
    events = log_touchdowns(log)
    return events, touchdown_peaks(log["t"], vertical_peak_forces(log, FORCE_CHANNEL), events)


def _compare_touchdowns(logs: Mapping[str, dict]) -> Figure:
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for k, (label, log) in enumerate(logs.items()):
        fz = vertical_peak_forces(log, FORCE_CHANNEL)
        events, peaks = _run_peaks(log)
        for leg, ax in enumerate(axes.ravel()):
            leg_peaks = [p for e, p in zip(events, peaks) if int(e["leg"]) == leg and p]
            best = max((p[1] for p in leg_peaks), default=None)
            tag = f"{label} (max {best:.0f} N)" if best is not None else label
            ax.plot(log["t"], fz[:, leg], color=f"C{k}", lw=0.8, label=tag)
            _touchdown_marks(ax, events, peaks, leg, colour=f"C{k}", label_kinds=False)
            _circle_largest(ax, leg_peaks)
    for leg, ax in enumerate(axes.ravel()):
        ax.set_title(LEGS[leg])
        ax.set_ylabel("f_z [N]")
        ax.legend(loc="best", fontsize="x-small")
    _finish(axes, "Touchdown forces (Figure 11): ground truth, peak within "
                  f"{TOUCHDOWN_WINDOW_S:g} s of each touchdown", fig)
    return fig


SWING_PROFILE_STEP_S = 0.025
"""s. Spacing of the times since lift-off at which `swing_profiles` reads every swing."""


def _leg_swings(log: Mapping[str, Any]):
    """(leg, first row, end row) of every swing (contact search included), in time order."""
    sl = np.nan_to_num(np.asarray(log["swing_leg"], dtype=float), nan=-1.0)
    edges = np.flatnonzero(np.diff(sl) != 0) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(sl)]
    return [(int(sl[a]), int(a), int(b)) for a, b in zip(starts, ends) if sl[a] >= 0 and b - a >= 3]


def swing_profiles(log: Mapping[str, Any], step: float = SWING_PROFILE_STEP_S):
    """Per swing, the swing foot's vertical tracking against the time since lift-off:
    (time (n,) in s, z_err (swings, n) in m, vz_err (swings, n) in m/s), errors measured minus
    reference (`feet_pos` - `feet_des`; positive: the foot is above or rises faster than its
    reference), NaN after the swing's end. A swing runs while `swing_leg` names the leg: contact
    search and a step-up reflex's second placement included. Swings cut by the log's ends are
    left out. `log` as in `as_log`."""
    log = as_log(log)
    t = np.asarray(log["t"], dtype=float)
    swings = [(leg, a, b) for leg, a, b in _leg_swings(log) if a > 0 and b < len(t)]
    if not swings:
        return np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0))
    dt = float(np.median(np.diff(t)))
    times = np.arange(0.0, max(t[b - 1] - t[a] for _, a, b in swings) + dt / 2, step)
    z_err = np.full((len(swings), len(times)), np.nan)
    vz_err = np.full_like(z_err, np.nan)
    for k, (leg, a, b) in enumerate(swings):
        z = np.asarray(log["feet_pos"])[a:b, 3 * leg + 2]
        z_des = np.asarray(log["feet_des"])[a:b, 3 * leg + 2]
        rows = np.rint(times / dt).astype(int)
        inside = rows < b - a
        z_err[k, inside] = (z - z_des)[rows[inside]]
        vz_err[k, inside] = (np.gradient(z, t[a:b]) - np.gradient(z_des, t[a:b]))[rows[inside]]
    return times, z_err, vz_err


def landing_speeds(log: Mapping[str, Any]) -> list[dict]:
    """Per touchdown: leg, kind, the foot's vertical velocity between the two logged ticks before
    the touchdown tick (m/s, negative when descending) and its peak force (as summary.json).
    `log` as in `as_log`."""
    log = as_log(log)
    t = np.asarray(log["t"], dtype=float)
    feet = np.asarray(log["feet_pos"])
    events, peaks = _run_peaks(log)
    out = []
    for event, peak in zip(events, peaks):
        k = int(np.searchsorted(t, float(event["t"]) - 1e-9))
        if peak is None or k < 2:
            continue
        leg = int(event["leg"])
        vz = (feet[k - 1, 3 * leg + 2] - feet[k - 2, 3 * leg + 2]) / (t[k - 1] - t[k - 2])
        out.append({"leg": leg, "kind": str(event["kind"]), "vz": float(vz), "force": float(peak[1])})
    return out


def _compare_landings(logs: Mapping[str, dict]) -> Figure:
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
    labels = list(logs)
    peak, rms = [], []
    pitch = [_joint_index(leg, j) for leg in range(4) for j in PITCH]
    for log in logs.values():
        _, peaks = _run_peaks(log)
        peak.append(max((p[1] for p in peaks if p), default=np.nan))
        value = tracking_rms(log, pitch)
        rms.append(np.nan if value is None else value)
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax_f, ax_e = fig.subplots(1, 2)
    colours = [f"C{k}" for k in range(len(labels))]
    for ax, values, ylabel, fmt in ((ax_f, peak, "largest touchdown force [N]", "{:.0f}"),
                                    (ax_e, rms, "pitch tracking rms [rad]", "{:.3g}")):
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
        if missing or not _has_forces(log):
            raise ValueError(f"comparison_figures: log {label!r} lacks "
                             f"{', '.join(missing) or 'fz_true_peak / f_true'}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [_save(_compare_tracking(loaded), out_dir / "joint_tracking_comparison_fig10.png", dpi),
             _save(_compare_touchdowns(loaded), out_dir / "touchdown_forces_comparison_fig11.png", dpi),
             _save(_compare_bars(loaded), out_dir / "comparison_bars.png", dpi)]
    if all(all(ch in log for ch in LANDING_CHANNELS) for log in loaded.values()):
        paths.append(landing_comparison_figure(loaded, out_dir, dpi))
    return paths


LANDING_CHANNELS = ("swing_leg", "feet_pos", "feet_des")
"""Channels `swing_profiles` and `landing_speeds` read (with the forces and touchdowns)."""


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
    return _save(_compare_landings(loaded), out_dir / "swing_landing_comparison.png", dpi)
