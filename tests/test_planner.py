"""The crawl planner's state machine (Figure 3) and touchdown adaptation (Sec. 2.1.1)."""
import numpy as np
import pytest

from vsloco.controller.planner import (
    ALL_STANCE, CONTACT_SEARCH, DONE, SWING, SWING_ORDER, CrawlPlanner, PlannerParams,
    LEAD, com_margin, convex_halfplanes, quintic, swing_reference,
)

FEET = np.array([[0.25, 0.22, 0.0], [0.25, -0.22, 0.0], [-0.25, 0.22, 0.0], [-0.25, -0.22, 0.0]])
DT = 0.005


def run_until(planner, t, t_end, contact_fn, feet_fn=None):
    while t < t_end:
        feet = feet_fn(t) if feet_fn else planner.feet_reference(t)[0]
        planner.step(t, contact_fn(t), feet)
        t += DT
    return t


def nominal_contact(planner):
    """Contact flags of a flat world: the swing foot touches exactly at the nominal end of its swing."""
    def contact(t):
        c = np.ones(4, bool)
        if planner.phase == SWING and t - planner.phase_t0 < planner.p.t_swing:
            c[planner.swing_leg] = False
        return c
    return contact


def test_quintic_and_swing_curve_endpoints():
    assert quintic(0.0) == (0.0, 0.0) and quintic(1.0) == (1.0, 0.0)
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])
    start, v0 = swing_reference(p0, p1, 0.12, 1.0, 0.0)
    mid, _ = swing_reference(p0, p1, 0.12, 1.0, 0.5)
    end, v1 = swing_reference(p0, p1, 0.12, 1.0, 1.0)
    assert np.allclose(start, p0) and np.allclose(end, p1)
    assert np.allclose(v0, 0) and np.allclose(v1, 0)
    assert np.isclose(mid[2], 0.12) and mid[2] > 0.06  # clears a 6 cm riser


def test_swing_velocity_is_the_derivative_of_position():
    p0, p1 = np.array([0.1, 0.2, 0.0]), np.array([0.3, 0.2, 0.05])
    for lift_first, land in ((0.0, 0.0), (0.3, 0.0), (0.35, 0.35)):
        for tau in (0.1, 0.3, 0.45, 0.7, 0.9):
            h = 1e-6
            a, _ = swing_reference(p0, p1, 0.12, 1.0, tau - h, lift_first, land)
            b, _ = swing_reference(p0, p1, 0.12, 1.0, tau + h, lift_first, land)
            _, v = swing_reference(p0, p1, 0.12, 1.0, tau, lift_first, land)
            assert np.allclose((b - a) / (2 * h), v, atol=1e-5)


def test_swing_lifts_above_a_riser_before_moving_forward():
    p0, p1 = np.array([0.5, 0.2, 0.0]), np.array([0.65, 0.2, 0.0])
    for tau in np.linspace(0.0, 0.5, 51):  # the lifting half
        pos, _ = swing_reference(p0, p1, 0.12, 1.0, tau, lift_first=0.3)
        if pos[0] > p0[0] + 1e-9:  # once it moves forward it is higher than a 6 cm riser
            assert pos[2] > 0.06


def test_halfplanes_contain_the_centroid_and_exclude_far_points():
    tri = FEET[[1, 2, 3], :2]
    A, b = convex_halfplanes(tri, 4)
    assert np.all(A @ tri.mean(axis=0) < b)
    assert np.any(A @ np.array([0.5, 0.5]) > b)
    assert np.allclose(A[3], 0) and b[3] > 0  # padding row, always satisfied
    for p in tri:
        assert np.all(A @ p <= b + 1e-12)


def test_nominal_crawl_follows_the_swing_order_and_reaches_the_goal():
    p = PlannerParams()
    planner = CrawlPlanner(p, FEET, goal_x=0.2)
    contact = nominal_contact(planner)
    run_until(planner, 0.0, 30.0, contact)
    legs = [td["leg"] for td in planner.touchdowns]
    assert legs[:4] == list(SWING_ORDER)
    assert planner.phase == DONE
    assert planner.feet[:, 0].mean() >= 0.2


