"""Wind: a constant mean plus seeded Dryden turbulence (MIL-F-8785C), in the world frame.

Wind velocity ``v_wind_W = mean_W + R_Z(psi) C x`` (m/s), with ``psi`` the heading of the
mean wind (``atan2(mean_y, mean_x)``, 0 for no mean) and the gust ``C x`` in wind axes
``(u along the mean wind, v to its left, w up)``.

Turbulence state ``x``, shape ``(..., 5)``: ``[x_u, x_v1, x_v2, x_w1, x_w2]``.  Frozen
turbulence carried past the vehicle at airspeed ``V`` turns length scales ``L`` into time
scales ``T = L / V``.  Shaping filters on unit white noise (the Dryden spectra):

* ``u``: ``H_u(s) ~ 1 / (1 + T_u s)``; autocorrelation ``sigma_u^2 exp(-tau / T_u)``.
* ``v``, ``w``: ``H(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2``; autocorrelation
  ``sigma^2 (1 - tau / (2 T)) exp(-tau / T)``.

Each filter is realised as ``dx/dt = A x + B xi`` and scaled so that its stationary output
variance is ``sigma^2`` exactly; it is discretised *exactly* for the step ``dt`` (Van Loan):
``x_{k+1} = Phi x_k + Gamma n_k`` with ``n_k ~ N(0, I_5)``, ``Phi = expm(A dt)`` and
``Gamma Gamma^T = int_0^dt expm(A s) B B^T expm(A s)^T ds`` (lower Cholesky factor).  The
statistics therefore do not depend on the step.  The initial state is drawn from the
stationary distribution, ``x_0 = chol(P) n`` with ``A P + P A^T + B B^T = 0``.

Low-altitude intensities and scales (MIL-F-8785C, ``h`` in ft, clamped to [10, 1000] ft,
``W20`` the mean wind at 20 ft; its named intensities light, moderate and severe are W20 = 15,
30 and 45 kt, ``W20_LEVELS``): ``sigma_w = 0.1 W20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``, ``L_w = h``,
``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` (:func:`dryden_low_altitude`, SI in and out).

Random numbers: :func:`wind_step` takes the normals ``n`` explicitly (draw them from the
vehicle's own stream, ``sensors.vehicle_rng(seed, STREAM_WIND)``: 5 for the initial state,
then 5 per step), so a compiled twin can reproduce it exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, model_validator
from scipy.linalg import expm, solve_continuous_lyapunov

from ..errors import InputError
from ..validation import RefusingModel
from ..validation import POSITIVE, Arg, checked

__all__ = [
    "Wind", "WindFilter", "dryden_low_altitude", "wind_filter", "wind_initial_state", "wind_step",
    "wind_velocity_W", "WIND_STATE_SIZE", "W20_LEVELS",
]

WIND_STATE_SIZE = 5
FT = 0.3048
KNOT = 1852.0 / 3600.0
W20_LEVELS = {"light": 15.0 * KNOT, "moderate": 30.0 * KNOT, "severe": 45.0 * KNOT}
"""m/s: MIL-F-8785C's low-altitude turbulence intensities, W20 = 15 / 30 / 45 kt (Sec. 3.7.3, Fig. 11)."""


class Wind(RefusingModel):
    """Wind description (frozen): a mean and optional Dryden turbulence."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    mean_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Mean wind in the world frame, m/s."""
    turbulence: Literal["none", "dryden"] = "none"
    altitude: float = Field(default=2.0, gt=0)
    """Height above ground for the low-altitude scales, m (clamped to 3.048-304.8 m)."""
    w20: float | None = Field(default=None, ge=0)
    """Mean wind speed at 20 ft (6.1 m), m/s; ``None`` takes ``intensity``'s, else ``|mean_W|``."""
    intensity: Literal["light", "moderate", "severe"] | None = None
    """MIL-F-8785C's named turbulence intensity (``W20_LEVELS``), instead of ``w20``."""
    min_airspeed: float = Field(default=1.0, gt=0)
    """Floor of the advection speed ``V``, m/s (a hovering vehicle in still air)."""

    @model_validator(mode="after")
    def _intensity(self) -> Wind:
        if self.intensity is not None and self.w20 is not None:
            raise ValueError(f"give either w20 ({self.w20} m/s) or intensity ({self.intensity!r}), not both")
        if self.turbulence == "dryden" and self.w20 is None and self.intensity is None and not any(self.mean_W):
            raise ValueError("Dryden turbulence needs its intensity: give w20 (m/s), intensity (light, moderate, "
                             "severe) or a mean wind mean_W")
        return self

    @property
    def turbulence_w20(self) -> float:
        """The W20 (m/s) the turbulence's intensities are scaled by: ``w20``, ``intensity``'s, or ``|mean_W|``."""
        if self.w20 is not None:
            return self.w20
        if self.intensity is not None:
            return W20_LEVELS[self.intensity]
        return float(np.linalg.norm(self.mean_W))
    ramp_time: float = Field(default=0.0, ge=0)
    """s: the mean wind grows linearly from 0 at ``t = 0`` to ``mean_W`` at ``ramp_time`` (0: there from the start)."""


