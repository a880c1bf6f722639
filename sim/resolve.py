"""The resolved run configuration: every value set-up derives, decided once, before a run.

`resolve(cfg)` returns the `RunConfig` that runs, field for field: the jerk MPC's phase times,
period and horizon from the planner and the planner rate, the IK's sizes from the robot model
and the controller's task layout, the formulations' gravity from the simulated world, the
stiffness QP's shared fields from the contact-force QP and the controller
(`variable_stiffness.shared_sources`), the ground friction from a terrain file that sets one. The CLI saves exactly this tree as `config.toml`, and
the runner builds the controller from it with no further change.

It refuses, with one line naming the keys (ValueError):
- a float that is not finite, anywhere in the tree;
- a value outside its physical range (`field_ranges`: stated in each field's docstring);
- a derived key given as input with another value than the one it is derived to (`given` are
  the dotted keys the user set; without it, a field that differs from its class default counts
  as given), and a horizon given shorter than one crawl cycle;
- contradicting fields (control rate and control period, kp_low above kp_high, ...);
- a terrain the robot cannot start on (`check_start`).

Resolving a resolved config changes nothing, so a saved `config.toml` runs again as it is.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import math
import re
import sys
import textwrap
import types
import typing
from typing import Any, Collection

from vsloco.controller.params import Contradiction, derive_fields
from vsloco.controller.robots import robot_spec
from vsloco.controller.variable_stiffness import shared_sources
from vsloco.sim.config import GRAVITY, RunConfig

MODEL = "the robot model"

MAX_LOG_ROWS = 1_000_000
"""Rows a run's log may preallocate (duration x control rate): 5000 s at 200 Hz, about 2.5 GB."""

RANGE_PATTERN = re.compile(r"Range \[([-+0-9.e]+), ([-+0-9.e]+)\]")
"""How a field's docstring states its physical range: "Range [lo, hi]: <the grounds>." Every
number a user can set has one (`unranged_fields` lists those that do not; a test keeps it
empty), so the range sits next to the field and says why. Our choices: a range holds every
value that can give a meaningful run on this robot (stand heights the legs reach with bent
knees, feet within the legs' reach, noise and gains below what saturates every joint at once,
a log that fits in memory, solvers that compile in minutes, not hours); values outside are
typos or unit slips. A field's own checks (`__post_init__`) may narrow it further."""


def _number(text: str) -> float | int:
    try:
        return int(text)
    except ValueError:
        return float(text)


@functools.cache
def type_hints(cls: type) -> dict[str, Any]:
    """`typing.get_type_hints(cls)`, kept per class: the config's dataclasses are walked on every
    run, and evaluating their string annotations (`from __future__ import annotations`) each
    time cost a run tens of milliseconds at start."""
    return typing.get_type_hints(cls)


@functools.cache
def _module_classes(module: str) -> dict[str, ast.ClassDef]:
    """{qualified name: class node} of every class in the source of `module`, parsed once
    (`inspect.getsource` of a class parses its whole module each call)."""
    tree = ast.parse(inspect.getsource(sys.modules[module]))
    out: dict[str, ast.ClassDef] = {}

    def visit(body, prefix: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef):
                out[prefix + node.name] = node
                visit(node.body, f"{prefix}{node.name}.")
    visit(tree.body, "")
    return out


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring of each field of the dataclass `cls` (its bases' too), whitespace collapsed."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        node = _module_classes(klass.__module__).get(klass.__qualname__)
        if node is None:  # a class defined in a function: its own source
            node = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0]
        body = node.body
        for node, doc in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)
                    and isinstance(doc.value.value, str)):
                docs[node.target.id] = " ".join(doc.value.value.split())
    return docs


@functools.cache
def field_ranges(cls: type) -> dict[str, tuple[float, float]]:
    """{field: (lo, hi)} of the dataclass `cls`, from its fields' docstrings (`RANGE_PATTERN`)."""
    out = {}
    for name, doc in field_docs(cls).items():
        match = RANGE_PATTERN.search(doc)
        if match:
            out[name] = (_number(match.group(1)), _number(match.group(2)))
    return out


@functools.cache
def _field_defaults(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}


def range_problem(cls: type, name: str, value: Any, key: str) -> str | None:
    """A one-line reason why `value` of field `name` of `cls` (dotted `key`) is outside the
    field's range (every entry of a tuple), or None. A field's own default is not looked up (a
    test holds every default inside its range): a run that changes few values then reads the
    docstrings of few classes."""
    default = _field_defaults(cls).get(name, dataclasses.MISSING)
    if type(value) is type(default) and value == default:
        return None
    bounds = field_ranges(cls).get(name)
    if bounds is None:
        return None
    lo, hi = bounds
    values = value if isinstance(value, (tuple, list)) else (value,)
    numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if not all(lo <= v <= hi for v in numbers):
        return f"{key}: must be within [{lo:g}, {hi:g}], got {_shown(value)}"
    return None


