"""Variable-stiffness mode (controller/variable_stiffness.py): unit properties with a stand-in
solver, and a short closed-loop variable walk on flat ground with its passivity audit."""
from __future__ import annotations

import numpy as np
import pytest

import dataclasses

from vsloco.controller.params import CartesianStiffnessParams, ControllerParams, GainParams
from vsloco.controller.variable_stiffness import VariableStiffness, shared_params, switched_z_stiffness
from vsloco.formulations import force_qp, stiffness_qp
from vsloco.sim.config import FRICTION_PYRAMID_MU

CTRL = ControllerParams()
QP = shared_params(stiffness_qp.Params(), force_qp.Params(mu=0.5), CTRL)


class FakeSolver:
    """Returns `out` (or None) for every call and remembers the inputs."""

    def __init__(self, out):
        self.out, self.calls = out, []

    def __call__(self, **inputs):
        self.calls.append(inputs)
        return self.out


def _jc(seed=0) -> np.ndarray:
    """A contact Jacobian (12 x 20) whose pitch blocks are rank 2, like parallel pitch axes."""
    rng = np.random.default_rng(seed)
    jc = rng.normal(size=(12, 20))
    for leg in range(4):
        cols = [leg * 5 + 1, leg * 5 + 2, leg * 5 + 3]
        jc[3 * leg + 1, cols] = 0.0  # no motion along the pitch axis (world y here)
    return jc


def _step(vs, q_err=None, qd_err=None, swing_leg=-1, swing_progress=0.0):
    return vs.step(dict(p_foot_com=np.zeros(12), mass=100.0, com_acc_des=np.zeros(3), contact_mask=np.ones(4)),
                   _jc(), np.zeros(20), np.eye(26), np.full(12, 0.01) if q_err is None else q_err,
                   np.full(12, 0.1) if qd_err is None else qd_err, swing_leg, swing_progress)


def test_shared_params_have_one_source():
    assert QP.mu == 0.5 and QP.kd_leg == CTRL.gains.kd_pitch and QP.dt == CTRL.control_dt
    ctrl = ControllerParams(gains=GainParams(kd_pitch=(30.0, 30.0, 10.0)))
    assert shared_params(stiffness_qp.Params(), force_qp.Params(), ctrl).kd_leg == (30.0, 30.0, 10.0)
    with pytest.raises(ValueError, match="stiffness_qp.mu"):
        shared_params(stiffness_qp.Params(mu=0.6), force_qp.Params(mu=0.5), CTRL)
    with pytest.raises(ValueError, match="stiffness_qp.kd_leg"):
        shared_params(stiffness_qp.Params(kd_leg=(1.0, 1.0, 1.0)), force_qp.Params(), CTRL)


def test_initial_state_and_desired_stiffness_pattern():
    vs = VariableStiffness(QP, CTRL, FakeSolver(None))
    np.testing.assert_array_equal(vs.kp, np.tile(CTRL.gains.kp_high, 4))
    np.testing.assert_array_equal(vs.e_tank, np.full(4, QP.e_max))
    np.testing.assert_array_equal(vs.desired_z_stiffness(-1, 0.0), np.full(4, 3e4))
    np.testing.assert_array_equal(vs.desired_z_stiffness(2, 0.3), np.full(4, 3e4))
    np.testing.assert_array_equal(vs.desired_z_stiffness(2, 0.6), [3e4, 3e4, 1e4, 3e4])
    np.testing.assert_array_equal(vs.desired_z_stiffness(1, 1.4), [3e4, 1e4, 3e4, 3e4])  # contact search


def test_relative_target_is_the_high_gains_nominal_z_stiffness_times_the_ratios():
    from vsloco.controller.params import CartesianStiffnessParams
    ctrl = ControllerParams(cartesian_stiffness=CartesianStiffnessParams(target="relative", kz_stance_ratio=0.9,
                                                                          kz_late_swing_ratio=0.25))
    vs = VariableStiffness(QP, ctrl, FakeSolver(None), jc_act_nominal=_jc(3))
    kc_high = vs.a_p(_jc(3)) @ np.tile(np.asarray(CTRL.gains.kp_high), 4)
    np.testing.assert_allclose(vs.kc_high_nominal, kc_high, rtol=1e-12)
    kc = vs.desired_z_stiffness(swing_leg=2, swing_progress=0.7)
    np.testing.assert_allclose(kc, [0.9 * kc_high[0], 0.9 * kc_high[1], 0.25 * kc_high[2], 0.9 * kc_high[3]],
                               rtol=1e-12)
    np.testing.assert_allclose(vs.desired_z_stiffness(swing_leg=2, swing_progress=0.3), 0.9 * kc_high, rtol=1e-12)
    with pytest.raises(ValueError, match="relative"):
        VariableStiffness(QP, ctrl, FakeSolver(None))
    with pytest.raises(ValueError, match="^cartesian_stiffness.target:"):
        CartesianStiffnessParams(target="percent")


