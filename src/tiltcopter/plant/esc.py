"""The speed-to-voltage block (the paper's E block, Fig. 12): rotor-speed reference to voltage.

For each DC motor, with ``w_r = clip(omega_ref, omega_min, max_speed)``::

    V = clip(V_ss(w_r) + K_p (w_r - omega_meas), V_min, V_s)
    V_ss(w) = K_e w + R (tau_c tanh(w / w_s) + c_v w + b w|w|) / K_t

``V_ss`` is the steady-state inverse of the motor model (:func:`motor.steady_state_voltage`),
so with exact parameters the speed settles on ``w_r`` with no error; ``K_p`` (V/(rad/s),
``DCMotor.speed_gain``) feeds back the measured speed to correct parameter errors and to
speed up the response (closed-loop small-signal time constant
``J / (K_t (K_e + K_p) / R + c_v + 2 b |w|)``).  The output never leaves the supply range.
Stateless; the controller calls it at its own rate.
"""

from __future__ import annotations

import numpy as np

from .motor import MotorParams, reference_limits, steady_state_voltage
from ..validation import FLAG, ROTORS, Arg, checked

__all__ = ["speed_to_voltage"]


@checked("params", omega_ref=ROTORS, omega_meas=ROTORS, params=Arg("type", types=(MotorParams,)), enabled=FLAG,
         gain=ROTORS(optional=True))
def speed_to_voltage(omega_ref, omega_meas, params: MotorParams, enabled=True, *, gain=None) -> np.ndarray:
    """Voltage commands, V, shape ``(..., N)``, from speed references and measured speeds (rad/s).

    ``gain`` overrides ``params.K_p`` (V/(rad/s), broadcastable to ``(..., N)``).  A rotor
    switched off gets 0 V.  Only meaningful for DC motors (``params.kind == 1``).
    """
    w_r = reference_limits(omega_ref, params)
    k = params.K_p if gain is None else np.asarray(gain, dtype=float)
    v = steady_state_voltage(w_r, params) + k * (w_r - np.asarray(omega_meas, dtype=float))
    v = np.minimum(np.maximum(v, params.V_min), params.V_s)
    return np.where(enabled, v, 0.0)
