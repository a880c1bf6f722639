"""Controller parameters (frozen dataclasses; the paper's values as defaults).

Every field says its unit, its default and where the value comes from. TOML files are read only
at the CLI boundary (`vsloco.studies`), which builds these dataclasses.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Collection, Mapping

def check_positive(name: str, values) -> None:
    """ValueError naming `name` unless every value (one, or a tuple) is > 0."""
    for v in (values if isinstance(values, tuple) else (values,)):
        if not v > 0:
            raise ValueError(f"{name}: must be positive, got {v}")


class Contradiction(ValueError):
    """A derived field given as input with another value than the one it is derived to."""


def derive_fields(params, prefix: str, sources: Mapping[str, tuple[Any, str]],
                  given: Collection[str] | None = None):
    """`params` with each field of `sources` ({field: (value, where it comes from)}) set to its
    value. A field given as input (its dotted key `prefix.field` in `given`; with `given` None,
    a field that differs from its class default) that disagrees is a contradiction: ValueError
    naming both keys. Set-up derives these values, so they are never silently overridden."""
    default = type(params)()
    for name, (value, where) in sources.items():
        mine = getattr(params, name)
        explicit = f"{prefix}.{name}" in given if given is not None else mine != getattr(default, name)
        if explicit and mine != value:
            hint = "set it there" if "." in where else "it is not an input"
            raise Contradiction(f"{prefix}.{name}: {mine!r} disagrees with {where} = {value!r} ({hint})")
    return dataclasses.replace(params, **{name: value for name, (value, _) in sources.items()})


def check_non_negative(name: str, values) -> None:
    """ValueError naming `name` unless every value (one, or a tuple) is >= 0."""
    for v in (values if isinstance(values, tuple) else (values,)):
        if not v >= 0:
            raise ValueError(f"{name}: must be non-negative, got {v}")


@dataclass(frozen=True)
class GainParams:
    """Joint impedance gains, Eq. 9. The pitch tuples hold one value per variable-stiffness joint of
    a leg (the robot file's `variable_stiffness`, on CENTAURO [hip pitch, knee pitch, ankle
    pitch]); the yaw tuples one per other joint of a leg, in leg order (on CENTAURO [hip yaw,
    ankle yaw]). Their lengths are checked against the robot (`sim.resolve`)."""

    kp_high: tuple[float, ...] = (2000.0, 2000.0, 1000.0)
    """Nm/rad. Fixed high stiffness of the pitch joints (Sec. 4.2.2.1). Default (2000, 2000, 1000).
    Range [0, 1e5]: fifty times the paper's high gain: 1 mrad of error then asks 100 Nm, a third of
    the peak torque."""
    kp_low: tuple[float, ...] = (600.0, 600.0, 300.0)
    """Nm/rad. Fixed low stiffness of the pitch joints (Sec. 4.2.2.2). Default (600, 600, 300).
    Range [0, 1e5]: as kp_high."""
    kd_pitch: tuple[float, ...] = (40.0, 40.0, 20.0)
    """Nms/rad. Damping of the pitch joints, constant in every mode (Sec. 4.1). Default (40, 40,
    20). Range [0, 1e3]: 25 times the paper's damping: at the joints' speeds (up to 8.8 rad/s) it
    saturates every joint."""
    kp_yaw: tuple[float, ...] = (1000.0, 50.0)
    """Nm/rad. Fixed stiffness of [hip yaw, ankle yaw]; the paper does not give them (our choice:
    hip yaw as stiff as the hip pitch half-way, ankle yaw soft, it carries almost no load).
    Default (1000, 50). Range [0, 1e5]: as kp_high."""
    kd_yaw: tuple[float, ...] = (20.0, 1.0)
    """Nms/rad. Damping of [hip yaw, ankle yaw]. Ankle yaw stays below 5 Nms/rad: explicit PD at a
    1 kHz step diverges above that (reference README, measured). Default (20, 1). Range [0, 1e3]: as
    kd_pitch."""

    def __post_init__(self) -> None:
        check_non_negative("gains.kp_high", self.kp_high)
        check_non_negative("gains.kp_low", self.kp_low)
        check_non_negative("gains.kd_pitch", self.kd_pitch)
        check_non_negative("gains.kp_yaw", self.kp_yaw)
        check_non_negative("gains.kd_yaw", self.kd_yaw)


STIFFNESS_TARGETS = ("absolute", "relative")
"""Choices of `CartesianStiffnessParams.target`."""


@dataclass(frozen=True)
class CartesianStiffnessParams:
    """Desired Cartesian z-stiffness pattern of Sec. 4.2.1 (Figure 7 A-D).

    The paper gives the pattern in N/m for CENTAURO (3e4 in stance, 1e4 late in a swing) and
    does not give the Cartesian stiffness its fixed high gains make. On this model's legs those
    gains make about 6.25e4 N/m at the nominal stance, so 3e4 lies between the low and the high
    gains, where the paper says variable tracks "roughly on the same scale" as high (Sec.
    4.2.2.1). `target` "relative" reads the pattern as fractions of this model's high-gain
    z-stiffness at the nominal stance (Eq. 19-20 at set-up, per leg): stance as stiff as the
    high gains, late swing a third of that (the paper's 1e4 : 3e4)."""

    kz_stance: float = 3.0e4
    """N/m. Desired z-stiffness of a leg except in the second half of its swing, with target
    "absolute" (Sec. 4.2.1). Default 3e4. Range [0, 1e7]: 160 times the high gains' z-stiffness at
    the nominal stance (6.25e4 N/m), above what gains within their range (50 times the high
    gains) make."""
    kz_late_swing: float = 1.0e4
    """N/m. Desired z-stiffness in the second half of a swing, with target "absolute" (Sec. 4.2.1).
    Default 1e4. Range [0, 1e7]: as kz_stance."""
    switch_period_s: float = 0.0
    """s. Period of a fast-switching target: every leg but the swing leg wants `switch_kz` in
    the second half of each period, so the stiffness QP keeps changing kp. A disturbance that
    makes stiffness variation inject energy (`vsloco study tank`), not the paper's pattern.
    0 turns it off. Default 0. Range [0, 3600]: within the longest run (`duration`)."""
    switch_kz: float = 1.0e4
    """N/m. The value the switching target alternates to from the pattern's (`switch_period_s`).
    Default 1e4 (kz_late_swing's). Range [0, 1e7]: as kz_stance."""
    target: str = "absolute"
    """How the pattern is given: "absolute" (kz_stance, kz_late_swing in N/m, the paper's numbers)
    or "relative" (kz_stance_ratio, kz_late_swing_ratio times the high gains' z-stiffness of each
    leg at the nominal stance). Default "absolute"."""
    kz_stance_ratio: float = 1.0
    """-. Stance target over the high gains' nominal z-stiffness, with target "relative" (the
    paper's claim that variable tracks like high). Default 1. Range [0, 10]: ten times the high
    gains' stiffness, far past what the joints' limits allow."""
    kz_late_swing_ratio: float = 1.0 / 3.0
    """-. Late-swing target over the high gains' nominal z-stiffness, with target "relative" (the
    paper's 1e4 / 3e4). Default 1/3. Range [0, 10]: as kz_stance_ratio."""

    def __post_init__(self) -> None:
        check_positive("cartesian_stiffness.kz_stance", self.kz_stance)
        check_positive("cartesian_stiffness.kz_late_swing", self.kz_late_swing)
        check_non_negative("cartesian_stiffness.switch_period_s", self.switch_period_s)
        check_positive("cartesian_stiffness.switch_kz", self.switch_kz)
        check_positive("cartesian_stiffness.kz_stance_ratio", self.kz_stance_ratio)
        check_positive("cartesian_stiffness.kz_late_swing_ratio", self.kz_late_swing_ratio)
        if self.target not in STIFFNESS_TARGETS:
            raise ValueError(f"cartesian_stiffness.target: must be one of {', '.join(STIFFNESS_TARGETS)}, "
                             f"got {self.target!r}")


@dataclass(frozen=True)
class EstimatorParams:
    """Contact-force estimation, Eq. 10 (Sec. 2.4)."""

    cutoff_hz: float = 20.0
    """Hz. First-order low-pass cut-off on the estimated forces (Sec. 2.4). Default 20.
    Range [0.1, 5000]: a filter slower than 0.1 Hz (1.6 s) lags a whole swing; it must also lie
    below half the estimator rate (at most 10 kHz)."""
    f_up: float = 50.0
    """N. Vertical force above which a swing foot is in contact (Sec. 2.1.1, Table 2). Default 50.
    Range [0, 2000]: no foot carries more than the robot's weight (1115 N) in a crawl."""

    def __post_init__(self) -> None:
        check_positive("estimator.cutoff_hz", self.cutoff_hz)
        check_positive("estimator.f_up", self.f_up)


@dataclass(frozen=True)
class ControllerParams:
    """Everything the 200 Hz controller needs that is not a formulation's own parameter."""

    gains: GainParams = field(default_factory=GainParams)
    cartesian_stiffness: CartesianStiffnessParams = field(default_factory=CartesianStiffnessParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    control_dt: float = 0.005
    """s. Servo period of the controller, Delta T in Table 2 (200 Hz, Sec. 2.2). Default 0.005.
    Range [1e-4, 0.1]: 1 / sim.control_rate_hz, whose range is [10, 10000] Hz."""
    stand_height: float = 0.74
    """m. Nominal pelvis height of the bent-knee stance (our choice: the straight-leg height is
    0.934 m): on the steps a back foot still on the ground, 0.6 m behind the CoM while the front
    feet stand 10 cm higher, needs the knee's range that a higher stance uses up. Default 0.74
    (CENTAURO's; a robot file sets its robot's). Range [0.05, 3]: from a robot a tenth of Solo-12's
    size (0.23 m) to three times CENTAURO's; the stance itself checks that the legs reach it."""

    stance_foot_x: float = 0.45
    """m. Contact points' |x| from the pelvis origin in the nominal stance (our choice: 20 cm
    ahead of the front hips and behind the back hips. CENTAURO has no hip roll: the body moves
    sideways over fixed feet only by turning the hip yaws, and a shift of d needs a yaw of about
    atan(d / 0.2 m) here; with the feet right under the hips it cannot move sideways at all).
    Default 0.45. Range [0, 0.7]: feet within the legs' reach ahead of the front hips and behind the
    back hips (hip yaw axes at 0.25 m, hip pitch to wheel centre about 0.8 m)."""
    stance_foot_y: float = 0.2224
    """m. Contact points' |y| in the nominal stance: in each leg's pitch plane at zero hip yaw
    (reference description). Default 0.2224. Range [0.1, 0.5]: feet within the legs' sideways reach
    around the hips at 0.125 m."""

    def stance_feet_xy(self):
        x, y = self.stance_foot_x, self.stance_foot_y
        return ((x, y), (x, -y), (-x, y), (-x, -y))

    def __post_init__(self) -> None:
        check_positive("controller.control_dt", self.control_dt)
        check_positive("controller.stance_foot_x", self.stance_foot_x)
        check_positive("controller.stance_foot_y", self.stance_foot_y)
        check_positive("controller.stand_height", self.stand_height)
