"""Trim: the hover inputs at a given attitude that use the least power, or why there are none.

Hover at attitude ``R_WB = R_Z(yaw) R_Y(pitch) R_X(roll)`` needs the rotors' body wrench
``F_B = m g R_WB^T e_z``, ``M_B = 0``.  Power by momentum theory: rotor i of disk area
``A_i = pi d_i^2 / 4`` in air of density ``rho`` takes ``P_i = |T_i|^1.5 / sqrt(2 rho A_i)``.

1. Convex stage, in the force-vector form (``allocation`` module docstring): minimise
   ``sum kp_i |z_i|^1.5`` subject to ``A z = w``, ``|z_i| <= T_max,i`` (and ``z_i >= 0`` for a
   fixed unidirectional rotor) with SLSQP from the minimum-norm solution.  The objective is
   strictly convex and the constraints convex, so this is the global optimum without the
   angle limits; if the angles recovered from it respect the limits, it is the answer.
2. Otherwise the limits bind: the constrained allocator (no rate limit) finds inputs within
   the limits with the least wrench residual, and SLSQP over (angles, thrusts) with the
   limits as bounds lowers the power from there (a local optimum).
3. If no inputs within the limits meet the wrench, the result is infeasible and carries
   the least residual the limits allow, with the torque and vertical force served first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.rotations import euler_to_quat, quat_to_rot
from .allocation import ConstrainedAllocator, ExactAllocator, RotorGeometry, recover_rotor
from .config import AllocationConfig, TrimConfig

__all__ = ["TrimResult", "trim", "SERVO_MARGIN_MIN", "THRUST_MARGIN_MIN"]

SERVO_MARGIN_MIN = math.radians(5.0)
"""rad: the least servo travel margin of "feasible with margin" (``TrimResult.has_margin``).
The attitude loop corrects by moving the joints about trim: a joint on its stop can move one
way only, and 5 deg is about 20 ms of travel at the presets' HS-311 rate (5.5 rad/s)."""
THRUST_MARGIN_MIN = 0.1
"""Fraction of the weight per rotor in use, ``0.1 m g / N``: the least thrust margin of
"feasible with margin", the head-room a rotor keeps to correct attitude and position."""


