"""Compliant contact (`vsloco.sim.contact`): geometry against DART's collision query, and the
physics of a sphere in DART against the Hunt-Crossley solution, friction, and energy."""
from __future__ import annotations

import math

import dartpy as dart
import numpy as np
import pytest

from contact_rig import GROUND, SphereRig
from vsloco.sim.contact import CompliantContact, ContactParams
from vsloco.sim.terrain import Box

G = 9.81
COMPLIANT = ContactParams(model="compliant")


# -- the Hunt-Crossley impact, m x'' = -k x (1 + d x'), x(0) = 0, x'(0) = v0 (no gravity) ---------
# First integral: k x^2 / 2 = m / d^2 [d (v0 - v) - ln((1 + d v0) / (1 + d v))].
def hc_x(v, m, k, d, v0):
    if d == 0:
        return math.sqrt(max(m * (v0 * v0 - v * v) / k, 0.0))
    e = d * (v0 - v) - math.log((1 + d * v0) / (1 + d * v))
    return math.sqrt(max(2 * m * e / (k * d * d), 0.0))


def hc_exit_velocity(m, k, d, v0):
    if d == 0:
        return -v0
    lo, hi = -1.0 / d + 1e-12, 0.0  # d (v0 - v) - ln((1 + d v0)/(1 + d v)) = 0 on (-1/d, 0)
    f = lambda v: d * (v0 - v) - math.log((1 + d * v0) / (1 + d * v))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def hc_peak_force(m, k, d, v0):
    ve = hc_exit_velocity(m, k, d, v0)
    return max(k * hc_x(v, m, k, d, v0) * (1 + d * v) for v in np.linspace(ve, v0, 20001))


def drop(params, v0, dt, mass=6.6):
    """A sphere without gravity meeting the ground at v0: (max penetration, restitution, peak
    force), each measured in the simulation."""
    rig = SphereRig(params, mass=mass, dt=dt, gravity=False)
    rig.place([0.0, 0.0, rig.radius], [0.0, 0.0, -v0])
    x_max, f_max = 0.0, 0.0
    for _ in range(int(0.2 / dt)):
        f = rig.step()
        f_max = max(f_max, f[2])
        x_max = max(x_max, rig.radius - rig.centre[2])
        if rig.centre[2] > rig.radius and rig.velocity[2] > 0:
            break
    return x_max, rig.velocity[2] / v0, f_max


# -- geometry --------------------------------------------------------------------------------
def _dart_query(centre, box: Box, radius):
    """DART's own sphere-box contact: (penetration depth, normal, point) or None."""
    detector = dart.collision.DARTCollisionDetector()
    frames = []
    for shape, pos in ((dart.dynamics.SphereShape(radius), centre),
                       (dart.dynamics.BoxShape(np.array(box.size)), box.position)):
        frame = dart.dynamics.SimpleFrame(dart.dynamics.Frame.World(), "f")
        frame.setShape(shape)
        tf = dart.math.Isometry3()
        tf.set_translation(np.asarray(pos, dtype=float))
        frame.setTransform(tf)
        frames.append(frame)
    group = detector.createCollisionGroup()
    for frame in frames:
        group.addShapeFrame(frame)
    result = dart.collision.CollisionResult()
    group.collide(dart.collision.CollisionOption(True, 10), result)
    if result.getNumContacts() == 0:
        return None
    c = result.getContact(0)
    return c.penetrationDepth, np.array(c.normal), np.array(c.point)


def test_sphere_box_geometry_matches_dart_on_faces_edges_and_corners():
    box = Box(position=(0.3, -0.1, 0.2), size=(0.4, 0.3, 0.2))
    radius = 0.078
    cc = CompliantContact(COMPLIANT, (box,), radius, 1, 0.0005, 0.8)
    rng = np.random.default_rng(4)
    lo = np.array(box.position) - np.array(box.size) / 2
    hi = np.array(box.position) + np.array(box.size) / 2
    kinds = {"face": 0, "edge": 0, "corner": 0}
    checked = 0
    while checked < 300:
        # a point on the box surface, pushed out along a random outward direction
        surface = rng.uniform(lo, hi)
        n_out = rng.integers(1, 4)  # 1: face, 2: edge, 3: corner region
        axes = rng.choice(3, size=n_out, replace=False)
        direction = np.zeros(3)
        for a in axes:
            side = rng.integers(0, 2)
            surface[a] = hi[a] if side else lo[a]
            direction[a] = 1.0 if side else -1.0
        direction *= rng.uniform(0.2, 1.0, 3)
        direction /= np.linalg.norm(direction)
        centre = surface + direction * (radius - rng.uniform(1e-4, 0.02))
        x, n, p = cc.geometry(centre[None], np.array([0]), np.array([0]))
        ref = _dart_query(centre, box, radius)
        assert ref is not None
        depth, normal, point = ref
        assert x[0] == pytest.approx(depth, abs=1e-6)
        # DART's normal points from the box into the sphere or back: compare up to sign
        assert abs(abs(float(n[0] @ normal)) - 1.0) < 1e-6
        assert np.allclose(n[0], direction, atol=1e-9)
        assert np.allclose(p[0], surface, atol=1e-9)
        kinds[("face", "edge", "corner")[n_out - 1]] += 1
        checked += 1
    assert min(kinds.values()) > 50


