"""Scenarios flown: way-point references through obstacles, simulated in one batch and checked
against the exact geometry (``obstacles.check_flight``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["FlightOutcome", "fly", "CascadeController", "tunnel_geometry", "tunnel_sweep", "folded_angles",
           "window_passage", "narrowest_window", "fold_intervals", "FoldController", "window_flight"]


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
        raise InputError(f"give one WaypointScenario or {len(vs)} of them")
    refs = [s.sample(dt) for s in scs]
    if len({r.t.size for r in refs}) != 1:
        raise InputError("the scenarios of a batch must last equally long; give their way-points the same durations")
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
        raise InputError(f"dimension must be 'height' or 'width', got {dimension!r}")
    sizes = np.sort(np.asarray(sizes, dtype=float))
    if sizes.ndim != 1 or sizes.size == 0 or not np.all(sizes > 0):
        raise InputError("sizes must be positive tunnel dimensions in m")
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


def folded_angles(vehicle, rotor: int, yaw: float, across_W=(0.0, 1.0, 0.0)) -> tuple[float, float]:
    """Joint angles (rad) turning rotor ``rotor`` of the level vehicle at ``yaw`` so its axis lies
    along ``across_W`` (horizontal; either sense): its cone is then thinnest across a window
    whose width runs along ``across_W`` (``passage.lowest_profile``: along the axis).  Raises
    ``ValueError`` if the rotor's joints cannot reach it."""
    from .model.kinematics import thrust_direction

    A = vehicle.arrays
    target = np.arctan2(across_W[1], across_W[0])
    theta = float(np.arctan2(A.R_BA[rotor][1, 0], A.R_BA[rotor][0, 0]))
    for a in (0.0, np.pi):
        for tgt in (target, target + np.pi):
            # alpha = 0: d = (-cos b, sin b, 0), at angle pi - b; alpha = pi: (-cos b, -sin b, 0), at pi + b
            b = (yaw + theta + np.pi - tgt) if a == 0.0 else (tgt - yaw - theta - np.pi)
            b = float(np.mod(b, 2 * np.pi))
            if A.alpha_min[rotor] - 1e-12 <= a <= A.alpha_max[rotor] + 1e-12 and A.beta_min[rotor] - 1e-12 <= b \
                    <= A.beta_max[rotor] + 1e-12:
                al, be = A.alpha_fixed.copy(), A.beta_fixed.copy()
                al[rotor], be[rotor] = a, b
                R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
                d = R @ thrust_direction(vehicle, al, be)[rotor]
                if abs(abs(d @ np.asarray(across_W, float)) - np.linalg.norm(across_W)) < 1e-9:
                    return a, b
    raise InputError(f"rotor {rotor}: its joints cannot turn its axis across the window")


