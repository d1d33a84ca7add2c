"""Scenarios flown: way-point references through obstacles, simulated in one batch and checked
against the exact geometry (``obstacles.check_flight``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FlightOutcome", "fly", "CascadeController"]


@dataclass(frozen=True)
class FlightOutcome:
    """A batch of scenario flights."""

    result: object
    """The ``SimulationResult``, contacts turned into ``ExitStatus.CONTACT`` and cut there."""
    references: list
    """The sampled ``scenario.Reference`` of each vehicle."""
    contacts: list
    """An ``obstacles.Contact`` or None per vehicle."""
    least_clearance: np.ndarray
    """m, (B,): the least distance between the vehicle and an obstacle over its flight (0 on contact)."""
    final_error: np.ndarray
    """m, (B,): distance from the last way-point at the end (inf if the flight stopped early)."""
    passed: np.ndarray
    """(B,) bool: finished without contact and within ``tolerance`` of the last way-point."""

    def status(self, b: int = 0):
        return self.result.exit_status(b)

    def summary(self, b: int = 0) -> dict:
        st, t = self.status(b)
        c = self.contacts[b]
        return {"status": st.name, "time_s": t, "passed": bool(self.passed[b]),
                "least_clearance_m": float(self.least_clearance[b]), "final_error_m": float(self.final_error[b]),
                "contact": None if c is None else {"time_s": c.time, "part": c.part, "obstacle": c.obstacle}}


def fly(vehicles, scenarios, *, dt: float = 1e-3, log_rate: float = 100.0, tolerance: float = 0.05,
        bound: float = 10.0, **simulate_kwargs) -> FlightOutcome:
    """Fly each vehicle through its ``scenario.WaypointScenario`` (one for all, or one per vehicle;
    same duration) with the built-in controller, and check it against the scenario's obstacles.
    A flight stops (``LEFT_BOUNDS``) ``bound`` m from its start.  ``controller="cascade"`` flies
    a traditional quadrotor with ``CascadeController`` (through the Python path) instead of the
    built-in controller, which holds the reference attitude and so cannot translate an
    underactuated vehicle.  Other keywords go to ``simulate`` (``gains``, ``noise``, ``seeds``, ...)."""
    from .engine.simulate import ExitStatus, simulate
    from .obstacles import Scene, check_flight
    from .scenario import WaypointScenario
    from .vehicle import Vehicle

    vs = [vehicles] if isinstance(vehicles, Vehicle) else list(vehicles)
    scs = [scenarios] * len(vs) if isinstance(scenarios, WaypointScenario) else list(scenarios)
    if len(scs) != len(vs) or not all(isinstance(s, WaypointScenario) for s in scs):
        raise ValueError(f"give one WaypointScenario or {len(vs)} of them")
    refs = [s.sample(dt) for s in scs]
    if len({r.t.size for r in refs}) != 1:
        raise ValueError("the scenarios of a batch must last equally long; give their way-points the same durations")
    x0 = np.array([s.initial_state for s in scs])
    if simulate_kwargs.get("controller") == "cascade":
        simulate_kwargs["controller"] = CascadeController(vs, refs, dt)
        simulate_kwargs.setdefault("control_rate", 250.0)
    res = simulate(vs, float(refs[0].t[-1]), dt=dt, x0=x0, reference=refs, log_rate=log_rate, bound=bound,
                   **simulate_kwargs)
    res, contacts, least = check_flight(res, vs, [Scene(s.obstacles) for s in scs])
    end = np.array([s.waypoints[-1].p_W for s in scs], dtype=float)
    last = res.state[:, -1, 0:3]
    err = np.where(np.all(np.isfinite(last), axis=1), np.linalg.norm(np.nan_to_num(last) - end, axis=1), np.inf)
    passed = (res.status == int(ExitStatus.FINISHED)) & (err <= tolerance)
    return FlightOutcome(res, refs, contacts, least, err, passed)


class CascadeController:
    """A traditional quadrotor's controller, for ``simulate(controller=...)``: the position loop
    asks for a force, the thrust axis z_B is turned along it (the only way an underactuated
    vehicle accelerates), the reference's yaw kept; a geometric attitude loop (Lee et al. 2010)
    gives the torque; the exact allocator mixes thrust along z_B and torque into rotor speeds.

    ``refs``: one ``scenario.Reference`` per vehicle of the batch, sampled at ``dt``; gains from
    natural frequencies ``position_hz``/``attitude_hz`` with damping 1 on each vehicle's mass
    and inertia.
    """

    def __init__(self, vehicles, refs, dt: float, position_hz: float = 0.6, attitude_hz: float = 4.0):
        from .control.allocation import ExactAllocator
        from .model.rotations import quat_to_rot

        self.vs = list(vehicles)
        self.refs, self.dt = list(refs), dt
        self._rot = quat_to_rot
        self.alloc = [ExactAllocator(v) for v in self.vs]
        wp, wa = 2 * np.pi * position_hz, 2 * np.pi * attitude_hz
        self.m = np.array([v.mass for v in self.vs])
        self.J = np.array([v.arrays.J for v in self.vs])
        self.kp, self.kd = self.m * wp**2, 2 * self.m * wp
        self.kR, self.kw = self.J * wa**2, 2 * self.J * wa
        self.g = np.array([v.gravity for v in self.vs])

    def __call__(self, t, y):
        out = []
        for b, v in enumerate(self.vs):
            r = self.refs[b]
            j = min(int(round(t / self.dt)), len(r.t) - 1)
            R = self._rot(y[b, 3:7])
            v_W = R @ y[b, 7:10]
            F = self.m[b] * (r.a_W[j] + np.array([0.0, 0.0, self.g[b]])) + self.kp[b] * (r.p_W[j] - y[b, 0:3]) \
                + self.kd[b] * (r.v_W[j] - v_W)
            z = F / np.linalg.norm(F)
            x_ref = self._rot(r.q_WB[j])[:, 0]
            yv = np.cross(z, x_ref)
            yv /= np.linalg.norm(yv)
            Rd = np.column_stack([np.cross(yv, z), yv, z])
            E = Rd.T @ R - R.T @ Rd
            eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
            w = y[b, 10:13]
            M = -self.kR[b] @ eR - self.kw[b] @ w + np.cross(w, self.J[b] @ w)
            A = v.arrays
            a = self.alloc[b].allocate(np.array([0.0, 0.0, F @ R[:, 2]]), M, A.alpha_fixed, A.beta_fixed)
            out.append(np.concatenate([a.alpha, a.beta, np.clip(a.omega, 0.0, A.max_speed)]))
        return np.array(out)


def tunnel_geometry(vehicle, tunnel) -> dict:
    """The exact cross-section (m) the vehicle occupies hovering at the attitude it holds through
    ``tunnel`` (a ``scenario.RolledTunnel``; level for ``attitude="level"``), from its
    least-power trim: ``width``, ``height``, ``hover_feasible`` and the trim's message."""
    from .control.trim import trim
    from .model.rotations import quat_to_euler
    from .passage import extent

    rpy = quat_to_euler(tunnel.q_WB)
    t = trim(vehicle, *rpy)
    side, up = tunnel.axes_W
    kw = dict(roll=rpy[0], pitch=rpy[1], yaw=rpy[2])
    return {"width": float(np.ptp(extent(vehicle, t.alpha, t.beta, side, **kw))),
            "height": float(np.ptp(extent(vehicle, t.alpha, t.beta, up, **kw))),
            "hover_feasible": bool(t.feasible), "message": t.message}


