"""A delay-compensating complementary filter between the sensors and the controller.

A pose sensor delivers at step ``k`` the pose captured at step ``c = max(k - D, 0)`` (latency
``D`` plant steps), and holds it for the pose period ``T``; the IMU samples the body rate and
the specific force without latency.  The filter keeps the estimate ``p_W`` (m), ``q_WB``,
``v_W`` (m/s), the gyro bias ``b_g`` (rad/s, body) and the accelerometer bias ``b_a``
(m/s^2, body), and a ring of its own estimates of the last ``D + 1`` steps.

Every plant step ``k > 0`` (step ``dt``; ``gyro`` the latest IMU body rate, ``accel`` the
specific force of the IMU sample before step ``k``'s, as a controller acting at step ``k``
has them; ``g_W = (0, 0, -g)``)::

    w   = (gyro_prev + gyro) / 2 - b_g                      (trapezoid on the rate)
    a_W = R(q) (accel - b_a) + g_W
    q   = normalise(q * exp(w dt))                          (exp of a rotation vector)
    v'  = v + a_W dt,   p = p + (v + v') dt / 2,   v = v'

then the ring entry of step ``k`` is set.  At a pose sample (``p_m, q_m`` captured at ``c``),
with the ring's estimate ``(p_c, q_c)`` at ``c``::

    e_p = p_m - p_c,   e_th = log(q_m * q_c^-1)             (world-frame rotation vector)
    for every ring step s in [c, k]:
        q_s = exp(K_q e_th) * q_s
        p_s = p_s + K_p e_p + (K_v e_p / T) (s - c) dt
        v_s = v_s + K_v e_p / T
    b_g = b_g - K_bg R(q)^T e_th / T,   b_a = b_a - K_ba R(q)^T e_p / T^2

(``q`` the corrected present attitude; ``K_ba`` at step ``k``'s time ``t``,
``K_s + (K_ba - K_s) exp(-t / t_s)`` with ``EstimatorConfig.accel_bias_schedule``'s ``(K_s, t_s)``,
the constant ``K_ba`` without a schedule): the correction is made at the capture time and
carried to the present, so the estimate leads the delayed sample by the latency.  At
``k = 0``: ``p, q`` the first sample, ``v = 0``, biases 0.  Gains: ``EstimatorConfig``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..model.rotations import quat_mul, quat_to_rot
from ..validation import INDEX, VEC3, checked
from .config import EstimatorConfig

__all__ = ["DelayEstimator", "rotvec_exp", "rotvec_log"]


def rotvec_exp(r) -> np.ndarray:
    """Quaternion (x, y, z, w) of the rotation vector ``r`` (rad, (3,))."""
    r = np.asarray(r, dtype=float)
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    s = 0.5 if th == 0.0 else math.sin(0.5 * th) / th
    return np.array([s * r[0], s * r[1], s * r[2], math.cos(0.5 * th)])


def rotvec_log(q) -> np.ndarray:
    """Rotation vector (rad, (3,)) of the unit quaternion ``q``, angle in [0, pi]."""
    q = np.asarray(q, dtype=float)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    if n == 0.0:
        return np.zeros(3)
    sgn = -1.0 if q[3] < 0 else 1.0
    f = 2.0 * math.atan2(n, abs(q[3])) / n * sgn
    return np.array([f * q[0], f * q[1], f * q[2]])


class DelayEstimator:
    """The filter of the module docstring for one vehicle; ``update`` once per plant step.

    ``dt`` plant step (s), ``pose_every`` plant steps per pose sample, ``pose_delay`` ``D``
    (steps), ``gravity`` g (m/s^2).
    """

    def __init__(self, config: EstimatorConfig, dt: float, pose_every: int, pose_delay: int, gravity: float):
        if pose_every < 1 or pose_delay < 0 or not dt > 0:
            raise InputError(f"need dt > 0 s, pose_every >= 1 and pose_delay >= 0 steps, got {dt}, {pose_every}, "
                             f"{pose_delay}")
        self.config = config
        self.dt = float(dt)
        self.T = pose_every * self.dt
        self.D = int(pose_delay)
        self.g_W = np.array([0.0, 0.0, -float(gravity)])
        self.ring = np.zeros((self.D + 1, 10))
        self.p = self.q = self.v = self.gyro_prev = None
        self.b_g = np.zeros(3)
        self.b_a = np.zeros(3)

    @checked(k=INDEX, gyro=VEC3(ndim=1), accel=VEC3(ndim=1, optional=True))
    def update(self, k: int, gyro, accel, pose=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step ``k``: the latest ``gyro`` (rad/s), the previous IMU sample's ``accel`` (m/s^2;
        unused at ``k = 0``) and, at a pose sample, ``pose = (p_m, q_m)`` (needed at ``k = 0``).
        Returns the estimate ``(p_W (3,) m, q_WB (4,), v_W (3,) m/s)``."""
        gyro = np.asarray(gyro, dtype=float)
        n = self.D + 1
        if k == 0:
            if pose is None:
                raise InputError("the estimator starts from a pose sample: pass pose=(p_m, q_m) at k = 0")
            self.p, self.q = np.array(pose[0], dtype=float), np.array(pose[1], dtype=float)
            self.v = np.zeros(3)
            self.gyro_prev = gyro.copy()
            self.ring[0] = np.concatenate([self.p, self.q, self.v])
            return self.p.copy(), self.q.copy(), self.v.copy()
        dt = self.dt
        w = (self.gyro_prev + gyro) / 2 - self.b_g
        a_W = quat_to_rot(self.q) @ (np.asarray(accel, dtype=float) - self.b_a) + self.g_W
        q = quat_mul(self.q, rotvec_exp(w * dt))
        self.q = q / math.sqrt(q @ q)
        v_new = self.v + a_W * dt
        self.p = self.p + (self.v + v_new) * dt / 2
        self.v = v_new
        self.gyro_prev = gyro.copy()
        self.ring[k % n] = np.concatenate([self.p, self.q, self.v])
        if pose is not None:
            cfg = self.config
            c = max(k - self.D, 0)
            ent = self.ring[c % n]
            q_c = ent[3:7]
            e_p = np.asarray(pose[0], dtype=float) - ent[0:3]
            e_th = rotvec_log(quat_mul(np.asarray(pose[1], dtype=float), q_c * np.array([-1.0, -1.0, -1.0, 1.0])))
            dq = rotvec_exp(cfg.attitude_gain * e_th)
            dv = cfg.velocity_gain / self.T * e_p
            for s in range(c, k + 1):
                row = self.ring[s % n]
                row[0:3] = row[0:3] + cfg.position_gain * e_p + dv * ((s - c) * dt)
                row[3:7] = quat_mul(dq, row[3:7])
                row[7:10] = row[7:10] + dv
            self.p, self.q, self.v = (self.ring[k % n, 0:3].copy(), self.ring[k % n, 3:7].copy(),
                                      self.ring[k % n, 7:10].copy())
            Rt = quat_to_rot(self.q).T
            self.b_g = self.b_g - cfg.gyro_bias_gain / self.T * (Rt @ e_th)
            ks, ts = cfg.accel_bias_schedule
            ka = ks + (cfg.accel_bias_gain - ks) * math.exp(-(k * dt) / ts)
            self.b_a = self.b_a - ka / self.T ** 2 * (Rt @ e_p)
        return self.p.copy(), self.q.copy(), self.v.copy()
