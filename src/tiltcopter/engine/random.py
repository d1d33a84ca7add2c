"""Counter-based normals: vehicle ``seed``, stream ``s`` and draw index ``n`` give one number.

``key(seed, s) = mix(mix(seed + G) + (s + 1) G)``; draws ``2m`` and ``2m + 1`` are the
Box-Muller pair ``sqrt(-2 log u1) (cos, sin)(2 pi u2)`` of ``u1 = (h(2m) >> 11 + 0.5) 2^-53``
(in (0, 1)) and ``u2 = (h(2m + 1) >> 11) 2^-53``, ``h(c) = mix(key + (c + 1) G)`` (SplitMix64:
``G`` the golden-ratio increment, ``mix`` its finaliser; all arithmetic mod 2^64).  A pair
costs one hash pair, one log and one square root for two numbers.  A draw depends on
nothing but (seed, stream, index), so a vehicle's noise does not depend on the batch it is
in, its position there, or how many numbers other components drew.

``log``, ``cos`` and ``sin`` are this module's own branch-free forms (``log_unit``, ``cos_turn``,
``sin_turn``: within 1 ulp of libm), their polynomials in explicit fused multiply-adds
(``_fma``), so that a draw has the same bits in scalar code and in every vector lane, and the
compiled draw vectorises across vehicles.  The compiled scalar functions define the draws
(``normal_pair``); NumPy has no fused multiply-add, so ``normals`` and ``normals_of``, which the
NumPy reference engine and the set-up draw with, call them compiled (``normals_of_nb``).

Draw indices per stream (``plant.sensors`` stream numbers): IMU ``0..5`` turn-on biases, then
``6 + 12 j + slot`` for sample ``j`` (slots as ``plant.sensors.imu_measure``); pose
``6 j + slot``; wind ``0..4`` the initial turbulence state, ``5 (k + 1) + slot`` for step ``k``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import cgutils
from numba.core import types as nbt
from numba.extending import intrinsic

from ..errors import InputError

__all__ = ["stream_key", "stream_keys", "stream_key_rows", "normals", "normals_of", "normals_of_nb", "normal", "normal_pair", "log_unit",
           "cos_turn", "sin_turn"]

_G = 0x9E3779B97F4A7C15
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_MASK = (1 << 64) - 1

# log: x = 2^e m, m in [sqrt(1/2), sqrt(2)); log m = f - (f^2/2 - s (f^2/2 + R(s^2))), s = f / (2 + f)
_LN2_HI = 6.93147180369123816490e-01      # ln 2 with 32 low bits zero: e * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_SQRT_HALF = 0.70710678118654752440
_LG = (6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01, 2.222219843214978396e-01,
       1.818357216161805012e-01, 1.531383769920937332e-01, 1.479819860511658591e-01)
_TWO_PI = 2.0 * math.pi
# Taylor coefficients of sin and cos on [-pi/4, pi/4] (first omitted term below 5e-17)
_S = (-1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800, 1.0 / 6227020800, -1.0 / 1307674368000,
      1.0 / 355687428096000)
_C = (-0.5, 1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800, 1.0 / 479001600, -1.0 / 87178291200,
      1.0 / 20922789888000)


def sin_tail(z):
    """``(sin r / r - 1) / r^2`` at ``z = r^2`` by the Taylor series above (first omitted term
    below 1e-17 for ``|r| <= 1``): ``sin r = r + r z sin_tail(z)``.  Plain arithmetic (no fused
    multiply-adds), compiled as ``sin_tail_nb`` for the controller's and estimator's rotation
    series; the draws and ``kernels.mathlib.sincos`` take the same series in FMAs (``_tail``)."""
    return _S[0] + z * (_S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * (_S[5] + z * (_S[6] + z * _S[7]))))))


def cos_tail(z):
    """``(cos r - 1) / r^2`` at ``z = r^2``: ``cos r = 1 + z cos_tail(z)``; as ``sin_tail``."""
    return _C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * (_C[4] + z * (_C[5] + z * (_C[6] + z * _C[7]))))))


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``fma``): one instruction on FMA hardware and the same
    bits in scalar code and in every vector lane, where contraction is LLVM's choice by context."""
    if not all(isinstance(x, (nbt.Float, nbt.Integer)) for x in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        f8 = nbt.float64
        v = [context.cast(builder, x, t, f8) for x, t in zip(args, signature.args)]
        d = context.get_value_type(f8)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, v)
    return nbt.float64(a, b, c), codegen


