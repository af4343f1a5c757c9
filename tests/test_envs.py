"""Gymnasium front ends: registration, checkers, seeding, vector env, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import reload  # noqa: F401
from reload.envs import ENV_IDS, ActionError, SimpleSimEnv, SimpleSimVectorEnv
from reload.sim.params import ParamError, SimParams


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_sb3_check_env(env_id):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    sb3_env_checker.check_env(env.unwrapped, warn=True)


def test_make_kwargs_reach_params():
    env = gym.make("reload/SimpleSim-v0", fov=45.0, max_targets=3)
    p = env.unwrapped.params
    assert p.fov == 45.0 and p.max_targets == 3
    assert env.observation_space.shape == (2 + 3 * 3,)
    env = gym.make("reload/SimpleSimAbsolute-v0")
    assert env.observation_space.shape == (5 + 3 * 5,)
    env = gym.make("reload/SimpleSimDiscrete-v0")
    assert env.action_space == gym.spaces.Discrete(5)
    with pytest.raises(ParamError, match="fov"):
        gym.make("reload/SimpleSim-v0", fov=200.0)
    for bad in ("x", 5, {"max_targets": 3}):
        with pytest.raises(TypeError, match="params must be a reload.sim.params.SimParams"):
            SimpleSimEnv(params=bad)
        with pytest.raises(TypeError, match="params must be a reload.sim.params.SimParams"):
            SimpleSimVectorEnv(num_envs=2, params=bad)
    with pytest.raises(ParamError, match="unknown SimParams field"):
        gym.make("reload/SimpleSim-v0", not_an_option=1)


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out, rews = [obs], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rews.append(r)
        if term or trunc:
            obs, info = env.reset()
            out.append(obs)
    return np.stack(out), np.array(rews)


def test_same_seed_same_episode_single_env():
    acts = np.random.default_rng(0).uniform(-1, 1, (300, 2)).astype(np.float32)
    a = rollout(SimpleSimEnv(), 7, acts)
    b = rollout(SimpleSimEnv(), 7, acts)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    c = rollout(SimpleSimEnv(), 8, acts)
    assert not np.array_equal(a[0][:1], c[0][:1])


def test_info_contents():
    env = SimpleSimEnv()
    obs, info = env.reset(seed=3)
    assert info["max_available"] == pytest.approx(10 * (1 - 0.1717) * info["budget"], rel=1e-5)
    obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term is False
    for k in ("mean_entropy", "in_view", "confidence"):
        assert info[k].shape == (5,)
    assert info["in_view"].dtype == bool
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_truncates_after_exactly_b_steps():
    env = SimpleSimEnv()
    _, info = env.reset(seed=11)
    b = info["budget"]
    for t in range(b):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term
        assert trunc == (t == b - 1)


def test_step_after_the_episode_ended_raises_until_reset():
    """Like Gymnasium's order enforcing: no stepping on with a negative budget."""
    from reload.envs import EpisodeEndedError

    env = SimpleSimEnv()
    _, info = env.reset(seed=11)
    for _ in range(info["budget"]):
        *_, trunc, _ = env.step(env.action_space.sample())
    assert trunc
    for _ in range(2):  # it keeps refusing, and changes nothing
        with pytest.raises(EpisodeEndedError, match=r"call reset\(\) before step\(\)"):
            env.step(env.action_space.sample())
    assert issubclass(EpisodeEndedError, gym.error.ResetNeeded)
    assert issubclass(EpisodeEndedError, RuntimeError)
    assert int(env.state.budget) == 0
    obs_next, _ = env.reset()  # the seedless reset continues the stream as before
    ref = SimpleSimEnv()
    _, info = ref.reset(seed=11)
    for _ in range(info["budget"]):
        ref.step(env.action_space.sample())
    np.testing.assert_array_equal(obs_next, ref.reset()[0])
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


def test_gymnasium_wrappers_and_vector_autoreset_step_across_episodes():
    env = gym.make("reload/SimpleSim-v0")  # TimeLimit, OrderEnforcing, env checker
    env.reset(seed=3)
    ended = 0
    for _ in range(2 * SimParams().max_budget + 5):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            ended += 1
            env.reset()
    assert ended >= 2
    env.close()
    venv = gym.vector.SyncVectorEnv([lambda: SimpleSimEnv() for _ in range(2)])
    venv.reset(seed=5)
    dones = 0
    for _ in range(2 * SimParams().max_budget + 5):
        _, _, term, trunc, _ = venv.step(venv.action_space.sample())
        dones += int(np.sum(term | trunc))
    assert dones >= 2
    venv.close()


