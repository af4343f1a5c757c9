"""The egocentric map observation (``map``, ``map+counts``) and the CNN PPO that reads it:
pixels on hand-built states, the Gymnasium front, and a tiny train-evaluate round trip."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reload  # noqa: F401  (registers the Gymnasium ids)
from reload.sim import core
from reload.sim.map_obs import CHANNELS, COUNTS_CHANNELS, MapCountsObservation, MapObservation
from reload.sim.params import SimParams

P = SimParams(observation="map")
PC = SimParams(observation="map+counts")
FMT, FMTC = MapObservation(), MapCountsObservation()
C = 15.5  # the image's centre in pixel indices (32 x 32)
EDGE, TARGETS, ENTROPY, FOV = (CHANNELS.index(c) for c in ("edge", "targets", "entropy", "fov"))


_observe = jax.jit(core.observe)  # params are static (a pytree without leaves)


def image(state, params=P):
    fmt = FMTC if params.observation == "map+counts" else FMT
    return np.asarray(fmt.image(_observe(state, params), params))


def centroid(channel):
    """(row, column) of a channel's mass."""
    rows, cols = np.indices(channel.shape)
    w = channel / channel.sum()
    return float((rows * w).sum()), float((cols * w).sum())


def state(heading=90.0, robot=(250.0, 250.0), targets=((250.0, 400.0),), params=P, **kw):
    return core.make_state(params, robot_pos=list(robot), robot_heading=heading,
                           target_pos=[list(t) for t in targets], **kw)


def test_layout_is_the_vector_then_the_hwc_image():
    s = state()
    obs = _observe(s, P)
    assert obs.shape == (P.obs_size,) == (2 + 3 * 5 + 32 * 32 * 4,)
    np.testing.assert_array_equal(obs[:17], _observe(s, SimParams()))
    assert FMT.image(obs, P).shape == (32, 32, 4)
    obs_c = _observe(s, PC)
    np.testing.assert_array_equal(obs_c[:22], _observe(s, SimParams(
        observation="relative+counts")))
    assert FMTC.image(obs_c, PC).shape == (32, 32, 5) and COUNTS_CHANNELS[-1] == "counts"
    low, high = FMT.bounds(P)
    assert low.shape == high.shape == obs.shape and np.all(high[17:] == 1) and np.all(low[17:] == 0)
    # decode is the relative format's: baselines read positions from the vector part
    v = FMT.decode(obs, P)
    np.testing.assert_allclose([v.dx[0], v.dy[0]], [0.0, 150.0], atol=1e-3)


def test_a_target_straight_ahead_lights_pixels_above_the_centre_whatever_the_heading():
    for heading in (0.0, 37.0, 90.0, 211.0):
        rad = np.deg2rad(heading)
        ahead = (250.0 + 150 * np.cos(rad), 250.0 + 150 * np.sin(rad))
        img = image(state(heading=heading, targets=[ahead]))
        row, col = centroid(img[..., TARGETS])
        # 150 units ahead at 31.25 units a pixel: 4.8 pixels above the centre, which
        # lies between pixels 15 and 16 (index 15.5)
        assert row == pytest.approx(C - 150 / 31.25, abs=0.3)
        assert col == pytest.approx(C, abs=0.3)
        # unseen: the entropy channel is the target's disc (Hbar = 1)
        np.testing.assert_allclose(img[..., ENTROPY], img[..., TARGETS])


def test_unknown_targets_are_not_drawn_until_known():
    """With known_targets=False the image hides a target until it has been in view,
    as the vector part does."""
    pu = SimParams(observation="map", known_targets=False)
    behind = ((250.0, 100.0),)  # the robot looks up (+y): this target is out of view
    hidden = image(state(targets=behind, params=pu), pu)
    assert hidden[..., TARGETS].max() == 0.0
    known = image(state(targets=behind, params=pu, target_known=[True]), pu)
    assert known[..., TARGETS].max() > 0.5


def test_left_and_right_are_not_mirrored():
    # heading 90 (north): a target to the east is to the robot's right
    img = image(state(heading=90.0, targets=[(400.0, 250.0)]))
    row, col = centroid(img[..., TARGETS])
    assert col == pytest.approx(C + 150 / 31.25, abs=0.3) and row == pytest.approx(C, abs=0.3)