def test_a_p_is_the_zz_entry_of_eq19():
    vs = VariableStiffness(QP, CTRL, FakeSolver(None))
    jc = _jc(1)
    kp = np.random.default_rng(2).uniform(100, 2000, 12)
    kc = vs.a_p(jc) @ kp
    for leg in range(4):
        j_inv = np.linalg.pinv(jc[3 * leg:3 * leg + 3, [leg * 5 + 1, leg * 5 + 2, leg * 5 + 3]])
        k_cart = j_inv.T @ np.diag(kp[3 * leg:3 * leg + 3]) @ j_inv  # Eq. 19
        assert kc[leg] == pytest.approx(k_cart[2, 2], rel=1e-9)


@pytest.mark.parametrize("out", [None, {"success": np.array([0.0])},
                                 {"success": np.array([1.0]), "f_contact": np.full(12, np.nan),
                                  "kp_dot": np.zeros(12), "kp_pitch": np.full(12, np.nan),
                                  "tau_limit_slack": np.zeros(12)}])
def test_failed_solve_keeps_the_stiffness_and_still_charges_the_tanks(out):
    vs = VariableStiffness(QP, CTRL, FakeSolver(out))
    vs.e_tank = np.ones(4)
    kp0 = vs.kp.copy()
    qd_err = np.full(12, 0.1)
    step = _step(vs, qd_err=qd_err)
    assert step.failed and step.f is None and vs.failures == 1
    np.testing.assert_array_equal(step.kp, kp0)
    np.testing.assert_array_equal(step.extra["kp_dot"], np.zeros(12))
    charge = QP.dt * np.add.reduceat(QP.kd * qd_err ** 2, [0, 3, 6, 9])
    np.testing.assert_allclose(vs.e_tank, 1.0 + charge)


def test_successful_solve_applies_the_rate_and_bills_the_tank():
    kp_dot = np.zeros(12)
    kp_dot[4] = 2000.0  # RF knee stiffens
    out = {"success": np.array([1.0]), "f_contact": np.arange(12.0), "kp_dot": kp_dot,
           "kp_pitch": np.tile(CTRL.gains.kp_high, 4) + QP.dt * kp_dot, "tau_limit_slack": np.zeros(12)}
    solver = FakeSolver(out)
    vs = VariableStiffness(QP, CTRL, solver)
    q_err = np.full(12, 0.05)
    step = _step(vs, q_err=q_err, qd_err=np.zeros(12))
    assert not step.failed
    np.testing.assert_array_equal(step.f, np.arange(12.0))
    np.testing.assert_allclose(step.extra["kp_dot"], kp_dot)
    assert vs.e_tank[1] == pytest.approx(QP.e_max - QP.dt * 0.5 * 2000.0 * 0.05 ** 2)
    assert vs.e_tank[[0, 2, 3]].tolist() == [QP.e_max] * 3
    np.testing.assert_array_equal(solver.calls[0]["e_tank"], np.full(4, QP.e_max))  # before the update


def test_switching_target_alternates_the_legs_in_support():
    kc = np.array([3e4, 3e4, 1e4, 3e4])  # RF... LB in late swing
    np.testing.assert_array_equal(switched_z_stiffness(kc, 2, 0.13, 0.0, 5e3), kc)  # off
    for t, want in ((0.0, kc), (0.049, kc), (0.05, [5e3, 5e3, 1e4, 5e3]), (0.099, [5e3, 5e3, 1e4, 5e3]),
                    (0.1, kc), (0.15, [5e3, 5e3, 1e4, 5e3])):
        np.testing.assert_array_equal(switched_z_stiffness(kc, 2, t, 0.1, 5e3), want, err_msg=f"t = {t}")
    np.testing.assert_array_equal(switched_z_stiffness(np.full(4, 3e4), -1, 0.06, 0.1, 5e3), np.full(4, 5e3))


def test_switching_target_reaches_the_qp_tick_by_tick():
    ctrl = dataclasses.replace(CTRL, cartesian_stiffness=CartesianStiffnessParams(switch_period_s=0.02, switch_kz=5e3))
    solver = FakeSolver(None)
    vs = VariableStiffness(QP, ctrl, solver)
    for _ in range(6):
        _step(vs, swing_leg=0, swing_progress=0.7)
    got = [call["kc_des"].tolist() for call in solver.calls]
    on, off = [1e4, 3e4, 3e4, 3e4], [1e4, 5e3, 5e3, 5e3]  # 2 ticks of 5 ms per half period
    assert got == [on, on, off, off, on, on]
    default = FakeSolver(None)
    plain = VariableStiffness(QP, CTRL, default)
    for _ in range(6):
        _step(plain, swing_leg=0, swing_progress=0.7)
    assert all(call["kc_des"].tolist() == on for call in default.calls)


