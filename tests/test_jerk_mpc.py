"""CoM jerk MPC (Eq. 1, 1a): agreement with an independent cvxpy model, KKT, ZMP inside every
support polygon, LIP consistency, generated C == interpreted, closed-loop crawl."""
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
def solved(params, fun):
    return solve_cases(fun, lambda rng, i: jerk_mpc.random_instance(rng, params), N_INSTANCES,
                       seed=20220301)


def test_agrees_with_cvxpy_reference(params, solved):
    worst = {}
    for inst, out in solved:
        ref = reference_motion.solve_reference_jerk_mpc(params, inst)
        for key, val in ref.items():
            worst[key] = max(worst.get(key, 0.0), rel_diff(out[key], val))
    assert set(worst) >= {"jerk", "com_pos", "zmp", "cost", "jerk_cost", "zmp_cost", "base_cost"}
    assert max(worst.values()) <= 1e-5, worst


def test_kkt_residuals_and_success(solved):
    for _, out in solved:
        assert out["success"].item() == 1
        assert out["stationarity"].item() <= 1e-8
        assert out["primal_infeasibility"].item() <= 1e-9
        assert out["complementarity"].item() <= 1e-9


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
        total = out["jerk_cost"] + out["zmp_cost"] + out["base_cost"]
        assert abs(total.item() - out["cost"].item()) <= 1e-9 * max(1.0, out["cost"].item())


def test_explicit_qp_data_equals_differentiated(params):
    decl = jerk_mpc.declare(params)
    rng = np.random.default_rng(3)
    for _ in range(3):
        assert_explicit_data_matches_ad(decl, jerk_mpc.random_instance(rng, params))


def test_ipopt_third_opinion(params, solved):
    for inst, out in solved[:3]:
        ipo = reference_motion.solve_ipopt_jerk_mpc(params, inst)
        assert rel_diff(out["jerk"], ipo["jerk"]) <= 1e-5
        assert rel_diff(out["cost"], ipo["cost"]) <= 1e-6


def test_generated_c_equals_interpreted(fun, solved, tmp_path):
    assert_generated_matches_interpreted(fun, solved[:5], tmp_path)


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
        assert out["polygon_slack"][:k_rows].min() >= -1e-9  # the ZMP applied now is supported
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


def test_bad_input_names_the_input(params):
    inst = jerk_mpc.random_instance(np.random.default_rng(0), params)
    inst["zmp_ref"] = inst["zmp_ref"][:-1]
    with pytest.raises(qp_build.FormulationError, match="zmp_ref"):
        jerk_mpc.check_instance(params, inst)
    with pytest.raises(qp_build.FormulationError, match="solver"):
        jerk_mpc.build(params, solver="no_such_solver")
