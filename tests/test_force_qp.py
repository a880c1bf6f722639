"""Contact-force QP (Eq. 5, 6, 6a, 7): properties on seeded feasible instances."""
import casadi as ca
import numpy as np
import pytest

import factories as fx
from vsloco.formulations import force_qp, qp_build
from vsloco.studies.reference_models import ForceQPReference, centroidal_map
from vsloco.studies.verify import rel_diff

NAME = "force_qp"


@pytest.fixture(scope="module")
def cases():
    fun = fx.interpreted(NAME)
    return [(inst, fx.solve(fun, inst)) for inst in fx.instances(NAME)]


def test_params_validation_names_the_field():
    for kw, field in [({"mu": 0.0}, "mu"), ({"fz_max": -1.0}, "fz_max"), ({"n_feet": 0}, "n_feet"),
                      ({"fz_min": 2000.0}, "fz_min"), ({"alpha2": float("nan")}, "alpha2")]:
        with pytest.raises(ValueError, match=f"^{field}:"):
            force_qp.Params(**kw)


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(0)
    v, w = rng.normal(size=3), rng.normal(size=3)
    s = np.array(ca.evalf(force_qp.skew(ca.DM(v))))
    np.testing.assert_allclose(s @ w, np.cross(v, w), atol=1e-14)


def test_hessian_strictly_convex(cases):
    decl = force_qp.declare(force_qp.Params())
    data = qp_build.qp_data_function(decl, "d")
    for inst, _ in cases:
        h = np.array(data(**inst)["h"])
        assert np.min(np.linalg.eigvalsh(h)) > 0.0


def test_swing_leg_forces_exactly_zero(cases):
    swings = 0
    for inst, out in cases:
        f = out["f_contact"].reshape(-1, 3)
        for i, m in enumerate(inst["contact_mask"]):
            if m == 0:
                swings += 1
                assert np.all(f[i] == 0.0)
    assert swings > 0  # the factory produced swing phases


def test_friction_cone_and_normal_bounds(cases):
    p = force_qp.Params()
    for inst, out in cases:
        f = out["f_contact"].reshape(-1, 3)
        assert np.all(np.abs(f[:, 0]) <= p.mu * f[:, 2] + 1e-9)
        assert np.all(np.abs(f[:, 1]) <= p.mu * f[:, 2] + 1e-9)
        assert np.all(f[:, 2] >= p.fz_min - 1e-9) and np.all(f[:, 2] <= p.fz_max + 1e-9)


def test_static_stance_forces_carry_the_weight():
    """Four feet, zero desired acceleration: A_f f = b_f up to the small alpha2 regularization,
    so the normal forces sum to m g and the moments about the CoM vanish."""
    p = force_qp.Params()
    inst = fx.instances(NAME, 1, seed=5)[0]
    inst.update(contact_mask=np.ones(4), com_acc_des=np.zeros(3))
    out = fx.solve(fx.interpreted(NAME), inst)
    a_f, b_f = centroidal_map(inst["p_foot_com"], inst["mass"][0], np.zeros(3), p.gravity)
    f = out["f_contact"]
    assert abs(f[2::3].sum() - inst["mass"][0] * p.gravity) < 1e-3 * inst["mass"][0] * p.gravity
    np.testing.assert_allclose(a_f @ f, b_f, atol=5.0)
    np.testing.assert_allclose(out["wrench_residual"], a_f @ f - b_f, atol=1e-9)


def test_cost_terms_sum_to_cost(cases):
    for _, out in cases:
        total = out["cost_wrench"] + out["cost_torque_reg"] + out["cost_f_reg"] + out["cost_tangential"]
        np.testing.assert_allclose(total, out["cost"], rtol=1e-10, atol=1e-10)


def test_kkt_residuals_small_and_consistent(cases):
    for inst, out in cases:
        assert out["success"][0] == 1.0
        stat, primal, comp = fx.kkt_from_data(NAME, inst, out)
        assert max(stat, primal, comp) < 1e-7
        assert out["stationarity"][0] == pytest.approx(stat, abs=1e-9)


def test_agrees_with_cvxpy_reference(cases):
    ref = ForceQPReference(force_qp.Params())
    for inst, out in cases:
        r = ref(inst)
        assert rel_diff(out["f_contact"], r["f_contact"]) < 1e-6
        assert rel_diff(out["cost"], r["cost"]) < 1e-6


def test_tangential_regularization_agrees_with_cvxpy_and_turns_the_forces_upright():
    """tangential_reg (not in the paper) adds w sum_i (f_x,i^2 + f_y,i^2): the generated-form
    Function and the independent cvxpy model agree, the term's output is that sum, the wrench is
    still met, and the stance forces' tangential parts shrink against the paper's Eq. 6 (0)."""
    p = force_qp.Params(tangential_reg=1e-4)
    fun, ref = force_qp.build(p), ForceQPReference(p)
    paper = fx.interpreted(NAME)
    shrunk = 0
    for inst in fx.instances(NAME, 12, seed=7, p=p):
        out, r = fx.solve(fun, inst), ref(inst)
        assert out["success"][0] == 1.0
        assert rel_diff(out["f_contact"], r["f_contact"]) < 1e-6
        assert rel_diff(out["cost"], r["cost"]) < 1e-6
        f = out["f_contact"].reshape(-1, 3)
        np.testing.assert_allclose(out["cost_tangential"], 1e-4 * np.sum(f[:, :2] ** 2), rtol=1e-10)
        out0 = fx.solve(paper, inst)
        f0 = out0["f_contact"].reshape(-1, 3)
        t, t0 = np.sum(f[:, :2] ** 2), np.sum(f0[:, :2] ** 2)
        assert t <= t0 * (1 + 1e-9) + 1e-9
        shrunk += t < 0.5 * t0
        # the wrench term still dominates: the residual (nonzero where three feet cannot hold the
        # moment) grows by under 1% of the weight
        assert (np.linalg.norm(out["wrench_residual"]) - np.linalg.norm(out0["wrench_residual"])
                < 0.01 * inst["mass"][0] * p.gravity)
    assert shrunk >= 6  # on most instances the tangential forces fall by half or more


def test_tangential_regularization_is_validated():
    with pytest.raises(ValueError, match="^tangential_reg:"):
        force_qp.Params(tangential_reg=-1.0)
