"""The paper's Sec. 5 experiment: the manoeuvre flown over a sweep of roll set-points, per allocator.

``roll_sweep`` flies ``PaperManoeuvre(roll)`` for every set-point and every controller set-up
in one batched ``simulate`` call per set-up, and returns one record per (set-up, set-point)
with the per-phase metrics of Figs. 15-16 and a stability verdict.

Two families of set-ups:

* ``paper_setup``: the paper's wrench generation (every rotor along the desired force) and a
  PID set-up like its own — PIDs on the pose errors, tuned at level hover, fed set-points only
  (no trajectory feed-forward) and without the model-based terms;
* ``tuned_setup``: our controller — exact (or constrained) allocation, trajectory
  feed-forward, servo-lag lead and latency compensation (``control.config``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .control.config import AllocationConfig, AllocationMethod, ControllerConfig
from .errors import InputError
from .metrics import phase_metrics
from .plant.motor import electrical_power
from .scenario import PaperManoeuvre

__all__ = ["SweepSetup", "LevelMixerPaperAllocator", "paper_setup", "paper_level_setup", "tuned_setup", "default_setups", "roll_sweep", "STABILITY_LIMITS",
           "PAPER_ROLLS_DEG", "EXTENDED_ROLLS_DEG", "roll_sweep_to_file"]

PAPER_ROLLS_DEG = tuple(float(r) for r in range(-60, 61, 5))
"""The paper's sweep: -60 to 60 deg in 5 deg steps."""
EXTENDED_ROLLS_DEG = tuple(float(r) for r in range(-90, 91, 5))
"""The sweep carried on to +-90 deg."""
COMPILED_ALLOCATORS = ("paper", "exact")
"""Allocators the engine runs compiled; the others fly through the Python-controller path."""
GROUND_BELOW_START = 1.0
"""The floor of the sweep's flights, m below the start: a vehicle that falls to it stops as
``hit_ground`` (a fall is never reported as a finished flight)."""
STABILITY_LIMITS = {"max_position_error_m": 0.25, "max_attitude_error_rad": 0.35}
"""A flight is *stable* when it finishes inside the envelope and its largest errors over the
whole manoeuvre stay below these (m, rad): a vehicle that tumbles or drifts away fails."""


@dataclass(frozen=True)
class SweepSetup:
    """A named controller set-up: ``config(vehicle)`` builds its ``ControllerConfig``."""

    name: str
    allocator: str
    """Recorded as ``allocator``: ``paper``, ``exact`` or ``constrained``."""
    position_bandwidth: float = 2.0
    attitude_bandwidth: float = 10.0
    model_terms: bool = True
    """The controller's model-based terms (servo-lag lead, drag feed-forward); the sensing
    (the delay-compensating estimator) is the same for every set-up so that a comparison
    measures the controller and the allocator."""
    level_mixer: bool = False
    """Paper allocator only: solve the speeds with the level vehicle's mixer (``LevelMixerPaperAllocator``)."""
    rate: float = 250.0
    """Hz: the controller's rate."""
    feedforward: bool = True
    """Give the controller the trajectory's derivatives (velocity, acceleration, rates) for its
    feed-forward; ``False`` gives it the pose set-points only, as plain PIDs see them."""
    disturbance: bool = False
    """The disturbance observer (``DisturbanceConfig.tuned()``) and the estimator it needs
    (``EstimatorConfig.for_wind()``): the set-up for wind."""
    parts_feedforward: bool = True
    """With the model terms: the moving parts' feed-forward (``ControllerConfig.parts_feedforward``)."""

    def config(self, vehicle) -> ControllerConfig:
        from .control.config import DisturbanceConfig, EstimatorConfig

        extra = {} if self.model_terms else {"lead_time": 0.0, "drag_feedforward": False, "parts_feedforward": False}
        if self.disturbance:
            extra["disturbance"] = DisturbanceConfig.tuned()
            extra["estimator"] = EstimatorConfig.for_wind()
        if not self.parts_feedforward:
            extra["parts_feedforward"] = False
        return ControllerConfig.for_vehicle(vehicle, position_bandwidth=self.position_bandwidth,
                                            attitude_bandwidth=self.attitude_bandwidth, rate=self.rate,
                                            allocation=AllocationConfig(method=AllocationMethod(self.allocator)),
                                            **extra)


