"""A gymnasium environment: hold a vehicle at a pose, any attitude, commanding its rotors directly.

``TiltcopterEnv`` wraps the compiled closed loop (``engine.start_flight``): every step holds one
action over one control period of the plant (servos, DC motors and E block, aerodynamics,
wind and noisy sensors, RK4 at the plant rate), so a policy learns on the same simulator that
``simulate`` flies.  Importing this module registers it as ``tiltcopter/Hover-v0``:
``import tiltcopter.rl; gymnasium.make("tiltcopter/Hover-v0", target_rpy_deg=(45, 0, 0))``.

* Action, ``(3N,)`` in [-1, 1]: per rotor the servo commands alpha and beta, mapped linearly
  onto each joint's travel ``[min, max]``, then the speed command, onto ``[0, max_speed]``
  (joints that do not tilt ignore theirs).
* Observation, ``(17,)``: what the vehicle's sensors give a controller (position relative to
  the target (m), ``q_WB``, ``v_W`` (m/s), ``omega_B`` (rad/s): ``Flight.measurement``), then
  the target attitude ``q_WB``; quaternions scalar last.
* Reward per step: ``-(|p - p*| / 1 m + angle(q, q*) / 1 rad)`` (a scale per error, documented
  so that returns compare across settings), with ``-10`` once on leaving the envelope.
* Terminated when the vehicle hits the ground, leaves the bounds or diverges (``ExitStatus``);
  truncated at ``episode_s``.
* ``reset(seed=...)``: the start pose is the target moved by up to ``start_offset`` (m, rad)
  drawn from the environment's generator; the sensors' and wind's streams from the seed too.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:    # an optional extra
    raise ImportError("tiltcopter.rl needs gymnasium: python -m pip install 'tiltcopter[rl]'") from e

from .engine.simulate import ExitStatus, start_flight
from .errors import InputError
from .model.rotations import euler_to_quat, quat_mul
from .vehicle import Vehicle

__all__ = ["TiltcopterEnv"]


class TiltcopterEnv(gym.Env):
    """Hold ``vehicle`` (a ``Vehicle`` or preset name) at ``target_W`` (m) and attitude
    ``target_rpy_deg`` (deg); the module docstring gives the spaces, reward and episode end.

    ``control_rate`` (Hz) is the rate of the actions; ``episode_s`` (s) an episode's length;
    ``sensors``, ``noise`` and ``wind`` as ``simulate``'s; ``start_offset`` ``(position m,
    angle rad)`` the largest start error; ``ground_z`` (m) the ground, ``bound`` (m) how far
    from the start a vehicle may go."""

    metadata = {"render_modes": []}

    def __init__(self, vehicle="double-tilt", *, target_W=(0.0, 0.0, 1.0), target_rpy_deg=(0.0, 0.0, 0.0),
                 control_rate: float = 100.0, episode_s: float = 5.0, sensors: bool = True, noise: bool = True,
                 wind=None, start_offset=(0.05, 0.05), ground_z: float = 0.0, bound: float = 5.0):
        super().__init__()
        self.vehicle = vehicle if isinstance(vehicle, Vehicle) else Vehicle.from_preset(vehicle)
        self.target_W = np.asarray(target_W, dtype=float)
        rpy = np.asarray(target_rpy_deg, dtype=float)
        if self.target_W.shape != (3,) or rpy.shape != (3,) or not (np.all(np.isfinite(self.target_W))
                                                                    and np.all(np.isfinite(rpy))):
            raise InputError(f"target_W (m) and target_rpy_deg (deg) must be 3 finite numbers each, "
                             f"got {target_W!r} and {target_rpy_deg!r}")
        self.target_q = np.asarray(euler_to_quat(*np.radians(rpy)), dtype=float)
        off = np.asarray(start_offset, dtype=float)
        if off.shape != (2,) or not np.all((off >= 0) & np.isfinite(off)):
            raise InputError(f"start_offset must be (position m, angle rad), two finite numbers >= 0, got {start_offset!r}")
        self.start_offset = off
        if not (episode_s > 0 and math.isfinite(episode_s)):
            raise InputError(f"episode_s must be a positive time in s, got {episode_s!r}")
        self.control_rate, self.episode_s = float(control_rate), float(episode_s)
        self.sensors, self.noise, self.wind, self.ground_z, self.bound = sensors, noise, wind, ground_z, bound
        A = self.vehicle.arrays
        N = self.vehicle.n_arms
        self._lo = np.r_[A.alpha_min, A.beta_min, np.zeros(N)]
        self._hi = np.r_[A.alpha_max, A.beta_max, A.max_speed]
        self.action_space = spaces.Box(-1.0, 1.0, (3 * N,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (17,), dtype=np.float64)
        self.flight = None

    def command_of(self, action) -> np.ndarray:
        """The rotor commands (alpha, beta rad; omega rad/s per rotor) an action in [-1, 1] means."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self._lo + (a + 1.0) / 2.0 * (self._hi - self._lo)

    def action_of(self, command) -> np.ndarray:
        """The action that commands ``command`` (the inverse of ``command_of`` within the limits)."""
        span = np.where(self._hi > self._lo, self._hi - self._lo, 1.0)
        return np.clip(2.0 * (np.asarray(command, dtype=float) - self._lo) / span - 1.0, -1.0, 1.0)

    def _obs(self) -> np.ndarray:
        y = self.flight.measurement[0]
        return np.r_[y[0:3] - self.target_W, y[3:13], self.target_q]

    def _errors(self, y) -> tuple[float, float]:
        e_p = float(np.linalg.norm(y[0:3] - self.target_W))
        dot = abs(float(np.dot(y[3:7], self.target_q)) / max(float(np.linalg.norm(y[3:7])), 1e-12))
        return e_p, 2.0 * math.acos(min(1.0, dot))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        r = self.np_random
        d = r.normal(size=3)
        p0 = self.target_W + self.start_offset[0] * r.uniform() * d / max(np.linalg.norm(d), 1e-12)
        axis = r.normal(size=3)
        axis /= max(np.linalg.norm(axis), 1e-12)
        ang = self.start_offset[1] * r.uniform()
        q0 = quat_mul(np.r_[axis * math.sin(ang / 2), math.cos(ang / 2)], self.target_q)
        x0 = np.r_[p0, q0 / np.linalg.norm(q0), np.zeros(6)]
        self.flight = start_flight(self.vehicle, self.episode_s, x0=x0, control_rate=self.control_rate,
                                   sensors=self.sensors, noise=self.noise, wind=self.wind,
                                   seeds=int(r.integers(0, 2**31 - 1)), ground_z=self.ground_z,
                                   bound=self.bound, log_rate=self.control_rate)
        return self._obs(), {"t": self.flight.t}

    def step(self, action):
        if self.flight is None or self.flight.done or self.flight.t >= self.episode_s - 1e-9 * self.flight.dt:
            raise InputError("step() after the episode ended: call reset() first")
        self.flight.command(self.command_of(action))
        status = ExitStatus(int(self.flight.status[0]))
        obs = self._obs()
        e_p, e_q = self._errors(self.flight.measurement[0])
        terminated = status not in (ExitStatus.RUNNING, ExitStatus.FINISHED)
        reward = -(e_p + e_q) - (10.0 if terminated else 0.0)
        truncated = not terminated and self.flight.t >= self.episode_s - 1e-9 * self.flight.dt
        return obs, reward, terminated, truncated, {"t": self.flight.t, "status": status.name.lower(),
                                                     "position_error_m": e_p, "attitude_error_rad": e_q}

    def result(self):
        """The episode flown so far, as a ``SimulationResult`` (``Flight.result``)."""
        return None if self.flight is None else self.flight.result()


gym.register(id="tiltcopter/Hover-v0", entry_point="tiltcopter.rl:TiltcopterEnv")