def window_passage(vehicle, width: float, height: float, yaw: float, *, thickness: float = 0.02,
                   travel: float = 0.5, step: float = 0.0025, fold: bool = True, offsets=(0.0,)) -> dict:
    """Sec. 3.2's rotor-by-rotor window, in exact geometry (kinematic: poses, not a flight).

    The level vehicle at ``yaw`` moves along x_W through a window (``obstacles.Window``, hole
    ``width`` along y_W by ``height`` along z_W, in a wall ``thickness`` thick at x = 0) from
    ``-travel`` to ``+travel`` m in steps of ``step``; at each pose at most one rotor is folded
    across the window (``folded_angles``) and off, only where the unfolded vehicle would touch,
    and the vehicle is shifted sideways by one of ``offsets`` (m along y_W), chosen together for
    the largest clearance (the other three rotors must hold the vehicle: ``hover_on_three``,
    from the trim with that rotor inactive).
    Returns the poses ``x``, the ``folded`` rotor (-1: none) and ``offset`` per pose, the
    ``clearance`` (m), ``passes`` (clearance > 0 throughout) and ``largest_shift`` (m, the
    largest change of offset between neighbouring poses: the plan is kinematic, and a flight
    must make these shifts smoothly)."""
    from .control.config import TrimConfig
    from .control.trim import trim
    from .model.rotations import euler_to_quat
    from .obstacles import Scene, Window, clearance

    N = vehicle.n_arms
    A = vehicle.arrays
    scene = Scene((Window((0.0, 0.0, 0.0), width, height, thickness=thickness,
                          frame=max(2.0, 2 * max(width, height) + 0.1)),))
    xs = np.arange(-travel, travel + 1e-12, step)
    options = [(-1, A.alpha_fixed.copy(), A.beta_fixed.copy())]
    if fold:
        for i in range(N):
            a, b = folded_angles(vehicle, i, yaw)
            al, be = A.alpha_fixed.copy(), A.beta_fixed.copy()
            al[i], be[i] = a, b
            options.append((i, al, be))
    offs = np.asarray(offsets, dtype=float)
    combos = [(o, y) for o in options for y in offs]
    K = len(combos)
    p = np.zeros((K * xs.size, 3))
    p[:, 0] = np.tile(xs, K)
    p[:, 1] = np.repeat([y for _, y in combos], xs.size)
    q = np.tile(euler_to_quat(0.0, 0.0, yaw), (K * xs.size, 1))
    al = np.repeat(np.array([o[1] for o, _ in combos]), xs.size, axis=0)
    be = np.repeat(np.array([o[2] for o, _ in combos]), xs.size, axis=0)
    c = clearance(vehicle, scene, p, q, al, be).distance.reshape(K, xs.size)
    # fold only where the unfolded vehicle would touch: unfolded (least offset first) if it
    # clears, else the folded option with the largest clearance
    unfolded = np.array([o[0] < 0 for o, _ in combos])
    rank = np.where(unfolded[:, None] & (c > 0), 1.0 + c, c) - 1e-9 * np.array([abs(y) for _, y in combos])[:, None]
    best = np.argmax(rank, axis=0)
    cl = c[best, np.arange(xs.size)]
    shift = np.array([combos[k][1] for k in best])
    three = [trim(vehicle, 0.0, 0.0, yaw, config=TrimConfig(active=tuple(j != i for j in range(N)))).feasible
             for i in range(N)]
    return {"x": xs, "folded": np.array([combos[k][0][0] for k in best]), "offset": shift, "clearance": cl,
            "passes": bool(np.all(cl > 0)), "hover_on_three": three, "width": width, "height": height, "yaw": yaw,
            "largest_shift": float(np.max(np.abs(np.diff(shift)))) if xs.size > 1 else 0.0}


def narrowest_window(vehicle, height: float, yaws, *, fold: bool = True, lo: float = 0.05, hi: float = 1.0,
                     tol: float = 5e-4, **kwargs) -> dict:
    """The narrowest window width (m) ``window_passage`` passes, by bisection, at the best of
    ``yaws`` (rad): ``{"width", "yaw", "per_yaw"}``."""
    per = []
    for yaw in np.atleast_1d(yaws):
        a, b = lo, hi
        if not window_passage(vehicle, b, height, float(yaw), fold=fold, **kwargs)["passes"]:
            per.append(np.inf)
            continue
        while b - a > tol:
            m = 0.5 * (a + b)
            if window_passage(vehicle, m, height, float(yaw), fold=fold, **kwargs)["passes"]:
                b = m
            else:
                a = m
        per.append(b)
    k = int(np.argmin(per))
    return {"width": float(per[k]), "yaw": float(np.atleast_1d(yaws)[k]), "per_yaw": np.array(per)}


def fold_intervals(plan: dict) -> list[tuple[int, float, float]]:
    """``(rotor, x_start, x_end)`` (m) of each stretch of a ``window_passage`` plan over which a
    rotor must be folded, in order along the path."""
    x, f = np.asarray(plan["x"]), np.asarray(plan["folded"])
    out, k = [], 0
    while k < f.size:
        j = k
        while j + 1 < f.size and f[j + 1] == f[k]:
            j += 1
        if f[k] >= 0:
            out.append((int(f[k]), float(x[k]), float(x[j])))
        k = j + 1
    return out


