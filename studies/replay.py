"""A run as a Rerun recording: the robot in 3D and its traces on one timeline.

`write_replay(run_dir)` reads the run's `log.npz` and writes `replay.rrd` beside it; the Rerun
viewer (`rerun replay.rrd`, or `vsloco replay RUN_DIR --spawn`) opens it with no server. The
rerun SDK is an optional extra (`pip install "vsloco[replay]"`), imported only when a replay is
written.

Timeline `sim_time`: the log's t (simulated seconds); every channel below is sent at every log
row, so each entity holds exactly as many frames as the log has rows.

3D (entity paths under `world/`, world frame, z up, metres):
- `world/robot/<link>`: one entity per URDF link, its pose in the world (Transform3D, translation
  and quaternion x y z w) from the logged base state and joint angles `q`: pinocchio's frame
  placements of the controller's model (`link_poses`; the replay has no kinematics of its own). The shapes are the description's own boxes,
  cylinders and spheres (the wheel spheres); a link the description gives no shape is drawn
  as a capsule from its origin to its child joint, and the pelvis as a box over the hip mounts.
  The legs take their colour per leg; the swing leg (`swing_leg`) is drawn highlighted.
- `world/terrain`: the terrain's boxes (`vsloco.sim.terrain.get_terrain` of the run's terrain).
- `world/forces/true`, `world/forces/estimated`: per wheel, `f_true` and `f_est` as arrows from
  the contact point (`feet_pos`, else the forward kinematics' wheel bottom), FORCE_SCALE m per N.
- `world/com/measured`, `world/com/reference`: `com_pos` and the MPC reference `com_des`.
- `world/zmp`: the log has no ZMP channel, so it is computed as the linear inverted pendulum
  does from the CoM reference: p = c - h / g * c_ddot (horizontal), c = `com_des`, c_ddot by
  finite differences of `com_des` over t, h the reference's height above the mean stance foot,
  drawn at that height.
- `world/support_polygon`: the convex hull (xy) of the feet not in swing, closed, at their
  heights.
- `world/footholds/planned`: the planner's foot references `feet_des` (a stance leg's foothold;
  the swing leg's moving reference); `world/footholds/taken`: the footholds taken at the
  touchdowns so far (the log's meta "touchdowns").

Time series (under `plots/`): per leg z-stiffness desired and actual (`kc_z_des`, `kc_z`),
pitch-joint stiffness (`kp_pitch`), tank energy (`e_tank`), torque-limit slack
(`tau_limit_slack`), joint tracking errors `q_des - q`, vertical (normal on flat treads) forces
true and estimated, the planner's phase and swing leg; touchdowns as markers
(`plots/touchdowns/<kind>`, value = the leg's true vertical force at that tick) and as text
(`events`). A channel the log lacks (a fixed-stiffness mode has no tank) is left out.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vsloco.sim.runlog import log_spec

REPLAY_NAME = "replay.rrd"
TIMELINE = "sim_time"
FORCE_SCALE = 1e-3
"""m per N. Arrow length of a contact force (1000 N draws 1 m)."""
GRAVITY = 9.81
"""m/s^2. Gravity of the ZMP's inverted pendulum."""
INSTALL_HINT = 'the replay needs the Rerun SDK: pip install "vsloco[replay]"'
CAPSULE_RADIUS = 0.035
"""m. Radius of a link drawn as a capsule (the description gives it no shape)."""
MESH_SUFFIXES = (".stl", ".obj", ".glb", ".gltf")
"""Mesh files the Rerun SDK draws (Asset3D); a link with only other meshes (COLLADA .dae, as
HyQ's and ANYmal's) is drawn as a capsule."""
PLOT_WINDOW = 4.0
"""s. Each plot shows this long either side of the time cursor."""

LEG_COLORS = ((70, 130, 220), (220, 90, 70), (70, 170, 110), (170, 100, 200))
SWING_COLOR = (255, 200, 0)
PELVIS_COLOR = (150, 150, 160)
TERRAIN_COLOR = (230, 215, 185)
TRUE_FORCE_COLOR = (230, 40, 40)
EST_FORCE_COLOR = (40, 120, 255)
EVENT_MARKERS = {"early": "Up", "late": "Down", "step-up": "Diamond", "nominal": "Circle",
                 "blind": "Cross", "abort": "Asterisk"}


