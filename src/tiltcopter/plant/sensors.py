"""Sensors: an IMU (gyroscope, accelerometer) and a pose sensor (motion capture), seeded per vehicle.

Random numbers.  Each vehicle owns one stream per component, independent of every other
vehicle and component: ``vehicle_rng(seed, stream)`` is
``Generator(PCG64(SeedSequence(seed, spawn_key=(stream,))))`` with ``stream`` one of
``STREAM_IMU = 0``, ``STREAM_POSE = 1``, ``STREAM_WIND = 2``.  The measurement functions take
their standard normals explicitly, so a batch gives the numbers of single runs whenever each
vehicle draws from its own stream in the documented order, and a compiled twin can be fed
the same draws.

IMU (at the centre of mass, body axes), sampled every ``dt = 1 / rate_hz``:

* specific force, not acceleration: ``f_B = dv_B/dt + omega_B x v_B - R_WB^T g_W``
  (:func:`specific_force`; ``g_W = (0, 0, -g)``, so a vehicle at rest reads ``R_WB^T (0, 0, g)``
  and one in free fall reads 0);
* ``gyro_k = omega_B + b_g,k + (N_g / sqrt(dt)) n_k``, ``accel_k = f_B + b_a,k + (N_a / sqrt(dt)) n'_k``
  with noise densities ``N`` (per sqrt(Hz)): white noise of variance ``N^2 / dt`` per sample;
* bias: ``b_{k+1} = phi b_k + s n''_k`` with ``phi = exp(-dt / tau)`` and
  ``s = K sqrt(-(tau / 2) expm1(-2 dt / tau))`` for a Gauss-Markov bias of correlation time
  ``tau`` and random walk ``K``; a pure random walk (``tau = inf``) has ``phi = 1``,
  ``s = K sqrt(dt)``, so ``Var(b_k - b_0) = K^2 k dt``;
* ``b_0 = turn_on * n'''`` per axis.

Normals per vehicle, in order: 6 for ``b_0`` (gyro xyz, accel xyz), then 12 per sample:
``[gyro white (3), accel white (3), gyro bias (3), accel bias (3)]``.

Pose sensor, sampled at ``t_k = t_0 + k / rate_hz``; the sample delivered at ``t_k`` measures
the state at ``t_k - latency`` (the latest plant sample at or before it; the first one before
the start): ``p_meas = p_W + sigma_p n[0:3]``, ``q_meas = q_WB (x) exp(sigma_theta n[3:6])``
(a small rotation in body axes, right-multiplied).  6 normals per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..memory import check_memory
from ..model.rigid_body import Q, V, W
from ..model.rotations import quat_mul, quat_to_rot
from ..validation import INDEX, POSITIVE, QUAT, RNG, STATE, VEC3, VEHICLE, Arg, checked

__all__ = [
    "STREAM_IMU", "STREAM_POSE", "STREAM_WIND", "vehicle_rng", "vehicle_rngs", "draw_normals",
    "ImuParams", "imu_params", "specific_force", "imu_initial_bias", "bias_step", "imu_measure",
    "ImuSamples", "sample_imu", "PoseParams", "pose_params", "rotvec_to_quat", "pose_measure",
    "PoseSamples", "sample_pose",
]

STREAM_IMU, STREAM_POSE, STREAM_WIND = 0, 1, 2


@checked(seed=INDEX, stream=INDEX)
def vehicle_rng(seed: int, stream: int) -> np.random.Generator:
    """The random stream ``stream`` of the vehicle seeded ``seed`` (non-negative ints)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"a vehicle seed must be a non-negative integer, got {seed!r}")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(stream),))))


@checked(seeds=Arg("seeds"), stream=INDEX)
def vehicle_rngs(seeds, stream: int) -> list[np.random.Generator]:
    """One stream per vehicle of a batch, from a sequence of seeds."""
    return [vehicle_rng(s, stream) for s in seeds]