def paper_setup() -> SweepSetup:
    """The paper's scheme: rotors along the desired force, PIDs like its own (see module docstring)."""
    return SweepSetup("paper", "paper", feedforward=False, model_terms=False)


def tuned_setup(allocator: str = "exact") -> SweepSetup:
    """Our controller with the given allocator."""
    return SweepSetup(f"tuned-{allocator}", allocator)


def wind_setup(allocator: str = "exact") -> SweepSetup:
    """Our controller for wind: the disturbance observer and a position bandwidth of 4 rad/s
    (``ControllerConfig.for_wind``)."""
    return SweepSetup(f"wind-{allocator}", allocator, position_bandwidth=4.0, disturbance=True)


def paper_level_setup() -> SweepSetup:
    """The paper's set-up with the level vehicle's mixer for the speeds (``LevelMixerPaperAllocator``)."""
    return SweepSetup("paper-level-mixer", "paper", feedforward=False, model_terms=False, level_mixer=True)


def default_setups() -> list[SweepSetup]:
    """The paper's set-up (both readings of its speed computation), and ours with each allocator."""
    return [paper_setup(), paper_level_setup(), tuned_setup("exact"), tuned_setup("constrained")]


def _records(setup: SweepSetup, rolls_deg, refs, res, vehicle, log_every: int) -> list[dict]:
    out = []
    N = vehicle.n_arms
    k = vehicle.arrays.k
    for i, (roll, full) in enumerate(zip(rolls_deg, refs)):
        st = res.state[i]
        ref = full.every(log_every, st.shape[0])
        T = len(ref.t)
        status, t_exit = res.exit_status(i)
        finished = status.name == "FINISHED"
        # one record per allocator and set-point: the level-mixer reading of the paper's scheme is its own
        rec = {"setup": setup.name, "allocator": "paper-level-mixer" if setup.level_mixer else setup.allocator,
               "roll_deg": float(roll),
               "status": status.name.lower(), "exit_time_s": t_exit}
        if finished:
            motor = res.motor[i, :T]
            servo = res.servo[i, :T]
            volts = res.commands[i, :T, 3 * N:4 * N]
            power = np.sum(electrical_power(volts, motor[:, N:2 * N]), axis=-1)  # lossless ESC: net V i
            mm = phase_metrics(ref.t, st[:T, 0:3], st[:T, 3:7], ref, omega=motor[:, :N],
                               alpha=servo[:, :N], beta=servo[:, 2 * N:3 * N], thrust=k * motor[:, :N] ** 2,
                               power=power)
            rec["max_position_error_m"] = mm["all"]["max_position"]
            rec["max_attitude_error_rad"] = mm["all"]["max_attitude"]
            for ph, vals in mm.items():
                for key, val in vals.items():
                    rec[f"{key.split('_', 1)[0]}_{ph}_{key.split('_', 1)[1]}" if key.startswith(("rms_", "max_"))
                        else f"{ph}_{key}"] = val
            rec["stable"] = bool(all(np.isfinite(rec[key]) and rec[key] < lim for key, lim in STABILITY_LIMITS.items()))
        else:
            rec["max_position_error_m"] = math.inf
            rec["max_attitude_error_rad"] = math.inf
            rec["stable"] = False
        out.append(rec)
    return out


