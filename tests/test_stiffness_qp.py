"""Stiffness-and-force QP (Eq. 18, 18a-e, 19-22) and the tank update (Eq. 23-24)."""
import numpy as np
import pytest

import factories as fx
from vsloco.formulations import codegen, qp_build, stiffness_qp
from vsloco.formulations.runtime import FastCall
from vsloco.formulations.stiffness_qp import Params, row_groups, tank_update
from vsloco.studies.reference_models import StiffnessQPReference
from vsloco.studies.verify import rel_diff

NAME = "stiffness_qp"
P = Params()


@pytest.fixture(scope="module")
def cases():
    fun = fx.interpreted(NAME)
    return [(inst, fx.solve(fun, inst)) for inst in fx.instances(NAME)]


def _solve(inst, params=None):
    fun = fx.interpreted(NAME) if params is None else stiffness_qp.build(params)
    return fx.solve(fun, inst)


def _storage_increase(inst, out, params=P):
    """Per leg: 1/2 q_err' (Kp_new - Kp_prev) q_err, the change of V (Eq. 14) from stiffness."""
    dk = out["kp_pitch"] - inst["kp_prev"]
    return (0.5 * dk * inst["q_err"] ** 2).reshape(params.n_feet, -1).sum(axis=1)


def _torque_feasible(inst, params=P):
    """Set h_act so that (f from a first solve, kp_dot = 0, eps = 0) has zero pitch torque:
    a feasible torque budget known without trusting the solver."""
    f = _solve(inst, params)["f_contact"]
    pidx = params.pitch_index
    h = inst["h_act"].copy()
    h[pidx] = (inst["jc_act"][:, pidx].T @ f - inst["kp_prev"] * inst["q_err"]
               - params.kd * inst["qd_err"])
    return {**inst, "h_act": h}


def _stiffen_with_tank(e_tank, seed=3):
    inst = fx.instances(NAME, 1, seed=seed)[0]
    inst.update(q_err=np.full(P.n_pitch, 0.03) * np.tile([1.0, -1.0, 1.0], 4),
                qd_err=np.zeros(P.n_pitch), contact_mask=np.ones(4),
                kc_des=3.0 * inst["a_p"] @ inst["kp_prev"], e_tank=np.full(4, e_tank))
    return _torque_feasible(inst)


def test_params_validation_names_the_field():
    for kw, field in [({"alpha6": 0.0}, "alpha6"), ({"kp_min": -1.0}, "kp_min"),
                      ({"tau_c_leg": (1.0, 2.0)}, "tau_c_leg"), ({"n_act": 19}, "n_act"),
                      ({"pitch_joints": (1, 1, 2)}, "pitch_joints"), ({"dt": 0.0}, "dt")]:
        with pytest.raises(ValueError, match=f"^{field}:"):
            Params(**kw)


def test_pitch_indices_follow_the_contract():
    assert P.pitch_index == [leg * 5 + j for leg in range(4) for j in (1, 2, 3)]


def test_hessian_strictly_convex(cases):
    data = qp_build.qp_data_function(stiffness_qp.declare(P), "d")
    for inst, _ in cases:
        assert np.min(np.linalg.eigvalsh(np.array(data(**inst)["h"]))) > 0.0


def test_kkt_and_bounds(cases):
    for inst, out in cases:
        assert out["success"][0] == 1.0
        stat, primal, comp = fx.kkt_from_data(NAME, inst, out)
        assert max(stat, primal, comp) < 1e-6
        assert np.all(out["kp_pitch"] >= P.kp_min - 1e-9)       # Eq. 18b
        assert np.all(out["tau_limit_slack"] >= 0.0)              # Eq. 18c
        assert np.all(out["tank_rows"] <= 1e-9)                   # Eq. 18e
        assert np.all(np.abs(out["tau_pitch"]) <= (1 + out["tau_limit_slack"]) * P.tau_c + 1e-7)


def test_swing_leg_forces_exactly_zero(cases):
    swings = 0
    for inst, out in cases:
        f = out["f_contact"].reshape(-1, 3)
        for i in np.flatnonzero(inst["contact_mask"] == 0):
            swings += 1
            assert np.all(f[i] == 0.0)
    assert swings > 0