def test_early_touchdown_truncates_the_swing_at_the_contact():
    p = PlannerParams(step_up_reflex=False)  # the paper's rule
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    assert planner.phase == SWING and planner.swing_leg == SWING_ORDER[0]
    leg = planner.swing_leg
    step_top = 0.06  # an unknown step under the landing foot
    def feet(t):
        return planner.feet_reference(t)[0]
    def contact(t):
        c = np.ones(4, bool)
        pos = planner.feet_reference(t)[0][leg]
        c[leg] = t - planner.phase_t0 > 0.5 * p.t_swing and pos[2] <= step_top
        return c
    run_until(planner, t, t + p.t_swing, contact, feet)
    td = planner.touchdowns[0]
    assert td["kind"] == "early" and td["t"] < p.t_all_stance + p.t_swing
    assert abs(td["pos"][2] - step_top) < 0.01  # the foothold is where it touched
    assert planner.phase == ALL_STANCE


def test_late_touchdown_searches_downward_at_constant_speed():
    p = PlannerParams(corner_reflex=False)  # the paper's late touchdown (the reflex: below)
    planner, t, leg, _ = start_search(p)
    assert planner.phase == CONTACT_SEARCH
    pos, vel = planner.feet_reference(t)
    assert np.isclose(vel[leg, 2], -p.search_speed) and pos[leg, 2] < 0.0
    planner.step(t, np.ones(4, bool), pos)
    assert planner.touchdowns[-1]["kind"] == "late" and planner.phase == ALL_STANCE


def test_without_adaptation_contacts_are_ignored():
    p = PlannerParams(touchdown_adaptation=False)
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    t = run_until(planner, t, p.t_all_stance + 0.9 * p.t_swing, lambda t: np.ones(4, bool))
    assert planner.phase == SWING  # contact on the swing foot did not end the swing
    run_until(planner, t, p.t_all_stance + p.t_swing + 2 * DT, lambda t: np.zeros(4, bool))
    td = planner.touchdowns[0]
    assert td["kind"] == "blind"
    # The planned foothold, not a measured one: lift-off height, one step length ahead.
    assert np.allclose(td["pos"], FEET[td["leg"]] + np.array([LEAD * p.step_length, 0.0, 0.0]))


def test_steady_crawl_moves_every_foot_one_step_length_per_cycle():
    p = PlannerParams()
    planner = CrawlPlanner(p, FEET, goal_x=10.0)
    contact = nominal_contact(planner)
    run_until(planner, 0.0, 6 * 4 * (p.t_all_stance + p.t_swing + DT), contact)
    tds = planner.touchdowns
    assert len(tds) >= 20
    # From the initial stance the step lengths converge to L (the first steps are shorter).
    for a, b in zip(tds[12:], tds[16:]):
        assert b["leg"] == a["leg"]
        assert abs(b["pos"][0] - a["pos"][0] - p.step_length) < 0.01 * p.step_length
        assert abs(b["pos"][1] - a["pos"][1]) < 1e-3


def test_bad_planner_params_name_the_key():
    with pytest.raises(ValueError, match="planner.t_swing"):
        PlannerParams(t_swing=0.0)


def test_min_advance_keeps_a_stuck_foot_stepping():
    # Feet whose centroid does not move (a body held back) still get footholds L ahead of them.
    p = PlannerParams(min_advance=1.0)
    planner = CrawlPlanner(p, FEET, goal_x=10.0)
    planner.feet[0, 0] += 0.2  # the LF foot is already ahead of where the centroid rule would put it
    target = planner._target(0, planner.feet[0])
    assert target[0] >= planner.feet[0, 0] + p.step_length - 1e-12
    plain = CrawlPlanner(PlannerParams(), FEET, goal_x=10.0)
    plain.feet[0, 0] += 0.2
    assert plain._target(0, plain.feet[0])[0] < plain.feet[0, 0] + p.step_length


