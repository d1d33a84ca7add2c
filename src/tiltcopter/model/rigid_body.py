"""Rigid body, paper Eqs. (9)-(11), with a quaternion attitude.

State ``x`` of shape ``(..., 13)``: ``p_W`` (m, 3), ``q_WB`` (scalar-last, 4), ``v_B`` (m/s,
body axes, 3), ``omega_B`` (rad/s, body axes, 3).  Gravity is ``(0, 0, -g)`` in the world, so
its body-frame force is ``R_WB^T m g_W`` (the paper's Eq. 11 writes the rotation loosely).

Mass distribution, an approximation (the default; ``model.mass`` is the exact option,
``simulate(..., moving_mass=True)``): ``mass``, ``J`` and the centre of mass (B's origin) are the
whole vehicle's with the joints at rest, held constant.  The parts that swing on the joints
(servos, motors, propellers) move the centre of mass and change the inertia; of their dynamics
the model keeps the spinning rotors' gyroscopic and reaction torques and the servos' reaction
(``kinematics.rotor_moments``, ``plant.servo.servo_reaction_torque``), which are exact for
moving parts whose mass distribution the angles do not change.  Its error, measured against a
multibody model with the double-tilt preset's parts (per arm a 43 g servo at the motor joint,
63 g of motor and propeller 0.03 m past the beta joint): at the 55 deg hover trim the centre of
mass moves 7 mm and the real vehicle rolls off at 5.9 rad/s^2 until the controller's integrators
take it up; in the paper's manoeuvre at 55 deg the tuned controller's largest position error
grows from 2.0 to 12.0 mm and its attitude error from 4.3 to 6.7 mrad.
"""

from __future__ import annotations

import numpy as np

from .rotations import quat_to_rot
from ..validation import POSITIVE, STATE, VEC3, Arg, checked

STATE_SIZE = 13
P, Q, V, W = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)


def make_state(p_W=(0, 0, 0), q_WB=(0, 0, 0, 1), v_B=(0, 0, 0), omega_B=(0, 0, 0)) -> np.ndarray:
    """Pack a state; arguments broadcast, giving shape ``(..., 13)``."""
    p, q, v, w = (np.asarray(a, dtype=float) for a in (p_W, q_WB, v_B, omega_B))
    lead = np.broadcast_shapes(p.shape[:-1], q.shape[:-1], v.shape[:-1], w.shape[:-1])
    x = np.empty(lead + (STATE_SIZE,))
    x[..., P], x[..., Q], x[..., V], x[..., W] = p, q, v, w
    return x


@checked(x=STATE, F_B=VEC3, M_B=VEC3, mass=POSITIVE, J=Arg(shape=(3, 3), broadcast=False),
         J_inv=Arg(shape=(3, 3), broadcast=False), gravity=Arg("number"))
def state_derivative(x, F_B, M_B, mass, J, J_inv, gravity) -> np.ndarray:
    """``dx/dt`` under body-axis force ``F_B`` (N) and moment ``M_B`` (N m) besides gravity.

    ``x`` (..., 13); ``F_B``, ``M_B`` (..., 3); ``mass`` (kg) and ``gravity`` (m/s^2) numbers;
    ``J``, ``J_inv`` (3, 3) kg m^2 and its inverse.

    Eq. (9): ``m dv_B/dt = R_WB^T m g_W + F_B - omega_B x (m v_B)``;
    Eq. (10): ``J domega_B/dt = M_B - omega_B x (J omega_B)``;
    kinematics: ``dp_W/dt = R_WB v_B``, ``dq/dt = q * (omega_B, 0) / 2``.
    """
    x = np.asarray(x, dtype=float)
    q = x[..., Q]
    v = x[..., V]
    w = x[..., W]
    R = quat_to_rot(q)
    dx = np.empty(np.broadcast_shapes(x.shape, np.shape(F_B)[:-1] + (STATE_SIZE,), np.shape(M_B)[:-1] + (STATE_SIZE,)))
    dx[..., P] = np.einsum("...ij,...j->...i", R, v)
    qx, qy, qz, qw = np.moveaxis(q, -1, 0)
    wx, wy, wz = np.moveaxis(w, -1, 0)
    dx[..., 3] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[..., 4] = 0.5 * (qw * wy + qz * wx - qx * wz)
    dx[..., 5] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dx[..., 6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    g_B = -gravity * R[..., 2, :]  # R_WB^T (0, 0, -g)
    dx[..., V] = g_B + np.asarray(F_B) / mass - np.cross(w, v)
    Jw = np.einsum("ij,...j->...i", J, w)
    dx[..., W] = np.einsum("ij,...j->...i", J_inv, np.asarray(M_B) - np.cross(w, Jw))
    return dx
