"""The information-aware planner and the oracle."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reload.evaluate.harness import evaluate
from reload.policies import get_policy
from reload.policies.oracle import OraclePolicy
from reload.policies.planner import PlannerPolicy, approach, decide, looks
from reload.policies.planner.approach import approach_cost, approach_table, solve_approach_table
from reload.policies.planner.belief import init_carry, update_memory
from reload.policies.planner.goal import choose_goal
from reload.policies.planner.looks import look_values
from reload.policies.planner.moves import candidates, predict
from reload.policies.planner.order import plan_order
from reload.policies.planner.tables import (
    FACING_BINS,
    PlanConfig,
    entropy_tables,
    lookup_da,
    permutations,
)
from reload.sim import core
from reload.sim.params import SimParams

P = SimParams()


def test_registered_names():
    assert isinstance(get_policy("planner"), PlannerPolicy)
    oracle = get_policy("oracle")
    assert isinstance(oracle, OraclePolicy) and oracle.uses_state
    assert not get_policy("planner").uses_state


def test_expected_entropy_model_matches_the_simulator():
    """The planner's entropy table agrees with Monte Carlo draws of the detector."""
    tab = entropy_tables(P)
    key = jax.random.PRNGKey(3)
    for d, alpha in [(2.0, 0.0), (2.0, 180.0), (100.0, 90.0), (400.0, 30.0)]:
        # a target at distance d, seen at viewing angle alpha
        st_ = core.make_state(P, robot_pos=[250.0 - d / 2, 250.0], robot_heading=0.0,
                              target_pos=[[250.0 + d / 2, 250.0]],
                              target_heading=[180.0 - alpha])
        n = 4000
        u = jax.random.uniform(jax.random.fold_in(key, int(d)), (n, core.num_step_draws(P)),
                               minval=1e-7, maxval=1 - 1e-7)
        probs = jax.vmap(lambda uu, s_=st_: core.detect(uu, s_, P)[0][0])(u)
        h = np.asarray(core.entropy(probs, P.num_classes))
        want = float(lookup_da(tab.h_da, jnp.array(d), jnp.array(alpha)))
        assert abs(h.mean() - want) < 0.01, (d, alpha, h.mean(), want)


def _order(first, arrive):
    arr = np.asarray(arrive)
    idx = [i for i in np.argsort(arr) if np.isfinite(arr[i])]
    assert idx[0] == int(first)
    return idx


def test_visiting_order_is_the_exact_optimum_not_nearest_first():
    """One target 60 units behind the robot, four in a row 80..140 units ahead.
    Nearest-first goes back first; the documented order (the permutation that
    maximises sum_k (R - t_k)(1 - h)) takes the row ahead first, then turns back."""
    robot = np.array([200.0, 250.0])
    targets = [[140.0, 250.0], [280.0, 250.0], [300.0, 250.0], [320.0, 250.0], [340.0, 250.0]]
    s = core.make_state(P, robot_pos=robot, robot_heading=0.0, target_pos=targets, budget=300)
    obs = core.observe(s, P)
    from reload.policies.base import view

    o = view(obs, P)
    h = float(entropy_tables(P).h_dist[0])
    first, arrive, _ = plan_order(o.dx, o.dy, o.mask, 300.0, h, P)
    assert _order(first, arrive) == [1, 2, 3, 4, 0]
    # the policy itself heads for the same first target
    pol = PlannerPolicy()
    _, carry = jax.jit(lambda o, c, s_: pol.act(None, o, c, s_, P))(obs, pol.init(P), s)
    assert int(carry.goal) == 1
    # with a budget too short for the row and the way back, the target behind
    # is left out of the plan
    first, arrive, _ = plan_order(o.dx, o.dy, o.mask, 12.0, h, P)
    assert int(first) == 1


