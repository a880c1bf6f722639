"""`z_stiffness_map`'s closed form (`variable_stiffness._plane_z_column`, three pitch joints per
leg) in C: the Python float path's operations in the same order, compiled with
`-ffp-contract=off` and `-fno-builtin` (libm's pow for Python's `** 2`, libm's sqrt for
math.sqrt), so A_p is bit for bit the Python path's (tests/test_stiffness_native.py). Built once
into the solver cache (`formulations.native`); without a C compiler, or with
`VSLOCO_STIFFNESS_NATIVE=0`, `load` returns None and the Python path serves.
"""
from __future__ import annotations

import ctypes

from vsloco.formulations.native import CFLAGS, load_kernel

SOURCE = r"""
#include <math.h>
#include <stdint.h>

/* sub: the (3n x 3n) row-major pitch columns of the contact Jacobian (jc_act[:, pitch]); a: the
   (n x 3n) output, zero off the legs' blocks (the caller's). rc2: PINV_RCOND ** 2. Returns 0, or
   -1 when a leg's block does not span its plane (the caller takes the pseudo-inverse). */
int vsloco_z_map(int64_t n, const double *sub, double rc2, double *a)
{
    static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    const int64_t w = 3 * n;
    for (int64_t i = 0; i < n; ++i) {
        double c[3][3];  /* c[j]: column j of the leg's block */
        for (int j = 0; j < 3; ++j)
            for (int r = 0; r < 3; ++r)
                c[j][r] = sub[(3 * i + r) * w + 3 * i + j];
        double best = -1.0, nx = 0.0, ny = 0.0, nz = 0.0;
        for (int t = 0; t < 3; ++t) {
            const double *p = c[pairs[t][0]], *q = c[pairs[t][1]];
            double n0 = p[1] * q[2] - p[2] * q[1], n1 = p[2] * q[0] - p[0] * q[2];
            double n2 = p[0] * q[1] - p[1] * q[0];
            double size = n0 * n0 + n1 * n1 + n2 * n2;
            if (size > best) { best = size; nx = n0; ny = n1; nz = n2; }
        }
        double len[3];
        for (int j = 0; j < 3; ++j)
            len[j] = c[j][0] * c[j][0] + c[j][1] * c[j][1] + c[j][2] * c[j][2];
        int k = 0;  /* the first longest column, as lengths.index(max(lengths)) */
        for (int j = 1; j < 3; ++j)
            if (len[j] > len[k]) k = j;
        if (!(best > 0.0 && len[k] > 0.0))
            return -1;
        double na = sqrt(best);
        double ax = nx / na, ay = ny / na, az = nz / na;
        double nk = sqrt(len[k]);
        double ux = c[k][0] / nk, uy = c[k][1] / nk, uz = c[k][2] / nk;
        double vx = ay * uz - az * uy, vy = az * ux - ax * uz, vz = ax * uy - ay * ux;
        double c1[3], c2[3];
        for (int j = 0; j < 3; ++j) {
            c1[j] = ux * c[j][0] + uy * c[j][1] + uz * c[j][2];
            c2[j] = vx * c[j][0] + vy * c[j][1] + vz * c[j][2];
        }
        double g00 = c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2];
        double g01 = c1[0] * c2[0] + c1[1] * c2[1] + c1[2] * c2[2];
        double g11 = c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2];
        double det = g00 * g11 - g01 * g01;
        double trace = g00 + g11;
        if (!(det > rc2 * trace * trace))
            return -1;
        double y0 = (g11 * uz - g01 * vz) / det, y1 = (g00 * vz - g01 * uz) / det;
        for (int j = 0; j < 3; ++j)
            a[i * w + 3 * i + j] = pow(fabs(c1[j] * y0 + c2[j] * y1), 2.0);  /* Python squares |x| */
    }
    return 0;
}
"""

_CFLAGS = (*CFLAGS, "-fno-builtin")


def load():
    """The C function (ctypes), or None (`formulations.native.load_kernel`)."""
    return load_kernel("stiffness_native", SOURCE, _CFLAGS, "vsloco_z_map",
                       [ctypes.c_int64, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p],
                       "VSLOCO_STIFFNESS_NATIVE")
