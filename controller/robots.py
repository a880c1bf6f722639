"""Robots as input: a robot file says what the controller must know of a robot's description.

A robot is picked by name (`robot.name` in the config, `--robot NAME` on the command line). Its
robot file, `controller/robot/NAME.toml`, names:

* the description: `description = "table"` (the project's own CENTAURO legs, written from a
  parameter table, `robot_description`, shipped with the package) or `"example-robot-data"` (a
  URDF of the `example-robot-data` package, the optional extra `vsloco[robots]`), and `urdf`, the
  file;
* the base link, the legs (in the controller's order), the joints of a leg (`joint_name`
  formats a joint's URDF name from its name in the leg and the leg's number, 1-based), the foot
  link of each leg and the radius of the sphere that touches the ground (0 for a point foot);
* which joints of a leg carry variable stiffness (Eq. 18's pitch joints), and the roles the
  IK's bounds and reach limit read (the knee, the yaw joints, the reach's two ends);
* `locked`: joints held at a fixed angle (an upper body, the wheels), made fixed joints of the
  description, and where the posture comes from;
* `[sources]`: where each figure comes from.

The controller, the formulations and the log are sized from the robot file (`RobotSpec`): the
joints of a leg, the variable-stiffness joints, the IK's rows. The crawl needs four legs
(`check_layout`).
"""
from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path
from typing import Mapping

import numpy as np

DEFAULT_ROBOT = "centauro"
"""The robot a run uses when the config names none: the shipped description, no extra needed."""

DESCRIPTIONS = ("table", "example-robot-data")
"""Where a robot file's description comes from (module doc)."""

EXTRA = "vsloco[robots]"
"""The optional extra that installs example-robot-data."""


KEPT_LINK_MASS = 1e-6
"""kg. The mass a massless base or foot link is given (as HyQ's description gives its feet):
DART would give it 1 kg, pinocchio none."""


class RobotFileError(ValueError):
    """A robot file or description that cannot be used; the message is one line."""