def test_vector_env_matches_single_envs():
    n, steps = 4, 260  # long enough that some sub-envs auto-reset
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    venv = SimpleSimVectorEnv(num_envs=n)
    vobs, _ = venv.reset(seed=100)
    singles = [SimpleSimEnv() for _ in range(n)]
    sobs = np.stack([e.reset(seed=100 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(vobs, sobs, rtol=1e-5, atol=1e-3)
    resets = 0
    for t in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = venv.step(acts[t])
        for i, e in enumerate(singles):
            o, r, term, trunc, info = e.step(acts[t, i])
            assert vtrunc[i] == trunc
            assert vr[i] == pytest.approx(r, abs=1e-4)
            if trunc:
                np.testing.assert_allclose(vinfo["final_obs"][i], o, rtol=1e-5, atol=1e-3)
                o, _ = e.reset()
                resets += 1
            np.testing.assert_allclose(vobs[i], o, rtol=1e-5, atol=1e-3)
    assert resets > 0


def test_make_vec_entry_point():
    venv = gym.make_vec("reload/SimpleSimDiscrete-v0", num_envs=3,
                        vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 17)
    obs, r, term, trunc, info = venv.step(np.array([0, 2, 3]))
    assert r.shape == (3,) and trunc.dtype == bool


@pytest.mark.parametrize("action, words", [
    (np.zeros(3, np.float32), "shape"),
    (np.zeros((1, 2), np.float32), "shape"),
    (np.array(["a", "b"]), "dtype"),
    (np.array([np.nan, 0.0], np.float32), "finite"),
    (np.array([0.0, np.inf], np.float32), "finite"),
])
def test_bad_continuous_actions_raise(action, words):
    env = SimpleSimEnv()
    env.reset(seed=0)
    with pytest.raises(ActionError, match=words):
        env.step(action)


def test_bad_discrete_actions_raise():
    env = SimpleSimEnv(action="discrete")
    env.reset(seed=0)
    for bad in (5, -1, 1.5, np.array([1, 2])):
        with pytest.raises(ActionError):
            env.step(bad)
    env.step(np.int64(2))  # numpy integers are fine


def test_out_of_range_actions_are_clipped():
    a, b = SimpleSimEnv(), SimpleSimEnv()
    a.reset(seed=5)
    b.reset(seed=5)
    oa = a.step(np.array([7.0, -9.0], np.float32))[0]
    ob = b.step(np.array([1.0, -1.0], np.float32))[0]
    np.testing.assert_array_equal(oa, ob)


def test_vector_env_bad_actions_and_seeds():
    venv = SimpleSimVectorEnv(num_envs=2)
    venv.reset(seed=[1, 2])
    with pytest.raises(ActionError, match="shape"):
        venv.step(np.zeros(2, np.float32))
    with pytest.raises(ActionError, match="finite"):
        venv.step(np.array([[0, 0], [np.nan, 0]], np.float32))
    with pytest.raises(ValueError, match="entries"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        SimpleSimVectorEnv(num_envs=0)


def test_step_before_reset_and_bad_render_mode():
    with pytest.raises(RuntimeError, match="reset"):
        SimpleSimEnv().step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="render_mode"):
        SimpleSimEnv(render_mode="ascii")


# ------------------------------------------------------------------- seeds ---
def _old_first_obs(seed):
    """The first observation as the code before seed_to_key made it: the env's own
    jitted reset from PRNGKey(seed)."""
    import jax

    return np.asarray(SimpleSimEnv()._reset_fn(jax.random.PRNGKey(seed))[1])


@pytest.mark.parametrize("seed", [0, 12345, 2**31 + 7, 2**32 - 2])
def test_existing_seeds_give_the_same_episodes_as_before(seed):
    import jax

    from reload.envs.gym_env import seed_to_key

    np.testing.assert_array_equal(np.asarray(seed_to_key(seed)),
                                  np.asarray(jax.random.PRNGKey(seed)))
    first = SimpleSimEnv().reset(seed=seed)[0]
    np.testing.assert_array_equal(first, _old_first_obs(seed))
    vobs, _ = SimpleSimVectorEnv(num_envs=2).reset(seed=seed)
    np.testing.assert_allclose(vobs[0], first, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(vobs[1], _old_first_obs(seed + 1), rtol=1e-6, atol=1e-4)


def test_large_seeds_do_not_alias_and_are_reproducible():
    env = SimpleSimEnv()
    o0 = env.reset(seed=0)[0]
    o32 = env.reset(seed=2**32)[0]
    assert not np.array_equal(o0, o32)  # 2**32 no longer replays seed 0
    a = env.reset(seed=2**70)[0]
    b = SimpleSimEnv().reset(seed=2**70)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, env.reset(seed=2**70 + 2**64)[0])
    venv = SimpleSimVectorEnv(num_envs=2)
    vobs, _ = venv.reset(seed=2**70)  # sub-env i gets seed 2**70 + i, as single envs
    np.testing.assert_allclose(vobs[0], a, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(vobs[1], SimpleSimEnv().reset(seed=2**70 + 1)[0],
                               rtol=1e-6, atol=1e-4)
    vobs, _ = venv.reset(seed=[0, 2**32])
    np.testing.assert_allclose(vobs[0], o0, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(vobs[1], o32, rtol=1e-6, atol=1e-4)
    venv.step(np.zeros((2, 2), np.float32))


@pytest.mark.parametrize("seed", [-1, -(2**40), 1.5, "3", True, None.__class__])
def test_bad_seeds_refused_by_both_fronts(seed):
    with pytest.raises(ValueError, match="seed="):
        SimpleSimEnv().reset(seed=seed)
    with pytest.raises(ValueError, match="seed="):
        SimpleSimVectorEnv(num_envs=2).reset(seed=seed)
    with pytest.raises(ValueError, match="seed="):
        SimpleSimVectorEnv(num_envs=2).reset(seed=[0, seed])