def test_torque_and_stiffness_outputs_follow_the_sign_convention(cases):
    """tau = h - Jc^T f + kp (q_d - q) + kd (qd_d - qd) on the pitch rows (Eq. 8, 9)."""
    for inst, out in cases:
        kp = inst["kp_prev"] + P.dt * out["kp_dot"]
        np.testing.assert_allclose(out["kp_pitch"], kp, rtol=1e-12)
        pidx = P.pitch_index
        tau = (inst["h_act"][pidx] - inst["jc_act"][:, pidx].T @ out["f_contact"]
               + kp * inst["q_err"] + P.kd * inst["qd_err"])
        np.testing.assert_allclose(out["tau_pitch"], tau, atol=1e-9)
        np.testing.assert_allclose(out["kc_z"], inst["a_p"] @ kp, rtol=1e-10)


def test_empty_tank_binds_and_storage_increase_stays_in_the_tank():
    inst = _stiffen_with_tank(0.0)
    out = _solve(inst)
    lam = out["lam_g"][row_groups(P)["tank_rows"]]
    np.testing.assert_allclose(out["tank_rows"], 0.0, atol=1e-9)   # the row binds ...
    assert np.all(lam > 0)                                          # ... and is active
    assert np.all(_storage_increase(inst, out) <= 1e-9)             # no energy from nowhere
    # with full tanks the same demand is tracked better: the row was what limited it
    full = _solve({**inst, "e_tank": np.full(4, P.e_max)})
    assert full["cost_cart_stiffness"][0] < out["cost_cart_stiffness"][0]
    assert np.max(_storage_increase(inst, full)) > 1e-3


def test_small_tank_budget_is_spent_not_exceeded():
    e = 2e-3
    inst = _stiffen_with_tank(e)
    out = _solve(inst)
    dv = _storage_increase(inst, out)
    assert np.all(dv <= e + 1e-9)
    np.testing.assert_allclose(dv, e, rtol=1e-6)  # the demand uses what the tank holds


def _kkt(params, inst, out):
    data = qp_build.qp_data_function(stiffness_qp.declare(params), "kkt")(**inst)
    x = np.concatenate([out[k] for k in ("f_contact", "kp_dot", "tau_limit_slack")])
    return fx.kkt_of_qp_data(data, x, out["lam_x"], out["lam_g"])


def test_without_the_tank_rows_the_optimum_overdraws_the_tank():
    """tank_rows False: the rows stay (same row groups) but never constrain; the same demand
    that the rows hold to an empty tank then draws energy the tank does not have."""
    off = Params(tank_rows=False)
    assert row_groups(off) == row_groups(P)
    assert codegen.cache_key(stiffness_qp, off) != codegen.cache_key(stiffness_qp, P)
    inst = _stiffen_with_tank(0.0)
    free, held = _solve(inst, off), _solve(inst)
    for params, out in ((off, free), (P, held)):
        assert out["success"][0] == 1.0
        assert max(_kkt(params, inst, out)) < 1e-6
    assert np.all(free["tank_rows"] > 1e-3)                          # the would-be row is overdrawn ...
    assert np.all(_storage_increase(inst, free) > 1e-3)              # ... by the stiffness change
    np.testing.assert_allclose(free["lam_g"][row_groups(off)["tank_rows"]], 0.0, atol=1e-9)
    assert np.all(held["tank_rows"] <= 1e-9)                         # with the rows: Eq. 18e holds
    # without the rows the optimum is the one of a tank too large to bind, and cvxpy's
    for ref in (_solve({**inst, "e_tank": np.full(4, 1e6)}), StiffnessQPReference(off)(inst)):
        assert rel_diff(free["kp_dot"], ref["kp_dot"]) < 1e-6


def test_tank_update_keeps_the_deficit_only_when_asked():
    q, kpd = np.full(12, 0.1), np.full(12, 100.0)
    drawn = 3 * 0.5 * P.dt * 100.0 * 0.01
    e = tank_update(np.full(4, 0.0), q, np.zeros(12), kpd, P.kd, P.dt, P.e_max)
    np.testing.assert_array_equal(e, 0.0)
    e = tank_update(np.full(4, 0.0), q, np.zeros(12), kpd, P.kd, P.dt, P.e_max, floor=-np.inf)
    np.testing.assert_allclose(e, -drawn)


