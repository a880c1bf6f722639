"""The compliant contact's per-step pair loop in C (`CompliantContact.contacts_native`).

The C function does what `CompliantContact._pair_geometry`, the bristle reset and
`_pair_forces` do in Python floats, with the same operations in the same order, compiled with
`-ffp-contract=off` (no fused multiply-add), so its forces, points, totals and bristles are bit
for bit those of the Python path (tests/test_contact_native.py). It is compiled once per source
into the solver cache (`formulations.native`, checked before every load) with the C compiler the
generated solvers use; without a compiler `load` returns None and the Python path serves.
"""
from __future__ import annotations

import ctypes

from vsloco.formulations.native import CFLAGS, load_kernel

SOURCE = r"""
#include <math.h>
#include <stdint.h>

/* Returns the number m of active contacts; -1 when a sphere centre is inside a box, -2 when
   (check_moved set) a sphere has moved more than the margin, or nearly, from its anchor (the
   broad phase is due); nothing is changed then. prm: radius, k_n, dissipation, k_t, c_t, dt,
   mu, margin^2 (1 - 1e-9). touch: per pair 1 or 0 as last step, -1 when unknown. spatial: per
   sphere [angular, linear]. */
int vsloco_contacts(int64_t n_pairs, const int64_t *ps, const int64_t *pb, const double *plo,
                    const double *phi, const double *centres, const double *spatial,
                    double *bristle, int64_t n_boxes, signed char *touch, const double *prm,
                    int64_t n_spheres, double *geo, int64_t *which, double *force, double *point,
                    double *total, const double *anchor, int64_t check_moved)
{
    const double radius = prm[0], k_n = prm[1], diss = prm[2], k_t = prm[3], c_t = prm[4];
    const double dt = prm[5], mu = prm[6], margin_sq = prm[7];
    for (int64_t i = 0; check_moved && i < n_spheres; ++i) {  /* as CompliantContact._moved */
        double dx = centres[3 * i] - anchor[3 * i], dy = centres[3 * i + 1] - anchor[3 * i + 1];
        double dz = centres[3 * i + 2] - anchor[3 * i + 2];
        double d2 = dx * dx + dy * dy;
        d2 = d2 + dz * dz;
        if (d2 > margin_sq)
            return -2;
    }
    const double apart_sq = radius * radius * (1.0 + 1e-9);
    int all_touching = 1;
    for (int64_t k = 0; k < n_pairs; ++k) {
        const double *c = centres + 3 * ps[k], *lo = plo + 3 * k, *hi = phi + 3 * k;
        double *g = geo + 7 * k;
        double p[3], d[3];
        for (int a = 0; a < 3; ++a) {  /* min(max(c, lo), hi) as Python's min and max */
            double t = lo[a] > c[a] ? lo[a] : c[a];
            p[a] = hi[a] < t ? hi[a] : t;
            d[a] = c[a] - p[a];
        }
        double dist_sq = d[0] * d[0] + d[1] * d[1];
        dist_sq = dist_sq + d[2] * d[2];
        if (dist_sq > apart_sq) {
            g[0] = -1.0;  /* apart: not touching */
            all_touching = 0;
            continue;
        }
        double dist = sqrt(dist_sq);
        if (!(dist > 1e-12))
            return -1;
        g[0] = radius - dist;
        g[1] = d[0] / dist; g[2] = d[1] / dist; g[3] = d[2] / dist;
        g[4] = p[0]; g[5] = p[1]; g[6] = p[2];
        if (!(g[0] > 0)) all_touching = 0;
    }
    if (!all_touching) {
        for (int64_t k = 0; k < n_pairs; ++k) {  /* a contact that ends forgets its bristle */
            int t = geo[7 * k] > 0;
            if (!t && (touch[k] != 0)) {
                double *b = bristle + 3 * (ps[k] * n_boxes + pb[k]);
                b[0] = 0.0; b[1] = 0.0; b[2] = 0.0;
            }
        }
    }
    const double neg_k_t = -k_t;
    int64_t m = 0;
    for (int64_t k = 0; k < n_pairs; ++k) {
        const double *g = geo + 7 * k;
        int t = g[0] > 0;
        touch[k] = (signed char)t;
        if (!t) continue;
        int64_t i = ps[k];
        const double *c = centres + 3 * i, *w = spatial + 6 * i, *u = spatial + 6 * i + 3;
        double x = g[0], nx = g[1], ny = g[2], nz = g[3], px = g[4], py = g[5], pz = g[6];
        double rx = px - c[0], ry = py - c[1], rz = pz - c[2];
        double vx = u[0] + (w[1] * rz - w[2] * ry);
        double vy = u[1] + (w[2] * rx - w[0] * rz);
        double vz = u[2] + (w[0] * ry - w[1] * rx);
        double vn = vx * nx + vy * ny;
        vn = vn + vz * nz;
        double fn = k_n * x;
        fn = fn * (1.0 - diss * vn);
        if (fn < 0.0) fn = 0.0;
        double tx = vx - vn * nx, ty = vy - vn * ny, tz = vz - vn * nz;
        double *b = bristle + 3 * (i * n_boxes + pb[k]);
        double bx = b[0], by = b[1], bz = b[2];
        double bn = bx * nx + by * ny;
        bn = bn + bz * nz;
        bx = bx - bn * nx; by = by - bn * ny; bz = bz - bn * nz;
        bx = bx + tx * dt; by = by + ty * dt; bz = bz + tz * dt;
        double fx = neg_k_t * bx - c_t * tx, fy = neg_k_t * by - c_t * ty, fz = neg_k_t * bz - c_t * tz;
        double f_sq = fx * fx + fy * fy;
        f_sq = f_sq + fz * fz;
        double limit = mu * fn;
        if (f_sq > limit * limit) {
            double scale = limit / sqrt(f_sq);
            fx = fx * scale; fy = fy * scale; fz = fz * scale;
            bx = fx / neg_k_t; by = fy / neg_k_t; bz = fz / neg_k_t;
        }
        b[0] = bx; b[1] = by; b[2] = bz;
        which[m] = i;
        force[3 * m] = fn * nx + fx; force[3 * m + 1] = fn * ny + fy; force[3 * m + 2] = fn * nz + fz;
        point[3 * m] = px; point[3 * m + 1] = py; point[3 * m + 2] = pz;
        ++m;
    }
    int in_order = m == n_spheres;
    for (int64_t j = 0; in_order && j < m; ++j)
        in_order = which[j] == j;
    if (in_order) {
        for (int64_t j = 0; j < 3 * m; ++j) total[j] = force[j];
    } else {  /* summed onto zeros in contact order, as np.add.at does */
        for (int64_t j = 0; j < 3 * n_spheres; ++j) total[j] = 0.0;
        for (int64_t j = 0; j < m; ++j)
            for (int a = 0; a < 3; ++a) total[3 * which[j] + a] += force[3 * j + a];
    }
    return (int)m;
}
"""

_CFLAGS = CFLAGS


def load():
    """The C function (ctypes), or None (`formulations.native.load_kernel`)."""
    return load_kernel("contact_native", SOURCE, _CFLAGS, "vsloco_contacts",
                       [ctypes.c_int64, *[ctypes.c_void_p] * 7, ctypes.c_int64, ctypes.c_void_p,
                        ctypes.c_void_p, ctypes.c_int64, *[ctypes.c_void_p] * 6, ctypes.c_int64],
                       "VSLOCO_CONTACT_NATIVE")
