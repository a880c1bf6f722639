"""The C closed form of A_p (`controller.stiffness_native`) gives bit for bit the Python float
path's map (`z_stiffness_map_floats`), and falls back to the pseudo-inverse where it does."""
import numpy as np
import pytest

from vsloco.controller import stiffness_native
from vsloco.controller.variable_stiffness import (
    z_stiffness_map, z_stiffness_map_floats, z_stiffness_map_pinv,
)

PITCH = np.array([1, 2, 3, 6, 7, 8, 11, 12, 13, 16, 17, 18])

pytestmark = pytest.mark.skipif(stiffness_native.load() is None, reason="no C compiler for the kernel")


def _planar_jacobian(rng, scale=1.0):
    """12x20: each leg's three pitch columns in one plane (parallel pitch axes), the rest random."""
    jc = rng.normal(size=(12, 20)) * scale
    for leg in range(4):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        block = rng.normal(size=(3, 3)) * scale
        jc[3 * leg:3 * leg + 3, PITCH[3 * leg:3 * leg + 3]] = block - np.outer(axis, axis @ block)
    return jc


def _floats(jc):
    return z_stiffness_map_floats(jc, PITCH, 4, np.zeros((4, 12)))


def test_c_map_is_bit_for_bit_the_float_path():
    rng = np.random.default_rng(7)
    for trial in range(300):
        jc = _planar_jacobian(rng, scale=10.0 ** rng.uniform(-3, 1))
        if trial % 3 == 0:  # the controller passes a view of the contact Jacobian's columns
            jc = np.hstack([np.zeros((12, 6)), jc])[:, 6:]
        c_map = z_stiffness_map(jc, PITCH, 4)
        assert c_map.tobytes() == _floats(jc).tobytes()
        assert np.allclose(c_map, z_stiffness_map_pinv(jc, PITCH, 4), rtol=1e-9, atol=0.0)


def test_a_degenerate_leg_takes_the_pseudo_inverse_in_both_paths():
    rng = np.random.default_rng(3)
    jc = _planar_jacobian(rng)
    jc[3:6, PITCH[3:6]] = np.outer(rng.normal(size=3), [1.0, 2.0, -1.0])  # rank 1: no plane
    expected = z_stiffness_map_pinv(jc, PITCH, 4)
    assert z_stiffness_map(jc, PITCH, 4).tobytes() == expected.tobytes()
    assert _floats(jc).tobytes() == expected.tobytes()
    jc[6:9, PITCH[6:9]] = 0.0  # a zero block
    assert z_stiffness_map(jc, PITCH, 4).tobytes() == z_stiffness_map_pinv(jc, PITCH, 4).tobytes()
