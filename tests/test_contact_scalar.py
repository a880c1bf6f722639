"""The compliant contact's per-pair float computation (`CompliantContact.forces`) gives bit for
bit the forces, points and bristles of its array version (`forces_arrays`), step after step,
through landings, slips, lift-offs and deep penetrations."""
import numpy as np

from vsloco.sim.contact import CompliantContact, ContactParams
from vsloco.sim.terrain import get_terrain

R = 0.078


def _pair():
    boxes = get_terrain("steps").boxes
    return [CompliantContact(ContactParams(), boxes, R, 4, 0.0005, 0.8) for _ in range(2)]


def test_float_and_array_versions_agree_bit_for_bit():
    rng = np.random.default_rng(7)
    scalar, arrays = _pair()
    base = np.array([[0.4, 0.2, R - 0.002], [0.4, -0.2, R - 0.001], [-0.4, 0.2, R + 0.01], [-0.4, -0.2, R - 0.003]])
    seen_slip = seen_free = 0
    for k in range(600):
        centres = base + np.array([0.002 * k, 0.0, 0.0]) + rng.normal(0.0, 0.002, (4, 3))
        if k % 97 == 0:
            centres[1, 2] = -0.05  # the centre inside the ground box: the array path serves the step
        v = rng.normal(0.0, 0.3 if k % 50 < 25 else 0.02, (4, 3))
        w = rng.normal(0.0, 2.0, (4, 3))
        a = scalar.forces(centres, v, w)
        b = arrays.forces_arrays(centres, v, w)
        for x, y in zip(a, b):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
        assert scalar.bristle.tobytes() == arrays.bristle.tobytes()
        seen_free += len(a[1]) < 4
        t = a[0][:, :2]
        seen_slip += bool(np.any(np.linalg.norm(t, axis=1) >= 0.8 * a[0][:, 2] * (1 - 1e-9)) & (a[0][:, 2] > 0).any())
    assert seen_free > 10 and seen_slip > 10  # the cases of interest came up