def test_wheel_on_a_box_edge_is_pushed_along_the_edge_normal():
    """A wheel resting on a riser's edge (the steps' first riser at x = 0.6, top 0.06 m)."""
    step = Box(position=(1.8, 0.0, 0.03), size=(2.4, 2.0, 0.06))
    rig = SphereRig(COMPLIANT, (GROUND, step), rolling=False, gravity=False)
    edge = np.array([0.6, 0.0, 0.06])
    normal = np.array([-math.cos(math.radians(35)), 0.0, math.sin(math.radians(35))])
    rig.place(edge + normal * (rig.radius - 0.001))
    f = rig.step()
    assert np.linalg.norm(f) == pytest.approx(COMPLIANT.stiffness * 0.001, rel=1e-9)
    assert np.allclose(f / np.linalg.norm(f), normal, atol=1e-12)


# -- physics ---------------------------------------------------------------------------------
def test_static_sink_equals_the_analytic_value():
    for k in (2e5, 1e6):
        params = ContactParams(model="compliant", stiffness=k)
        rig = SphereRig(params, mass=6.6)
        rig.place([0.0, 0.0, rig.radius])
        for _ in range(4000):
            rig.step()
        sink = rig.radius - rig.centre[2]
        assert sink == pytest.approx(6.6 * G / k, rel=0.02)


@pytest.mark.parametrize("k, d", [(3e5, 2.0), (1e6, 5.0), (3e5, 0.0)])
def test_drop_matches_the_hunt_crossley_solution(k, d):
    params = ContactParams(model="compliant", stiffness=k, dissipation=d)
    m, v0 = 6.6, 0.3
    x_max, restitution, _ = drop(params, v0, 0.0005, mass=m)
    assert x_max == pytest.approx(hc_x(0.0, m, k, d, v0), rel=0.05)
    assert restitution == pytest.approx(-hc_exit_velocity(m, k, d, v0) / v0, rel=0.05)


@pytest.mark.parametrize("k, d", [(3e5, 2.0), (1e6, 5.0)])
def test_peak_force_converges_as_the_step_is_halved(k, d):
    """First order in the step (explicit force); at the defaults within 5% at 0.5 ms."""
    params = ContactParams(model="compliant", stiffness=k, dissipation=d)
    m, v0 = 6.6, 0.3
    exact = hc_peak_force(m, k, d, v0)
    errors = [abs(drop(params, v0, dt, mass=m)[2] - exact) / exact for dt in (0.0005, 0.00025, 0.000125)]
    assert errors[1] < 0.6 * errors[0] and errors[2] < 0.6 * errors[1]
    if params == COMPLIANT:
        assert errors[0] < 0.05


def test_a_damped_bounce_gains_no_energy():
    rig = SphereRig(ContactParams(model="compliant", dissipation=2.0))
    rig.place([0.0, 0.0, rig.radius + 0.05])
    e0 = rig.energy()
    energies = []
    for _ in range(int(1.0 / rig.dt)):
        rig.step()
        if rig.centre[2] > rig.radius:  # out of contact: no spring energy stored
            energies.append(rig.energy())
    assert max(energies) <= e0 + 1e-9
    assert energies[-1] < 0.9 * e0  # and it dissipated


def _push(fraction, seconds, mu=0.8, mass=6.6, ramp=0.5):
    """A locked sphere (no rotation) at rest on the ground, pushed sideways by `fraction` of its
    Coulomb limit (ramped in over `ramp` s, then held for `seconds`): (displacement since the
    push began, the velocities at the middle and at the end of the hold)."""
    rig = SphereRig(COMPLIANT, rolling=False, mass=mass, friction=mu)
    rig.place([0.0, 0.0, rig.radius - mass * G / COMPLIANT.stiffness])
    for _ in range(400):
        rig.step()
    x0 = rig.centre[0]
    full = fraction * mu * mass * G
    n_ramp, n_hold = int(ramp / rig.dt), int(seconds / rig.dt)
    v_mid = None
    for k in range(n_ramp + n_hold):
        rig.step([full * min(1.0, (k + 1) / n_ramp), 0.0, 0.0])
        if k == n_ramp + n_hold // 2:
            v_mid = rig.velocity[0]
    return rig.centre[0] - x0, v_mid, rig.velocity[0]


def test_static_friction_holds_below_the_coulomb_limit_without_creep():
    moved, _, v_end = _push(0.9, 20.0)
    assert abs(moved) < 1e-3
    assert abs(v_end) < 1e-6


def test_above_the_coulomb_limit_it_slides():
    """10% over the limit: it slides with the acceleration 0.1 mu g that kinetic friction leaves."""
    seconds = 1.0
    moved, v_mid, v_end = _push(1.1, seconds)
    assert moved > 0.1
    assert (v_end - v_mid) / (seconds / 2) == pytest.approx(0.1 * 0.8 * G, rel=0.02)


def test_stability_bound_is_checked():
    assert COMPLIANT.stability_violation(0.0005, 1115.0) is None
    assert "unstable" in ContactParams(model="compliant", stiffness=1e8).stability_violation(0.0005, 1115.0)
    assert "damping" in ContactParams(model="compliant", dissipation=20.0).stability_violation(0.0005, 1115.0)
    assert ContactParams(model="rigid", stiffness=1e8).stability_violation(0.0005, 1115.0) is None


def test_the_normal_force_never_pulls():
    """Penetrating but separating faster than 1 / d: Hunt-Crossley would pull; the model gives 0."""
    cc = CompliantContact(COMPLIANT, (GROUND,), 0.078, 1, 0.0005, 0.8)
    centre = np.array([[0.0, 0.0, 0.077]])
    for vz in (0.0, 0.4, 1.0 / COMPLIANT.dissipation + 0.1, 5.0):
        total, *_ = cc.forces(centre, np.array([[0.0, 0.0, vz]]), np.zeros((1, 3)))
        expected = max(0.0, COMPLIANT.stiffness * 0.001 * (1 - COMPLIANT.dissipation * vz))
        assert total[0, 2] == pytest.approx(expected, abs=1e-9)
        assert total[0, 2] >= 0.0