@dataclass(frozen=True)
class RobotSpec:
    """A robot file, read (module doc). Immutable; `robot_spec(name)` keeps one per name."""

    name: str
    title: str
    description: str
    urdf: str
    base_link: str
    legs: tuple[str, ...]
    leg_joints: tuple[str, ...]
    joint_name: str
    foot_link: str
    contact_radius: float
    """m. Radius of the sphere at the foot link's origin that touches the ground."""
    shank_task: bool
    """Hold each foot link's pitch at the nominal (a locked wheel rolls when its shank turns, so
    a free shank angle would move the real contact point while the model's stays put): one IK
    row a leg. A point foot has no such row."""
    variable_stiffness: tuple[str, ...]
    knee: str
    yaw_joints: tuple[str, ...]
    reach_from: str
    reach_to: str
    torque_limits: Mapping[str, float] = field(default_factory=dict)
    """Nm. Peak torque per joint of a leg (by its name in the leg), in place of the description's
    effort limits (placeholders in some descriptions)."""
    knee_bend: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    """rad, per leg. Initial guess of the knee's rotation about world y for the nominal stance
    (its sign picks the bend's side, `stance.nominal_stance`): the same on every leg bends all
    knees one way, opposite signs front and back make the "X" of most point-foot quadrupeds."""
    locked: Mapping[str, float] = field(default_factory=dict)
    """rad. Joints held fixed at these angles (made fixed joints of the description)."""
    config: Mapping = field(default_factory=dict)
    """The robot's own values of run-config keys (a TOML table as the config file's): gains, the
    stance, the gait timing. They lie under the user's config: a config file or flag still wins."""
    sources: Mapping[str, str] = field(default_factory=dict)
    path: str = ""

    # -- the layout -----------------------------------------------------------------------
    @property
    def n_legs(self) -> int:
        return len(self.legs)

    @property
    def n_act(self) -> int:
        return len(self.legs) * len(self.leg_joints)

    def joint(self, joint: str, leg: int) -> str:
        """The URDF name of joint `joint` (its name in the leg) of leg `leg` (0-based):
        `joint_name` with {joint}, {leg} (the leg's number, 1-based) and {name} (its name in
        `legs`)."""
        return self.joint_name.format(joint=joint, leg=leg + 1, name=self.legs[leg])

    def joint_names(self) -> list[str]:
        """The actuated joints in the controller's order: leg by leg, each `leg_joints`."""
        return [self.joint(j, leg) for leg in range(self.n_legs) for j in self.leg_joints]

    def foot_links(self) -> list[str]:
        """The foot link of each leg: `foot_link` with {leg} and {name} as `joint`."""
        return [self.foot_link.format(leg=leg + 1, name=self.legs[leg]) for leg in range(self.n_legs)]

    @property
    def n_task1(self) -> int:
        """Level-1 rows of the IK: CoM 3, base orientation 3, feet 3 a leg, shank 1 a leg if any."""
        return 6 + 3 * self.n_legs + (self.n_legs if self.shank_task else 0)

    # -- column labels of the log -----------------------------------------------------------
    def leg_labels(self) -> list[str]:
        """The legs as column labels (lower-case `legs`)."""
        return [leg.lower() for leg in self.legs]

    def joint_labels(self) -> list[str]:
        """The actuated joints as column labels: leg label, then the joint's name in the leg."""
        return [f"{leg}_{joint}" for leg in self.leg_labels() for joint in self.leg_joints]

    def pitch_joint_labels(self) -> list[str]:
        labels = self.joint_labels()
        return [labels[i] for i in self.pitch_indices()]

    def leg_axis_labels(self) -> list[str]:
        """Per-leg 3-vectors, leg by leg: lf.x, lf.y, lf.z, ..."""
        return [f"{leg}.{axis}" for leg in self.leg_labels() for axis in "xyz"]

    @property
    def pitch_in_leg(self) -> tuple[int, ...]:
        """Indices of the variable-stiffness joints inside a leg's joint list."""
        return tuple(self.leg_joints.index(j) for j in self.variable_stiffness)

    def pitch_indices(self) -> list[int]:
        """Actuated indices of the variable-stiffness joints, leg by leg."""
        n = len(self.leg_joints)
        return [leg * n + k for leg in range(self.n_legs) for k in self.pitch_in_leg]

    def in_leg(self, role: str) -> int:
        """Index inside a leg's joint list of the joint with role `role` (a `RobotSpec` field)."""
        return self.leg_joints.index(getattr(self, role))

    def layout(self) -> tuple[tuple[str, ...], tuple[str, ...], tuple[int, ...]]:
        """(legs, joints of a leg, variable-stiffness joints in a leg): what sizes the log."""
        return self.legs, self.leg_joints, self.pitch_in_leg


def robot_dir() -> Path:
    """The folder of the shipped robot files and the shipped description."""
    return Path(str(resources.files("vsloco.controller") / "robot"))


def robot_names() -> list[str]:
    """The robots with a robot file, sorted."""
    return sorted(p.stem for p in robot_dir().glob("*.toml"))


def _str_tuple(data: dict, key: str, where: str) -> tuple[str, ...]:
    value = data.get(key)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise RobotFileError(f"{where}: {key}: must be a non-empty list of names")
    return tuple(value)


def _str(data: dict, key: str, where: str) -> str:
    value = data.get(key)
    if not isinstance(value, str) or not value:
        raise RobotFileError(f"{where}: {key}: must be a name")
    return value


ROBOT_FILE_KEYS = frozenset({
    "title", "description", "urdf", "base_link", "legs", "leg_joints", "joint_name", "foot_link",
    "contact_radius", "shank_task", "variable_stiffness", "roles", "torque_limits", "knee_bend", "locked",
    "config", "sources"})
"""The keys of a robot file (module doc)."""


def _number_table(data: dict, key: str, where: str, positive: bool) -> dict[str, float]:
    """A table of finite numbers (positive ones with `positive`); RobotFileError naming `key`."""
    value = data.get(key, {})
    ok = isinstance(value, dict) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and (v > 0 or not positive)
        for v in value.values())
    if not ok:
        raise RobotFileError(f"{where}: {key}: must be a table of {'positive ' if positive else ''}numbers")
    return {str(k): float(v) for k, v in value.items()}


