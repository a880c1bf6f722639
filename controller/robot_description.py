"""CENTAURO legs: the project's own robot description, written from a parameter table.

The figures come from the reference description of CENTAURO's legs (the public
ADVRHumanoids/iit-centauro-ros-pkg URDF, legs with the pelvis, torso, arms and head lumped into
the pelvis link, each wheel locked and its contact a sphere of the wheel radius). The table holds
one left leg; right legs are its mirror image through the sagittal plane. `RobotParams` lets a
study scale masses or move the pelvis CoM (model mismatch) without editing XML:

    urdf = write_urdf(RobotParams(pelvis_mass_scale=1.1))

The default description is shipped as package data (`robot/centauro_legs.urdf`); a test keeps it
equal to what `write_urdf()` produces.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

LEG_NAMES = ("LF", "RF", "LB", "RB")
"""Legs 1..4 of the description: left-front, right-front, left-back, right-back."""
JOINTS_PER_LEG = ("hip_yaw", "hip_pitch", "knee_pitch", "ankle_pitch", "ankle_yaw")
PITCH_IN_LEG = (1, 2, 3)
"""Indices of the pitch joints inside a leg's joint list (Figure 4)."""
WHEEL_RADIUS = 0.078
"""m. Radius of the locked wheel, the sphere that touches the ground."""

# Per leg: (hip-yaw origin x, y sign). Legs 2 and 4 are mirrored (right side).
_LEG_LAYOUT = {1: (0.25, +1), 2: (0.25, -1), 3: (-0.25, +1), 4: (-0.25, -1)}

# Links of a left leg: name, lateral axis of the link frame (the axis a mirror flips), mass [kg],
# CoM [m], inertia (ixx, ixy, ixz, iyy, iyz, izz) [kg m^2].
_LEFT_LEG_LINKS = (
    ("hip1", 1, 2.3349153, (0.0003595855, 0.033338818, -0.059190309),
     (0.0068405374, 1.8572633e-05, -4.8325972e-05, 0.0026261815, 0.0001564273, 0.0066933354)),
    ("hip2", 2, 3.4572118, (-4.6285952e-06, -0.2214019, 0.03316685),
     (0.050469853, -7.7849387e-06, -9.220581e-06, 0.008181597, 0.0059796848, 0.048213809)),
    ("knee", 2, 2.1199315, (0.00012063381, 0.14620674, 0.029740711),
     (0.018426403, 2.8226636e-05, -2.9204348e-05, 0.0047685615, -0.002640771, 0.017793722)),
    ("ankle1", 2, 1.4023368, (0.00012360094, -0.06274712, -0.0049068453),
     (0.0049928829, 5.7623557e-06, 1.9606394e-05, 0.0017621464, 0.00045315091, 0.0048706328)),
    ("ankle2", 1, 1.7656714, (0.0018496706, -0.00051322371, -0.06730924),
     (0.0073976286, 9.7557687e-07, -0.0002295255, 0.0054434358, 3.6337754e-05, 0.0043055053)),
    ("wheel", 2, 1.11164, (0.0, 0.0, -0.0031155904),
     (0.0028174054, 0.0, 0.0, 0.0028175648, 0.0, 0.0041817162)),
)

# Joints of a left leg: name, origin xyz in the parent link frame [m], origin rpy [rad], axis z
# sign on the left side, whether a mirror flips the axis (the pitch joints: a knee bend is a
# negative angle on one side and a positive one on the other), peak effort [Nm], velocity [rad/s].
_HALF_PI = 1.57079632679
_PI = 3.14159265359
_LEFT_LEG_JOINTS = (
    ("hip_yaw", (None, 0.125, -0.0566), (0.0, 0.0, 0.0), -1, False, 304.0, 8.8),
    ("hip_pitch", (0.0, 0.1146, -0.0625), (_HALF_PI, 0.0, 0.0), -1, True, 304.0, 8.8),
    ("knee_pitch", (0.0, -0.3, 0.1182), (_PI, 0.0, 0.0), -1, True, 304.0, 8.8),
    ("ankle_pitch", (0.0, 0.2, 0.10015), (_PI, 0.0, 0.0), -1, True, 147.0, 8.1),
    ("ankle_yaw", (0.0, -0.139, -0.00085), (-_HALF_PI, 0.0, 0.0), -1, False, 35.0, 20.0),
)
_WHEEL_JOINT = ((0.0, 0.0, -0.09835), (_HALF_PI, 0.0, 0.0))