class FoldController:
    """The built-in controller's NumPy twin (``control.Controller``, exact allocation) for one
    vehicle, with rotors switched off and on during the flight through the allocator's rotor
    subsets: in ``[t_off, t_on)`` rotor ``i`` is out of the allocation and commanded to speed 0,
    its joints to ``fold`` angles from ``t_fold`` and back to rest from ``t_unfold``; over the
    ``ramp`` s before ``t_off`` and after ``t_on`` its weight in the allocation moves between 1
    and 1e4, handing its share to the others gradually.

    ``events``: ``(rotor, t_off, t_fold, t_unfold, t_on, (alpha, beta))`` per switch; ``ref`` the
    sampled ``scenario.Reference`` at ``dt``.  For ``simulate(controller=...)`` at the config's
    rate (Python path: the compiled loop has no rotor schedule yet)."""

    def __init__(self, vehicle, ref, dt: float, events, config=None, ramp: float = 1.0):
        from .control.config import AllocationConfig, AllocationMethod, ControllerConfig, FaultConfig
        from .control.controller import Controller

        # a rotor switched off here is braked to rest on purpose, its share handed over beforehand:
        # the healthy gains and the exact allocation, not the failed-rotor handling
        self.config = config if config is not None else ControllerConfig.for_vehicle(
            vehicle, allocation=AllocationConfig(method=AllocationMethod.EXACT),
            faults=FaultConfig(present_state=False, attitude_slowdown=1.0))
        self.ctl = Controller(vehicle, self.config)
        self.v, self.ref, self.dt, self.events, self.ramp = vehicle, ref, dt, list(events), ramp
        hover = np.sqrt(vehicle.weight / vehicle.n_arms / vehicle.arrays.k)
        self.state = self.ctl.initial_state(np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)], self._ref(0), omega=hover)

    def _ref(self, j):
        from .control.controller import Reference

        r = self.ref
        return Reference(r.p_W[j], r.q_WB[j], r.v_W[j], r.a_W[j], r.omega_B[j], r.domega_B[j])

    def __call__(self, t, y):
        from dataclasses import replace

        A = self.v.arrays
        j = min(int(round(t / self.dt)), len(self.ref.t) - 1)
        active = np.ones(self.v.n_arms, dtype=bool)
        angles = {}
        weights = np.ones(self.v.n_arms)
        for i, t_off, t_fold, t_unfold, t_on, fold in self.events:
            # the rotor's share handed to the others (and back) over ``ramp`` s through its weight in
            # the minimum-norm allocation, so the servos can follow the new directions
            if t_off - self.ramp <= t < t_off:
                weights[i] = 10.0 ** (4.0 * (t - t_off + self.ramp) / self.ramp)
            elif t_on <= t < t_on + self.ramp:
                weights[i] = 10.0 ** (4.0 * (1.0 - (t - t_on) / self.ramp))
            if t_off <= t < t_on:
                active[i] = False
                angles[i] = fold if t_fold <= t < t_unfold else (A.alpha_fixed[i], A.beta_fixed[i])
        self.ctl.active = active
        if np.any(weights != self.ctl.allocator.rotor_weights):
            self.ctl.allocator.set_rotor_weights(weights)
        st = self.state
        if np.all(np.isfinite(y[0])):
            _, st = self.ctl.step(st, y[0], self._ref(j))
        a, b, w = st.alpha.copy(), st.beta.copy(), st.omega.copy()
        for i, (ai, bi) in angles.items():
            a[i], b[i], w[i] = ai, bi, 0.0
        # an inactive rotor's allocator start is its commanded pose, so it re-enters from rest
        self.state = replace(st, alpha=a, beta=b, omega=w)
        return np.concatenate([a, b, w])[None]


