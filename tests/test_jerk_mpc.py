"""CoM jerk MPC (Eq. 1, 1a softened): agreement with an independent cvxpy model, KKT, ZMP inside every
support polygon, the slack zero where the hard problem is feasible and positive where it is not,
LIP consistency, generated C == interpreted, closed-loop crawl."""
import dataclasses

import numpy as np
import pytest

from motion_checks import (assert_explicit_data_matches_ad, assert_generated_matches_interpreted,
                           outputs, rel_diff, solve_cases)
from vsloco.formulations import jerk_mpc, qp_build
from vsloco.formulations.instances_motion import (NOMINAL_FEET, crawl_schedule,
                                                  polygon_halfplanes)
from vsloco.studies import reference_motion

N_INSTANCES = 20


@pytest.fixture(scope="module")
def params():
    return jerk_mpc.Params()


@pytest.fixture(scope="module")
def fun(params):
    return jerk_mpc.build(params)


@pytest.fixture(scope="module")
def hard(params):
    return jerk_mpc.build(dataclasses.replace(params, soft_polygon=False))


@pytest.fixture(scope="module")
def direct(params):
    """The softened QP solved directly (no first stage)."""
    return jerk_mpc.build(params, screened=False)


@pytest.fixture(scope="module")
def solved(params, fun):
    return solve_cases(fun, lambda rng, i: jerk_mpc.random_instance(rng, params), N_INSTANCES,
                       seed=20220301)


@pytest.fixture(scope="module")
def infeasible(params, fun):
    """Instances only the softened QP solves (an emptied polygon, a CoM running away)."""
    return solve_cases(fun, lambda rng, i: jerk_mpc.random_infeasible_instance(rng, params), 6, seed=7)


@pytest.mark.parametrize("cases", ["solved", "infeasible"])
def test_agrees_with_cvxpy_reference(params, cases, request):
    worst = {}
    for inst, out in request.getfixturevalue(cases):
        ref = reference_motion.solve_reference_jerk_mpc(params, inst)
        for key, val in ref.items():
            worst[key] = max(worst.get(key, 0.0), rel_diff(out[key], val))
    assert set(worst) >= {"jerk", "com_pos", "zmp", "cost", "jerk_cost", "zmp_cost", "base_cost",
                          "polygon_slack_cost", "zmp_slack", "zmp_violation", "zmp_violation_max"}
    # clarabel at 1e-12 tolerances: the two answers agree to about 1e-9 (measured)
    assert max(worst.values()) <= 1e-5, worst


@pytest.mark.parametrize("cases", ["solved", "infeasible"])
def test_kkt_residuals_and_success(cases, request):
    for _, out in request.getfixturevalue(cases):
        assert out["success"].item() == 1
        assert out["stationarity"].item() <= 1e-8
        assert out["primal_infeasibility"].item() <= 1e-9
        assert out["complementarity"].item() <= 1e-9


@pytest.mark.parametrize("cases", ["solved", "infeasible"])
def test_kkt_conditions_hold_on_the_declared_qp_data(params, cases, request):
    """Recomputed here in numpy from the declared QP data (casadi's multiplier signs):
    H x + c + A' lam_g + lam_x = 0, rows and bounds met, multipliers of the right sign and
    zero off their bound. Tolerances: DAQP's primal tolerance is 1e-9; stationarity is
    relative to the gradient's size (slack_l1 = 1e4 enters it)."""
    data = qp_build.qp_data_function(jerk_mpc.declare(params), "data")
    for inst, out in request.getfixturevalue(cases):
        d = {k: np.array(v) for k, v in data.call({k: inst[k] for k in jerk_mpc.INPUT_NAMES}).items()}
        x = np.concatenate([out["jerk"].ravel(order="F"), out["zmp_slack"].ravel()])
        lam_g, lam_x = out["lam_g"].ravel(), out["lam_x"].ravel()
        grad = d["h"] @ x + d["c"].ravel()
        stat = grad + d["a"].T @ lam_g + lam_x
        assert np.max(np.abs(stat)) <= 1e-9 * max(1.0, np.max(np.abs(d["c"])))
        gap = d["uba"].ravel() - d["a"] @ x
        assert gap.min() >= -1e-9 and x[2 * params.horizon:].min() >= 0.0
        assert lam_g.min() >= -1e-9 and lam_x[2 * params.horizon:].max() <= 1e-9   # signs
        assert np.max(np.abs(lam_x[:2 * params.horizon])) <= 1e-9                  # free jerks
        assert np.max(np.minimum(lam_g, np.abs(gap))) <= 1e-8
        assert np.max(np.minimum(-lam_x[2 * params.horizon:], x[2 * params.horizon:])) <= 1e-8