def test_tank_update_matches_the_rows(cases):
    for inst, out in cases:
        e_next = tank_update(inst["e_tank"], inst["q_err"], inst["qd_err"], out["kp_dot"],
                             P.kd, P.dt, P.e_max)
        np.testing.assert_allclose(e_next, np.clip(-out["tank_rows"], 0.0, P.e_max), atol=1e-9)
        assert np.all(-out["tank_rows"] >= -1e-9)  # the QP never overdraws the tank


def test_tank_update_clips_at_capacity_and_charges_by_damping():
    q = np.zeros(12)
    qd = np.full(12, 0.5)
    e = tank_update(np.full(4, 1.0), q, qd, np.zeros(12), P.kd, P.dt, P.e_max)
    np.testing.assert_allclose(e, 1.0 + P.dt * (40 + 40 + 20) * 0.25)
    e = tank_update(np.full(4, 4.999), q, qd, np.zeros(12), P.kd, P.dt, P.e_max)
    np.testing.assert_allclose(e, P.e_max)
    # stiffening at a position error draws 1/2 dt kp_dot q^2
    e = tank_update(np.full(4, 1.0), np.full(12, 0.1), np.zeros(12), np.full(12, 100.0), P.kd,
                    P.dt, P.e_max)
    np.testing.assert_allclose(e, 1.0 - 3 * 0.5 * P.dt * 100.0 * 0.01)


def test_large_alpha6_and_feasible_budget_gives_zero_slack():
    for inst in fx.instances(NAME, 5, seed=11):
        inst = _torque_feasible(inst)
        out = _solve(inst)
        assert np.max(out["tau_limit_slack"]) < 1e-4  # at most 0.01 % over tau_c
        weak = _solve(inst, Params(alpha6=1e-6))  # the slack term is what keeps it at zero
        assert np.max(weak["tau_limit_slack"]) >= np.max(out["tau_limit_slack"])


def test_infeasible_torque_budget_uses_the_slack():
    inst = fx.instances(NAME, 1, seed=4)[0]
    h = inst["h_act"].copy()
    h[P.pitch_index] += 3.0 * P.tau_c
    out = _solve({**inst, "h_act": h})
    assert np.max(out["tau_limit_slack"]) > 0.5
    assert np.all(np.abs(out["tau_pitch"]) <= (1 + out["tau_limit_slack"]) * P.tau_c + 1e-6)


def test_alpha5_penalizes_the_rate_so_met_tasks_hold_the_stiffness():
    """Module docstring: alpha5 regularizes kp_dot. With the Cartesian target met and no
    nullspace demand the stiffness stays where it is (a penalty on kp would pull it down)."""
    params = Params(alpha4=1e-12)
    inst = fx.instances(NAME, 1, seed=8)[0]
    inst.update(kc_des=inst["a_p"] @ inst["kp_prev"], e_tank=np.full(4, P.e_max))
    inst = _torque_feasible(inst, params)
    out = _solve(inst, params)
    assert np.max(np.abs(out["kp_pitch"] - inst["kp_prev"])) < 1e-6 * np.max(inst["kp_prev"])


def test_agrees_with_cvxpy_reference(cases):
    ref = StiffnessQPReference(P)
    for inst, out in cases:
        r = ref(inst)
        for key in ("f_contact", "kp_dot", "tau_limit_slack", "kp_pitch", "cost"):
            assert rel_diff(out[key], r[key]) < 1e-6, key


# -- the stress set: hard instances recorded in closed loop and generated --------------------------
def _stress_params(target: str):
    import dataclasses
    return dataclasses.replace(fx.stress_params(), null_space_target=target)


@pytest.fixture(scope="module", params=stiffness_qp.NULL_SPACE_TARGETS)
def stress(request):
    """(kind, instance, clarabel's solution or None when clarabel does not solve it), and the
    Params: the recorded runs' with each nullspace target."""
    from vsloco.studies.reference_models import ReferenceError
    params = _stress_params(request.param)
    ref = StiffnessQPReference(params)
    out = []
    for kind, inst in fx.stress_instances():
        try:
            sol = ref(inst)
        except ReferenceError:
            sol = None
        out.append((kind, inst, sol))
    return out, params


