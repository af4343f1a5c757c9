"""Evaluation harness, metrics, baselines (issue 3)."""

from __future__ import annotations

import filecmp
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import reload  # noqa: F401
from reload.cli import _register_all, app
from reload.evaluate import parse_env_options, run_evaluation
from reload.evaluate.harness import EpisodeResults, PolicyError, evaluate
from reload.evaluate.io import load_results
from reload.evaluate.metrics import (
    in_view_fraction,
    iqm,
    observation_share,
    paired_comparison,
    return_stats,
)
from reload.policies import CallablePolicy, HandcraftedPolicy, Policy, get_policy
from reload.policies.handcrafted import handcrafted_decide
from reload.sim import core
from reload.sim.params import ParamError, SimParams

P = SimParams()


def fake_results(returns, budgets, ms, counts, policy="x", seed=0):
    e = len(returns)
    counts = np.array(counts)
    return EpisodeResults(
        policy=policy, seed=seed, params=P, episode=np.arange(e), num_targets=np.array(ms),
        budget=np.array(budgets), episode_return=np.array(returns, float),
        max_available=10 * (1 - 0.1717) * np.array(budgets, float), obs_count=counts,
        final_entropy=np.zeros(counts.shape, np.float32))


# ------------------------------------------------------------------ metrics ---
def test_return_stats_by_hand():
    s = return_stats(np.array([10.0, 20.0, 30.0, 40.0]), np.array([50.0, 50.0, 50.0, 50.0]))
    assert s["mean"] == 25.0
    assert s["std"] == pytest.approx(math.sqrt(125.0))
    assert s["pct_max"] == pytest.approx(50.0)
    assert s["iqm"] == pytest.approx(25.0)  # mean of the middle two
    assert s["ci95"][0] <= 25.0 <= s["ci95"][1]
    assert 10.0 <= s["ci95"][0] and s["ci95"][1] <= 40.0


def test_iqm_discards_the_tails():
    x = np.array([0.0, 1, 2, 3, 4, 5, 6, 1000])
    assert iqm(x) == pytest.approx(np.mean([2, 3, 4, 5]))


def test_pct_max_is_a_ratio_of_means():
    # thesis: % of max = mean return / mean(10 * (1 - 0.1717) * B)
    r = fake_results([100.0, 300.0], [10, 30], [1, 1], [[1, 0, 0, 0, 0], [2, 0, 0, 0, 0]])
    s = return_stats(r.episode_return, r.max_available)
    assert s["pct_max"] == pytest.approx(100 * 200 / (8.283 * 20), rel=1e-6)


def test_in_view_fraction_and_observation_share_by_hand():
    r = fake_results([1.0, 1.0], [10, 20], [2, 3],
                     [[5, 5, 0, 0, 0], [10, 0, 5, 0, 0]])
    f = in_view_fraction(r)
    np.testing.assert_allclose(f[0, :2], [0.5, 0.5])
    np.testing.assert_allclose(f[1, :3], [0.5, 0.0, 0.25])
    assert np.isnan(f[0, 2]) and np.isnan(f[1, 3])
    s = observation_share(r)
    np.testing.assert_allclose(s[0, :2], [0.5, 0.5])
    np.testing.assert_allclose(s[1, :3], [2 / 3, 0.0, 1 / 3])
    none = fake_results([0.0], [10], [2], [[0, 0, 0, 0, 0]])
    assert np.all(np.isnan(observation_share(none)))


def test_paired_comparison_by_hand_and_mismatch():
    a = fake_results([10.0, 20.0, 30.0], [10, 10, 10], [1, 1, 1], np.zeros((3, 5), int), "a")
    b = fake_results([5.0, 20.0, 40.0], [10, 10, 10], [1, 1, 1], np.zeros((3, 5), int), "b")
    c = paired_comparison(a, b)
    assert c["mean_difference"] == pytest.approx((5 + 0 - 10) / 3)
    assert c["a_wins"] == pytest.approx(1 / 3) and c["ties"] == pytest.approx(1 / 3)
    other = fake_results([1.0, 2.0, 3.0], [10, 10, 10], [1, 1, 1], np.zeros((3, 5), int), "c",
                         seed=1)
    with pytest.raises(ValueError, match="same episodes"):
        paired_comparison(a, other)


