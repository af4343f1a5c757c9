"""SimpleSim core semantics (docs/semantics.md sections 1-5)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reload  # noqa: F401
from reload.sim import core
from reload.sim.params import ParamError, SimParams

P = SimParams()
D = 500 * math.sqrt(2)
STEP = jax.jit(lambda k, s, a: core.step(k, s, a, P))


def conf_by_hand(d: float, alpha: float) -> float:
    """The detector of semantics §3, written out independently of the code."""
    return 0.8 * math.exp(-3 * d / D) + 0.2 * (1 - alpha / 180)


def stay_and_look(state, params=P):
    """One 'stay' step; returns (reward, info)."""
    _, _, r, _, info = core.step(jax.random.PRNGKey(0), state, jnp.zeros(2), params)
    return float(r), jax.tree.map(np.asarray, info)


# ---------------------------------------------------------------- detector ---
@pytest.mark.parametrize(
    "offset, facing, alpha",
    [
        # the robot at (250, 250) looks along +x (heading 0)
        (100.0, 180.0, 0.0),  # front view at distance 100 (target faces the robot)
        (100.0, 90.0, 90.0),  # side view
        (100.0, 270.0, 90.0),  # the other side
        (100.0, 0.0, 180.0),  # back view
        (100.0, 135.0, 45.0),
    ],
)
def test_detector_at_hand_computed_poses(offset, facing, alpha):
    params = P.replace(noise_std=0.0)
    s = core.make_state(params, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0 + offset, 250.0]], target_heading=[facing],
                        target_class=[3], budget=10)
    _, info = stay_and_look(s, params)
    assert info["in_view"][0]
    assert info["confidence"][0] == pytest.approx(conf_by_hand(offset, alpha), abs=1e-5)


def test_detector_values_by_hand():
    # spelled-out numbers for the doc: front at 100 = 0.8 * exp(-300 / 707.1) + 0.2
    assert conf_by_hand(100, 0) == pytest.approx(0.7234, abs=1e-4)
    assert conf_by_hand(0, 0) == 1.0
    assert conf_by_hand(100, 180) == pytest.approx(0.5234, abs=1e-4)


def test_observation_is_a_probability_vector_with_true_class_confidence():
    params = P.replace(noise_std=0.0)
    s = core.make_state(params, robot_pos=[100.0, 100.0], robot_heading=45.0,
                        target_pos=[[200.0, 200.0]], target_heading=[225.0], target_class=[7])
    s = core.move(s, jnp.zeros(2), params)
    probs, c, g = core.detect(jnp.full((core.num_step_draws(params),), 0.5), s, params)
    p = np.asarray(probs[0])
    assert p.sum() == pytest.approx(1.0, abs=1e-6)
    assert p[7] == pytest.approx(conf_by_hand(100 * math.sqrt(2), 0.0), abs=1e-5)
    # equal uniforms: the false classes share the rest equally
    np.testing.assert_allclose(np.delete(p, 7), (1 - p[7]) / 9, rtol=1e-5)


def test_noise_has_the_documented_spread():
    """c_noisy = clip(c + N(0, 0.1^2)): with c = 0.5 the clip never binds much."""
    s = core.make_state(P, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0 + 200.0, 250.0]], target_heading=[90.0])
    s = s._replace(target_heading=jnp.array([90.0, 0, 0, 0, 0]))
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    conf = jax.vmap(lambda k: core.step(k, s, jnp.zeros(2), P)[4]["confidence"][0])(keys)
    c0 = conf_by_hand(200, 90)
    assert float(jnp.mean(conf)) == pytest.approx(c0, abs=0.01)
    assert float(jnp.std(conf)) == pytest.approx(0.1, abs=0.01)


def test_out_of_fov_yields_no_observation():
    s = core.make_state(P, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0, 400.0],
                                    [400.0, 250.0 + 150 * math.tan(math.radians(14))],
                                    [400.0, 250.0 + 150 * math.tan(math.radians(16))]])
    _, info = stay_and_look(s)
    assert info["in_view"].tolist()[:3] == [False, True, False]
    assert info["confidence"][0] == 0.0


@pytest.mark.parametrize("heading", [0.0, 33.0, 90.0, 180.0, 271.0])
def test_target_under_robot_is_not_in_view_at_any_heading(heading):
    """semantics §3: a target closer than under_robot_eps is never in view, so a robot
    sitting on it cannot choose its viewing angle by turning in place."""
    s = core.make_state(P, robot_pos=[250.0, 250.0], robot_heading=heading,
                        target_pos=[[250.0, 250.0], [250.0 + 0.5 * P.under_robot_eps, 250.0]],
                        target_heading=[0.0, 0.0])
    obs, s2, r, _, info = core.step(jax.random.PRNGKey(0), s, jnp.zeros(2), P)
    assert np.all(np.isfinite(np.asarray(obs)))
    assert info["in_view"].tolist()[:2] == [False, False]
    assert int(s2.obs_count[0]) == 0 and float(r) == 0.0
    # turning in place on top of it changes nothing either
    _, s3, r3, _, info3 = core.step(jax.random.PRNGKey(1), s2, jnp.array([0.0, 1.0]), P)
    assert not info3["in_view"][0] and float(r3) == 0.0


def test_target_just_beyond_under_robot_eps_is_seen_by_its_bearing():
    """Outside the eps ball the ordinary rule holds: bearing within FOV/2."""
    d = 2.0 * P.under_robot_eps
    s = core.make_state(P.replace(noise_std=0.0), robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0 + d, 250.0], [250.0 - d, 250.0]],
                        target_heading=[180.0, 0.0])
    _, info = stay_and_look(s, P.replace(noise_std=0.0))
    assert info["in_view"].tolist()[:2] == [True, False]
    assert info["confidence"][0] == pytest.approx(conf_by_hand(d, 0.0), abs=1e-5)


# ------------------------------------------------------------------ entropy ---
def test_entropy_log_base_n():
    assert float(core.entropy(jnp.full((10,), 0.1), 10)) == pytest.approx(1.0, abs=1e-6)
    assert float(core.entropy(jnp.eye(10)[3], 10)) == 0.0
    p = jnp.array([0.5, 0.5, 0.0, 0.0])
    assert float(core.entropy(p, 4)) == pytest.approx(math.log(2) / math.log(4))


def test_reward_is_eq_4_4_with_running_means():
    """R = 10/M * sum(1 - Hbar_m); Hbar is the mean entropy over in-view steps, 1 if unseen."""
    params = P.replace(noise_std=0.0)
    s = core.make_state(params, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[300.0, 250.0], [250.0, 450.0]], target_heading=[180.0, 0.0],
                        budget=5)
    hs = []
    key = jax.random.PRNGKey(3)
    for _ in range(3):
        key, k = jax.random.split(key)
        u = core._uniform_draws(k, core.num_step_draws(params), False)[1]
        probs, _, _ = core.detect(u, core.move(s, jnp.zeros(2), params)._replace(
            budget=s.budget - 1), params)
        hs.append(float(core.entropy(probs[0], 10)))
        _, s, r, _, info = core.step_from_uniforms(u, s, jnp.zeros(2), params)
        hbar0 = np.mean(hs)
        assert float(info["mean_entropy"][0]) == pytest.approx(hbar0, abs=1e-5)
        assert float(info["mean_entropy"][1]) == 1.0  # never seen
        assert float(r) == pytest.approx(10 / 2 * ((1 - hbar0) + 0.0), abs=1e-4)
    assert int(s.obs_count[0]) == 3 and int(s.obs_count[1]) == 0


# ------------------------------------------------------------------- motion ---
def test_twist_drives_along_the_current_heading_then_turns():
    """semantics §2: twist (1, 1) from heading 0 drives 20 units along +x, then turns
    to 20 deg; the position does not depend on the turn of the same step."""
    s = core.make_state(P, robot_pos=[100.0, 100.0], robot_heading=0.0, target_pos=[[0.0, 0.0]])
    s1 = core.move(s, jnp.array([1.0, 1.0]), P)
    np.testing.assert_allclose(float(s1.robot_heading), 20.0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(s1.robot_pos), [120.0, 100.0], atol=1e-5)
    # the second step drives along the 20 deg heading the first one left
    s2 = core.move(s1, jnp.array([0.5, -1.0]), P)
    np.testing.assert_allclose(float(s2.robot_heading), 0.0, atol=1e-4)
    np.testing.assert_allclose(np.asarray(s2.robot_pos),
                               [120 + 10 * math.cos(math.radians(20)),
                                100 + 10 * math.sin(math.radians(20))], atol=1e-4)
    # backwards along heading 90, then turn right to 70
    s = core.make_state(P, robot_pos=[200.0, 200.0], robot_heading=90.0, target_pos=[[0.0, 0.0]])
    s = core.move(s, jnp.array([-1.0, -1.0]), P)
    np.testing.assert_allclose(np.asarray(s.robot_pos), [200.0, 180.0], atol=1e-4)
    np.testing.assert_allclose(float(s.robot_heading), 70.0, atol=1e-4)


def test_twist_clamps_at_the_edge_and_clips_the_action():
    s = core.make_state(P, robot_pos=[30.0, 470.0], robot_heading=135.0, target_pos=[[0.0, 0.0]])
    s = core.move(s, jnp.array([1.0, 0.0]), P)
    np.testing.assert_allclose(np.asarray(s.robot_pos), [25.0, 475.0])
    s = core.move(s, jnp.array([5.0, -3.0]), P)  # clipped to (1, -1)
    np.testing.assert_allclose(float(s.robot_heading), 115.0, atol=1e-4)


@pytest.mark.parametrize("a, dpos, dhead", [(0, (0, 0), 0), (1, (0, 0), -5), (2, (6, 0), 0),
                                            (3, (0, 0), 5), (4, (-6, 0), 0)])
def test_discrete_actions(a, dpos, dhead):
    params = P.replace(action="discrete")
    s = core.make_state(params, robot_pos=[200.0, 200.0], robot_heading=0.0,
                        target_pos=[[0.0, 0.0]])
    s2 = core.move(s, jnp.array(a), params)
    np.testing.assert_allclose(np.asarray(s2.robot_pos), [200 + dpos[0], 200 + dpos[1]], atol=1e-4)
    assert float(core.wrap_angle(s2.robot_heading - dhead)) == pytest.approx(0.0, abs=1e-4)


def test_episode_has_exactly_b_steps_and_truncates():
    key = jax.random.PRNGKey(5)
    obs, s = core.reset(key, P)
    b = int(s.budget)
    for t in range(b):
        obs, s, r, done, _ = STEP(jax.random.fold_in(key, t), s, jnp.array([0.3, 0.2]))
        assert bool(done) == (t == b - 1)
    assert int(s.budget) == 0


def test_spawn_distribution():
    """M = 1 + round(4U), B = 1 + round(399U): end values half as likely as inner ones."""
    keys = jax.random.split(jax.random.PRNGKey(0), 20000)
    _, s = jax.vmap(lambda k: core.reset(k, P))(keys)
    m = np.asarray(s.num_targets)
    freq = np.bincount(m, minlength=6)[1:] / len(m)
    np.testing.assert_allclose(freq, [0.125, 0.25, 0.25, 0.25, 0.125], atol=0.015)
    b = np.asarray(s.budget)
    assert b.min() >= 1 and b.max() <= 400 and abs(b.mean() - 200.5) < 3
    pos = np.asarray(s.target_pos)
    assert pos.min() >= 25 and pos.max() <= 475
    assert np.all((np.asarray(s.robot_heading) >= 0) & (np.asarray(s.robot_heading) < 360))


# -------------------------------------------------------------------- walls ---
def test_walls_block_sight_and_motion():
    params = P.replace(num_walls=1)
    wall = [[200.0, 200.0, 300.0, 300.0]]
    s = core.make_state(params, robot_pos=[100.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0], [400.0, 420.0]], walls=wall)
    _, info = stay_and_look(s, params)
    assert not info["in_view"][0]  # behind the wall
    s = core.make_state(params, robot_pos=[150.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0]], walls=wall)
    s = core.move(s, jnp.array([1.0, 0.0]), params)  # would end at x = 170 > 200 - 25 - ... overlap
    s = core.move(s, jnp.array([1.0, 0.0]), params)
    assert float(s.robot_pos[0]) <= 175.0 + 1e-4  # pushed back out along x


def test_reset_with_walls_spawns_outside_them():
    params = P.replace(num_walls=3)
    keys = jax.random.split(jax.random.PRNGKey(2), 200)
    _, s = jax.vmap(lambda k: core.reset(k, params))(keys)
    w = np.asarray(s.walls)
    assert w.shape == (200, 3, 4)
    size = w[..., 2:] - w[..., :2]
    assert size.min() >= 50 - 1e-3 and size.max() <= 200 + 1e-3
    inside = jax.vmap(lambda p, ww: core.inside_walls(p, ww, 0.0))(s.target_pos, s.walls)
    assert float(jnp.mean(inside)) < 0.01


# -------------------------------------------------------------- properties ---
state_strategy = st.fixed_dictionaries({
    "robot": st.tuples(st.floats(25, 475), st.floats(25, 475)),
    "heading": st.floats(0, 359.99),
    "targets": st.lists(st.tuples(st.floats(25, 475), st.floats(25, 475), st.floats(0, 359.99)),
                        min_size=1, max_size=5),
    "actions": st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=1, max_size=6),
    "seed": st.integers(0, 2**31 - 1),
})


@settings(max_examples=60, deadline=None)
@given(state_strategy)
def test_invariants_over_random_states_and_actions(x):
    s = core.make_state(P, robot_pos=x["robot"], robot_heading=x["heading"],
                        target_pos=[t[:2] for t in x["targets"]],
                        target_heading=[t[2] for t in x["targets"]], budget=50)
    key = jax.random.PRNGKey(x["seed"])
    m = len(x["targets"])
    for i, a in enumerate(x["actions"]):
        k = jax.random.fold_in(key, i)
        u = core._uniform_draws(k, core.num_step_draws(P), False)[1]
        moved = core.move(s, jnp.array(a), P)._replace(budget=s.budget - 1)
        probs, _, g = core.detect(u, moved, P)
        obs, s, r, done, info = STEP(k, s, jnp.array(a))
        pos = np.asarray(s.robot_pos)
        assert np.all(pos >= 25 - 1e-4) and np.all(pos <= 475 + 1e-4)
        p = np.asarray(probs)[:m]
        np.testing.assert_allclose(p.sum(-1), 1.0, atol=1e-5)
        assert p.min() >= 0 and p.max() <= 1 + 1e-6
        h = np.asarray(info["mean_entropy"])[:m]
        assert np.all((h >= -1e-6) & (h <= 1 + 1e-6))
        assert -1e-5 <= float(r) <= 10 + 1e-4
        outside = ~np.asarray(g.in_fov)[:m]
        assert not np.any(np.asarray(info["in_view"])[:m] & outside)
        assert np.all(np.asarray(info["confidence"])[:m][outside] == 0)
        assert np.all(np.isfinite(np.asarray(obs)))


# ------------------------------------------------------------------ params ---
@pytest.mark.parametrize("field, value, words", [
    ("fov", 0.0, "fov"), ("fov", 180.0, "(0, 180)"), ("fov", -5.0, "fov"),
    ("max_targets", 0, "[1, 64]"), ("max_budget", 0, "max_budget"), ("num_classes", 1, "[2, 1000]"),
    ("world_size", 40.0, "larger than the robot"), ("noise_std", -0.1, "noise_std"),
    ("num_walls", -1, "num_walls"), ("observation", "pixels", "relative"),
    ("action", "joystick", "continuous"), ("max_targets", 2.5, "integer"),
])
def test_bad_params_raise_naming_the_field(field, value, words):
    with pytest.raises(ParamError) as e:
        SimParams(**{field: value})
    assert field in str(e.value) and words in str(e.value)


BAD_PARAMS = [
    # (field, value, words in the message): each outside the range in SimParams' docstring
    ("world_size", 1e39, "1e+06"), ("world_size", 1e6 + 1, "1e+06"),
    ("world_size", float("nan"), "finite"), ("world_size", float("inf"), "finite"),
    ("robot_radius", 0.0, "> 0"), ("target_radius", -1.0, "> 0"),
    ("reward_scale", 1e39, "(0, 1e+06]"), ("reward_scale", 0.0, "(0, 1e+06]"),
    ("reward_scale", -1.0, "(0, 1e+06]"),
    ("discrete_move", -1.0, "[0, 500]"), ("discrete_move", 501.0, "[0, 500]"),
    ("discrete_move", float("inf"), "finite"),
    ("discrete_turn", -5.0, "[0, 180]"), ("discrete_turn", 181.0, "[0, 180]"),
    ("discrete_turn", float("nan"), "finite"),
    ("linear_step", 1e9, "[0, 500]"), ("linear_step", -1.0, "[0, 500]"),
    ("angular_step", 720.0, "[0, 180]"), ("angular_step", -1.0, "[0, 180]"),
    ("max_targets", 10**6, "[1, 64]"), ("max_targets", 65, "[1, 64]"),
    ("num_classes", 10**6, "[2, 1000]"), ("num_classes", 1001, "[2, 1000]"),
    ("num_walls", 10**6, "[0, 64]"), ("num_walls", 65, "[0, 64]"),
    ("max_budget", 10**6, "[1, 100000]"), ("max_budget", 100_001, "[1, 100000]"),
    ("max_budget", True, "integer"),
    ("under_robot_eps", 1e6, "(0, 25)"), ("under_robot_eps", 25.0, "(0, 25)"),
    ("under_robot_eps", 0.0, "(0, 25)"),
    ("class_names", 5, "distinct non-empty strings"),
    ("class_names", "abcdefghij", "distinct non-empty strings"),
    ("class_names", tuple(range(10)), "distinct non-empty strings"),
    ("class_names", ("a",) * 10, "duplicates"),
    ("class_names", ("",) + tuple("abcdefghi"), "distinct non-empty strings"),
    ("class_names", ("a", "b"), "num_classes=10"),
    ("noise_std", 1e39, "[0, 10]"), ("distance_falloff", -1.0, "[0, 50]"),
    ("distance_falloff", 1e39, "[0, 50]"), ("distance_weight", 1e39, "[0, 1e+06]"),
    ("orientation_weight", -1.0, "[0, 1e+06]"), ("reference_min_entropy", 1.0, "[0, 1)"),
    ("fov", float("nan"), "finite"), ("observation", 3, "relative"), ("action", None, "continuous"),
]


@pytest.mark.parametrize("field, value, words", BAD_PARAMS)
def test_bad_params_catalogue(field, value, words):
    with pytest.raises(ParamError) as e:
        SimParams(**{field: value})
    msg = str(e.value)
    assert f"SimParams.{field}=" in msg and words in msg, msg


def test_params_at_the_edges_of_their_ranges_are_accepted():
    for kw in (dict(world_size=1e6), dict(reward_scale=1e6), dict(max_targets=64),
               dict(num_classes=1000), dict(num_walls=64), dict(max_budget=100_000),
               dict(discrete_move=0.0, discrete_turn=0.0), dict(linear_step=500.0),
               dict(angular_step=180.0), dict(under_robot_eps=24.9),
               dict(num_classes=2, class_names=["x", "y"])):
        p = SimParams(**kw)
        assert hash(p) == hash(SimParams.from_dict(p.to_dict()))


def test_walls_that_cannot_fit():
    with pytest.raises(ParamError, match="wall_max_size"):
        SimParams(num_walls=2, wall_max_size=600.0)
    with pytest.raises(ParamError, match="wall_max_size"):
        SimParams(num_walls=2, wall_min_size=100.0, wall_max_size=50.0)
    with pytest.raises(ParamError, match="unknown SimParams field"):
        P.replace(fvo=3)


def test_class_names_default_and_generated():
    assert P.class_names[0] == "apple" and P.class_names[-1] == "coffee-mug"
    assert SimParams(num_classes=3).class_names == ("class-0", "class-1", "class-2")
    with pytest.raises(ParamError, match="class_names"):
        SimParams(num_classes=3, class_names=("a", "b"))


def test_same_key_same_episode():
    def rollout(seed):
        key = jax.random.PRNGKey(seed)
        key, obs, s = core.reset_stream(key, P)
        out = [obs]
        for _ in range(20):
            key, obs, s, r, d, _ = core.step_stream(key, s, jnp.array([0.5, 0.1]), P)
            out.append(obs)
        return np.stack(out)

    np.testing.assert_array_equal(rollout(4), rollout(4))
    assert not np.array_equal(rollout(4), rollout(5))


@pytest.mark.parametrize(("max_resets", "walls", "seeds"),
                         [(None, 0, 0), (1, 0, 0), (None, 2, 0), (2, 0, 3)])
def test_step_autoreset_batch_is_vmap_of_step_autoreset(max_resets, walls, seeds):
    # short budgets, so that many episodes end at once: max_resets=1 or 2 takes
    # several rounds of resets on most steps, the default one; seeds > 0 puts it
    # under a further vmap (the trainers' seeds), where lanes need different rounds
    p = SimParams(max_budget=6, num_walls=walls)
    n = 64
    shape = (seeds, n) if seeds else (n,)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(seeds * n or n)).reshape(shape + (2,))
    reset = jax.vmap(lambda k: core.reset_stream(k, p))
    ref = jax.vmap(lambda k, s, a: core.step_autoreset(k, s, a, p))
    new = lambda k, s, a: core.step_autoreset_batch(k, s, a, p, max_resets)  # noqa: E731
    if seeds:
        reset, ref, new = jax.vmap(reset), jax.vmap(ref), jax.vmap(new)
    k1, _, s1 = reset(keys)
    k2, s2 = k1, s1
    ref, new = jax.jit(ref), jax.jit(new)
    ended = 0
    for t in range(20):
        a = jax.random.uniform(jax.random.PRNGKey(100 + t), shape + (2,), minval=-1, maxval=1)
        k1, o1, s1, r1, d1, i1 = ref(k1, s1, a)
        k2, o2, s2, r2, d2, i2 = new(k2, s2, a)
        ended += int(d1.sum())
        for x, y in zip(jax.tree.leaves((k1, o1, s1, r1, d1, i1)),
                        jax.tree.leaves((k2, o2, s2, r2, d2, i2)), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert ended > (seeds or 1) * n  # episodes did end, several per step