class ReplayError(Exception):
    """A replay that cannot be written: the SDK is missing, or the run folder has no usable log
    (one-line message)."""


def rerun_module():
    """The rerun SDK, or ReplayError with the line that says how to install it."""
    try:
        import rerun
    except ImportError:
        raise ReplayError(INSTALL_HINT) from None
    return rerun


# --------------------------------------------------------------------------- kinematics


def _rpy_quat(rpy) -> np.ndarray:
    """URDF rpy (fixed axes x, then y, then z) as a quaternion x, y, z, w (pinocchio's)."""
    import pinocchio as pin
    return np.asarray(pin.Quaternion(pin.rpy.rpyToMatrix(np.asarray(rpy, float))).coeffs(), float)


def _z_to(d: np.ndarray) -> np.ndarray:
    """The quaternion turning +z onto the direction of d."""
    z = np.array([0.0, 0.0, 1.0])
    d = d / np.linalg.norm(d)
    c = float(z @ d)
    if c < -1 + 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = np.array([*np.cross(z, d), 1.0 + c])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Shape:
    """A shape a link is drawn with, in the link's frame."""

    kind: str
    """box, cylinder, sphere or capsule."""
    size: tuple[float, ...]
    """m. box: edge lengths x y z; cylinder: radius, length (along z); sphere: radius; capsule:
    radius, length (along z from its origin)."""
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """m. Shape origin in the link frame (a box's, cylinder's, sphere's centre; a capsule's start)."""
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """-. Shape orientation in the link frame (x, y, z, w)."""
    file: str = ""
    """A mesh's file (kind "mesh"; size is then its scale per axis)."""


@dataclass(frozen=True)
class Link:
    """One URDF link as the replay draws it (its pose comes from pinocchio's frame of the same name)."""

    name: str
    """The link's (and its pinocchio frame's) name."""
    parent: str | None
    """Parent link; None for the root (the floating base)."""
    joint: str | None
    """The joint from the parent (None for the root)."""
    leg: int = -1
    """Leg of the link (0..3 = LF RF LB RB), -1 for the base."""
    shapes: tuple[Shape, ...] = field(default_factory=tuple)
    """What the link is drawn with (see `urdf_links`)."""


def _floats(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split()) if text else default


def _geometry(elem: ET.Element) -> Shape | None:
    geom = elem.find("geometry")
    if geom is None:
        return None
    origin = elem.find("origin")
    pos = _floats(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0))
    rpy = _floats(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0))
    quat = tuple(_rpy_quat(rpy))
    for child in geom:
        if child.tag == "box":
            return Shape("box", _floats(child.get("size"), (0.1, 0.1, 0.1)), pos, quat)
        if child.tag == "cylinder":
            return Shape("cylinder", (float(child.get("radius")), float(child.get("length"))), pos, quat)
        if child.tag == "sphere":
            return Shape("sphere", (float(child.get("radius")),), pos, quat)
        if child.tag == "mesh":
            path = _mesh_file(child.get("filename") or "")
            if path is not None:
                return Shape("mesh", _floats(child.get("scale"), (1.0, 1.0, 1.0)), pos, quat, path)
    return None  # meshes the SDK cannot draw


def _mesh_file(uri: str) -> str | None:
    """The file of a mesh URI of example-robot-data's descriptions (package://example-robot-data/
    robots/...) if the Rerun SDK draws it (MESH_SUFFIXES) and it is there; else None."""
    prefix = "package://example-robot-data/robots/"
    if not uri.startswith(prefix) or Path(uri).suffix.lower() not in MESH_SUFFIXES:
        return None
    from vsloco.controller.robots import RobotFileError, example_robot_data_dir
    try:
        path = example_robot_data_dir() / uri[len(prefix):]
    except RobotFileError:
        return None
    return str(path) if path.is_file() else None


