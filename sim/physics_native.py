"""The compliant physics step's work outside DART in C (`World.step` under compliant contact).

From DART's generalized positions and velocities (`Skeleton.getPositions/getVelocities`, DART's
dof order) one call computes the feet' centres and spatial velocities [angular, linear] (world
frame, at the centres: what `getTransform().translation()` and `getSpatialVelocity(World,
World)` give) by forward kinematics over the joint transforms read from DART once
(`PhysicsModel`), runs the compliant contact's pair loop on them (`sim.contact_native`'s C
function, compiled into the same library, so the contact forces are exactly those it computes
from the same centres and velocities), and maps the contact forces to generalized forces,
tau = sum_i J_i(p_i)^T f_i (J_i the linear Jacobian of the contact point p_i, fixed to foot
i, w.r.t. DART's generalized velocities), added to the joint torques: one `setForces` replaces
DART's external forces. The physics is DART's applying those forces; the numbers differ from
it by round-off.

DART's conventions, measured with dartpy 6.20 (tests/test_physics_native.py checks them at
random states): the root FreeJoint's positions are [rotation vector, translation] of the pelvis
(its joint transforms are identities: checked at set-up; the rotation is Rodrigues' formula,
and I + K + K^2 / 2 below 1e-3 rad, as DART's expMapRot has it), its velocities the pelvis'
[angular, linear] velocity at its origin, world frame; a revolute joint's child transform is
T_parent * T_parent_to_joint * Rot(axis, q) * T_child_to_joint^-1, a weld joint's the same
without the rotation.

`load` returns None without a C compiler or with `VSLOCO_PHYSICS_NATIVE=0`; the world then
reads the feet from DART and applies the forces with `addExtForce`.
"""
from __future__ import annotations

import ctypes

import numpy as np

from vsloco.formulations.native import CFLAGS, load_kernel, loaded_library
from vsloco.sim import contact_native