def _leg_fields(data: dict, legs: tuple[str, ...], leg_joints: tuple[str, ...], where: str) -> dict:
    """The fields of a robot file about its legs' joints: torque limits, the shank task, the
    knee bends, the roles."""
    limits = _number_table(data, "torque_limits", where, positive=True)
    for name in limits:
        if name not in leg_joints:
            raise RobotFileError(f"{where}: torque_limits: {name!r} is not one of leg_joints")
    shank = data.get("shank_task", False)
    if not isinstance(shank, bool):
        raise RobotFileError(f"{where}: shank_task: must be true or false")
    bend = data.get("knee_bend", 1.0)
    bends = bend if isinstance(bend, list) else [bend] * len(legs)
    if len(bends) != len(legs) or any(isinstance(b, bool) or not isinstance(b, (int, float)) or not 0 < abs(b) < 3
                                      for b in bends):
        raise RobotFileError(f"{where}: knee_bend: must be a non-zero angle in rad (|knee_bend| < 3), or one a leg")
    roles = data.get("roles", {})
    if not isinstance(roles, dict):
        raise RobotFileError(f"{where}: roles: must be a table")
    at = f"{where}: roles"
    return {"torque_limits": limits, "shank_task": shank, "knee_bend": tuple(float(b) for b in bends),
            "knee": _str(roles, "knee", at), "reach_from": _str(roles, "reach_from", at),
            "reach_to": _str(roles, "reach_to", at),
            "yaw_joints": _str_tuple(roles, "yaw_joints", at) if "yaw_joints" in roles else ()}


def read_robot_file(path: Path) -> RobotSpec:
    """The robot file at `path`, checked. Raises RobotFileError with one line."""
    where = f"robot file {path.name}"
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise RobotFileError(f"{where}: {' '.join(str(exc).split())}") from None
    unknown = sorted(set(data) - ROBOT_FILE_KEYS)
    if unknown:
        raise RobotFileError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(ROBOT_FILE_KEYS))})")
    description = _str(data, "description", where)
    if description not in DESCRIPTIONS:
        raise RobotFileError(f"{where}: description: must be one of {', '.join(DESCRIPTIONS)}, got {description!r}")
    legs, leg_joints = _str_tuple(data, "legs", where), _str_tuple(data, "leg_joints", where)
    vs = _str_tuple(data, "variable_stiffness", where)
    radius = data.get("contact_radius")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0 <= radius < 1:
        raise RobotFileError(f"{where}: contact_radius: must be a number of metres in [0, 1), got {radius!r}")
    spec = RobotSpec(
        name=path.stem, title=str(data.get("title", path.stem)), description=description,
        urdf=_str(data, "urdf", where), base_link=_str(data, "base_link", where), legs=legs,
        leg_joints=leg_joints, joint_name=_str(data, "joint_name", where),
        foot_link=_str(data, "foot_link", where), contact_radius=float(radius), variable_stiffness=vs,
        **_leg_fields(data, legs, leg_joints, where), locked=_number_table(data, "locked", where, positive=False),
        config=_table(data.get("config", {}), where),
        sources={str(k): str(v) for k, v in (data.get("sources") if isinstance(data.get("sources"), dict)
                                             else {}).items()}, path=str(path))
    _check_names(spec, data, where)
    for role in ("knee", "reach_from") + (() if spec.reach_to == "foot" else ("reach_to",)):
        if getattr(spec, role) not in leg_joints:
            raise RobotFileError(f"{where}: roles.{role}: {getattr(spec, role)!r} is not one of leg_joints")
    for name in vs + spec.yaw_joints:
        if name not in leg_joints:
            raise RobotFileError(f"{where}: {name!r} is not one of leg_joints")
    return spec


def _check_names(spec: RobotSpec, data: dict, where: str) -> None:
    """RobotFileError unless the names and formats of `spec` are usable: distinct legs and
    joints, `joint_name` and `foot_link` formats with only {joint}, {leg} and {name}, a shank
    task with a yaw joint to solve it with, sources as a table."""
    for key, names in (("legs", spec.legs), ("leg_joints", spec.leg_joints)):
        if len(set(names)) != len(names):
            raise RobotFileError(f"{where}: {key}: names must be distinct")
    for key, text in (("joint_name", spec.joint_name), ("foot_link", spec.foot_link)):
        try:
            text.format(joint="j", leg=1, name="n")
        except (KeyError, IndexError, ValueError) as exc:
            raise RobotFileError(f"{where}: {key}: {text!r} may use only {{joint}}, {{leg}} and {{name}} "
                                 f"({type(exc).__name__}: {exc})") from None
    if spec.shank_task and not spec.yaw_joints:
        raise RobotFileError(f"{where}: shank_task needs roles.yaw_joints (the stance solves the shank with the "
                             f"first)")
    if not isinstance(data.get("sources", {}), dict):
        raise RobotFileError(f"{where}: sources: must be a table of texts")


