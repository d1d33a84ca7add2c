"""The paper's control scheme (Fig. 12): six PIDs, then wrench allocation.

One control step at period ``dt = 1 / config.rate`` (s), from the state ``x`` (13,)::

    e_pos_W = p_ref_W - p_W                         (m)
    e_att_B = attitude_error(q_WB, q_ref_WB)         (rad, pid module)
    u, s    = pid_step(s, (e_pos_W, e_att_B), dt, ...)
    F_W     = u[0:3] + m g e_z                       (gravity feed-forward, N)
    F_B     = E^T R_WB^T F_W + d,   M_B = u[3:6]     (N, N m)
    inputs  = allocator.allocate(F_B, M_B, alpha_prev, beta_prev, omega_prev, up_B = R_WB^T e_z)

``E = expm([omega_B tau]x)`` with ``tau = config.lead_time`` (the servo-lag lead): the force is
expressed in the body axes predicted ``tau`` ahead, ``R_pred = R_WB E``, where lagging servos
will have turned the rotors (``E = I`` for ``tau = 0``).  ``d = D (R_pred^T v_ref_W)``, the
vehicle's drag at the reference velocity (``aero.linear_drag``, body axes, and every rotor's drag
in its plane at the actuators the allocator starts from, ``plant.aero``), when
``config.drag_feedforward`` and the reference carries ``v_W`` (else 0).  ``E`` by Rodrigues:
``E^T f = f - s (u x f) + c (u x (u x f))``, ``u = tau omega_B``, ``th = |u|``,
``s = sin(th)/th``, ``c = 2 sin^2(th/2)/th^2`` (``s = 1``, ``c = 1/2`` at ``th = 0``).

Moving parts (``config.parts_feedforward``, for a plant with the moving mass distribution,
``Controller(..., moving_mass=True)``): the wrench above, the rigid body's, is replaced by the one
that gives the body with its moving parts the same accelerations of O and of the body
(``model.mass.moving_wrench``), at the measured joints with the servo model's rates and
accelerations under the held (previous) commands: ``F_B += Q_F + domega x S`` and ``M_B`` the
moment about O of the moving body (``moving_parts_wrench``).  The disturbance observer keeps the
rigid wrench as the last step's torque.

The allocator sees the previous command as the current actuator state (ideal actuators),
unless ``step`` is given the measured actuator state (``actuators=(alpha, beta, omega)``).

Trajectory feed-forward, each term only where the reference carries it:

* ``v_W`` (m/s): the position PIDs' derivative input is the velocity error
  ``v_ref_W - R_WB v_B`` instead of the error difference ``(e - e_prev) / dt``
  (``D' = a D + (1 - a) (v_ref_W - v_W)``);
* ``omega_B`` (rad/s): likewise the attitude PIDs' derivative input is the rate error
  ``omega_ref_B - omega_B`` (the measured body rate, e.g. the gyroscope, instead of the
  difference of attitude errors, which a noisy pose sensor makes useless);
* ``a_W`` (m/s^2): ``F_W += m a_ref_W``;
* ``domega_B`` (rad/s^2): ``M_B += J domega_ref_B + omega_B x J omega_B`` (``omega_B`` of ``x``).

Disturbance observer (``config.disturbance``, ``DisturbanceConfig``): with the accelerometer's
specific force ``f_B`` (m/s^2, less its bias estimate) passed to ``step``, every step after the
first updates the estimates of the external force ``d_W`` (world, N) and torque ``d_M`` (body,
N m) from the rotors' force ``F_rot_B`` at the actuator state the allocator starts from
(``model.kinematics.rotor_forces``, summed), the torque ``M_B`` of the step before and the
body rate ``w`` of ``x``::

    d_W = a_F d_W + (1 - a_F) R_WB (m f_B - F_rot_B + d)
    u   = J (w - w_prev) / dt + w x J w - (M_rot_B + M_rot_B_prev) / 2
    m_1 = a_M m_1 + (1 - a_M) u,   d_M = a_M d_M + (1 - a_M) m_1
    e_A = a_A e_A + (1 - a_A) (M_rot_B - M_alloc_B)

(``d`` the drag feed-forward of this step, 0 without it: the observer estimates what the
feed-forward does not already cancel), and they are subtracted from the wrench: ``F_W -= d_W`` (before the lead rotation),
``M_B -= d_M + e_A``; the allocator so makes the rotors cancel the disturbance.  The estimates stay
where they are at a step without ``f_B``.  The torque estimate is incremental nonlinear dynamic
inversion's: the gyro's difference over the step against the rotors' torque ``M_rot_B``
(``model.kinematics.rotor_moments``, summed: thrust and drag torque, without the gyroscopic
and reaction terms, which it estimates) at the actuators the allocator starts from, averaged
over the step the difference spans, through one second-order filter (two equal first-order
stages), so that the differentiated gyro noise is filtered and both sides are equally delayed.
Against the commanded torque instead, lagging actuators close a loop with a pole at 1 at high
frequency, which integrates the gyro's noise into the command.  That comparison is kept, slow,
as its own part ``e_A`` (``DisturbanceConfig.actuator_time_constant``): the rotors' torque at the
actuators against ``M_alloc_B``, the rotors' torque at the last allocation's commands, which
makes up a rotor that fails without the allocator being told.

A failed rotor (``config.faults``, ``FaultConfig``): a rotor is out once the controller is told
(``active``) or its detector takes it out (``ControllerState.out``: at the start of a step, while
no rotor is out, the rotor whose measured speed is farthest below the previous step's command,
by more than ``speed_deficit``, or else, with ``angle_deficit``, the rotor one of whose tilting
joints is farthest from the previous step's command, by more than that: its speed command then
spun down at ``spin_down_rate``).  From then on the PIDs use ``out_gains`` (the attitude slowed),
the exact allocator allocates from the present state (``ExactAllocator.allocate_present``, the
joints overdriven: ``FaultConfig.joint_overdrive``), and
the actuators' shortfall ``e_A`` filters at ``FaultConfig.shortfall_time_constant`` (where set) with
``M_alloc_B`` the torque the present-state allocation was last asked for
(``ControllerState.demand``; its commands would count the coasting rotor's share twice).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..integrate import RotorInputs
from ..plant.servo import servo_acceleration, servo_derivative, servo_params
from ..model.kinematics import rotor_forces, rotor_moments, thrust_direction
from ..model.mass import moving_wrench
from ..model.rotations import euler_to_quat, quat_to_euler, quat_to_rot
from ..validation import QUAT, ROTORS, VEC3, Arg, checked
from .allocation import Allocation, ExactAllocator, make_allocator
from .config import ControllerConfig
from .pid import attitude_error, gain_arrays, initial_state, out_gain_arrays, pid_step

__all__ = ["Reference", "ControllerState", "Controller", "lead_rotate"]


def lead_rotate(f_B, u) -> np.ndarray:
    """``expm([u]x)^T f_B`` (3,) by Rodrigues (module docstring); ``u`` rotation vector (rad)."""
    f_B, u = np.asarray(f_B, dtype=float), np.asarray(u, dtype=float)
    th = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if th == 0.0:
        return f_B.copy()
    sh = math.sin(0.5 * th)
    s, c = math.sin(th) / th, 2.0 * sh * sh / (th * th)
    uf = np.cross(u, f_B)
    return f_B - s * uf + c * np.cross(u, uf)


@dataclass(frozen=True)
class Reference:
    """Set-point: position ``p_W`` (m) and attitude ``q_WB`` (scalar-last quaternion), and
    optionally the trajectory's derivatives for the feed-forward (module docstring): ``v_W``
    (m/s), ``a_W`` (m/s^2), ``omega_B`` (rad/s) and ``domega_B`` (rad/s^2), each (3,) or None."""

    p_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_WB: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    v_W: np.ndarray | None = None
    a_W: np.ndarray | None = None
    omega_B: np.ndarray | None = None
    domega_B: np.ndarray | None = None

    @classmethod
    def from_euler(cls, p_W=(0.0, 0.0, 0.0), roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> Reference:
        """From roll, pitch, yaw in rad (``R_WB = R_Z(yaw) R_Y(pitch) R_X(roll)``)."""
        return cls(np.asarray(p_W, dtype=float), euler_to_quat(roll, pitch, yaw))


@dataclass(frozen=True)
class ControllerState:
    """PID state (18,) (pid module layout) and the last command, per rotor (N,); ``dob`` the
    disturbance observer's ``d_W``, ``d_M``, body rate and rotors' torque of the last step, the
    torque filter's first stage ``m_1`` and the actuators' shortfall ``e_A`` (18,), ``None``
    before the first step."""

    pid: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    omega: np.ndarray
    dob: np.ndarray | None = None
    out: np.ndarray | None = None
    """Rotors the failed-rotor detector took out (N,) booleans (``config.faults``), ``None``: none yet."""
    demand: np.ndarray | None = None
    """The torque (3,) N m the last present-state allocation was asked for (a rotor out), which the
    actuators' shortfall compares against; ``None`` before one."""
    stuck: int | None = None
    """The rotor the detector took out for a joint's angle deficit (``FaultConfig.angle_deficit``;
    its speed command spun down), ``None``: none."""
    joints: tuple | None = None
    """The measured joint angles ``(alpha, beta)`` (N,) of the step before, for the angle deficit
    (``None`` before one, or without it)."""
    spin: np.ndarray | None = None
    """The rotors' spin momentum ``s I_s w d`` (N, 3) N m s in body axes at the step before, for
    the reaction feed-forward (``FaultConfig.reaction_feedforward``; ``None`` before one, or without it)."""