# ------------------------------------------------------------------ harness ---
def test_same_seed_gives_byte_identical_results(tmp_path):
    for d in ("a", "b"):
        run_evaluation(["handcrafted", "random"], episodes=40, seed=3, out_dir=tmp_path / d)
    for pol in ("handcrafted", "random"):
        assert filecmp.cmp(tmp_path / "a" / pol / "episodes.csv",
                           tmp_path / "b" / pol / "episodes.csv", shallow=False)
    back = load_results(tmp_path / "a" / "handcrafted")
    assert back.policy == "handcrafted" and back.num_episodes == 40


class RecordFirstObs(Policy):
    """Stays put; used to read the first observation each episode gives."""

    name = "first-obs"

    def act(self, key, obs, carry, state, params):
        return jnp.zeros(2), carry


def test_policies_see_the_same_episodes():
    a = evaluate("handcrafted", 30, seed=9)
    b = evaluate("random", 30, seed=9)
    c = evaluate(RecordFirstObs(), 30, seed=9)
    for x in (b, c):
        np.testing.assert_array_equal(a.budget, x.budget)
        np.testing.assert_array_equal(a.num_targets, x.num_targets)
    d = evaluate("handcrafted", 30, seed=10)
    assert not np.array_equal(a.budget, d.budget)


def test_first_observations_agree_across_policies():
    seen = {}

    def grab(name):
        def fn(obs):
            seen.setdefault(name, obs.copy())
            return np.zeros((obs.shape[0], 2), np.float32)
        return CallablePolicy(fn, name=name)

    evaluate(grab("p1"), 8, seed=4)
    evaluate(grab("p2"), 8, seed=4)
    np.testing.assert_array_equal(seen["p1"], seen["p2"])


def test_callable_policy_matches_jitted_policy():
    """A NumPy callable and a jitted policy that act alike score alike."""
    a = evaluate(RecordFirstObs(), 10, seed=2)
    b = evaluate(CallablePolicy(lambda o: np.zeros((o.shape[0], 2), np.float32), "np-stay"),
                 10, seed=2)
    np.testing.assert_allclose(a.episode_return, b.episode_return, rtol=1e-5)


def test_handcrafted_within_three_points_of_the_thesis():
    r = evaluate("handcrafted", 1000, seed=0)
    pct = 100 * r.episode_return.mean() / r.max_available.mean()
    assert abs(pct - 54.75) <= 3.0


# --------------------------------------------------------------- bad input ---
class NaNPolicy(Policy):
    name = "nan-policy"

    def act(self, key, obs, carry, state, params):
        bad = jnp.where(state.time >= 4, jnp.nan, 0.0)
        return jnp.stack([bad, 0.0]), carry


class WrongShape(Policy):
    name = "wrong-shape"

    def act(self, key, obs, carry, state, params):
        return jnp.zeros(3), carry


def test_bad_policies_fail_naming_policy_and_step():
    with pytest.raises(PolicyError, match=r"nan-policy.*step 5"):
        evaluate(NaNPolicy(), 5, seed=0)
    with pytest.raises(PolicyError, match=r"wrong-shape.*shape \(3,\)"):
        evaluate(WrongShape(), 5, seed=0)
    inf = CallablePolicy(lambda o: np.full((o.shape[0], 2), np.inf), name="inf-fn")
    with pytest.raises(PolicyError, match=r"inf-fn.*step 1"):
        evaluate(inf, 3, seed=0)
    shape = CallablePolicy(lambda o: np.zeros((o.shape[0], 3)), name="fn3")
    with pytest.raises(PolicyError, match=r"fn3.*shape"):
        evaluate(shape, 3, seed=0)


def test_unknown_policy_and_env_option_list_valid_ones():
    with pytest.raises(ValueError, match="handcrafted"):
        get_policy("no-such-policy")
    with pytest.raises(ParamError, match="max_targets"):
        parse_env_options(["max_targts=3"])
    assert parse_env_options(["fov=45", "max_targets=3"]) == {"fov": 45.0, "max_targets": 3}