@checked(rngs=Arg("generators"), shape=Arg("shape"))
def draw_normals(rngs, shape) -> np.ndarray:
    """Standard normals ``(B, *shape)``: vehicle ``b``'s block drawn from ``rngs[b]`` alone."""
    return np.stack([g.standard_normal(shape) for g in rngs])


# ---- IMU -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImuParams:
    """IMU parameters of one vehicle (floats; ``tau`` is ``inf`` for a pure random walk)."""

    dt: float
    """Sample period ``1 / rate_hz``, s."""
    gyro_noise_density: float
    gyro_random_walk: float
    gyro_tau: float
    gyro_turn_on_bias: float
    accel_noise_density: float
    accel_random_walk: float
    accel_tau: float
    accel_turn_on_bias: float

    @classmethod
    def of(cls, imu) -> ImuParams:
        """From a ``tiltcopter.vehicle.IMU`` description."""
        inf = float("inf")
        return cls(1.0 / imu.rate_hz, imu.gyro_noise_density, imu.gyro_random_walk,
                   imu.gyro_bias_correlation_time or inf, imu.gyro_turn_on_bias,
                   imu.accel_noise_density, imu.accel_random_walk,
                   imu.accel_bias_correlation_time or inf, imu.accel_turn_on_bias)


IMU = Arg("type", types=(ImuParams,))


@checked(vehicle=VEHICLE)
def imu_params(vehicle) -> ImuParams:
    if vehicle.sensors is None or vehicle.sensors.imu is None:
        raise InputError(f"vehicle {vehicle.name!r} has no IMU: add a [sensors.imu] table")
    return ImuParams.of(vehicle.sensors.imu)


@checked(x=STATE, x_dot=STATE, gravity=Arg("number"))
def specific_force(x, x_dot, gravity) -> np.ndarray:
    """``f_B = dv_B/dt + omega_B x v_B - R_WB^T (0, 0, -g)``, m/s^2, ``(..., 3)``, from the
    rigid-body state ``x`` and its derivative ``x_dot`` (both ``(..., 13)``)."""
    x = np.asarray(x, dtype=float)
    x_dot = np.asarray(x_dot, dtype=float)
    R = quat_to_rot(x[..., Q])
    return x_dot[..., V] + np.cross(x[..., W], x[..., V]) + gravity * R[..., 2, :]


@checked(bias=Arg(), normals=Arg(), random_walk=Arg(lo=0.0), tau=Arg(finite=False, lo=0.0), dt=POSITIVE)
def bias_step(bias, normals, random_walk, tau, dt) -> np.ndarray:
    """One bias update (formula in the module doc), same shape as ``bias``."""
    tau = np.asarray(tau, dtype=float)
    finite = np.isfinite(tau)
    t = np.where(finite, tau, 1.0)
    phi = np.where(finite, np.exp(-dt / t), 1.0)
    s = random_walk * np.where(finite, np.sqrt(-(t / 2.0) * np.expm1(-2.0 * dt / t)), np.sqrt(dt))
    return phi * np.asarray(bias, dtype=float) + s * np.asarray(normals, dtype=float)


@checked(normals=Arg(last=6), params=IMU)
def imu_initial_bias(normals, params: ImuParams) -> tuple[np.ndarray, np.ndarray]:
    """``(b_g,0, b_a,0)`` each ``(..., 3)`` from 6 normals ``(..., 6)``."""
    n = np.asarray(normals, dtype=float)
    return params.gyro_turn_on_bias * n[..., 0:3], params.accel_turn_on_bias * n[..., 3:6]