def _shown(value: Any) -> str:
    text = repr(tuple(value) if isinstance(value, list) else value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number_type(tp: Any) -> bool:
    """int, float, an optional one (`float | None`) or a tuple of them."""
    if tp in (int, float):
        return True
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return any(_is_number_type(a) for a in args if a is not type(None))
    return typing.get_origin(tp) is tuple and bool(args) and all(a in (int, float, Ellipsis) for a in args)


def tree_fields(cls: type):
    """(name, field type, dataclass of the field or of its items, or None) of `cls`'s fields:
    how the range checks and `unranged_fields` walk the tree."""
    hints = type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        args = typing.get_args(tp)
        sub = tp if dataclasses.is_dataclass(tp) else (
            args[0] if typing.get_origin(tp) is tuple and args and dataclasses.is_dataclass(args[0]) else None)
        yield f.name, tp, sub


def unranged_fields(cls: type = RunConfig, prefix: str = "") -> list[str]:
    """Dotted keys of the numbers in the tree without a range in their docstring."""
    out = []
    for name, tp, sub in tree_fields(cls):
        if sub is not None:
            out += unranged_fields(sub, f"{prefix}{name}.")
        elif _is_number_type(tp) and name not in field_ranges(cls):
            out.append(prefix + name)
    return out


def resolve(cfg: RunConfig, given: Collection[str] | None = None, terrain=None) -> RunConfig:
    """The config that runs (module doc). `terrain` is the loaded `cfg.terrain` if the caller
    has it (else it is loaded here). Raises ValueError with one line."""
    _check_finite(cfg, "")
    _check_ranges(cfg)
    check_gain_lengths(cfg)
    if robot_spec(cfg.robot).description != "table" and not cfg.sim.robot.is_nominal():
        raise ValueError(f"sim.robot: the mass and CoM knobs act on the shipped table's description only, "
                         f"not on robot {cfg.robot!r}")
    _check_rules(cfg)
    sp, pp, ctrl = cfg.sim, cfg.planner, cfg.controller
    spec = robot_spec(cfg.robot)
    n_legs, n_act = spec.n_legs, spec.n_act
    mpc = derive_fields(cfg.mpc, "mpc", {
        "t_all_stance": (pp.t_all_stance, "planner.t_all_stance"),
        "t_swing": (pp.t_swing, "planner.t_swing"),
        "dt": (1.0 / sp.planner_rate_hz, "1 / sim.planner_rate_hz"),
        "n_legs": (n_legs, MODEL),
        "gravity": (GRAVITY, "the simulated gravity"),
        "horizon": (_horizon(cfg, given), "one crawl cycle, 4 x (planner.t_all_stance + planner.t_swing) / mpc.dt"),
    }, given)
    ik = derive_fields(cfg.ik, "ik", {
        "nv": (6 + n_act, MODEL), "n_base": (6, MODEL), "n_task2": (n_act, MODEL),
        "n_task1": (spec.n_task1, "the controller's task layout"),
        "dt": (ctrl.control_dt, "controller.control_dt"),
    }, given)
    model = {"n_feet": (n_legs, MODEL), "n_act": (n_act, MODEL), "gravity": (GRAVITY, "the simulated gravity")}
    fqp = derive_fields(cfg.force_qp, "force_qp", model, given)
    uses_sqp = cfg.scenario == "walk" and cfg.mode == "variable"
    try:
        sqp = derive_fields(cfg.stiffness_qp, "stiffness_qp", {
            "joints_per_leg": (len(spec.leg_joints), MODEL), "pitch_joints": (spec.pitch_in_leg, MODEL),
            **shared_sources(fqp, ctrl)}, given)
    except Contradiction:
        raise
    except ValueError:  # its sources make it invalid (zero pitch damping, say): fatal only if it runs
        if uses_sqp:
            raise
        sqp = cfg.stiffness_qp
    if uses_sqp and any(k < sqp.kp_min for k in ctrl.gains.kp_high):
        raise ValueError(f"controller.gains.kp_high: {ctrl.gains.kp_high} (the variable mode's initial "
                         f"stiffness) is below stiffness_qp.kp_min = {sqp.kp_min}")
    if terrain is None:
        from vsloco.sim.terrain import get_terrain
        terrain = get_terrain(cfg.terrain)
    if terrain.friction is not None:  # a terrain file's friction is the one the world uses
        sp = derive_fields(sp, "sim", {"friction": (terrain.friction, f"friction in {cfg.terrain}")}, given)
    out = dataclasses.replace(cfg, sim=sp, mpc=mpc, ik=ik, force_qp=fqp, stiffness_qp=sqp)
    _check_ranges(out)  # the derived values too (a horizon stretched to a long crawl cycle, say)
    check_start(terrain, out)
    return out


def check_gain_lengths(cfg: RunConfig) -> None:
    """ValueError unless the joint gains have one entry per joint of a leg of the robot: the
    pitch triples (kp_high, kp_low, kd_pitch) one per variable-stiffness joint, the others
    (kp_yaw, kd_yaw) one per joint without variable stiffness, in leg order."""
    spec, g = robot_spec(cfg.robot), cfg.controller.gains
    n_vs = len(spec.variable_stiffness)
    n_fixed = len(spec.leg_joints) - n_vs
    for name, n, what in (("kp_high", n_vs, "variable-stiffness"), ("kp_low", n_vs, "variable-stiffness"),
                          ("kd_pitch", n_vs, "variable-stiffness"), ("kp_yaw", n_fixed, "other"),
                          ("kd_yaw", n_fixed, "other")):
        if len(getattr(g, name)) != n:
            raise ValueError(f"controller.gains.{name}: {len(getattr(g, name))} values, robot {cfg.robot!r} has "
                             f"{n} {what} joints a leg")


def _horizon(cfg: RunConfig, given: Collection[str] | None) -> int:
    """Steps of the MPC horizon: the one given, which must cover a crawl cycle, else the
    default stretched to cover one."""
    p = cfg.planner
    dt = 1.0 / cfg.sim.planner_rate_hz
    n_legs = robot_spec(cfg.robot).n_legs
    needed = int(math.ceil(n_legs * (p.t_all_stance + p.t_swing) / dt - 1e-9))
    horizon = cfg.mpc.horizon
    most = field_ranges(type(cfg.mpc))["horizon"][1]
    if needed > most:
        raise ValueError(f"planner.t_all_stance, planner.t_swing: one crawl cycle, 4 x ({p.t_all_stance:g} + "
                         f"{p.t_swing:g}) s, needs {needed} MPC steps of {dt:g} s, more than mpc.horizon's "
                         f"{most} (shorter phases, or a lower sim.planner_rate_hz)")
    explicit = "mpc.horizon" in given if given is not None else horizon != type(cfg.mpc)().horizon
    if explicit and horizon < needed:
        raise ValueError(f"mpc.horizon: {horizon} steps of {dt:g} s do not cover one crawl cycle, "
                         f"4 x (planner.t_all_stance + planner.t_swing) = "
                         f"{n_legs * (p.t_all_stance + p.t_swing):g} s ({needed} steps)")
    return horizon if explicit else max(horizon, needed)


def _check_finite(node: Any, prefix: str) -> None:
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            _check_finite(value, key + ".")
            continue
        values = value if isinstance(value, tuple) else (value,)
        if values and all(dataclasses.is_dataclass(v) for v in values):  # sim.pushes
            for i, v in enumerate(values):
                _check_finite(v, f"{key}[{i}].")
            continue
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{key}: must be a finite number, got {value!r}")


def _get(cfg: RunConfig, key: str) -> Any:
    node = cfg
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _check_ranges(node: Any, prefix: str = "") -> None:
    """Every field of the tree within its range (`field_ranges`); ValueError naming the key."""
    for name, _tp, sub in tree_fields(type(node)):
        value = getattr(node, name)
        key = f"{prefix}{name}"
        if sub is None:
            problem = range_problem(type(node), name, value, key)
            if problem:
                raise ValueError(problem)
        elif isinstance(value, tuple):  # sim.pushes
            for i, item in enumerate(value):
                _check_ranges(item, f"{key}[{i}].")
        elif value is not None:
            _check_ranges(value, key + ".")


def _check_rules(cfg: RunConfig) -> None:
    sp, ctrl, g = cfg.sim, cfg.controller, cfg.controller.gains
    if abs(sp.control_rate_hz * ctrl.control_dt - 1.0) > 1e-9:
        raise ValueError(f"sim.control_rate_hz: {sp.control_rate_hz:g} Hz disagrees with controller.control_dt "
                         f"= {ctrl.control_dt:g} s (the rate must be 1 / control_dt)")
    for name, lo, hi in zip(("hip pitch", "knee pitch", "ankle pitch"), g.kp_low, g.kp_high):
        if lo > hi:
            raise ValueError(f"controller.gains.kp_low: {g.kp_low} is above controller.gains.kp_high "
                             f"= {g.kp_high} ({name})")
    if not ctrl.estimator.cutoff_hz < sp.estimator_rate_hz / 2:
        raise ValueError(f"controller.estimator.cutoff_hz: {ctrl.estimator.cutoff_hz:g} Hz is not below half "
                         f"of sim.estimator_rate_hz = {sp.estimator_rate_hz:g} Hz")
    period = ctrl.cartesian_stiffness.switch_period_s
    if 0 < period < 2 * ctrl.control_dt:
        raise ValueError(f"controller.cartesian_stiffness.switch_period_s: {period:g} s is shorter than two "
                         f"control periods (2 x controller.control_dt = {2 * ctrl.control_dt:g} s); 0 turns it off")
    if not sp.planner_rate_hz <= sp.control_rate_hz:
        raise ValueError(f"sim.planner_rate_hz: {sp.planner_rate_hz:g} Hz is above sim.control_rate_hz "
                         f"= {sp.control_rate_hz:g} Hz")
    if not sp.fall_height < ctrl.stand_height:
        raise ValueError(f"sim.fall_height: {sp.fall_height:g} m is not below controller.stand_height = "
                         f"{ctrl.stand_height:g} m (the run would stop as a fall at once)")
    for i, push in enumerate(sp.pushes):
        if not push.t_s < cfg.duration:
            raise ValueError(f"sim.pushes[{i}].t_s: {push.t_s:g} s is not before the end of the run "
                             f"(duration = {cfg.duration:g} s)")
    if cfg.duration < ctrl.control_dt:
        raise ValueError(f"duration: {cfg.duration:g} s is shorter than one control period "
                         f"(controller.control_dt = {ctrl.control_dt:g} s)")
    rows = cfg.duration * sp.control_rate_hz
    if rows > MAX_LOG_ROWS:
        raise ValueError(f"duration: {cfg.duration:g} s at sim.control_rate_hz = {sp.control_rate_hz:g} Hz "
                         f"is {rows:.3g} log rows, more than {MAX_LOG_ROWS:.0e}")


START_TOLERANCE = 0.005
"""m. A wheel's support may lie this far from the height of the ground at the origin, where
the robot is placed."""

BODY_CLEARANCE = (0.01, 0.08, 0.35)
"""m. Margins of the robot's starting volume around its wheels' footprint (x, past the wheel
radius; y) and above its pelvis height (z): wheels, shanks and the pelvis lie inside it. The
x margin is small: the steps terrain, shifted 5 cm back (`vsloco study steps-offsets`), has its
riser 2.2 cm ahead of the front wheels."""


def check_start(terrain, cfg: RunConfig) -> None:
    """The robot can start on `terrain`: a support under every wheel at the height of the
    ground at the origin (where the pelvis is placed), and no box inside the volume the robot
    occupies. Raises ValueError naming the wheel or the box."""
    name = f"terrain {terrain.name!r}"
    ground = terrain.height_at(0.0, 0.0)
    if not math.isfinite(ground):
        raise ValueError(f"{name}: no support under the robot's origin (0, 0)")
    feet = cfg.controller.stance_feet_xy()
    for leg, (x, y) in zip(robot_spec(cfg.robot).legs, feet):
        h = terrain.height_at(x, y)
        if not math.isfinite(h):
            raise ValueError(f"{name}: no support under the {leg} foot at ({x:g}, {y:g})")
        if abs(h - ground) > START_TOLERANCE:
            raise ValueError(f"{name}: the {leg} foot at ({x:g}, {y:g}) stands at {h:g} m, the robot is "
                             f"placed for {ground:g} m (the height at the origin)")
    mx, my, mz = BODY_CLEARANCE
    x_hi = max(abs(x) for x, _ in feet) + robot_spec(cfg.robot).contact_radius + mx
    y_hi = max(abs(y) for _, y in feet) + my
    z_lo, z_hi = ground + START_TOLERANCE, ground + cfg.controller.stand_height + mz
    for k, box in enumerate(terrain.boxes):
        (px, py, pz), (sx, sy, sz) = box.position, box.size
        if (abs(px) - sx / 2 < x_hi and abs(py) - sy / 2 < y_hi
                and pz + sz / 2 > z_lo and pz - sz / 2 < z_hi):
            raise ValueError(f"{name}: box {k} at {box.position} reaches into the robot's starting volume "
                             f"(|x| < {x_hi:.2f} m, |y| < {y_hi:.2f} m, z in [{z_lo:.3f}, {z_hi:.3f}] m)")