@dataclass(frozen=True)
class TrimResult:
    """Hover inputs at an attitude, per rotor ``(N,)``, and what they achieve."""

    feasible: bool
    """Whether the inputs hover the vehicle (residuals within tolerance) within its limits."""
    alpha: np.ndarray
    """rad."""
    beta: np.ndarray
    """rad."""
    omega: np.ndarray
    """rad/s, signed (positive: thrust along +x_P)."""
    thrust: np.ndarray
    """Signed thrust per rotor, N."""
    total_thrust: float
    """``sum |T_i|``, N."""
    power: float
    """Momentum-theory power ``sum |T_i|^1.5 / sqrt(2 rho A_i)``, W."""
    residual_force: np.ndarray
    """Net force on the vehicle (rotors plus gravity) in body axes, N, (3,)."""
    residual_torque: np.ndarray
    """Net torque in body axes, N m, (3,)."""
    message: str
    """How the result was reached, or why there is no hover."""
    servo_margin: float = math.inf
    """rad: the least distance of a tilting joint of a rotor in use from its stops (inf: no such joint)."""
    thrust_margin: float = math.inf
    """N: the least thrust a rotor in use has left, ``k w_max^2 - |T_i|`` (inf: no rotor in use)."""
    servo_margins: np.ndarray | None = None
    """rad, per rotor ``(N,)``: the least distance of its tilting joints from their stops (inf: a
    rotor without tilting joints, or not in use); ``servo_margin`` is their least."""
    thrust_margins: np.ndarray | None = None
    """N, per rotor ``(N,)``: ``k w_max^2 - |T_i|`` (inf: not in use); ``thrust_margin`` is their least."""
    total_thrust_margin: float = math.inf
    """N: ``sum (k w_max^2 - |T_i|)`` over the rotors in use; level hover: ``T_max - m g``."""
    servo_rate_margin: float = math.inf
    """rad/s: the least rate limit of a tilting joint in use (inf: none, or unlimited).  A steady
    hover needs no joint speed, so the whole rate limit is left to the loop."""
    weight_per_rotor: float = math.nan
    """N: ``m g`` over the rotors in use, the scale of ``THRUST_MARGIN_MIN``."""

    def has_margin(self, servo: float = SERVO_MARGIN_MIN, thrust: float = THRUST_MARGIN_MIN) -> bool:
        """Feasible with at least ``servo`` rad of travel on every tilting joint in use and
        ``thrust`` (a fraction of ``m g / N``) of thrust left on every rotor in use."""
        # 1e-9: a margin equal to the threshold (85 deg roll: 5 deg of travel) counts as met despite rounding
        return (self.feasible and self.servo_margin >= servo - 1e-9
                and self.thrust_margin >= thrust * self.weight_per_rotor - 1e-9)

    def margin_reason(self, servo: float = SERVO_MARGIN_MIN, thrust: float = THRUST_MARGIN_MIN) -> str:
        """Why ``has_margin`` is false (empty when it is true), one line."""
        if not self.feasible:
            return self.message
        why = []
        if self.servo_margin < servo - 1e-9:
            rotor = int(np.argmin(self.servo_margins)) if self.servo_margins is not None else -1
            why.append(f"servo travel margin {math.degrees(self.servo_margin):.2f} deg (rotor {rotor}) "
                       f"below {math.degrees(servo):g} deg")
        if self.thrust_margin < thrust * self.weight_per_rotor - 1e-9:
            rotor = int(np.argmin(self.thrust_margins)) if self.thrust_margins is not None else -1
            why.append(f"thrust margin {self.thrust_margin:.3f} N (rotor {rotor}) below "
                       f"{thrust * self.weight_per_rotor:.3f} N ({thrust:g} m g / N)")
        return "; ".join(why)