def test_order_search_beyond_seven_slots_is_exact_for_up_to_three_targets_to_visit():
    """Past 7 slots the order search enumerates 3-target prefixes and completes
    them greedily, so with at most 3 targets still to visit it is still exact:
    the same plan as the exact search over just those targets."""
    rng = np.random.default_rng(3)
    p3, p10 = SimParams(max_targets=3), SimParams(max_targets=10)
    assert permutations(10).shape == (720, 3)
    assert permutations(7).shape == (5040, 7)
    h = float(entropy_tables(P).h_dist[1])
    for _ in range(5):
        dx, dy = rng.uniform(-200, 200, 3), rng.uniform(-200, 200, 3)
        first3, arr3, rate3 = plan_order(jnp.asarray(dx), jnp.asarray(dy),
                                               jnp.ones(3, bool), 150.0, h, p3)
        # the same 3 targets in slots 6, 2 and 9 of 10; the other slots hold
        # targets already visited, which the order must skip
        slots = np.array([6, 2, 9])
        dx10, dy10 = rng.uniform(-200, 200, 10), rng.uniform(-200, 200, 10)
        dx10[slots], dy10[slots] = dx, dy
        todo = np.zeros(10, bool)
        todo[slots] = True
        first10, arr10, rate10 = plan_order(jnp.asarray(dx10), jnp.asarray(dy10),
                                                  jnp.asarray(todo), 150.0, h, p10)
        assert int(first10) == slots[int(first3)]
        np.testing.assert_allclose(np.asarray(arr10)[slots], np.asarray(arr3), rtol=1e-6)
        assert np.isinf(np.asarray(arr10)[~todo]).all()
        assert float(rate10) == pytest.approx(float(rate3))


def test_order_search_beyond_seven_slots_visits_every_target_once():
    """With 10 targets to visit, the chosen order reaches each once, at distinct
    arrival steps, and its first target is the one reached first."""
    rng = np.random.default_rng(4)
    p10 = SimParams(max_targets=10)
    h = float(entropy_tables(p10).h_dist[1])
    dx, dy = rng.uniform(-250, 250, 10), rng.uniform(-250, 250, 10)
    first, arr, _ = plan_order(jnp.asarray(dx), jnp.asarray(dy), jnp.ones(10, bool),
                                     10_000.0, h, p10)
    arr = np.asarray(arr)
    assert np.isfinite(arr).all() and len(set(arr.tolist())) == 10
    assert int(first) == int(np.argmin(arr))


def _rollout(policy, state, steps, params=P, seed=0):
    act = jax.jit(lambda o, c, s: policy.act(None, o, c, s, params))
    stp = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    obs, carry = core.observe(state, params), policy.init(params)
    key = jax.random.PRNGKey(seed)
    hist = []
    for t in range(steps):
        a, carry = act(obs, carry, state)
        obs, state, r, done, info = stp(jax.random.fold_in(key, t), state, a)
        g = core.geometry(state, params)
        hist.append((np.asarray(a), np.asarray(info["in_view"]), np.asarray(g.distance),
                     int(getattr(carry, "goal", -1))))
    return hist, state


def test_far_targets_stay_out_of_view_until_close():
    """Target 0 lies dead ahead, 300 units away; target 1 beyond it, 12 degrees
    off the same line: both are in the FOV at the start, and driving straight
    at target 0 (the hand-crafted policy) would see both from afar on every
    step. The planner approaches target 0 with both out of the FOV: its first
    look at target 0 is from close range, and target 1 is not seen before."""
    s = core.make_state(P, robot_pos=[100.0, 250.0], robot_heading=0.0,
                        target_pos=[[400.0, 250.0], [470.0, 330.0]], budget=300)
    g = core.geometry(s, P)
    assert bool(g.in_fov[0]) and bool(g.in_fov[1])
    hist, final = _rollout(PlannerPolicy(), s, 40)
    first_seen = [next((t for t, h in enumerate(hist) if h[1][k]), None) for k in range(2)]
    assert first_seen[0] is not None, "target 0 never observed"
    t0 = first_seen[0]
    assert hist[t0][2][0] < PlanConfig().close_dist, "the first look is not from close range"
    assert first_seen[1] is None or first_seen[1] >= t0
    # and the trip took about the straight-line time (300 units at 20 a step)
    assert t0 <= 20
    assert float(core.mean_entropy(final)[0]) < 0.45
    # the hand-crafted policy, on the same state, looks at target 0 from afar
    from reload.policies.handcrafted import HandcraftedPolicy

    hist_h, _ = _rollout(HandcraftedPolicy(), s, 5)
    assert hist_h[0][1][0] and hist_h[0][2][0] > 250.0


