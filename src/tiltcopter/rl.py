"""Gymnasium environments: hold a pose at any attitude, or fly through a window, commanding the
rotors or a body wrench, one vehicle or a batch of them on one batched flight.

``TiltcopterEnv`` wraps the compiled closed loop (``engine.start_flight``): every step holds one
action over one control period of the plant (servos, DC motors and E block, aerodynamics,
wind and noisy sensors, RK4 at the plant rate), so a policy learns on the same simulator that
``simulate`` flies.  ``TiltcopterVectorEnv`` is ``num_envs`` of them as one
``gymnasium.vector.VectorEnv`` whose vehicles share a batched flight (``Flight`` of many
vehicles, one compiled call a step).  Importing this module registers ``tiltcopter/Hover-v0``
and ``tiltcopter/Window-v0`` (``gymnasium.make``; ``gymnasium.make_vec`` gives the vector env):
``import tiltcopter.rl; gymnasium.make("tiltcopter/Hover-v0", target_rpy_deg=(45, 0, 0))``.

* Action, in [-1, 1], ``action=``

  * ``"actuators"`` (default), ``(3N,)``: per rotor the servo commands alpha and beta, mapped
    linearly onto each joint's travel ``[min, max]``, then the speed command, onto
    ``[0, max_speed]`` (joints that do not tilt ignore theirs); 12 for the double-tilt quadrotor;
  * ``"wrench"``, ``(6,)``: a body force ``F_B = a[0:3] F_max`` (N) and torque ``M_B = a[3:6]
    F_max l / N`` (N m), body axes, with ``F_max`` the rotors' total thrust ``sum k w_max^2``
    and ``l`` the mean lever (``control.config.thrust_max``, ``mean_lever``), turned into rotor
    commands by the allocator ``allocation`` (``"exact"``, ``"paper"`` or ``"constrained"``)
    at the plant's actuator state (``BodyWrench``).
* Observation: what the vehicle's sensors give a controller (position relative to the target
  (m), ``q_WB``, ``v_B`` (m/s), ``omega_B`` (rad/s): ``Flight.measurement``), then the target
  attitude ``q_WB``: ``(17,)``; the window task appends the window's centre relative to the
  measured position (m): ``(20,)``.  Quaternions scalar last.
* ``task="hover"`` (``Hover-v0``): hold ``target_W`` at ``target_rpy_deg``; reward per step
  ``-(|p - p*| / 1 m + angle(q, q*) / 1 rad)`` of the measurement.  The start pose is the target
  moved by up to ``start_offset``.
* ``task="window"`` (``Window-v0``): from ``start_W`` (moved by up to ``start_offset``) to
  ``target_W`` through a window (``obstacles.Window``, hole ``window_size`` m, at
  ``window_W``, normal to the path, its wall 2 m square and 2 cm thick) at ``target_rpy_deg``.
  Reward per step, of the true state: ``10 ds / L`` (progress ``ds`` m along the path of length
  ``L``) ``- 0.1 |lateral offset| / 1 m - 0.5 max(0, 1 - d / 0.1 m)`` (``d`` the exact least
  distance from the vehicle's parts to the wall, ``obstacles.clearance``), ``+10`` once on
  passing the target's plane (terminated, success); contact with the wall (``d = 0``) ends it
  with ``-10``.
* Both: ``-10`` once on leaving the envelope (the window task's other terms are 0 then, their
  ``info`` NaN); terminated when the vehicle hits the ground,
  leaves the bounds or diverges (``ExitStatus``); truncated at ``episode_s``.
* ``reset(seed=...)``: the start error from the environment's generator, the sensors' and
  wind's streams from a seed it draws.  A vector env's environment ``i`` reset with ``seed=s``
  is the single environment reset with ``s + i`` (as ``gymnasium.vector.SyncVectorEnv``), and
  equal to it bit for bit, episode after episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
    from gymnasium.utils import seeding
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError as e:    # an optional extra
    raise ImportError("tiltcopter.rl needs gymnasium: python -m pip install 'tiltcopter[rl]'") from e

from .engine.simulate import BodyWrench, ExitStatus, start_flight
from .errors import InputError
from .model.rotations import euler_to_quat, quat_mul
from .vehicle import Vehicle

__all__ = ["TiltcopterEnv", "TiltcopterVectorEnv"]

TASKS = ("hover", "window")
ACTIONS = ("actuators", "wrench")
CRASH = -10.0
"""Reward once on leaving the envelope or touching the window."""
PASSED = 10.0
"""Reward once on passing the window task's target plane."""
CLEARANCE_SCALE = 0.1
"""m: the window task's clearance penalty grows below this distance to the wall."""


