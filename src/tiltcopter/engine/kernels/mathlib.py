"""Branch-free sine, cosine and arc tangent that vectorise across a chunk, and the
small helpers every kernel uses (a quaternion's rotation, a clip)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..random import _C, _S, _tail
from .compiler import _OPT, _fma

__all__ = ["SMALL_TURN", "_AP", "_AQ", "_MOREBITS", "_PIO2_1", "_PIO2_2", "_PIO2_3", "_TWO_OVER_PI", "_clip",
           "_rot", "_sincos_small", "atan2_array", "atan2v", "sincos", "sincos_array"]


# ---- sine and cosine that vectorise ----------------------------------------------------
# Cody-Waite reduction by pi/2 in three parts (exact products for |x| < 2^20 pi/2) and
# Taylor series on [-pi/4, pi/4] whose first omitted term is below 5e-17.
_PIO2_1 = 1.57079632673412561417e+00


_PIO2_2 = 6.07710050650619224932e-11


_PIO2_3 = 2.02226624871116645580e-21


_TWO_OVER_PI = 6.36619772367581382433e-01


@nb.njit(forceinline=True, **_OPT)
def sincos(x):
    """``(sin x, cos x)`` within 2 ulp of libm for ``|x| < 1e6`` rad; branch-free so it vectorises.
    The series in fused multiply-adds (``random._tail``, as the draws')."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = _fma(r * z, _tail(z, _S), r)
    c = _fma(z, _tail(z, _C), 1.0)
    q = n - 4.0 * np.floor(n * 0.25)
    swap = (q == 1.0) | (q == 3.0)
    s_sign = -1.0 if q >= 2.0 else 1.0
    c_sign = -1.0 if (q == 1.0) | (q == 2.0) else 1.0
    sn = c if swap else s
    cn = s if swap else c
    return s_sign * sn, c_sign * cn


@nb.njit(forceinline=True, **_OPT)
def _sincos_small(d):
    """``(sin d, cos d)`` for ``|d| <= SMALL_TURN`` by Taylor series (truncation below 3e-18):
    the few multiply-adds of an RK4 stage's servo-angle increment."""
    z = d * d
    ps = _fma(z, _fma(z, _fma(z, _fma(z, -1.0 / 39916800, 1.0 / 362880), -1.0 / 5040), 1.0 / 120), -1.0 / 6)
    pc = _fma(z, _fma(z, _fma(z, _fma(z, _fma(z, 1.0 / 479001600, -1.0 / 3628800), 1.0 / 40320), -1.0 / 720),
                      1.0 / 24), -0.5)
    return _fma(d * z, ps, d), _fma(z, pc, 1.0)


SMALL_TURN = 0.25


# atan on [0, 1] (Cephes atan: x + x z P(z) / Q(z) on [0, 0.66], (x - 1) / (x + 1) above)
_AP = (-8.750608600031904122785e-01, -1.615753718733365076637e+01, -7.500855792314704667340e+01,
       -1.228866684490136173410e+02, -6.485021904942025371773e+01)


_AQ = (2.485846490142306297962e+01, 1.650270098316988542046e+02, 4.328810604912902668951e+02,
       4.853903996359136964868e+02, 1.945506571482613964425e+02)


_MOREBITS = 6.123233995736765886130e-17


@nb.njit(forceinline=True, **_OPT)
def atan2v(y, x):
    """``atan2(y, x)`` within 2 ulp of libm for finite ``x, y``; branch-free so it vectorises
    (``atan2v(0, 0) = 0``, signed like ``y``); the rational's polynomials in fused multiply-adds."""
    ax = abs(x)
    ay = abs(y)
    hi = max(ax, ay)
    t = min(ax, ay) / hi if hi > 0.0 else 0.0
    big = t > 0.66
    u = (t - 1.0) / (t + 1.0) if big else t
    z = u * u
    num = _fma(_fma(_fma(_fma(_AP[0], z, _AP[1]), z, _AP[2]), z, _AP[3]), z, _AP[4])
    den = _fma(_fma(_fma(_fma(z + _AQ[0], z, _AQ[1]), z, _AQ[2]), z, _AQ[3]), z, _AQ[4])
    r = u + u * (z * num / den)
    r = (0.25 * math.pi + (r + 0.5 * _MOREBITS)) if big else r
    r = (0.5 * math.pi - r) if ay > ax else r
    r = (math.pi - r) if math.copysign(1.0, x) < 0.0 else r
    return math.copysign(r, y)


@nb.njit(**_OPT)
def atan2_array(y, x, out):
    """``out[:] = atan2v(y, x)`` (for tests)."""
    for j in range(x.shape[0]):
        out[j] = atan2v(y[j], x[j])


@nb.njit(**_OPT)
def sincos_array(x, s, c):
    """``s[:] = sin(x)``, ``c[:] = cos(x)`` with ``sincos`` (for tests)."""
    for j in range(x.shape[0]):
        s[j], c[j] = sincos(x[j])


@nb.njit(forceinline=True, **_OPT)
def _rot(qx, qy, qz, qw):
    """``R_WB`` of the unit quaternion ``q_WB`` (scalar last), row by row (9 scalars)."""
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


@nb.njit(forceinline=True, **_OPT)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)
