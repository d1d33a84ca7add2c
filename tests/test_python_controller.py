"""Python controllers: what they receive (time, measurement, reference row, actuator state) and
what they may return (rotor commands as an array or by name, or a body wrench for the
allocator), on ``simulate`` and on a stepped ``Flight``."""

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.control import AllocationConfig, ControllerConfig
from tiltcopter.control.allocation import make_allocator
from tiltcopter.errors import InputError
from tiltcopter.model.rotations import euler_to_quat, quat_to_rot
from tiltcopter.scenario import PaperManoeuvre

V = tc.Vehicle.from_preset("double-tilt")
N, G, M = V.n_arms, V.gravity, V.mass
IDEAL = V.replace(arms__alpha__servo=None, arms__beta__servo=None, arms__rotor__motor=None, aero=None)
X0 = np.r_[0, 0, 1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]


def test_controller_receives_the_reference_row_and_the_actuator_state_of_its_step():
    """Logged at the control rate, sample j is the controller's j-th call: the reference it got
    is the log's reference row and the actuators it got are the plant's alpha, beta, omega there
    (servos with dynamics: a command does not move them within its own step)."""
    seen = []
    w0 = np.sqrt(M * G / (N * V.arrays.k[0]))

    def command(t):
        return np.r_[np.full(N, 1.5), np.full(N, np.pi / 2 + 0.1 * t), np.full(N, w0)]

    def ctl(t, y, *, reference, actuators):
        seen.append((t, reference.copy(), actuators.copy()))
        return command(t)

    ref = PaperManoeuvre(np.radians(30.0)).sample(0.01)
    r = tc.simulate(V, 0.3, controller=ctl, control_rate=100.0, log_rate=100.0, reference=ref, seeds=2)
    assert len(seen) == 31
    np.testing.assert_array_equal([s[0] for s in seen], r.t)
    np.testing.assert_array_equal(np.array([s[1] for s in seen])[:, 0], r.reference[0])
    np.testing.assert_array_equal(np.array([s[2] for s in seen])[:, 0], r.actuators[0])
    assert np.ptp(r.reference[0, :, 9]) > 5e-3         # the roll reference moved under the controller
    # keyword catch-all gets both; a plain (t, y) controller neither (unchanged)
    got = []
    tc.simulate(V, 0.02, controller=lambda t, y, **kw: got.append(sorted(kw)) or ctl(t, y, **kw), control_rate=100.0)
    assert got[0] == ["actuators", "reference"]
    plain = tc.simulate(V, 0.3, controller=lambda t, y: command(t), control_rate=100.0,
                        log_rate=100.0, reference=ref, seeds=2)
    np.testing.assert_array_equal(plain.state, r.state)


def test_body_wrench_is_allocated_and_flies_the_closed_form_climb():
    """A wrench of 1.2 m g up in the world, no torque, on ideal actuators without drag: the exact
    allocator's rotors make it, and the body climbs at 0.2 g, ``z = 1 + 0.1 g t^2`` (RK4 is exact
    on a quadratic); the commands are the allocator's at the actuator state the controller saw."""
    seen = []

    def ctl(t, y, actuators):
        seen.append(actuators.copy())
        return tc.BodyWrench(F_B=quat_to_rot(y[0, 3:7]).T @ np.r_[0, 0, 1.2 * M * G], M_B=np.zeros(3))

    r = tc.simulate(IDEAL, 0.2, controller=ctl, control_rate=100.0, sensors=False, log_rate=100.0, x0=X0)
    assert r.status[0] == tc.ExitStatus.FINISHED
    np.testing.assert_allclose(r.state[0, :, 2], 1.0 + 0.1 * G * r.t ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.state[0, :, 3:7], np.tile([0, 0, 0, 1.0], (r.t.size, 1)), atol=1e-12)
    alloc = make_allocator(IDEAL, AllocationConfig(method="exact"))
    a = np.array(seen)[:, 0]
    want = alloc.allocate(np.r_[0, 0, 1.2 * M * G], np.zeros(3), a[:, :N], a[:, N:2 * N], a[:, 2 * N:])
    np.testing.assert_allclose(r.commands[0, :, :3 * N], np.concatenate([want.alpha, want.beta, want.omega], axis=1),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r.wrench[0, :, :3], np.tile([0, 0, 1.2 * M * G], (r.t.size, 1)), rtol=0, atol=1e-9)


def test_configured_allocator_and_named_rotor_commands_on_a_stepped_batch():
    """Two vehicles on one stepped flight: a sideways wrench through the paper allocator gives
    its commands (not the exact one's); ``RotorCommands`` flies what the array flies, bit for bit."""
    vs = [V, V.replace(body__mass=1.1)]
    q = euler_to_quat(0.2, 0.0, 0.0)
    x0 = np.r_[0, 0, 1.0, q, np.zeros(6)]
    gains = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="paper"))
    f = tc.start_flight(vs, 0.05, x0=x0, control_rate=100.0, gains=gains, seeds=[1, 2])
    F, Mb = np.array([[0.5, 0.0, 10.0], [0.0, -0.4, 11.0]]), np.array([0.02, -0.01, 0.005])
    act = f.actuators
    np.testing.assert_array_equal(f.reference[:, 9:13], np.tile(q, (2, 1)))      # holds x0's pose
    f.command(tc.BodyWrench(F_B=F, M_B=Mb))
    for b, v in enumerate(vs):
        p = make_allocator(v, AllocationConfig(method="paper")).allocate(F[b], Mb, act[b, :N], act[b, N:2 * N],
                                                                        act[b, 2 * N:])
        np.testing.assert_allclose(f.result().commands[b, 0, :3 * N], np.r_[p.alpha, p.beta, p.omega], rtol=1e-12)
    e = make_allocator(V, AllocationConfig(method="exact")).allocate(F[0], Mb, act[0, :N], act[0, N:2 * N],
                                                                     act[0, 2 * N:])
    assert np.max(np.abs(f.result().commands[0, 0, :3 * N] - np.r_[e.alpha, e.beta, e.omega])) > 1e-3

    u = np.r_[np.full(N, 1.4), np.full(N, 1.6), np.full(N, 500.0)]
    runs = []
    for named in (False, True):
        g = tc.start_flight(vs, 0.05, x0=x0, control_rate=100.0, seeds=[1, 2])
        while not g.done:
            g.command(tc.RotorCommands(u[:N], u[N:2 * N], u[2 * N:]) if named else u)
        runs.append(g.result().state)
    np.testing.assert_array_equal(runs[0], runs[1])
    with pytest.raises(InputError, match="BodyWrench.F_B"):
        tc.start_flight(V, 0.05, control_rate=100.0).command(tc.BodyWrench(F_B=np.zeros(4), M_B=np.zeros(3)))
    with pytest.raises(InputError, match="BodyWrench.M_B"):
        tc.start_flight(V, 0.05, control_rate=100.0).command(tc.BodyWrench(F_B=np.zeros(3), M_B=[np.nan, 0, 0]))
    with pytest.raises(InputError, match="RotorCommands"):
        tc.start_flight(V, 0.05, control_rate=100.0).command(tc.RotorCommands(np.zeros(3), np.zeros(4), np.zeros(4)))
    with pytest.raises(InputError, match="allocation"):
        tc.start_flight(V, 0.05, control_rate=100.0, gains=[gains, gains])