def test_the_slack_is_zero_where_the_hard_problem_is_feasible(params, solved, hard, direct):
    """Exact penalty: on feasible instances the softened QP (through the first stage, and
    solved directly) returns the hard QP's plan with zero slack; the hard multipliers (per
    step, of the unit-normal rows) stay below slack_l1, the exactness condition."""
    k_rows = params.n_halfplanes
    largest = 0.0
    for inst, out in solved:
        h = outputs(hard, inst)
        d = outputs(direct, inst)
        assert h["success"].item() == 1 and d["success"].item() == 1
        for o in (out, d):
            assert o["zmp_slack"].max() <= 1e-9 and o["zmp_violation_max"].item() <= 1e-9
            assert o["polygon_slack_cost"].item() <= 1e-5
            # the same plan: DAQP on two QPs, each to its 1e-9 primal tolerance
            assert rel_diff(o["jerk"], h["jerk"]) <= 1e-6 and rel_diff(o["cost"], h["cost"]) <= 1e-6
        nu = h["lam_g"].ravel() * np.linalg.norm(inst["polygon_a"], axis=1)
        largest = max(largest, nu.reshape(-1, k_rows).sum(axis=1).max())
    assert 0.0 < largest < params.slack_l1


def test_an_infeasible_instance_returns_a_plan_with_positive_slack(params, infeasible, hard, direct):
    """An emptied polygon: the hard QP has no solution and fails; the softened QP succeeds, its
    slack is positive and equals, per step, the largest row violation of its ZMP."""
    k_rows = params.n_halfplanes
    for inst, out in infeasible:
        assert outputs(hard, inst)["success"].item() == 0
        assert out["success"].item() == 1 and out["zmp_violation_max"].item() > 0.05
        per_step = out["zmp_violation"].reshape(-1, k_rows).max(axis=1)
        np.testing.assert_allclose(out["zmp_slack"].ravel(), per_step, atol=1e-9)
        assert out["zmp_violation_max"].item() == pytest.approx(per_step.max(), abs=1e-12)
        d = outputs(direct, inst)
        assert rel_diff(out["jerk"], d["jerk"]) <= 1e-9   # the second stage is that same solve


def test_a_com_running_away_is_planned_back_with_a_bounded_jerk(params, fun, hard):
    """x0 moving at 2 m/s away from the support: keeping the ZMP inside would need jerks
    growing like e^{t/0.27}; the softened plan lets the first ZMP out instead, with a moderate
    jerk, while the hard QP fails or needs jerks above 1e6 m/s^3."""
    inst = jerk_mpc.random_instance(np.random.default_rng(11), params)
    inst["x0"][:, 1] = [2.0, 0.0]
    out = outputs(fun, inst)
    assert out["success"].item() == 1
    assert out["zmp_violation"][:params.n_halfplanes].max() > 0.05   # the first step's ZMP is out
    assert np.abs(out["jerk"]).max() < 1e3
    h = outputs(hard, inst)
    assert h["success"].item() == 0 or np.abs(h["jerk"]).max() > 1e6


def test_padded_rows_never_see_the_slack(params):
    """A padded row (zero normal, b >= 0) has a zero slack column and reads no violation."""
    inst = jerk_mpc.random_infeasible_instance(np.random.default_rng(2), params)
    a = inst["polygon_a"].copy()
    a[3::params.n_halfplanes] = 0.0         # every step's 4th row padded
    inst["polygon_a"] = a
    inst["polygon_b"][3::params.n_halfplanes] = 1.0
    d = qp_build.qp_data_function(jerk_mpc.declare(params), "data").call(
        {k: inst[k] for k in jerk_mpc.INPUT_NAMES})
    slack_cols = np.array(d["a"])[:, 2 * params.horizon:]
    assert np.all(slack_cols[3::params.n_halfplanes] == 0.0)
    out = outputs(jerk_mpc.build(params), inst)
    assert out["success"].item() == 1
    assert np.all(out["zmp_violation"][3::params.n_halfplanes] == 0.0)


def test_zmp_inside_every_step_polygon(params, solved):
    k_rows = params.n_halfplanes
    n_active = 0
    for inst, out in solved:
        zmp = out["zmp"]
        a = inst["polygon_a"].reshape(params.horizon, k_rows, 2)
        b = inst["polygon_b"].reshape(params.horizon, k_rows)
        margin = inst["margin"].item()
        for k in range(params.horizon):
            slack = b[k] - margin * np.linalg.norm(a[k], axis=1) - a[k] @ zmp[k]
            assert slack.min() >= -1e-9, (k, slack)
            n_active += int(np.sum(slack < 1e-7))
    # the constraint must bind somewhere, or this test could not fail
    assert n_active > 0