def tunnel_sweep(vehicle, sizes, *, dimension: str = "height", other: float = 0.6, attitude: str = "parallel",
                 controller=None, **tunnel_kwargs) -> dict:
    """Fly ``vehicle`` through ``scenario.RolledTunnel``s whose ``dimension`` (``"height"`` or
    ``"width"``) takes each of ``sizes`` (m), the other dimension ``other`` m, in one batch, the
    path centred on the vehicle's hover cross-section.  Returns ``sizes``, ``passed``,
    ``least_clearance`` (m), ``status`` names, ``narrowest`` (the smallest size from which every
    larger one passed; None if the largest fails) and the exact hover cross-section."""
    from dataclasses import replace

    from .scenario import RolledTunnel

    if dimension not in ("height", "width"):
        raise ValueError(f"dimension must be 'height' or 'width', got {dimension!r}")
    sizes = np.sort(np.asarray(sizes, dtype=float))
    if sizes.ndim != 1 or sizes.size == 0 or not np.all(sizes > 0):
        raise ValueError("sizes must be positive tunnel dimensions in m")
    base = RolledTunnel(width=other, height=other, attitude=attitude, **tunnel_kwargs).centred_for(vehicle)
    tunnels = [replace(base, **{dimension: float(s)}) for s in sizes]
    out = fly([vehicle] * len(sizes), [t.scenario() for t in tunnels], controller=controller)
    passed = np.asarray(out.passed, dtype=bool)
    fail = np.flatnonzero(~passed)
    k = 0 if fail.size == 0 else fail[-1] + 1
    return {"vehicle": vehicle.name, "dimension": dimension, "other": other, "attitude": attitude,
            "sizes": sizes, "passed": passed, "least_clearance": out.least_clearance,
            "status": [out.status(b)[0].name for b in range(len(sizes))],
            "narrowest": float(np.round(sizes[k], 9)) if k < sizes.size else None, "geometry": tunnel_geometry(vehicle, base)}
