"""Our ids under Gymnasium's own tools (issue 18): the async vector env (JAX and
fork), ``spec.max_episode_steps`` and its TimeLimit, ``get_keys_to_action`` for
``gymnasium.utils.play.play``.

The multiprocessing tests run in a subprocess with a timeout, so a deadlock fails
the test instead of hanging the suite."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pygame
import pytest

import reload  # noqa: F401
from reload.envs import ENV_IDS, ForkError, SimpleSimEnv
from reload.sim.params import ParamError, SimParams

DEFAULT_IS_FORK = multiprocessing.get_all_start_methods()[0] == "fork"
HAS_FORK = "fork" in multiprocessing.get_all_start_methods()


def _python(code: str, timeout: float) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([sys.executable, "-c", textwrap.dedent(code)],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"hung for {timeout} s (deadlock?); output so far: {e.stdout} {e.stderr}")


STEP_ASYNC = """
    import gymnasium as gym
    import reload
    env = gym.make_vec("reload/SimpleSim-v0", 2, vectorization_mode="async"{kwargs})
    obs, info = env.reset(seed=0)
    for _ in range(3):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
    env.close()
    print("stepped", obs.shape, r.shape)
"""


def test_async_vector_env_with_spawn_steps():
    res = _python(STEP_ASYNC.format(kwargs=', vector_kwargs={"context": "spawn"}'), 240)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "stepped (2, 17) (2,)" in res.stdout


def test_async_vector_env_default_steps_or_fails_at_once_saying_what_to_pass():
    res = _python(STEP_ASYNC.format(kwargs=""), 120)
    if not DEFAULT_IS_FORK:  # spawn or forkserver by default: it just works
        assert res.returncode == 0, res.stderr[-3000:]
        assert "stepped" in res.stdout
        return
    assert res.returncode != 0
    assert "ForkError" in res.stderr
    for words in ("vector_kwargs={'context': 'spawn'}", "vector_entry_point"):
        assert words in res.stderr
    assert "os.fork() was called" not in res.stderr  # refused before any worker forked


@pytest.mark.skipif(not HAS_FORK, reason="no fork start method on this platform")
def test_async_vector_env_with_an_explicit_fork_context_is_refused():
    with pytest.raises(ForkError, match="spawn"):
        gym.make_vec("reload/SimpleSim-v0", 2, vectorization_mode="async",
                     vector_kwargs={"context": "fork"})


@pytest.mark.skipif(not HAS_FORK, reason="no os.fork on this platform")
def test_an_env_built_in_a_forked_child_of_a_jax_process_fails_instead_of_hanging():
    res = _python("""
        import os, warnings
        warnings.simplefilter("ignore")
        from reload.envs import ForkError, SimpleSimEnv
        SimpleSimEnv().reset(seed=0)           # JAX has started in the parent
        pid = os.fork()
        if pid == 0:
            try:
                SimpleSimEnv()
            except ForkError as e:
                print("refused:", e, flush=True)
                os._exit(3)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        print("child exit", os.waitstatus_to_exitcode(status))
    """, 120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "child exit 3" in res.stdout and "refused:" in res.stdout
    assert "spawn" in res.stdout


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_spec_max_episode_steps_is_the_max_budget(env_id):
    budget = SimParams().max_budget
    assert gym.spec(env_id).max_episode_steps == budget
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == budget
    venv = gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_episode_steps == budget


def test_longer_budgets_need_a_longer_time_limit_and_say_so():
    with pytest.raises(ParamError, match="max_episode_steps=600"):
        gym.make("reload/SimpleSim-v0", max_budget=600)
    with pytest.raises(ParamError, match="max_episode_steps=600"):
        gym.make_vec("reload/SimpleSim-v0", 2, vectorization_mode="vector_entry_point",
                     max_budget=600)
    env = gym.make("reload/SimpleSim-v0", max_budget=600, max_episode_steps=600)
    assert env.spec.max_episode_steps == 600
    venv = gym.make_vec("reload/SimpleSim-v0", 2, vectorization_mode="vector_entry_point",
                        max_budget=600, max_episode_steps=600)
    assert venv.unwrapped.params.max_budget == 600
    SimpleSimEnv(max_budget=600)  # outside gymnasium.make there is no TimeLimit to fight


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_keys_to_action_maps_every_key_combination_to_a_valid_action(env_id):
    env = gym.make(env_id)
    mapping = env.get_wrapper_attr("get_keys_to_action")()
    arrows = {pygame.K_UP, pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT, pygame.K_SPACE}
    assert len(mapping) == 2 ** len(arrows) - 1  # every non-empty combination
    for keys, action in mapping.items():
        assert isinstance(keys, tuple) and keys == tuple(sorted(keys)) and set(keys) <= arrows
        assert env.action_space.contains(action), (keys, action)
    up = mapping[(pygame.K_UP,)]
    if env_id == "reload/SimpleSimDiscrete-v0":
        assert up == 2 and mapping[(pygame.K_SPACE,)] == 0
    else:
        np.testing.assert_array_equal(up, [1.0, 0.0])
        np.testing.assert_array_equal(mapping[(pygame.K_SPACE,)], [0.0, 0.0])


def test_gymnasium_play_runs_without_a_mapping():
    from gymnasium.utils.play import play

    env = gym.make("reload/SimpleSim-v0", render_mode="rgb_array")
    actions = []

    def callback(obs, next_obs, action, reward, terminated, truncated, info):
        actions.append(np.asarray(action).tolist())
        if len(actions) == 1:  # hold "up" from the next frame on
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP, mod=0))
        if len(actions) == 4:
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    play(env, noop=np.zeros(2, np.float32), callback=callback, fps=200, seed=0)
    assert actions[0] == [0.0, 0.0] and [1.0, 0.0] in actions[1:], actions