_X = Arg(last=13, ndim=1, what="one rigid-body state")
_V = VEC3(ndim=1, optional=True)
_REF = Arg("type", types=(Reference,), fields=(("p_W", VEC3(ndim=1)), ("q_WB", QUAT(ndim=1)), ("v_W", _V),
                                               ("a_W", _V), ("omega_B", _V), ("domega_B", _V)))
_ONE = ROTORS(ndim=1, scalar=True)
_CS = Arg("type", types=(ControllerState,), fields=(("pid", Arg(last=18, ndim=1)), ("alpha", _ONE), ("beta", _ONE),
                                                     ("omega", _ONE), ("dob", Arg(last=18, ndim=1, optional=True))))


class Controller:
    """Six PIDs and an allocator for one vehicle, built once; ``step`` is pure."""

    def __init__(self, vehicle, config: ControllerConfig | None = None, *, active=None, moving_mass: bool = False):
        self.vehicle = vehicle
        # the plant's moving mass distribution, which config.parts_feedforward feeds forward
        self.moving_mass = bool(moving_mass)
        self.config = config if config is not None else ControllerConfig.for_vehicle(vehicle)
        self.allocator = make_allocator(vehicle, self.config.allocation, period=self.config.period)
        self.gains = gain_arrays(self.config)
        self.out_gains = out_gain_arrays(self.config)
        """The PID gains once a rotor is out (``config.faults.attitude_slowdown``)."""
        self.active = None if active is None else np.asarray(active, dtype=bool)
        a = vehicle.aero
        self.drag = np.asarray(a.linear_drag, dtype=float) if a is not None else np.zeros(3)
        self.rotor_drag = float(a.rotor_drag) if a is not None else 0.0

    @checked(x=_X, reference=_REF)
    def errors(self, x, reference: Reference) -> np.ndarray:
        """Position error (world, m) and attitude error (body, rad), stacked (6,)."""
        x = np.asarray(x, dtype=float)
        return np.concatenate([np.asarray(reference.p_W, dtype=float) - x[0:3],
                               attitude_error(x[3:7], reference.q_WB)])

    @checked("self.vehicle", x=_X, reference=_REF, alpha=_ONE(optional=True), beta=_ONE(optional=True),
             omega=_ONE(optional=True))
    def initial_state(self, x, reference: Reference, alpha=None, beta=None, omega=None) -> ControllerState:
        """Start from state ``x`` with the actuators at ``alpha``, ``beta``, ``omega`` (default: rest, stopped)."""
        A = self.vehicle.arrays
        n = self.vehicle.n_arms
        return ControllerState(initial_state(self.errors(x, reference)),
                               np.array(A.alpha_fixed if alpha is None else alpha, dtype=float),
                               np.array(A.beta_fixed if beta is None else beta, dtype=float),
                               np.zeros(n) if omega is None else np.array(omega, dtype=float))

    @checked("self.vehicle", state=_CS, x=_X, reference=_REF)
    def wrench(self, state: ControllerState, x, reference: Reference, disturbance=None, actuators=None, gains=None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The PIDs and feed-forward only: ``(F_B (3,) N, M_B (3,) N m, new PID state (18,))``;
        ``disturbance``: the estimates ``(d_W, d_M)`` to subtract (module docstring); ``gains``
        ``(kp, ki, kd, tau, i_max)`` (default ``self.gains``)."""
        x = np.asarray(x, dtype=float)
        kp, ki, kd, tau, i_max = self.gains if gains is None else gains
        dt = self.config.period
        e = self.errors(x, reference)
        R_WB = quat_to_rot(x[3:7])
        if reference.v_W is None and reference.omega_B is None:
            u, pid = pid_step(state.pid, e, dt, kp, ki, kd, tau, i_max)
        else:
            s = np.asarray(state.pid, dtype=float)
            rate = (e - s[6:12]) / dt
            if reference.v_W is not None:
                rate[0:3] = np.asarray(reference.v_W, dtype=float) - R_WB @ x[7:10]
            if reference.omega_B is not None:
                rate[3:6] = np.asarray(reference.omega_B, dtype=float) - x[10:13]
            integral = np.clip(s[0:6] + e * dt, -i_max, i_max)
            a = tau / (tau + dt)
            deriv = a * s[12:18] + (1.0 - a) * rate
            u = kp * e + ki * integral + kd * deriv
            pid = np.concatenate([integral, e, deriv])
        F_W = u[0:3] + np.array([0.0, 0.0, self.vehicle.weight])
        M_B = u[3:6]
        if reference.a_W is not None:
            F_W = F_W + self.vehicle.mass * np.asarray(reference.a_W, dtype=float)
        if reference.domega_B is not None:
            J = self.vehicle.arrays.J
            w = x[10:13]
            M_B = M_B + J @ np.asarray(reference.domega_B, dtype=float) + np.cross(w, J @ w)
        if disturbance is not None:
            F_W = F_W - disturbance[0]
            M_B = M_B - disturbance[1]
        F_B = lead_rotate(R_WB.T @ F_W, self.config.lead_time * x[10:13])
        drag = self.drag_feedforward(x, reference, (state.alpha, state.beta, state.omega) if actuators is None
                                     else actuators)
        if drag is not None:
            F_B = F_B + drag
        return F_B, M_B, pid

    def drag_feedforward(self, x, reference: Reference, actuators=None) -> np.ndarray | None:
        """The drag feed-forward (3,) N (module docstring), or None without it: ``D g`` of
        ``g = R_pred^T v_ref_W`` and, with rotor drag and the actuators ``(alpha, beta, omega)``,
        every rotor's in-plane drag ``lambda_1 |w_i| (g - (g . n_i) n_i)`` (``plant.aero``)."""
        if not (self.config.drag_feedforward and reference.v_W is not None):
            return None
        x = np.asarray(x, dtype=float)
        R_WB = quat_to_rot(x[3:7])
        g = lead_rotate(R_WB.T @ np.asarray(reference.v_W, dtype=float), self.config.lead_time * x[10:13])
        d = self.drag * g
        if self.rotor_drag and actuators is not None:
            a, b, w = actuators
            n = thrust_direction(self.vehicle, a, b)
            d = d + ((self.rotor_drag * np.abs(np.asarray(w, dtype=float)))[:, None] * (g - (n @ g)[:, None] * n)).sum(axis=0)
        return d

    def disturbance(self, state: ControllerState, x, reference: Reference, specific_force, actuators
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The disturbance observer's update (module docstring): ``(d_W (3,) N, d_M (3,) N m)``
        from the state ``x``, the specific force (m/s^2) and the actuators ``(alpha, beta, omega)``."""
        d_W, d_M, _, e_A = self._disturbance(state, x, reference, specific_force, actuators,
                                             self._rotor_torque(actuators))
        return d_W, d_M + e_A

    def _rotor_torque(self, actuators) -> np.ndarray:
        """The rotors' torque (3,) N m at ``actuators`` for the torque estimate or the actuators'
        shortfall, 0 without either."""
        d = self.config.disturbance
        if (d.torque_time_constant is None and d.actuator_time_constant is None
                and self.config.faults.shortfall_time_constant is None):
            return np.zeros(3)
        return rotor_moments(self.vehicle, *actuators).sum(axis=0)

    def _disturbance(self, state, x, reference, specific_force, actuators, M_rot, lost=False):
        """``(d_W, d_M, m_1, e_A)`` of ``disturbance``, ``m_1`` the torque filter's first stage and
        ``e_A`` the actuators' shortfall; ``M_rot`` the rotors' torque at ``actuators`` (``_rotor_torque``);
        ``lost``: a rotor is out (the shortfall at ``FaultConfig.shortfall_time_constant``, against
        ``state.demand`` once there is one)."""
        if state.dob is None:
            return np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
        s = state.dob
        if specific_force is None:
            return s[0:3].copy(), s[3:6].copy(), s[12:15].copy(), s[15:18].copy()
        x = np.asarray(x, dtype=float)
        a_F, a_M = self.config.disturbance.coefficients(self.config.period)
        m, J = self.vehicle.mass, self.vehicle.arrays.J
        w = x[10:13]
        f = m * np.asarray(specific_force, dtype=float) - rotor_forces(self.vehicle, *actuators).sum(axis=0)
        drag = self.drag_feedforward(x, reference, actuators)
        if drag is not None:
            f = f + drag
        d_W = a_F * s[0:3] + (1.0 - a_F) * (quat_to_rot(x[3:7]) @ f)
        u = (J @ ((w - s[6:9]) / self.config.period) + np.cross(w, J @ w)) - 0.5 * (M_rot + s[9:12])
        m1 = a_M * s[12:15] + (1.0 - a_M) * u
        fc = self.config.faults
        a_A = (fc.shortfall_coefficient(self.config.period) if lost and fc.shortfall_time_constant is not None
               else self.config.disturbance.actuator_coefficient(self.config.period))
        M_alloc = (self._rotor_torque((state.alpha, state.beta, state.omega)) if state.demand is None
                   else state.demand)
        e_A = a_A * s[15:18] + (1.0 - a_A) * (M_rot - M_alloc)
        return d_W, a_M * s[3:6] + (1.0 - a_M) * m1, m1, e_A

    def moving_parts_wrench(self, F_B, M_B, omega_B, alpha, beta, alpha_dot, beta_dot, alpha_cmd, beta_cmd
                            ) -> tuple[np.ndarray, np.ndarray]:
        """The moving parts' feed-forward (``config.parts_feedforward`` with ``moving_mass``): the
        wrench ``(F_B, M_B)`` of the rigid body made the one that gives the body with its moving
        parts the same accelerations (``model.mass.moving_wrench``), at the body rate
        ``omega_B`` (rad/s), the joints' angles and rate states (rad, rad/s) and the servo model's
        rates and accelerations under the held commands ``alpha_cmd``, ``beta_cmd`` (rad)."""
        if not hasattr(self, "_servos"):
            self._servos = servo_params(self.vehicle, "alpha"), servo_params(self.vehicle, "beta")
        sa, sb = self._servos
        ra, _ = servo_derivative(alpha, alpha_dot, alpha_cmd, sa)
        rb, _ = servo_derivative(beta, beta_dot, beta_cmd, sb)
        return moving_wrench(self.vehicle, omega_B, F_B, M_B, alpha, beta, ra, rb,
                             servo_acceleration(alpha, alpha_dot, alpha_cmd, sa),
                             servo_acceleration(beta, beta_dot, beta_cmd, sb))

    @checked("self.vehicle", state=_CS, x=_X, reference=_REF, specific_force=VEC3(ndim=1, optional=True))
    def step(self, state: ControllerState, x, reference: Reference, *, actuators=None, specific_force=None,
             joint_rates=None) -> tuple[Allocation, ControllerState]:
        """One control step (module docstring); returns the allocation and the new state.

        ``actuators``: the measured ``(alpha, beta, omega)`` (rad, rad, rad/s; (N,) each) the
        allocator starts from; default the previous command.  ``specific_force``: the
        accelerometer (m/s^2, body axes, bias removed) for the disturbance observer.
        ``joint_rates``: the joints' rate states ``(alpha_dot, beta_dot)`` (rad/s; a second-order
        servo's, for the moving parts' feed-forward; default 0).
        """
        x = np.asarray(x, dtype=float)
        a0, b0, w0 = (state.alpha, state.beta, state.omega) if actuators is None else actuators
        fc = self.config.faults
        out = state.out
        stuck = state.stuck
        lost = (self.active is not None and not np.all(self.active)) or (out is not None and bool(np.any(out)))
        if fc.speed_deficit is not None and not lost:
            # while no rotor is out: the one whose measured speed is farthest below the one held since
            # the last step, by more than the threshold, is out from here on
            d = np.asarray(state.omega, dtype=float) - np.asarray(w0, dtype=float)
            i = int(np.argmax(d))
            if d[i] > fc.speed_deficit:
                out = np.zeros(d.shape, dtype=bool)
                out[i] = True
                lost = True
            elif fc.angle_deficit is not None and state.joints is not None:
                # else the rotor one of whose tilting joints, at rest, is farthest from its last command (stuck)
                g = self.allocator.geo
                a, b = np.asarray(a0, dtype=float), np.asarray(b0, dtype=float)
                tol = fc.stuck_rate * self.config.period
                rest_a = g.alpha_tilt & (np.abs(a - state.joints[0]) < tol)
                rest_b = g.beta_tilt & (np.abs(b - state.joints[1]) < tol)
                da = np.where(rest_a, np.abs(np.asarray(state.alpha, dtype=float) - a), 0.0)
                db = np.where(rest_b, np.abs(np.asarray(state.beta, dtype=float) - b), 0.0)
                d = np.maximum(da, db)
                i = int(np.argmax(d))
                if d[i] > fc.angle_deficit:
                    out = np.zeros(d.shape, dtype=bool)
                    out[i] = True
                    lost = True
                    stuck = i
        on = self.config.disturbance.enabled
        M_rot = self._rotor_torque((a0, b0, w0)) if on else None
        dist = self._disturbance(state, x, reference, specific_force, (a0, b0, w0), M_rot, lost) if on else None
        F_B, M_B, pid = self.wrench(state, x, reference, None if dist is None else (dist[0], dist[1] + dist[3]),
                                    (a0, b0, w0), self.out_gains if lost else None)
        F_a, M_a = F_B, M_B
        if self.moving_mass and self.config.parts_feedforward:
            rates = (np.zeros(len(a0)), np.zeros(len(b0))) if joint_rates is None else joint_rates
            F_a, M_a = self.moving_parts_wrench(F_B, M_B, x[10:13], a0, b0, rates[0], rates[1], state.alpha, state.beta)
        active = self.active
        if out is not None and np.any(out):
            active = ~out if active is None else (active & ~out)
        up_B = quat_to_rot(x[3:7])[2, :]
        demand = state.demand
        present = fc.present_state and isinstance(self.allocator, ExactAllocator) and self.allocator.geo.lever_constant
        momenta = None
        if present and fc.reaction_feedforward:
            momenta, M_a = self._reaction(state.spin, a0, b0, w0, active, M_a)
        if active is not None and not np.all(active) and present:
            spin = None if stuck is None else (stuck, state.omega[stuck], fc.spin_down_rate * self.config.period)
            alloc = self.allocator.allocate_present(F_a, M_a, a0, b0, w0, active, up_B, fc.priority_weight,
                                                    fc.turn_weight, fc.joint_overdrive, spin)
            demand = np.array(M_a, dtype=float)
        else:
            alloc = self.allocator.allocate(F_a, M_a, a0, b0, w0, active=active, up_B=up_B)
        dob = None if dist is None else np.concatenate([dist[0], dist[1], x[10:13], M_rot, dist[2], dist[3]])
        joints = (None if fc.angle_deficit is None or fc.speed_deficit is None
                  else (np.array(a0, dtype=float), np.array(b0, dtype=float)))
        return alloc, ControllerState(pid, alloc.alpha, alloc.beta, alloc.omega, dob, out, demand, stuck, joints, momenta)

    def _reaction(self, spin, alpha, beta, omega, active, M_B) -> tuple[np.ndarray, np.ndarray]:
        """The reaction feed-forward (``FaultConfig.reaction_feedforward``): ``(h, M)``, the rotors'
        spin momentum ``h = s I_s w R_BA d(alpha, beta)`` (N, 3) at the measured actuators, and the
        torque ``M_B`` less, with rotors out (``active`` False) and ``spin`` of the step before, each out
        rotor's motor torque on the body (its momentum's rate of change and its drag torque
        ``s b w|w| d``), which the allocation leaves out."""
        A = self.vehicle.arrays
        w = np.asarray(omega, dtype=float)
        D = thrust_direction(self.vehicle, alpha, beta)
        h = (A.spin * A.spin_inertia * w)[:, None] * D
        M = np.array(M_B, dtype=float)
        if spin is not None and active is not None:
            off = ~np.asarray(active, dtype=bool)
            rate = (h - spin) / self.config.period + (A.spin * A.b * w * np.abs(w))[:, None] * D
            M = M - rate[off].sum(axis=0)
        return h, M

    def closed_loop(self, reference: Reference | Callable[[float], Reference], state: ControllerState
                    ) -> Callable[[float, np.ndarray], RotorInputs]:
        """A callable ``(t, x) -> RotorInputs`` for ``tiltcopter.integrate`` (one step per call).

        Integrate with ``dt = config.period``; ``reference`` may be a function of time (s).
        """
        holder = [state]

        def inputs(t, x):
            ref = reference(t) if callable(reference) else reference
            alloc, holder[0] = self.step(holder[0], x, ref)
            return RotorInputs(alloc.alpha, alloc.beta, alloc.omega)

        return inputs

    @staticmethod
    def euler(x) -> np.ndarray:
        """Roll, pitch, yaw (rad) of states ``x`` (..., 13), as reported."""
        return quat_to_euler(np.asarray(x)[..., 3:7])
