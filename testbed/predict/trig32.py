"""float32 sine, cosine, arctangent and arcsine that a compiled loop vectorises (numba).

The compiled propagator (testbed/predict/kernel.py) evaluates these for every particle at every
model step. Calls to the C library's sinf, atanf, ... are scalar and keep the loop from being
vectorised (about 15 ns each here, more than the whole step budget of a particle); these are
Cephes' single-precision polynomials (S. L. Moshier, Cephes Math Library, sinf.c, atanf.c,
asinf.c) written without branches, so that LLVM turns the loop over particles into SIMD code.

Accuracy (tests/test_predict_kernel.py checks these against float64 numpy on dense grids):
sin/cos within 1e-7 absolute for |x| <= 8192 rad (the propagator's headings stay within a few
turns of 0; the reduction by pi/4 in three parts is exact to float32 that far), atan within
3 ulp relative, asin within 3 ulp relative on [-1, 1]: the same order as numpy's own
float32 functions, which differ from the C library's by an ulp or two as well.

Every function takes and returns float32 scalars and is inlined into its caller.
"""

from __future__ import annotations

import numba as nb
import numpy as np

F32 = np.float32

_FOUR_OVER_PI = F32(4.0 / np.pi)
# pi / 4 in three parts (Cody-Waite), so that x - j pi/4 is exact to float32
_DP1, _DP2, _DP3 = F32(0.78515625), F32(2.4187564849853515625e-4), F32(3.77489497744594108e-8)
_S1, _S2, _S3 = F32(-1.9515295891e-4), F32(8.3321608736e-3), F32(-1.6666654611e-1)
_C1, _C2, _C3 = F32(2.443315711809948e-5), F32(-1.388731625493765e-3), F32(4.166664568298827e-2)
_T3P8, _TP8 = F32(2.414213562373095), F32(0.4142135623730950)  # tan(3 pi / 8), tan(pi / 8)
_A1, _A2, _A3, _A4 = (F32(8.05374449538e-2), F32(-1.38776856032e-1), F32(1.99777106478e-1),
                      F32(-3.33329491539e-1))
_B1, _B2, _B3, _B4, _B5 = (F32(4.2163199048e-2), F32(2.4181311049e-2), F32(4.5470025998e-2),
                           F32(7.4953002686e-2), F32(1.6666752422e-1))
_PIO2, _PIO4 = F32(np.pi / 2), F32(np.pi / 4)
_ZERO, _HALF, _ONE = F32(0.0), F32(0.5), F32(1.0)


@nb.njit(inline="always", error_model="numpy")
def sincos32(x):
    """(sin x, cos x) of a float32 angle x (rad)."""
    a = abs(x)
    j = np.int32(a * _FOUR_OVER_PI)
    j = (j + np.int32(1)) & np.int32(-2)  # the even octant nearest above: |r| <= pi / 4
    y = F32(j)
    r = ((a - y * _DP1) - y * _DP2) - y * _DP3
    z = r * r
    ps = ((_S1 * z + _S2) * z + _S3) * z * r + r
    pc = ((_C1 * z + _C2) * z + _C3) * z * z - _HALF * z + _ONE
    swap = (j & np.int32(2)) != 0
    s = pc if swap else ps
    c = ps if swap else pc
    s = -s if ((j & np.int32(4)) != 0) != (x < _ZERO) else s
    c = -c if ((j + np.int32(2)) & np.int32(4)) != 0 else c
    return s, c


@nb.njit(inline="always", error_model="numpy")
def atan32(x):
    """arctan x (rad) of a float32 x, in [-pi/2, pi/2]."""
    a = abs(x)
    big = a > _T3P8
    mid = a > _TP8
    y0 = _PIO2 if big else (_PIO4 if mid else _ZERO)
    r = (-_ONE / a) if big else ((a - _ONE) / (a + _ONE) if mid else a)
    z = r * r
    y = y0 + ((((_A1 * z + _A2) * z + _A3) * z + _A4) * z * r + r)
    return -y if x < _ZERO else y


@nb.njit(inline="always", error_model="numpy")
def asin32(x):
    """arcsin x (rad) of a float32 x in [-1, 1], in [-pi/2, pi/2]."""
    a = abs(x)
    big = a > _HALF
    zb = _HALF * (_ONE - a)
    z = zb if big else a * a
    r = np.sqrt(zb) if big else a
    p = ((((_B1 * z + _B2) * z + _B3) * z + _B4) * z + _B5) * z * r + r
    y = (_PIO2 - (p + p)) if big else p
    return -y if x < _ZERO else y
