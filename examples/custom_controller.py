"""A controller of your own in Python: hold a pose at 30 deg of roll with a PD law and the
exact allocator, flown by ``simulate(..., controller=...)`` and again by a stepped ``Flight``.

    python examples/custom_controller.py [--roll-deg 30] [--duration 3]

The controller is called at its control rate with the time ``t`` (s) and the measurement ``y``
(B, 13): position ``p_W`` (m), attitude ``q_WB`` (scalar last), velocity ``v_B`` (m/s, body
axes) and body rate (rad/s), as the sensors and the estimator give them.  It returns the
actuator commands (B, 3N): per rotor the servo angles alpha, beta (rad), then the speed
omega (rad/s), held until its next call; the plant runs compiled in between.  Prints the
final errors of both flights and checks that they flew the same, bit for bit.
"""

from __future__ import annotations

import argparse

import numpy as np

import tiltcopter as tc
from tiltcopter.control.allocation import ExactAllocator
from tiltcopter.control.pid import attitude_error
from tiltcopter.model.rotations import euler_to_quat, quat_to_rot


class PoseHold:
    """PD on position (world) and attitude (body), then the exact wrench allocation."""

    def __init__(self, vehicle, p_ref_W, q_ref_WB, position_bandwidth=2.0, attitude_bandwidth=8.0):
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.J = np.asarray(vehicle.body.inertia)
        self.p_ref, self.q_ref = np.asarray(p_ref_W, float), np.asarray(q_ref_WB, float)
        wp, wa = position_bandwidth, attitude_bandwidth
        self.kp, self.kd = wp**2, 2 * wp               # critically damped double integrators
        self.ka, self.kw = wa**2, 2 * wa
        self.allocator = ExactAllocator(vehicle)
        n = vehicle.n_arms
        hover = np.sqrt(vehicle.weight / n / vehicle.arrays.k)
        self.u = np.r_[np.full(n, np.pi / 2), np.full(n, np.pi / 2), np.full(n, hover)]  # last command

    def __call__(self, t, y):
        p, q, v_B, w_B = y[0, 0:3], y[0, 3:7], y[0, 7:10], y[0, 10:13]
        R_WB = quat_to_rot(q)
        a_W = self.kp * (self.p_ref - p) - self.kd * (R_WB @ v_B)           # m/s^2
        F_B = R_WB.T @ (self.m * (a_W + np.array([0.0, 0.0, self.g])))      # N, body axes
        M_B = self.J @ (self.ka * attitude_error(q, self.q_ref) - self.kw * w_B) + np.cross(w_B, self.J @ w_B)
        n = len(self.u) // 3
        a = self.allocator.allocate(F_B, M_B, self.u[:n], self.u[n:2 * n], self.u[2 * n:])
        self.u = np.r_[a.alpha, a.beta, a.omega]
        return self.u[None, :]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--roll-deg", type=float, default=30.0, help="roll to hold, deg")
    p.add_argument("--duration", type=float, default=3.0, help="flight time, s")
    args = p.parse_args(argv)

    v = tc.Vehicle.from_preset("double-tilt")
    target_p = np.array([0.0, 0.0, 1.0])
    target_q = euler_to_quat(np.radians(args.roll_deg), 0.0, 0.0)
    x0 = tc.make_state(p_W=target_p)                                       # level, at rest, at the target
    opts = dict(x0=x0, control_rate=250.0, seeds=[0], ground_z=0.0)

    # 1. simulate calls the controller at the control rate
    res = tc.simulate(v, args.duration, controller=PoseHold(v, target_p, target_q), **opts)

    # 2. the same flight, the loop in our hands (as a reinforcement-learning environment has it)
    ctl = PoseHold(v, target_p, target_q)
    flight = tc.start_flight(v, args.duration, **opts)
    while not flight.done:
        flight.command(ctl(flight.t, flight.measurement))
    stepped = flight.result()

    for name, r in (("simulate", res), ("Flight", stepped)):
        status, t_end = r.exit_status(0)
        x = r.state[0, -1]
        e_p = np.linalg.norm(x[0:3] - target_p)
        e_q = np.linalg.norm(attitude_error(x[3:7], target_q))
        print(f"{name:>8}: {status.name} at t = {t_end:.2f} s, final position error {1e3 * e_p:.2f} mm, "
              f"final attitude error {1e3 * e_q:.2f} mrad")
    same = np.array_equal(res.state, stepped.state, equal_nan=True)
    print(f"the two flights are {'identical' if same else 'DIFFERENT'}")
    ok = same and res.exit_status(0)[0] == tc.ExitStatus.FINISHED
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
