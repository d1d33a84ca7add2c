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


def _pd_wrench(env, obs, target_rel=np.zeros(3)):
    """A PD law on the observation as a wrench action: world force m (k_p e - k_d v + g), body
    torque J (-k_R e_R - k_w omega), scaled into [-1, 1] (``wrench_of``'s inverse)."""
    from tiltcopter.model.rotations import quat_to_rot
    R = quat_to_rot(obs[3:7])
    Rt = quat_to_rot(obs[13:17])
    v_W = R @ obs[7:10]
    F_W = V.mass * (4.0 * (target_rel - obs[0:3]) - 4.0 * v_W + np.r_[0, 0, V.gravity])
    E = Rt.T @ R - R.T @ Rt
    e_R = 0.5 * np.r_[E[2, 1], E[0, 2], E[1, 0]]
    M_B = V.arrays.J @ (-100.0 * e_R - 20.0 * obs[10:13])
    f1, m1 = env.wrench_of(np.r_[np.ones(3), np.ones(3)])
    return np.clip(np.r_[R.T @ F_W / f1, M_B / m1], -1.0, 1.0)


def test_wrench_actions_and_env_checker_for_every_task_and_action_kind():
    """Every task and action kind passes gymnasium's checker; a wrench action means the
    documented force and torque, and the allocator makes it: flying it on the plant the body
    force the log shows is the demanded one once the servos have settled."""
    from gymnasium.utils.env_checker import check_env

    import tiltcopter.rl as rl

    for kw in (dict(task="window"), dict(action="wrench"), dict(task="window", action="wrench", allocation="paper")):
        check_env(rl.TiltcopterEnv(V, episode_s=0.3, **kw), skip_render_check=True)
    env = rl.TiltcopterEnv(V, action="wrench", episode_s=1.0, sensors=False, start_offset=(0.0, 0.0))
    F1, M1 = env.wrench_of(np.r_[1.0, -0.5, 0.25, 0.1, 0.2, -0.3])
    k, w = V.arrays.k, V.arrays.max_speed
    lever = np.mean(np.linalg.norm(V.arrays.offset + np.einsum("nij,nj->ni", V.arrays.R_BA, V.arrays.L), axis=-1))
    np.testing.assert_allclose(F1, np.sum(k * w ** 2) * np.r_[1.0, -0.5, 0.25], rtol=1e-12)
    np.testing.assert_allclose(M1, np.sum(k * w ** 2) * lever / 4 * np.r_[0.1, 0.2, -0.3], rtol=1e-12)
    obs, _ = env.reset(seed=0)
    acts = []
    for _ in range(60):
        acts.append(_pd_wrench(env, obs))
        obs, r, term, trunc, info = env.step(acts[-1])
    assert not term and info["position_error_m"] < 5e-3
    F_want, _ = env.wrench_of(acts[59])
    res = env.result()              # log row j: the plant while action j is held, at its start
    assert np.linalg.norm(res.wrench[0, 59, :3] - F_want) < 0.02 * np.linalg.norm(F_want)


def test_window_task_passes_a_wide_window_and_ends_on_contact_with_a_narrow_one():
    """The PD wrench law flies the path: through a 0.7 m window it passes the target plane
    (terminated, +10) with a positive least clearance, the rewards adding up to their documented
    terms (the progress terms telescope to 10 (s_end - s_0) / L); a 0.25 m window (the vehicle
    spans 0.44 m) ends in contact, where ``obstacles.check_flight`` finds the first contact of
    the logged flight none before it and, sample for sample, the clearances the steps reported."""
    from tiltcopter.obstacles import check_flight
    from tiltcopter.rl import TiltcopterEnv

    for size, passes in ((0.7, True), (0.25, False)):
        env = TiltcopterEnv(V, task="window", action="wrench", window_size=(size, size), episode_s=6.0, sensors=False,
                            start_offset=(0.0, 0.0))
        obs, _ = env.reset(seed=1)
        rewards, infos, done = [], [], False
        while not done:
            goal_rel = np.clip(np.r_[0.5, 0, 0] - obs[0:3], -0.8, 0.8)     # a carrot 0.8 m ahead, aimed past the target
            obs, r, term, trunc, info = env.step(_pd_wrench(env, obs, obs[0:3] + goal_rel))
            rewards.append(r)
            infos.append(info)
            done = term or trunc
        last = infos[-1]
        assert term and last["passed"] == passes and last["contact"] == (not passes)
        d = np.array([i["clearance_m"] for i in infos])
        # the log holds the states the steps started from: all but the last step's end
        _, contacts, least = check_flight(env.result(), [V], env._task.scene)
        assert contacts[0] is None and least[0] == d[:-1].min()
        if passes:
            assert d.min() > 0.01 and last["progress_m"] >= 2.0
            expect = (10.0 * last["progress_m"] / 2.0 - 0.1 * sum(i["lateral_m"] for i in infos)
                      - 0.5 * np.sum(np.maximum(0.0, 1.0 - d / 0.1)) + 10.0)
            assert sum(rewards) == pytest.approx(expect, rel=1e-9, abs=1e-9)
        else:
            assert rewards[-1] < -10.0 and d[-1] == 0.0 and 0.0 < least[0] < 0.05


