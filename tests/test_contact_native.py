"""The compliant contact's C pair loop (`CompliantContact.contacts_native`) gives bit for bit
the forces, points, totals and bristles of the Python float path (`contacts`), step after step,
through landings, slips, lift-offs, deep penetrations (the array version serves those) and
steps taken by the Python path in between."""
import numpy as np
import pytest

from vsloco.sim.contact import CompliantContact, ContactParams
from vsloco.sim.terrain import get_terrain

R = 0.078


def _step_native(cc, centres, v, w, served=None):
    cc.centres_in[:] = centres
    cc.spatial_in[:] = np.hstack([w, v])
    out = cc.contacts_native()
    if served is not None:
        served["native"] += out is not None
    if out is None:
        total, which, f, p = cc.forces_arrays(centres, v, w, refreshed=True)
        return which.tolist(), f, p, total.reshape(-1)
    which, f, p, total = out
    return which, f.copy(), p.copy(), total.copy()


def _step_floats(cc, centres, v, w):
    out = cc.contacts(centres.tolist(), np.hstack([w, v]).tolist())
    if out is None:
        total, which, f, p = cc.forces_arrays(centres, v, w, refreshed=True)
        return which.tolist(), f, p, total.reshape(-1)
    which, f, p, total = out
    return which, np.array(f).reshape(-1, 3), np.array(p).reshape(-1, 3), np.array(total)


def test_c_and_float_paths_agree_bit_for_bit():
    boxes = get_terrain("steps").boxes
    native, floats = (CompliantContact(ContactParams(), boxes, R, 4, 0.0005, 0.8) for _ in range(2))
    if native.native is None:
        pytest.skip("no C compiler: the Python path serves")
    rng = np.random.default_rng(11)
    base = np.array([[0.4, 0.2, R - 0.002], [0.4, -0.2, R - 0.001], [-0.4, 0.2, R + 0.01], [-0.4, -0.2, R - 0.003]])
    seen = {"partial": 0, "slip": 0, "inside": 0, "native": 0}
    for k in range(800):
        centres = base + np.array([0.002 * k, 0.0, 0.0]) + rng.normal(0.0, 0.002, (4, 3))
        if k % 97 == 0:
            centres[1, 2] = -0.05  # the centre inside the ground box: the array path serves the step
            seen["inside"] += 1
        v = rng.normal(0.0, 0.3 if k % 50 < 25 else 0.02, (4, 3))
        w = rng.normal(0.0, 2.0, (4, 3))
        if k % 41 == 0:  # mixed paths: the state carries over both ways
            a = _step_floats(native, centres, v, w)
        else:
            a = _step_native(native, centres, v, w, seen)
        b = _step_floats(floats, centres, v, w)
        assert a[0] == b[0]
        for x, y in zip(a[1:], b[1:]):
            assert np.asarray(x, dtype=float).tobytes() == np.asarray(y, dtype=float).tobytes()
        assert native.bristle.tobytes() == floats.bristle.tobytes()
        seen["partial"] += len(a[0]) < 4
        t = np.asarray(b[3]).reshape(4, 3)
        seen["slip"] += bool(np.any((np.linalg.norm(t[:, :2], axis=1) >= 0.8 * t[:, 2] * (1 - 1e-9)) & (t[:, 2] > 0)))
    assert min(seen.values()) > 5 and seen["native"] > 300, seen  # the cases of interest came up (centres also walk into the steps)


def test_the_world_steps_the_same_with_and_without_the_c_loop():
    from vsloco.controller.model import RobotModel
    from vsloco.sim.config import RunConfig
    from vsloco.sim.runner import build_initial_state
    from vsloco.sim.world import World

    q0 = build_initial_state(RobotModel(), RunConfig(), 0.0)
    worlds = [World(get_terrain("steps")) for _ in range(2)]
    if worlds[0].contact.native is None:
        pytest.skip("no C compiler: the Python path serves")
    worlds[1].contact.native = None
    for w in worlds:  # the step reading the wheels from DART (sim.physics_native has its own tests)
        w.physics = None
    rng = np.random.default_rng(5)
    for w in worlds:
        w.set_state(q0, np.zeros(26))
    for k in range(400):  # the legs buckle under random torques: landings, slips, lift-offs
        tau = rng.normal(0.0, 30.0, 20)
        for w in worlds:
            w.step(tau)
        a, b = worlds
        assert a.f_true.tobytes() == b.f_true.tobytes()
        assert a.skel.getPositions().tobytes() == b.skel.getPositions().tobytes()
        assert a.skel.getVelocities().tobytes() == b.skel.getVelocities().tobytes()
    assert np.count_nonzero(worlds[0].f_true) > 0
