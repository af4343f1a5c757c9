"""Beyond the thesis's world (docs/scenarios.md): solid targets, unknown targets and
scenario files, as options of the one core, and the baselines under them."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from reload.evaluate import evaluate
from reload.sim import core, scenarios
from reload.sim.observations import observation_format
from reload.sim.params import ParamError, SimParams, parse_options

GAP = 50.0  # robot_radius + target_radius


def _stepper(params):
    """A jitted core step for ``params`` (one compile per test, not one per call)."""
    return jax.jit(lambda k, s, a: core.step(k, s, a, params))


def _random_rollout(params, episodes, steps, seed=0):
    """Every state of ``episodes`` episodes of uniform random twists (no budget end)."""

    def one(key):
        k0, k1 = jax.random.split(key)
        _, s = core.reset(k0, params)

        def body(s, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (2,), minval=-1.0, maxval=1.0)
            _, s2, *_ = core.step(ks, s, a, params)
            return s2, (s2.robot_pos, s2.target_known)

        _, (pos, known) = jax.lax.scan(body, s, jax.random.split(k1, steps))
        return s, pos, known

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    return jax.jit(jax.vmap(one))(keys)


# ---------------------------------------------------------------- solid ---
@pytest.mark.parametrize("walls", [0, 3])
def test_solid_targets_never_overlap_the_robot_under_random_actions(walls):
    p = SimParams(solid_targets=True, num_walls=walls)
    first, pos, _ = _random_rollout(p, 64, 150)
    tp = np.asarray(first.target_pos)  # targets never move
    mask = np.arange(p.max_targets)[None] < np.asarray(first.num_targets)[:, None]
    starts = np.linalg.norm(np.asarray(first.robot_pos)[:, None] - tp, axis=-1)
    assert np.all(np.where(mask, starts, np.inf) >= GAP - 1e-3)
    d = np.linalg.norm(np.asarray(pos)[:, :, None, :] - tp[:, None], axis=-1)  # (E, S, T)
    d = np.where(mask[:, None], d, np.inf)
    assert d.min() >= GAP - 1e-3
    assert d.min() < GAP + 1.0  # the robot did run into targets: the push was exercised
    p_lo, p_hi = np.asarray(pos).min(), np.asarray(pos).max()
    assert p.lo <= p_lo and p_hi <= p.hi


def test_solid_target_stops_the_robot_at_contact_and_stays_in_view():
    p = SimParams(solid_targets=True)
    for params, end in ((p, 150.0), (SimParams(), 260.0)):  # without: through and past it
        s = core.make_state(params, robot_pos=[100.0, 100.0], robot_heading=0.0,
                            target_pos=[[200.0, 100.0]], budget=20)
        drive = jax.jit(lambda s, params=params: jax.lax.fori_loop(  # 160 units straight at it
            0, 8, lambda i, s: core.step(jax.random.PRNGKey(i), s, jnp.array([1.0, 0.0]),
                                         params)[1], s))
        s = drive(s)
        np.testing.assert_allclose(np.asarray(s.robot_pos), [end, 100.0], atol=1e-3)
        if params.solid_targets:
            assert bool(core.geometry(s, p).in_fov[0])


def test_a_pinch_between_targets_refuses_the_move():
    p = SimParams(solid_targets=True)
    # two targets 90 apart: the gap between their keep-out discs is closed
    s = core.make_state(p, robot_pos=[200.0, 125.0], robot_heading=270.0,
                        target_pos=[[155.0, 100.0], [245.0, 100.0]], budget=10)
    _, s2, *_ = core.step(jax.random.PRNGKey(0), s, jnp.array([1.0, 0.5]), p)
    np.testing.assert_array_equal(np.asarray(s2.robot_pos), [200.0, 125.0])  # stays put
    assert float(s2.robot_heading) == pytest.approx(280.0)  # but the turn happens


# -------------------------------------------------------------- unknown ---
def _slots(obs, p):
    t = p.max_targets
    return np.asarray(obs[2:2 + t]), np.asarray(obs[2 + t:2 + 2 * t]), np.asarray(
        obs[2 + 2 * t:2 + 3 * t])


def test_unknown_slot_reads_as_absent_until_seen_then_stays_known():
    p = SimParams(known_targets=False, max_targets=3)
    fmt = observation_format(p)
    # target 0 straight ahead (known at once), target 1 behind the robot
    s = core.make_state(p, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0], [100.0, 250.0]], budget=50)
    assert s.target_known.tolist() == [True, False, False]
    obs = core.observe(s, p)
    dx, dy, h = _slots(obs, p)
    assert obs[1] == 2  # M is still given
    assert dx[1] == dy[1] == h[1] == 0.0 and dx[2] == dy[2] == h[2] == 0.0  # exactly absent
    assert fmt.decode(obs, p).mask.tolist() == [True, False, False]
    known_over_time = []
    step = _stepper(p)
    for i in range(18):  # turn left 20 degrees a step: target 1 comes into view at 180
        obs, s, *_ = step(jax.random.PRNGKey(i), s, jnp.array([0.0, 1.0]))
        known_over_time.append(bool(s.target_known[1]))
    first = known_over_time.index(True)
    assert all(known_over_time[first:])  # once known, it stays known (the robot turned on)
    mask = fmt.decode(obs, p).mask
    assert mask.tolist() == [True, True, False]
    dx, dy, _ = _slots(obs, p)
    assert dx[1] != 0.0 or dy[1] != 0.0
    # the known-targets default shows both from the start
    s0 = core.make_state(SimParams(max_targets=3), robot_pos=[250.0, 250.0], robot_heading=0.0,
                         target_pos=[[400.0, 250.0], [100.0, 250.0]], budget=50)
    assert observation_format("relative").decode(core.observe(s0, SimParams(max_targets=3)),
                                                 SimParams(max_targets=3)).mask.tolist() == [
        True, True, False]


def test_a_wall_keeps_a_target_in_the_cone_unknown():
    p = SimParams(known_targets=False, num_walls=1)
    s = core.make_state(p, robot_pos=[100.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0]], walls=[[200.0, 200.0, 250.0, 300.0]],
                        budget=10)
    obs, s, *_ = core.step(jax.random.PRNGKey(0), s, jnp.array([0.0, 0.0]), p)
    assert not bool(s.target_known[0])
    assert not bool(observation_format(p).decode(obs, p).mask[0])


def test_unknown_targets_change_no_reward_and_every_format_masks_them():
    base = SimParams()
    _, _, known = _random_rollout(base.replace(known_targets=False), 8, 60, seed=3)
    known = np.asarray(known).astype(int)
    assert np.all(np.diff(known, axis=1) >= 0) and known.any()  # never forgotten
    s = core.make_state(base, robot_pos=[250.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0], [100.0, 250.0]], budget=5)
    for fmt in ("relative", "absolute", "relative+counts"):
        pu = base.replace(observation=fmt, known_targets=False)
        su = core.make_state(pu, robot_pos=[250.0, 250.0], robot_heading=0.0,
                             target_pos=[[400.0, 250.0], [100.0, 250.0]], budget=5)
        ou, ok = core.observe(su, pu), core.observe(s, base.replace(observation=fmt))
        empty = core.observe(core.make_state(base, robot_pos=[250.0, 250.0], robot_heading=0.0,
                                             target_pos=[[400.0, 250.0]], budget=5),
                             base.replace(observation=fmt))
        # target 1 (behind) reads exactly as if it were absent, but M stays 2
        np.testing.assert_array_equal(np.delete(ou, 1), np.delete(empty, 1))
        assert ou[1] == 2 and not np.array_equal(ou, ok)
        assert observation_format(pu).decode(ou, pu).mask.tolist() == [True, False] + [False] * 3
    rk = evaluate("random", 16, seed=1, params=base, batch_size=16)
    ru = evaluate("random", 16, seed=1, params=base.replace(known_targets=False), batch_size=16)
    np.testing.assert_array_equal(rk.episode_return, ru.episode_return)


def test_state_constructors_fill_target_known():
    p = SimParams(known_targets=False)
    _, s = core.reset(jax.random.PRNGKey(0), p)
    assert s.target_known.shape == (p.max_targets,) and s.target_known.dtype == jnp.bool_
    _, s = core.reset(jax.random.PRNGKey(0), SimParams())
    assert bool(jnp.all(s.target_known))
    import gymnasium as gym

    import reload.envs  # noqa: F401

    env = gym.make("reload/SimpleSim-v0", known_targets=False, solid_targets=True)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, 0.3], np.float32))
    st = env.unwrapped.state
    assert st.target_known.shape == (5,)
    m = int(st.num_targets)
    assert np.linalg.norm(st.target_pos[:m] - st.robot_pos, axis=-1).min() >= GAP - 1e-3


def test_option_values_are_checked():
    with pytest.raises(ParamError, match="solid_targets"):
        SimParams(solid_targets="yes")
    assert parse_options(["known_targets=false", "solid_targets=1"]) == {
        "known_targets": False, "solid_targets": True}
    with pytest.raises(ParamError, match="known_targets='maybe'"):
        parse_options(["known_targets=maybe"])


# ------------------------------------------------------------- baselines ---
def test_handcrafted_explores_and_finds_every_target():
    # open world: the first spin reveals every target (unlimited range)
    # (every episode whose budget outlasts that spin, 23 steps)
    p = SimParams(known_targets=False, min_budget=30)
    r = evaluate("handcrafted", 16, seed=0, params=p, batch_size=16)
    mask = np.arange(p.max_targets)[None] < r.num_targets[:, None]
    assert np.all(r.obs_count[mask] > 0)
    # two rooms: three targets behind the dividing wall, found through the door
    p = scenarios.scenario_params("two-rooms", known_targets=False)
    r = evaluate("handcrafted", 1, seed=0, params=p, batch_size=1)
    assert np.all(r.obs_count[0, :4] > 0)


def test_handcrafted_stops_at_contact_with_solid_targets():
    from reload.policies import get_policy

    p = SimParams(solid_targets=True)
    pol = get_policy("handcrafted")
    s = core.make_state(p, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[300.0, 100.0]], budget=40)

    def body(c, i):
        obs, s, carry = c
        a, carry = pol.act(None, obs, carry, s, p)
        obs, s, _, _, info = core.step(jax.random.PRNGKey(i), s, a, p)
        return (obs, s, carry), (info["in_view"][0], a[0])

    (_, s, _), (seen, v) = jax.jit(lambda c: jax.lax.scan(body, c, jnp.arange(40)))(
        (core.observe(s, p), s, pol.init(p)))
    assert float(s.robot_pos[0]) == pytest.approx(250.0, abs=1.0)  # at contact
    assert bool(jnp.all(seen)) and float(v[-1]) == 0.0  # looking all along, not pushing


# ------------------------------------------------------------- scenarios ---
def test_builtin_scenarios_load_and_run():
    names = scenarios.builtin_names()
    assert {"cluttered-room", "corridor", "open-field", "two-rooms"} <= set(names)
    for name in names:
        s = scenarios.load_scenario(name)
        p = scenarios.scenario_params(name, solid_targets=True, known_targets=False)
        _, st = core.reset(jax.random.PRNGKey(0), p)
        _, st2, *_ = core.step(jax.random.PRNGKey(1), st, jnp.array([1.0, 0.5]), p)
        assert int(st2.time) == 1
        assert int(st.num_targets) == len(s.targets) and int(st.budget) == s.budget
        np.testing.assert_allclose(np.asarray(st.robot_pos), s.robot[:2])
        np.testing.assert_allclose(np.asarray(st.walls[:len(s.walls)]), np.asarray(
            s.walls, np.float32).reshape(-1, 4))
    # a list: each episode draws one of them
    p = scenarios.scenario_params(names)
    budgets = jax.jit(jax.vmap(lambda k: core.reset(k, p)[1].budget))(
        jax.random.split(jax.random.PRNGKey(0), 24))
    seen = set(np.asarray(budgets).tolist())
    assert seen == {scenarios.load_scenario(n).budget for n in names}


def test_scenario_round_trip(tmp_path):
    s = scenarios.load_scenario("corridor")
    path = tmp_path / "copy.yaml"
    path.write_text(scenarios.dump_scenario(s))
    back = scenarios.load_scenario(path)
    assert back == s.__class__(**{**s.__dict__, "source": str(path)})


def _bad(tmp_path, text):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    return f


GOOD = yaml.safe_load("""
budget: 100
robot: {x: 50, y: 50, heading: 0}
targets: [{x: 300, y: 300, facing: 90, class: cat}]
walls: [[100, 100, 200, 200]]
""")


@pytest.mark.parametrize("change, key, problem", [
    ({"budget": "lots"}, "budget", "expected an integer"),
    ({"robot": {"x": 50, "y": 50}}, "robot", r"missing key\(s\) \['heading'\]"),
    ({"targets": [{"x": 300, "y": 300, "facing": 0, "class": "cat", "size": 3}]},
     r"targets\[0\]", r"unknown key\(s\) \['size'\]"),
    ({"targets": [{"x": 900, "y": 300, "facing": 0, "class": "cat"}]}, r"targets\[0\]\.x",
     "outside"),
    ({"targets": [{"x": 150, "y": 150, "facing": 0, "class": "cat"}]}, r"targets\[0\]",
     r"inside walls\[0\]"),
    ({"walls": [[200, 100, 100, 200]]}, r"walls\[0\]", "xmin < xmax"),
    ({"targets": []}, "targets", "non-empty list"),
    ({"colour": "red"}, "top level", r"unknown key\(s\) \['colour'\]"),
])
def test_scenario_errors_name_the_file_key_and_problem(tmp_path, change, key, problem):
    f = _bad(tmp_path, yaml.safe_dump({**GOOD, **change}))
    with pytest.raises(scenarios.ScenarioError, match=f"scenario {f}: {key}: .*{problem}"):
        scenarios.load_scenario(f)


def test_scenario_errors_that_depend_on_the_simulator(tmp_path):
    f = _bad(tmp_path, yaml.safe_dump({**GOOD, "targets": [
        {"x": 80, "y": 50, "facing": 0, "class": "unicorn"}]}))
    with pytest.raises(scenarios.ScenarioError, match=r"targets\[0\]\.class: unknown class "
                       "'unicorn'"):
        scenarios.scenario_params(str(f))
    f2 = tmp_path / "close.yaml"
    f2.write_text(yaml.safe_dump({**GOOD, "targets": [
        {"x": 80, "y": 50, "facing": 0, "class": "cat"}]}))
    scenarios.scenario_params(str(f2))  # fine while targets are not solid
    with pytest.raises(scenarios.ScenarioError, match=f"scenario {f2}: robot: the start is "
                       "30.0 units from targets\\[0\\]; with solid_targets"):
        scenarios.scenario_params(str(f2), solid_targets=True)
    f3 = _bad(tmp_path, "budget: [1,\n")
    with pytest.raises(scenarios.ScenarioError, match=r"not valid YAML \(line"):
        scenarios.load_scenario(f3)
    with pytest.raises(scenarios.ScenarioError, match="not a built-in scenario.*corridor"):
        scenarios.load_scenario("no-such-scenario")
    with pytest.raises(ParamError, match="no-such-scenario"):
        SimParams(generator="scenario:no-such-scenario")


def test_cli_scenario_errors_are_one_line(tmp_path):
    from reload.cli import _register_all, app

    _register_all()
    f = _bad(tmp_path, yaml.safe_dump({**GOOD, "budget": 0}))
    for cmd in (["evaluate", "-p", "random", "--episodes", "1"], ["record", str(tmp_path / "x.gif"),
                                                                   "-p", "random"]):
        res = CliRunner().invoke(app, [*cmd, "--scenario", str(f)])
        assert res.exit_code == 2, res.output
        assert "--scenario: scenario" in res.output and "budget" in res.output


def test_renderer_greys_unknown_targets_and_rings_solid_ones():
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from reload.render.renderer import SimRenderer

    def frame(params):
        s = core.make_state(params, robot_pos=[250.0, 250.0], robot_heading=0.0,
                            target_pos=[[100.0, 250.0]], target_class=[4], budget=10)
        r = SimRenderer(params, mode="rgb_array")
        img = r.draw(s)
        px = r.world_to_px(100.0, 250.0)  # the target's centre
        r.close()
        return img, (round(px[0]), round(px[1]))

    plain, (cx, cy) = frame(SimParams())
    unknown, _ = frame(SimParams(known_targets=False))
    solid, _ = frame(SimParams(solid_targets=True))
    window = (slice(cy - 20, cy + 20), slice(cx - 20, cx + 20))
    u = unknown[window].astype(int)
    assert np.abs(u[..., 0] - u[..., 2]).mean() < np.abs(
        plain[window].astype(int)[..., 0] - plain[window].astype(int)[..., 2]).mean()
    assert not np.array_equal(plain, solid)  # the keep-out circle and the solid rim