def test_without_the_tank_rows_the_tank_keeps_its_deficit():
    kp_dot = np.full(12, 2000.0)
    out = {"success": np.array([1.0]), "f_contact": np.zeros(12), "kp_dot": kp_dot,
           "kp_pitch": np.tile(CTRL.gains.kp_high, 4) + QP.dt * kp_dot, "tau_limit_slack": np.zeros(12)}
    draw = QP.dt * 3 * 0.5 * 2000.0 * 0.05 ** 2
    for rows, want in ((True, 0.0), (False, 0.001 - draw)):
        vs = VariableStiffness(dataclasses.replace(QP, tank_rows=rows), CTRL, FakeSolver(out))
        vs.e_tank = np.full(4, 0.001)
        _step(vs, q_err=np.full(12, 0.05), qd_err=np.zeros(12))
        np.testing.assert_allclose(vs.e_tank, want)


# --------------------------------------------------------------------------- closed loop


@pytest.fixture(scope="module")
def variable_walk(tmp_path_factory):
    pytest.importorskip("dartpy")
    from factories import short_walk
    return short_walk(tmp_path_factory, "variable_walk", terrain="flat", mode="variable", duration=4.0)


def test_variable_walk_keeps_tanks_and_stiffness_valid(variable_walk):
    summary, log, _ = variable_walk
    assert summary["fell"] is False and summary["touchdowns"] >= 1
    e = log["e_tank"]
    assert np.all(np.isfinite(e)) and e.min() >= 0.0 and e.max() <= QP.e_max
    # the tank update clips at 0 and E_max, so the bounds alone cannot fail: the audit checks that
    # no window drew more than its tank held and that no tank gained more than the damping gave
    assert summary["passivity_ok"] is True
    assert summary["overdrawn_window_ticks"] == 0 and summary["tank_gain_ticks"] == 0
    kp = log["kp_pitch"]
    assert np.all(np.isfinite(kp)) and kp.min() >= QP.kp_min
    pitch = [leg * 5 + j for leg in range(4) for j in (1, 2, 3)]
    np.testing.assert_array_equal(log["kp"][:, pitch], kp)  # what the impedance used
    yaw = [leg * 5 + j for leg in range(4) for j in (0, 4)]
    np.testing.assert_array_equal(log["kp"][:, yaw], np.tile(CTRL.gains.kp_yaw, (len(kp), 4)))
    assert kp.std(axis=0).max() > 10.0  # the stiffness does vary
    assert summary["solver_failures"] == 0 and summary["solver_failures_by_name"]["stiffness_qp"] == 0


def test_variable_walk_follows_the_desired_stiffness(variable_walk):
    _, log, _ = variable_walk
    kc_des, swing = log["kc_z_des"], log["swing_leg"]
    for leg in range(4):
        assert np.all(kc_des[swing != leg, leg] == CTRL.cartesian_stiffness.kz_stance)
    assert (kc_des == CTRL.cartesian_stiffness.kz_late_swing).any()
    settled = (log["t"] > 0.5) & (swing < 0)  # all-stance, after the initial drop from the high gains
    rel = np.abs(log["kc_z"][settled] - kc_des[settled]) / kc_des[settled]
    assert np.median(rel) < 0.05


def test_variable_walk_summary_has_the_audit(variable_walk):
    from vsloco.sim.passivity import audit_summary
    summary, log, _ = variable_walk
    for key in ("min_tank_energy_J", "max_tank_energy_J", "passivity_margin_J", "max_epsilon", "mean_epsilon"):
        assert isinstance(summary[key], float), key
    assert summary["passivity_ok"] is True
    assert 0.0 <= summary["passivity_margin_J"] <= QP.e_max
    again = audit_summary(log, e_max=QP.e_max, dt=CTRL.control_dt)
    assert again["passivity_margin_J"] == pytest.approx(summary["passivity_margin_J"])


def test_variable_walk_figures_and_recorded_instances(variable_walk, tmp_path):
    from vsloco.controller.solvers import load_recorded
    from vsloco.studies.stiffness_figures import make_stiffness_figures
    from vsloco.studies.verify import verify_all
    _, log, out = variable_walk
    paths = make_stiffness_figures(log, tmp_path)
    assert [p.name for p in paths] == ["stiffness_fig7.png", "epsilon_fig8.png", "tank_energy_fig9.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    instances, params = load_recorded(out / "solver_instances.npz")
    assert "stiffness_qp" in instances and params["stiffness_qp"].mu == FRICTION_PYRAMID_MU
    lines = []
    rc = verify_all(n_instances=1, formulations=["stiffness_qp"], ipopt_instances=0,
                    extra_instances={"stiffness_qp": instances["stiffness_qp"]}, params=params, log=lines.append)
    assert rc == 0, "\n".join(lines)
