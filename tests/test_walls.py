"""Walls end to end (issue 14): the rays and map observations, the hand-crafted
policy and the planner around walls, the set network's ray inputs."""

from __future__ import annotations

import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reload.envs  # noqa: F401
from reload.evaluate import evaluate
from reload.policies import networks, wall_paths
from reload.policies.base import view
from reload.policies.features import feature_size, obs_features
from reload.policies.handcrafted import MAP_OBSERVATION, HandcraftedPolicy
from reload.policies.planner import PlannerPolicy
from reload.sim import core
from reload.sim.observations import NUM_RAYS, observation_format, ray_angles
from reload.sim.params import SimParams

RAYS = "relative+counts+rays"
WALL = [200.0, 150.0, 300.0, 350.0]


def one_wall_state(params, robot=(100.0, 250.0), heading=0.0, target=(400.0, 250.0)):
    return core.make_state(params, robot_pos=list(robot), robot_heading=heading,
                           target_pos=[list(target)], target_heading=[180.0], budget=100,
                           walls=[WALL])


def test_rays_are_the_exact_distances_to_walls_and_edges():
    p = SimParams(observation=RAYS, num_walls=1, max_targets=1)
    s = one_wall_state(p)
    observe = jax.jit(lambda s: core.observe(s, p))
    o = view(observe(s), p)
    ang = ray_angles()
    assert o.rays.shape == (NUM_RAYS,) and ang[0] == 0.0
    r = dict(zip(ang.tolist(), np.asarray(o.rays).tolist(), strict=True))
    assert r[0.0] == pytest.approx(100.0, abs=1e-3)  # straight ahead: the wall's face
    assert r[90.0] == pytest.approx(250.0, abs=1e-3)  # left = +y: the world's top edge
    assert r[180.0] == pytest.approx(100.0, abs=1e-3)  # behind: the left edge
    assert r[270.0] == pytest.approx(250.0, abs=1e-3)
    # 22.5 deg: meets the wall's face x = 200 at y = 250 + 100 tan 22.5 (inside the face)
    assert r[22.5] == pytest.approx(100.0 / math.cos(math.radians(22.5)), abs=1e-3)
    # 45 deg passes the wall's corner (200, 350) and then, in free space, the top edge
    top = 250.0 / math.sin(math.radians(45.0))
    assert r[45.0] == pytest.approx(min(top, 100 * math.sqrt(2)), abs=1e-2)
    # the rays turn with the robot: facing +y, the wall is on the right (ray 270)
    o90 = view(observe(one_wall_state(p, heading=90.0)), p)
    r90 = dict(zip(ang.tolist(), np.asarray(o90.rays).tolist(), strict=True))
    assert r90[270.0] == pytest.approx(100.0, abs=1e-3)
    assert r90[0.0] == pytest.approx(250.0, abs=1e-3)
    # a robot pushed against the wall reads its radius there
    pushed = core.move(one_wall_state(p, robot=(170.0, 250.0)), jnp.array([1.0, 0.0]), p)
    o_p = view(observe(pushed), p)
    assert float(pushed.robot_pos[0]) == pytest.approx(200.0 - p.robot_radius)
    assert float(o_p.rays[0]) == pytest.approx(p.robot_radius, abs=1e-3)


def test_rays_and_map_formats_extend_relative_counts_unchanged():
    p = SimParams(num_walls=2)
    _, s = core.reset(jax.random.PRNGKey(3), p.replace(observation=MAP_OBSERVATION))
    base = np.asarray(core.observe(s, p.replace(observation="relative+counts")))
    rays = np.asarray(core.observe(s, p.replace(observation=RAYS)))
    full = np.asarray(core.observe(s, p.replace(observation=MAP_OBSERVATION)))
    np.testing.assert_array_equal(rays[: base.size], base)
    np.testing.assert_array_equal(full[: rays.size], rays)
    pm = p.replace(observation=MAP_OBSERVATION)
    o = view(jnp.asarray(full), pm)
    # the map: walls and world minus the robot's position, targets rotate into it
    np.testing.assert_allclose(np.asarray(o.walls), np.asarray(s.walls)
                               - np.tile(np.asarray(s.robot_pos), 2), atol=1e-3)
    tx, ty = wall_paths.body_to_world(o.dx, o.dy, o.frame)
    m = int(s.num_targets)
    np.testing.assert_allclose(np.stack([tx, ty], -1)[:m],
                               np.asarray(s.target_pos - s.robot_pos)[:m], atol=1e-2)
    # the ray format's size does not depend on the walls; the map's does
    assert SimParams(observation=RAYS).obs_size == p.replace(observation=RAYS).obs_size
    assert pm.obs_size == SimParams(observation=MAP_OBSERVATION).obs_size + 8
    fmt = observation_format(pm)
    low, high = fmt.bounds(pm)
    assert np.all(full >= low) and np.all(full <= high)
    assert feature_size(pm) == obs_features(jnp.asarray(full), pm).shape[0]


