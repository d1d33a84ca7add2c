"""Ideal joints and motors take a command at the step it is issued (``Joint``, ``Rotor``:
"equals the command at once"), in the compiled loop and in its reference twin."""

import numpy as np

import tiltcopter as tc
from tiltcopter.control import AllocationConfig, ControllerConfig
from tiltcopter.engine.reference import LoopOptions, reference_loop
from tiltcopter.engine.simulate import reference_rows
from tiltcopter.model.rotations import euler_to_quat

V = tc.Vehicle.from_preset("double-tilt")
IDEAL = V.replace(arms__alpha__servo=None, arms__beta__servo=None, arms__rotor__motor=None, aero=None)
N, G, M = V.n_arms, V.gravity, V.mass


def test_ideal_servos_and_motors_equal_the_command_at_its_step_and_the_climb_is_the_closed_form():
    """Rotors up, speeds for 1.2 m g from t = 0: the body climbs at 0.2 g from rest, ``z = 0.1 g t^2``
    at every step (RK4 is exact on a quadratic), not from one step later; each new angle command
    is the joints' angle at the sample it is issued, and the wrench there is the rotors' at it."""
    w1 = np.sqrt(1.2 * M * G / (N * V.arrays.k[0]))
    cmds = []

    def ctl(t, y):
        # vertical rotors, each tilted a little more every update, opposite pairs mirrored: no net side force
        d = 0.0 if t == 0 else 1e-3 * round(t * 100)
        u = np.r_[np.pi / 2 + d * np.array([1, -1, 1, -1]), np.full(N, np.pi / 2), np.full(N, w1)]
        cmds.append(u)
        return u

    r = tc.simulate(IDEAL, 0.2, controller=ctl, control_rate=100.0, sensors=False, log_rate=1000.0,
                    x0=np.r_[0, 0, 1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])
    assert r.status[0] == tc.ExitStatus.FINISHED and len(cmds) == 21
    cmds = np.array(cmds)
    held = cmds[np.minimum(np.arange(r.t.size) // 10, 20)]     # the command of each logged step
    np.testing.assert_array_equal(r.actuators[0], held)
    np.testing.assert_array_equal(r.servo[0][:, N:2 * N], 0.0)      # ideal joints have no rate
    F, _ = tc.rotor_wrench(IDEAL, cmds[:, :N], cmds[:, N:2 * N], cmds[:, 2 * N:])
    np.testing.assert_allclose(r.wrench[0, ::10, :3], F, rtol=1e-12, atol=1e-12)
    # the first 10 ms: level rotors, 1.2 m g, no moment (the tilts start at 10 ms)
    t = r.t[:11]
    np.testing.assert_allclose(r.state[0, :11, 2], 1.0 + 0.1 * G * t ** 2, rtol=0, atol=1e-13)
    np.testing.assert_allclose(r.state[0, :11, 0:2], 0.0, atol=1e-15)


def test_loop_with_ideal_actuators_equals_the_reference_twin():
    """The built-in controller (exact allocation) on ideal servos and motors, with sensors and
    noise: compiled and reference agree step by step (the accelerometer of a control step sees
    the parts already at their command in both)."""
    veh = V.replace(arms__alpha__servo=None, arms__beta__servo=None, arms__rotor__motor=None)
    ref = np.r_[0.1, -0.05, 0.3, euler_to_quat(0.3, 0.1, 0.0)]
    x0 = np.r_[0.0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]
    for sensors in (True, False):
        cfg = ControllerConfig.for_vehicle(veh, allocation=AllocationConfig(method="exact"), rate=250.0)
        r = tc.simulate(veh, 0.1, reference=ref, gains=cfg, sensors=sensors, seeds=5, log_rate=1000)
        s = veh.sensors
        opts = LoopOptions(1e-3, 4, int(round(1 / (s.imu.rate_hz * 1e-3))), int(round(1 / (s.pose.rate_hz * 1e-3))),
                           int(np.ceil(s.pose.latency / 1e-3 - 1e-9)), 1, sensors, True, True,
                           (-np.inf, 100.0, 100.0, 100.0), True)
        rt, rows = reference_rows(ref, None, 1, x0[None])
        idx = np.searchsorted(rt, np.arange(101) * 1e-3 + 1e-12, side="right") - 1
        out = reference_loop(veh, cfg, opts, 100, x0, rows[0, idx], True, 5)
        assert r.status[0] == out["status"] == tc.ExitStatus.FINISHED
        for name in ("state", "servo", "motor", "commands", "measurement", "wrench"):
            a, b = getattr(r, name)[0], out[name]
            scale = np.maximum(np.nanmax(np.abs(b), axis=0), 1e-4 * np.nanmax(np.abs(b))) + 1e-300
            np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=1e-10, err_msg=f"{name}, sensors={sensors}")
        # and the servos are at the controller's commands at every control sample
        np.testing.assert_array_equal(r.servo[0, ::4, :N], r.commands[0, ::4, :N])