def urdf_links(urdf: str, spec=None) -> list[Link]:
    """The links of a URDF, parents before children, with the shapes they are drawn with: the
    description's visual shapes, else its collision shapes; a link with neither is a capsule
    to its (first) child joint, and the root a box over its child joints (the hip mounts)."""
    root = ET.fromstring(urdf)
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    children: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    elems = {lk.get("name"): lk for lk in root.findall("link")}
    base = next(name for name in elems if name not in joints)
    from vsloco.controller.robots import robot_spec
    spec = robot_spec() if spec is None else spec
    leg_of = {spec.joint(n, i): i for i in range(spec.n_legs) for n in spec.leg_joints}
    out: list[Link] = []
    order = [(base, -1)]
    while order:
        name, leg = order.pop(0)
        elem = elems[name]
        shapes = [s for s in (_geometry(v) for v in elem.findall("visual")) if s is not None]
        if not shapes:
            shapes = [s for s in (_geometry(c) for c in elem.findall("collision")) if s is not None]
        kids = children.get(name, [])
        origins = [np.array(_floats(k.find("origin").get("xyz") if k.find("origin") is not None else None,
                                    (0.0, 0.0, 0.0))) for k in kids]
        if not shapes and kids:
            if name == base:
                pts = np.array(origins)
                lo, hi = pts.min(axis=0), pts.max(axis=0)
                size = np.maximum(hi - lo, 0.0) + np.array([0.12, 0.12, 0.16])
                shapes = [Shape("box", tuple(size), tuple((lo + hi) / 2))]
            elif np.linalg.norm(origins[0]) > 1e-9:
                d = origins[0]
                shapes = [Shape("capsule", (CAPSULE_RADIUS, float(np.linalg.norm(d))), (0.0, 0.0, 0.0),
                                tuple(_z_to(d)))]
        joint = joints.get(name)
        if joint is None:
            out.append(Link(name, None, None, shapes=tuple(shapes)))
        else:
            leg = leg_of.get(joint.get("name"), leg)
            out.append(Link(name, joint.find("parent").get("link"), joint.get("name"), leg, tuple(shapes)))
        order.extend((k.find("child").get("link"), leg) for k in kids)
    return out