def _table(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise RobotFileError(f"{where}: config: must be a table of run-config keys")
    if "robot" in value:
        raise RobotFileError(f"{where}: config: cannot set robot (the robot file is the robot's)")
    return value


@lru_cache(maxsize=None)
def robot_spec(name: str = DEFAULT_ROBOT) -> RobotSpec:
    """The robot file of robot `name`. Raises RobotFileError naming the robots there are."""
    path = robot_dir() / f"{name}.toml"
    if not path.is_file():
        raise RobotFileError(f"robot: no robot {name!r} (robots: {', '.join(robot_names())})")
    return read_robot_file(path)


def check_layout(spec: RobotSpec) -> None:
    """RobotFileError unless `spec` is a quadruped whose legs the controller can drive: four
    legs (the crawl's gait, `planner`, steps four legs in turn) and at least three joints a leg (a
    foot placed in 3D)."""
    if spec.n_legs != 4:
        raise RobotFileError(f"robot {spec.name!r}: {spec.n_legs} legs; the crawl steps four legs in turn")
    if len(spec.leg_joints) < 3:
        raise RobotFileError(f"robot {spec.name!r}: {len(spec.leg_joints)} joints a leg; a foot placed in 3D "
                             f"needs three")


# -- descriptions ---------------------------------------------------------------------------
def example_robot_data_dir() -> Path:
    """The `robots` folder of the installed example-robot-data. RobotFileError (one line naming
    the extra) when it is not installed."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise RobotFileError(f"robot: example-robot-data is not installed (pip install \"{EXTRA}\")") from None
    path = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not path.is_dir():
        raise RobotFileError(f"robot: example-robot-data {dist.version} has no robots folder at {path}")
    return path


def description_path(spec: RobotSpec) -> Path:
    """The description file of `spec` on this machine."""
    if spec.description == "table":
        return robot_dir() / spec.urdf
    path = example_robot_data_dir() / spec.urdf
    if not path.is_file():
        raise RobotFileError(f"robot {spec.name!r}: no {spec.urdf} in example-robot-data")
    return path


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (URDF's fixed-axis x, y, z) of rotation R."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _rot_rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def lock_joints(urdf: str, locked: Mapping[str, float], where: str = "description", keep=(),
                visuals: bool = False) -> str:
    """`urdf` with each joint of `locked` made a fixed joint at its angle (the angle folded into
    the joint's origin), and without visual and collision geometry (the controller and the
    simulated world need only the inertias; the ground contact is the project's own), and
    without the massless leaf links (`_prune_massless_leaves`; the links in `keep` stay). With
    `visuals`, for drawing (the replay): the visual geometry and every link stay."""
    root = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, angle in locked.items():
        j = joints.get(name)
        if j is None:
            raise RobotFileError(f"{where}: locked joint {name!r} is not in the description")
        if j.get("type") in ("revolute", "continuous"):
            origin = j.find("origin")
            if origin is None:
                origin = ET.SubElement(j, "origin")
            rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
            axis_el = j.find("axis")
            axis = np.array([float(x) for x in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
            R = _rot_rpy(*rpy) @ _rot_axis(axis, angle)
            origin.set("rpy", " ".join(repr(float(x)) for x in _rpy(R)))
        elif j.get("type") != "fixed":
            raise RobotFileError(f"{where}: locked joint {name!r} is a {j.get('type')} joint")
        j.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "safety_controller", "mimic"):
            for el in j.findall(tag):
                j.remove(el)
    for link in root.findall("link"):
        for tag in ("collision",) if visuals else ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for tag in ("transmission", "gazebo"):
        for el in root.findall(tag):
            root.remove(el)
    if visuals:
        return ET.tostring(root, encoding="unicode")
    _prune_massless_leaves(root, keep)
    for link in root.findall("link"):  # a kept link without mass: a simulator would give it 1 kg
        if link.get("name") in keep and _massless(link):
            for el in link.findall("inertial"):
                link.remove(el)
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", value=repr(KEPT_LINK_MASS))
            ET.SubElement(inertial, "inertia", ixx="1e-9", ixy="0", ixz="0", iyy="1e-9", iyz="0", izz="1e-9")
    return ET.tostring(root, encoding="unicode")


def _massless(link: ET.Element) -> bool:
    inertial = link.find("inertial")
    mass = None if inertial is None else inertial.find("mass")
    return mass is None or float(mass.get("value", "0")) == 0.0


def _prune_massless_leaves(root: ET.Element, keep) -> None:
    """Remove, until none is left, the links without mass at the end of a fixed joint that no
    joint hangs from (sensor and tip frames): a simulator takes a massless body for an error,
    and pinocchio folds fixed joints away anyway. Links in `keep` stay."""
    while True:
        parents = {j.find("parent").get("link") for j in root.findall("joint")}
        joint_of = {j.find("child").get("link"): j for j in root.findall("joint")}
        gone = [lk for lk in root.findall("link")
                if lk.get("name") not in keep and lk.get("name") not in parents and _massless(lk)
                and lk.get("name") in joint_of and joint_of[lk.get("name")].get("type") == "fixed"]
        if not gone:
            break
        for lk in gone:
            root.remove(joint_of[lk.get("name")])
            root.remove(lk)
    _fold_massless_links(root, keep)


def _origin(joint: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    o = joint.find("origin")
    xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
    rpy = [float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return xyz, _rot_rpy(*rpy)


def _fold_massless_links(root: ET.Element, keep) -> None:
    """Fold each massless link between fixed joints into its parent: the joints that hang from
    it hang from its parent, their origins composed with its joint's (a simulator would give a
    massless body a default mass)."""
    joint_of = {j.find("child").get("link"): j for j in root.findall("joint")}
    for lk in list(root.findall("link")):
        name, up = lk.get("name"), joint_of.get(lk.get("name"))
        children = [j for j in root.findall("joint") if j.find("parent").get("link") == name]
        if (name in keep or up is None or up.get("type") != "fixed" or not _massless(lk)
                or any(j.get("type") != "fixed" for j in children)):
            continue
        p_up, R_up = _origin(up)
        for j in children:
            p, R = _origin(j)
            o = j.find("origin")
            if o is None:
                o = ET.SubElement(j, "origin")
            o.set("xyz", " ".join(repr(float(x)) for x in p_up + R_up @ p))
            o.set("rpy", " ".join(repr(float(x)) for x in _rpy(R_up @ R)))
            j.find("parent").set("link", up.find("parent").get("link"))
        root.remove(up)
        root.remove(lk)


@lru_cache(maxsize=8)
def _example_description(path: str, locked: tuple[tuple[str, float], ...], where: str,
                         keep: tuple[str, ...], visuals: bool = False) -> str:
    return lock_joints(Path(path).read_text(), dict(locked), where, keep, visuals)


def with_torque_limits(urdf: str, spec: RobotSpec) -> str:
    """`urdf` with the robot file's torque limits as the effort limits of its leg joints."""
    if not spec.torque_limits:
        return urdf
    root = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for leg in range(spec.n_legs):
        for name, tau in spec.torque_limits.items():
            j = joints.get(spec.joint(name, leg))
            if j is None or j.find("limit") is None:
                raise RobotFileError(f"robot {spec.name!r}: torque_limits: no joint {spec.joint(name, leg)!r} "
                                     f"with a limit in the description")
            j.find("limit").set("effort", repr(float(tau)))
    return ET.tostring(root, encoding="unicode")


def description_text(spec: RobotSpec, robot=None, visuals: bool = False) -> str:
    """The URDF text the controller and the world load for `spec`; `robot` (a
    `robot_description.RobotParams`) scales the table's masses (model mismatch). `visuals`: the
    text the replay draws, with the description's visual geometry (`lock_joints`)."""
    if spec.description == "table":
        from vsloco.controller.robot_description import urdf_for
        return with_torque_limits(urdf_for(robot), spec)
    if robot is not None and not robot.is_nominal():
        raise RobotFileError(f"robot {spec.name!r}: the mass and CoM knobs of robot.* act on the shipped "
                             f"table's description only")
    return with_torque_limits(
        _example_description(str(description_path(spec)), tuple(sorted(spec.locked.items())),
                             f"robot {spec.name!r}", (spec.base_link, *spec.foot_links()), visuals), spec)
