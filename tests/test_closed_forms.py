"""The closed forms that replace numpy's SVD in the 200 Hz and 400 Hz paths agree with the SVD
versions they replace: the z-stiffness map (`z_stiffness_map` against `z_stiffness_map_pinv`)
and the estimator's leg least squares (`leg_forces` against `leg_forces_lstsq`), on their own
and through a short closed-loop walk, whose logs stay within the solvers' tolerance."""
import numpy as np
import pytest

from vsloco.controller import feedforward, variable_stiffness
from vsloco.controller.estimator import ContactEstimator
from vsloco.controller.model import RobotModel
from vsloco.controller.params import EstimatorParams
from vsloco.controller.variable_stiffness import z_stiffness_map, z_stiffness_map_pinv
from vsloco.sim import runner
from vsloco.sim.config import RunConfig
from walk_compare import assert_walks_agree, walk_log


def _bent_states(n: int, seed: int = 0):
    """Model states around the nominal stance with every joint moved up to 0.25 rad."""
    model = RobotModel()
    q0 = runner.build_initial_state(model, RunConfig(), 0.0)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = q0.copy()
        q[7:] = np.clip(q[7:] + rng.uniform(-0.25, 0.25, 20), model.q_min, model.q_max)
        model.update(q, rng.normal(0.0, 0.5, 26))
        yield model


def test_z_stiffness_map_agrees_with_the_pseudo_inverse():
    for model in _bent_states(40):
        jc = model.contact_jacobian()[:, 6:]
        closed, svd = z_stiffness_map(jc, model.pitch, 4), z_stiffness_map_pinv(jc, model.pitch, 4)
        assert np.all((closed == 0.0) == (svd == 0.0))
        np.testing.assert_allclose(closed, svd, rtol=1e-10, atol=1e-12 * np.abs(svd).max())


def test_z_stiffness_map_takes_the_pseudo_inverse_where_a_block_is_degenerate():
    model = next(_bent_states(1))
    jc = model.contact_jacobian()[:, 6:].copy()
    cols = model.pitch[3:6]
    jc[3:6, cols[1]] = jc[3:6, cols[0]]  # leg 1's hip and knee columns parallel: rank 1
    jc[3:6, cols[2]] = 2.0 * jc[3:6, cols[0]]
    np.testing.assert_array_equal(z_stiffness_map(jc, model.pitch, 4), z_stiffness_map_pinv(jc, model.pitch, 4))


def test_leg_forces_agree_with_the_svd_least_squares():
    rng = np.random.default_rng(3)
    for model in _bent_states(40, seed=1):
        est = ContactEstimator(model, EstimatorParams(), 0.0025)
        r = rng.normal(0.0, 50.0, 26)
        a, b = est.leg_forces(r), est.leg_forces_lstsq(r)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10 * np.abs(b).max())


def test_a_walk_with_the_closed_forms_stays_within_solver_tolerance_of_the_svd_walk(tmp_path, monkeypatch):
    new = walk_log(tmp_path, "closed", 2.0)
    monkeypatch.setattr(variable_stiffness, "z_stiffness_map", z_stiffness_map_pinv)
    monkeypatch.setattr(feedforward, "z_stiffness_map", z_stiffness_map_pinv)
    monkeypatch.setattr(ContactEstimator, "leg_forces", ContactEstimator.leg_forces_lstsq)
    assert_walks_agree(new, walk_log(tmp_path, "svd", 2.0))