def link_poses(links: list[Link], base_pos: np.ndarray, base_quat: np.ndarray,
               q: np.ndarray, spec=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose of every link at every row: {link: (positions (N, 3), quaternions (N, 4) x y z
    w)}, from pinocchio's frame placements of the controller's model (`RobotModel`, nominal
    description). `base_pos`, `base_quat` (x y z w) the root's pose per row, `q` (N, 20) the
    joint angles in the project's order (the log's `q`)."""
    import pinocchio as pin
    from vsloco.controller.model import RobotModel
    robot = RobotModel(spec=spec, visuals=True)
    m, d = robot.model, robot.data
    frames = [(link.name, m.getFrameId(link.name)) for link in links]
    base_quat = base_quat / np.linalg.norm(base_quat, axis=1, keepdims=True)
    n = len(q)
    poses = {name: (np.empty((n, 3)), np.empty((n, 4))) for name, _ in frames}
    for row in range(n):
        pin.framesForwardKinematics(m, d, robot._q_in(np.concatenate([base_pos[row], base_quat[row], q[row]])))
        for name, fid in frames:
            pose = d.oMf[fid]
            poses[name][0][row] = pose.translation
            poses[name][1][row] = pin.Quaternion(pose.rotation).coeffs()
    return poses


# --------------------------------------------------------------------------- derived signals


def _hull_xy(points: np.ndarray) -> np.ndarray:
    """Indices of the convex hull of 2D points, counter-clockwise (monotone chain)."""
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))
    if len(order) <= 2:
        return np.array(order, dtype=int)

    def cross(o, a, b):
        return ((points[a, 0] - points[o, 0]) * (points[b, 1] - points[o, 1])
                - (points[a, 1] - points[o, 1]) * (points[b, 0] - points[o, 0]))

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1], dtype=int)


def stance_mask(log: Mapping[str, np.ndarray]) -> np.ndarray:
    """(N, 4) True where a foot is not in swing: from `swing_leg` if logged, else `contact`."""
    n = len(log["t"])
    if "swing_leg" in log:
        swing = np.nan_to_num(np.asarray(log["swing_leg"], float), nan=-1.0).astype(int)
        return np.arange(4)[None, :] != swing[:, None]
    if "contact" in log:
        return np.nan_to_num(np.asarray(log["contact"], float)) > 0.5
    return np.ones((n, 4), dtype=bool)


def support_polygons(feet: np.ndarray, stance: np.ndarray) -> list[np.ndarray]:
    """Per row, the closed outline (k + 1, 3) of the convex hull of the stance feet (xy hull, at
    the feet's heights). `feet` (N, 4, 3)."""
    out = []
    for f, s in zip(feet, stance):
        pts = f[s]
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            out.append(np.zeros((0, 3)))
            continue
        idx = _hull_xy(pts[:, :2])
        out.append(pts[np.append(idx, idx[0])])
    return out


def zmp_from_reference(t: np.ndarray, com_des: np.ndarray, feet: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """(N, 3) ZMP of the linear inverted pendulum on the CoM reference (module doc)."""
    acc = np.gradient(np.gradient(com_des, t, axis=0), t, axis=0)
    z_feet = np.where(stance, feet[:, :, 2], np.nan)
    with np.errstate(invalid="ignore"):
        ground = np.nanmean(np.where(stance.any(axis=1, keepdims=True), z_feet, feet[:, :, 2]), axis=1)
    h = com_des[:, 2] - ground
    p = np.empty_like(com_des)
    p[:, :2] = com_des[:, :2] - (h / GRAVITY)[:, None] * acc[:, :2]
    p[:, 2] = ground
    return p


# --------------------------------------------------------------------------- writer


def _colors_of(rgb, n: int) -> np.ndarray:
    return np.tile(np.array([*rgb, 255], dtype=np.uint8), (n, 1))


def _log_shape(rec, rr, path: str, shape: Shape, color=None) -> type:
    """Log a link's shape as static data at `path`; returns its archetype (for colour columns)."""
    kw = {} if color is None else {"colors": [color]}
    if shape.kind == "box":
        arch = rr.Boxes3D
        item = rr.Boxes3D(half_sizes=[np.array(shape.size) / 2], centers=[shape.pos], quaternions=[shape.quat],
                          fill_mode="solid", **kw)
    elif shape.kind == "cylinder":
        arch = rr.Cylinders3D
        item = rr.Cylinders3D(lengths=[shape.size[1]], radii=[shape.size[0]], centers=[shape.pos],
                              quaternions=[shape.quat], fill_mode="solid", **kw)
    elif shape.kind == "sphere":
        arch = rr.Ellipsoids3D
        item = rr.Ellipsoids3D(half_sizes=[[shape.size[0]] * 3], centers=[shape.pos], fill_mode="solid", **kw)
    elif shape.kind == "mesh":  # its own entity: the mesh's pose and scale in the link frame, then the file
        arch = rr.Asset3D
        rec.log(path, rr.Transform3D(translation=shape.pos, quaternion=shape.quat, scale=shape.size), static=True)
        item = rr.Asset3D(path=shape.file, **({} if color is None else {"albedo_factor": color}))
    else:
        arch = rr.Capsules3D
        item = rr.Capsules3D(lengths=[shape.size[1]], radii=[shape.size[0]], translations=[shape.pos],
                             quaternions=[shape.quat], fill_mode="solid", **kw)
    rec.log(path, item, static=True)
    return arch


def _blueprint(rr, series: Mapping[str, list[str]], eye: tuple[np.ndarray, np.ndarray] | None = None):
    """Robot and touchdown log on the left, the time series on the right, each plot showing
    PLOT_WINDOW s either side of the time cursor; the 3D camera looks at the whole walk."""
    import rerun.blueprint as rrb
    window = rr.TimeRange(start=rr.TimeRangeBoundary.cursor_relative(seconds=-PLOT_WINDOW),
                          end=rr.TimeRangeBoundary.cursor_relative(seconds=PLOT_WINDOW))
    axis = rrb.TimeAxis(view_range=window)

    def plot(origin: str, name: str, contents=None):
        kw = {} if contents is None else {"contents": contents}
        return rrb.TimeSeriesView(origin=origin, name=name, axis_x=axis,
                                  plot_legend=rrb.PlotLegend(visible=False), **kw)

    views = [plot(f"plots/{group}", title)
             for group, title in (("stiffness_z", "z-stiffness desired / actual [N/m]"),
                                  ("kp_pitch", "pitch-joint stiffness [Nm/rad]"),
                                  ("tank", "tank energy [J]"), ("slack", "torque-limit slack [-]"),
                                  ("tracking", "joint tracking error [rad]"))
             if group in series]
    views.append(plot("plots", "vertical force true / estimated [N], touchdowns",
                      ["plots/fz/**", "plots/touchdowns/**"]))
    views.append(plot("plots/planner", "planner phase, swing leg"))
    eye_kw = {}
    if eye is not None:
        eye_kw["eye_controls"] = rrb.EyeControls3D(position=eye[0], look_target=eye[1])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="robot", **eye_kw),
                         rrb.TextLogView(origin="events", name="touchdowns"), row_shares=[5, 1]),
            rrb.Vertical(*views), column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        collapse_panels=True)


