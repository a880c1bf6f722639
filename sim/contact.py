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

    model: str = "compliant"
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
    (`vsloco study contact-stiffness`). Range [1e4, 1e8]: 1e4 N/m sinks a quarter of the robot's
    weight 28 mm into the ground; 1e8 is steel on steel."""
    dissipation: float = 2.0
    """s/m. Hunt-Crossley dissipation d. Default 2: restitution 1 - 2/3 d v, about 0.75 for a
    landing at 0.2 m/s (rubber on wood bounces). Drake's default is 50 s/m; here the explicit
    bound h d W / m_eff < 2 (W the robot's weight) caps d near 5 s/m. Range [0, 100]: twice Drake's
    default (50 s/m); the stability bound caps it near 5 s/m at the default step."""
    tangential_stiffness: float = 1.0e5
    """N/m. Stiffness k_t of the bristle that holds static friction. Default 1e5: a wheel
    carrying a quarter of the weight at the Coulomb limit (mu 0.8) deflects 2.2 mm, and the
    bristle's natural period with the lightest contact effective mass (1.5 kg) is 24 ms, 48
    physics steps. Range [1e3, 1e8]: 1e3 N/m lets a loaded wheel creep 22 cm before it slips; 1e8 is
    the normal stiffness' upper bound."""
    tangential_damping: float = 1000.0
    """Ns/m. Damping c_t of the bristle. Default 1000: damping ratio 0.6 with the vertical
    6.6 kg effective mass (an underdamped bristle overshoots a sudden load and slips below the
    Coulomb limit), 1.3 with the lightest, 1.5 kg (h c_t / m = 0.33, well inside the bound).
    Range [0, 1e5]: a hundred times the default; the stability bound h c_t / m < 2 caps it far below
    at the default step."""
    effective_mass: float = 1.5
    """kg. The smallest effective mass a wheel contact presents (smallest eigenvalue of the
    contact point's operational inertia in the nominal stance, reference contact.md; 6.6 kg
    vertically). Used only by the stability check, which also takes the robot's own at its
    nominal stance when that is smaller (`vsloco.sim.runner.check_contact`). Default 1.5.
    Range [0.001, 120]: no contact presents more than the robot's whole mass (113.66 kg); a
    small robot's foot presents grams."""
    design_load: float = 1115.0
    """N. The largest normal load one foot is checked for in the stability bound: the robot's
    whole weight (113.66 kg x 9.81 m/s^2); set-up takes the robot's weight when that is larger.
    Default 1115. Range [1, 1e5]: a 0.1 kg robot to a 10 t one."""

    def __post_init__(self) -> None:
        if self.model not in CONTACT_MODELS:
            raise ValueError(f"contact.model: must be one of {', '.join(CONTACT_MODELS)}, got {self.model!r}")
        for name in ("stiffness", "tangential_stiffness", "effective_mass", "design_load"):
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


class CompliantContact:
    """The contact forces between spheres (the wheels) and a terrain's axis-aligned boxes.

    `forces` is called once per physics step with the spheres' state at the start of the step
    and returns the force on each sphere, and the individual contacts (sphere, force, point) to
    apply. It keeps the bristles (one per sphere and box) between calls, so one instance serves
    one world.

    Boxes farther than the sphere radius plus `BROAD_MARGIN` from a sphere are not examined;
    the candidate list of a sphere is rebuilt when it has moved more than the margin since the
    list was made, so a terrain of thousands of boxes costs what its few nearby boxes cost.
    """

    BROAD_MARGIN = 0.05
    """m. Extra reach of the candidate boxes of a sphere (broad phase)."""

    def __init__(self, params: ContactParams, boxes, radius: float, n_spheres: int, dt: float,
                 friction: float) -> None:
        self.params = params
        self.radius = float(radius)
        self.dt = float(dt)
        self.mu = float(friction)
        centres = np.array([b.position for b in boxes], dtype=float).reshape(-1, 3)
        half = np.array([b.size for b in boxes], dtype=float).reshape(-1, 3) / 2
        self.lo, self.hi = centres - half, centres + half
        self.n_spheres = n_spheres
        self.bristle = np.zeros((n_spheres, len(self.lo), 3))
        self._anchor = np.full((n_spheres, 3), np.inf)
        self._anchor_list = self._anchor.tolist()
        self._candidates: list[np.ndarray] = [np.zeros(0, dtype=int)] * n_spheres
        self._pairs_s = np.zeros(0, dtype=int)
        self._pairs_b = np.zeros(0, dtype=int)
        self._lo_p = self._hi_p = _EMPTY
        self._touching: np.ndarray | list | None = None
        self._arange = np.arange(n_spheres)
        self._range = list(range(n_spheres))
        self._pair_lists: tuple | None = None
        self.centres_in = np.zeros((n_spheres, 3))
        """m. The spheres' centres for `contacts_native` (world frame), written by the caller."""
        self.spatial_in = np.zeros((n_spheres, 6))
        """rad/s, m/s. The spheres' [angular, linear] velocities for `contacts_native`."""
        from vsloco.sim import contact_native
        self.native = contact_native.load()
        """The C pair loop (`sim.contact_native`), None where it could not be built."""
        self._native_args: tuple | None = None
        self._native_touch = np.zeros(0, dtype=np.int8)

    # -- broad phase ------------------------------------------------------------------------
    def _refresh(self, centres: np.ndarray) -> None:
        step = centres - self._anchor
        moved = (step * step).sum(axis=1) > self.BROAD_MARGIN ** 2
        if not moved.any():
            return
        reach = self.radius + 2 * self.BROAD_MARGIN
        for i in np.flatnonzero(moved):
            c = centres[i]
            gap = np.maximum(self.lo - c, 0.0) + np.maximum(c - self.hi, 0.0)
            near = np.flatnonzero((gap * gap).sum(axis=1) <= reach * reach)
            dropped = np.setdiff1d(self._candidates[i], near)
            self.bristle[i, dropped] = 0.0
            self._candidates[i] = near
            self._anchor[i] = c
        self._anchor_list = self._anchor.tolist()
        self._pairs_s = np.concatenate([np.full(len(c), i) for i, c in enumerate(self._candidates)]).astype(int)
        self._pairs_b = np.concatenate(self._candidates).astype(int)
        self._lo_p, self._hi_p = self.lo[self._pairs_b], self.hi[self._pairs_b]
        self._touching = None
        self._pair_lists = None
        self._native_args = None

    # -- narrow phase -------------------------------------------------------------------------
    def geometry(self, centres: np.ndarray, s: np.ndarray, b: np.ndarray):
        """Penetration x, unit normal n (out of the box, towards the sphere centre) and contact
        point (on the box surface) of sphere `s[k]` against box `b[k]`; x <= 0 is no contact."""
        return self._geometry(centres[s], self.lo[b], self.hi[b])

    def _geometry(self, c: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        p = np.minimum(np.maximum(c, lo), hi)
        d = c - p
        dist = np.sqrt((d * d).sum(axis=1))
        x = self.radius - dist
        outside = dist > 1e-12
        if outside.all():
            return x, d / dist[:, None], p
        n = np.zeros_like(c)
        n[outside] = d[outside] / dist[outside, None]
        inside = ~outside  # centre inside a box: out through the nearest face
        depth = np.concatenate([c[inside] - lo[inside], hi[inside] - c[inside]], axis=1)
        face = np.argmin(depth, axis=1)
        rows = np.flatnonzero(inside)
        axis, upper = face % 3, face >= 3
        n[rows, axis] = np.where(upper, 1.0, -1.0)
        x[rows] = self.radius + depth[np.arange(len(rows)), face]
        p[rows, axis] = np.where(upper, hi[rows, axis], lo[rows, axis])
        return x, n, p

    def forces(self, centres: np.ndarray, v_lin: np.ndarray, omega: np.ndarray):
        """(total force per sphere (n, 3), sphere index (m,), force (m, 3), point (m, 3)) of the
        m active contacts, from the spheres' centres, centre velocities and angular velocities
        (world frame, (n, 3) each), all at the start of the step (`contacts` in arrays)."""
        vl, om = v_lin.tolist(), omega.tolist()
        out = self.contacts(centres.tolist(), [w + u for w, u in zip(om, vl)])
        if out is None:
            return self.forces_arrays(centres, v_lin, omega, refreshed=True)
        which, forces, points, total = out
        if not which:
            return np.zeros((self.n_spheres, 3)), self._pairs_s[:0], _EMPTY, _EMPTY
        return (np.array(total).reshape(self.n_spheres, 3), np.array(which), np.array(forces),
                np.array(points))

    def contacts(self, centres: list, spatial: list):
        """The contacts of one physics step in floats: `centres` the spheres' centres (n lists of
        3 floats), `spatial` their velocities [angular, linear] (n lists of 6), world frame, at
        the start of the step. Returns (sphere indices, forces, points, total): the m active
        contacts' spheres, forces and points (3-tuples) and the total force per sphere as a flat
        list of 3 n floats; None when a centre is inside a box (a deep penetration: then
        `forces_arrays(..., refreshed=True)` serves the step).

        A physics step has a handful of sphere-box pairs, too few for array operations to pay:
        they are computed one by one, with the same operations in the same order as
        `forces_arrays` (so bit for bit the same forces and bristles)."""
        if self._moved(centres):
            self._refresh(np.array(centres, dtype=float))
        if self._pair_lists is None:
            self._pair_lists = (self._pairs_s.tolist(), self._pairs_b.tolist(), self._lo_p.tolist(),
                                self._hi_p.tolist())
        ps, pb, plo, phi = self._pair_lists
        n = self.n_spheres
        if not ps:
            return [], [], [], [0.0] * (3 * n)
        geo = self._pair_geometry(centres, ps, plo, phi)
        if geo is None:
            return None
        touching = [g is not None and g[0] > 0 for g in geo]
        prev = self._touching
        if not all(touching):
            for k, t in enumerate(touching):  # a contact that ends forgets its bristle
                if not t and (prev is None or prev[k]):
                    self.bristle[ps[k], pb[k]] = 0.0
        self._touching = touching
        which, forces, points = self._pair_forces(geo, touching, ps, pb, spatial)
        if which == self._range:
            total = [c for f in forces for c in f]
        else:  # summed onto zeros in contact order, as np.add.at does
            total = [0.0] * (3 * n)
            for i, (fx, fy, fz) in zip(which, forces):
                total[3 * i] += fx
                total[3 * i + 1] += fy
                total[3 * i + 2] += fz
        return which, forces, points, total

    def contacts_native(self):
        """`contacts` by the C pair loop (`native`, not None) on `centres_in` and `spatial_in`:
        (which, force, point, total) with `which` a list and the others views of buffers that
        the next call overwrites: force and point (m, 3), total (3 n); None when a centre is
        inside a box (then `forces_arrays(..., refreshed=True)` serves the step)."""
        args = self._native_args
        if args is None:
            args = self._native_setup()
        touch = self._native_touch
        if self._touching is not touch:  # the Python paths ran last: carry their state over
            touch[:] = -1 if self._touching is None else np.asarray(self._touching, dtype=np.int8)
            self._touching = touch
        m = self.native(*args, 1)
        if m == -2:  # moved (`_moved`'s test): the broad phase, then the step without the test
            self._refresh(self.centres_in.copy())
            if self._native_args is None:
                args = self._native_setup()
            touch = self._native_touch
            m = self.native(*args, 0)
        if m < 0:
            self._touching = touch.astype(bool)
            return None
        return self._native_which[:m].tolist(), self._native_force[:m], self._native_point[:m], self._native_total

    def contacts_buffered(self):
        """The contacts of the spheres' states in `centres_in` and `spatial_in`: the C pair loop
        (`contacts_native`), else, with a centre inside a box, the array version. (which, force,
        point, total), which a list, total flat (3 n)."""
        out = self.contacts_native()
        if out is not None:
            return out
        sv = self.spatial_in
        total, which, force, point = self.forces_arrays(self.centres_in.copy(), sv[:, 3:].copy(), sv[:, :3].copy(),
                                                        refreshed=True)
        return which.tolist(), force, point, total.reshape(-1)

    def _native_setup(self) -> tuple:
        """The C function's arguments for the current pairs (rebuilt after `_refresh`)."""
        n_pairs = len(self._pairs_s)
        keep = [np.ascontiguousarray(a, dtype=dt) for a, dt in (
            (self._pairs_s, np.int64), (self._pairs_b, np.int64), (self._lo_p.reshape(-1, 3), float),
            (self._hi_p.reshape(-1, 3), float))]
        self._native_touch = np.full(n_pairs, -1, dtype=np.int8)
        if self._touching is not None:
            self._native_touch[:] = np.asarray(self._touching, dtype=np.int8)
        self._touching = self._native_touch
        self._native_prm = np.array([self.radius, self.params.stiffness, self.params.dissipation,
                                     self.params.tangential_stiffness, self.params.tangential_damping,
                                     self.dt, self.mu, self.BROAD_MARGIN ** 2 * (1.0 - 1e-9)])
        self._native_geo = np.zeros((max(n_pairs, 1), 7))
        self._native_which = np.zeros(max(n_pairs, 1), dtype=np.int64)
        self._native_force = np.zeros((max(n_pairs, 1), 3))
        self._native_point = np.zeros((max(n_pairs, 1), 3))
        self._native_total = np.zeros(3 * self.n_spheres)
        self._native_keep = keep  # the buffers the pointers point into
        ptr = lambda a: a.ctypes.data  # noqa: E731
        self._native_args = (n_pairs, *map(ptr, keep), ptr(self.centres_in), ptr(self.spatial_in),
                             ptr(self.bristle), self.bristle.shape[1], ptr(self._native_touch),
                             ptr(self._native_prm), self.n_spheres, ptr(self._native_geo),
                             ptr(self._native_which), ptr(self._native_force), ptr(self._native_point),
                             ptr(self._native_total), ptr(self._anchor))
        return self._native_args

    def _moved(self, cs: list) -> bool:
        """Whether a sphere has moved more than `BROAD_MARGIN` from where its candidate list was
        made, or nearly: `_refresh` decides with its own arithmetic, so a rounding here never
        keeps a refresh from happening."""
        margin_sq = self.BROAD_MARGIN ** 2 * (1.0 - 1e-9)
        for (cx, cy, cz), (ax, ay, az) in zip(cs, self._anchor_list):
            dx, dy, dz = cx - ax, cy - ay, cz - az
            if dx * dx + dy * dy + dz * dz > margin_sq:
                return True
        return False

    def _pair_geometry(self, cs: list, ps: list, plo: list, phi: list) -> list | None:
        """Per pair (penetration, normal, point on the box, sphere centre) as floats, in the
        operations of `_geometry`, or None for a pair surely apart (its centre more than the
        radius from the box, with room for rounding); None for all when a centre is inside a
        box."""
        radius, geo = self.radius, []
        apart_sq = radius * radius * (1.0 + 1e-9)
        for i, lo, hi in zip(ps, plo, phi):
            cx, cy, cz = cs[i]
            px = min(max(cx, lo[0]), hi[0])
            py = min(max(cy, lo[1]), hi[1])
            pz = min(max(cz, lo[2]), hi[2])
            dx, dy, dz = cx - px, cy - py, cz - pz
            dist_sq = dx * dx + dy * dy + dz * dz
            if dist_sq > apart_sq:  # sqrt is monotonic: radius - dist < 0
                geo.append(None)
                continue
            dist = math.sqrt(dist_sq)
            if not dist > 1e-12:
                return None
            geo.append((radius - dist, dx / dist, dy / dist, dz / dist, px, py, pz, cx, cy, cz))
        return geo

    def _pair_forces(self, geo: list, touching: list, ps: list, pb: list, spatial: list):
        """(sphere, force, point) of each touching pair, in the operations of `forces_arrays`;
        updates the bristles."""
        prm, bristles = self.params, self.bristle
        k_n, diss, k_t, c_t, dt, mu = (prm.stiffness, prm.dissipation, prm.tangential_stiffness,
                                       prm.tangential_damping, self.dt, self.mu)
        neg_k_t = -k_t
        which, forces, points = [], [], []
        for k in (k for k, t in enumerate(touching) if t):
            i, j = ps[k], pb[k]
            x, nx, ny, nz, px, py, pz, cx, cy, cz = geo[k]
            rx, ry, rz = px - cx, py - cy, pz - cz
            wx, wy, wz, ux, uy, uz = spatial[i]
            vx, vy, vz = ux + (wy * rz - wz * ry), uy + (wz * rx - wx * rz), uz + (wx * ry - wy * rx)
            vn = vx * nx + vy * ny + vz * nz
            fn = k_n * x * (1.0 - diss * vn)  # penetration rate is -vn
            if fn < 0.0:
                fn = 0.0
            tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
            bx, by, bz = bristles[i, j].tolist()
            bn = bx * nx + by * ny + bz * nz  # the bristle stays in the tangent plane
            bx, by, bz = bx - bn * nx, by - bn * ny, bz - bn * nz
            bx, by, bz = bx + tx * dt, by + ty * dt, bz + tz * dt
            fx, fy, fz = neg_k_t * bx - c_t * tx, neg_k_t * by - c_t * ty, neg_k_t * bz - c_t * tz
            f_sq = fx * fx + fy * fy + fz * fz
            limit = mu * fn
            if f_sq > limit * limit:
                scale = limit / math.sqrt(f_sq)
                fx, fy, fz = fx * scale, fy * scale, fz * scale
                bx, by, bz = fx / neg_k_t, fy / neg_k_t, fz / neg_k_t
            bristles[i, j] = (bx, by, bz)
            which.append(i)
            forces.append((fn * nx + fx, fn * ny + fy, fn * nz + fz))
            points.append((px, py, pz))
        return which, forces, points

    def forces_arrays(self, centres: np.ndarray, v_lin: np.ndarray, omega: np.ndarray,
                      refreshed: bool = False):
        """`forces` computed with array operations over all the pairs at once."""
        if not refreshed:
            self._refresh(centres)
        total = np.zeros((self.n_spheres, 3))
        s = self._pairs_s
        if len(s) == 0:
            return total, s, _EMPTY, _EMPTY
        c = centres[s]
        x, n, p = self._geometry(c, self._lo_p, self._hi_p)
        touching = x > 0
        b = self._pairs_b
        if not touching.all():
            lost = ~touching if self._touching is None else np.asarray(self._touching) & ~touching
            if lost.any():  # a contact that ends forgets its bristle
                self.bristle[s[lost], b[lost]] = 0.0
            self._touching = touching
            if not touching.any():
                return total, s[:0], _EMPTY, _EMPTY
            s, b, x, n, p, c = s[touching], b[touching], x[touching], n[touching], p[touching], c[touching]
        else:
            self._touching = touching
        prm = self.params
        r = p - c
        w = omega[s]
        v = v_lin[s] + np.column_stack((w[:, 1] * r[:, 2] - w[:, 2] * r[:, 1],
                                        w[:, 2] * r[:, 0] - w[:, 0] * r[:, 2],
                                        w[:, 0] * r[:, 1] - w[:, 1] * r[:, 0]))
        vn = (v * n).sum(axis=1)
        fn = prm.stiffness * x * (1.0 - prm.dissipation * vn)  # penetration rate is -vn
        np.maximum(fn, 0.0, out=fn)
        v_t = v - vn[:, None] * n
        bristle = self.bristle[s, b]
        bristle -= (bristle * n).sum(axis=1)[:, None] * n  # stays in the tangent plane
        bristle += v_t * self.dt
        f_t = -prm.tangential_stiffness * bristle - prm.tangential_damping * v_t
        f_t_sq = (f_t * f_t).sum(axis=1)
        limit = self.mu * fn
        slip = f_t_sq > limit * limit
        if slip.any():
            scale = limit[slip] / np.sqrt(f_t_sq[slip])
            f_t[slip] *= scale[:, None]
            bristle[slip] = f_t[slip] / -prm.tangential_stiffness
        self.bristle[s, b] = bristle
        f = fn[:, None] * n + f_t
        if len(s) == self.n_spheres and (s == self._arange).all():
            total = f
        else:
            np.add.at(total, s, f)
        return total, s, f, p


_EMPTY = np.zeros((0, 3))
