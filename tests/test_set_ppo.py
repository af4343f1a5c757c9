"""PPO over target sets (``ppo-set``) and with memory (``ppo-rnn``): training, resume,
checkpoints, and what the network promises (any number of targets, any order)."""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reload.evaluate import evaluate
from reload.policies import get_policy, networks
from reload.sim import core
from reload.sim.params import SimParams
from reload.train import ConfigError, train

TINY = {"train": {"chunk_steps": 256, "eval_every": 1, "eval_episodes": 4},
        "ppo": {"num_envs": 8, "num_steps": 16, "num_minibatches": 2, "num_epochs": 2,
                "hidden": 16}}


def curves(path):
    with open(path, newline="") as f:
        return {(r["seed"], int(r["step"])): r["eval_return"] for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def set_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("set")
    return train("ppo-set", 512, seeds=2, config=TINY, out_dir=out, progress=False)


def test_ppo_set_trains_and_its_checkpoint_is_a_policy(set_run):
    assert set_run.backend == "jax" and set_run.observation == "relative+counts"
    assert set(curves(set_run.curves_csv)) == {(s, t) for s in ("0", "1") for t in (0, 256, 512)}
    pol = get_policy(str(set_run.best_checkpoint))
    assert pol.network["kind"] == "set" and not pol.recurrent
    r = evaluate(pol, 4, seed=0, batch_size=4)
    assert r.params.observation == "relative+counts" and np.all(np.isfinite(r.episode_return))


def test_set_network_ignores_the_order_of_targets_and_acts_with_more_of_them(set_run):
    pol = get_policy(str(set_run.best_checkpoint))
    p5 = SimParams(observation="relative+counts")
    s = core.make_state(p5, robot_pos=[250.0, 250.0], robot_heading=30.0, budget=200,
                        target_pos=[[300.0, 260.0], [100.0, 400.0], [420.0, 90.0]])
    obs = core.observe(s, p5)
    a, _ = pol.act(jax.random.PRNGKey(0), obs, pol.init(p5), s, p5)
    order = [2, 0, 1]
    s2 = s._replace(target_pos=s.target_pos.at[:3].set(s.target_pos[jnp.array(order)]))
    a2, _ = pol.act(jax.random.PRNGKey(0), core.observe(s2, p5), pol.init(p5), s2, p5)
    np.testing.assert_allclose(a, a2, atol=1e-5)
    # the same network reads 10 slots; the 3 targets give the same action
    p10 = p5.replace(max_targets=10)
    s10 = core.make_state(p10, robot_pos=[250.0, 250.0], robot_heading=30.0, budget=200,
                          target_pos=np.asarray(s.target_pos[:3]))
    a10, _ = pol.act(jax.random.PRNGKey(0), core.observe(s10, p10), pol.init(p10), s10, p10)
    np.testing.assert_allclose(a, a10, atol=1e-5)
    far = evaluate(pol, 4, seed=0, batch_size=4, params=SimParams(
        max_targets=10, min_targets=6, max_budget=800, min_budget=401))
    assert far.num_targets.min() >= 6 and far.budget.min() >= 401


def test_ppo_rnn_resume_equals_an_uninterrupted_run(tmp_path):
    whole = train("ppo-rnn", 512, seeds=1, config=TINY, out_dir=tmp_path / "a", progress=False)
    train("ppo-rnn", 256, seeds=1, config=TINY, out_dir=tmp_path / "b", progress=False)
    resumed = train("ppo-rnn", 512, seeds=1, config=TINY, out_dir=tmp_path / "b",
                    progress=False, resume=True)
    assert curves(whole.curves_csv) == curves(resumed.curves_csv)
    pol = get_policy(str(resumed.best_checkpoint))
    assert pol.recurrent and resumed.observation == "relative"
    # the memory is the policy's carry: it changes as the episode goes on
    p = SimParams()
    obs, s = core.reset(jax.random.PRNGKey(1), p)
    h0 = pol.init(p)
    _, h1 = pol.act(jax.random.PRNGKey(0), obs, h0, s, p)
    assert h1.shape == h0.shape and not np.allclose(h0, h1)


def test_ppo_set_resets_only_ended_envs_to_the_bit(tmp_path, monkeypatch):
    # ppo-set steps its envs with core.step_autoreset_batch, under the vmap over its 2
    # seeds (the flattening rule); with vmap(step_autoreset) the run is the same to the bit
    from reload.ckpt import read_file

    def run(name):
        train("ppo-set", 512, seeds=2, config=TINY, out_dir=tmp_path / name, progress=False,
              env_options={"max_budget": 6})
        return jax.tree.leaves(read_file(tmp_path / name / "state.ckpt")[1])

    fast = run("fast")
    monkeypatch.setattr(core, "step_autoreset_batch", lambda k, s, a, p, prob_sum=True: jax.vmap(
        lambda kk, ss, aa: core.step_autoreset(kk, ss, aa, p, prob_sum))(k, s, a))
    plain = run("plain")
    assert len(fast) == len(plain) > 0
    for x, y in zip(fast, plain, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_bad_set_configs_are_refused_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match="ppo.hiden"):
        train("ppo-set", 256, config={"ppo": {"hiden": 3}}, out_dir=tmp_path / "a",
              progress=False)
    with pytest.raises(ConfigError, match="num_minibatches"):
        train("ppo-set", 256, config={"ppo": {"num_envs": 6, "num_minibatches": 4}},
              out_dir=tmp_path / "b", progress=False)
    with pytest.raises(ConfigError, match="sb3"):
        train("ppo-rnn", 256, backend="sb3", out_dir=tmp_path / "c", progress=False)


def test_a_set_checkpoint_with_the_wrong_shapes_is_refused(set_run, tmp_path):
    from reload.ckpt import CheckpointError, read_file, save_policy

    meta, net = read_file(set_run.best_checkpoint)
    meta = dict(meta, network=dict(meta["network"], hidden=32))
    save_policy(tmp_path / "bad.ckpt", net, meta)
    with pytest.raises(CheckpointError, match="does not match its description"):
        get_policy(str(tmp_path / "bad.ckpt"))
    assert networks.initial_carry(meta["network"]).shape == (32,)


def test_search_over_a_set_network_acts_in_the_harness(set_run):
    from reload.policies.search import SearchPolicy, candidate_twists

    pol = get_policy(str(set_run.best_checkpoint))
    assert pol.meta["reward_std"] > 0
    search = SearchPolicy(pol, num_simulations=2)
    assert search.uses_state and search.name.endswith("+search2")
    r = evaluate(search, 2, seed=0, batch_size=2)
    assert np.all(np.isfinite(r.episode_return)) and np.all(r.episode_return >= 0)
    assert candidate_twists().shape == (15, 2)
    with pytest.raises(ValueError, match="num_simulations"):
        SearchPolicy(pol, num_simulations=1)
    # averaging the model's detector draws and root Gumbel noise are options
    avg = SearchPolicy(pol, num_simulations=2, model_samples=3, gumbel_scale=1.0)
    r = evaluate(avg, 2, seed=0, batch_size=2)
    assert np.all(np.isfinite(r.episode_return)) and np.all(r.episode_return >= 0)
    with pytest.raises(ValueError, match="model_samples"):
        SearchPolicy(pol, model_samples=0)
    with pytest.raises(ValueError, match="gumbel_scale"):
        SearchPolicy(pol, gumbel_scale=-1.0)


def _small_state(params, seed=0):
    env_key = jax.random.PRNGKey(seed)
    _, obs, state = core.reset_stream(env_key, params)
    return obs, state


def test_option_search_follows_its_best_option_and_keeps_the_planners_memory(set_run):
    """The option chosen at a decision is the argmax of the simulated means, it is kept
    between decisions, and the planner's integrated heading follows the turns taken
    whichever option acts."""
    from reload.policies.search import NETWORK, PLANNER, OptionSearchPolicy

    pol = get_policy(str(set_run.best_checkpoint))
    search = OptionSearchPolicy(pol, samples=3, interval=4, horizon=6)
    params = search.params_override(SimParams(max_budget=40, min_budget=40))
    obs, state = _small_state(params)
    heading0 = float(state.robot_heading)
    carry = search.init(params)
    act = jax.jit(lambda k, o, c, s: search.act(k, o, c, s, params))
    step = jax.jit(lambda k, s, a: core.step(k, s, a, params))
    # each compiled once for the three decisions (eagerly, the simulations took 10 s a call)
    plan_act = jax.jit(lambda o, c: _plan_act(o, c, params, search))
    option_values = jax.jit(lambda k, o, s, c, ll: search.option_values(k, o, s, c, ll, params))
    options = []
    for t in range(12):
        key = jax.random.PRNGKey(100 + t)
        action, new = act(key, obs, carry, state)
        options.append(int(new.option))
        if t % 4 == 0:  # a decision: the option of higher mean simulated value
            _, plan = plan_act(obs, carry.plan)
            values = option_values(key, obs, state, carry.plan, plan.facing_ll)
            assert values.shape == (2, 3) and np.all(np.isfinite(values))
            assert options[-1] == int(np.argmax(np.asarray(values).mean(axis=1)))
        else:
            assert options[-1] == options[-2]
        obs, state, *_ = step(jax.random.PRNGKey(t), state, action)
        carry = new
        turned = float(np.mod(state.robot_heading - heading0, 360.0))
        assert abs((float(carry.plan.heading) - turned + 180.0) % 360.0 - 180.0) < 1e-3
    assert set(options) <= {NETWORK, PLANNER} and int(carry.time) == 12
    # the tiny network loses every comparison; made to win, it acts, and the planner's
    # heading still follows the turns it takes
    search.option_values = lambda *a: jnp.array([[1.0], [0.0]])
    act = jax.jit(lambda k, o, c, s: search.act(k, o, c, s, params))
    carry = carry._replace(time=jnp.zeros((), jnp.int32))
    for t in range(6):
        action, carry = act(jax.random.PRNGKey(t), obs, carry, state)
        assert int(carry.option) == NETWORK
        np.testing.assert_allclose(action, pol.act(None, obs, (), state, params)[0], atol=1e-6)
        obs, state, *_ = step(jax.random.PRNGKey(50 + t), state, action)
        turned = float(np.mod(state.robot_heading - heading0, 360.0))
        assert abs((float(carry.plan.heading) - turned + 180.0) % 360.0 - 180.0) < 1e-3
        assert int(carry.plan.goal) == -1
    # an ended episode (the harness keeps its memory, its step count on a multiple of
    # the interval) does not decide again
    ended = carry._replace(time=jnp.array(8, jnp.int32), option=jnp.array(PLANNER, jnp.int32))
    _, kept = act(jax.random.PRNGKey(9), obs, ended, state._replace(budget=jnp.int32(0)))
    assert int(kept.option) == PLANNER
    _, live = act(jax.random.PRNGKey(9), obs, ended, state)
    assert int(live.option) == NETWORK


def _plan_act(obs, plan, params, search):
    from reload.policies.planner.decide import act as plan_act

    return plan_act(obs, plan, params, search.planner.config)


def test_option_search_batched_chooses_as_each_episode_alone(set_run):
    """The custom batching rule (the simulations once for the batch) chooses what the
    unbatched search chooses for each lane, and leaves lanes that do not decide alone."""
    from reload.policies.search import OptionSearchPolicy

    pol = get_policy(str(set_run.best_checkpoint))
    search = OptionSearchPolicy(pol, samples=2)
    params = search.params_override(SimParams(max_budget=30, min_budget=10))
    lanes = [_small_state(params, seed) for seed in range(4)]
    obs = jnp.stack([o for o, _ in lanes])
    state = jax.tree.map(lambda *x: jnp.stack(x), *[s for _, s in lanes])
    plan = jax.vmap(lambda _: search.init(params).plan)(jnp.arange(4))
    ll = jax.random.normal(jax.random.PRNGKey(1), plan.facing_ll.shape)
    keys = jax.random.split(jax.random.PRNGKey(2), 4)
    decide = jnp.array([True, True, False, True])
    old = jnp.array([1, 0, 1, 0], jnp.int32)
    choose = search._choose_fn(params)
    batched = jax.jit(jax.vmap(choose))(decide, keys, obs, state, plan, ll, old)
    one = jax.jit(choose)
    alone = [int(one(decide[i], keys[i], obs[i], jax.tree.map(lambda x, i=i: x[i], state),
                     jax.tree.map(lambda x, i=i: x[i], plan), ll[i], old[i])) for i in range(4)]
    assert [int(b) for b in batched] == alone and alone[2] == 1


def test_option_search_draws_facings_from_the_planners_posterior(set_run):
    from reload.policies.search import OptionSearchPolicy

    search = OptionSearchPolicy(get_policy(str(set_run.best_checkpoint)), samples=64)
    params = search.params_override(SimParams())
    _, state = _small_state(params)
    state = state._replace(robot_heading=jnp.float32(100.0))
    plan = search.init(params).plan._replace(heading=jnp.float32(30.0))
    ll = jnp.full(plan.facing_ll.shape, -1e9).at[:, 3].set(0.0)  # all weight on bin 3: 45 deg
    f = np.asarray(search.sample_facings(jax.random.PRNGKey(0), state, plan, ll))
    assert f.shape == (64, params.max_targets)
    assert np.all(np.abs(f - (45.0 - 30.0 + 100.0)) <= 7.5) and f.std() > 1.0


def test_option_search_in_the_harness_and_its_refusals(set_run):
    from reload.policies.search import OptionSearchPolicy

    pol = get_policy(str(set_run.best_checkpoint))
    search = OptionSearchPolicy(pol, samples=2, interval=5)
    assert search.uses_state and search.name.endswith("+planner-search2-i5")
    r = evaluate(search, 3, seed=0, params=SimParams(max_budget=25), batch_size=3)
    assert np.all(np.isfinite(r.episode_return)) and np.all(r.episode_return >= 0)
    for kw, match in (({"samples": 0}, "samples=0"), ({"interval": 0}, "interval=0"),
                      ({"horizon": 0}, "horizon=0")):
        with pytest.raises(ValueError, match=match):
            OptionSearchPolicy(pol, **kw)
    with pytest.raises(ValueError, match="without walls"):
        search.params_override(SimParams(num_walls=2))
    with pytest.raises(ValueError, match="known_targets"):
        search.params_override(SimParams(known_targets=False))


# --------------------------------------------------------------- a mix of worlds
MIX = [{}, {"solid_targets": True, "num_walls": 2}, {"known_targets": False}]


def _mix_runner(worlds, num_envs=12, init_params=None):
    from reload.train.config import EnvConfig, load_config
    from reload.train.ppo_set import SetPPO

    cfg = load_config("ppo-set", overrides={**TINY, "ppo": {**TINY["ppo"],
                                                           "num_envs": num_envs}})
    return SetPPO("ppo-set", cfg, EnvConfig.from_config(cfg),
                  SimParams(observation="relative+counts"), 512, worlds=worlds,
                  init_params=init_params)


def test_a_mix_of_worlds_steps_each_group_of_envs_in_its_own_world():
    r = _mix_runner(MIX)
    assert r.groups == [(0, 4), (4, 8), (8, 12)]
    assert [w.solid_targets for w in r.worlds] == [False, True, False]
    assert not r.sim.known_targets  # the network skips the empty slots of unknown targets
    ts = r.chunk(r.init_state([0]))
    plain, solid, unknown = ts.env_state
    # each group's state has its world's shapes and rules
    assert plain.walls.shape[-2] == 0 and solid.walls.shape[-2] == 2
    assert plain.target_known.all() and solid.target_known.all()
    in_use = np.arange(5)[None, None, :] < np.asarray(unknown.num_targets)[..., None]
    assert not np.asarray(unknown.target_known)[in_use].all()  # some targets not yet seen
    sim_solid = r.worlds[1]
    gap = np.linalg.norm(np.asarray(solid.target_pos) - np.asarray(solid.robot_pos)[:, :, None],
                         axis=-1)
    used = np.arange(5)[None, None, :] < np.asarray(solid.num_targets)[..., None]
    assert gap[used].min() >= sim_solid.robot_radius + sim_solid.target_radius - 1e-3
    # the training evaluation: each world's episodes, in the order of the worlds
    rets = np.asarray(r.evaluate(ts))
    assert rets.shape == (1, 3 * TINY["train"]["eval_episodes"])
    alone = _mix_runner([{"known_targets": False}])
    np.testing.assert_allclose(np.asarray(alone.evaluate(ts))[0], rets[0, 8:], rtol=1e-5)


def test_worlds_that_change_what_the_network_reads_are_refused_naming_the_world():
    from reload.train.ppo_set import mix_worlds, parse_world

    sim = SimParams(observation="relative+counts")
    with pytest.raises(ConfigError, match=r"world 2 \(max_targets=3\).*network reads"):
        mix_worlds(sim, [{}, {"max_targets": 3}])
    with pytest.raises(ConfigError, match=r"world 1 \(walls=2\).*unknown SimParams"):
        mix_worlds(sim, [{"walls": 2}])
    assert parse_world("plain") == {}
    assert parse_world("solid_targets=true,num_walls=2") == {"solid_targets": True,
                                                             "num_walls": 2}
    with pytest.raises(ConfigError, match="--world 'solid'"):
        parse_world("solid")
    with pytest.raises(ConfigError, match="at least 3 envs"):
        _mix_runner(MIX, num_envs=2)


def test_init_starts_a_run_from_a_checkpoint_and_refuses_another_network(set_run, tmp_path):
    from reload.ckpt import read_file

    meta, arrays = read_file(set_run.best_checkpoint)
    # the run's step-0 evaluation is the checkpoint's own (same network, same episodes)
    ft = train("ppo-set", 256, config=TINY, out_dir=tmp_path / "ft", progress=False,
               init=set_run.best_checkpoint)
    first = float(curves(ft.curves_csv)[("0", 0)])
    assert first == pytest.approx(meta["eval_return"], rel=1e-4)
    ck, _ = read_file(ft.best_checkpoint)
    assert ck["init"] == str(set_run.best_checkpoint)
    with pytest.raises(ConfigError, match="'ppo-set' checkpoint; this run trains ppo-rnn"):
        train("ppo-rnn", 256, config=TINY, out_dir=tmp_path / "a", progress=False,
              init=set_run.best_checkpoint)
    with pytest.raises(ConfigError, match="its network .* differs"):
        train("ppo-set", 256, out_dir=tmp_path / "b", progress=False,
              init=set_run.best_checkpoint)  # the packaged config: hidden 64, not 16
    with pytest.raises(ConfigError, match="a training state"):
        train("ppo-set", 256, config=TINY, out_dir=tmp_path / "c", progress=False,
              init=tmp_path / "ft" / "state.ckpt")
    with pytest.raises(ConfigError, match="not ppo with rejax"):
        train("ppo", 256, out_dir=tmp_path / "d", progress=False, worlds=[{}])
    # the same start with a mix of worlds: its checkpoints record the worlds
    mix = train("ppo-set", 256, config=TINY, out_dir=tmp_path / "mix", progress=False,
                init=set_run.best_checkpoint, worlds=[{}, {"known_targets": False}])
    ck, _ = read_file(mix.best_checkpoint)
    assert ck["worlds"] == [{}, {"known_targets": False}] and not ck["sim"]["known_targets"]
    # shipped as pretrained-worlds (here into a temporary package directory), its
    # provenance holds its evaluation in each of its worlds
    import json

    from reload.policies import trained
    from reload.train.ship import ship

    base = tmp_path / "pkg"
    monkey = pytest.MonkeyPatch()
    monkey.setattr(trained, "pretrained_dir",
                   lambda variant=None: base if variant is None else base / variant)
    try:
        dest = ship(mix.best_checkpoint, "reload train ...", episodes=4, variant="worlds")
        assert dest == base / "worlds" / "ppo-set.ckpt" and not list(base.glob("*.ckpt"))
        prov = json.loads(dest.with_suffix(".json").read_text())
        assert prov["worlds"] == ck["worlds"] and "mix of worlds" in prov["what"]
        assert list(prov["evaluation_by_world"]) == ["plain", "known_targets=false"]
        assert prov["evaluation_by_world"]["plain"]["pct_max"] == pytest.approx(
            prov["evaluation"]["pct_max"])
        pol = get_policy("pretrained-worlds")
        assert pol.name == "pretrained-worlds" and pol.meta["worlds"] == ck["worlds"]
    finally:
        monkey.undo()
    # a resume with other worlds is refused
    from reload.ckpt import CheckpointError

    with pytest.raises(CheckpointError, match="worlds"):
        train("ppo-set", 512, config=TINY, out_dir=tmp_path / "mix", progress=False,
              resume=True, init=set_run.best_checkpoint, worlds=[{}])