class LevelMixerPaperAllocator:
    """The paper's wrench generation with its speeds solved by the *level* vehicle's mixer.

    Directions as ``PaperAllocator`` (every rotor along the desired force), but the thrusts
    solve the six wrench equations of the vehicle at rest (rotors along z_B, Eqs. 21-23), as a
    mixer that does not see the tilt would: the roll and pitch torque a thrust difference
    makes then shrinks as the rotors tilt away from z_B (the lever ``L cos`` of the tilt), the
    loss of "momentum arm" the paper gives as the cause of its growing roll error.
    """

    def __init__(self, vehicle, config):
        from .control.allocation import PaperAllocator, _cross, _direction

        self.inner = PaperAllocator(vehicle, config)
        g = self.inner.geo
        a0, b0 = g.alpha_fixed, g.beta_fixed
        d0 = np.einsum("nij,nj->ni", g.R_BA, _direction(a0, b0))
        A = np.vstack([d0.T, (_cross(g.levers(a0, b0), d0) + g.c[:, None] * d0).T])
        self.mixer = np.linalg.pinv(g.row_scale[:, None] * A, rcond=1e-10) * g.row_scale
        self.geo = g

    def allocate(self, F_B, M_B, alpha, beta, omega, *, active=None, up_B=None):
        from .control.allocation import _direction, recover_rotor

        ref = self.inner.allocate(F_B, M_B, alpha, beta, omega, active=active, up_B=up_B)
        g = self.geo
        T_level = self.mixer @ np.concatenate([[0.0, 0.0, float(np.linalg.norm(F_B))], M_B])
        a, b, T = np.array(ref.alpha), np.array(ref.beta), np.zeros(g.n)
        for i in range(g.n):
            a[i], b[i], T[i] = recover_rotor(g, i, T_level[i] * _direction(ref.alpha[i], ref.beta[i]), a[i], b[i])
        return self.inner._result(a, b, T, np.ones(g.n, dtype=bool) if active is None else active)


class _PythonController:
    """The reference ``Controller`` per vehicle as a Python controller for ``simulate``: the path
    of allocators without a compiled twin (``constrained``).  The allocator starts from its own
    previous command (the Python plug-in sees the measurement, not the actuators)."""

    def __init__(self, vehicle, config: ControllerConfig, refs, feedforward: bool, level_mixer: bool = False):
        from .control.controller import Controller

        self.ctls = [Controller(vehicle, config) for _ in refs]
        if level_mixer:
            for c in self.ctls:
                c.allocator = LevelMixerPaperAllocator(vehicle, config.allocation)
        self.refs = refs
        self.ff = feedforward
        self.dt_ref = float(refs[0].t[1] - refs[0].t[0])
        hover = np.sqrt(vehicle.weight / vehicle.n_arms / vehicle.arrays.k)
        self.states = [c.initial_state(np.r_[r.p_W[0], r.q_WB[0], np.zeros(6)], self._ref(r, 0), omega=hover)
                       for c, r in zip(self.ctls, refs)]
        self.domega = [np.gradient(r.omega_B, r.t, axis=0) for r in refs]

    def _ref(self, r, k, i=None):
        from .control.controller import Reference

        if not self.ff:  # a set-point with zero derivatives, as the engine fills pose-only rows
            z = np.zeros(3)
            return Reference(r.p_W[k], r.q_WB[k], z, z, z, z)
        dw = self.domega[i][k] if i is not None else np.zeros(3)
        return Reference(r.p_W[k], r.q_WB[k], r.v_W[k], r.a_W[k], r.omega_B[k], dw)

    def __call__(self, t, y):
        k = min(int(round(t / self.dt_ref)), len(self.refs[0].t) - 1)
        out = []
        for i, (c, r) in enumerate(zip(self.ctls, self.refs)):
            if np.all(np.isfinite(y[i])):
                alloc, self.states[i] = c.step(self.states[i], y[i], self._ref(r, k, i))
            st = self.states[i]
            out.append(np.concatenate([st.alpha, st.beta, st.omega]))
        return np.array(out)