def test_the_stress_set_holds_the_hard_cases_it_names(stress):
    stress, p = stress
    solved = [(inst, sol) for _, inst, sol in stress if sol is not None]
    assert sum(kind == "recorded failure" for kind, _, _ in stress) >= 20
    assert len(solved) >= 0.95 * len(stress)
    assert max(np.max(np.abs(inst["q_err"])) for inst, _ in solved) > 0.5
    assert max(np.max(inst["kc_des"]) for inst, _ in solved) == 1e5
    tanks = {float(inst["e_tank"].min()) for inst, _ in solved} | {float(inst["e_tank"].max()) for inst, _ in solved}
    assert {0.0, p.e_max} <= tanks
    # in clarabel's solutions: torque limits exceeded (slack active) and stiffness at kp_min
    assert sum(np.max(sol["tau_limit_slack"]) > 1e-3 for _, sol in solved) > 0.2 * len(solved)
    assert sum(np.min(sol["kp_pitch"]) < p.kp_min + 1e-3 for _, sol in solved) > 0.2 * len(solved)


def test_generated_stiffness_qp_solves_every_stress_instance_clarabel_solves(stress):
    """Zero failures where clarabel succeeds; each solution passes the KKT conditions recomputed
    in numpy from the declaration, and its objective matches clarabel's."""
    stress, p = stress
    so = codegen.build_library(stiffness_qp, p, cache_dir=fx.session_cache(), log=lambda *_: None)
    gen = FastCall(codegen.load(so, NAME), "generated")
    decl = stiffness_qp.declare(p)
    data = qp_build.qp_data_function(decl, "stress_kkt")
    failed, worst_stat, worst_kkt, worst_obj = [], 0.0, 0.0, 0.0
    for k, (kind, inst, sol) in enumerate(stress):
        if sol is None:
            continue
        gen(**inst)
        if not gen.success:
            failed.append((k, kind))
            continue
        out = {n: np.array(gen.get(n)).ravel(order="F") for n in ("f_contact", "kp_dot", "tau_limit_slack",
                                                                      "lam_x", "lam_g", "cost")}
        stat, primal, comp = _kkt_numpy(data, inst, out)
        worst_stat, worst_kkt = max(worst_stat, stat), max(worst_kkt, primal, comp)
        worst_obj = max(worst_obj, rel_diff(out["cost"], sol["cost"]))
    assert failed == []
    assert worst_kkt <= 1e-6
    # the outputs are projected on the simple bounds; the slacks' curvature is 2 alpha6 = 2e6,
    # so a 1e-12 projection of a slack moves the gradient by 2e-6
    assert worst_stat <= 1e-5
    assert worst_obj <= 1e-8


def _kkt_numpy(data, inst, out):
    x = np.concatenate([out["f_contact"], out["kp_dot"], out["tau_limit_slack"]])
    return fx.kkt_of_qp_data(data(**inst), x, out["lam_x"], out["lam_g"])


def test_without_the_polish_and_at_daqps_tight_tolerance_the_stress_set_fails():
    """The stress set is hard for the plain solve (what the controller ran before): DAQP at
    primal_tol 1e-9 without the active-set polish fails on a good part of it."""
    p = fx.stress_params()
    decl = stiffness_qp.declare(p)
    _, outputs = stiffness_qp._problem(p, decl.x, decl.p)
    parts = {"f_contact": 3 * p.n_feet, "kp_dot": p.n_pitch, "tau_limit_slack": p.n_pitch}
    plain = FastCall(qp_build.qp_function(NAME, decl, parts, outputs, p.kkt_tol, "daqp",
                                          {"daqp": {"primal_tol": 1e-9}}, stiffness_qp.OUTPUT_NAMES))
    polished = FastCall(stiffness_qp.build(p))
    stress = fx.stress_instances()
    plain_fail = sum(not plain(**inst).success for _, inst in stress)
    polished_fail = sum(not polished(**inst).success for _, inst in stress)
    assert plain_fail > 0.1 * len(stress) and polished_fail == 0


# -- the nullspace target (module docstring) ------------------------------------------------------
SHAPE = Params(null_space_target="high_gain_shape")
PAPER = Params(null_space_target="paper")


def _at_rest(seed, params, kp_prev):
    """An instance with zero joint errors (torque and tank rows then do not involve kp) and
    kp_prev given per joint."""
    inst = fx.instances(NAME, 1, seed=seed)[0]
    inst.update(q_err=np.zeros(P.n_pitch), qd_err=np.zeros(P.n_pitch), kp_prev=kp_prev,
                e_tank=np.full(4, P.e_max))
    return inst


