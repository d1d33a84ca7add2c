"""DC motor, speed lag and the speed-to-voltage block: closed forms, time constants, stiffness."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import tiltcopter as tc
from tiltcopter.model.kinematics import rotor_thrust
from tiltcopter.plant import (check_step, motor_params, simulate_motor, speed_time_constant, speed_to_voltage,
                              steady_state_voltage)
from tiltcopter.plant.motor import RK4_STABILITY

DT = 1e-3
V = tc.Vehicle.from_preset("double-tilt")


def _params(**changes):
    v = V.replace(**{f"arms__rotor__motor__{k}": val for k, val in changes.items()}) if changes else V
    return motor_params(v)


def _constants(p):
    """Plain floats of rotor 0, for the closed forms below."""
    return {k: float(getattr(p, k)[0]) for k in ("R", "L", "K_t", "K_e", "tau_c", "c_v", "J", "b", "V_s")}


def _analytic_speed(volt, c):
    """Steady state of K_t (V - K_e w)/R = tau_c + c_v w + b w^2 (w >> w_s): the positive root."""
    B = c["c_v"] + c["K_t"] * c["K_e"] / c["R"]
    C = c["tau_c"] - c["K_t"] * volt / c["R"]
    return (-B + math.sqrt(B * B - 4 * c["b"] * C)) / (2 * c["b"])


@pytest.mark.parametrize("current", ["quasi-static", "dynamic"])
def test_steady_state_speed_equals_the_analytic_solution(current):
    p = _params(friction_torque=2e-3, current=current)
    c = _constants(p)
    volts = np.array([3.0, 6.0, 9.0, 11.1])
    dt = DT if current == "quasi-static" else 1e-4
    t_end = 1.5  # many speed time constants at the lowest voltage
    run = simulate_motor(p, volts, t_end, dt)
    for i, volt in enumerate(volts):
        assert run.omega[-1, i] == pytest.approx(_analytic_speed(volt, c), rel=1e-9)
        # and the current is the torque balance over K_t
        w = run.omega[-1, i]
        assert run.current[-1, i] == pytest.approx((c["tau_c"] + c["c_v"] * w + c["b"] * w * w) / c["K_t"], rel=1e-7)


def test_electrical_time_constant_is_L_over_R():
    # a locked rotor (huge inertia, past the description's plausibility limit, so set on the
    # motor's parameters): i(t) = V/R (1 - exp(-t R / L))
    p = _params(current="dynamic")
    p = dataclasses.replace(p, J=np.full_like(p.J, 1e6))
    c = _constants(p)
    tau_e = c["L"] / c["R"]
    dt = tau_e / 200
    run = simulate_motor(p, np.full(4, 2.0), 5 * tau_e - (5 * tau_e) % dt, dt)
    exact = 2.0 / c["R"] * (1 - np.exp(-run.t / tau_e))
    assert np.max(np.abs(run.current[:, 0] - exact)) < 1e-7 * 2.0 / c["R"]
    k = int(round(tau_e / dt))
    assert run.current[k, 0] / (2.0 / c["R"]) == pytest.approx(1 - math.exp(-1), abs=1e-8)


def test_speed_time_constant_matches_the_formula():
    p = _params()
    c = _constants(p)
    v0 = float(steady_state_voltage(536.0, p)[0])
    dv = 0.005 * v0
    run = simulate_motor(p, np.full(4, v0 + dv), 0.2, 1e-4, omega0=536.0)
    w = run.omega[:, 0]
    tau_formula = c["J"] / (c["K_t"] * c["K_e"] / c["R"] + c["c_v"] + 2 * c["b"] * 536.0)
    frac = (w - 536.0) / (w[-1] - 536.0)
    t63 = np.interp(1 - math.exp(-1), frac, run.t)
    assert t63 == pytest.approx(tau_formula, rel=5e-3)  # nonlinearity of a 0.5 % step: O(0.5 %)
    assert float(speed_time_constant(536.0, p)[0]) == pytest.approx(tau_formula, rel=1e-12)


def test_full_model_has_the_two_poles_of_its_characteristic_equation():
    p = _params(current="dynamic")
    c = _constants(p)
    w0 = 536.0
    D = c["c_v"] + 2 * c["b"] * w0
    roots = np.roots([c["L"] / c["R"] * c["J"], c["J"] + c["L"] / c["R"] * D, D + c["K_t"] * c["K_e"] / c["R"]])
    # small-signal: linearise the simulated step numerically (Jacobian of the derivative)
    from tiltcopter.plant import motor_derivative, propeller_load

    def f(x):
        dw, di = motor_derivative(x[0], x[1], 6.0, propeller_load(x[0], c["b"]), p)
        return np.array([dw[0], di[0]])

    i0 = (c["c_v"] * w0 + c["b"] * w0**2) / c["K_t"]
    x0 = np.array([w0, i0])
    h = np.array([1e-3, 1e-5])
    Jac = np.stack([(f(x0 + h[j] * np.eye(2)[j]) - f(x0 - h[j] * np.eye(2)[j])) / (2 * h[j]) for j in range(2)], axis=1)
    assert np.sort(np.linalg.eigvals(Jac).real) == pytest.approx(np.sort(roots.real), rel=1e-6)


def test_quasi_static_current_is_stable_and_accurate_at_1_ms():
    """The default preset at dt = 1 ms against the full two-state model solved with a stiff solver."""
    p = _params()
    c = _constants(p)
    v0, v1 = 5.0, 8.0
    w_start = _analytic_speed(v0, c)
    run = simulate_motor(p, np.full(4, v1), 0.6, DT, omega0=w_start)

    def full(t, x):
        w, i = x
        return [(c["K_t"] * i - c["c_v"] * w - c["b"] * w * abs(w)) / c["J"], (v1 - c["R"] * i - c["K_e"] * w) / c["L"]]

    i_start = (c["c_v"] * w_start + c["b"] * w_start**2) / c["K_t"]
    ref = solve_ivp(full, (0, 0.6), [w_start, i_start], method="Radau", t_eval=run.t, rtol=1e-11, atol=1e-9)
    err = np.max(np.abs(run.omega[:, 0] - ref.y[0]))
    step = _analytic_speed(v1, c) - w_start
    tau_e = c["L"] / c["R"]
    tau_m = float(speed_time_constant(w_start, p)[0])
    assert err < 1.5 * tau_e / tau_m * step  # the singular-perturbation error, O(tau_e / tau_m)
    assert abs(run.omega[-1, 0] - ref.y[0, -1]) < 1e-6 * step  # and none at steady state
    # the RK4 error at 1 ms is far below that model error
    fine = simulate_motor(p, np.full(4, v1), 0.6, 1e-4, omega0=w_start)
    assert np.max(np.abs(fine.omega[::10, 0] - run.omega[:, 0])) < 1e-4


def test_dynamic_current_is_refused_where_rk4_is_unstable_and_the_bound_is_real():
    p = _params(current="dynamic")
    c = _constants(p)
    with pytest.raises(ValueError, match="quasi-static"):
        check_step(p, DT)
    limit = RK4_STABILITY * c["L"] / c["R"]
    ok = simulate_motor(p, np.full(4, 6.0), 200 * 0.98 * limit, 0.98 * limit, omega0=500.0)
    assert np.all(np.isfinite(ok.current)) and np.abs(ok.current).max() < 100
    with pytest.raises(ValueError, match="too large"):
        simulate_motor(p, np.full(4, 6.0), 200 * 1.02 * limit, 1.02 * limit)


def test_energy_balance_of_the_full_model():
    """Electrical energy in = copper loss + magnetic + kinetic energy + friction and propeller work."""
    p = _params(current="dynamic", friction_torque=1e-3)
    c = _constants(p)
    dt = 1e-5
    volt = lambda t, w: np.full(4, 4.0 + 5.0 * math.sin(40 * t))  # noqa: E731
    run = simulate_motor(p, volt, 0.05, dt, omega0=100.0)
    w, i, u = run.omega[:, 0], run.current[:, 0], run.u[:, 0]
    mid = lambda y: (y[1:] + y[:-1]) / 2  # noqa: E731
    e_in = np.sum(u * mid(i)) * dt
    w_s = float(p.w_s[0])
    loss = np.sum(mid(c["R"] * i**2 + (c["tau_c"] * np.tanh(w / w_s) + c["c_v"] * w) * w + c["b"] * np.abs(w) ** 3)) * dt
    stored = 0.5 * c["L"] * (i[-1] ** 2 - i[0] ** 2) + 0.5 * c["J"] * (w[-1] ** 2 - w[0] ** 2)
    assert e_in == pytest.approx(loss + stored, rel=1e-5)


def test_bidirectional_reverses_spin_and_thrust_unidirectional_clips():
    bi = V.replace(arms__rotor__bidirectional=True)
    pb = motor_params(bi)
    run = simulate_motor(pb, np.array([6.0, -6.0, 3.0, -3.0]), 0.4, DT)
    w = run.omega[-1]
    assert w[1] == pytest.approx(-w[0], rel=1e-12) and w[3] == pytest.approx(-w[2], rel=1e-12)
    thrust = rotor_thrust(bi, w)
    assert thrust[0] > 0 and thrust[1] == pytest.approx(-thrust[0], rel=1e-12)
    # a unidirectional ESC never applies a negative voltage: the rotor only coasts down
    pu = motor_params(V)
    run = simulate_motor(pu, np.full(4, -6.0), 0.3, DT, omega0=400.0)
    assert np.all(run.u == 0.0) and np.all(run.omega >= 0) and run.omega[-1, 0] < 400.0


def test_switched_off_rotor_coasts_down_under_drag_alone():
    # without friction, J dw/dt = -b w^2 gives w(t) = w0 / (1 + b w0 t / J); the current is 0
    p = _params(viscous_friction=0.0)
    c = _constants(p)
    run = simulate_motor(p, np.full(4, 11.1), 0.5, DT, omega0=600.0, enabled=np.array([False, True, False, True]))
    exact = 600.0 / (1 + c["b"] * 600.0 * run.t / c["J"])
    assert np.max(np.abs(run.omega[:, 0] - exact)) < 1e-8 * 600
    assert np.all(run.current[:, 0] == 0.0) and np.all(run.current[1:, 1] > 0)


def test_speed_lag_up_and_down_time_constants():
    h = tc.Vehicle.from_preset("hummingbird")
    p = motor_params(h)
    up = simulate_motor(p, np.full(4, 600.0), 0.1, 1e-4, omega0=0.0)
    assert np.max(np.abs(up.omega[:, 0] - 600.0 * (1 - np.exp(-up.t / 0.0125)))) < 1e-9 * 600
    down = simulate_motor(p, np.full(4, 100.0), 0.1, 1e-4, omega0=600.0)
    assert np.max(np.abs(down.omega[:, 0] - (100.0 + 500.0 * np.exp(-down.t / 0.025)))) < 1e-9 * 600
    # references beyond the rotor's range are clipped
    sat = simulate_motor(p, np.full(4, 5000.0), 0.3, DT)
    assert sat.omega[-1, 0] == pytest.approx(838.0, rel=1e-9)
    assert np.all(sat.current == 0.0)


def test_ideal_motor_follows_its_clipped_reference():
    p = motor_params(tc.Vehicle.from_preset("crazyflie"))
    run = simulate_motor(p, np.array([100.0, -50.0, 5000.0, 20.0]), 0.01, DT, enabled=np.array([1, 1, 1, 0], bool))
    assert np.array_equal(run.omega[-1], [100.0, 0.0, 2272.7, 0.0])


def test_batched_equals_single():
    p = _params()
    volts = np.array([[3.0, 5.0, 7.0, 9.0], [11.1, 2.0, 6.0, 4.0]])
    batch = simulate_motor(p, volts, 0.1, DT)
    for r in range(2):
        one = simulate_motor(p, volts[r], 0.1, DT)
        assert np.array_equal(one.omega, batch.omega[:, r]) and np.array_equal(one.current, batch.current[:, r])


# ---- the speed-to-voltage (E) block ---------------------------------------------------------
def _closed_loop(p_plant, p_block, ref, t_final, omega0, gain=None):
    return simulate_motor(p_plant, lambda t, w: speed_to_voltage(ref(t), w, p_block, gain=gain), t_final, DT,
                          omega0=omega0)


def test_speed_to_voltage_tracks_a_step_and_never_exceeds_the_supply():
    p = _params()
    late = lambda t, before, after: before if t < 0.05 else after  # noqa: E731
    ref = lambda t: np.array([late(t, 536.0, 700.0), 838.0, 5000.0, late(t, 536.0, 0.0)])  # noqa: E731
    run = _closed_loop(p, p, ref, 0.6, np.array([536.0, 0.0, 0.0, 536.0]))
    assert np.all(run.u <= p.V_s) and np.all(run.u >= 0.0)
    assert np.any(run.u == p.V_s) and np.any(run.u == 0.0)  # it saturated, at both ends
    assert run.omega[-1, 0] == pytest.approx(700.0, rel=1e-7)
    assert run.omega[-1, 1] == pytest.approx(838.0, rel=1e-7)
    assert run.omega[-1, 2] == pytest.approx(838.0, rel=1e-7)  # a reference past max_speed is clipped
    assert run.omega[-1, 3] < 20.0  # coasting down toward 0 with 0 V
    # the small-signal closed-loop time constant J / (K_t (K_e + K_p) / R + c_v + 2 b w)
    c = _constants(p)
    kp = float(p.K_p[0])
    small = _closed_loop(p, p, lambda t: np.full(4, 546.0), 0.2, 536.0)
    frac = (small.omega[:, 0] - 536.0) / 10.0
    tau = c["J"] / (c["K_t"] * (c["K_e"] + kp) / c["R"] + c["c_v"] + 2 * c["b"] * 541.0)
    assert np.interp(1 - math.exp(-1), frac, small.t) == pytest.approx(tau, rel=0.03)


def test_speed_feedback_corrects_a_model_error_as_predicted():
    block = _params()
    plant = _params(resistance=0.11 * 1.2)  # the block's model has a 20 % resistance error
    c = _constants(plant)
    w_r = 600.0
    v_ss = float(steady_state_voltage(w_r, block)[0])

    def predicted(kp):
        def residual(w):
            v = v_ss + kp * (w_r - w)
            return c["K_t"] * (v - c["K_e"] * w) / c["R"] - c["c_v"] * w - c["b"] * w * w
        return brentq(residual, 100.0, 838.0)

    errs = []
    for kp in (0.0, 0.0026, 0.02):
        run = _closed_loop(plant, block, lambda t: np.full(4, w_r), 0.8, 500.0, gain=kp)
        assert run.omega[-1, 0] == pytest.approx(predicted(kp), rel=1e-8)
        errs.append(abs(run.omega[-1, 0] - w_r))
    assert errs[0] > errs[1] > errs[2] > 0


def test_speed_to_voltage_bidirectional_and_off():
    p = motor_params(V.replace(arms__rotor__bidirectional=True))
    v = speed_to_voltage(np.array([-600.0, 600.0, -5000.0, 300.0]), np.zeros(4), p,
                         enabled=np.array([True, True, True, False]))
    assert v[0] < 0 < v[1] and v[2] == -p.V_s[2] and v[3] == 0.0
    assert v[0] == pytest.approx(-v[1], rel=1e-12)