def test_a_target_just_behind_the_robot_is_looked_at_soon():
    """The robot starts 3 units in front of a target with its back to it: no
    turning in place on top of it can help (a target under the robot is not in
    view), so the planner turns or moves off and looks within a few steps."""
    s = core.make_state(P, robot_pos=[253.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0, 250.0]], target_heading=[0.0], budget=80)
    hist, final = _rollout(PlannerPolicy(), s, 20)
    looks = [t for t, h in enumerate(hist) if h[1][0]]
    assert looks and looks[0] <= 10
    assert all(hist[t][2][0] >= P.under_robot_eps for t in looks)
    assert float(core.mean_entropy(final)[0]) < 0.4


@pytest.mark.parametrize("facing", [0.0, 130.0, 250.0])
def test_front_looks_from_inferred_and_known_facings(facing):
    """A lone target 150 units ahead. The planner cannot read its facing and
    infers it from the entropies of its looks: its mean entropy ends below
    that of looks from random sides at close range. The oracle, told the
    facing, ends looking from within 30 deg of the target's front."""
    s = core.make_state(P, robot_pos=[100.0, 250.0], robot_heading=0.0,
                        target_pos=[[250.0, 250.0]], target_heading=[facing], budget=200)
    h_avg = float(entropy_tables(P).h_dist[1])
    _, final = _rollout(PlannerPolicy(), s, 80, seed=1)
    assert float(core.mean_entropy(final)[0]) < h_avg
    _, final = _rollout(OraclePolicy(), s, 80, seed=1)
    assert float(core.geometry(final, P).alpha[0]) <= 30.0
    assert float(core.mean_entropy(final)[0]) < h_avg


def test_approach_table_prices_looks_and_steps():
    """In front of the target, facing it, 3 units away: the look is right now
    (cost = look_weight * E[H](3, 0)); behind it, the table prefers going round
    (cost below the price of the look from behind), and every cost is at least
    the price of the best look."""
    cfg = PlanConfig()
    table = approach_table(P, cfg.look_weight)
    tab = entropy_tables(P)
    best = cfg.look_weight * float(tab.h_da[0, 0])
    assert float(table.min()) >= best - 1e-3
    # robot at r=3 behind (phi=180), the target straight ahead (psi=0)
    behind = float(approach_cost(table, jnp.array(3.0), jnp.array(180.0),
                                       jnp.array(-90.0), P))
    look_behind = cfg.look_weight * float(lookup_da(tab.h_da, jnp.array(3.0),
                                                          jnp.array(180.0)))
    assert behind < look_behind
    far = float(approach_cost(table, jnp.array(150.0), jnp.array(0.0),
                                    jnp.array(-30.0), P))
    near = float(approach_cost(table, jnp.array(40.0), jnp.array(0.0),
                                     jnp.array(-30.0), P))
    assert far > near + 4.0  # about one step per 20 units


def _collect_actions(policy, params, n_eps=8, seed=5):
    """Actions of a batched rollout over whole episodes (every step)."""

    def one(key):
        k0, k1 = jax.random.split(key)
        k, obs, s = core.reset_stream(k0, params)

        def body(c, t):
            k, obs, s, carry = c
            a, carry2 = policy.act(jax.random.fold_in(k1, t), obs, carry, s, params)
            k, obs2, s2, _, _, _ = core.step_stream(k, s, a, params)
            return (k, obs2, s2, carry2), a

        _, acts = jax.lax.scan(body, (k, obs, s, policy.init(params)),
                               jnp.arange(params.max_budget))
        return acts

    keys = jax.random.split(jax.random.PRNGKey(seed), n_eps)
    return np.asarray(jax.jit(jax.vmap(one))(keys))


@pytest.mark.parametrize("name", ["planner", "oracle"])
def test_actions_inside_the_action_space_over_rollouts(name):
    pol = get_policy(name)
    small = P.replace(max_budget=100)
    acts = _collect_actions(pol, small)
    assert acts.shape[-1] == 2 and np.all(np.isfinite(acts))
    assert np.all(acts >= -1.0) and np.all(acts <= 1.0)
    disc = small.replace(action="discrete")
    da = _collect_actions(pol, disc)
    assert np.issubdtype(da.dtype, np.integer) and da.ndim == 2
    assert np.all((da >= 0) & (da <= 4))