def roll_sweep(vehicle=None, rolls_deg: Sequence[float] = EXTENDED_ROLLS_DEG, setups: Sequence[SweepSetup] | None = None,
               *, sensors: bool = True, noise: bool = True, seed: int = 0, seeds=None, dt: float = 1e-3,
               log_rate: float = 100.0, manoeuvre: dict | None = None, servo_reaction: bool = True,
               gyroscopic: bool = True, wind=None, return_results: bool = False, faults=None,
               moving_mass: bool = False):
    """Fly the paper's manoeuvre for each roll set-point (deg) and set-up; one batch per set-up.

    Returns the records (one dict per set-up and set-point: ``setup``, ``allocator``,
    ``roll_deg``, ``stable``, ``status``, ``max_position_error_m``, ``max_attitude_error_rad``,
    ``rms_<phase>_<e>`` and ``max_<phase>_<e>`` for e in x, y, z (m), roll, pitch, yaw,
    position, attitude (rad), settling times (s), peak rotor speed (rad/s), servo ranges (rad)
    and rates (rad/s), thrust (N) and energy (J)), and with ``return_results`` also the
    ``SimulationResult`` per set-up.  Every vehicle gets seed ``seed + index`` (or ``seeds``, one
    per set-point) so a set-point's flight does not depend on the others in the sweep.
    ``servo_reaction`` and ``gyroscopic``: those plant effects (``simulate``; on by default, off
    is the paper's analysis); ``moving_mass``: the configuration-dependent mass distribution
    (``simulate``).
    ``wind``: a ``plant.Wind`` for every set-point or a list of one per set-point (``simulate``);
    ``faults``: ``plant.faults.Fault``s for every set-point or a list of lists, one per set-point
    (``simulate``; a Python controller is never told of one).
    """
    from .engine import simulate
    from .vehicle import Vehicle

    vehicle = Vehicle.from_preset("double-tilt") if vehicle is None else vehicle
    setups = default_setups() if setups is None else list(setups)
    rolls = [float(r) for r in rolls_deg]
    if not rolls:
        raise InputError("rolls_deg is empty; give at least one roll set-point in deg")
    seeds = seed + np.arange(len(rolls)) if seeds is None else np.asarray(seeds, dtype=np.int64)
    if seeds.shape != (len(rolls),):
        raise InputError(f"seeds must give one seed per set-point ({len(rolls)}), got shape {seeds.shape}")
    ms = [PaperManoeuvre(math.radians(r), **(manoeuvre or {})) for r in rolls]
    from .memory import check_memory

    # per set-point: the sampled reference (about 25 numbers a step) and its rows for the engine
    check_memory(8.0 * 50 * len(rolls) * (ms[0].duration / dt + 1), f"the references of {len(rolls)} set-points",
                 "give fewer set-points (a larger step) or a larger dt")
    refs = [m.sample(dt) for m in ms]
    x0 = np.array([np.r_[r.p_W[0], r.q_WB[0], np.zeros(6)] for r in refs])
    records, results = [], {}
    for s in setups:
        cfg = s.config(vehicle)
        if s.feedforward:
            reference = refs
        else:
            reference = np.stack([np.concatenate([r.p_W, r.q_WB], axis=1) for r in refs])
        python = s.allocator not in COMPILED_ALLOCATORS or s.level_mixer
        res = simulate([vehicle] * len(rolls), ms[0].duration, dt=dt, x0=x0, reference=reference,
                       reference_times=None if s.feedforward else refs[0].t, gains=None if python else cfg,
                       controller=_PythonController(vehicle, cfg, refs, s.feedforward, s.level_mixer) if python else None,
                       control_rate=cfg.rate if python else None,
                       sensors=sensors, noise=noise, seeds=seeds, log_rate=log_rate,
                       servo_reaction=servo_reaction, gyroscopic=gyroscopic, wind=wind, faults=faults,
                       moving_mass=moving_mass,
                       bound=10.0, max_rate=50.0, ground_z=ms[0].start_W[2] - GROUND_BELOW_START)
        records += _records(s, rolls, refs, res, vehicle, int(round(1.0 / (log_rate * dt))))
        results[s.name] = res
    return (records, results) if return_results else records