@checked(altitude=Arg("number"), w20=Arg("number", lo=0.0))
def dryden_low_altitude(altitude, w20) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma_uvw (3,) m/s, L_uvw (3,) m)`` of MIL-F-8785C below 1000 ft (formulas in the module doc)."""
    h = min(max(altitude / FT, 10.0), 1000.0)
    s_w = 0.1 * w20
    d = 0.177 + 0.000823 * h
    s_u = s_w / d ** 0.4
    L_u = h / d ** 1.2
    return np.array([s_u, s_u, s_w]), np.array([L_u, L_u, h]) * FT


@dataclass(frozen=True)
class WindFilter:
    """Discrete Dryden filter for one step ``dt``; all matrices for one vehicle."""

    Phi: np.ndarray
    """(5, 5) state transition."""
    Gamma: np.ndarray
    """(5, 5) noise input (lower triangular blocks)."""
    C: np.ndarray
    """(3, 5) output to the gust in wind axes, m/s."""
    P0: np.ndarray
    """(5, 5) Cholesky factor of the stationary covariance, for the initial state."""
    R_WA: np.ndarray
    """(3, 3) wind axes to world, ``R_Z(psi)``."""
    mean_W: np.ndarray
    """(3,) m/s."""
    dt: float
    ramp_time: float = 0.0
    """s: the mean's ramp (``Wind.ramp_time``)."""


FILTER = Arg("type", types=(WindFilter,))


def _blocks(T: float, sigma: float, order: int):
    if order == 1:
        A, B, C = np.array([[-1.0 / T]]), np.array([[1.0]]), np.array([[1.0]])
    else:
        A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
        B = np.array([[0.0], [1.0 / T**2]])
        C = np.array([[1.0, math.sqrt(3.0) * T]])
    P = solve_continuous_lyapunov(A, -B @ B.T)
    C = C * (sigma / math.sqrt((C @ P @ C.T)[0, 0]))
    return A, B, C, P


def _discretise(A, B, dt):
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    Q = (Q + Q.T) / 2
    return Phi, np.linalg.cholesky(Q)


@checked(wind=Arg("type", types=(Wind,)), dt=POSITIVE)
def wind_filter(wind: Wind, dt: float) -> WindFilter:
    """Build the discrete filter of ``wind`` for step ``dt`` (s)."""
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"wind step dt must be a positive finite time in s, got {dt!r}")
    mean = np.asarray(wind.mean_W, dtype=float)
    speed = float(np.linalg.norm(mean))
    psi = math.atan2(mean[1], mean[0]) if np.hypot(mean[0], mean[1]) > 0 else 0.0
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    Phi, Gamma, C, P0 = (np.zeros((5, 5)), np.zeros((5, 5)), np.zeros((3, 5)), np.zeros((5, 5)))
    if wind.turbulence == "dryden":
        w20 = wind.turbulence_w20
        sigma, L = dryden_low_altitude(wind.altitude, w20)
        V = max(speed, wind.min_airspeed)
        for axis, (sl, order) in enumerate(((slice(0, 1), 1), (slice(1, 3), 2), (slice(3, 5), 2))):
            A, B, Ck, P = _blocks(L[axis] / V, sigma[axis], order)
            Phi[sl, sl], Gamma[sl, sl] = _discretise(A, B, dt)
            C[axis, sl] = Ck[0]
            P0[sl, sl] = np.linalg.cholesky(P)
    return WindFilter(Phi, Gamma, C, P0, R, mean, float(dt), float(wind.ramp_time))


@checked(filt=FILTER, normals=Arg(last=WIND_STATE_SIZE))
def wind_initial_state(filt: WindFilter, normals) -> np.ndarray:
    """Stationary initial state ``P0 n``, ``(..., 5)``, from normals ``(..., 5)``."""
    return np.einsum("ij,...j->...i", filt.P0, np.asarray(normals, dtype=float))


@checked(x=Arg(last=WIND_STATE_SIZE), normals=Arg(last=WIND_STATE_SIZE), filt=FILTER)
def wind_step(x, normals, filt: WindFilter) -> np.ndarray:
    """``Phi x + Gamma n``: the turbulence state one step ``filt.dt`` later, ``(..., 5)``."""
    x = np.asarray(x, dtype=float)
    return np.einsum("ij,...j->...i", filt.Phi, x) + np.einsum("ij,...j->...i", filt.Gamma, np.asarray(normals, dtype=float))


@checked(x=Arg(last=WIND_STATE_SIZE), filt=FILTER, t=Arg("number", optional=True))
def wind_velocity_W(x, filt: WindFilter, t: float | None = None) -> np.ndarray:
    """``r mean_W + R_WA C x``, m/s, ``(..., 3)``, at time ``t`` (s): ``r = min(t / ramp_time, 1)``
    with a ramp, else (or without ``t``) 1."""
    gust = np.einsum("ij,...j->...i", filt.C, np.asarray(x, dtype=float))
    r = 1.0 if filt.ramp_time <= 0 or t is None else min(t / filt.ramp_time, 1.0)
    return r * filt.mean_W + np.einsum("ij,...j->...i", filt.R_WA, gust)