def test_rotating_the_world_with_the_robot_leaves_the_image_unchanged():
    # a world without edges in view (half_extent small) rotated by 90 degrees about the robot
    fmt = MapObservation(pixels=24, half_extent=200.0)
    robot = np.array([250.0, 250.0])
    targets = np.array([[330.0, 260.0], [200.0, 390.0], [150.0, 150.0]])
    walls = np.array([[280.0, 170.0, 340.0, 210.0]])
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])  # +90 degrees
    t2 = (targets - robot) @ rot.T + robot
    c2 = (walls[:, :2] - robot) @ rot.T + robot, (walls[:, 2:] - robot) @ rot.T + robot
    w2 = np.concatenate([np.minimum(*c2), np.maximum(*c2)], axis=1)
    p = P.replace(num_walls=1)
    render = jax.jit(fmt.render)
    a = render(core.make_state(p, robot_pos=robot, robot_heading=20.0, target_pos=targets,
                               walls=walls), p)
    b = render(core.make_state(p, robot_pos=robot, robot_heading=110.0, target_pos=t2,
                               walls=w2), p)
    assert float(a[..., TARGETS].sum()) > 3 and float(a[..., EDGE].sum()) > 3
    np.testing.assert_allclose(a, b, atol=2e-4)


def test_walls_and_the_worlds_edge():
    # the robot in the south-west corner facing east: the world lies ahead and to the left
    img = image(state(heading=0.0, robot=(25.0, 25.0), targets=[(300.0, 300.0)]))
    edge = img[..., EDGE]
    assert edge[17:, :].min() == 1.0  # behind the robot (x < 0): outside the world
    assert edge[:, 17:].min() == 1.0  # to its right (y < 0): outside
    assert edge[1:15, 1:15].max() == 0.0  # ahead and to the left: inside the world
    # row 0's centres lie 484.4 units ahead, 9.4 beyond x = 500: anti-aliased coverage
    np.testing.assert_allclose(edge[0, 1:15], 0.5 + 9.375 / 31.25, atol=1e-4)
    p = P.replace(num_walls=1)
    wall = [100.0, 200.0, 300.0, 300.0]  # a wall straight ahead of a robot facing north
    s = core.make_state(p, robot_pos=[200.0, 100.0], robot_heading=90.0, walls=[wall],
                        target_pos=[[200.0, 450.0]])
    img = image(s, p)
    # 100..200 units ahead (3.2..6.4 pixels above the centre), 100 units either side
    assert img[10:12, 14:18, EDGE].min() == 1.0
    assert img[14:16, 14:18, EDGE].max() == 0.0
    # the wall hides what lies behind it: the cone stops at the wall
    assert img[13, 15:17, FOV].min() == 1.0
    assert img[10:12, 15:17, FOV].max() == 0.0  # inside the wall
    assert img[:9, 15:17, FOV].max() == 0.0  # behind it
    # without the wall the cone runs on to the world's edge, 400 units (12.8 pixels) ahead
    assert image(s._replace(walls=s.walls + 1000.0), p)[3:9, 15:17, FOV].min() == 1.0


def test_the_cone_points_up_with_the_fov_and_ends_at_the_world():
    img = image(state(heading=90.0, robot=(250.0, 250.0)))
    fov = img[..., FOV]
    assert fov[16:].max() == 0.0  # nothing behind the robot
    assert fov[8:14, 15:17].min() == 1.0  # straight ahead, inside the world
    assert fov[:8].max() == 0.0  # beyond the world's north edge (250 units = 8 pixels)
    assert fov[12, 4].max() == 0.0 and fov[12, 28].max() == 0.0  # far off the 30 degree cone
    wide = image(state(heading=90.0), P.replace(fov=120.0))[..., FOV]
    assert wide.sum() > 3 * fov.sum()