@nb.njit(forceinline=True, cache=True, error_model="numpy")
def _tail(z, a):
    """``a[0] + z (a[1] + ... + z a[7])`` (the series of ``sin_tail`` and ``cos_tail``) by Horner's
    rule in fused multiply-adds: half the latency of a multiply then an add, and half the
    instructions (the draws and ``kernels.mathlib.sincos``)."""
    return _fma(z, _fma(z, _fma(z, _fma(z, _fma(z, _fma(z, _fma(z, a[7], a[6]), a[5]), a[4]), a[3]), a[2]), a[1]),
                a[0])


sin_tail_nb = nb.njit(forceinline=True, cache=True, error_model="numpy")(sin_tail)
cos_tail_nb = nb.njit(forceinline=True, cache=True, error_model="numpy")(cos_tail)


def _mix_int(z: int) -> int:
    z &= _MASK
    z = ((z ^ (z >> 30)) * _M1) & _MASK
    z = ((z ^ (z >> 27)) * _M2) & _MASK
    return z ^ (z >> 31)


def stream_key(seed: int, stream: int) -> int:
    """The 64-bit key of one vehicle's stream (``seed``, ``stream`` non-negative ints)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"a vehicle seed must be a non-negative integer, got {seed!r}")
    return _mix_int(_mix_int(int(seed) + _G) + (int(stream) + 1) * _G)


def stream_keys(seeds, stream: int) -> np.ndarray:
    """``stream_key`` of every seed, (B,) uint64 (``seeds`` (B,) non-negative ints)."""
    s = np.asarray(seeds)
    if s.ndim != 1 or not (np.issubdtype(s.dtype, np.integer) or s.size == 0) or np.any(s < 0):
        raise InputError(f"seeds must be non-negative integers, got {seeds!r}")
    if s.size <= 16:        # Python's integers beat NumPy's call overheads on a few seeds
        return np.array([stream_key(int(x), stream) for x in s], dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = _mix(s.astype(np.uint64) + np.uint64(_G))
        return _mix(z + np.uint64(((stream + 1) * _G) & _MASK))


def stream_key_rows(seeds, streams: int = 3) -> np.ndarray:
    """``(B, streams)`` uint64: ``stream_keys(seeds, j)`` for ``j < streams`` (a run's IMU, pose and
    wind streams), with the seeds checked once."""
    if len(seeds) <= 16 and all(type(x) is int and x >= 0 for x in seeds):
        return np.array([[stream_key(x, j) for j in range(streams)] for x in seeds], dtype=np.uint64).reshape(-1, streams)
    s = np.asarray(seeds)
    return np.stack([stream_keys(s, j) for j in range(streams)], axis=1)


def _mix(z):
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
    return z ^ (z >> np.uint64(31))


def normals(key: int, start: int, count: int) -> np.ndarray:
    """Draws ``start .. start + count - 1`` of the stream ``key``, (count,)."""
    return normals_of(np.array([key], dtype=np.uint64), start, count)[0]


def normals_of(keys, start: int, count: int) -> np.ndarray:
    """Draws ``start .. start + count - 1`` of each stream in ``keys`` ((B,) uint64), (B, count)."""
    k = np.ascontiguousarray(keys, dtype=np.uint64).reshape(-1)
    out = np.empty((k.shape[0], count))
    normals_of_nb(k, start, out)
    return out


def log_unit(x) -> np.ndarray:
    """Natural log of ``x`` in ``[2^-63, 1]``, elementwise, within 1 ulp: the draws' ``log_unit_nb``."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    _log_unit_array(x.reshape(-1), out.reshape(-1))
    return out


def cos_turn(u) -> np.ndarray:
    """``cos(2 pi u)`` for ``u`` in ``[0, 1]`` with ``u`` a multiple of 2^-53, elementwise, within 1 ulp;
    reduced exactly in turns (quarter ``n``, ``u - n/4`` exact): the draws' ``sincos_turn_nb``."""
    return _sincos_turn(u)[1]


def sin_turn(u) -> np.ndarray:
    """``sin(2 pi u)`` as ``cos_turn``."""
    return _sincos_turn(u)[0]


