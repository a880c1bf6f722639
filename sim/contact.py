"""Compliant wheel-ground contact: sphere against box, Hunt-Crossley normal force, bristle friction.

With `model = "compliant"` DART's rigid wheel contacts are switched off (`setCollidable(False)`)
and at every physics step the force computed here is applied to each wheel as an external force
at the contact point. DART integrates external forces explicitly (semi-implicit Euler), which
bounds stiffness and damping at the physics step; `ContactParams.check_stable` refuses
combinations beyond those bounds.

Geometry: the terrain's boxes are axis-aligned (`sim.terrain.Box`). For a sphere of centre c and
radius r, the closest point p of a box to c gives the signed distance and normal:

- c outside the box: distance |c - p|, normal n = (c - p) / |c - p| (through the face, the edge
  or the corner, whichever p lies on), penetration x = r - |c - p|;
- c inside the box (x > r): the normal of the nearest face, x = r + depth of c below it.

Normal force (Hunt and Crossley 1975, in Drake's point-contact form):

    f_n = max(0, k x (1 + d x_dot))

with x_dot the penetration rate; it never pulls.

Friction (a stored tangential displacement, "bristle", as Chrono SMC): while in contact the
bristle s integrates the slip velocity v_t (the wheel body's velocity at the contact point,
tangential part), the tangential force is f_t = -k_t s - c_t v_t, and when |f_t| exceeds
mu f_n it is scaled to mu f_n and s reset to the spring deflection that the clipped force
stands for. A static tangential load below the Coulomb limit is held by the spring with no creep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CONTACT_MODELS = ("compliant", "rigid")


@dataclass(frozen=True)
class ContactParams:
    """Wheel-ground contact of the simulated world (`sim.contact`)."""

    model: str = "rigid"
    """'compliant' (this module's force law, applied by the project every physics step) or
    'rigid' (DART's own rigid contacts, ground truth by a least-squares inversion of the
    constraint forces). Default 'compliant': real tyres and wooden steps deform, and with
    rigid contacts a touchdown's force scales with 1 / physics_dt."""
    stiffness: float = 3.0e5
    """N/m. Normal stiffness k of the Hunt-Crossley law. Default 3e5: a rubber tread (Shore
    80A, E about 9.4 MPa) of a 0.078 m wheel on wood, Hertz-linearized at a quarter of the
    robot's weight (277 N, 1.6 mm sink), is 2.7e5 N/m (reference contact.md); a tread on a rigid
    hub is 2e5 to 1e6 N/m, and Drake's default point contact is 1e6. No CENTAURO tyre datasheet
    was found, so touchdown forces are reported against this value
    (`vsloco study contact-stiffness`)."""
    dissipation: float = 2.0
    """s/m. Hunt-Crossley dissipation d. Default 2: restitution 1 - 2/3 d v, about 0.75 for a
    landing at 0.2 m/s (rubber on wood bounces). Drake's default is 50 s/m; here the explicit
    bound h d W / m_eff < 2 (W the robot's weight) caps d near 5 s/m."""
    tangential_stiffness: float = 1.0e5
    """N/m. Stiffness k_t of the bristle that holds static friction. Default 1e5: a wheel
    carrying a quarter of the weight at the Coulomb limit (mu 0.8) deflects 2.2 mm, and the
    bristle's natural period with the lightest contact effective mass (1.5 kg) is 24 ms, 48
    physics steps."""
    tangential_damping: float = 500.0
    """Ns/m. Damping c_t of the bristle. Default 500: damping ratio 0.65 with the 1.5 kg
    effective mass, 0.3 with the vertical 6.6 kg one."""
    effective_mass: float = 1.5
    """kg. The smallest effective mass a wheel contact presents (smallest eigenvalue of the
    contact point's operational inertia in the nominal stance, reference contact.md; 6.6 kg
    vertically). Used only by the stability check. Default 1.5."""

    def __post_init__(self) -> None:
        if self.model not in CONTACT_MODELS:
            raise ValueError(f"contact.model: must be one of {', '.join(CONTACT_MODELS)}, got {self.model!r}")
        for name in ("stiffness", "tangential_stiffness", "effective_mass"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"contact.{name}: must be positive and finite, got {value}")
        for name in ("dissipation", "tangential_damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"contact.{name}: must be non-negative and finite, got {value}")

    def stability_violation(self, physics_dt: float, load: float) -> str | None:
        """None when the explicit force is stable at step `physics_dt` for a normal load up to
        `load` (N) on one wheel, else a one-line reason naming the bound.

        Semi-implicit Euler on m x'' = -k x - c x' is stable for w h < 2 (sqrt(1 + z^2) - z) with
        w = sqrt(k / m), z = c / (2 sqrt(k m)), and needs h c / m < 2 (reference contact.md).
        The Hunt-Crossley damping coefficient at load W is c = k d x = d W."""
        if self.model != "compliant":
            return None
        h, m = physics_dt, self.effective_mass
        for label, k, c, keys in (
                ("normal", self.stiffness, self.dissipation * load,
                 "sim.contact.stiffness / sim.contact.dissipation"),
                ("tangential", self.tangential_stiffness, self.tangential_damping,
                 "sim.contact.tangential_stiffness / sim.contact.tangential_damping")):
            w = math.sqrt(k / m)
            z = c / (2.0 * math.sqrt(k * m))
            bound = 2.0 * (math.sqrt(1.0 + z * z) - z)
            if w * h >= bound:
                return (f"{keys}: unstable at sim.physics_dt={h:g} s: {label} w h = {w * h:.3g} must "
                        f"stay below 2 (sqrt(1 + z^2) - z) = {bound:.3g} (m_eff {m:g} kg, damping "
                        f"ratio {z:.3g})")
            if h * c / m >= 2.0:
                return (f"{keys}: unstable at sim.physics_dt={h:g} s: {label} damping h c / m = "
                        f"{h * c / m:.3g} must stay below 2 (c = {c:.4g} Ns/m, m_eff {m:g} kg)")
        return None