_KERNEL = r"""
/* Per body in the workspace: R (9, row major), p (3), joint axis a (3, world), joint point j
   (3, world), angular w (3), linear v (3, at p); world frame. */
#define WS 24

/* Model (int64 words; pointers as integers): n_bodies, n_feet, n_dofs, parent*, dof*
   (>= 0 revolute, -1 weld, -2 the root FreeJoint), tp* (12 per body: R row major, t),
   tc* (12 per body: the inverse of the child-to-joint transform), axis* (3 per body), foot*
   (body index per foot), ws*, centres*, spatial*, base* (n_dofs: joint torques), gen*
   (n_dofs: output). */
typedef struct {
    int64_t nb, nw, nd;
    const int64_t *parent, *dof;
    const double *tp, *tc, *axis;
    const int64_t *foot;
    double *ws, *centres, *spatial;
    const double *base;
    double *gen;
} model_t;

static model_t unpack(const int64_t *m)
{
    model_t o;
    o.nb = m[0]; o.nw = m[1]; o.nd = m[2];
    o.parent = (const int64_t *)(intptr_t)m[3]; o.dof = (const int64_t *)(intptr_t)m[4];
    o.tp = (const double *)(intptr_t)m[5]; o.tc = (const double *)(intptr_t)m[6];
    o.axis = (const double *)(intptr_t)m[7]; o.foot = (const int64_t *)(intptr_t)m[8];
    o.ws = (double *)(intptr_t)m[9]; o.centres = (double *)(intptr_t)m[10];
    o.spatial = (double *)(intptr_t)m[11]; o.base = (const double *)(intptr_t)m[12];
    o.gen = (double *)(intptr_t)m[13];
    return o;
}

static void mul33(const double *A, const double *B, double *C)
{
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
}

static void mulv(const double *A, const double *x, double *y)
{
    for (int r = 0; r < 3; ++r)
        y[r] = A[3 * r] * x[0] + A[3 * r + 1] * x[1] + A[3 * r + 2] * x[2];
}

static void cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rodrigues: rotation by angle th about unit axis k, given sin and 1 - cos. */
static void rodrigues(const double *k, double s, double c1, double *R)
{
    double x = k[0], y = k[1], z = k[2];
    R[0] = 1.0 - c1 * (y * y + z * z); R[1] = c1 * x * y - s * z;         R[2] = c1 * x * z + s * y;
    R[3] = c1 * x * y + s * z;         R[4] = 1.0 - c1 * (x * x + z * z); R[5] = c1 * y * z - s * x;
    R[6] = c1 * x * z - s * y;         R[7] = c1 * y * z + s * x;         R[8] = 1.0 - c1 * (x * x + y * y);
}

static void fk(const model_t *M, const double *pos, const double *vel)
{
    for (int64_t b = 0; b < M->nb; ++b) {
        double *o = M->ws + WS * b;
        double *R = o, *p = o + 9, *a = o + 12, *j = o + 15, *w = o + 18, *v = o + 21;
        int64_t d = M->dof[b];
        if (d == -2) {
            const double *r = pos;
            double th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            if (th < 1e-3) {  /* DART's expMapRot: I + K + K^2 / 2 below 1e-3 rad */
                double K[9] = {0.0, -r[2], r[1], r[2], 0.0, -r[0], -r[1], r[0], 0.0}, K2[9];
                mul33(K, K, K2);
                for (int i = 0; i < 9; ++i) R[i] = K[i] + 0.5 * K2[i];
                R[0] += 1.0; R[4] += 1.0; R[8] += 1.0;
            } else {
                double k[3] = {r[0] / th, r[1] / th, r[2] / th};
                rodrigues(k, sin(th), 1.0 - cos(th), R);
            }
            for (int i = 0; i < 3; ++i) {
                p[i] = pos[3 + i]; w[i] = vel[i]; v[i] = vel[3 + i]; a[i] = 0.0; j[i] = p[i];
            }
            continue;
        }
        const double *P = M->ws + WS * M->parent[b];
        const double *tp = M->tp + 12 * b, *tc = M->tc + 12 * b;
        double Rj[9], t[3], Rc[9];
        mul33(P, tp, Rj);
        mulv(P, tp + 9, t);
        for (int i = 0; i < 3; ++i) j[i] = P[9 + i] + t[i];
        if (d >= 0) {
            double Q[9], RjQ[9];
            double q = pos[d];
            rodrigues(M->axis + 3 * b, sin(q), 1.0 - cos(q), Q);
            mul33(Rj, Q, RjQ);
            mulv(Rj, M->axis + 3 * b, a);
            for (int i = 0; i < 9; ++i) Rc[i] = RjQ[i];
        } else {
            for (int i = 0; i < 9; ++i) Rc[i] = Rj[i];
            a[0] = a[1] = a[2] = 0.0;
        }
        mul33(Rc, tc, R);
        mulv(Rc, tc + 9, t);
        for (int i = 0; i < 3; ++i) p[i] = j[i] + t[i];
        const double *pp = P + 9, *pw = P + 18, *pv = P + 21;
        double r[3] = {p[0] - pp[0], p[1] - pp[1], p[2] - pp[2]}, wr[3];
        cross(pw, r, wr);
        for (int i = 0; i < 3; ++i) { w[i] = pw[i]; v[i] = pv[i] + wr[i]; }
        if (d >= 0) {
            double qd = vel[d], rj[3] = {p[0] - j[0], p[1] - j[1], p[2] - j[2]}, ar[3];
            cross(a, rj, ar);
            for (int i = 0; i < 3; ++i) { w[i] += qd * a[i]; v[i] += qd * ar[i]; }
        }
    }
    for (int64_t i = 0; i < M->nw; ++i) {
        const double *o = M->ws + WS * M->foot[i];
        for (int k = 0; k < 3; ++k) {
            M->centres[3 * i + k] = o[9 + k];
            M->spatial[6 * i + k] = o[18 + k];
            M->spatial[6 * i + 3 + k] = o[21 + k];
        }
    }
}

/* gen = base + sum_c J(point_c on foot which[c])^T force_c, over the workspace's state. */
static void jtf(const model_t *M, int64_t m, const int64_t *which, const double *force,
                const double *point)
{
    for (int64_t i = 0; i < M->nd; ++i) M->gen[i] = M->base[i];
    for (int64_t c = 0; c < m; ++c) {
        const double *f = force + 3 * c, *x = point + 3 * c;
        for (int64_t b = M->foot[which[c]]; b >= 0; b = M->parent[b]) {
            const double *o = M->ws + WS * b;
            int64_t d = M->dof[b];
            if (d >= 0) {
                const double *a = o + 12, *j = o + 15;
                double r[3] = {x[0] - j[0], x[1] - j[1], x[2] - j[2]}, rf[3];
                cross(r, f, rf);
                M->gen[d] += a[0] * rf[0] + a[1] * rf[1] + a[2] * rf[2];
            } else if (d == -2) {
                const double *p = o + 9;
                double r[3] = {x[0] - p[0], x[1] - p[1], x[2] - p[2]}, rf[3];
                cross(r, f, rf);
                for (int i = 0; i < 3; ++i) { M->gen[i] += rf[i]; M->gen[3 + i] += f[i]; }
            }
        }
    }
}

int vsloco_fk(const int64_t *model, const double *pos, const double *vel)
{
    model_t M = unpack(model);
    fk(&M, pos, vel);
    return 0;
}

int vsloco_jtf(const int64_t *model, int64_t m, const int64_t *which, const double *force,
               const double *point)
{
    model_t M = unpack(model);
    jtf(&M, m, which, force, point);
    return 0;
}

/* The step: fk, the pair loop (`vsloco_contacts` with the packed arguments c, check_moved
   set), jtf. Returns the pair loop's result; when negative, only the centres and velocities
   (and the workspace) have been written. */
int vsloco_physics(const int64_t *model, const int64_t *c, const double *pos, const double *vel)
{
    model_t M = unpack(model);
    fk(&M, pos, vel);
#define P(k, T) ((T)(intptr_t)c[k])
    int m = vsloco_contacts(c[0], P(1, const int64_t *), P(2, const int64_t *), P(3, const double *),
                            P(4, const double *), P(5, const double *), P(6, const double *),
                            P(7, double *), c[8], P(9, signed char *), P(10, const double *), c[11],
                            P(12, double *), P(13, int64_t *), P(14, double *), P(15, double *),
                            P(16, double *), P(17, const double *), 1);
#undef P
    if (m < 0)
        return m;
    jtf(&M, m, (const int64_t *)(intptr_t)c[13], (const double *)(intptr_t)c[14],
        (const double *)(intptr_t)c[15]);
    return m;
}
"""