def _vec3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be 3 finite numbers, got {x!r}")
    return a


class _Task:
    """The description of an environment shared by the single and the vector env: vehicle,
    task, spaces, and the operations on a batch of episodes (``_Episodes``)."""

    def __init__(self, vehicle="double-tilt", *, task: str = "hover", action: str = "actuators",
                 allocation: str = "exact", target_W=None, target_rpy_deg=(0.0, 0.0, 0.0),
                 start_W=None, window_W=None, window_size=(0.6, 0.6), control_rate: float = 100.0,
                 episode_s: float = 5.0, sensors: bool = True, noise: bool = True, wind=None,
                 start_offset=(0.05, 0.05), ground_z: float = 0.0, bound: float = 5.0):
        if task not in TASKS:
            raise InputError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
        if action not in ACTIONS:
            raise InputError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
        self.vehicle = vehicle if isinstance(vehicle, Vehicle) else Vehicle.from_preset(vehicle)
        self.task, self.action = task, action
        self.target_W = None if target_W is None else _vec3(target_W, "target_W (m)")
        self.target_q = np.asarray(euler_to_quat(*np.radians(_vec3(target_rpy_deg, "target_rpy_deg (deg)"))), float)
        off = np.asarray(start_offset, dtype=float)
        if off.shape != (2,) or not np.all((off >= 0) & np.isfinite(off)):
            raise InputError(f"start_offset must be (position m, angle rad), two finite numbers >= 0, got {start_offset!r}")
        self.start_offset = off
        if not (isinstance(episode_s, (int, float)) and episode_s > 0 and math.isfinite(episode_s)):
            raise InputError(f"episode_s must be a positive time in s, got {episode_s!r}")
        self.control_rate, self.episode_s = float(control_rate), float(episode_s)
        self.sensors, self.noise, self.wind, self.ground_z, self.bound = sensors, noise, wind, ground_z, bound
        A, N = self.vehicle.arrays, self.vehicle.n_arms
        self._lo = np.r_[A.alpha_min, A.beta_min, np.zeros(N)]
        self._hi = np.r_[A.alpha_max, A.beta_max, A.max_speed]
        self.gains = None
        if action == "wrench":
            from .control.config import AllocationConfig, ControllerConfig, mean_lever, thrust_max
            try:
                cfg = AllocationConfig(method=allocation)
            except ValueError:     # pydantic's ValidationError
                raise InputError(f"allocation must be exact, paper or constrained, got {allocation!r}") from None
            self.gains = ControllerConfig.for_vehicle(self.vehicle, allocation=cfg, rate=self.control_rate)
            self.force_scale = thrust_max(self.vehicle)
            self.moment_scale = self.force_scale * mean_lever(self.vehicle) / N
        n_act = 3 * N if action == "actuators" else 6
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float64)
        if task == "window":
            from .obstacles import Scene, Window
            self.start_W = _vec3((0.0, 0.0, 1.0) if start_W is None else start_W, "start_W (m)")
            if self.target_W is None:        # the default target: 2 m on along x
                self.target_W = self.start_W + np.r_[2.0, 0.0, 0.0]
            path = self.target_W - self.start_W
            self.length = float(np.linalg.norm(path))
            if self.length < 1e-6:
                raise InputError("the window task needs target_W away from start_W")
            self.axis = path / self.length
            self.window_W = (0.5 * (self.start_W + self.target_W) if window_W is None
                             else _vec3(window_W, "window_W (m)"))
            size = np.asarray(window_size, dtype=float)
            if size.shape != (2,) or not np.all((size > 0) & (size < 2.0)):
                raise InputError(f"window_size must be (width, height) in m, each in (0, 2), got {window_size!r}")
            yaw = math.atan2(self.axis[1], self.axis[0])
            pitch = -math.asin(max(-1.0, min(1.0, self.axis[2])))
            self.window = Window(center=tuple(self.window_W), width=float(size[0]), height=float(size[1]),
                                 rpy=(0.0, pitch, yaw))
            self.scene = Scene((self.window,))
        else:
            if self.target_W is None:
                self.target_W = np.r_[0.0, 0.0, 1.0]
            self.start_W = self.target_W if start_W is None else _vec3(start_W, "start_W (m)")
        n_obs = 17 if task == "hover" else 20
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64)

    # ---- actions
    def command_of(self, action) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self._lo + (a + 1.0) / 2.0 * (self._hi - self._lo)

    def action_of(self, command) -> np.ndarray:
        span = np.where(self._hi > self._lo, self._hi - self._lo, 1.0)
        return np.clip(2.0 * (np.asarray(command, dtype=float) - self._lo) / span - 1.0, -1.0, 1.0)

    def wrench_of(self, action) -> tuple[np.ndarray, np.ndarray]:
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return a[..., 0:3] * self.force_scale, a[..., 3:6] * self.moment_scale

    def check_actions(self, actions, n: int) -> np.ndarray:
        a = np.asarray(actions, dtype=float)
        if a.shape != (n,) + self.action_space.shape:
            raise InputError(f"actions must have shape {(n,) + self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError("actions hold NaN or infinite values; give numbers in [-1, 1]")
        return a

    def info_keys(self) -> dict:
        """The keys of a step's ``info`` and their dtypes."""
        keys = {"t": np.float64, "status": np.int64}
        if self.task == "hover":
            return keys | {"position_error_m": np.float64, "attitude_error_rad": np.float64}
        return keys | {"clearance_m": np.float64, "progress_m": np.float64, "lateral_m": np.float64,
                       "contact": bool, "passed": bool}

    # ---- episodes
    def draw_start(self, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """An episode's initial state (13,) and flight seed from the environment's generator."""
        d = rng.normal(size=3)
        p0 = self.start_W + self.start_offset[0] * rng.uniform() * d / max(np.linalg.norm(d), 1e-12)
        axis = rng.normal(size=3)
        axis /= max(np.linalg.norm(axis), 1e-12)
        ang = self.start_offset[1] * rng.uniform()
        q0 = quat_mul(np.r_[axis * math.sin(ang / 2), math.cos(ang / 2)], self.target_q)
        return np.r_[p0, q0 / np.linalg.norm(q0), np.zeros(6)], int(rng.integers(0, 2**31 - 1))

    def start(self, starts) -> _Episodes:
        x0 = np.array([s[0] for s in starts])
        flight = start_flight([self.vehicle] * len(starts), self.episode_s, x0=x0, control_rate=self.control_rate,
                              sensors=self.sensors, noise=self.noise, wind=self.wind,
                              seeds=[s[1] for s in starts], ground_z=self.ground_z, bound=self.bound,
                              log_rate=self.control_rate, gains=self.gains)
        return _Episodes(self, flight)

    def observe(self, y: np.ndarray) -> np.ndarray:
        n = y.shape[0]
        obs = np.concatenate([y[:, 0:3] - self.target_W, y[:, 3:13], np.broadcast_to(self.target_q, (n, 4))], axis=1)
        if self.task == "window":
            obs = np.concatenate([obs, self.window_W - y[:, 0:3]], axis=1)
        return obs


@dataclass
class _Outcome:
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict


class _Episodes:
    """Episodes that started together: one batched ``Flight``, advanced one control period a step."""

    def __init__(self, task: _Task, flight):
        self.task, self.flight = task, flight
        n = flight.n_vehicles
        self.live = np.ones(n, dtype=bool)
        self.progress = self._progress(flight.state) if task.task == "window" else None

    def observe(self) -> np.ndarray:
        return self.task.observe(self.flight.measurement)

    def _progress(self, x) -> np.ndarray:
        return (x[:, 0:3] - self.task.start_W) @ self.task.axis

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, _Outcome]:
        """Hold ``actions`` (n, A) for a control period; the observations and what the step gave."""
        task, f = self.task, self.flight
        if task.action == "actuators":
            f.command(task.command_of(actions))
        else:
            F, M = task.wrench_of(actions)
            f.command(BodyWrench(F_B=F, M_B=M))
        status = f.status
        crashed = status != ExitStatus.RUNNING
        truncated = ~crashed & (f.t >= task.episode_s - 1e-9 * f.dt)
        y = f.measurement
        info = {"t": np.full(len(status), f.t), "status": status.astype(np.int64)}
        if task.task == "hover":
            e_p = np.linalg.norm(y[:, 0:3] - task.target_W, axis=1)
            qn = np.maximum(np.linalg.norm(y[:, 3:7], axis=1), 1e-12)
            e_q = 2.0 * np.arccos(np.minimum(1.0, np.abs(y[:, 3:7] @ task.target_q) / qn))
            reward = -(e_p + e_q)
            terminated = crashed
            info.update(position_error_m=e_p, attitude_error_rad=e_q)
        else:
            from .obstacles import clearance
            x = f.state
            ok = np.all(np.isfinite(x), axis=1) & ~crashed
            act = f.actuators
            N = task.vehicle.n_arms
            d = np.full(len(status), np.inf)
            if ok.any():
                d[ok] = clearance(task.vehicle, task.scene, x[ok, 0:3], x[ok, 3:7], act[ok, :N],
                                  act[ok, N:2 * N]).distance
            s = self._progress(x)
            lateral = np.linalg.norm((x[:, 0:3] - task.start_W) - s[:, None] * task.axis, axis=1)
            touched = ok & (d <= 0.0)
            passed = ok & ~touched & (s >= task.length)
            reward = (10.0 * (s - self.progress) / task.length - 0.1 * lateral
                      - 0.5 * np.maximum(0.0, 1.0 - d / CLEARANCE_SCALE) + PASSED * passed)
            reward = np.where(ok & ~crashed, reward, 0.0)     # a stopped vehicle's state is not defined
            self.progress = s
            terminated = crashed | touched | passed
            truncated = truncated & ~terminated
            d, s, lateral = (np.where(crashed, np.nan, v) for v in (d, s, lateral))
            info.update(clearance_m=d, progress_m=s, lateral_m=lateral, contact=touched, passed=passed)
            crashed = crashed | touched
        reward = reward + CRASH * crashed
        self.live &= ~(terminated | truncated)
        return self.task.observe(y), _Outcome(reward, terminated, truncated, info)


class TiltcopterEnv(gym.Env):
    """One vehicle: hold a pose (``task="hover"``) or fly through a window (``"window"``),
    commanding the rotors (``action="actuators"``) or a body wrench (``"wrench"``); the module
    docstring gives the spaces, rewards and episode end.

    ``vehicle`` a ``Vehicle`` or preset name; ``target_W`` (m) and ``target_rpy_deg`` (deg) the
    pose to hold or reach; ``start_W`` (m) the window task's start (default 2 m before the
    target) and ``window_W`` (m, default half-way), ``window_size`` (width, height, m) its hole;
    ``allocation`` the allocator of wrench actions; ``control_rate`` (Hz) the rate of the actions;
    ``episode_s`` (s) an episode's length; ``sensors``, ``noise`` and ``wind`` as ``simulate``'s;
    ``start_offset`` ``(position m, angle rad)`` the largest start error; ``ground_z`` (m) the
    ground, ``bound`` (m) how far from the start a vehicle may go."""

    metadata = {"render_modes": []}

    def __init__(self, vehicle="double-tilt", **kwargs):
        super().__init__()
        self._task = _Task(vehicle, **kwargs)
        self.vehicle = self._task.vehicle
        self.action_space, self.observation_space = self._task.action_space, self._task.observation_space
        self._episodes: _Episodes | None = None

    @property
    def flight(self):
        """The episode's ``Flight`` (one vehicle), None before the first reset."""
        return None if self._episodes is None else self._episodes.flight

    def command_of(self, action) -> np.ndarray:
        """The rotor commands (alpha, beta rad; omega rad/s per rotor) an actuator action in [-1, 1] means."""
        return self._task.command_of(action)

    def action_of(self, command) -> np.ndarray:
        """The actuator action that commands ``command`` (the inverse of ``command_of`` within the limits)."""
        return self._task.action_of(command)

    def wrench_of(self, action) -> tuple[np.ndarray, np.ndarray]:
        """The body force (N) and torque (N m) a wrench action in [-1, 1] means."""
        return self._task.wrench_of(action)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._episodes = self._task.start([self._task.draw_start(self.np_random)])
        return self._episodes.observe()[0], {"t": self.flight.t}

    def step(self, action):
        if self._episodes is None or not self._episodes.live[0]:
            raise InputError("step() after the episode ended: call reset() first")
        a = self._task.check_actions(np.asarray(action, dtype=float)[None], 1)
        obs, out = self._episodes.step(a)
        info = {k: v[0].item() for k, v in out.info.items()}
        info["status"] = ExitStatus(info["status"]).name.lower()
        return obs[0], float(out.reward[0]), bool(out.terminated[0]), bool(out.truncated[0]), info

    def result(self):
        """The episode flown so far, as a ``SimulationResult`` (``Flight.result``)."""
        return None if self.flight is None else self.flight.result()


class TiltcopterVectorEnv(VectorEnv):
    """``num_envs`` environments (``TiltcopterEnv``'s arguments) on batched flights.

    Episodes that start at the same step share one ``Flight``: every reset of all
    environments, and every step's autoresets, start one batched flight; with fixed-length
    episodes and no crash every environment stays on the first.  Autoreset follows gymnasium's
    next-step mode (``metadata["autoreset_mode"]``): the step after an environment's episode
    ended resets it, ignores its action and returns its first observation with reward 0,
    neither terminated nor truncated.  ``infos`` holds per environment ``t`` (s) and ``status``
    (``ExitStatus`` code), with the hover task's errors or the window task's ``clearance_m``,
    ``progress_m``, ``lateral_m``, ``contact`` and ``passed``, each with its ``_key`` mask."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, vehicle="double-tilt", **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise InputError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self._task = _Task(vehicle, **kwargs)
        self.vehicle = self._task.vehicle
        self.single_action_space = self._task.action_space
        self.single_observation_space = self._task.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._groups: list[tuple[_Episodes, np.ndarray]] = []     # (episodes, env index of each vehicle)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    @property
    def flights(self) -> list:
        """The batched flights now holding an episode (the engine's ``Flight`` objects)."""
        return [e.flight for e, _ in self._groups]

    def _start(self, envs: np.ndarray, obs: np.ndarray) -> None:
        ep = self._task.start([self._task.draw_start(self._rngs[i]) for i in envs])
        self._groups.append((ep, envs))
        obs[envs] = ep.observe()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise InputError(f"seed must be an int or a list of {n} seeds, got {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(s)[0]
        obs = np.zeros(self.observation_space.shape)
        self._groups = []
        self._start(np.arange(n), obs)
        self._autoreset[:] = False
        self._started = True
        return obs, {"t": np.zeros(n), "_t": np.ones(n, dtype=bool)}

    def step(self, actions):
        if not self._started:
            raise InputError("step() before reset(): call reset() first")
        n = self.num_envs
        a = self._task.check_actions(actions, n)
        obs = np.zeros(self.observation_space.shape)
        reward, term, trunc = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        info: dict = {}
        for key, dtype in self._task.info_keys().items():
            info[key], info["_" + key] = np.zeros(n, dtype=dtype), np.zeros(n, dtype=bool)
        keep = []
        for ep, envs in self._groups:
            if not ep.live.any():
                continue
            took = ep.live.copy()      # its vehicles whose episode runs (an ended one's env may be elsewhere now)
            o, out = ep.step(a[envs])
            keep.append((ep, envs))
            idx = envs[took]
            obs[idx], reward[idx], term[idx], trunc[idx] = o[took], out.reward[took], out.terminated[took], \
                out.truncated[took]
            for key, v in out.info.items():
                info[key][idx] = v[took]
                info["_" + key][idx] = True
        self._groups = [(ep, envs) for ep, envs in keep if ep.live.any()]
        again = np.flatnonzero(self._autoreset)
        if again.size:
            self._start(again, obs)
        self._autoreset = term | trunc
        return obs, reward, term, trunc, info

    def close_extras(self, **kwargs):
        self._groups = []


gym.register(id="tiltcopter/Hover-v0", entry_point="tiltcopter.rl:TiltcopterEnv",
             vector_entry_point="tiltcopter.rl:TiltcopterVectorEnv")
gym.register(id="tiltcopter/Window-v0", entry_point="tiltcopter.rl:TiltcopterEnv",
             vector_entry_point="tiltcopter.rl:TiltcopterVectorEnv", kwargs={"task": "window"})