_obs_strategy = st.tuples(
    st.integers(1, 400),  # budget
    st.integers(1, 5),  # M
    st.lists(st.floats(-700, 700, allow_nan=False), min_size=10, max_size=10),
    st.lists(st.floats(0, 1, allow_nan=False), min_size=5, max_size=5),
    st.integers(-1, 4),  # goal
    st.floats(0, 360, allow_nan=False),  # robot heading
)


@pytest.fixture(scope="module")
def jitted_acts():
    out = {}
    for name in ("planner", "oracle"):
        pol = get_policy(name)
        out[name] = jax.jit(lambda o, c, s, pol=pol: pol.act(None, o, c, s, P))
    return out


@settings(max_examples=40, deadline=None)
@given(_obs_strategy)
def test_actions_inside_the_action_space_at_arbitrary_observations(jitted_acts, case):
    budget, m, offs, ent, goal, heading = case
    mask = np.arange(5) < m
    dx = np.where(mask, offs[:5], 0.0)
    dy = np.where(mask, offs[5:], 0.0)
    h = np.where(mask, ent, 0.0)
    obs = jnp.asarray(np.concatenate([[budget, m], dx, dy, h]), jnp.float32)
    s = core.make_state(P, robot_pos=[250.0, 250.0], robot_heading=heading,
                        target_pos=np.stack([dx, dy], 1)[:m] + 250.0, budget=budget)
    carry = init_carry(P)._replace(started=jnp.array(True),
                                         goal=jnp.array(min(goal, m - 1), jnp.int32))
    for name, act in jitted_acts.items():
        a, _ = act(obs, carry, s)
        a = np.asarray(a)
        assert a.shape == (2,) and np.all(np.isfinite(a)), name
        assert np.all(np.abs(a) <= 1.0), name


def test_oracle_bounds_the_planner_on_paired_episodes():
    """Same worlds, same detector noise stream: the oracle's mean return is at
    least the planner's (200 episodes, seed 7)."""
    small = P.replace(max_budget=200)
    plan = evaluate("planner", 200, seed=7, params=small)
    orac = evaluate("oracle", 200, seed=7, params=small)
    assert np.array_equal(plan.num_targets, orac.num_targets)
    assert orac.episode_return.mean() >= plan.episode_return.mean()
    # and the planner beats the hand-crafted baseline on the same episodes
    hand = evaluate("handcrafted", 200, seed=7, params=small)
    assert plan.episode_return.mean() > hand.episode_return.mean()


def test_approach_tables_are_cached_once_for_params_that_do_not_change_them(tmp_path,
                                                                           monkeypatch):
    """The table depends on motion and sensing only: a budget or a number of
    targets reuses the cached file, which holds the solved table exactly."""
    monkeypatch.setenv("RELOAD_CACHE_DIR", str(tmp_path))
    approach._approach_table.cache_clear()
    base = P.replace(action="discrete")
    a = approach_table(base.replace(max_budget=50), 20.0)
    files = list(tmp_path.glob("approach-*.npy"))
    assert len(files) == 1
    approach._approach_table.cache_clear()
    b = approach_table(base.replace(max_targets=3), 20.0)
    assert list(tmp_path.glob("approach-*.npy")) == files
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, solve_approach_table(base, 20.0))
    approach._approach_table.cache_clear()