def test_entropy_and_counts_channels_follow_the_looks():
    s = state(heading=90.0, targets=[(250.0, 330.0), (100.0, 100.0)], params=PC)
    step = jax.jit(core.step)
    for _ in range(5):  # five looks at the first target
        _, s, *_ = step(jax.random.PRNGKey(0), s, jnp.zeros(2), PC)
    assert int(s.obs_count[0]) == 5 and int(s.obs_count[1]) == 0
    img = image(s, PC)
    c = COUNTS_CHANNELS.index("counts")
    disc = img[..., TARGETS]
    seen = (disc > 0) & (np.indices((32, 32))[0] < 16)  # the first target is ahead
    unseen = (disc > 0) & ~seen
    assert seen.any() and unseen.any() and disc.max() > 0.5
    hbar = float(core.mean_entropy(s)[0])
    # one look's entropy at 80 units (a random draw: 0.545 under numerics 2): what the
    # test needs is that the seen target's entropy stands apart from an unseen one's 1
    assert 0.0 < hbar < 0.8
    np.testing.assert_allclose(img[..., ENTROPY][seen], disc[seen] * hbar, atol=1e-5)
    np.testing.assert_allclose(img[..., ENTROPY][unseen], disc[unseen], atol=1e-6)
    np.testing.assert_allclose(img[..., c][seen], disc[seen] * np.log(6) / np.log(401),
                               atol=1e-5)
    assert img[..., c][unseen].max() == 0.0


def test_rendering_runs_under_jit_and_vmap():
    keys = jax.random.split(jax.random.PRNGKey(3), 6)
    p = P.replace(num_walls=4)
    obs, states = jax.jit(jax.vmap(lambda k: core.reset(k, p)))(keys)
    one = jnp.stack([_observe(jax.tree.map(lambda x, i=i: x[i], states), p)
                     for i in range(6)])
    np.testing.assert_allclose(obs, one, rtol=1e-5, atol=1e-4)  # batched vs single float32
    assert float(FMT.image(obs, p)[..., EDGE].sum()) > 0


def test_gymnasium_make_with_the_map_observation():
    env = gym.make("reload/SimpleSim-v0", observation="map+counts", num_walls=2)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == obs.shape == (PC.obs_size,)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    from reload.envs.map_image import MapImage

    img_env = MapImage(gym.make("reload/SimpleSim-v0", observation="map", num_walls=2))
    o, _ = img_env.reset(seed=0)
    assert img_env.observation_space.shape == (32, 32, 4) and o.dtype == np.uint8
    assert img_env.observation_space.contains(o)
    assert o.max() == 255  # the world's edge is in view
    with pytest.raises(ValueError, match="map observation"):
        MapImage(gym.make("reload/SimpleSim-v0"))


TINY = {"train": {"chunk_steps": 128, "eval_every": 1, "eval_episodes": 2},
        "ppo": {"num_envs": 4, "num_steps": 16, "num_minibatches": 2, "num_epochs": 1,
                "hidden": 8}}


def test_ppo_cnn_trains_and_its_checkpoint_evaluates_in_the_map_observation(tmp_path):
    from reload.evaluate import evaluate
    from reload.policies import get_policy
    from reload.train import ConfigError, train

    res = train("ppo-cnn", 128, config=TINY, out_dir=tmp_path / "run", progress=False,
                env_options={"max_budget": 20})
    assert res.observation == "map+counts" and res.best_checkpoint.is_file()
    pol = get_policy(str(res.best_checkpoint))
    assert pol.network["kind"] == "cnn" and pol.sim.observation == "map+counts"
    # evaluated in a default env: the checkpoint brings its observation, any M and walls
    r = evaluate(pol, 2, seed=0, batch_size=2, params=SimParams(max_budget=20, max_targets=8,
                                                                num_walls=2))
    assert r.params.observation == "map+counts" and np.all(np.isfinite(r.episode_return))
    with pytest.raises(ConfigError, match="ppo-cnn reads a map image"):
        train("ppo-cnn", 128, config=TINY, out_dir=tmp_path / "b", observation="relative",
              progress=False)
    with pytest.raises(ConfigError, match="train it with --algo ppo-cnn"):
        train("ppo-set", 128, config=TINY, out_dir=tmp_path / "c", observation="map",
              progress=False)