SOURCE = contact_native.SOURCE + _KERNEL
_CFLAGS = CFLAGS
_STEM = "physics_native"


def load():
    """The library's step function `vsloco_physics` (ctypes), or None
    (`formulations.native.load_kernel`); `fk` and `jtf` come from the same library."""
    return load_kernel(_STEM, SOURCE, _CFLAGS, "vsloco_physics", [ctypes.c_void_p] * 4,
                       "VSLOCO_PHYSICS_NATIVE")


def _tree(skel) -> tuple:
    """Per body of `skel` (DART's body order, parents first): parent body, dof (-2 the root
    FreeJoint, -1 a weld joint), parent-to-joint transform and inverse child-to-joint
    transform (12 each: R row major, t), revolute axis; ValueError where the kernel does not
    take the tree."""
    nb = skel.getNumBodyNodes()
    parent = np.full(nb, -1, dtype=np.int64)
    dof = np.full(nb, -1, dtype=np.int64)
    tp = np.zeros((nb, 12))
    tc = np.zeros((nb, 12))
    axis = np.zeros((nb, 3))
    for b in range(nb):
        body = skel.getBodyNode(b)
        joint = body.getParentJoint()
        kind = joint.getType()
        par = body.getParentBodyNode()
        Tp = joint.getTransformFromParentBodyNode().matrix()
        Tc = joint.getTransformFromChildBodyNode().matrix()
        if kind == "FreeJoint":
            if par is not None or b != 0 or not (np.array_equal(Tp, np.eye(4)) and np.array_equal(Tc, np.eye(4))):
                raise ValueError("the kernel takes a FreeJoint root with identity joint transforms")
            if [joint.getIndexInSkeleton(k) for k in range(6)] != list(range(6)):
                raise ValueError("the root's dofs are not DART's first six")
            dof[b] = -2
            continue
        if par is None or par.getIndexInSkeleton() >= b:
            raise ValueError("bodies are not in tree order")
        parent[b] = par.getIndexInSkeleton()
        if kind == "RevoluteJoint":
            dof[b] = joint.getIndexInSkeleton(0)
            axis[b] = joint.getAxis()
        elif kind != "WeldJoint":
            raise ValueError(f"the kernel does not take a {kind}")
        Tci = np.linalg.inv(Tc)
        tp[b, :9], tp[b, 9:] = Tp[:3, :3].reshape(-1), Tp[:3, 3]
        tc[b, :9], tc[b, 9:] = Tci[:3, :3].reshape(-1), Tci[:3, 3]
    return parent, dof, tp, tc, axis


