"""The seams: a new observation format, detector or world generator is one class
plus its registration, and then works everywhere (core, Gymnasium spaces,
baselines, harness) without an edit elsewhere."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reload.envs  # noqa: F401
from reload.evaluate import evaluate
from reload.sim import core, registry
from reload.sim.actions import action_format
from reload.sim.detectors import Detector, register_detector
from reload.sim.generators import UniformGenerator, register_generator
from reload.sim.observations import RelativeObservation, register_observation_format
from reload.sim.params import ParamError, SimParams


class WithTime(RelativeObservation):
    """The relative observation plus the steps taken so far."""

    name = "test-relative+time"

    def size(self, params):
        return super().size(params) + 1

    def observe(self, state, params):
        return jnp.concatenate([super().observe(state, params),
                                state.time.astype(jnp.float32)[None]])

    def bounds(self, params):
        low, high = super().bounds(params)
        return np.append(low, np.float32(0)), np.append(high, np.float32(params.max_budget))

    def scale(self, params):
        return jnp.append(super().scale(params), float(params.max_budget))


class Perfect(Detector):
    """Always certain of the true class: entropy 0 on every look."""

    name = "test-perfect"

    def num_draws(self, params):
        return 1

    def detect(self, u, state, geom, params):
        probs = jax.nn.one_hot(state.target_class, params.num_classes, dtype=jnp.float32)
        return probs, jnp.ones((params.max_targets,), jnp.float32)


class OneTarget(UniformGenerator):
    """The thesis's worlds, always with a single target."""

    name = "test-one-target"

    def generate(self, u, params):
        return super().generate(u, params)._replace(num_targets=jnp.asarray(1, jnp.int32))


register_observation_format(WithTime())
register_detector(Perfect())
register_generator(OneTarget())


def test_new_observation_format_works_everywhere():
    p = SimParams(observation="test-relative+time")
    env = gym.make("reload/SimpleSim-v0", observation="test-relative+time")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (p.obs_size,) == (18,) and env.observation_space.contains(obs)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.0, 1.0], np.float32))
    assert env.observation_space.contains(obs) and obs[-1] == 30.0
    # a baseline reads the observation through its format: the same decisions
    base = evaluate("handcrafted", 4, seed=1, params=SimParams(), batch_size=4)
    mine = evaluate("handcrafted", 4, seed=1, params=p, batch_size=4)
    np.testing.assert_array_equal(base.episode_return, mine.episode_return)


def test_new_detector_replaces_the_formula_in_the_same_step():
    p = SimParams(detector="test-perfect")
    s = core.make_state(p, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[200.0, 100.0]], budget=10)
    assert core.num_step_draws(p) == 1
    _, s, reward, _, info = core.step(jax.random.PRNGKey(0), s, jnp.zeros(2), p)
    assert bool(info["in_view"][0]) and float(info["mean_entropy"][0]) == 0.0
    assert float(reward) == pytest.approx(p.reward_scale)


def test_new_generator_draws_the_worlds():
    r = evaluate("handcrafted", 6, seed=0, params=SimParams(generator="test-one-target"),
                 batch_size=6)
    assert set(r.num_targets.tolist()) == {1}


def test_unknown_part_names_are_refused_with_the_registered_ones():
    for kind in registry.KINDS:
        with pytest.raises(ParamError, match=f"SimParams.{kind}='nope'.*registered {kind}s"):
            SimParams(**{kind: "nope"})
    with pytest.raises(registry.UnknownPart, match="unknown detector 'x'"):
        registry.get("detector", "x")
    with pytest.raises(TypeError):
        register_detector(object())


def test_discrete_format_maps_twists_like_the_thesis_variant():
    fmt, p = action_format("discrete"), SimParams(action="discrete")
    got = [int(fmt.from_twist(jnp.float32(v), jnp.float32(w), p))
           for v, w in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1))]
    assert got == [0, 2, 4, 3, 1, 3]
    assert [tuple(map(float, fmt.to_twist(a, p))) for a in range(5)] == [
        (0.0, 0.0), (0.0, -5.0), (6.0, 0.0), (0.0, 5.0), (-6.0, 0.0)]