def write_replay(run_dir: Path | str, out: Path | str | None = None) -> Path:
    """Write the replay of the run in `run_dir` (its log.npz) to `out` (default
    RUN_DIR/replay.rrd, written under a temporary name and renamed). Raises ReplayError."""
    from vsloco.sim.runlog import LOG_NAME, DamagedFileError, load_log
    rr = rerun_module()
    run_dir = Path(run_dir)
    log_path = run_dir / LOG_NAME
    if not log_path.is_file():
        raise ReplayError(f"{run_dir}: no {LOG_NAME} (not a run folder)")
    try:
        log = load_log(log_path)
    except DamagedFileError as exc:
        raise ReplayError(str(exc)) from None
    except Exception as exc:  # a damaged or foreign file
        raise ReplayError(f"{log_path}: cannot be read ({' '.join(str(exc).split()) or type(exc).__name__})") from None
    missing = [c for c in ("t", "base_pos", "base_quat", "q") if c not in log]
    if missing:
        raise ReplayError(f"{log_path}: no {', '.join(missing)} channel (not a closed-loop run log)")
    if len(log["t"]) < 2:  # the ZMP and the traces need two rows
        raise ReplayError(f"{log_path}: the log has {len(log['t'])} row(s) (the run stopped during set-up)")
    short = [c for c in ("base_pos", "base_quat", "q") if len(log[c]) != len(log["t"])]
    if short:
        raise ReplayError(f"{log_path}: channel {short[0]} has {len(log[short[0]])} rows, t has {len(log['t'])}")
    out = Path(out) if out is not None else run_dir / REPLAY_NAME
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # one per process
    strict = rr.strict_mode()
    rr.set_strict_mode(True)  # an SDK complaint is an error here, not a warning and a gap in the file
    try:
        tmp.write_bytes(b"")  # a read-only folder is said here: the SDK's own error is a RuntimeError
        _write(rr, log, tmp)
        tmp.replace(out)
    except OSError as exc:  # a read-only or full folder
        raise ReplayError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        rr.set_strict_mode(strict)
        tmp.unlink(missing_ok=True)
    return out


def robot_urdf(spec=None) -> str:
    """The nominal description of robot `spec` (default the default robot) with its visual
    geometry: a model-mismatch run changes masses only (RobotParams), never the kinematics the
    replay draws."""
    from vsloco.controller.robots import description_text, robot_spec
    return description_text(robot_spec() if spec is None else spec, None, visuals=True)


def _terrain_boxes(meta: Mapping[str, Any]):
    from vsloco.sim.terrain import get_terrain
    spec = (meta.get("config") or {}).get("terrain") or meta.get("terrain")
    if not spec:
        return ()
    try:
        return get_terrain(str(spec)).boxes
    except (ValueError, OSError):  # a terrain file moved since the run: the robot is still shown
        return ()


