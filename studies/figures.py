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
from matplotlib.figure import Figure

from vsloco.sim.runlog import load_log
from vsloco.studies import stiffness_figures, walk_figures
from vsloco.studies.log_analysis import WALK_CHANNELS, Z, joint_index, layout
from vsloco.studies.plotting import per_leg, save


def _base(log: dict[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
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
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, err = log["t"], log["q_des"] - log["q"]

    def draw(ax, leg):
        for j in PITCH:
            ax.plot(t, err[:, joint_index(leg, j, len(JOINTS))], label=JOINTS[j])
    return per_leg("Pitch-joint tracking error q_des - q", "error [rad]", draw, True, log)


_FORCE_STYLES = (("f_des", "desired", "-"), ("f_est", "estimated", "--"),
                 ("f_true", "ground truth", ":"))


def _forces(log: dict[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t = log["t"]

    def draw(ax, leg):
        for name, label, style in _FORCE_STYLES:
            if name in log:
                ax.plot(t, log[name][:, leg * 3 + Z], style, label=label)
    return per_leg("Vertical contact forces (swing shaded)", "f_z [N]", draw, True, log)


def _joint_draw(log: dict[str, Any], channel: str, joints: tuple[int, ...]) -> Callable:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, data = log["t"], log[channel]

    def draw(ax, leg):
        for j in joints:
            ax.plot(t, data[:, joint_index(leg, j, len(JOINTS))], label=JOINTS[j])
    return draw


def _tau_ff(log: dict[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    draw = _joint_draw(log, "tau_ff", tuple(range(len(JOINTS))))
    return per_leg("Feedforward torques", "tau_ff [Nm]", draw, True, log)


def _stiffness(log: dict[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    draw = _joint_draw(log, "kp", PITCH)
    return per_leg("Pitch-joint stiffness", "k_p [Nm/rad]", draw, True, log)


def _tank(log: dict[str, Any]) -> Figure:
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    t, e = log["t"], log["e_tank"]

    def draw(ax, leg):
        ax.plot(t, e[:, leg], label="E_tank")
    return per_leg("Tank energy", "E [J]", draw, True, log)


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


def _gif_child(conn, log_path: Path, gif_path: Path) -> None:
    try:  # Ctrl-C reaches the whole group: ignored here (start_child), the parent decides
        from vsloco.studies.animation import make_gif
        make_gif(log_path, gif_path)
    except BaseException as exc:  # sent to the parent, raised there
        try:
            conn.send(exc)
        except Exception:  # not picklable
            conn.send(RuntimeError(f"{gif_path.name}: {type(exc).__name__}: {' '.join(str(exc).split())}"))
    else:
        conn.send(None)
    conn.close()


class _GifProcess:
    """The GIF drawn in a child process while this one draws the PNGs. The child is started by
    `vsloco.sim.processes.start_child` (SIGKILL when this process ends, however it ends) and
    ignores Ctrl-C; `close` kills it if it is still drawing (this process was interrupted)."""

    def __init__(self, ctx, log_path: Path, gif_path: Path) -> None:
        import signal
        from vsloco.sim.processes import start_child
        self.path = gif_path
        self.conn, child = ctx.Pipe(duplex=False)
        self.proc = start_child(ctx, _gif_child, (child, log_path, gif_path), name="vsloco-gif",
                                death_signal=signal.SIGKILL, ignore_sigint=True)
        child.close()

    def result(self) -> Path:
        try:
            error = self.conn.recv()
        except EOFError:
            self.proc.join()
            error = RuntimeError(f"the process drawing {self.path.name} ended with status "
                                 f"{self.proc.exitcode} before it was done")
        if error is not None:
            raise error
        return self.path

    def close(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()


def _gif_process(log_path: Path, gif_path: Path) -> _GifProcess | None:
    """The GIF's process, started; None where a second process cannot help or cannot start
    (one CPU, no fork, a daemonic sweep worker)."""
    import multiprocessing as mp
    import os
    if (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1) < 2:
        return None
    if mp.current_process().daemon or "fork" not in mp.get_all_start_methods():
        return None
    return _GifProcess(mp.get_context("fork"), log_path, gif_path)


def make_figures(log_path: Path | str, out_dir: Path | str, dpi: int = 100,
                 animation: bool = True, parallel: bool = True) -> list[Path]:
    """Draw every figure whose channels the log has; return the PNG (and GIF) paths written.
    A log with no rows gives no figures. A walk log (it has `swing_leg`) also gets the walk
    figures of `walk_figures.make_walk_figures` and, if `animation`, the side-view GIF
    (`animation.make_gif`, GIF_NAME), drawn in a second process while the PNGs are drawn here
    when `parallel` and the machine has a second CPU for it."""
    log = load_log(log_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if "t" not in log or len(log["t"]) == 0:
        return []
    walk = all(ch in log for ch in WALK_CHANNELS)
    gif = walk and animation and all(ch in log for ch in ("base_quat", "q"))
    pending = _gif_process(Path(log_path), out_dir / GIF_NAME) if gif and parallel else None
    try:
        written = []
        for name, (needs, build) in FIGURES.items():
            if not all(any(ch in log for ch in group) for group in needs):
                continue
            written.append(save(build(log), out_dir / f"{name}.png", dpi))
        if walk:
            written += walk_figures.make_walk_figures(log, out_dir, dpi=dpi)
            written += stiffness_figures.make_stiffness_figures(log, out_dir, dpi=dpi)  # variable mode only
        if pending is not None:
            written.append(pending.result())
        elif gif:
            from vsloco.studies.animation import make_gif  # pinocchio: only when drawn
            written.append(make_gif(log, out_dir / GIF_NAME))
    finally:
        if pending is not None:
            pending.close()
    return written