@checked(omega_B=VEC3, f_B=VEC3, bias_g=VEC3, bias_a=VEC3, normals=Arg(last=12), params=IMU)
def imu_measure(omega_B, f_B, bias_g, bias_a, normals, params: ImuParams):
    """One IMU sample and the next biases: ``(gyro (rad/s), accel (m/s^2), bias_g', bias_a')``.

    ``omega_B``, ``f_B``, biases ``(..., 3)``; ``normals (..., 12)`` in the documented order.
    """
    n = np.asarray(normals, dtype=float)
    p = params
    sq = 1.0 / np.sqrt(p.dt)
    gyro = np.asarray(omega_B, dtype=float) + bias_g + p.gyro_noise_density * sq * n[..., 0:3]
    accel = np.asarray(f_B, dtype=float) + bias_a + p.accel_noise_density * sq * n[..., 3:6]
    bg = bias_step(bias_g, n[..., 6:9], p.gyro_random_walk, p.gyro_tau, p.dt)
    ba = bias_step(bias_a, n[..., 9:12], p.accel_random_walk, p.accel_tau, p.dt)
    return gyro, accel, bg, ba


def _check_track(t, rate_hz, x, *more) -> None:
    """A recorded trajectory: times ``(T,)`` increasing, states ``(T, 13)`` or ``(T, B, 13)``."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) <= 0):
        raise InputError(f"t must be increasing sample times (T,) in s, got shape {t.shape}")
    if x.ndim not in (2, 3) or x.shape[0] != t.size:
        raise InputError(f"x must be (T, 13) or (T, B, 13) with T = {t.size} samples of t, got shape {x.shape}")
    for m in more:
        if np.shape(m) != x.shape:
            raise InputError(f"x_dot must have the shape of x {x.shape}, got {np.shape(m)}")
    check_memory(8.0 * 16 * x[0].size / 13 * ((t[-1] - t[0]) * rate_hz + 1), "the sensor samples",
                 "sample a shorter stretch of the trajectory")


def _sample_times(t, rate_hz):
    t = np.asarray(t, dtype=float)
    n = int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    return t[0] + np.arange(n) / rate_hz


def _zoh_index(t, tq):
    """Index of the latest plant sample at or before each query time (the first before the start)."""
    i = np.searchsorted(t, tq + 1e-12 * max(1.0, abs(t[-1])), side="right") - 1
    return np.clip(i, 0, t.size - 1)


def _as_rngs(rng, n_batch):
    if isinstance(rng, np.random.Generator):
        rngs = [rng]
    elif isinstance(rng, (int, np.integer)):
        rngs = [rng]
    else:
        rngs = list(rng)
    if len(rngs) != n_batch:
        raise InputError(f"rng: give one seed or Generator per vehicle: {n_batch} vehicles, {len(rngs)} streams")
    return rngs


@dataclass(frozen=True)
class ImuSamples:
    t: np.ndarray
    """(K,) s."""
    gyro: np.ndarray
    """(K, ..., 3) rad/s."""
    accel: np.ndarray
    """(K, ..., 3) m/s^2."""
    bias_g: np.ndarray
    """(K, ..., 3) the gyroscope bias in each sample, rad/s."""
    bias_a: np.ndarray
    """(K, ..., 3) m/s^2."""


@checked(t=Arg(broadcast=False), x=STATE, x_dot=STATE, params=IMU, rng=RNG, gravity=Arg("number"))
def sample_imu(t, x, x_dot, params: ImuParams, rng, gravity: float) -> ImuSamples:
    """IMU samples along a recorded trajectory (zero-order hold of the plant samples).

    ``t`` (T,) s; ``x``, ``x_dot`` (T, 13) for one vehicle or (T, B, 13) for a batch;
    ``rng``: a seed or Generator (one vehicle) or a sequence of them (one per vehicle);
    seeds use the stream ``STREAM_IMU``.
    """
    _check_track(t, 1.0 / params.dt, x, x_dot)
    x = np.asarray(x, dtype=float)
    single = x.ndim == 2
    xb = x[:, None] if single else x
    xdb = np.asarray(x_dot, dtype=float)[:, None] if single else np.asarray(x_dot, dtype=float)
    B = xb.shape[1]
    gens = [vehicle_rng(r, STREAM_IMU) if isinstance(r, (int, np.integer)) else r for r in _as_rngs(rng, B)]
    tk = _sample_times(t, 1.0 / params.dt)
    idx = _zoh_index(np.asarray(t, dtype=float), tk)
    omega = xb[idx][..., W]
    f = specific_force(xb[idx], xdb[idx], gravity)
    n0 = draw_normals(gens, (6,))
    nk = np.moveaxis(draw_normals(gens, (tk.size, 12)), 0, 1)  # (K, B, 12)
    bg, ba = imu_initial_bias(n0, params)
    out = np.empty((4, tk.size, B, 3))
    for k in range(tk.size):
        out[2, k], out[3, k] = bg, ba
        out[0, k], out[1, k], bg, ba = imu_measure(omega[k], f[k], bg, ba, nk[k], params)
    if single:
        out = out[:, :, 0]
    return ImuSamples(tk, *out)


# ---- pose ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PoseParams:
    dt: float
    """Sample period, s."""
    latency: float
    """s."""
    position_noise: float
    """m."""
    attitude_noise: float
    """rad."""


POSE = Arg("type", types=(PoseParams,))


@checked(vehicle=VEHICLE)
def pose_params(vehicle) -> PoseParams:
    if vehicle.sensors is None or vehicle.sensors.pose is None:
        raise InputError(f"vehicle {vehicle.name!r} has no pose sensor: add a [sensors.pose] table")
    p = vehicle.sensors.pose
    return PoseParams(1.0 / p.rate_hz, p.latency, p.position_noise, p.attitude_noise)


@checked(r=VEC3)
def rotvec_to_quat(r) -> np.ndarray:
    """Quaternion (x, y, z, w) of the rotation vector ``r`` (rad, ``(..., 3)``)."""
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r, axis=-1, keepdims=True)
    s = 0.5 * np.sinc(th / (2.0 * np.pi))  # sin(th/2)/th, finite at 0
    return np.concatenate([s * r, np.cos(th / 2.0)], axis=-1)


@checked(p_W=VEC3, q_WB=QUAT, normals=Arg(last=6), params=POSE)
def pose_measure(p_W, q_WB, normals, params: PoseParams) -> tuple[np.ndarray, np.ndarray]:
    """One pose sample ``(p_meas (..., 3) m, q_meas (..., 4))`` from 6 normals ``(..., 6)``."""
    n = np.asarray(normals, dtype=float)
    p = np.asarray(p_W, dtype=float) + params.position_noise * n[..., 0:3]
    q = quat_mul(np.asarray(q_WB, dtype=float), rotvec_to_quat(params.attitude_noise * n[..., 3:6]))
    return p, q


@dataclass(frozen=True)
class PoseSamples:
    t: np.ndarray
    """(K,) delivery times, s."""
    p_W: np.ndarray
    """(K, ..., 3) m."""
    q_WB: np.ndarray
    """(K, ..., 4)."""


@checked(t=Arg(broadcast=False), x=STATE, params=POSE, rng=RNG)
def sample_pose(t, x, params: PoseParams, rng) -> PoseSamples:
    """Pose samples along a recorded trajectory ``x`` (T, 13) or (T, B, 13); ``rng`` as in :func:`sample_imu`
    (seeds use ``STREAM_POSE``)."""
    _check_track(t, 1.0 / params.dt, x)
    x = np.asarray(x, dtype=float)
    single = x.ndim == 2
    xb = x[:, None] if single else x
    gens = [vehicle_rng(r, STREAM_POSE) if isinstance(r, (int, np.integer)) else r for r in _as_rngs(rng, xb.shape[1])]
    t = np.asarray(t, dtype=float)
    tk = _sample_times(t, 1.0 / params.dt)
    idx = _zoh_index(t, tk - params.latency)
    nk = np.moveaxis(draw_normals(gens, (tk.size, 6)), 0, 1)
    p, q = pose_measure(xb[idx][..., 0:3], xb[idx][..., Q], nk, params)
    if single:
        p, q = p[:, 0], q[:, 0]
    return PoseSamples(tk, p, q)