def _terrain_colors(boxes) -> np.ndarray:
    """A shade per box, darker the lower its top, so that treads stand out from the ground."""
    tops = np.array([b.top for b in boxes])
    span = max(float(tops.max() - tops.min()), 1e-9)
    shade = 0.75 + 0.25 * (tops - tops.min()) / span
    return (np.array(TERRAIN_COLOR)[None, :] * shade[:, None]).astype(np.uint8)


def _eye(base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target framing the base's path, from behind and to the right."""
    ok = base[np.all(np.isfinite(base), axis=1)]
    lo, hi = (ok.min(axis=0), ok.max(axis=0)) if len(ok) else (np.zeros(3), np.zeros(3))
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] - 0.5])
    span = float(hi[0] - lo[0])
    return target + np.array([-0.6 - 0.2 * span, -1.6 - 0.35 * span, 0.9 + 0.15 * span]), target


def _write(rr, log: Mapping[str, Any], path: Path) -> None:
    meta = log.get("meta") or {}
    t = np.asarray(log["t"], float)
    n = len(t)
    rid = str(uuid.uuid5(uuid.NAMESPACE_URL, json.dumps(meta, sort_keys=True, default=str)))
    rec = rr.RecordingStream("vsloco", recording_id=rid)
    channels = {name for name in log if name not in ("schema", "meta")}
    eye = _eye(np.asarray(log["base_pos"], float))
    rec.save(str(path), default_blueprint=_blueprint(rr, _present_groups(channels), eye))
    try:
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        boxes = _terrain_boxes(meta)
        if boxes:
            rec.log("world/terrain", rr.Boxes3D(centers=[b.position for b in boxes],
                                                half_sizes=[np.array(b.size) / 2 for b in boxes],
                                                colors=_terrain_colors(boxes), fill_mode="solid"),
                    static=True)

        spec = log_spec(log)
        links = urdf_links(robot_urdf(spec), spec)
        poses = link_poses(links, np.asarray(log["base_pos"], float), np.asarray(log["base_quat"], float),
                           np.asarray(log["q"], float), spec)
        stance = stance_mask(log)
        swing = ~stance
        change = np.flatnonzero(np.r_[True, np.any(swing[1:] != swing[:-1], axis=1)])
        change_times = [rr.TimeColumn(TIMELINE, duration=t[change])]
        for link in links:
            path_l = f"world/robot/{link.name}"
            pos, quat = poses[link.name]
            rec.send_columns(path_l, indexes=times, columns=rr.Transform3D.columns(translation=pos, quaternion=quat))
            for k, shape in enumerate(link.shapes):
                sp = path_l if len(link.shapes) == 1 and shape.kind != "mesh" else f"{path_l}/shape_{k}"
                if link.leg < 0:
                    _log_shape(rec, rr, sp, shape, color=PELVIS_COLOR)
                    continue
                arch = _log_shape(rec, rr, sp, shape)
                colors = np.where(swing[change, link.leg][:, None], np.array([*SWING_COLOR, 255], np.uint8),
                                  np.array([*LEG_COLORS[link.leg], 255], np.uint8)).astype(np.uint8)
                column = {"albedo_factor": colors} if arch is rr.Asset3D else {"colors": colors}
                rec.send_columns(sp, indexes=change_times, columns=arch.columns(**column))

        wheels = spec.foot_links()
        if "feet_pos" in log:
            feet = np.asarray(log["feet_pos"], float).reshape(n, 4, 3)
        else:  # the wheel spheres' lowest points
            feet = np.stack([poses[w][0] for w in wheels], axis=1) - np.array([0.0, 0.0, spec.contact_radius])
        for name, entity, color in (("f_true", "true", TRUE_FORCE_COLOR), ("f_est", "estimated", EST_FORCE_COLOR)):
            if name in log:
                vec = np.asarray(log[name], float).reshape(n * 4, 3) * FORCE_SCALE
                rec.log(f"world/forces/{entity}", rr.Arrows3D.from_fields(colors=[color], radii=[0.012]), static=True)
                rec.send_columns(f"world/forces/{entity}", indexes=times,
                                 columns=rr.Arrows3D.columns(origins=feet.reshape(n * 4, 3),
                                                             vectors=vec).partition(np.full(n, 4)))
        for name, entity, color in (("com_pos", "measured", (255, 255, 255)), ("com_des", "reference", (255, 140, 0))):
            if name in log:
                rec.log(f"world/com/{entity}", rr.Points3D.from_fields(colors=[color], radii=[0.03]), static=True)
                rec.send_columns(f"world/com/{entity}", indexes=times,
                                 columns=rr.Points3D.columns(positions=np.asarray(log[name], float)))
        if "com_des" in log:
            zmp = zmp_from_reference(t, np.asarray(log["com_des"], float), feet, stance)
            rec.log("world/zmp", rr.Points3D.from_fields(colors=[(255, 0, 200)], radii=[0.02]), static=True)
            rec.send_columns("world/zmp", indexes=times, columns=rr.Points3D.columns(positions=zmp))
        polys = support_polygons(feet, stance)
        rec.log("world/support_polygon", rr.LineStrips3D.from_fields(colors=[(255, 0, 200)], radii=[0.006]),
                static=True)
        rec.send_columns("world/support_polygon", indexes=times, columns=rr.LineStrips3D.columns(strips=polys))
        if "feet_des" in log:
            rec.log("world/footholds/planned", rr.Points3D.from_fields(
                colors=[(*c, 255) for c in LEG_COLORS], radii=[0.018]), static=True)
            rec.send_columns("world/footholds/planned", indexes=times,
                             columns=rr.Points3D.columns(positions=np.asarray(log["feet_des"], float)
                                                         .reshape(n * 4, 3)).partition(np.full(n, 4)))

        _series(rr, rec, log, times, n)
        _events(rr, rec, log, meta, t)
    finally:
        rec.flush()
        rec.disconnect()