def _single_runs(n, seed, actions, **kw):
    """What ``n`` single environments seeded ``seed + i`` give under next-step autoreset."""
    from tiltcopter.rl import TiltcopterEnv
    out = []
    for i in range(n):
        env = TiltcopterEnv(V, **kw)
        obs, _ = env.reset(seed=seed + i)
        rows, ended = [(obs, 0.0, False, False)], False
        for a in actions[:, i]:
            if ended:
                obs, _ = env.reset()
                rows.append((obs, 0.0, False, False))
                ended = False
                continue
            obs, r, term, trunc, _ = env.step(a)
            rows.append((obs, r, term, trunc))
            ended = term or trunc
        out.append(rows)
    return out


def test_vector_env_is_the_single_envs_bit_for_bit_across_autoresets():
    """Three environments on batched flights: environment 0 drops (motors off) and hits the ground
    mid-episode, the others hold; each equals the single environment seeded ``seed + i``
    exactly, observation for observation, through crashes, truncations and next-step
    autoresets (episodes that restart at other steps fly on a second flight); and again for a seed."""
    from tiltcopter.rl import TiltcopterVectorEnv
    kw = dict(target_W=(0.0, 0.0, 0.05), episode_s=0.3, control_rate=100.0)
    n, steps = 3, 75
    probe = TiltcopterVectorEnv(n, V, **kw)
    t = tc.trim(V, 0.0, 0.0)
    hold = probe._task.action_of(np.r_[t.alpha, t.beta, t.omega])
    drop = probe._task.action_of(np.r_[t.alpha, t.beta, np.zeros(4)])
    rng = np.random.default_rng(0)
    actions = np.tile(hold, (steps, n, 1)) + 0.01 * rng.normal(size=(steps, n, 12))
    actions[:, 0] = drop
    singles = _single_runs(n, 10, actions, **kw)
    for _ in range(2):
        env = TiltcopterVectorEnv(n, V, **kw)
        obs, info = env.reset(seed=10)
        got = [[(obs[i], 0.0, False, False)] for i in range(n)]
        most = 1
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            most = max(most, len(env.flights))
            for i in range(n):
                got[i].append((obs[i], r[i], term[i], trunc[i]))
        assert most >= 2
        for i in range(n):
            for (o1, r1, te1, tr1), (o2, r2, te2, tr2) in zip(got[i], singles[i], strict=True):
                np.testing.assert_array_equal(o1, o2)
                assert (r1, te1, tr1) == (r2, te2, tr2)
    ends = [sum(te for _, _, te, _ in singles[0]), sum(tr for _, _, _, tr in singles[1])]
    assert ends[0] >= 3 and ends[1] == 2        # env 0 crashed several times, env 1 ran out twice (0.3 s each)


def test_vector_env_keeps_the_vector_api_contract():
    """Batched spaces; reset and step return arrays of the documented shapes and types inside
    the spaces, info arrays with their masks; the reset of an ended environment comes the
    step after (reward 0, neither flag); a seed repeats, another differs; misuse refused."""
    import gymnasium

    import tiltcopter.rl  # noqa: F401 - registers the environments

    env = gymnasium.make_vec("tiltcopter/Window-v0", num_envs=4, vectorization_mode="vector_entry_point",
                             episode_s=0.05)
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    assert isinstance(base, gymnasium.vector.VectorEnv) and env.num_envs == 4
    assert env.observation_space.shape == (4, 20) and env.action_space.shape == (4, 12)
    assert env.single_observation_space.shape == (20,) and env.single_action_space.shape == (12,)
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    with pytest.raises(InputError, match="reset"):
        tiltcopter.rl.TiltcopterVectorEnv(2).step(np.zeros((2, 12)))
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)
    env.action_space.seed(0)
    for step in range(7):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and r.shape == (4,) and r.dtype == np.float64
        assert term.dtype == bool and trunc.dtype == bool and term.shape == trunc.shape == (4,)
        for key in ("t", "status", "clearance_m", "progress_m", "contact"):
            assert info[key].shape == (4,) and info["_" + key].shape == (4,)
        if step == 4:
            assert np.all(trunc | term)              # 5 steps of 10 ms
        if step == 5:                               # the autoreset step
            assert np.all(r == 0) and not term.any() and not trunc.any() and not info["_t"].any()
    a, b = env.reset(seed=3)[0], env.reset(seed=3)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, env.reset(seed=4)[0])
    with pytest.raises(InputError, match="shape"):
        env.step(np.zeros((3, 12)))
    with pytest.raises(InputError, match="num_envs"):
        tiltcopter.rl.TiltcopterVectorEnv(0)