def test_trajectories_follow_the_lip(params, solved):
    ad, bd = jerk_mpc.lip_matrices(params.dt)
    for inst, out in solved:
        s = inst["x0"].T.copy()
        z = inst["com_height"].item()
        for k in range(params.horizon):
            s = ad @ s + np.outer(bd, out["jerk"][k])
            np.testing.assert_allclose(s[0], out["com_pos"][k], atol=1e-9)
            np.testing.assert_allclose(s[1], out["com_vel"][k], atol=1e-9)
            np.testing.assert_allclose(s[2], out["com_acc"][k], atol=1e-9)
            np.testing.assert_allclose(s[0] - z / params.gravity * s[2], out["zmp"][k], atol=1e-9)
        np.testing.assert_allclose(out["base_pos"], out["com_pos"] - inst["com_offset"].ravel(),
                                   atol=1e-12)
        total = out["jerk_cost"] + out["zmp_cost"] + out["base_cost"] + out["polygon_slack_cost"]
        assert abs(total.item() - out["cost"].item()) <= 1e-9 * max(1.0, out["cost"].item())


@pytest.mark.parametrize("soft", [True, False])
def test_explicit_qp_data_equals_differentiated(params, soft):
    decl = jerk_mpc.declare(dataclasses.replace(params, soft_polygon=soft))
    rng = np.random.default_rng(3)
    for _ in range(3):
        assert_explicit_data_matches_ad(decl, jerk_mpc.random_instance(rng, params))


def test_ipopt_third_opinion(params, solved, infeasible):
    for inst, out in solved[:3] + infeasible[:2]:
        ipo = reference_motion.solve_ipopt_jerk_mpc(params, inst)
        assert rel_diff(out["jerk"], ipo["jerk"]) <= 1e-5
        assert rel_diff(out["cost"], ipo["cost"]) <= 1e-6


def test_generated_c_equals_interpreted(fun, solved, infeasible, tmp_path):
    """Both branches of the solve (the first stage's answer, the softened QP's) in generated C."""
    assert_generated_matches_interpreted(fun, solved[:4] + infeasible[:2], tmp_path)


def test_closed_loop_crawl_advances_with_zmp_in_support(params, fun):
    """Receding horizon over two crawl cycles of 10 cm steps: the CoM follows the feet."""
    ad, bd = jerk_mpc.lip_matrices(params.dt)
    step = np.array([0.10, 0.0])
    offset = np.array([0.084, 0.0])
    x = np.zeros((2, 3))
    x[:, 0] = NOMINAL_FEET.mean(axis=0)
    k_rows, n = params.n_halfplanes, params.horizon
    n_cycles = 2
    max_lateral = 0.0
    for t in range(n_cycles * params.cycle_steps):
        support, feet = crawl_schedule(params, t, NOMINAL_FEET, step)
        a = np.zeros((n * k_rows, 2))
        b = np.zeros(n * k_rows)
        zmp_ref = np.zeros((n, 2))
        for k in range(n):
            verts = feet[k][list(support[k])]
            a[k * k_rows:(k + 1) * k_rows], b[k * k_rows:(k + 1) * k_rows] = polygon_halfplanes(verts, k_rows)
            zmp_ref[k] = verts.mean(axis=0)
        out = outputs(fun, dict(x0=x, zmp_ref=zmp_ref, xb_ref=feet.mean(axis=1), com_height=0.8,
                                com_offset=offset, polygon_a=a, polygon_b=b, margin=0.02))
        assert out["success"].item() == 1
        assert out["zmp_violation_max"].item() <= 1e-9  # no slack: the ZMP applied now is supported
        x = (ad @ x.T + np.outer(bd, out["jerk"][0])).T
        max_lateral = max(max_lateral, abs(x[1, 0]))
    # after the cycles every foot has moved n_cycles steps: the CoM has followed them
    assert x[0, 0] == pytest.approx(n_cycles * step[0], abs=0.06)
    # sways toward each triangle's centroid, staying well inside the 0.5 m wide stance
    assert 0.01 < max_lateral < 0.12
    assert np.all(np.abs(x[:, 2]) < 1.0)


def test_params_validation():
    with pytest.raises(ValueError, match="^horizon:"):
        jerk_mpc.Params(horizon=10)
    with pytest.raises(ValueError, match="^alpha:"):
        jerk_mpc.Params(alpha=0.0)
    with pytest.raises(ValueError, match="^n_halfplanes:"):
        jerk_mpc.Params(n_halfplanes=2)
    with pytest.raises(ValueError, match="^slack_l1:"):
        jerk_mpc.Params(slack_l1=0.0)
    with pytest.raises(ValueError, match="^soft_polygon:"):
        jerk_mpc.Params(soft_polygon=1)


def test_bad_input_names_the_input(params):
    inst = jerk_mpc.random_instance(np.random.default_rng(0), params)
    inst["zmp_ref"] = inst["zmp_ref"][:-1]
    with pytest.raises(qp_build.FormulationError, match="zmp_ref"):
        jerk_mpc.check_instance(params, inst)
    with pytest.raises(qp_build.FormulationError, match="solver"):
        jerk_mpc.build(params, solver="no_such_solver")