def test_the_formats_work_in_gymnasium_and_the_harness():
    env = gym.make("reload/SimpleSim-v0", observation=RAYS, num_walls=2)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (SimParams(observation=RAYS).obs_size,)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    # the harness, with a policy that reads the map (the planner's format)
    res = evaluate("handcrafted", 3, 0, SimParams(num_walls=2, max_budget=60))
    assert res.params.observation == MAP_OBSERVATION
    assert np.all(np.isfinite(res.episode_return))


def test_the_set_network_reads_the_rays():
    p = SimParams(observation=RAYS, num_walls=1, max_targets=1)
    obs = core.observe(one_wall_state(p), p)
    inputs = jax.jit(lambda o: networks.set_inputs(o, p))
    glob, _, _ = inputs(obs)
    assert glob.shape == (3 + 2 * NUM_RAYS,)
    g0, _, _ = networks.set_inputs(obs[:-NUM_RAYS], p.replace(observation="relative+counts"))
    np.testing.assert_array_equal(glob[:3], g0)  # the plain format's inputs stay as they were
    # moving next to the wall changes what the network sees
    near = core.observe(one_wall_state(p, robot=(170.0, 250.0)), p)
    assert not np.allclose(inputs(near)[0], glob)
    cfg = {"kind": "set", "hidden": 16, "recurrent": False, "activation": "tanh"}
    net = networks.init_params(cfg, jax.random.PRNGKey(0), p)
    a, _ = networks.act(networks.network_from_config(cfg), net, False,
                        networks.initial_carry(cfg), obs, p)
    assert a.shape == (2,)


def test_the_shortest_path_goes_round_the_wall():
    p = SimParams(observation=MAP_OBSERVATION, num_walls=1, max_targets=1)
    plan = jax.jit(lambda s: wall_paths.plan(view(core.observe(s, p), p), p))
    gr, paths = plan(one_wall_state(p))
    g = p.robot_radius + wall_paths.NODE_GAP
    # round the near corner (200 - g, 150 - g), along the face, round the far one
    leg = math.hypot(100.0 - g, 100.0 + g)
    assert float(paths.length[0]) == pytest.approx(2 * leg + 100.0 + 2 * g, rel=1e-4)
    assert not bool(paths.direct[0])
    # a clear line is its own path
    _, p2 = plan(one_wall_state(p, target=(100.0, 450.0)))
    assert bool(p2.direct[0]) and float(p2.length[0]) == pytest.approx(200.0, abs=1e-3)


def drive_until_seen(policy, params, state, steps=100):
    """Steps until the target is first in view (None if never), and the closest the
    robot's centre came to the wall's rectangle."""
    params = policy.params_override(params)
    act = jax.jit(lambda o, c, s: policy.act(jax.random.PRNGKey(0), o, c, s, params))
    stp = jax.jit(lambda s, a: core.step(jax.random.PRNGKey(1), s, a, params))
    obs, carry, closest = core.observe(state, params), policy.init(params), np.inf
    for t in range(steps):
        a, carry = act(obs, carry, state)
        obs, state, _, _, info = stp(state, a)
        x, y = np.asarray(state.robot_pos)
        closest = min(closest, math.hypot(max(WALL[0] - x, 0, x - WALL[2]),
                                          max(WALL[1] - y, 0, y - WALL[3])))
        if bool(info["in_view"][0]):
            return t, closest
    return None, closest