# ---- a sweep into a file: each finished chunk kept, the same command resumes -------------
def _parts_folder(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def roll_sweep_to_file(out, vehicle, rolls_deg: Sequence[float], setups: Sequence[SweepSetup], *, chunk_size: int = 8,
                       noise: bool = True, seed: int = 0, wind=None, client=None,
                       progress=None) -> tuple[list[dict], int, int]:
    """``roll_sweep`` into the JSON file ``out``, ``chunk_size`` set-points at a time, resumable.

    Each finished chunk is written (atomically) into ``<out>.parts/`` as it completes, beside a
    manifest of the sweep; run again with the same arguments after an interruption (Ctrl-C, a
    kill, a crash) and the finished chunks are read back, not flown again.  Every set-point keeps
    the seed it has in one whole run (``seed + index``), so the records do not depend on where the
    sweep stopped.  At the end ``out`` is written (atomically, strict JSON: ``metrics.json_record``)
    and the parts folder removed.  A parts folder of a different sweep is refused, and so is a
    second process writing the same ``out`` (a lock held while the sweep runs, released by the
    system however the process ends).  With a ``dask.distributed`` ``client`` the missing chunks
    fly on the cluster and each is written as it comes back.  Returns ``(records, chunks read
    back, chunks flown)``; ``progress(done, total)`` is called after each chunk.
    """
    import shutil

    from .errors import OutputError
    from .files import check_output_file, dumps, lock_parts_folder, write_json
    from .metrics import json_record

    out = check_output_file(out)
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise InputError(f"chunk_size must be a whole number of set-points >= 1, got {chunk_size!r}")
    rolls = [float(r) for r in rolls_deg]
    if not rolls:
        raise InputError("rolls_deg is empty; give at least one roll set-point in deg")
    setups = list(setups)
    manifest = {"format": 1, "vehicle": vehicle.model_dump(mode="json"), "rolls_deg": rolls,
                "setups": [vars(s) for s in setups], "noise": bool(noise), "seed": int(seed), "chunk_size": chunk_size,
                "wind": None if wind is None else wind.model_dump(mode="json")}
    parts = _parts_folder(out)
    lock = lock_parts_folder(out, parts)
    try:
        mf = parts / "manifest.json"
        if mf.exists():
            try:
                same = json.loads(mf.read_text()) == json.loads(dumps(manifest))
            except (OSError, ValueError):
                same = False
            if not same:
                raise OutputError(f"--out {out}: {parts} holds the chunks of a different sweep; remove it, or give "
                                  "the arguments it was started with, or another --out")
        else:
            write_json(mf, manifest)
        jobs = [(si, s, k, rolls[k:k + chunk_size]) for si, s in enumerate(setups)
                for k in range(0, len(rolls), chunk_size)]
        files = [parts / f"chunk-{si:03d}-{k // chunk_size:05d}.json" for si, _, k, _ in jobs]
        done: dict[int, list] = {}
        for n, ((si, s, k, chunk), f) in enumerate(zip(jobs, files)):
            if f.exists():
                try:
                    recs = json.loads(f.read_text())
                    if [r["roll_deg"] for r in recs] == chunk and all(r["setup"] == s.name for r in recs):
                        done[n] = recs
                except (OSError, ValueError, KeyError, TypeError):
                    pass                         # a foreign file: fly the chunk again
        resumed = len(done)
        missing = [n for n in range(len(jobs)) if n not in done]

        def finished(n: int, recs: list) -> None:
            recs = [json_record(r) for r in recs]
            write_json(files[n], recs, indent=None)
            done[n] = recs
            if progress is not None:
                progress(len(done), len(jobs))

        seeds_of = lambda k, chunk: seed + np.arange(k, k + len(chunk))  # noqa: E731 - as in one whole run
        if client is None:
            for n in missing:
                _, s, k, chunk = jobs[n]
                finished(n, roll_sweep(vehicle, chunk, [s], noise=noise, seeds=seeds_of(k, chunk), wind=wind))
        else:
            from distributed import as_completed

            from .distributed import _chunk

            futures = {client.submit(_chunk, vehicle, jobs[n][3], [jobs[n][1]], seeds_of(jobs[n][2], jobs[n][3]),
                                     {"noise": noise, "wind": wind}, pure=False): n for n in missing}
            for future, recs in as_completed(futures, with_results=True):
                finished(futures[future], recs)
        records = [r for n in range(len(jobs)) for r in done[n]]
        write_json(out, records, indent=1)
        shutil.rmtree(parts, ignore_errors=True)
        return records, resumed, len(missing)
    finally:
        lock.close()