def trim(vehicle, roll: float, pitch: float, yaw: float = 0.0, *, config: TrimConfig | None = None) -> TrimResult:
    """Least-power hover inputs at ``(roll, pitch, yaw)`` (rad); module docstring for the method.

    Every rotor is within its angle and speed limits in the result, feasible or not.
    """
    config = config if config is not None else TrimConfig()
    for name, x in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
        try:
            finite = not isinstance(x, bool) and math.isfinite(x)
        except TypeError:
            finite = False
        if not finite:
            raise InputError(f"{name} must be a finite angle in rad, got {x!r}")
    g = RotorGeometry(vehicle)
    active = np.ones(g.n, dtype=bool) if config.active is None else np.asarray(config.active, dtype=bool)
    if active.shape != (g.n,):
        raise InputError(f"TrimConfig.active must list {g.n} booleans (one per rotor), got {len(config.active)}")
    R_WB = quat_to_rot(euler_to_quat(roll, pitch, yaw))
    w = np.concatenate([vehicle.weight * R_WB[2, :], np.zeros(3)])
    diam = np.array([a.rotor.diameter for a in vehicle.arms])
    kp = 1.0 / np.sqrt(2.0 * config.air_density * math.pi * diam**2 / 4.0)
    tol_F = config.tolerance * vehicle.weight
    tol_M = tol_F * g.l_ref
    rates = [j.servo.rate_limit for arm, on in zip(vehicle.arms, active) if on for j in (arm.alpha, arm.beta)
             if j.tilt and j.servo is not None and j.servo.rate_limit is not None]
    rate = float(min(rates)) if rates else math.inf

    def finish(a, b, T, message):
        F, M = g.wrench(a, b, T)
        rF, rM = F - w[:3], M
        omega = g.speed(T)
        ok = bool(np.all(np.abs(rF) <= tol_F) and np.all(np.abs(rM) <= tol_M)
                  and g.within_limits(a, b, omega, active))
        servo = np.full(g.n, math.inf)
        for x, lo, hi, tilt in ((a, g.alpha_min, g.alpha_max, g.alpha_tilt), (b, g.beta_min, g.beta_max, g.beta_tilt)):
            servo = np.where(tilt & active, np.minimum(servo, np.minimum(x - lo, hi - x)), servo)
        servo = np.where(np.abs(servo) < 1e-12, 0.0, servo)   # on a stop: 0, not a rounding's -0.0 or -1e-17
        left = np.where(active, g.thrust_max - np.abs(T), math.inf)
        return TrimResult(ok, a, b, omega, T, float(np.sum(np.abs(T))), float(np.sum(kp * np.abs(T) ** 1.5)),
                          rF, rM, message if ok else f"no hover within the limits: {message}",
                          float(np.min(servo)), float(np.min(left)), servo, left,
                          float(np.sum(left[active])) if active.any() else math.inf, rate,
                          vehicle.weight / max(int(active.sum()), 1))

    rest_a, rest_b = g.alpha_fixed.copy(), g.beta_fixed.copy()
    if bool(np.all(g.planar)):
        res = _convex_stage(g, w, active, kp, rest_a, rest_b)
        if res is not None:
            out = finish(*res, "convex optimum (force-vector form)")
            if out.feasible:
                return out
    cons = ConstrainedAllocator(vehicle, AllocationConfig(servo_rate=math.inf, max_iterations=100))
    start = cons.allocate(w[:3], w[3:], rest_a, rest_b, np.zeros(g.n), active=active, up_B=R_WB[2, :])
    a, b, T = start.alpha, start.beta, start.thrust
    base = finish(a, b, T, "least residual within the limits")
    if not base.feasible:
        return base
    polished = _angle_stage(g, cons, w, active, kp, a, b, T)
    if polished is not None:
        out = finish(*polished, "local optimum with the angle limits active")
        if out.feasible and out.power <= base.power:
            return out
    return base


def _convex_stage(g: RotorGeometry, w, active, kp, a_ref, b_ref):
    """Stage 1: global optimum without the angle limits, as ``(alpha, beta, thrust)``; None if unreachable."""
    from scipy.optimize import minimize  # here, not at import: scipy.optimize takes ~0.4 s to import
    exact = ExactAllocator(g.vehicle)
    idx = np.flatnonzero(active)
    sizes = [g.basis[i].shape[1] for i in idx]
    starts = np.cumsum([0] + sizes)
    a, b = g.angles(a_ref, b_ref)
    for _ in range(20):
        lever = exact._rest_lever if g.lever_constant else g.levers(a, b)
        X = exact._solver(lever, active, idx)
        # the wrench map itself, rebuilt from the solver's pseudo-inverse target: A z
        A = np.empty((6, starts[-1]))
        for i, s0, n in zip(idx, starts[:-1], sizes):
            cols = g.R_BA[i] @ g.basis[i]
            A[:3, s0:s0 + n] = cols
            A[3:, s0:s0 + n] = np.cross(lever[i], cols.T).T + g.c[i] * cols
        z0 = X @ w
        if np.max(np.abs(g.row_scale * (A @ z0 - w))) > 1e-9 * g.weight:
            return None
        S = g.row_scale[:, None] / g.weight
        blocks = [slice(s0, s0 + n) for s0, n in zip(starts[:-1], sizes)]
        tmax = g.thrust_max[idx]
        kpa = kp[idx]

        def obj(z):
            return sum(k * float(np.linalg.norm(z[s])) ** 1.5 for k, s in zip(kpa, blocks))

        def grad(z):
            gz = np.zeros_like(z)
            for k, s in zip(kpa, blocks):
                nz = float(np.linalg.norm(z[s]))
                if nz > 0:
                    gz[s] = 1.5 * k * z[s] / math.sqrt(nz)
            return gz

        bounds = []
        for i, n in zip(idx, sizes):
            one_sided = n == 1 and not g.bidirectional[i]
            bounds += [(0.0 if one_sided else None, None)] * n
        cons = [{"type": "eq", "fun": lambda z: (S * A) @ z - (S[:, 0] * w), "jac": lambda z: S * A},
                {"type": "ineq", "fun": lambda z: np.array([(t**2 - float(z[s] @ z[s])) / g.weight**2
                                                            for t, s in zip(tmax, blocks)])}]
        z_start = z0.copy()
        for s_, i, n in zip(blocks, idx, sizes):
            if n == 1 and not g.bidirectional[i]:
                z_start[s_] = np.maximum(z_start[s_], 0.0)
        sol = minimize(obj, z_start, jac=grad, bounds=bounds, constraints=cons, method="SLSQP",
                       options={"ftol": 1e-14, "maxiter": 500})
        z = sol.x + np.linalg.pinv(A, rcond=1e-10) @ (w - A @ sol.x)  # back onto A z = w
        a_new, b_new = np.array(a), np.array(b)
        T = np.zeros(g.n)
        for i, s_ in zip(idx, blocks):
            a_new[i], b_new[i], T[i] = recover_rotor(g, i, g.basis[i] @ z[s_], a_ref[i], b_ref[i])
        if g.lever_constant or np.max(np.abs(g.levers(a_new, b_new) - lever)) < 1e-15:
            return a_new, b_new, T
        a, b = a_new, b_new
    return a_new, b_new, T