# Position limits (lower, upper) [rad] per leg and joint, as in the reference description.
_LIMITS = {
    1: ((-2.03, 2.51), (-2.0226, 2.02748), (-2.4056, 2.3994), (-2.4056, 2.3184), (-2.5626, 2.5384)),
    2: ((-2.51, 2.03), (-2.0156, 2.0354), (-2.4006, 2.4034), (-2.3266, 2.3914), (-2.5546, 2.5484)),
    3: ((-2.51, 2.03), (-2.0126, 2.0384), (-2.4056, 2.4064), (-2.4696, 2.4464), (-2.5606, 2.5454)),
    4: ((-2.03, 2.51), (-2.0326, 2.0524), (-2.4176, 2.3884), (-2.3426, 2.3934), (-2.6046, 2.5514)),
}

_PELVIS_MASS = 64.892938
_PELVIS_COM = (0.147375, 0.002507, 0.149850)
_PELVIS_INERTIA = (4.668567, 0.028519, -0.066246, 5.279162, -0.013083, 3.345181)


@dataclass(frozen=True)
class RobotParams:
    """Knobs on the parameter table, for model-mismatch studies. Defaults reproduce the reference."""

    pelvis_mass_scale: float = 1.0
    """-. Scales the lumped pelvis + upper-body mass and inertia (64.89 kg). Default 1.
    Range [0.5, 2]: a mismatch of a factor two either way (32 to 130 kg of upper body), beyond any
    payload or CAD error; further the controller's nominal model is no model of the robot."""
    leg_mass_scale: float = 1.0
    """-. Scales every leg link's mass and inertia (12.19 kg a leg). Default 1. Range [0.5, 2]: a
    factor two either way, as the pelvis' scale."""
    pelvis_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """m. Added to the pelvis link's CoM (reference (0.147, 0.003, 0.150) in the pelvis frame).
    Default 0. Range [-0.2, 0.2]: every component; the feet stand 0.45 m ahead and behind and 0.22 m
    to the sides of the pelvis origin, so a CoM moved farther leaves the crawl's support
    triangles."""

    def is_nominal(self) -> bool:
        """True when every knob is at its default (the reference description)."""
        return self == RobotParams()

    def __post_init__(self) -> None:
        for name in ("pelvis_mass_scale", "leg_mass_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"robot.{name}: must be positive, got {getattr(self, name)}")


def joint_names() -> list[str]:
    """The 20 actuated joints in the project's order: leg 1..4, each JOINTS_PER_LEG."""
    return [f"{j}_{leg}" for leg in (1, 2, 3, 4) for j in JOINTS_PER_LEG]


AXES = ("x", "y", "z")
"""World-frame axes, the components of a 3-vector."""


def leg_labels() -> list[str]:
    """The legs as column labels (lower-case LEG_NAMES): lf, rf, lb, rb."""
    return [leg.lower() for leg in LEG_NAMES]


def joint_labels() -> list[str]:
    """The 20 actuated joints as column labels, in the order of `joint_names`: lf_hip_yaw, ...,
    rb_ankle_yaw (leg label, then the joint's name in the leg)."""
    return [f"{leg}_{joint}" for leg in leg_labels() for joint in JOINTS_PER_LEG]


def pitch_joint_labels() -> list[str]:
    """The 12 pitch joints as column labels (`joint_labels` at `pitch_joint_indices`)."""
    labels = joint_labels()
    return [labels[i] for i in pitch_joint_indices()]


def leg_axis_labels() -> list[str]:
    """Per-leg 3-vectors, leg by leg, as column labels: lf.x, lf.y, lf.z, rf.x, ..., rb.z."""
    return [f"{leg}.{axis}" for leg in leg_labels() for axis in AXES]


def pitch_joint_indices() -> list[int]:
    """Actuated indices of the 12 pitch joints (hip, knee, ankle pitch of each leg)."""
    return [leg * len(JOINTS_PER_LEG) + k for leg in range(4) for k in PITCH_IN_LEG]


def wheel_link_names() -> list[str]:
    return [f"wheel_{leg}" for leg in (1, 2, 3, 4)]


def _fmt(v: float) -> str:
    return repr(float(v))


def _vec(values) -> str:
    return " ".join(_fmt(v) for v in values)


def _mirror_vec(v, axis: int, sign: int):
    return tuple(x * sign if k == axis else x for k, x in enumerate(v))


def _mirror_inertia(inertia, axis: int, sign: int):
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    if sign > 0:
        return inertia
    # A reflection of one axis flips the products of inertia that involve it.
    if axis == 1:
        return (ixx, -ixy, ixz, iyy, -iyz, izz)
    if axis == 2:
        return (ixx, ixy, -ixz, iyy, -iyz, izz)
    return (ixx, -ixy, -ixz, iyy, iyz, izz)


def _inertial(mass: float, com, inertia, scale: float) -> str:
    i = [x * scale for x in inertia]
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_vec(com)}" rpy="0 0 0" />\n'
        f'      <mass value="{_fmt(mass * scale)}" />\n'
        f'      <inertia ixx="{_fmt(i[0])}" ixy="{_fmt(i[1])}" ixz="{_fmt(i[2])}" '
        f'iyy="{_fmt(i[3])}" iyz="{_fmt(i[4])}" izz="{_fmt(i[5])}" />\n'
        "    </inertial>\n"
    )