def test_batched_look_values_are_the_dense_ones_to_the_bit(monkeypatch):
    """Under vmap the planner computes the expected entropy of only the looks that
    count, reproducing the dense computation's rounding and summation order
    (:func:`reload.policies.planner.looks._look_entropy_fn`). On the decisions of real
    episodes, its look values, and so its decisions, are the dense ones to the bit on
    an AVX2-only CPU, where the emulation was matched (a JAX/XLA upgrade that changes
    how the dense sum is compiled fails here). On other CPUs the look values agree to
    the bound of :data:`LOOK_VALUE_ATOL` and the decisions exactly."""
    from reload.policies.base import view
    from reload.sim.rollout import episode_keys, step_alive

    cfg = PlanConfig()
    n = 64
    ek, _ = episode_keys(0, 0, n)
    key, obs, state = jax.vmap(lambda k: core.reset_stream(k, P))(ek)
    carry = jax.vmap(lambda _: init_carry(P))(jnp.arange(n))
    act = jax.jit(jax.vmap(lambda o, c: decide.act(o, c, P, cfg)))
    stp = jax.jit(jax.vmap(lambda k, o, s, a: step_alive(k, o, s, a, P)))
    batches = []
    for t in range(60):
        if t % 12 == 5:
            batches.append((obs, carry))
        a, carry = act(obs, carry)
        key, obs, state, *_ = stp(key, obs, state, a)

    def look_values_and_decision(o, c):
        v = view(o, P)
        mem = update_memory(v, c, P, cfg, True)
        goal = choose_goal(v, c, mem, P, cfg)
        s, tau = candidates(P, cfg)
        pred = predict(v, s, tau, c.heading, P)
        return (look_values(v, mem, goal, pred, P, cfg, c.stall >= 1),
                decide.decide(o, c, P, cfg))

    def run():
        looks._look_entropy_fn.cache_clear()
        f = jax.jit(jax.vmap(look_values_and_decision))
        return [jax.device_get(f(o, c)) for o, c in batches]

    sparse = run()
    monkeypatch.setattr(looks, "SPARSE_SHARES", (10**9,))  # capacity 1: always dense
    dense = run()
    monkeypatch.undo()
    looks._look_entropy_fn.cache_clear()
    for (look_s, decision_s), (look_d, decision_d) in zip(sparse, dense, strict=True):
        if _MATCHED_CPU:
            np.testing.assert_array_equal(np.asarray(look_s), np.asarray(look_d))
        else:  # not the CPU the emulated rounding was matched on: within the bound only
            np.testing.assert_allclose(np.asarray(look_s), np.asarray(look_d), rtol=0,
                                       atol=LOOK_VALUE_ATOL)
        # the decision (a move of the candidate grid, its discrete index, the carry
        # that follows from it) is an argmax over candidates' scores: an integer
        # outcome, which could change only where two candidates' scores lie within
        # 2 * LOOK_VALUE_ATOL (1.4e-2 entropy-steps) of each other. On issue #32's
        # AVX-512 machine all 320 were the dense ones (7 look values were off, by at
        # most 1.46e-5 relative, and no decision), so they stay exact everywhere
        for x, y in zip(jax.tree.leaves(decision_s), jax.tree.leaves(decision_d), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# How far the sparse look values may be from the dense ones on a CPU where the dense
# sum compiles to another order than the one emulated (U = 2**-24, float32):
# - a look's expected entropy sums K = FACING_BINS products h_k w_k of one sign
#   (h_k <= 1, sum_k w_k = 1), each h_k a bilinear interpolation (4 products, 3
#   sums, fused or not): either order is within (K - 1 + 3) U of the exact sum, so
#   the two are within 2 (K + 2) U of each other;
# - everything after it is the same compiled code in both runs (only the
#   lax.switch's branch differs), so that difference propagates with
#   look_values' derivative, at most the budget B in size (v = B (Hbar - new mean),
#   new mean = (n Hbar + h) / (n + 1)), and each of its ~6 later roundings may fall
#   otherwise, U of values of at most B each;
# - a candidate's value sums the T targets' values.
# So |sparse - dense| <= T B (2 (K + 2) + 6) U: 6.9e-3 entropy-steps for B = 400,
# T = 5, K = 24; the values themselves run to hundreds, and an indexing mistake
# (another lane's posterior, another target) moves them by far more.
LOOK_VALUE_ATOL = (P.max_targets * P.max_budget * (2 * (FACING_BINS + 2) + 6)
                   * 2.0**-24)


def _matched_cpu() -> bool:
    """Whether this CPU is the kind the sparse path's rounding was matched on: x86-64
    with AVX2 and FMA but no AVX-512 (XLA's CPU code for the dense sum is vectorised
    by the widest vector instructions it finds, so its summation order is pinned per
    CPU feature set)."""
    try:
        flags = next((line.split(":", 1)[1].split() for line in
                      Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("flags")), [])
    except OSError:
        return False
    return "avx2" in flags and "fma" in flags and "avx512f" not in flags


_MATCHED_CPU = _matched_cpu()