@pytest.mark.parametrize("policy", [HandcraftedPolicy(), PlannerPolicy()],
                         ids=["handcrafted", "planner"])
def test_policies_go_round_a_wall_to_their_target(policy):
    p = SimParams(num_walls=1, max_targets=1)
    t, closest = drive_until_seen(policy, p, one_wall_state(p))
    # round the wall: about 450 units of path, 23 steps of driving plus the turns
    assert t is not None and t < 45
    assert closest >= p.robot_radius - 1.0  # never pushed into the wall


def test_the_thesis_rule_alone_is_stuck_behind_the_wall():
    """What the rule around walls fixes (and that the test above can fail): in the
    relative format (no map) the hand-crafted policy drives into the wall and stays."""

    class Thesis(HandcraftedPolicy):
        def params_override(self, params):
            return params

    p = SimParams(num_walls=1, max_targets=1)
    t, closest = drive_until_seen(Thesis(), p, one_wall_state(p))
    assert t is None and closest == pytest.approx(p.robot_radius, abs=1e-3)


def blocked_steps(policy, params, episodes=16, steps=120):
    """(episodes, steps) bool: the policy asked to drive at least a unit and moved
    less than half of that (a wall or the edge held it back)."""
    params = policy.params_override(params)

    def one(key):
        obs, s = core.reset(key, params)

        def body(c, t):
            obs, s, carry = c
            a, carry = policy.act(key, obs, carry, s, params)
            obs2, s2, *_ = core.step(jax.random.fold_in(key, t), s, a, params)
            want = jnp.abs(a[0]) * params.linear_step
            moved = jnp.linalg.norm(s2.robot_pos - s.robot_pos)
            return (obs2, s2, carry), (want > 1.0) & (moved < 0.5 * want)

        return jax.lax.scan(body, (obs, s, policy.init(params)), jnp.arange(steps))[1]

    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(episodes))
    return np.asarray(jax.jit(jax.vmap(one))(keys))


def longest_run(b):
    best = 0
    for row in b:
        run = 0
        for x in row:
            run = run + 1 if x else 0
            best = max(best, run)
    return best


def test_handcrafted_never_stalls_against_walls():
    class Thesis(HandcraftedPolicy):
        def params_override(self, params):
            return params

    p = SimParams(num_walls=4, min_budget=120)
    ours = blocked_steps(HandcraftedPolicy(), p)
    thesis = blocked_steps(Thesis(), p)
    assert longest_run(ours) <= 2
    assert ours.mean() < 0.005
    assert thesis.mean() > 10 * max(ours.mean(), 1e-3)  # walls do hold the thesis's rule


def test_no_walls_keeps_the_thesis_formats():
    p = SimParams()
    assert HandcraftedPolicy().params_override(p) == p
    assert PlannerPolicy().params_override(p) == p
    assert PlannerPolicy().params_override(p.replace(num_walls=2)).observation == MAP_OBSERVATION


def test_reload_train_takes_env_options(monkeypatch):
    import typer
    from typer.testing import CliRunner

    import reload.train
    from reload.train.cli import register

    app = typer.Typer()

    @app.callback()
    def main() -> None:
        pass

    register(app)
    seen = {}

    class Done(Exception):
        pass

    def fake_train(algo, timesteps, seeds, **kw):
        seen.update(kw, algo=algo)
        raise Done

    monkeypatch.setattr(reload.train, "train", fake_train)
    runner = CliRunner()
    r = runner.invoke(app, ["train", "--algo", "ppo-set", "--timesteps", "8", "--observation",
                            RAYS, "-e", "num_walls=4", "-e", "fov=45"])
    assert isinstance(r.exception, Done)
    assert seen["env_options"] == {"num_walls": 4, "fov": 45.0} and seen["observation"] == RAYS
    r = runner.invoke(app, ["train", "--algo", "ppo-set", "--timesteps", "8", "-e",
                            "observation=absolute"])
    assert r.exit_code != 0 and "--observation" in r.output
    r = runner.invoke(app, ["train", "--algo", "ppo-set", "--timesteps", "8", "-e", "walls=4"])
    assert r.exit_code != 0 and "unknown env option 'walls'" in r.output
