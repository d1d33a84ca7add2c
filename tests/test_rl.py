"""The stepped flight (``start_flight``) and the gymnasium environment on it: a stepped flight
is the same flight as ``simulate`` with a Python controller giving the same commands, bit for
bit; the environment passes gymnasium's checker, repeats itself for a seed, holds a tilted
hover on the trim commands and ends an episode when the vehicle falls."""

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.errors import InputError

V = tc.Vehicle.from_preset("double-tilt")


def policy(t, y):
    """A deterministic command that depends on the measurement (so that order matters)."""
    y = np.atleast_2d(y)
    N = V.n_arms
    base = np.r_[np.full(2 * N, np.pi / 2), np.full(N, 540.0)]
    return base + 0.02 * np.sin(3 * t) + 5.0 * (1.0 - y[:, 2:3]) * np.r_[np.zeros(2 * N), np.ones(N)]


@pytest.mark.parametrize("B", [1, 3])
def test_stepped_flight_is_simulate_with_the_same_commands(B):
    vs = V if B == 1 else [V.replace(body__mass=m) for m in (0.95, 1.0, 1.05)]
    x0 = np.r_[0, 0, 1.0, 0, 0, 0, 1, np.zeros(6)]
    kw = dict(x0=x0, control_rate=100.0, seeds=4, log_rate=100.0)
    ref = tc.simulate(vs, 0.3, controller=policy, **kw)
    f = tc.start_flight(vs, 0.3, **kw)
    n = 0
    while not f.done:
        f.command(policy(f.t, f.measurement))
        n += 1
    assert n == 31          # commands at 0, 10, ..., 300 ms: as simulate calls its controller
    got = f.result()
    for name in ("state", "servo", "motor", "commands", "measurement", "wrench"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    np.testing.assert_array_equal(got.status, ref.status)
    with pytest.raises(InputError, match="over"):
        f.command(policy(f.t, f.measurement))
    with pytest.raises(InputError, match="commands"):
        tc.start_flight(V, 0.1, control_rate=100.0).command(np.zeros(5))
    with pytest.raises(InputError, match="no controller"):
        tc.start_flight(V, 0.1, controller=policy)


def test_env_passes_gymnasium_checks_and_repeats_for_a_seed():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import tiltcopter.rl  # noqa: F401 - registers tiltcopter/Hover-v0

    env = gymnasium.make("tiltcopter/Hover-v0", episode_s=0.5, control_rate=100.0).unwrapped
    check_env(env, skip_render_check=True)
    a = np.zeros(env.action_space.shape)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        seq = [obs]
        for _ in range(10):
            seq.append(env.step(a)[0])
        runs.append(np.array(seq))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][0], env.reset(seed=8)[0])


def test_env_holds_hover_on_the_trim_commands_and_ends_on_a_fall():
    from tiltcopter.rl import TiltcopterEnv

    # level: the trim is the vehicle's rest, an equilibrium: 100 steps leave it where it was
    env = TiltcopterEnv(V, episode_s=1.0, control_rate=100.0, noise=False, start_offset=(0.0, 0.0))
    t = tc.trim(V, 0.0, 0.0)
    hold = env.action_of(np.r_[t.alpha, t.beta, t.omega])
    np.testing.assert_allclose(env.command_of(hold), np.r_[t.alpha, t.beta, t.omega], rtol=1e-12, atol=1e-9)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, r, term, trunc, info = env.step(hold)
        steps, done = steps + 1, term or trunc
    assert trunc and not term and steps == 100
    assert info["position_error_m"] < 1e-9 and info["attitude_error_rad"] < 1e-9 and r > -1e-8
    # tilted 40 deg: the observation carries the target, and the servos reach the trim's angles
    tilted = TiltcopterEnv(V, target_rpy_deg=(40.0, 0.0, 0.0), episode_s=1.0, control_rate=100.0, noise=False,
                           start_offset=(0.0, 0.0))
    t40 = tc.trim(V, np.radians(40.0), 0.0)
    obs, _ = tilted.reset(seed=0)
    np.testing.assert_allclose(obs[13:17], obs[3:7], atol=1e-12)      # started on the target attitude
    for _ in range(100):
        tilted.step(tilted.action_of(np.r_[t40.alpha, t40.beta, t40.omega]))
    servo = tilted.result().servo[0, -1]
    np.testing.assert_allclose(servo[0:4], t40.alpha, atol=2e-3)
    np.testing.assert_allclose(servo[8:12], t40.beta, atol=2e-3)
    with pytest.raises(InputError, match="reset"):
        env.step(hold)
    # rotors stopped: it falls onto the ground and the episode ends there
    env = TiltcopterEnv(V, episode_s=3.0, control_rate=100.0, noise=False, start_offset=(0.0, 0.0))
    env.reset(seed=0)
    stop = env.action_of(np.r_[np.full(8, np.pi / 2), np.zeros(4)])
    for _ in range(300):
        _, r, term, trunc, info = env.step(stop)
        if term or trunc:
            break
    assert term and info["status"] == "hit_ground" and r < -10 and env.result().status[0] == tc.ExitStatus.HIT_GROUND
