"""The float rewrites of small array computations in the 200 Hz tick give the array versions'
numbers bit for bit (they repeat numpy's operations in numpy's order, which a numpy upgrade
could change): Eq. 23-24's tank update and Eq. 14's storage function, on random inputs with
widely varying magnitudes, signed zeros and non-finite entries."""
import numpy as np
import pytest

from vsloco.controller.params import ControllerParams
from vsloco.controller.variable_stiffness import VariableStiffness
from vsloco.formulations import stiffness_qp


def _tank_update_arrays(e_tank, q_err, qd_err, kp_dot, kd, dt, e_max, floor=0.0):
    e = np.asarray(e_tank, float)
    n = e.shape[0]
    q, qd, kd_, kpd = (np.asarray(v, float).reshape(n, -1) for v in (q_err, qd_err, kd, kp_dot))
    e0 = e + dt * (np.sum(kd_ * qd ** 2, axis=1) - 0.5 * np.sum(kpd * q ** 2, axis=1))
    return np.clip(e0, floor, e_max)


def _storage_arrays(vs, mass_matrix, q_err, qd_err):
    n, npl = vs.p.n_feet, len(vs.p.pitch_joints)
    m_blocks = mass_matrix[vs._block_rows, vs._block_cols]
    qd = qd_err.reshape(n, npl)
    kinetic = 0.5 * np.einsum("li,lij,lj->l", qd, m_blocks, qd)
    return kinetic + 0.5 * np.sum((vs.kp * q_err ** 2).reshape(n, npl), axis=1)


def _scaled(rng, size):
    return rng.normal(size=size) * 10.0 ** rng.uniform(-8, 4, size)


@pytest.mark.parametrize("npl", [1, 2, 3, 5, 7, 9])
def test_tank_update_is_the_array_version_bit_for_bit(npl):
    rng = np.random.default_rng(npl)
    n = 4
    for trial in range(400):
        args = [rng.uniform(-1, 6, n), _scaled(rng, n * npl), _scaled(rng, n * npl), _scaled(rng, n * npl),
                rng.uniform(0, 50, n * npl)]
        if trial % 10 == 0:  # signed zeros and non-finite entries
            args[1][0], args[3][1 % (n * npl)] = -0.0, -0.0
            args[2][-1] = [np.nan, np.inf, -np.inf][trial // 10 % 3]
        floor = [0.0, -np.inf][trial % 2]
        new = stiffness_qp.tank_update(*args, 0.005, 5.0, floor)
        old = _tank_update_arrays(*args, 0.005, 5.0, floor)
        assert new.tobytes() == old.tobytes()


def test_tank_update_rejects_mismatched_sizes():
    e, q = np.ones(4), np.zeros(12)
    with pytest.raises(ValueError, match="same number of entries"):
        stiffness_qp.tank_update(e, q, q, q, np.ones(20), 0.005, 5.0)
    with pytest.raises(ValueError, match="same number of entries"):
        stiffness_qp.tank_update(e, np.zeros(13), np.zeros(13), np.zeros(13), np.zeros(13), 0.005, 5.0)


def test_storage_is_the_array_version_bit_for_bit():
    vs = VariableStiffness(stiffness_qp.Params(), ControllerParams(), solver=None)
    rng = np.random.default_rng(3)
    for trial in range(1000):
        m = _scaled(rng, (26, 26))
        m = m + m.T
        q, qd = _scaled(rng, 12), _scaled(rng, 12)
        if trial % 10 == 0:
            q[0], qd[1] = -0.0, -0.0
        vs.kp = rng.uniform(50, 3000, 12)
        assert vs.storage(m, q, qd).tobytes() == _storage_arrays(vs, m, q, qd).tobytes()