def _angle_stage(g: RotorGeometry, cons: ConstrainedAllocator, w, active, kp, a, b, T):
    """Stage 2: SLSQP over (alpha, beta, T) within the bounds, from a point that meets the wrench."""
    from scipy.optimize import minimize  # here, not at import: scipy.optimize takes ~0.4 s to import
    n = g.n
    lo_a, hi_a, lo_b, hi_b, lo_t, hi_t = cons.bounds(a, b, active, servo_rate=math.inf)
    lo = np.concatenate([lo_a, lo_b, lo_t])
    hi = np.concatenate([hi_a, hi_b, hi_t])
    free = hi - lo > 1e-14
    x_full = np.concatenate([a, b, T])
    S = g.row_scale / g.weight
    t_ref = g.weight / max(int(active.sum()), 1)
    scale = np.where(np.arange(3 * n) >= 2 * n, t_ref, 1.0)[free]

    def full(y):
        x = x_full.copy()
        x[free] = y * scale
        return x

    def obj(y):
        return float(np.sum(kp * np.abs(full(y)[2 * n:]) ** 1.5))

    def grad(y):
        t = full(y)[2 * n:]
        gx = np.zeros(3 * n)
        gx[2 * n:] = 1.5 * kp * np.sign(t) * np.sqrt(np.abs(t))
        return gx[free] * scale

    def eq(y):
        x = full(y)
        F, M = g.wrench(x[:n], x[n:2 * n], x[2 * n:])
        return S * (np.concatenate([F, M]) - w)

    def eq_jac(y):
        return (S[:, None] * g.jacobian(full(y)))[:, free] * scale

    sol = minimize(obj, x_full[free] / scale, jac=grad, method="SLSQP",
                   bounds=list(zip(lo[free] / scale, hi[free] / scale)),
                   constraints=[{"type": "eq", "fun": eq, "jac": eq_jac}],
                   options={"ftol": 1e-14, "maxiter": 500})
    if not np.all(np.isfinite(sol.x)):
        return None
    x = np.clip(full(sol.x), lo, hi)
    # Newton polish onto the wrench, moving as little as possible
    r = cons.allocate(w[:3], w[3:], x[:n], x[n:2 * n], g.speed(x[2 * n:]), active=active)
    return r.alpha, r.beta, r.thrust
