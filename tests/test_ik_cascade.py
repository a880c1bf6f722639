"""IK cascade (Eq. 2, 2a, 2b): agreement with an independent cvxpy model, KKT, priority
(level 2 does not change level-1 tasks), joint bounds, degenerate level-1 vertices,
generated C == interpreted."""
import casadi as ca
import numpy as np
import pytest

from motion_checks import (assert_explicit_data_matches_ad, assert_generated_matches_interpreted,
                           rel_diff, solve_cases)
from vsloco.formulations import ik_cascade, qp_build
from vsloco.studies import reference_motion

N_INSTANCES = 20


def bounds(params, inst):
    """Eq. 2a written out again: position limits over dt and velocity limits."""
    q = inst["q_joint"]
    lo = np.maximum(-inst["qd_max"], (inst["q_min"] - q) / params.dt)
    hi = np.minimum(inst["qd_max"], (inst["q_max"] - q) / params.dt)
    return lo, hi


def n_active(params, inst, qd, tol=1e-9):
    lo, hi = bounds(params, inst)
    qj = qd[params.n_base:]
    return int(np.sum((qj - lo < tol) | (hi - qj < tol)))


def degenerate_instance(rng, params):
    """Most joints within 0.1 mrad of a limit (bounds of 0.02 rad/s) and fast task references:
    level 1 ends on more active bounds than the null space of J1 has dimensions."""
    inst = ik_cascade.random_instance(rng, params)
    nj = params.n_joints
    near = rng.permutation(nj)[:16]
    upper = rng.random(16) < 0.5
    inst["q_joint"][near] = np.where(upper, inst["q_max"][near] - 1e-4, inst["q_min"][near] + 1e-4)
    inst["xd1"] = rng.normal(0.0, 1.0, params.n_task1)
    return inst


@pytest.fixture(scope="module")
def params():
    return ik_cascade.Params()


@pytest.fixture(scope="module")
def fun(params):
    return ik_cascade.build(params)


@pytest.fixture(scope="module")
def solved(params, fun):
    def make(rng, i):  # every fourth instance degenerate
        return degenerate_instance(rng, params) if i % 4 == 0 else ik_cascade.random_instance(rng, params)
    return solve_cases(fun, make, N_INSTANCES, seed=20220302, flat=True)


def test_agrees_with_cvxpy_reference(params, solved):
    worst = {}
    for inst, out in solved:
        ref = reference_motion.solve_reference_ik_cascade(params, inst)
        for key, val in ref.items():
            worst[key] = max(worst.get(key, 0.0), rel_diff(out[key], val))
    assert set(worst) >= {"qd1", "qd", "cost1", "cost2", "task1_error", "task2_error"}
    assert max(worst.values()) <= 1e-5, worst


def test_degenerate_level1_vertices_are_covered_and_solved(params, solved):
    n_free = params.nv - params.n_task1
    degenerate = [(inst, out) for inst, out in solved if n_active(params, inst, out["qd1"]) > n_free]
    assert degenerate, "no instance with more active bounds than null-space dimensions"
    for _, out in degenerate:
        assert out["success"].item() == 1


def test_kkt_residuals_and_success(solved):
    for _, out in solved:
        assert out["success1"].item() == 1 and out["success2"].item() == 1
        for level in ("1", "2"):
            assert out["stationarity" + level].item() <= 1e-8
            assert out["primal_infeasibility" + level].item() <= 1e-9
            assert out["complementarity" + level].item() <= 1e-9


def test_level2_keeps_level1_tasks(solved):
    """Eq. 2b: J1 qd2* = J1 qd1*, so the level-1 task error is the same after level 2."""
    for inst, out in solved:
        j1 = inst["J1"]
        np.testing.assert_allclose(j1 @ out["qd"], j1 @ out["qd1"], atol=1e-9)
        np.testing.assert_allclose(out["task1_error"], j1 @ out["qd1"] - inst["xd1"], atol=1e-9)
        assert out["level1_drift"].item() <= 1e-9


def test_level2_improves_posture_over_level1(params, solved):
    """qd1* is feasible for level 2, so level 2 can only lower its own objective."""
    n_better = 0
    for inst, out in solved:
        def cost2(qd):
            return np.sum((inst["J2"] @ qd - inst["xd2"]) ** 2) + params.lam * np.sum(qd ** 2)
        assert out["cost2"].item() <= cost2(out["qd1"]) + 1e-9
        assert out["cost2"].item() == pytest.approx(cost2(out["qd"]), rel=1e-9, abs=1e-12)
        n_better += out["cost2"].item() < cost2(out["qd1"]) - 1e-6
    assert n_better > 0


def test_joint_bounds_on_both_levels(params, solved):
    for inst, out in solved:
        lo, hi = bounds(params, inst)
        for qd in (out["qd1"], out["qd"]):
            qj = qd[params.n_base:]
            assert np.all(qj >= lo - 1e-9) and np.all(qj <= hi + 1e-9)
            # one control period later the joints are still inside their position limits
            q_next = inst["q_joint"] + params.dt * qj
            assert np.all(q_next >= inst["q_min"] - 1e-11) and np.all(q_next <= inst["q_max"] + 1e-11)