class PhysicsModel:
    """DART's kinematic tree of `skel` as the kernel's arrays, and the kernel's buffers: the
    feet' centres and spatial velocities are written into `centres` and `spatial` (the
    compliant contact's `centres_in` and `spatial_in`), the generalized forces into `gen`
    from the joint torques in `base` (DART's dof order)."""

    def __init__(self, fn, skel, feet, centres: np.ndarray, spatial: np.ndarray,
                 base: np.ndarray) -> None:
        parent, dof, tp, tc, axis = _tree(skel)
        nb, nd = len(parent), skel.getNumDofs()
        self.n_dofs = nd
        self.foot_bodies = np.array([w.getIndexInSkeleton() for w in feet], dtype=np.int64)
        self.centres, self.spatial, self.base = centres, spatial, base
        self.gen = np.zeros(nd)
        """N, Nm. The generalized forces of the last step (DART's dof order)."""
        self.ws = np.zeros((nb, 24))
        self._keep = (parent, dof, tp, tc, axis)
        nw = len(feet)
        for a, shape in ((centres, (nw, 3)), (spatial, (nw, 6)), (base, (nd,))):
            if not (a.flags.c_contiguous and a.dtype == np.float64 and a.shape == shape):
                raise ValueError(f"buffers must be C-contiguous float64 of shapes (n_feet, 3), "
                                 f"(n_feet, 6) and (n_dofs,); got {a.shape}")
        ptr = lambda a: a.ctypes.data  # noqa: E731
        self.words = np.array([nb, len(feet), nd, ptr(parent), ptr(dof), ptr(tp), ptr(tc), ptr(axis),
                               ptr(self.foot_bodies), ptr(self.ws), ptr(centres), ptr(spatial),
                               ptr(base), ptr(self.gen)], dtype=np.int64)
        self.ptr = self.words.ctypes.data
        self.step = fn
        """The C step: step(ptr, contact_words(args), positions*, velocities*) -> the pair
        loop's result (m >= 0: `gen` written; -1, -2: only `centres` and `spatial`)."""
        lib = loaded_library(_STEM)  # the library `fn` came from
        if lib is None:
            raise ValueError("the physics kernel's library is not loaded (physics_native.load)")
        self._fk = getattr(lib, "vsloco_fk")
        self._fk.restype, self._fk.argtypes = ctypes.c_int, [ctypes.c_void_p] * 3
        self._jtf = getattr(lib, "vsloco_jtf")
        self._jtf.restype = ctypes.c_int
        self._jtf.argtypes = [ctypes.c_void_p, ctypes.c_int64, *[ctypes.c_void_p] * 3]
        self._contact_words = np.zeros(18, dtype=np.int64)
        self._contact_ptr = self._contact_words.ctypes.data
        self._contact_args: tuple | None = None

    def fk(self, pos: np.ndarray, vel: np.ndarray) -> None:
        """The feet' centres and spatial velocities into `centres` and `spatial`, from DART's
        generalized positions and velocities."""
        pos = np.ascontiguousarray(pos, dtype=float)
        vel = np.ascontiguousarray(vel, dtype=float)
        if pos.shape != (self.n_dofs,) or vel.shape != (self.n_dofs,):
            raise ValueError(f"positions and velocities must have {self.n_dofs} entries")
        self._fk(self.ptr, pos.ctypes.data, vel.ctypes.data)

    def jtf(self, which, force, point) -> np.ndarray:
        """`gen` = `base` + the contact forces' generalized forces at the state of the last `fk`
        (or step): forces (m, 3) at world points (m, 3) on the feet `which` (m,)."""
        which = np.ascontiguousarray(which, dtype=np.int64).reshape(-1)
        force = np.ascontiguousarray(force, dtype=float)
        point = np.ascontiguousarray(point, dtype=float)
        m = len(which)
        if force.shape != (m, 3) or point.shape != (m, 3):
            raise ValueError(f"force and point must be ({m}, 3) for {m} contacts")
        if m and not (0 <= which.min() and which.max() < len(self.foot_bodies)):
            raise ValueError(f"foot indices must lie in [0, {len(self.foot_bodies)})")
        self._jtf(self.ptr, len(which), which.ctypes.data, force.ctypes.data, point.ctypes.data)
        return self.gen

    def contact_words(self, args: tuple) -> int:
        """The address of the pair loop's arguments `args` (`CompliantContact._native_args`)
        packed as int64 words, repacked when they change."""
        if args is not self._contact_args:
            # the pair loop must read the buffers the kinematics write, for these feet
            if (args[5], args[6], args[11]) != (self.centres.ctypes.data, self.spatial.ctypes.data,
                                                len(self.foot_bodies)):
                raise ValueError("the contact's buffers are not the kernel's")
            self._contact_words[:] = args
            self._contact_args = args
        return self._contact_ptr