def test_step_up_reflex_places_the_foot_once_more_over_the_edge():
    p = PlannerParams()
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    leg = planner.swing_leg
    order = planner.order_index
    edge_z = 0.03  # a wheel caught on a riser's edge, below the 6 cm tread
    hits = []
    def contact(t):
        c = np.ones(4, bool)
        pos = planner.feet_reference(t)[0][leg]
        tau = t - planner.phase_t0
        c[leg] = tau > 0.5 * planner._swing_shape[1] and pos[2] <= (edge_z if not hits else 0.06)
        if c[leg] and planner.phase == SWING and not hits:
            hits.append(pos.copy())
        return c
    t = run_until(planner, t, t + 2 * p.t_swing, contact)
    kinds = [td["kind"] for td in planner.touchdowns]
    assert kinds == ["step-up", "early"]           # the first contact did not end the step
    first, second = planner.touchdowns
    assert second["t"] - first["t"] < p.step_up_time + 1e-9
    assert second["pos"][0] >= first["pos"][0] + p.step_up_advance - 1e-6
    assert abs(second["pos"][2] - 0.06) < 0.01    # landed on the tread
    assert planner.order_index == order + 1 and planner.phase == ALL_STANCE


def test_step_up_reflex_swing_passes_over_the_edge_at_its_apex():
    from vsloco.controller.planner import STEP_UP_LAND_VERTICAL, STEP_UP_LIFT_FIRST
    p = PlannerParams()
    p0 = np.array([0.5, 0.2, 0.03]); p1 = p0 + np.array([p.step_up_advance, 0.0, 0.0])
    for tau in np.linspace(0.0, p.step_up_time, 61):
        pos, _ = swing_reference(p0, p1, p.step_up_lift, p.step_up_time, tau,
                                 STEP_UP_LIFT_FIRST, STEP_UP_LAND_VERTICAL)
        if p0[0] + 1e-9 < pos[0] < p1[0] - 1e-9:   # while it moves forward it is near its apex
            assert pos[2] > p0[2] + 0.8 * p.step_up_lift


def test_no_step_up_reflex_on_flat_ground_or_without_adaptation():
    for params in (PlannerParams(), PlannerParams(touchdown_adaptation=False)):
        planner = CrawlPlanner(params, FEET, goal_x=0.2)
        run_until(planner, 0.0, 30.0, nominal_contact(planner))
        assert all(td["kind"] != "step-up" for td in planner.touchdowns)


def test_support_guard_waits_for_the_support_feet_before_a_swing():
    p = PlannerParams(foothold_tracking=False)  # the guard alone (tracking: tests below)
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    leg = SWING_ORDER[0]
    other = SWING_ORDER[1]
    missing = lambda t: np.array([i != other for i in range(4)])   # a support foot without contact
    t = run_until(planner, 0.0, p.t_all_stance + 0.5 * p.support_wait, missing)
    assert planner.phase == ALL_STANCE                              # held back
    t = run_until(planner, t, t + 2 * DT, lambda t: np.ones(4, bool))
    assert planner.phase == SWING and planner.swing_leg == leg      # goes once contact is back
    waited = CrawlPlanner(p, FEET, goal_x=5.0)
    run_until(waited, 0.0, p.t_all_stance + p.support_wait + 2 * DT, missing)
    assert waited.phase == SWING                                    # but never longer than support_wait