def test_cli_evaluate(tmp_path):
    _register_all()
    runner = CliRunner()
    res = runner.invoke(app, ["evaluate", "--policy", "handcrafted", "--policy", "random",
                              "--episodes", "20", "--seed", "1", "--quiet",
                              "--env-option", "max_targets=3", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "handcrafted" in res.output and "% of max" in res.output
    assert (tmp_path / "handcrafted" / "episodes.csv").is_file()
    assert (tmp_path / "comparison.json").is_file()
    back = load_results(tmp_path / "random")
    assert back.params.max_targets == 3 and back.num_targets.max() <= 3
    res = runner.invoke(app, ["evaluate", "--policy", "nope", "--episodes", "2", "--quiet"])
    assert res.exit_code == 2 and "valid names" in res.output
    res = runner.invoke(app, ["evaluate", "-e", "fov=500", "--episodes", "2", "--quiet"])
    assert res.exit_code == 2 and "fov" in res.output


# --------------------------------------------------- hand-crafted decisions ---
def decide(state, carry, params=P):
    obs = core.observe(state, params)
    v, w, carry = handcrafted_decide(obs, carry, params)
    return float(v), float(w), carry


def test_handcrafted_picks_nearest_and_turns_before_driving():
    s = core.make_state(P, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[400.0, 100.0], [100.0, 200.0], [300.0, 300.0]], budget=90)
    carry = HandcraftedPolicy().init(P)
    v, w, carry = decide(s, carry)
    assert int(carry.current) == 1  # nearest: 100 away, straight to the left (90 deg)
    assert int(carry.time_per_target) == 30  # floor(90 / 3)
    assert v == 0.0 and w == pytest.approx(1.0)  # turns first: e = 90 > 20 -> w clipped to 1
    s = s._replace(robot_heading=jnp.array(80.0))
    v, w, carry = decide(s, carry)
    assert v == 0.0 and w == pytest.approx(0.5, abs=1e-4)  # e = 10 -> w = 10 / 20
    s = s._replace(robot_heading=jnp.array(90.0))
    v, w, carry = decide(s, carry)
    assert w == 0.0 and v == pytest.approx(1.0)  # facing it, 100 away -> drive at full speed
    s = s._replace(robot_pos=jnp.array([100.0, 170.0]))
    v, w, _ = decide(s, carry)
    assert v == pytest.approx(30 / 20 if 30 / 20 < 1 else 1.0)
    s = s._replace(robot_pos=jnp.array([100.0, 185.0]))
    v, w, _ = decide(s, carry)
    assert v == 0.0 and w == 0.0  # within 20: stays and looks


def test_handcrafted_switches_after_floor_b_over_m_steps():
    s = core.make_state(P, robot_pos=[100.0, 100.0], robot_heading=90.0,
                        target_pos=[[100.0, 110.0], [400.0, 400.0]], budget=9)
    pol = HandcraftedPolicy()
    carry = pol.init(P)
    currents = []
    for _ in range(9):
        _, _, carry = decide(s, carry)
        currents.append(int(carry.current))
        s = s._replace(budget=s.budget - 1)
    # floor(9 / 2) = 4: the count restarts at 1 and the target changes once it exceeds 4
    assert currents == [0, 0, 0, 0, 0, 1, 1, 1, 1]


def test_handcrafted_stays_when_all_targets_visited():
    s = core.make_state(P, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[300.0, 100.0]], budget=2)
    carry = HandcraftedPolicy().init(P)
    # floor(2/1) = 2: counts 1, 2, 3 on it; at the 4th decision 3 > 2 removes it
    for _ in range(4):
        v, w, carry = decide(s, carry)
    assert int(carry.current) == -1 and v == 0.0 and w == 0.0


def test_handcrafted_on_absolute_and_discrete_formats():
    for params in (P.replace(observation="absolute"), P.replace(action="discrete")):
        r = evaluate("handcrafted", 50, seed=1, params=params)
        assert r.episode_return.mean() > 0
    disc = evaluate("random", 20, seed=1, params=P.replace(action="discrete"))
    assert np.all(np.isfinite(disc.episode_return))


def test_jit_policy_gives_actions_inside_the_space():
    pol = HandcraftedPolicy()
    key = jax.random.PRNGKey(0)
    obs, s = core.reset(key, P)
    carry = pol.init(P)
    for t in range(50):
        a, carry = pol.act(key, obs, carry, s, P)
        assert np.all(np.abs(np.asarray(a)) <= 1.0)
        obs, s, _, _, _ = core.step(jax.random.fold_in(key, t), s, a, P)
