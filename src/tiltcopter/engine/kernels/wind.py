"""The wind (twin of ``plant.wind``): the mean wind and the turbulence filter's step."""

from __future__ import annotations

import numba as nb

from ..random import normal
from .compiler import _LEAF
from .layout import V_GAM, V_PHI, V_RC, V_WMEAN, V_WRAMP

__all__ = ["wind_advance", "wind_set"]


@nb.njit(**_LEAF)
def wind_set(tag, P, U, XW, t):
    """``U`` wind = ``r mean_W + R_WA C x`` at time ``t`` (s), ``r = min(t / ramp_time, 1)`` (1
    without a ramp) (twin of ``plant.wind.wind_velocity_W``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for r in range(3):
        for b in range(C):
            s = 0.0
            for j in range(5):
                s += P[(V_RC + 5 * r + j) * C + b] * XW[j * C + b]
            ramp = P[V_WRAMP * C + b]
            f = 1.0 if ramp <= 0.0 else min(t / ramp, 1.0)
            U[(4 * N + r) * C + b] = f * P[(V_WMEAN + r) * C + b] + s


@nb.njit(**_LEAF)
def wind_advance(tag, k, P, XW, KEY, WS):
    """``x <- Phi x + Gamma n`` with normals ``5 (k + 1) ..`` (twin of ``plant.wind.wind_step``);
    ``WS`` (10) is scratch."""
    C = len(tag[0])
    n = WS[0:5]
    x = WS[5:10]
    for b in range(C):
        for j in range(5):
            n[j] = normal(KEY[2 * C + b], 5 * (k + 1) + j)
            x[j] = XW[j * C + b]
        for r in range(5):
            s = 0.0
            t = 0.0
            for j in range(5):
                s += P[(V_PHI + 5 * r + j) * C + b] * x[j]
                t += P[(V_GAM + 5 * r + j) * C + b] * n[j]
            XW[r * C + b] = s + t
