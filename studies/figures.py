"""PNG figures of one run, drawn from its saved log (`vsloco.sim.runlog` schema).

Figures (each only if the channels it needs are in the log):
- base.png: base position and its drift from the start over time;
- joint_tracking.png: pitch-joint tracking errors q_des - q per leg (like the paper's Figure 10);
- contact_forces.png: desired / estimated / ground-truth vertical contact force per leg, swing
  periods shaded from `contact` (like Figure 6 A-D);
- tau_ff.png: feedforward torques per leg (like Figure 6 E-H);
- stiffness.png: pitch-joint stiffness gains per leg (like Figure 7 E-H);
- tank_energy.png: tank energy per leg (like Figure 9).
A walk log (channel `swing_leg`) also gets the walk figures (studies/walk_figures.py: Figures 6,
10, 11 with touchdowns, feet and CoM), a variable-stiffness walk Figures 7, 8, 9
(studies/stiffness_figures.py), and walk.gif (studies/animation.py).
Matplotlib's object API with the Agg canvas: no pyplot state, works headless.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsloco.sim.runlog import JOINTS, LEGS, load_log

PITCH = (1, 2, 3)  # hip, knee, ankle pitch within a leg's five actuated joints
Z = 2


def _joint_index(leg: int, joint: int) -> int:
    return leg * len(JOINTS) + joint


def _swing_intervals(t: np.ndarray, contact_leg: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times where a leg is in swing (contact < 0.5)."""
    swing = np.nan_to_num(contact_leg, nan=1.0) < 0.5
    if not swing.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], swing.astype(np.int8), [0]))))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return [(float(t[a]), float(t[b - 1]) + dt) for a, b in zip(edges[::2], edges[1::2])]


def _shade_swing(ax, log: dict[str, Any], leg: int) -> None:
    if "contact" not in log:
        return
    for k, (a, b) in enumerate(_swing_intervals(log["t"], log["contact"][:, leg])):
        ax.axvspan(a, b, color="0.85", zorder=0, label="swing" if k == 0 else None)


def _per_leg(title: str, ylabel: str, draw: Callable[[Any, int], None], shade: bool,
             log: dict[str, Any]) -> Figure:
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for leg, ax in enumerate(axes):
        if shade:
            _shade_swing(ax, log, leg)
        draw(ax, leg)
        ax.set_title(LEGS[leg])
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("t [s]")
    axes[0].legend(loc="best", fontsize="small")
    fig.suptitle(title)
    return fig


def _base(log: dict[str, Any]) -> Figure:
    t, pos = log["t"], log["base_pos"]
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for i, name in enumerate("xyz"):
        axes[i].plot(t, pos[:, i])
        axes[i].set_ylabel(f"base {name} [m]")
    drift = np.linalg.norm(pos - pos[0], axis=1)  # as summary.json's base_max_drift_m
    axes[3].plot(t, drift, color="C3")
    axes[3].set_ylabel("drift |p - p(0)| [m]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Base position")
    return fig


def _tracking(log: dict[str, Any]) -> Figure:
    t, err = log["t"], log["q_des"] - log["q"]

    def draw(ax, leg):
        for j in PITCH:
            ax.plot(t, err[:, _joint_index(leg, j)], label=JOINTS[j])
    return _per_leg("Pitch-joint tracking error q_des - q", "error [rad]", draw, True, log)


_FORCE_STYLES = (("f_des", "desired", "-"), ("f_est", "estimated", "--"),
                 ("f_true", "ground truth", ":"))


def _forces(log: dict[str, Any]) -> Figure:
    t = log["t"]

    def draw(ax, leg):
        for name, label, style in _FORCE_STYLES:
            if name in log:
                ax.plot(t, log[name][:, leg * 3 + Z], style, label=label)
    return _per_leg("Vertical contact forces (swing shaded)", "f_z [N]", draw, True, log)


def _joint_draw(log: dict[str, Any], channel: str, joints: tuple[int, ...]) -> Callable:
    t, data = log["t"], log[channel]

    def draw(ax, leg):
        for j in joints:
            ax.plot(t, data[:, _joint_index(leg, j)], label=JOINTS[j])
    return draw


def _tau_ff(log: dict[str, Any]) -> Figure:
    draw = _joint_draw(log, "tau_ff", tuple(range(len(JOINTS))))
    return _per_leg("Feedforward torques", "tau_ff [Nm]", draw, True, log)


def _stiffness(log: dict[str, Any]) -> Figure:
    draw = _joint_draw(log, "kp", PITCH)
    return _per_leg("Pitch-joint stiffness", "k_p [Nm/rad]", draw, True, log)


def _tank(log: dict[str, Any]) -> Figure:
    t, e = log["t"], log["e_tank"]

    def draw(ax, leg):
        ax.plot(t, e[:, leg], label="E_tank")
    return _per_leg("Tank energy", "E [J]", draw, True, log)


# name -> (channel groups: every group needs one of its channels, figure builder)
FIGURES: dict[str, tuple[tuple[tuple[str, ...], ...], Callable[[dict[str, Any]], Figure]]] = {
    "base": ((("base_pos",),), _base),
    "joint_tracking": ((("q",), ("q_des",)), _tracking),
    "contact_forces": ((tuple(name for name, _, _ in _FORCE_STYLES),), _forces),
    "tau_ff": ((("tau_ff",),), _tau_ff),
    "stiffness": ((("kp",),), _stiffness),
    "tank_energy": ((("e_tank",),), _tank),
}


GIF_NAME = "walk.gif"


def make_figures(log_path: Path | str, out_dir: Path | str, dpi: int = 100,
                 animation: bool = True) -> list[Path]:
    """Draw every figure whose channels the log has; return the PNG (and GIF) paths written.
    A log with no rows gives no figures. A walk log (it has `swing_leg`) also gets the walk
    figures of `walk_figures.make_walk_figures` and, if `animation`, the side-view GIF
    (`animation.make_gif`, GIF_NAME)."""
    log = load_log(log_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if "t" not in log or len(log["t"]) == 0:
        return []
    written = []
    for name, (needs, build) in FIGURES.items():
        if not all(any(ch in log for ch in group) for group in needs):
            continue
        fig = build(log)
        path = out_dir / f"{name}.png"
        FigureCanvasAgg(fig)  # no pyplot: the figure is freed with `fig`
        fig.savefig(path, dpi=dpi)
        written.append(path)
    from vsloco.studies import walk_figures  # imports this module: import it late
    if all(ch in log for ch in walk_figures.WALK_CHANNELS):
        written += walk_figures.make_walk_figures(log, out_dir, dpi=dpi)
        from vsloco.studies.stiffness_figures import make_stiffness_figures
        written += make_stiffness_figures(log, out_dir, dpi=dpi)  # a variable-stiffness walk only
        if animation and all(ch in log for ch in ("base_quat", "q")):
            from vsloco.studies.animation import make_gif
            written.append(make_gif(log, out_dir / GIF_NAME))
    return written