def _present_groups(channels: set[str]) -> dict[str, list[str]]:
    need = {"stiffness_z": ("kc_z",), "kp_pitch": ("kp_pitch",), "tank": ("e_tank",),
            "slack": ("tau_limit_slack",), "tracking": ("q_des",)}
    return {g: list(c) for g, c in need.items() if all(x in channels for x in c)}


def series_entities(log: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The time series of a log's replay: entity path -> values (N,), one per log row."""
    n = len(log["t"])
    out: dict[str, np.ndarray] = {}
    spec = log_spec(log)
    n_legs, pitch_names, joints = spec.n_legs, spec.variable_stiffness, spec.leg_joints

    def per_leg(channel: str, width: int):
        return np.asarray(log[channel], float).reshape(n, n_legs, width) if channel in log else None

    kz, kz_des = per_leg("kc_z", 1), per_leg("kc_z_des", 1)
    npitch = len(pitch_names)
    kp, slack, tank = per_leg("kp_pitch", npitch), per_leg("tau_limit_slack", npitch), per_leg("e_tank", 1)
    for i, leg in enumerate(spec.legs):
        if kz_des is not None:
            out[f"plots/stiffness_z/{leg}/desired"] = kz_des[:, i, 0]
        if kz is not None:
            out[f"plots/stiffness_z/{leg}/actual"] = kz[:, i, 0]
        for j, joint in enumerate(pitch_names):
            if kp is not None:
                out[f"plots/kp_pitch/{leg}/{joint}"] = kp[:, i, j]
            if slack is not None:
                out[f"plots/slack/{leg}/{joint}"] = slack[:, i, j]
        if tank is not None:
            out[f"plots/tank/{leg}"] = tank[:, i, 0]
        if "q_des" in log:
            err = np.asarray(log["q_des"], float) - np.asarray(log["q"], float)
            for j, joint in enumerate(joints):
                out[f"plots/tracking/{leg}/{joint}"] = err[:, len(joints) * i + j]
        for name, label in (("f_true", "true"), ("f_est", "estimated")):
            if name in log:
                out[f"plots/fz/{leg}/{label}"] = np.asarray(log[name], float)[:, 3 * i + 2]
    for name in ("phase", "swing_leg"):
        if name in log:
            out[f"plots/planner/{name}"] = np.asarray(log[name], float)
    return out


def _series(rr, rec, log, times, n: int) -> None:
    for path, values in series_entities(log).items():
        parts = path.split("/")
        legs = log_spec(log).legs
        leg = next((legs.index(p) for p in parts if p in legs), None)
        color = LEG_COLORS[leg] if leg is not None else (200, 200, 200)
        if parts[-1] in ("desired", "estimated"):
            color = tuple(min(255, c + 70) for c in color)
        rec.log(path, rr.SeriesLines(colors=[color], names=["/".join(parts[2:]) or parts[-1]],
                                     widths=[1.5]), static=True)
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))