def write_urdf(params: RobotParams = RobotParams()) -> str:
    """The URDF text of CENTAURO's legs for `params`."""
    out = ['<?xml version="1.0" encoding="utf-8"?>', '<robot name="centauro_legs">',
           "  <!-- Written by vsloco.controller.robot_description from its parameter table. -->"]
    pelvis_com = tuple(c + d for c, d in zip(_PELVIS_COM, params.pelvis_com_offset))
    out.append('  <link name="pelvis">\n'
               + _inertial(_PELVIS_MASS, pelvis_com, _PELVIS_INERTIA, params.pelvis_mass_scale)
               + "  </link>")
    for leg in (1, 2, 3, 4):
        x_hip, side = _LEG_LAYOUT[leg]
        parent, parent_axis = "pelvis", 1
        for (lname, lat, mass, com, inertia), joint in zip(_LEFT_LEG_LINKS, _LEFT_LEG_JOINTS + (None,)):
            link = f"{lname}_{leg}"
            body = _inertial(mass, _mirror_vec(com, lat, side),
                             _mirror_inertia(inertia, lat, side), params.leg_mass_scale)
            if lname == "wheel":
                body += ("    <collision>\n      <origin xyz=\"0 0 0\" rpy=\"0 0 0\" />\n"
                         f"      <geometry>\n        <sphere radius=\"{_fmt(WHEEL_RADIUS)}\" />\n"
                         "      </geometry>\n    </collision>\n")
            out.append(f'  <link name="{link}">\n{body}  </link>')
            if joint is None:
                xyz, rpy = _WHEEL_JOINT
                out.append(f'  <joint name="j_wheel_{leg}" type="fixed">\n'
                           f'    <parent link="{parent}" />\n    <child link="{link}" />\n'
                           f'    <origin xyz="{_vec(_mirror_vec(xyz, parent_axis, side))}" rpy="{_vec(rpy)}" />\n'
                           "  </joint>")
            else:
                jname, xyz, rpy, axis_sign, mirror_axis, effort, vel = joint
                k = JOINTS_PER_LEG.index(jname)
                if xyz[0] is None:
                    xyz = (x_hip,) + xyz[1:]
                xyz = _mirror_vec(xyz, parent_axis, side)
                z = axis_sign * (side if mirror_axis else 1)
                lo, hi = _LIMITS[leg][k]
                out.append(
                    f'  <joint name="{jname}_{leg}" type="revolute">\n'
                    f'    <parent link="{parent}" />\n    <child link="{link}" />\n'
                    f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}" />\n'
                    f'    <axis xyz="0 0 {z}" />\n'
                    f'    <limit effort="{_fmt(effort)}" lower="{_fmt(lo)}" upper="{_fmt(hi)}" velocity="{_fmt(vel)}" />\n'
                    "  </joint>")
            parent, parent_axis = link, lat
    out.append("</robot>\n")
    return "\n".join(out)


SHIPPED_URDF = "centauro_legs.urdf"


def shipped_urdf_path() -> Path:
    """Path of the default description shipped with the package."""
    return Path(str(resources.files("vsloco.controller") / "robot" / SHIPPED_URDF))


def urdf_for(params: RobotParams | None) -> str:
    """The shipped text for default parameters, else a freshly written description."""
    if params is None or params == RobotParams():
        return shipped_urdf_path().read_text()
    return write_urdf(params)


if __name__ == "__main__":  # regenerate the shipped file: python -m vsloco.controller.robot_description
    shipped_urdf_path().write_text(write_urdf())
    print(shipped_urdf_path())