def test_support_guard_aborts_a_swing_when_a_support_foot_loses_contact():
    p = PlannerParams()
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    leg = planner.swing_leg
    lost = lambda t: np.array([i not in (leg, SWING_ORDER[1]) for i in range(4)])
    t = run_until(planner, t, t + p.support_loss_time + 3 * DT, lost)
    assert planner.phase == CONTACT_SEARCH and planner.aborts[0]["leg"] == leg
    _, vel = planner.feet_reference(t)
    assert np.isclose(vel[leg, 2], -p.abort_speed) and np.allclose(vel[leg, :2], 0.0)
    planner.step(t, np.ones(4, bool), planner.feet_reference(t)[0])
    assert planner.touchdowns[-1]["kind"] == "abort" and planner.phase == ALL_STANCE
    # without the guard, the same loss does not stop the swing
    plain = CrawlPlanner(PlannerParams(support_guard=False), FEET, goal_x=5.0)
    t = run_until(plain, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    run_until(plain, t, t + p.support_loss_time + 3 * DT, lost)
    assert plain.phase == SWING


def test_lift_guard_waits_for_the_measured_com_inside_the_support_triangle():
    """The first swing's support triangle excludes its own foot; a CoM measured outside it (or
    less than lift_com_margin inside) holds the all-stance phase, at most support_wait; a CoM
    inside lets the foot lift; without the measured CoM the guard does not apply."""
    p = PlannerParams(foothold_tracking=False)
    leg = SWING_ORDER[0]
    support = [i for i in range(4) if i != leg]
    out = FEET[leg, :2] * 0.9      # near the lifting foot: outside the other three's triangle
    inside = FEET[support, :2].mean(axis=0)
    assert com_margin(FEET[support, :2], out) < 0 < p.lift_com_margin < com_margin(FEET[support, :2], inside)
    all_on = lambda t: np.ones(4, bool)

    def run(com, t_end, params=p):
        planner, t = CrawlPlanner(params, FEET, goal_x=5.0), 0.0
        while t < t_end:
            planner.step(t, all_on(t), planner.feet_reference(t)[0], com_xy=com)
            t += DT
        return planner

    assert run(out, p.t_all_stance + 0.5 * p.support_wait).phase == ALL_STANCE   # held back
    assert run(out, p.t_all_stance + p.support_wait + 2 * DT).phase == SWING     # not for ever
    assert run(inside, p.t_all_stance + 2 * DT).phase == SWING                   # no wait
    assert run(None, p.t_all_stance + 2 * DT).phase == SWING                     # no CoM: no guard
    off = PlannerParams(foothold_tracking=False, lift_guard=False)
    assert run(out, p.t_all_stance + 2 * DT, off).phase == SWING
    with pytest.raises(ValueError, match="planner.lift_com_margin"):
        PlannerParams(lift_com_margin=0.5)


def test_the_corner_band_must_be_a_band():
    """corner_drop_min below corner_drop_max, else no touchdown is ever a corner (a silent off)."""
    with pytest.raises(ValueError, match="planner.corner_drop_min: must be below corner_drop_max"):
        PlannerParams(corner_drop_min=0.05, corner_drop_max=0.045)
    assert PlannerParams(corner_drop_min=0.01, corner_drop_max=0.045).corner_drop_min == 0.01


def test_a_support_contact_that_flickers_shorter_than_the_loss_time_does_not_abort_a_swing():
    """A support wheel whose contact drops for 0.2 s while the load moves: the default wait
    (0.4 s) lets the swing go on; the earlier 0.1 s aborted it."""
    for params, aborted in ((PlannerParams(), False), (PlannerParams(support_loss_time=0.1), True)):
        planner = CrawlPlanner(params, FEET, goal_x=5.0)
        t = run_until(planner, 0.0, params.t_all_stance + DT, lambda t: np.ones(4, bool))
        leg, t_lift = planner.swing_leg, t
        support = SWING_ORDER[1]
        flicker = lambda t: np.array([i != leg and not (i == support and t - t_lift < 0.2) for i in range(4)])
        run_until(planner, t, t + 0.45 * params.t_swing, flicker)
        assert bool(planner.aborts) == aborted, params.support_loss_time
        assert planner.phase == (CONTACT_SEARCH if aborted else SWING)


def test_an_early_touchdown_near_the_lift_off_height_is_no_step_up():
    p = PlannerParams()
    for dz, kind in ((0.005, "early"), (p.step_up_height + 0.01, "step-up")):
        planner = CrawlPlanner(p, FEET, goal_x=5.0)
        t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
        leg = planner.swing_leg
        def contact(t):
            c = np.ones(4, bool)
            c[leg] = planner.feet_reference(t)[0][leg][2] <= dz and t - planner.phase_t0 > 0.5 * p.t_swing
            return c
        run_until(planner, t, t + p.t_swing, contact)
        assert planner.touchdowns[0]["kind"] == kind


def test_each_horizon_step_holds_its_own_footholds():
    """An all-stance step of the horizon is supported by the footholds of that step, not by
    the ones where the horizon ends (the supports once aliased the planner's working array)."""
    planner = CrawlPlanner(PlannerParams(), FEET, goal_x=10.0)
    steps = planner.horizon_support(0.0, 0.1, 60)
    first_support, first_feet, _ = steps[0]
    np.testing.assert_array_equal(first_support, FEET[:, :2])  # all stance now, nothing moved yet
    np.testing.assert_array_equal(first_feet, FEET[:, :2])
    # later steps carry the landed footholds: LF, the first to swing, is ahead by then
    last_feet = steps[-1][1]
    assert last_feet[0, 0] > FEET[0, 0] + 0.1
    # every all-stance step's support equals that step's feet (4 rows, the same footholds)
    for support, feet, _ in steps:
        if len(support) == 4:
            np.testing.assert_array_equal(support, feet)


def stance_params(**kw):
    return PlannerParams(**kw)


def test_a_stance_foot_that_rolled_off_gets_its_new_foothold_once_settled():
    """A stance wheel that moves 5 cm down and 3 cm forward (rolled off a corner) is re-synced
    once it has stayed still for settle_time, and not before; the next swing waits for it."""
    p = stance_params()
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    moved = FEET.copy()
    moved[1] += [0.03, 0.0, -0.05]
    t_roll, t_still = 0.2, 0.35   # RF rolls between these times, then stays
    def feet(t):
        f = FEET.copy()
        s = min(max((t - t_roll) / (t_still - t_roll), 0.0), 1.0)
        f[1] = FEET[1] + s * (moved[1] - FEET[1])
        return f
    t = run_until(planner, 0.0, t_still + 0.5 * p.settle_time, lambda t: np.ones(4, bool), feet)
    np.testing.assert_array_equal(planner.feet[1], FEET[1])          # still moving or settling
    t = run_until(planner, t, t_still + p.settle_time + 2 * DT, lambda t: np.ones(4, bool), feet)
    np.testing.assert_allclose(planner.feet[1], moved[1], atol=1e-12)  # re-synced
    assert [e["kind"] for e in planner.stance.events] == ["resync"]
    assert all(np.array_equal(planner.feet[i], FEET[i]) for i in (0, 2, 3))  # the others untouched


def test_the_next_swing_waits_for_a_support_foot_to_settle():
    p = stance_params()
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    jiggle = lambda t: FEET + np.where(np.arange(4)[:, None] == 3, [0.0, 0.0, 0.01 * np.sin(40 * t)], 0.0)
    t = run_until(planner, 0.0, p.t_all_stance + 0.5 * p.support_wait, lambda t: np.ones(4, bool), jiggle)
    assert planner.phase == ALL_STANCE                       # RB (a support of LF's swing) never still
    t = run_until(planner, t, t + p.settle_time + 2 * DT, lambda t: np.ones(4, bool))
    assert planner.phase == SWING and planner.swing_leg == SWING_ORDER[0]


def test_a_stance_foot_without_contact_searches_down_to_its_depth_then_resyncs():
    p = stance_params(support_wait=10.0)  # no swing while RF searches
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    no_rf = lambda t: np.array([True, False, True, True])
    t = run_until(planner, 0.0, 0.5, no_rf, lambda t: FEET)
    # lowered at search_speed after support_loss_time
    expected = FEET[1, 2] - p.abort_speed * (0.5 - p.support_loss_time)
    assert abs(planner.feet[1, 2] - expected) < 2 * p.abort_speed * DT
    t = run_until(planner, t, 5.0, no_rf, lambda t: FEET)
    assert np.isclose(planner.feet[1, 2], FEET[1, 2] - p.stance_search_depth)   # never deeper
    assert planner.phase == ALL_STANCE                                          # no swing meanwhile
    found = FEET.copy()
    found[1, 2] = -0.07
    run_until(planner, t, t + p.settle_time + 2 * DT, lambda t: np.ones(4, bool), lambda t: found)
    np.testing.assert_allclose(planner.feet[1], found[1])
    assert planner.stance.events[-1]["kind"] == "search"


def test_without_tracking_or_adaptation_stance_footholds_stay_where_they_landed():
    moved = FEET.copy()
    moved[1, 2] = -0.05
    for params in (PlannerParams(foothold_tracking=False), PlannerParams(touchdown_adaptation=False)):
        planner = CrawlPlanner(params, FEET, goal_x=5.0)
        run_until(planner, 0.0, 0.7, lambda t: np.ones(4, bool), lambda t: moved)
        np.testing.assert_array_equal(planner.feet, FEET)
        assert planner.stance.events == []


def start_search(p):
    """A planner whose first swing found no ground by t_s: in contact search."""
    planner = CrawlPlanner(p, FEET, goal_x=5.0)
    t = run_until(planner, 0.0, p.t_all_stance + DT, lambda t: np.ones(4, bool))
    leg = planner.swing_leg
    no_contact = lambda t: np.array([i != leg for i in range(4)])
    t = run_until(planner, t, p.t_all_stance + p.t_swing + 0.3, no_contact)
    assert planner.phase == CONTACT_SEARCH
    return planner, t, leg, no_contact


def test_a_late_touchdown_just_below_the_lift_off_height_is_a_corner_and_is_placed_again():
    """1 cm below the lift-off height: a wheel on a step-down's corner. The foot is placed
    once more, a wheel radius forward, and the search goes on there down to the lower tread."""
    p = PlannerParams()
    planner, t, leg, no_contact = start_search(p)
    corner = planner.feet_reference(t)[0].copy()
    corner[leg, 2] = -0.01
    planner.step(t, np.ones(4, bool), corner)
    assert planner.touchdowns[-1]["kind"] == "corner" and planner.phase == SWING
    np.testing.assert_allclose(planner.swing_p1, corner[leg] + [p.corner_advance, 0.0, 0.0])
    t = run_until(planner, t + DT, t + p.step_up_time + 0.5, no_contact)
    assert planner.phase == CONTACT_SEARCH                       # no ground there yet: searching on
    low = planner.feet_reference(t)[0].copy()
    low[leg, 2] = -0.08
    planner.step(t, np.ones(4, bool), low)
    assert planner.touchdowns[-1]["kind"] == "late" and planner.phase == ALL_STANCE
    np.testing.assert_allclose(planner.feet[leg], low[leg])
    # a deep late touchdown is the lower tread itself: no reflex
    deep, t, leg, _ = start_search(p)
    found = deep.feet_reference(t)[0].copy()
    found[leg, 2] = -0.06
    deep.step(t, np.ones(4, bool), found)
    assert deep.touchdowns[-1]["kind"] == "late"


def test_an_early_touchdown_just_below_the_planned_foothold_is_a_corner_too():
    """A wheel 2 cm past a step-down's edge touches the corner a few millimetres below the
    tread within its swing (an early touchdown): with corner_reflex_early it is placed once more,
    a wheel radius forward; a touchdown within flat ground's spread (1 mm) is an ordinary one, and
    without the option the same corner touchdown is too."""
    base = PlannerParams()
    drop = 0.5 * (base.corner_drop_min + min(base.corner_drop_max, 0.01))
    for params, dz, kind in ((base, -drop, "corner"), (base, -0.001, "early"),
                             (PlannerParams(corner_reflex_early=False), -drop, "early")):
        planner = CrawlPlanner(params, FEET, goal_x=5.0)
        t = run_until(planner, 0.0, params.t_all_stance + DT, lambda t: np.ones(4, bool))
        leg = planner.swing_leg
        t = run_until(planner, t, t + 0.8 * params.t_swing, nominal_contact(planner))
        assert planner.phase == SWING                              # in the landing half, no contact yet
        feet = planner.feet_reference(t)[0].copy()
        feet[leg, 2] = FEET[leg, 2] + dz
        planner.step(t, np.ones(4, bool), feet)
        assert planner.touchdowns[-1]["kind"] == kind, (dz, params.corner_reflex_early)
        if kind == "corner":
            assert planner.phase == SWING
            np.testing.assert_allclose(planner.swing_p1, feet[leg] + [params.corner_advance, 0.0, 0.0])
        else:
            assert planner.phase == ALL_STANCE


def test_a_late_touchdown_search_stops_at_the_legs_reach():
    p = PlannerParams(search_depth=0.1)
    planner, t, leg, no_contact = start_search(p)
    t = run_until(planner, t, t + 3.0, no_contact)
    pos, vel = planner.feet_reference(t)
    assert np.isclose(pos[leg, 2], planner.swing_p1[2] - 0.1) and vel[leg, 2] == 0.0
