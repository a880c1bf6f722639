"""Cartesian motion planner of a blind quasi-static crawl (Sec. 2.1, 2.1.1, Figure 3).

Finite state machine per swing: ALL_STANCE (t_a) -> SWING (t_s) -> [CONTACT_SEARCH] -> ALL_STANCE
for the next leg, swing order LF, RB, RF, LB. Time-driven transitions, plus contact-driven ones
(touchdown adaptation, Sec. 2.1.1):

- early touchdown: a contact during the landing half of the swing truncates the swing at once;
  the foot stays where it touched and the FSM moves to ALL_STANCE;
- late touchdown: no contact after t_s, the foot keeps descending at constant speed
  (CONTACT_SEARCH) until contact.

Step-up reflex (our addition, `step_up_reflex`): a blind round wheel aimed within a wheel
radius behind a riser lands on the riser's edge, where it either rolls off or carries no load.
An early touchdown more than `step_up_height` above the lift-off height says that the ground
rises somewhere under the wheel, so the foot is placed once more: it lifts by `step_up_lift`,
moves `step_up_advance` (at least a wheel radius) forward and lands again, with the same
touchdown rules. On a genuine tread this only moves the foothold a few centimetres; on an edge
it puts the wheel on the tread. The first contact is kept as a touchdown of kind "step-up" (its
impact counts) but does not end the step.

Corner reflex (our addition, `corner_reflex`): a blind wheel whose centre passes the edge of a
step down touches the corner, a centimetre or two below the tread, which looks like an ordinary
late touchdown; loaded, it rolls off later. A late touchdown between `corner_drop_min` and
`corner_drop_max` below the planned height is taken for a corner: the foot lifts by `corner_lift`,
moves `corner_advance` (at least a wheel radius) forward and the search goes on from there, once
per step (on a genuine low tread this moves the foothold a few centimetres). With
`corner_reflex_early` an early or nominal touchdown in that band is taken for a corner as well: a
wheel landing about 2 cm past the edge touches the corner within its swing, a few millimetres
below the tread. A late touchdown's search stops at `search_depth` below the planned foothold (the
leg's reach).

Stance footholds (our addition, `foothold_tracking`, `vsloco.controller.footholds`): a stance foot
that moved (rolled off a corner, sank) gets its measured position as foothold once it has settled
under load, a stance foot without contact searches down, and a swing waits for settled supports.

The MPC's horizon takes the swing foot to land `search_hold` from now at the earliest (our
addition), so the plan does not move the CoM toward the next support triangle ahead of a touchdown
that may come late.

Support guard (our addition, `support_guard`): a swing does not start while one of the three
feet that are to hold the robot shows no contact (the all-stance phase waits, at most
`support_wait`), and a swing in its first half is aborted when one of them loses its contact for
`support_loss_time`: the swing foot then comes straight down at `abort_speed` until it touches
(a touchdown of kind "abort"), so the robot stands on three feet again. With `lift_guard` the
all-stance phase also waits (within the same `support_wait`) until the measured CoM lies at least
`lift_com_margin` inside the triangle of the three support feet's measured positions: a foot lifted
while the CoM lagged its plan outside that triangle tipped the robot onto a diagonal pair.

On every touchdown the planner takes the measured foot position as the new foothold (it re-syncs
its internal model with the measured configuration) and the next MPC solve replans from there.
Without adaptation the planner ignores contact signals and goes from SWING to ALL_STANCE after
t_s, with the foothold it planned (Sec. 4.2.2.3).

The planner does not know the terrain: footholds are planned at the lift-off height, as if the
ground continued flat. In the horizontal plane a foothold is planned relative to the current
centroid of the four feet, c + n_i + (5/8) L e_x with n_i the foot's offset in the initial
stance and L the step length: in steady state every swing still moves its foot by L, and each
foot spends its stance between 3/8 L ahead of and 3/8 L behind its nominal place, so a body that
lags or drifts sideways pulls the next footholds with it instead of stretching a leg. The swing
foot follows two quintic segments in z (lift to the apex, land), with a quintic in x and y that
starts once the fraction `lift_first` of the swing has passed.

The crawl ends (DONE) at the end of an all-stance phase once `goal_x` is reached, by the base
when the controller passes its x to `step` (the walk does), else by the feet's mean x.

The CoM reference comes from the jerk MPC (Eq. 1); this module builds its inputs from the gait
schedule (support polygons and references for every step of the horizon) and evaluates its
solution between planner ticks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsloco.controller.footholds import StanceFootholds

SWING_ORDER = (0, 3, 1, 2)
"""LF, RB, RF, LB (Sec. 2.1) as leg indices (LF 0, RF 1, LB 2, RB 3)."""

ALL_STANCE, SWING, CONTACT_SEARCH, DONE = 0, 1, 2, 3
LEAD = 5.0 / 8.0
"""Fraction of a step length a foot lands ahead of its nominal place (see the module doc)."""
STEP_UP_LIFT_FIRST, STEP_UP_LAND_VERTICAL = 0.35, 0.35
"""Shape of a step-up reflex's swing: the foot moves forward only between 35% and 65% of it,
near its apex, so it passes over the edge and comes down onto the tread."""
PHASE_NAMES = {ALL_STANCE: "all-stance", SWING: "swing", CONTACT_SEARCH: "contact search", DONE: "done"}


@dataclass(frozen=True)
class PlannerParams:
    """The crawl's timing and geometry. The paper gives no values; ours are documented choices."""

    t_all_stance: float = 0.8
    """s. All-stance phase t_a (Figure 3); CoM shifts into the next support triangle. Default 0.8.
    Range [0, 10]: a crawl cycle of four phases then lasts at most a minute or so; longer phases
    make the MPC's horizon (a cycle) too long to solve."""
    t_swing: float = 1.0
    """s. Nominal swing duration t_s (Figure 3). Default 1.0. Range [0, 10]: as t_all_stance."""
    step_length: float = 0.20
    """m. Forward displacement of a foot per swing (and of the body per crawl cycle). Default 0.20
    (on the steps terrain 0.15 m steps left the front wheels landing on the first riser's edge).
    Range [0, 0.5]: the feet stand 0.9 m apart fore and aft, so a longer step puts a back foot
    past its front neighbour's place."""
    swing_apex: float = 0.12
    """m. Apex of the swing above the lift-off height; clears a 6 cm riser. Default 0.12.
    Range [0, 0.3]: two and a half times the default, five times the 6 cm riser it clears; a
    higher lift folds the swing leg up against the body (stance height 0.74 m)."""
    min_advance: float = 0.0
    """-. Fraction of a step length a foot advances at least, whatever the centroid rule says
    (a body held back by an unseen riser otherwise shortens the steps of the feet against it).
    Default 0. Range [0, 2]: a fraction of a step length."""
    lift_first: float = 0.45
    """-. Fraction of the swing spent lifting before the foot moves forward: by then the reference
    is 11.7 cm up and the lagging real foot still above a 6 cm riser that a wheel (radius 7.8 cm)
    might otherwise hit. Default 0.45. Range [0, 0.5]: a fraction of a swing (below 0.5: checked at
    construction)."""
    search_speed: float = 0.05
    """m/s. Descent speed of a foot searching for a late contact (Sec. 2.1.1). Default 0.05.
    Range [0, 1]: a foot searching the ground faster than 1 m/s lands as an impact."""
    contact_window: float = 0.5
    """-. Fraction of the swing after which a contact counts as a touchdown (the landing
    segment): before it, the lifting foot's filtered force estimate is still decaying. Default 0.5.
    Range [0, 1]: a fraction of a swing (below 1: checked at construction)."""
    polygon_margin: float = 0.04
    """m. Safety margin of the ZMP inside each support polygon (Eq. 1a). Default 0.04.
    Range [0, 0.2]: a support triangle of feet 0.9 m by 0.44 m apart has an inscribed circle of
    0.17 m radius, so no ZMP region is left inside a larger margin."""
    com_anchor_radius: float = 1e9
    """m. The jerk MPC's initial CoM position is the reference's, pulled back to within this
    distance of the measured CoM when they diverge (our addition, `vsloco.controller.com_plan`).
    Default 1e9: off, the paper's plan from its own reference state. Measured (the robust-crawl
    round): at 0.03 the built-in steps walk fell at 30.6 s in variable mode and stalled in high
    mode (`vsloco study paper`), while off all three modes climb them. Range [0.001, 1e9]: 1e9
    is off (farther than any walk goes)."""
    step_up_reflex: bool = True
    """Place the foot once more after an early touchdown above the lift-off height (see the
    module doc). Default true; off, the FSM is the paper's."""
    step_up_height: float = 0.015
    """m. Height above the lift-off height of an early touchdown that triggers the step-up
    reflex. Default 0.015 (touchdowns on flat ground stay within 5 mm). Range [0, 0.2]: higher than
    the riser a step clears (swing_apex at most 0.3 m)."""
    step_up_lift: float = 0.08
    """m. Apex of the reflex's swing above the contact point. Default 0.08 (a wheel on an edge
    sits at most a wheel radius, 0.078 m, below the tread, and the foot lags its reference).
    Range [0, 0.3]: as swing_apex."""
    step_up_advance: float = 0.12
    """m. Forward move of the reflex's swing; at least the wheel radius (0.078 m). Default 0.12:
    at 0.08 a hind wheel that touched the riser ended 4 to 5 cm past the edge, and when the front
    legs then stepped down the next riser, stance forces rolled it back off the edge (variable
    mode fell so on 3 terrains of the default population, seed 0); at 0.12 it stands a wheel
    radius past it (variable 18 of 20 instead of 16, high 20 instead of 19). Range [0, 0.5]: as
    step_length."""
    step_up_max: int = 1
    """-. Reflexes at most per step: each one extends the swing (a second one would measure the
    height from the first one's contact, not from the lift-off). Default 1. Range [1, 10]: each
    reflex extends the swing by step_up_time; ten are a swing longer than any crawl cycle."""
    step_up_time: float = 0.6
    """s. Duration of the reflex's swing. Default 0.6. Range [0, 10]: as t_swing."""
    corner_reflex: bool = True
    """Place the foot once more after a late touchdown (and, with corner_reflex_early, an early one)
    a little below the lift-off height, the mark of a wheel on the corner of a step down (our
    addition, see the module doc). Default true."""
    corner_reflex_early: bool = True
    """Apply the corner reflex to early and nominal touchdowns too, not only to late ones (our
    addition, see the module doc): a wheel whose centre lands 1.8 to 2.4 cm past the edge of a step
    down touches the corner 4 to 5 mm below the tread, within the swing, and rolls off once loaded.
    Default true; off, only a late touchdown can be taken for a corner."""
    corner_drop_min: float = 0.0035
    """m. Least drop below the lift-off height of a touchdown that triggers the corner reflex.
    Default 0.0035: over the default population (seed 0, high mode) 99% of the early touchdowns
    on flat ground lay within 3.3 mm of the planned height, while wheels 1.8 to 2.4 cm past a step
    down's edge touched its corner 4.1 to 4.9 mm below it (0.005, the earlier default, missed
    them all). Range [0, 0.1]: below corner_drop_max."""
    corner_drop_max: float = 0.045
    """m. Largest drop of a touchdown taken for a corner. A wheel of radius r (7.8 cm) whose
    centre lies d past an edge touches it r - sqrt(r^2 - d^2) below the tread: 2.2 cm at
    d = 5.4 cm, 3.1 cm at 6.2 cm, 4.5 cm at 7.1 cm. Default 0.045 (0.03 before 2026-12-22: in
    the step-height study on that code a hind wheel 6.2 cm past a 10 cm step down's edge touched
    the corner 3.1 cm down, was taken for a foothold and rolled off later; with 0.045 high
    crossed 5/5 down at 2 to 12 cm). A genuine tread within the band costs one more placement
    of the foot. Range [0, 0.1]: a wheel radius (0.078 m) is the deepest a corner can sit below
    the wheel's lowest point."""
    corner_lift: float = 0.03
    """m. Lift of the corner reflex's swing above the contact: the wheel, past the edge, only has
    to leave the corner. Default 0.03. Range [0, 0.3]: as swing_apex."""
    corner_advance: float = 0.08
    """m. Forward move of the corner reflex's swing; at least the wheel radius (0.078 m), so the
    wheel clears the corner. Default 0.08. Range [0, 0.5]: as step_length."""
    search_hold: float = 1.0
    """s. The MPC's horizon takes the swing foot to land this long from now at the earliest (in
    a swing's late part and in a contact search), so the plan keeps the CoM over the three feet
    on the ground until the foot is down, instead of moving it toward the next support triangle
    ahead of a touchdown that may come late (our addition). A reflex or a late touchdown that
    extends a swing otherwise finds the CoM already moving across the support's edge, and the
    unstable LIP (time constant 0.26 s) can then only be caught by a lunge. 0 gives the nominal
    schedule. Default 1.0, one nominal swing: the plan never moves the CoM toward the next
    triangle while a foot is up, and crosses over in the all-stance phase. Measured over the
    default population (seed 0, 20 terrains, high and variable, the robust-crawl code): at 0.5
    high succeeded on 8 and variable on 6; at 1.0 on 12 and 11; at 1.5 variable on 2 (high
    stopped after 1 of 5), the CoM then held back so long that the crawl stalls and falls.
    Range [0, 10]: as t_swing."""
    search_depth: float = 0.25
    """m. Deepest a late touchdown's search goes below the planned foothold (the leg's reach
    below the nominal stance with the knee bent); the reference stops there. Default 0.25.
    Range [0, 1]: longer than the legs."""
    support_guard: bool = True
    """Wait for, and abort swings on, support feet without contact (module doc). Default true."""
    support_wait: float = 1.0
    """s. Longest extension of an all-stance phase by the support guard. Default 1.0. Range [0, 10]:
    as t_all_stance."""
    lift_guard: bool = True
    """Also wait, within support_wait, for the measured CoM to lie lift_com_margin inside the
    triangle of the three support feet (module doc; our addition, needs the measured CoM in `step`).
    Default true. Measured with force_qp.tangential_reg = 1e-4 (population seeds 0 and 1, high and
    variable): without the guard variable's two falls at seed 1 (terrains 3 and 15) began with a
    foot lifted while the CoM lay 2.0 and 2.2 cm outside that triangle, and 1.4 to 1.8% of
    variable's lifts (0 to 0.4% of high's) came with the CoM less than 1 cm inside; with it high
    and variable succeeded on 20 of 20 at both seeds (from 19 and 20 at seed 0, 20 and 18 at
    seed 1), and no all-stance phase lasted longer than 1.22 s (1.8 s without). An earlier round's
    guard at 3 cm, on the code of that round, did not help (docs/controller.md)."""
    lift_com_margin: float = 0.01
    """m. Least distance of the measured CoM inside the support triangle before a foot lifts, with
    lift_guard. Default 0.01 (see lift_guard). Range [-0.2, 0.2]: a negative margin lets the CoM
    lie that far outside."""
    support_loss_time: float = 0.4
    """s. A support foot without contact this long aborts a swing in its first half (and a stance
    foot without contact this long starts its search, `vsloco.controller.footholds`). Default 0.4.
    At 0.1 (the earlier default) a support wheel whose contact flickered for a moment while the
    load moved aborted the swing; the aborted foot came straight back down where it lifted, the
    other legs stepped on, and astride a step down the gait spread until the legs were at their
    reach: over the default population (seed 0) high stalled to the 150 s limit on 4 terrains with
    38 to 59 aborted swings each and succeeded on 13 of 20. At 0.4, high succeeded on 17 and no
    run aborted more than one swing (variable 15 instead of 17; with the corner reflex on early
    touchdowns and step_up_advance 0.12, high 20 and variable 18). Range [0, 10]: as t_swing."""
    abort_speed: float = 0.15
    """m/s. Descent speed of an aborted swing's foot. Default 0.15. Range [0, 1]: as
    search_speed."""
    touchdown_adaptation: bool = True
    """Early/late touchdown adaptation on (Sec. 2.1.1) or off (Sec. 4.2.2.3). Default true."""
    foothold_tracking: bool = True
    """Stance footholds follow settled feet, a stance foot without contact searches downward, and
    a swing waits for settled supports (our addition, `vsloco.controller.footholds`). Default
    true; off (or without touchdown adaptation), footholds change only at touchdowns, as in the
    paper."""
    foothold_drift: float = 0.015
    """m. A settled stance foot this far from its foothold gets a new foothold. Default 0.015:
    above the few millimetres a loaded wheel moves on flat ground, below the 2 to 7 cm of a wheel
    that rolled off a step's corner. Range [0.001, 0.5]: as step_length."""
    settle_time: float = 0.15
    """s. Time a stance foot with contact must stay still (within 5 mm) to count as settled.
    Default 0.15 (a landing's transient is over within about 0.1 s). Range [0, 10]: as
    t_all_stance."""
    stance_search_depth: float = 0.15
    """m. Deepest a stance foot without contact searches below its foothold. Default 0.15: about
    the depth the legs reach below the nominal stance with the knee kept bent. Range [0, 1]:
    longer than the legs."""

    def __post_init__(self) -> None:
        for name in ("t_all_stance", "t_swing", "step_length", "swing_apex", "search_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"planner.{name}: must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.min_advance <= 2.0:
            raise ValueError(f"planner.min_advance: must be in [0, 2], got {self.min_advance}")
        if not 0.0 <= self.lift_first < 0.5:
            raise ValueError(f"planner.lift_first: must be in [0, 0.5), got {self.lift_first}")
        if not 0.0 <= self.contact_window < 1.0:
            raise ValueError(f"planner.contact_window: must be in [0, 1), got {self.contact_window}")
        for name in ("step_up_height", "step_up_lift", "step_up_advance", "step_up_time", "step_up_max",
                     "support_wait", "support_loss_time", "abort_speed", "foothold_drift", "settle_time",
                     "stance_search_depth", "corner_drop_min", "corner_drop_max", "corner_lift",
                     "corner_advance", "search_depth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"planner.{name}: must be positive, got {getattr(self, name)}")
        if not self.corner_drop_min < self.corner_drop_max:
            raise ValueError(f"planner.corner_drop_min: must be below corner_drop_max ({self.corner_drop_max}), "
                             f"got {self.corner_drop_min}")
        if not self.com_anchor_radius > 0:
            raise ValueError(f"planner.com_anchor_radius: must be positive, got {self.com_anchor_radius}")
        if self.search_hold < 0:
            raise ValueError(f"planner.search_hold: must be non-negative, got {self.search_hold}")
        if self.polygon_margin < 0:
            raise ValueError(f"planner.polygon_margin: must be non-negative, got {self.polygon_margin}")
        if not (math.isfinite(self.lift_com_margin) and -0.2 <= self.lift_com_margin <= 0.2):
            raise ValueError(f"planner.lift_com_margin: must be in [-0.2, 0.2], got {self.lift_com_margin}")


def quintic(s: float) -> tuple[float, float]:
    """Minimum-jerk blend on [0, 1]: value and derivative w.r.t. s (zero vel/acc at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def swing_reference(p0: np.ndarray, p1: np.ndarray, apex: float, t_s: float, tau: float,
                    lift_first: float = 0.0, land_vertical: float = 0.0):
    """Foot position and velocity at time `tau` into a swing from p0 to p1 (Sec. 2.1): z in two
    quintic segments (lift to the apex, land); x and y in one quintic that starts after the
    fraction `lift_first` of the swing (the foot rises before it moves toward an unseen riser) and
    ends the fraction `land_vertical` before the swing's end (the foot then only descends)."""
    span = t_s * (1.0 - lift_first - land_vertical)
    b, db = quintic((tau - lift_first * t_s) / span)
    pos = p0 + (p1 - p0) * b
    vel = (p1 - p0) * db / span
    half = t_s / 2
    z_top = max(p0[2], p1[2]) + apex
    if tau < half:
        bz, dbz = quintic(tau / half)
        pos[2] = p0[2] + (z_top - p0[2]) * bz
        vel[2] = (z_top - p0[2]) * dbz / half
    else:
        bz, dbz = quintic((tau - half) / half)
        pos[2] = z_top + (p1[2] - z_top) * bz
        vel[2] = (p1[2] - z_top) * dbz / half
    return pos, vel


def convex_halfplanes(points: np.ndarray, k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes a . p <= b (k_max rows, unused rows padded 0 . p <= 1) of the convex hull of
    2-D points (3 or 4 feet in a crawl, convex by construction)."""
    c = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0]))
    pts = points[order]
    A = np.zeros((k_max, 2))
    b = np.ones(k_max)
    for r in range(len(pts)):
        p, q = pts[r], pts[(r + 1) % len(pts)]
        n = np.array([q[1] - p[1], p[0] - q[0]])  # outward normal of a counter-clockwise edge
        n /= np.linalg.norm(n)
        A[r], b[r] = n, n @ p
    return A, b


def com_margin(support_xy: np.ndarray, com_xy: np.ndarray) -> float:
    """m. Distance of the point com_xy inside the convex hull of support_xy (negative outside:
    minus the largest excess over an edge's half-plane)."""
    A, b = convex_halfplanes(np.asarray(support_xy, float), len(support_xy))
    return float(-(A @ np.asarray(com_xy, float)[:2] - b).max())


class CrawlPlanner:
    """The FSM and its references. `feet` are the planner's footholds (world, contact points)."""

    def __init__(self, params: PlannerParams, feet: np.ndarray, goal_x: float) -> None:
        self.p = params
        self.feet = np.array(feet, dtype=float)
        self.offsets = self.feet[:, :2] - self.feet[:, :2].mean(axis=0)
        self.goal_x = goal_x
        """m. The crawl stops (DONE) at the end of an all-stance phase once this x is reached: by
        the base when `step` is given the base's x, else by the feet's mean x."""
        self._lag = 0.0  # feet's mean x minus the base's x, when the base's x is given
        self.phase = ALL_STANCE
        self.phase_t0 = 0.0
        self.order_index = 0
        self.swing_leg = -1
        self.swing_p0 = np.zeros(3)
        self.swing_p1 = np.zeros(3)
        self.touchdowns: list[dict] = []
        self.aborts: list[dict] = []
        """Swings aborted by the support guard: t, leg."""
        self._aborted = False  # the current contact search ends an aborted swing (faster descent)
        self.contact_mask = np.ones(4, dtype=bool)
        self._swing_shape = (params.swing_apex, params.t_swing, params.lift_first, 0.0)
        """This swing's apex, duration, lift_first and land_vertical (see swing_reference)."""
        self._replacing = 0  # step-up reflexes so far in this step
        self._cornered = False  # a corner reflex in this step already
        self._lost_since = None  # when a support foot lost its contact in this swing
        self.stance = StanceFootholds(params, self.feet)
        """The stance footholds' tracking (`vsloco.controller.footholds`)."""
        self._t_prev: float | None = None

    # -- gait schedule ----------------------------------------------------------------------
    @property
    def next_leg(self) -> int:
        return SWING_ORDER[self.order_index % 4]

    def foothold_xy(self, feet_xy: np.ndarray, leg: int) -> np.ndarray:
        """Planned landing point (x, y) of `leg` given the current footholds (see module doc)."""
        return feet_xy.mean(axis=0) + self.offsets[leg] + np.array([LEAD * self.p.step_length, 0.0])

    def _target(self, leg: int, p0: np.ndarray) -> np.ndarray:
        p1 = p0.copy()
        p1[:2] = self.foothold_xy(self.feet[:, :2], leg)
        p1[0] = max(p1[0], p0[0] + self.p.min_advance * self.p.step_length)
        return p1

    def done(self) -> bool:
        return self.phase == DONE

    def step(self, t: float, contact: np.ndarray, measured_feet: np.ndarray,
             base_x: float | None = None, com_xy: np.ndarray | None = None) -> None:
        """Advance the FSM at time t with the contact flags (per foot) from the estimator and,
        optionally, the measured base x (the goal then applies to the base) and the measured
        CoM's x, y (for the lift guard; without it the guard does not apply)."""
        p = self.p
        if base_x is not None:
            x = self.feet[:, 0].tolist()  # numpy's mean of four, in floats (its sum starts from +0.0)
            self._lag = (0.0 + x[0] + x[1] + x[2] + x[3]) / 4 - base_x
        tracking = p.touchdown_adaptation and p.foothold_tracking
        if tracking and self.phase != DONE:
            dt = 0.0 if self._t_prev is None else t - self._t_prev
            self.stance.update(t, dt, contact, measured_feet, self.swing_leg)
        self._t_prev = t
        tau = t - self.phase_t0
        if self.phase == ALL_STANCE and tau >= p.t_all_stance:
            self._all_stance_step(t, tau, contact, tracking, measured_feet, com_xy)
        elif self.phase == SWING:
            self._swing_step(t, tau, contact, measured_feet)
        elif self.phase == CONTACT_SEARCH and contact[self.swing_leg]:
            leg, foot = self.swing_leg, measured_feet[self.swing_leg]
            if not self._aborted and self._corner_drop(foot):
                self._corner(t, leg, foot)
            else:
                self._touchdown(t, leg, foot, "abort" if self._aborted else "late")

    def _all_stance_step(self, t: float, tau: float, contact: np.ndarray, tracking: bool,
                         measured_feet: np.ndarray, com_xy: np.ndarray | None) -> None:
        """The end of an all-stance phase: done at the goal, else the next swing once its
        support feet are in contact (and settled, with foothold tracking) and, with the lift
        guard, the CoM is inside their triangle, or after waiting."""
        p = self.p
        if self.feet[:, 0].mean() - self._lag + 1e-9 >= self.goal_x:
            self.phase = DONE
            return
        leg = self.next_leg
        support = [i for i in range(4) if i != leg]
        waiting = p.touchdown_adaptation and tau < p.t_all_stance + p.support_wait
        if waiting and ((p.support_guard and not all(contact[support]))
                        or (tracking and not self.stance.ready(support, t, contact))
                        or (p.lift_guard and com_xy is not None
                            and com_margin(measured_feet[support, :2], com_xy) < p.lift_com_margin)):
            return  # wait for the support feet (in contact, settled) and the CoM over them
        self._lost_since, self._aborted = None, False
        self.swing_leg = leg
        self.swing_p0 = self.feet[leg].copy()
        self.swing_p1 = self._target(leg, self.swing_p0)
        self._swing_shape, self._replacing = (p.swing_apex, p.t_swing, p.lift_first, 0.0), 0
        self._cornered = False
        self.phase, self.phase_t0 = SWING, t
        self.contact_mask = np.ones(4, dtype=bool)
        self.contact_mask[leg] = False

    def _swing_step(self, t: float, tau: float, contact: np.ndarray, measured_feet: np.ndarray) -> None:
        """A swing: the support guard, early touchdowns and step-up reflexes, the late search."""
        p = self.p
        leg = self.swing_leg
        t_s = self._swing_shape[1]
        if p.touchdown_adaptation and p.support_guard and tau < 0.5 * t_s:
            if all(contact[i] for i in range(4) if i != leg):
                self._lost_since = None
            elif self._lost_since is None:
                self._lost_since = t
            elif t - self._lost_since >= p.support_loss_time - 1e-9:
                self._abort(t)
                return
        if p.touchdown_adaptation and tau >= p.contact_window * t_s and contact[leg]:
            foot = measured_feet[leg]
            if (p.step_up_reflex and self._replacing < p.step_up_max and tau < t_s
                    and foot[2] - self.swing_p0[2] > p.step_up_height):
                self._step_up(t, leg, foot)
            elif p.corner_reflex_early and self._corner_drop(foot):
                self._corner(t, leg, foot)
            else:
                self._touchdown(t, leg, foot, "early" if tau < t_s else "nominal")
        elif tau >= t_s:
            if p.touchdown_adaptation:
                self.phase, self.phase_t0 = CONTACT_SEARCH, t
            else:
                self._touchdown(t, leg, self.swing_p1, "blind")

    def _corner_drop(self, foot: np.ndarray) -> bool:
        """A touchdown at `foot` is taken for a step-down corner (module doc): the corner reflex
        is on and not used yet in this step, and the contact lies between corner_drop_min and
        corner_drop_max below the planned foothold."""
        p = self.p
        drop = self.swing_p1[2] - foot[2]
        return p.corner_reflex and not self._cornered and p.corner_drop_min < drop < p.corner_drop_max

    def _corner(self, t: float, leg: int, foot: np.ndarray) -> None:
        """The corner reflex (module doc): a short swing from the contact, up a little and
        forward past the corner, then the contact search goes on from there."""
        p = self.p
        self.touchdowns.append({"t": t, "leg": leg, "kind": "corner", "pos": np.array(foot)})
        self.swing_p0 = np.array(foot, dtype=float)
        self.swing_p1 = self.swing_p0 + np.array([p.corner_advance, 0.0, 0.0])
        self._swing_shape = (p.corner_lift, p.step_up_time, STEP_UP_LIFT_FIRST, STEP_UP_LAND_VERTICAL)
        self._cornered = True
        self.phase, self.phase_t0, self._lost_since = SWING, t, None

    def _abort(self, t: float) -> None:
        """Support guard (module doc): the swing foot comes straight down from where its
        reference is, faster than a contact search."""
        self.swing_p1 = self.feet_reference(t)[0][self.swing_leg].copy()
        self._aborted = True
        self.aborts.append({"t": t, "leg": self.swing_leg})
        self.phase, self.phase_t0 = CONTACT_SEARCH, t

    def _step_up(self, t: float, leg: int, foot: np.ndarray) -> None:
        """The step-up reflex (module doc): a short swing from the contact, forward and down."""
        p = self.p
        self.touchdowns.append({"t": t, "leg": leg, "kind": "step-up", "pos": np.array(foot)})
        self.swing_p0 = np.array(foot, dtype=float)
        self.swing_p1 = self.swing_p0 + np.array([p.step_up_advance, 0.0, 0.0])
        # over the edge at the apex first, then straight down onto the tread
        self._swing_shape = (p.step_up_lift, p.step_up_time, STEP_UP_LIFT_FIRST, STEP_UP_LAND_VERTICAL)
        self._replacing += 1
        self.phase_t0, self._lost_since = t, None  # the support guard starts over with this swing

    def _touchdown(self, t: float, leg: int, foothold: np.ndarray, kind: str) -> None:
        self.feet[leg] = foothold
        self.stance.restart(leg, t, self.feet[leg])
        self.touchdowns.append({"t": t, "leg": leg, "kind": kind, "pos": np.array(foothold)})
        self.order_index += 1
        self.phase, self.phase_t0 = ALL_STANCE, t
        self.swing_leg = -1
        self.contact_mask = np.ones(4, dtype=bool)

    # -- references at the control rate ---------------------------------------------------
    def feet_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """4x3 foot positions and velocities: stance feet stationary, the swing foot on its curve."""
        pos, vel = self.feet.copy(), np.zeros((4, 3))
        if self.phase == SWING:
            apex, t_s, lift_first, land_vertical = self._swing_shape
            pos[self.swing_leg], vel[self.swing_leg] = swing_reference(
                self.swing_p0, self.swing_p1, apex, t_s, t - self.phase_t0, lift_first, land_vertical)
        elif self.phase == CONTACT_SEARCH:
            speed = self.p.abort_speed if self._aborted else self.p.search_speed
            depth = speed * (t - self.phase_t0)
            if depth < self.p.search_depth:
                vel[self.swing_leg] = [0.0, 0.0, -speed]
            depth = min(depth, self.p.search_depth)  # the leg's reach: the reference stops
            pos[self.swing_leg] = self.swing_p1 - np.array([0.0, 0.0, depth])
        return pos, vel

    def swing_progress(self, t: float) -> float:
        """Fraction of the current swing elapsed (0 outside swings; >= 1 in contact search). A
        step-up reflex starts a new, shorter swing, so the progress starts over from 0."""
        if self.phase == SWING:
            return (t - self.phase_t0) / self._swing_shape[1]
        return 1.0 if self.phase == CONTACT_SEARCH else 0.0

    # -- MPC inputs -----------------------------------------------------------------------
    def horizon_support(self, t: float, dt: float, n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """For each MPC step k = 1..n: (support feet xy (m x 2), all feet xy (4 x 2), ZMP reference
        xy), by rolling the nominal schedule forward from the current phase (the current swing
        with its own duration, a step-up reflex's is shorter; future swings land as planned)."""
        p = self.p
        feet = self.feet[:, :2].copy()
        phase, t0, idx, leg = self.phase, self.phase_t0, self.order_index, self.swing_leg
        target = self.swing_p1[:2].copy() if leg >= 0 else None
        t_swing = self._swing_shape[1] if phase == SWING else p.t_swing  # a step-up swing is short
        if phase in (SWING, CONTACT_SEARCH):  # the foot lands search_hold from now at the
            t_swing = max(t_swing, t - t0 + p.search_hold)  # earliest: the CoM stays over the three
        out = []
        # Steps with the same footholds and the same leg up share one entry (made once);
        # `landed` counts the footholds' changes.
        entries: dict[tuple, tuple] = {}
        landed = 0
        for k in range(1, n + 1):
            tk = t + k * dt
            # Advance the nominal schedule up to tk.
            while True:
                if (phase == ALL_STANCE and tk - t0 >= p.t_all_stance
                        and feet[:, 0].mean() - self._lag < self.goal_x):
                    leg = SWING_ORDER[idx % 4]
                    target = self.foothold_xy(feet, leg)
                    phase, t0, t_swing = SWING, t0 + p.t_all_stance, p.t_swing
                elif phase in (SWING, CONTACT_SEARCH) and tk - t0 >= t_swing:
                    feet[leg] = target
                    landed += 1
                    idx += 1
                    phase, t0, leg = ALL_STANCE, max(t0 + t_swing, t), -1
                else:
                    break
            swinging = phase in (SWING, CONTACT_SEARCH)
            key = (landed, swinging, leg if swinging else SWING_ORDER[idx % 4])
            entry = entries.get(key)
            if entry is None:
                if swinging:
                    support = np.delete(feet, leg, axis=0)
                    entry = (support, feet.copy(), support.mean(axis=0))
                else:
                    # all four in contact, on this step's own footholds (a copy: later steps
                    # of the horizon move `feet`); the reference moves toward the next triangle
                    support_next = np.delete(feet, key[2], axis=0)
                    entry = (feet.copy(), feet.copy(), support_next.mean(axis=0))
                entries[key] = entry
            out.append(entry)
        return out