def _sincos_turn(u):
    u = np.ascontiguousarray(u, dtype=float)
    s, c = np.empty_like(u), np.empty_like(u)
    _sincos_turn_array(u.reshape(-1), s.reshape(-1), c.reshape(-1))
    return s, c


@nb.njit(forceinline=True, cache=True)
def _mix_nb(z):
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
    return z ^ (z >> np.uint64(31))


@intrinsic
def _as_bits(typingctx, x):
    """The bits of a float64 as a uint64 (a register move)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return nbt.uint64(nbt.float64), codegen


@intrinsic
def _from_bits(typingctx, i):
    """The float64 of 64 bits (a register move)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return nbt.float64(nbt.uint64), codegen


@nb.njit(forceinline=True, cache=True, error_model="numpy")
def log_unit_nb(x):
    """Natural log of ``x`` in ``[2^-63, 1]`` within 1 ulp (scalar, branch-free)."""
    # x = 2^e m, m in [1/2, 1), from the bits (x is normal): three integer operations that vectorise
    bits = _as_bits(x)
    e = float(np.int64(bits >> np.uint64(52))) - 1022.0
    x = _from_bits((bits & np.uint64(0x000FFFFFFFFFFFFF)) | np.uint64(0x3FE0000000000000))
    low = x < _SQRT_HALF
    x = x + x if low else x
    e = e - 1.0 if low else e
    f = x - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * _fma(w, _fma(w, _LG[5], _LG[3]), _LG[1])
    t2 = z * _fma(w, _fma(w, _fma(w, _LG[6], _LG[4]), _LG[2]), _LG[0])
    R = t2 + t1
    hfsq = 0.5 * f * f
    return e * _LN2_HI - ((hfsq - _fma(s, hfsq + R, e * _LN2_LO)) - f)


@nb.njit(forceinline=True, cache=True, error_model="numpy")
def sincos_turn_nb(u):
    """``(sin 2 pi u, cos 2 pi u)`` (scalar, branch-free; ``cos_turn``)."""
    n = np.floor(4.0 * u + 0.5)
    r = (u - 0.25 * n) * _TWO_PI
    z = r * r
    s = _fma(r * z, _tail(z, _S), r)
    c = _fma(z, _tail(z, _C), 1.0)
    q = n - 4.0 * np.floor(n * 0.25)
    return ((s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))),
            (c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))))


@nb.njit(forceinline=True, cache=True, error_model="numpy")
def normal_pair(key, m):
    """Draws ``2m`` and ``2m + 1`` (``m`` int) of the stream ``key`` (uint64): the definition."""
    mm = np.uint64(m)
    h1 = _mix_nb(key + (np.uint64(2) * mm + np.uint64(1)) * np.uint64(_G))
    h2 = _mix_nb(key + (np.uint64(2) * mm + np.uint64(2)) * np.uint64(_G))
    u1 = (float(h1 >> np.uint64(11)) + 0.5) * 2.0 ** -53
    u2 = float(h2 >> np.uint64(11)) * 2.0 ** -53
    r = math.sqrt(-2.0 * log_unit_nb(u1))
    s, c = sincos_turn_nb(u2)
    return r * c, r * s


@nb.njit(forceinline=True, cache=True, error_model="numpy")
def normal(key, n):
    """Draw ``n`` (int) of the stream ``key`` (uint64): half of a ``normal_pair`` (draw whole
    pairs where the indices allow)."""
    even, odd = normal_pair(key, n >> 1)
    return even if n & 1 == 0 else odd


@nb.njit(cache=True, error_model="numpy", fastmath=False)
def normals_nb(key, start, out):
    """``out[j] = normal(key, start + j)`` (compiled; for tests and set-up)."""
    for j in range(out.shape[0]):
        out[j] = normal(key, start + j)


@nb.njit(cache=True, error_model="numpy", fastmath=False)
def normals_of_nb(keys, start, out):
    """``out[b, j] = normal(keys[b], start + j)`` (``normals_of``; a batch's set-up draws)."""
    for b in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[b, j] = normal(keys[b], start + j)


@nb.njit(cache=True, error_model="numpy")
def _log_unit_array(x, out):
    for j in range(x.shape[0]):
        out[j] = log_unit_nb(x[j])


@nb.njit(cache=True, error_model="numpy")
def _sincos_turn_array(u, s, c):
    for j in range(u.shape[0]):
        s[j], c[j] = sincos_turn_nb(u[j])