def _shaped_kp(inst, params, kc_des):
    kp_nom = np.tile(np.asarray(params.kp_nominal_leg), params.n_feet)
    scale = kc_des / (inst["a_p"] @ kp_nom)
    return np.repeat(scale, len(params.pitch_joints)) * kp_nom


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_high_gain_shape_holds_the_scaled_high_gains_where_the_paper_form_moves_them(seed):
    """At kp_prev = s kp_nominal with s meeting the Cartesian target, every stiffness term is
    zero under "high_gain_shape", so kp stays; Eq. 22's target (N kp = 0) moves it."""
    inst = fx.instances(NAME, 1, seed=seed)[0]
    kc_des = inst["a_p"] @ np.tile(np.asarray(SHAPE.kp_nominal_leg), 4) * np.array([0.5, 0.8, 1.0, 0.3])
    kp = _shaped_kp(inst, SHAPE, kc_des)
    assert np.all(kp > P.kp_min)
    inst = {**_at_rest(seed, SHAPE, kp), "kc_des": kc_des}
    shaped = _solve(inst, SHAPE)
    paper = _solve(inst, PAPER)
    assert np.max(np.abs(shaped["kp_dot"])) < 1e-6 * np.max(kp) / P.dt
    assert np.max(np.abs(paper["kp_dot"])) > 1.0
    np.testing.assert_allclose(shaped["kc_z"].ravel(), kc_des, rtol=1e-9)


def test_the_paper_nullspace_error_decays_at_the_rate_the_docstring_gives():
    """Eq. 21-22 with zero errors: per tick N kp moves by alpha4 / (alpha4 + alpha5 / dT^2) of
    its distance to the target (0), the 20 s time constant behind the allocation's drift."""
    inst = fx.instances(NAME, 1, seed=4)[0]
    kp = np.tile([2000.0, 2000.0, 1000.0], 4)
    inst = {**_at_rest(4, PAPER, kp), "kc_des": inst["a_p"] @ kp}
    out = _solve(inst, PAPER)
    null = np.eye(P.n_pitch) - np.linalg.pinv(inst["a_p"]) @ inst["a_p"]
    rate = P.alpha4 / (P.alpha4 + P.alpha5 / P.dt ** 2)
    np.testing.assert_allclose(null @ out["kp_pitch"].ravel(), (1.0 - rate) * (null @ kp), rtol=1e-7)
    assert 19.0 < P.dt / rate < 21.0       # the time constant, s


def test_the_paper_nullspace_target_agrees_with_the_cvxpy_reference():
    ref = StiffnessQPReference(PAPER)
    fun = stiffness_qp.build(PAPER)
    for inst in fx.instances(NAME, 6, seed=11):
        out, r = fx.solve(fun, inst), ref(inst)
        for key in ("f_contact", "kp_dot", "tau_limit_slack", "kp_pitch", "cost"):
            assert rel_diff(out[key], r[key]) < 1e-6, key


def test_the_tangential_regularization_agrees_with_the_cvxpy_reference():
    """Eq. 18's Eq. 6 part with tangential_reg (shared with force_qp, not in the paper)."""
    import dataclasses
    params = dataclasses.replace(P, tangential_reg=1e-4)
    ref, fun = StiffnessQPReference(params), stiffness_qp.build(params)
    for inst in fx.instances(NAME, 6, seed=13, p=params):
        out, r = fx.solve(fun, inst), ref(inst)
        for key in ("f_contact", "kp_dot", "tau_limit_slack", "kp_pitch", "cost"):
            assert rel_diff(out[key], r[key]) < 1e-6, key
        f = out["f_contact"].reshape(-1, 3)
        np.testing.assert_allclose(out["cost_tangential"], 1e-4 * np.sum(f[:, :2] ** 2), rtol=1e-9)


def test_null_space_target_is_validated():
    with pytest.raises(ValueError, match="^null_space_target:"):
        Params(null_space_target="shape")
    with pytest.raises(ValueError, match="^kp_nominal_leg:"):
        Params(kp_nominal_leg=(1.0, 0.0, 1.0))