def _nullspace_full_q(j1, eps=1e-9):
    """The earlier form of `nullspace_basis`: the full Q accumulated, its last columns kept."""
    m1, nv = j1.shape
    a, q = j1.T.copy(), np.eye(nv)
    for k in range(m1):
        x = a[k:, k]
        v = x.copy()
        v[0] += (1.0 if x[0] >= 0 else -1.0) * np.linalg.norm(x)
        n = np.linalg.norm(v)
        v = v / n if n > eps else 0 * v
        a[k:, :] -= 2 * np.outer(v, v @ a[k:, :])
        q[:, k:] -= 2 * np.outer(q[:, k:] @ v, v)
    return q[:, m1:]


def test_nullspace_basis_agrees_with_the_full_q_form():
    rng = np.random.default_rng(8)
    for _ in range(20):
        j1 = rng.normal(size=(22, 26)) * rng.uniform(0.1, 10.0, size=(22, 1))
        z = np.array(ik_cascade.nullspace_function(22, 26)(j1))
        np.testing.assert_allclose(z, _nullspace_full_q(j1), rtol=0, atol=1e-13)


def test_nullspace_function_is_nullspace_basis():
    rng = np.random.default_rng(6)
    j1 = rng.normal(size=(22, 26))
    z = np.array(ik_cascade.nullspace_function(22, 26)(j1))
    np.testing.assert_array_equal(z, np.array(ik_cascade.nullspace_basis(ca.DM(j1))))
    np.testing.assert_allclose(j1 @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(4), atol=1e-12)


def test_nullspace_basis():
    rng = np.random.default_rng(5)
    j1 = rng.normal(size=(18, 26))
    z = np.array(ik_cascade.nullspace_basis(ca.DM(j1)))
    assert z.shape == (26, 8)
    np.testing.assert_allclose(j1 @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(8), atol=1e-12)
    j1[5] = j1[2]  # rank deficient: still finite, orthonormal and in the null space
    z = np.array(ik_cascade.nullspace_basis(ca.DM(j1)))
    assert np.all(np.isfinite(z))
    np.testing.assert_allclose(j1 @ z, 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z, np.eye(8), atol=1e-12)


def test_explicit_qp_data_equals_differentiated(params):
    rng = np.random.default_rng(7)
    inst = ik_cascade.random_instance(rng, params)
    inst["qd1_star"] = rng.normal(size=params.nv)
    inst["z_basis"] = np.array(ik_cascade.nullspace_function(params.n_task1, params.nv)(inst["J1"]))
    for decl in ik_cascade.declare(params):
        assert_explicit_data_matches_ad(decl, inst)


def test_ipopt_third_opinion(params, solved):
    for inst, out in solved[1:4]:
        ipo = reference_motion.solve_ipopt_ik_cascade(params, inst)
        assert rel_diff(out["qd1"], ipo["qd1"]) <= 1e-5
        assert rel_diff(out["qd"], ipo["qd"]) <= 1e-5


def test_generated_c_equals_interpreted(fun, solved, tmp_path):
    assert_generated_matches_interpreted(fun, solved[:5], tmp_path, flat=True)


def test_params_validation():
    with pytest.raises(ValueError, match="^lam:"):
        ik_cascade.Params(lam=0.0)
    with pytest.raises(ValueError, match="^n_task1:"):
        ik_cascade.Params(n_task1=27)  # more rows than velocities (nv = 26 rows is allowed: level 2 keeps level 1's)
    with pytest.raises(ValueError, match="^dt:"):
        ik_cascade.Params(dt=-1.0)


def test_bad_input_names_the_input(params):
    inst = ik_cascade.random_instance(np.random.default_rng(0), params)
    del inst["qd_max"]
    with pytest.raises(qp_build.FormulationError, match="qd_max"):
        ik_cascade.check_instance(params, inst)


def test_reference_refinement_is_kkt_checked(params):
    """The clarabel refinement never worsens the objective, stays feasible, and a wrong
    starting active set is either repaired to the same optimum or rejected."""
    rng = np.random.default_rng(11)
    model = reference_motion.reference_model(ik_cascade.NAME, params)
    inst = degenerate_instance(rng, params)
    inst["q_joint"][:4] = 0.5 * (inst["q_min"][:4] + inst["q_max"][:4])  # some room to move
    model(inst)  # sets the parameters, solves with clarabel
    lo, hi = bounds(params, inst)
    model.p1.solve(solver="CLARABEL", **reference_motion.CLARABEL_OPTS)
    raw = model.qd1.value.copy()
    duals = [c.dual_value for c in model.p1.constraints]
    j1, xd1 = inst["J1"], inst["xd1"]

    def cost(qd):
        return np.sum((j1 @ qd - xd1) ** 2) + params.lam * np.sum(qd ** 2)

    good, ok = reference_motion.polish_least_squares(j1, xd1, params.lam, params.n_base, lo, hi,
                                                     raw, *duals)
    assert ok
    assert cost(good) <= cost(raw) + 1e-12
    assert np.all(good[params.n_base:] >= lo - 1e-10) and np.all(good[params.n_base:] <= hi + 1e-10)
    assert np.max(np.abs(good - raw)) < 1e-4
    wrong, ok = reference_motion.polish_least_squares(j1, xd1, params.lam, params.n_base, lo, hi, raw,
                                                      np.ones_like(duals[0]), np.zeros_like(duals[1]))
    assert (ok and np.max(np.abs(wrong - good)) < 1e-9) or (not ok and wrong is raw)
