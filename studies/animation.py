"""A GIF of a run: the robot seen from the side (x-z plane), so a person can watch it climb.

The skeleton comes from the logged state through the controller's pinocchio model: q = [base_pos,
base_quat (x y z w), q joints], forward kinematics, then per leg a polyline through the joint
origins (hip yaw, hip pitch, knee, ankle pitch, ankle yaw) to the wheel centre, and the wheel's
contact sphere (radius 0.078 m) as a circle, filled while the estimator reports contact. The
planner's foot references are small crosses. Terrain boxes (meta["config"]["terrain"]) are drawn
as rectangles. The screen shows +x to the right and +z up, i.e. the robot's right side: right
legs in front, left legs behind in another colour.

Frames are one every 1/fps s of simulated time (real-time playback); a long run is thinned to at
most `max_frames` frames and then plays faster, as the time stamp says.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle
from matplotlib.ticker import MultipleLocator
from PIL import Image

from vsloco.controller.model import RobotModel
from vsloco.sim.runlog import log_spec
from vsloco.sim.terrain import Terrain, TerrainError, get_terrain
from vsloco.studies.log_analysis import as_log

WIDTH_PX, HEIGHT_PX, DPI = 640, 360, 80
VIEW_WIDTH_M = 2.8
"""m. Width of the view of the following camera (the height follows from the 16:9 frame)."""
PELVIS_BOX = ((-0.33, 0.33), (-0.09, 0.06))
"""m. Side outline of the pelvis in its own frame (x range, z range): around the hip-yaw origins."""
LEFT_COLOUR, RIGHT_COLOUR = "C0", "C3"


class _QuantizingPillowWriter(PillowWriter):
    """PillowWriter that keeps each frame as a palette image (a quarter of the memory of RGB),
    on the palette of the first frame so colours do not flicker between frames."""

    def setup(self, fig, outfile, dpi=None):
        super().setup(fig, outfile, dpi=dpi)
        self._palette: Image.Image | None = None

    def grab_frame(self, **savefig_kwargs):
        canvas = self.fig.canvas
        canvas.draw()
        rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(),
                               "raw", "RGBA", 0, 1).convert("RGB")
        if self._palette is None:
            self._palette = rgb.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
            self._frames.append(self._palette)
        else:
            self._frames.append(rgb.quantize(palette=self._palette, dither=Image.Dither.NONE))


def base_box(model: RobotModel) -> tuple[tuple[float, float], tuple[float, float]]:
    """Side outline of the base in its own frame (x range, z range): PELVIS_BOX on the default
    robot, else around the legs' first joints."""
    from vsloco.controller.robots import DEFAULT_ROBOT
    if model.spec.name == DEFAULT_ROBOT:
        return PELVIS_BOX
    model.update(model.neutral(), np.zeros(model.model.nv))
    hips = model._joint_positions([model.model.getJointId(model.spec.joint(model.spec.leg_joints[0], leg))
                                   for leg in range(model.spec.n_legs)])
    half = 0.15 * float(np.ptp(hips[:, 0]))
    return (float(hips[:, 0].min()) - half / 2, float(hips[:, 0].max()) + half / 2), (-half / 2, half / 2)


def leg_sides(model: RobotModel) -> list[str]:
    """"L" or "R" per leg: the side of its foot in the zero posture (y > 0: left)."""
    model.update(model.neutral(), np.zeros(model.model.nv))
    return ["L" if y > 0 else "R" for y in model.foot_origins()[:, 1]]


def skeleton(model: RobotModel, base_pos, base_quat, q_joints):
    """World points of one configuration: (pelvis outline 4x3, legs 4x6x3 from the hip-yaw
    origin to the wheel centre)."""
    spec = model.spec
    q = model._q_in(np.concatenate([base_pos, base_quat, q_joints]))
    m, d = model.model, model.data
    model.forget()
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    legs = np.empty((spec.n_legs, len(spec.leg_joints) + 1, 3))
    for leg in range(spec.n_legs):
        for k, name in enumerate(spec.leg_joints):
            legs[leg, k] = d.oMi[m.getJointId(spec.joint(name, leg))].translation
        legs[leg, -1] = d.oMf[model.foot_frames[leg]].translation
    (x0, x1), (z0, z1) = base_box(model)
    corners = np.array([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]])
    R = pin.Quaternion(np.asarray(base_quat, dtype=float)).normalized().toRotationMatrix()
    pelvis = corners @ R.T + np.asarray(base_pos, dtype=float)
    return pelvis, legs