def touchdown_events(meta: Mapping[str, Any]) -> list[dict]:
    """The log's touchdowns (meta "touchdowns"), each {t, leg, kind, pos}."""
    events = meta.get("touchdowns") or []
    return [e for e in events if isinstance(e, dict) and {"t", "leg", "kind"} <= e.keys()]


def _events(rr, rec, log, meta, t: np.ndarray) -> None:
    events = touchdown_events(meta)
    if not events:
        return
    f_true = np.asarray(log["f_true"], float) if "f_true" in log else None
    by_kind: dict[str, list[tuple[float, float]]] = {}
    for e in events:
        row = min(int(np.searchsorted(t, e["t"] - 1e-9)), len(t) - 1)
        fz = float(f_true[row, 3 * int(e["leg"]) + 2]) if f_true is not None else float(e["leg"])
        by_kind.setdefault(e["kind"], []).append((float(e["t"]), fz))
    for kind, rows in by_kind.items():
        path = f"plots/touchdowns/{kind}"
        rec.log(path, rr.SeriesPoints(markers=[EVENT_MARKERS.get(kind, "Circle")], names=[f"touchdown {kind}"],
                                      marker_sizes=[5.0], colors=[(255, 255, 255)]), static=True)
        arr = np.array(rows)
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=arr[:, 0])],
                         columns=rr.Scalars.columns(scalars=arr[:, 1]))
    ts = np.array([float(e["t"]) for e in events])
    level = {"early": "WARN", "late": "WARN", "step-up": "INFO"}
    rec.send_columns("events", indexes=[rr.TimeColumn(TIMELINE, duration=ts)],
                     columns=rr.TextLog.columns(
                         text=[f"touchdown {log_spec(meta).legs[int(e['leg'])]} {e['kind']} at t = {float(e['t']):.3f} s"
                               for e in events],
                         level=[level.get(e["kind"], "DEBUG") for e in events]))
    taken = [e for e in events if e.get("pos") is not None]
    if taken:
        pos = np.array([e["pos"] for e in taken], float)
        counts = np.arange(1, len(taken) + 1)
        rec.log("world/footholds/taken", rr.Points3D.from_fields(colors=[(255, 255, 255)], radii=[0.012]), static=True)
        rows = np.concatenate([pos[:k] for k in counts])
        rec.send_columns("world/footholds/taken", indexes=[rr.TimeColumn(TIMELINE, duration=[e["t"] for e in taken])],
                         columns=rr.Points3D.columns(positions=rows).partition(counts))


VIEWER_START_S = 3.0
"""s. How long the viewer is watched after its start: one that exits with an error by then
(no display, a broken install) is a ReplayError, not a silent success."""


def open_viewer(path: Path) -> subprocess.Popen:
    """Start the Rerun viewer on `path` (it runs on after this process); ReplayError (one line)
    if it fails within VIEWER_START_S."""
    import tempfile
    err = tempfile.TemporaryFile()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "rerun", str(path)], stderr=err)
    except OSError as exc:
        raise ReplayError(f"the Rerun viewer does not start: {exc.strerror or exc}") from None
    try:
        code = proc.wait(timeout=VIEWER_START_S)
    except subprocess.TimeoutExpired:
        return proc  # running
    if code != 0:
        err.seek(0)
        lines = [ln.strip() for ln in err.read().decode(errors="replace").splitlines() if ln.strip()]
        raise ReplayError(f"the Rerun viewer exited with status {code}" + (f": {lines[-1][:160]}" if lines else ""))
    return proc