def window_flight(vehicle, width: float, yaw: float, *, height: float = 0.5, z: float = 1.0, margin: float = 0.03,
                  move_time: float = 4.0, ramp: float = 1.0, servo_time: float = 0.8, **simulate_kwargs) -> dict:
    """Sec. 3.2 flown: the level vehicle at ``yaw`` (rad) through a window ``width`` x ``height``
    m (wall at x = 0, centre at height ``z``), rotor by rotor as ``window_passage`` plans it.

    It stops ``margin`` m before each stretch that needs a rotor folded; hands that rotor's share
    to the other three over ``ramp`` s (``FoldController``), switches it off (speed 0) and turns
    its joints to ``folded_angles`` (``servo_time`` s); moves through at minimum jerk in
    ``move_time`` s; stops where the plan needs no fold, turns the joints back, switches the
    rotor on and hands its share back (``servo_time + ramp`` s); and so on; then leaves to
    ``x = 0.5`` m.  Returns the ``plan``, the ``events``, the ``outcome`` (``FlightOutcome``:
    status, contact, least clearance) and the ``reference``."""
    from .engine.simulate import ExitStatus, simulate
    from .model.rotations import euler_to_quat
    from .obstacles import Scene, Window, check_flight
    from .scenario import Waypoint, WaypointScenario

    plan = window_passage(vehicle, width, height, yaw, step=0.005)
    if not plan["passes"]:
        raise InputError(f"no rotor-by-rotor passage through a {width} m window at yaw {np.degrees(yaw):g} deg "
                         "in exact geometry; widen it or change the yaw")
    stretches = fold_intervals(plan)
    win = Window((0.0, 0.0, z), width, height, thickness=0.02, frame=max(2.0, 2 * max(width, height) + 0.1))
    q = tuple(euler_to_quat(0.0, 0.0, yaw))
    stops = [stretches[0][1] - margin] if stretches else [-0.5]
    for (_, _, e), nxt in zip(stretches, stretches[1:] + [None]):
        stops.append(0.5 * (e + nxt[1]) if nxt is not None else e + margin)
    wps = [Waypoint((stops[0], 0.0, z), q_WB=q), Waypoint((stops[0], 0.0, z), q_WB=q, duration=0.5, phase="hold")]
    events, t = [], 0.5
    for k, (i, _, _) in enumerate(stretches):
        fold = folded_angles(vehicle, i, yaw)
        wps.append(Waypoint((stops[k], 0.0, z), q_WB=q, duration=ramp + servo_time, phase=f"fold {i}"))
        wps.append(Waypoint((stops[k + 1], 0.0, z), q_WB=q, duration=move_time, phase=f"cross {i}"))
        wps.append(Waypoint((stops[k + 1], 0.0, z), q_WB=q, duration=servo_time + ramp, phase=f"unfold {i}"))
        t_off = t + ramp
        t_unfold = t_off + servo_time + move_time
        # off, then the joints turn once the rotor has slowed (0.1 s); on once they are back
        events.append((i, t_off, t_off + 0.1, t_unfold, t_unfold + servo_time, fold))
        t = t_unfold + servo_time + ramp
    wps.append(Waypoint((0.5, 0.0, z), q_WB=q, duration=3.0, phase="leave"))
    wps.append(Waypoint((0.5, 0.0, z), q_WB=q, duration=1.0, phase="settle"))
    sc = WaypointScenario(tuple(wps), obstacles=(win,))
    dt = simulate_kwargs.pop("dt", 1e-3)
    ref = sc.sample(dt)
    ctl = FoldController(vehicle, ref, dt, events, ramp=ramp)
    res = simulate(vehicle, float(ref.t[-1]), dt=dt, x0=sc.initial_state, reference=ref, controller=ctl,
                   control_rate=ctl.config.rate, bound=10.0, **simulate_kwargs)
    res, contacts, least = check_flight(res, vehicle, Scene((win,)))
    last = res.state[0, -1, 0:3]
    err = np.array([np.linalg.norm(last - [0.5, 0.0, z]) if np.all(np.isfinite(last)) else np.inf])
    passed = np.array([res.status[0] == int(ExitStatus.FINISHED) and err[0] <= 0.05])
    return {"plan": plan, "events": events, "reference": ref,
            "outcome": FlightOutcome(res, [ref], contacts, least, err, passed)}
