"""The envs pickle (pickle and cloudpickle, as worker-based libraries ship them) and
go on stepping the same episode after a round trip; SB3's SubprocVecEnv with the
spawn start method trains through them."""

from __future__ import annotations

import pickle

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import reload.envs
from reload.envs import SimpleSimVectorEnv

DUMPS = {"pickle": pickle.dumps, "cloudpickle": cloudpickle.dumps}


def _run(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["mean_entropy"], info["confidence"]))
        if term or trunc:
            env.reset()
    return out


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("dumps", list(DUMPS))
@pytest.mark.parametrize("env_id", list(reload.envs.ENV_IDS))
def test_every_env_id_pickles_and_steps_identically(env_id, dumps):
    env = gym.make(env_id, max_budget=12, min_budget=12)
    fresh = pickle.loads(DUMPS[dumps](env))  # before reset: it resets as a new one
    assert fresh.spec.id == env_id and fresh.unwrapped.params == env.unwrapped.params
    env.reset(seed=7)
    fresh.reset(seed=7)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(30)]  # across two episode ends
    _same(_run(env, actions[:5]), _run(fresh, actions[:5]))
    copy = pickle.loads(DUMPS[dumps](env))  # mid-episode: the same episode goes on
    assert copy.unwrapped.np_random.random() == env.unwrapped.np_random.random()
    rest = actions[5:]
    _same(_run(env, rest), _run(copy, rest))


def test_the_vector_env_pickles_mid_episode():
    env = SimpleSimVectorEnv(num_envs=3, max_budget=10, min_budget=5)
    env.reset(seed=1)
    acts = np.random.default_rng(1).uniform(-1, 1, (20, 3, 2)).astype(np.float32)
    env.step(acts[0])
    copy = cloudpickle.loads(cloudpickle.dumps(env))
    for a in acts[1:]:  # through autoresets
        for x, y in zip(env.step(a)[:4], copy.step(a)[:4], strict=True):
            np.testing.assert_array_equal(x, y)


def _env():
    return gym.make("reload/SimpleSim-v0", max_budget=16)


def test_sb3_subproc_vec_env_with_spawn_trains():
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv

    torch.set_num_threads(1)
    built = [_env(), _env()]  # the workers get these objects, pickled
    venv = SubprocVecEnv([lambda e=e: e for e in built], start_method="spawn")
    try:
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0,
                    policy_kwargs={"net_arch": [8]}, device="cpu")
        model.learn(total_timesteps=64)
        assert model.num_timesteps >= 64
    finally:
        venv.close()