def _terrain_of(log: dict[str, Any], terrain: Terrain | str | None) -> tuple[Terrain | None, str]:
    if isinstance(terrain, Terrain):
        return terrain, ""
    spec = terrain or ((log.get("meta") or {}).get("config") or {}).get("terrain") or "flat"
    try:
        return get_terrain(str(spec)), ""
    except TerrainError as exc:  # e.g. a terrain file that moved since the run: still animate
        return None, f"terrain not drawn: {exc}"


def frame_rows(t: np.ndarray, fps: float, every: int | None, max_frames: int) -> np.ndarray:
    """Row indices of the frames: every `every` rows (default: 1/fps s of simulated time),
    thinned further to at most `max_frames`; the last row is always shown."""
    n = len(t)
    if every is None:
        dt = float(np.median(np.diff(t))) if n > 1 else 1.0
        every = max(1, int(round(1.0 / (fps * dt))))
    every = max(int(every), math.ceil(n / max_frames))
    rows = np.arange(0, n, every)
    return rows if rows[-1] == n - 1 else np.append(rows, n - 1)


def make_gif(log: Any, out_path: Path | str, fps: float = 10.0, every: int | None = None,
             max_frames: int = 300, camera: str = "follow",
             terrain: Terrain | str | None = None) -> Path:
    """Write the side-view animation of `log` (path, load_log dict or RunLog) to `out_path`.

    camera "follow" keeps the base in the middle of a VIEW_WIDTH_M wide view; "whole" shows the
    whole path of the base. Returns `out_path`."""
    if fps <= 0:
        raise ValueError(f"fps: must be positive, got {fps}")
    if camera not in ("follow", "whole"):
        raise ValueError(f"camera: must be 'follow' or 'whole', got {camera!r}")
    log = as_log(log)
    for name in ("t", "base_pos", "base_quat", "q"):
        if name not in log:
            raise ValueError(f"make_gif: the log has no '{name}' channel")
    t = log["t"]
    if len(t) == 0:
        raise ValueError("make_gif: the log has no rows")
    filled = np.isfinite(log["base_pos"]).all(axis=1) & np.isfinite(log["q"]).all(axis=1)
    rows = frame_rows(t, fps, every, max_frames)
    rows = rows[filled[rows]]  # rows the runner did not fill (an interrupted run) are skipped
    if len(rows) == 0:
        raise ValueError("make_gif: the log has no rows with a base pose and joint positions")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    model = RobotModel(spec=log_spec(log))
    legs_names = model.spec.legs
    radius = model.spec.contact_radius
    world_terrain, note = _terrain_of(log, terrain)

    fig = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_facecolor("#eef3f8")
    ax.tick_params(direction="in", pad=-14, labelsize=7)
    ax.grid(True, alpha=0.3)
    # Fixed half-metre ticks: the following camera moves every frame, and laying out the labels
    # of the default locator's finer ticks was the largest part of a frame's time.
    ax.xaxis.set_major_locator(MultipleLocator(0.5))
    ax.yaxis.set_major_locator(MultipleLocator(0.5))
    if world_terrain is not None:
        for box in world_terrain.boxes:
            (x, _, z), (sx, _, sz) = box.position, box.size
            ax.add_patch(Rectangle((x - sx / 2, z - sz / 2), sx, sz, facecolor="#b59b7c",
                                   edgecolor="#6b5a45", lw=0.8, zorder=1))
    else:
        ax.axhline(0.0, color="#6b5a45", lw=1.0)

    # Artists: left legs first (behind), right legs in front.
    sides = leg_sides(model)
    order = [leg for leg in range(4) if sides[leg] == "L"] + [leg for leg in range(4) if sides[leg] == "R"]
    z_base = {"L": 3, "R": 6}
    pelvis_patch = Polygon(np.zeros((4, 2)), closed=True, facecolor="0.55", edgecolor="0.2",
                           lw=1.2, zorder=5)
    ax.add_patch(pelvis_patch)
    lines, wheels, refs = {}, {}, {}
    for leg in order:
        side = sides[leg]
        colour = LEFT_COLOUR if side == "L" else RIGHT_COLOUR
        alpha = 0.6 if side == "L" else 1.0
        (lines[leg],) = ax.plot([], [], "-o", color=colour, lw=3, ms=3.5, alpha=alpha,
                                zorder=z_base[side], solid_capstyle="round")
        wheels[leg] = Circle((0, 0), max(radius, 0.01), edgecolor=colour, facecolor="none", lw=1.5,
                             alpha=alpha, zorder=z_base[side] + 1)
        ax.add_patch(wheels[leg])
        (refs[leg],) = ax.plot([], [], "x", color=colour, ms=6, mew=1.5, alpha=alpha, zorder=8)
    stamp = ax.text(0.015, 0.96, "", transform=ax.transAxes, va="top", fontsize=10, zorder=9,
                    family="monospace", bbox=dict(facecolor="white", alpha=0.8, lw=0))
    ax.text(0.985, 0.96, "left legs", color=LEFT_COLOUR, transform=ax.transAxes, ha="right",
            va="top", fontsize=8, zorder=9)
    ax.text(0.985, 0.90, "right legs", color=RIGHT_COLOUR, transform=ax.transAxes, ha="right",
            va="top", fontsize=8, zorder=9)
    ax.text(0.985, 0.84, "filled wheel: contact", transform=ax.transAxes, ha="right", va="top",
            fontsize=8, zorder=9)
    if note:
        ax.text(0.015, 0.04, note[:90], transform=ax.transAxes, fontsize=7, color="C3", zorder=9)

    base = log["base_pos"]
    view_h = VIEW_WIDTH_M * HEIGHT_PX / WIDTH_PX
    if camera == "whole":
        finite = base[np.isfinite(base).all(axis=1)]
        x_lo, x_hi = float(finite[:, 0].min()) - 1.0, float(finite[:, 0].max()) + 1.0
        width = max(x_hi - x_lo, VIEW_WIDTH_M)
        mid = (x_lo + x_hi) / 2
        ax.set_xlim(mid - width / 2, mid + width / 2)
        ax.set_ylim(-0.25, -0.25 + width * HEIGHT_PX / WIDTH_PX)
    contact = log.get("contact")
    feet_des = log.get("feet_des")
    swing_leg = log.get("swing_leg")
    speed = (t[rows[1]] - t[rows[0]]) * fps if len(rows) > 1 else 1.0

    writer = _QuantizingPillowWriter(fps=fps)
    with writer.saving(fig, str(out_path), dpi=DPI):
        for k in rows:
            pelvis, legs = skeleton(model, base[k], log["base_quat"][k], log["q"][k])
            pelvis_patch.set_xy(pelvis[:, [0, 2]])
            for leg in order:
                lines[leg].set_data(legs[leg, :, 0], legs[leg, :, 2])
                wheels[leg].center = (legs[leg, -1, 0], legs[leg, -1, 2])
                touching = contact is not None and contact[k, leg] > 0.5
                wheels[leg].set_facecolor(wheels[leg].get_edgecolor() if touching else "none")
                if feet_des is not None:
                    refs[leg].set_data([feet_des[k, 3 * leg]], [feet_des[k, 3 * leg + 2]])
            text = f"t = {t[k]:6.2f} s"
            if speed > 1.05:
                text += f"  (x{speed:.1f})"
            if swing_leg is not None and np.isfinite(swing_leg[k]) and swing_leg[k] >= 0:
                text += f"  swing {legs_names[int(swing_leg[k])]}"
            stamp.set_text(text)
            if camera == "follow":
                cx = float(base[k, 0])
                ax.set_xlim(cx - VIEW_WIDTH_M / 2, cx + VIEW_WIDTH_M / 2)
                z0 = float(base[k, 2]) - 1.05
                ax.set_ylim(z0, z0 + view_h)
            writer.grab_frame()
    return out_path
