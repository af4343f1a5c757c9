"""Training: short runs of each algorithm and backend, checkpoints, resume, errors.

Every run here is a few hundred to a few thousand env steps with tiny networks:
these tests check behaviour (files written, policies that load and act,
determinism, resume), not learning quality (see benchmarks/bench_train.py and
docs/training.md for that).
"""

from __future__ import annotations

import csv
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
# (the runs below share compiled programs through tests/conftest.py's persistent cache)

from reload import ckpt  # noqa: E402
from reload.envs.gymnax_env import SimpleSimGymnax  # noqa: E402
from reload.evaluate.harness import evaluate  # noqa: E402
from reload.policies import get_policy  # noqa: E402
from reload.policies.features import feature_size, obs_features  # noqa: E402
from reload.policies.trained import pretrained_path  # noqa: E402
from reload.sim import core  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402
from reload.train import CheckpointError, ConfigError, load_config, load_policy, train  # noqa

TINY = {
    "ppo": {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                      "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}},
    "sac": {"train": {"chunk_steps": 256, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_epochs": 1, "batch_size": 32, "buffer_size": 2048,
                      "fill_buffer": 128, "hidden_layer_sizes": [16, 16]}},
    "dqn": {"train": {"chunk_steps": 256, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_epochs": 1, "batch_size": 32, "buffer_size": 2048,
                      "fill_buffer": 128, "target_update_freq": 128}},
}
TINY_SB3 = {
    "ppo": {"train": {"chunk_steps": 128, "eval_episodes": 4},
            "sb3": {"n_envs": 1, "kwargs": {"n_steps": 64, "batch_size": 32, "n_epochs": 1,
                                            "policy_kwargs": {"net_arch": [16, 16]}}}},
    "sac": {"train": {"chunk_steps": 100, "eval_episodes": 4},
            "sb3": {"n_envs": 1, "kwargs": {"learning_starts": 50, "batch_size": 16,
                                            "buffer_size": 1000,
                                            "policy_kwargs": {"net_arch": [16, 16]}}}},
    "dqn": {"train": {"chunk_steps": 100, "eval_episodes": 4},
            "sb3": {"n_envs": 1, "kwargs": {"learning_starts": 50, "batch_size": 16,
                                            "buffer_size": 1000,
                                            "policy_kwargs": {"net_arch": [16, 16]}}}},
}


def read_curves(path):
    """The curve rows without their wall time (which differs between two runs)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        assert float(r.pop("wall_s")) >= 0.0
    return rows


# ---------------------------------------------------------------------------
# the gymnax environment
# ---------------------------------------------------------------------------
def test_gymnax_env_matches_core_and_autoresets():
    sim = SimParams(max_budget=3)
    env = SimpleSimGymnax(sim)
    params = env.default_params
    assert params.max_steps_in_episode == 3
    assert env.observation_space(params).shape == (sim.obs_size,)
    assert env.action_space(params).shape == (2,)
    key = jax.random.PRNGKey(3)
    obs, state = env.reset(key, params)
    raw, ref = core.reset(key, sim)
    np.testing.assert_allclose(obs, raw / np.asarray(ckpt_scale(sim)), rtol=1e-5, atol=1e-6)
    assert jnp.array_equal(state.robot_pos, ref.robot_pos)
    dones = []
    for i in range(int(state.budget) + 1):
        obs, state, reward, done, _ = env.step(jax.random.PRNGKey(i), state, jnp.zeros(2),
                                               params)
        assert 0.0 <= float(reward) <= 10.0
        dones.append(bool(done))
    assert True in dones  # the episode ended ...
    assert int(state.budget) >= 1 and int(state.time) <= 1  # ... and a new one began


@pytest.mark.parametrize(("max_resets", "seeds"), [(None, 0), (1, 0), (None, 3)])
def test_gymnax_step_batch_is_vmap_of_step(max_resets, seeds):
    # short budgets, so that many episodes end in one step: with max_resets=1 the
    # loop takes several rounds; seeds > 0 puts it under a further vmap, as the
    # trainers do, where lanes need different numbers of rounds
    env = SimpleSimGymnax(SimParams(max_budget=5), features="near", reward="redistributed")
    params = env.default_params
    n = 32
    ref = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    new = lambda k, s, a: env.step_batch(k, s, a, params, max_resets)  # noqa: E731
    if seeds:
        ref, new = jax.vmap(ref, in_axes=(0, 0, 0, None)), jax.vmap(new)
    ref, new = jax.jit(ref), jax.jit(new)
    shape = (seeds, n) if seeds else (n,)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds * n or n).reshape(shape + (2,))
    reset = jax.vmap(env.reset, in_axes=(0, None))
    if seeds:
        reset = jax.vmap(reset, in_axes=(0, None))
    _, s1 = reset(keys, params)
    s2 = s1
    ended = 0
    for t in range(12):
        kt = jax.random.split(jax.random.PRNGKey(10 + t), seeds * n or n).reshape(shape + (2,))
        a = jax.random.uniform(jax.random.PRNGKey(100 + t), shape + (2,), minval=-1, maxval=1)
        o1, s1, r1, d1, i1 = ref(kt, s1, a, params)
        o2, s2, r2, d2, i2 = new(kt, s2, a)
        ended += int(d1.sum())
        for x, y in zip(jax.tree.leaves((o1, s1, r1, d1, i1)),
                        jax.tree.leaves((o2, s2, r2, d2, i2)), strict=True):
            x, y = np.asarray(x), np.asarray(y)
            if np.issubdtype(x.dtype, np.floating):
                # two programs: under numerics 2 XLA compiles the formula detector's
                # entropy to other last bits in each (1 ulp of entropy_sum at the first
                # step, 5e-7 of a return after 12); every integer and flag is exact
                np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5)
            else:
                np.testing.assert_array_equal(x, y)
    assert ended > 2 * n  # episodes did end, several in one step


def test_rejax_trains_as_with_its_own_env_stepping():
    # rejax's algorithms step their envs with step_batch (rejax_backend.batched_autoreset):
    # a PPO iteration gives the weights rejax's vmap(env.step) gives (to float rounding)
    import rejax

    from reload.train.config import EnvConfig
    from reload.train.rejax_backend import batched_autoreset, make_algo

    cfg = load_config("ppo", overrides={"rejax": {"num_envs": 16, "num_steps": 32,
                                                  "agent_kwargs": {"hidden_layer_sizes": [16]}}})
    sim = SimParams(max_budget=8)
    fast = make_algo("ppo", cfg, EnvConfig.from_config(cfg), sim, 16 * 32 * 2)
    assert type(fast) is batched_autoreset(rejax.PPO) and type(fast).__name__ == "PPO"
    plain = make_algo("ppo", cfg, EnvConfig.from_config(cfg), sim, 16 * 32 * 2, batched=False)
    assert type(plain) is rejax.PPO

    def two_iterations(agent):
        # as the trainer runs it (rejax_backend.RejaxRunner): 2 seeds under vmap, the
        # iterations in a fori_loop, the program in which XLA's float code is compiled
        ts = jax.vmap(agent.init_state)(jax.random.split(jax.random.PRNGKey(0), 2))
        return jax.jit(jax.vmap(lambda s: jax.lax.fori_loop(
            0, 2, lambda _, x: agent.train_iteration(x), s)))(ts)

    a, b = two_iterations(fast), two_iterations(plain)
    assert np.asarray(a.global_step).tolist() == [2 * 16 * 32] * 2
    for x, y in zip(jax.tree.leaves((a.actor_ts.params, a.critic_ts.params, a.env_state)),
                    jax.tree.leaves((b.actor_ts.params, b.critic_ts.params, b.env_state)),
                    strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if np.issubdtype(x.dtype, np.floating):
            # numerics 2: the two programs compile the detector's entropy to other last
            # bits (test_gymnax_step_batch_is_vmap_of_step); after 2 iterations the
            # weights differ by ulps (2.3e-9, 3.8e-7 relative, measured), far below
            # what a wrong reset or a wrong key would do
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
        else:
            np.testing.assert_array_equal(x, y)


def ckpt_scale(sim):
    from reload.sim.observations import observation_format

    return observation_format(sim).scale(sim)


def test_discrete_env_space_and_polar_features():
    env = SimpleSimGymnax(SimParams(action="discrete"))
    assert env.action_space(env.default_params).n == 5
    sim = SimParams()
    state = core.make_state(sim, robot_pos=(100.0, 100.0), robot_heading=0.0,
                            target_pos=[(200.0, 100.0), (100.0, 300.0)])
    obs = core.observe(state, sim)
    f = obs_features(obs, sim, "polar")
    assert f.shape == (feature_size(sim, "polar"),)
    t = sim.max_targets
    extra = np.asarray(f[sim.obs_size:]).reshape(4, t)
    # target 0 dead ahead at distance 100: in view, bearing 0; target 1 to the left
    np.testing.assert_allclose(extra[0, :2], [100 / sim.diagonal, 200 / sim.diagonal], rtol=1e-5)
    np.testing.assert_allclose(extra[1:3, 0], [1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(extra[1:3, 1], [0.0, 1.0], atol=1e-6)
    assert list(extra[3, :3]) == [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="relative"):
        SimpleSimGymnax(SimParams(observation="absolute"), features="polar")


def test_near_features_resolve_targets_close_to_the_robot():
    sim = SimParams()
    state = core.make_state(sim, robot_pos=(100.0, 100.0), robot_heading=0.0,
                            target_pos=[(105.0, 100.0), (100.0, 300.0)])
    obs = core.observe(state, sim)
    f = np.asarray(obs_features(obs, sim, "near"))
    assert f.shape == (feature_size(sim, "near"),) == (sim.obs_size + 7 * sim.max_targets,)
    # the polar part is unchanged
    np.testing.assert_allclose(f[: feature_size(sim, "polar")], obs_features(obs, sim, "polar"))
    t = sim.max_targets
    near = f[feature_size(sim, "polar"):].reshape(3, t)
    # 5 units dead ahead: exp(-5/25), no sideways offset, tanh(5/25) forward
    np.testing.assert_allclose(near[:, 0], [np.exp(-0.2), 0.0, np.tanh(0.2)], atol=1e-6)
    # 200 units to the left: almost nothing near, offset saturated
    np.testing.assert_allclose(near[:, 1], [np.exp(-8.0), -np.tanh(8.0), 0.0], atol=1e-5)
    assert np.all(near[:, 2:] == 0.0)  # unused slots
    with pytest.raises(ValueError, match="relative"):
        SimpleSimGymnax(SimParams(observation="absolute"), features="near")


def test_redistributed_reward_keeps_each_episodes_return():
    sim = SimParams()
    env = SimpleSimGymnax(sim, features="polar", reward="redistributed")
    thesis = SimpleSimGymnax(sim, features="polar")
    params = env.default_params
    step = jax.jit(env.step_env)
    thesis_step = jax.jit(thesis.step_env)

    def episode(seed):
        obs, state = env.reset_env(jax.random.PRNGKey(seed), params)
        total, differs = 0.0, False
        for i in range(int(state.initial_budget)):
            key = jax.random.PRNGKey(100 + i)
            action = jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)
            _, _, r_thesis, _, _ = thesis_step(key, state, action, params)
            obs, state, r, done, _ = step(key, state, action, params)
            differs |= abs(float(r) - float(r_thesis)) > 1e-3
            total += float(r)
        return total, differs, state, done

    # random actions see no target in some episodes (their rewards are all 0 under
    # either reward): take the first seed whose episode earns something
    for seed in range(5, 25):
        total, differs, state, done = episode(seed)
        if float(state.episode_return) > 0:
            break
    assert float(state.episode_return) > 0
    assert bool(done)
    assert differs  # paid at other times ...
    np.testing.assert_allclose(total, float(state.episode_return), rtol=1e-4)  # ... same sum
    with pytest.raises(ValueError, match="reward"):
        SimpleSimGymnax(sim, reward="shaped")
    with pytest.raises(ConfigError, match="env.reward"):
        load_config("ppo", overrides={"env": {"reward": "shaped"}})


def test_redistributed_reward_wrapper_for_gymnasium():
    import gymnasium as gym

    import reload.envs  # noqa: F401
    from reload.envs.reward import RedistributedReward

    env = RedistributedReward(gym.make("reload/SimpleSim-v0"))
    for episode in range(2):  # the second episode starts from a fresh level
        env.reset(seed=episode)
        env.action_space.seed(episode)
        shaped, thesis, done = 0.0, 0.0, False
        while not done:
            _, r, term, trunc, info = env.step(env.action_space.sample())
            shaped += r
            thesis += info["thesis_reward"]
            done = term or trunc
        np.testing.assert_allclose(shaped, thesis, rtol=1e-4)


# ---------------------------------------------------------------------------
# rejax backend
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["sac", "dqn"])
def test_rejax_short_run_leaves_loadable_checkpoints(algo, tmp_path):
    # SAC trains the absolute-observation ablation here (no body-frame features)
    observation = "absolute" if algo == "sac" else "relative"
    res = train(algo, 512, seeds=2, config=TINY[algo], out_dir=tmp_path / algo, progress=False,
                observation=observation)
    assert res.steps >= 512 and res.seeds == [0, 1]
    rows = read_curves(res.curves_csv)
    assert {r["seed"] for r in rows} == {"0", "1"}
    assert {r["algo"] for r in rows} == {algo}
    assert {r["backend"] for r in rows} == {"rejax"}
    assert {r["observation"] for r in rows} == {observation}
    assert any(name.startswith("events") for name in os.listdir(res.tensorboard_dir))
    pol = load_policy(res.best_checkpoint)
    assert pol.sim.action == ("discrete" if algo == "dqn" else "continuous")
    assert pol.sim.observation == observation
    assert pol.features == ("raw" if observation == "absolute" else "near")
    # the best checkpoint is one of the evaluated ones
    assert pol.meta["step"] in {int(r["step"]) for r in rows} and pol.meta["algo"] == algo
    assert "rejax" in pol.meta["versions"] and pol.meta["config"]["rejax"]["num_envs"] == 8
    out = evaluate(pol, 4, seed=0)  # the harness vmaps and jits it
    assert np.all(np.isfinite(out.episode_return))
    # the same file through the policy registry
    assert get_policy(str(res.best_checkpoint)).meta["seed"] == pol.meta["seed"]


def test_progress_says_what_is_trained_and_never_exceeds_100_percent(tmp_path):
    """--timesteps is rounded up to whole chunks: said at the start, and the percentage
    is against the steps actually trained."""
    import re

    from reload.train.run import Progress, planned_message, planned_steps

    lines: list[str] = []
    res = train("ppo", 100, seeds=1, config=TINY["ppo"], out_dir=tmp_path / "p",
                progress=lines.append)
    chunk = TINY["ppo"]["train"]["chunk_steps"]
    assert res.steps == chunk
    assert (f"[ppo] training {chunk:,} steps per seed: --timesteps 100 rounded up to whole "
            f"chunks of {chunk:,} (train.chunk_steps)") in lines, lines
    pcts = [float(m.group(1)) for ln in lines if (m := re.search(r"\(([\d.]+)%\)", ln))]
    assert pcts and max(pcts) == 100.0 and all(p <= 100.0 for p in pcts), lines
    assert all(f"/{chunk:,} per seed" in ln for ln in lines if " step " in ln), lines

    assert planned_steps(20_000, 131_072) == 131_072
    assert planned_steps(131_072, 131_072) == 131_072
    assert planned_steps(131_073, 131_072) == 262_144
    assert planned_steps(300_000, 131_072, start_step=131_072) == 393_216
    assert planned_steps(100, 131_072, start_step=131_072) == 131_072
    assert planned_message(20_000, 131_072) == (
        "training 131,072 steps per seed: --timesteps 20,000 rounded up to whole chunks of "
        "131,072 (train.chunk_steps)")
    assert "nothing to train" in planned_message(100, 512, start_step=512)
    # a backend that overshoots its total still shows at most 100%
    out: list[str] = []
    p = Progress(out.append, "sac", 1000, 1)
    p(1500, 10.0, None)
    p.close()
    assert "1,500/1,500 per seed (100.0%)" in out[0], out


def test_uniform_replay_buffer_samples_only_stored_transitions():
    from gymnax.environments import spaces

    from reload.train.rejax_backend import UniformReplayBuffer

    empty = UniformReplayBuffer.empty(64, spaces.Box(-1.0, 1.0, (3,)), spaces.Box(-1.0, 1.0, (2,)))
    buf = UniformReplayBuffer(size=empty.size, data=empty.data, index=0, full=False)
    n = 10
    batch = empty.data._replace(
        obs=jnp.arange(n, dtype=jnp.float32)[:, None] * jnp.ones(3), action=jnp.zeros((n, 2)),
        reward=jnp.arange(n, dtype=jnp.float32), done=jnp.zeros(n, bool),
        next_obs=jnp.zeros((n, 3)))
    buf = buf.extend(batch)
    assert isinstance(buf, UniformReplayBuffer)
    mb = buf.sample(2000, jax.random.PRNGKey(0))
    got = np.asarray(mb.reward)
    assert set(got.tolist()) == set(range(n))  # every stored one, nothing unfilled
    np.testing.assert_array_equal(np.asarray(mb.obs)[:, 0], got)  # fields stay aligned


def test_sac_resume_restores_the_replay_buffer_exactly(tmp_path):
    # the replay buffer (rejax's, sampled uniformly by ours) is part of state.ckpt
    whole = train("sac", 512, 1, config=TINY["sac"], out_dir=tmp_path / "a", progress=False)
    train("sac", 256, 1, config=TINY["sac"], out_dir=tmp_path / "b", progress=False)
    resumed = train("sac", 512, 1, config=TINY["sac"], out_dir=tmp_path / "b", progress=False,
                    resume=True)
    a, b = read_curves(whole.curves_csv), read_curves(resumed.curves_csv)
    assert [r["step"] for r in b] == ["0", "256", "512"]
    assert a == b


def test_cli_ppo_same_seed_same_evaluation_and_resume(tmp_path):
    import typer
    from typer.testing import CliRunner

    from reload.train.cli import register

    app = typer.Typer()

    @app.callback()
    def main() -> None:  # a group, as in `reload`, even with one command
        pass

    register(app)
    cfg = tmp_path / "tiny.yaml"
    import yaml

    cfg.write_text(yaml.safe_dump(TINY["ppo"]))
    runner = CliRunner()
    a = tmp_path / "a"
    r = runner.invoke(app, ["train", "--algo", "ppo", "--timesteps", "1024", "--seeds", "2",
                            "--config", str(cfg), "--out", str(a)])
    assert r.exit_code == 0, r.output
    assert (a / "best.ckpt").is_file() and (a / "state.ckpt").is_file()
    assert "step 1,024/1,024" in r.output  # the progress line
    # running again into the same directory without --resume is refused
    r2 = runner.invoke(app, ["train", "--algo", "ppo", "--timesteps", "1024", "--config",
                             str(cfg), "--seeds", "2", "--out", str(a)])
    assert r2.exit_code == 2 and "--resume" in r2.output
    # resume continues from the saved step (1024) to 2048
    res_a = train("ppo", 2048, seeds=2, config=cfg, out_dir=a, resume=True, progress=False)
    steps_a = sorted({int(x["step"]) for x in read_curves(res_a.curves_csv)})
    assert steps_a == [0, 512, 1024, 1536, 2048]
    assert ckpt.read_file(a / "state.ckpt")[0]["step"] == 2048
    # a straight run with the same seeds gives the same evaluations, before and after the
    # point where run a was interrupted and resumed
    res_b = train("ppo", 2048, seeds=2, config=cfg, out_dir=tmp_path / "b", progress=False)
    key = lambda x: (int(x["step"]), x["seed"])  # noqa: E731
    ra = {key(x): x["eval_return"] for x in read_curves(res_a.curves_csv)}
    rb = {key(x): x["eval_return"] for x in read_curves(res_b.curves_csv)}
    assert ra == rb
    assert len(set(ra.values())) > 1  # the evaluations do change during training
    # a resume with different arguments is refused with a clear error
    with pytest.raises(CheckpointError, match="differ"):
        train("ppo", 4096, seeds=1, config=cfg, out_dir=a, resume=True, progress=False)


# ---------------------------------------------------------------------------
# stable-baselines3 backend
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["ppo", "sac", "dqn"])
def test_sb3_short_run_leaves_loadable_checkpoint(algo, tmp_path):
    pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    steps = 128 if algo == "ppo" else 150
    res = train(algo, steps, seeds=1, config=TINY_SB3[algo], out_dir=tmp_path / algo,
                backend="sb3", progress=False)
    rows = read_curves(res.curves_csv)
    assert {r["backend"] for r in rows} == {"sb3"}
    assert int(rows[-1]["step"]) >= steps
    assert (tmp_path / algo / "seed0" / "sb3_model.zip").is_file()
    pol = load_policy(res.best_checkpoint)
    assert pol.meta["backend"] == "sb3"
    out = evaluate(pol, 3, seed=0)
    assert np.all(np.isfinite(out.episode_return))
    # the layer list copied out of torch acts as the SB3 model does (deterministic)
    from stable_baselines3 import DQN, PPO, SAC

    from reload.train.config import EnvConfig
    from reload.train.sb3_backend import make_env

    model = {"ppo": PPO, "sac": SAC, "dqn": DQN}[algo].load(
        tmp_path / algo / "seed0" / "sb3_model.zip")
    last = load_policy(res.checkpoints[0])
    raw, _ = core.reset(jax.random.PRNGKey(0), pol.sim)
    env = make_env(algo, pol.sim, EnvConfig(normalize=True, features=pol.features))
    sb3_action, _ = model.predict(np.asarray(obs_features(raw, pol.sim, pol.features)),
                                  deterministic=True)
    ours, _ = last.act(None, raw, (), None, pol.sim)
    np.testing.assert_allclose(np.asarray(ours), sb3_action, rtol=1e-4, atol=1e-5)
    env.close()


def test_sb3_torch_threads_default_to_1_beside_jax_and_can_be_set(monkeypatch):
    from reload.train.config import ConfigError
    from reload.train.sb3_backend import TORCH_THREADS_ENV, torch_threads

    for var in (TORCH_THREADS_ENV, "OMP_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    assert torch_threads() == 1
    assert torch_threads(3) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert torch_threads() is None  # the user chose for torch already
    monkeypatch.setenv(TORCH_THREADS_ENV, "4")
    assert torch_threads() == 4 and torch_threads(2) == 2  # the config wins
    for bad in (0, -1, "two", 1.5, True):
        with pytest.raises(ConfigError, match="torch_threads"):
            torch_threads(bad)
    monkeypatch.setenv(TORCH_THREADS_ENV, "0")
    with pytest.raises(ConfigError, match=TORCH_THREADS_ENV):
        torch_threads()


def test_sb3_training_runs_with_the_chosen_torch_threads_and_restores_them(tmp_path,
                                                                            monkeypatch):
    pytest.importorskip("stable_baselines3")
    import torch

    from reload.train.sb3_backend import TORCH_THREADS_ENV

    for var in (TORCH_THREADS_ENV, "OMP_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        for cfg, want in ((TINY_SB3["ppo"], 1),
                          ({**TINY_SB3["ppo"], "sb3": {**TINY_SB3["ppo"]["sb3"],
                                                       "torch_threads": 2}}, 2)):
            seen, lines = set(), []

            def progress(line, seen=seen, lines=lines):
                seen.add(torch.get_num_threads())
                lines.append(line)

            train("ppo", 128, seeds=1, config=cfg, out_dir=tmp_path / f"t{want}",
                  backend="sb3", progress=progress)
            assert seen == {want}, lines
            assert any(f"{want} torch thread(s)" in x for x in lines), lines
            assert torch.get_num_threads() == 2  # the caller's count is back
    finally:
        torch.set_num_threads(before)


# ---------------------------------------------------------------------------
# checkpoint errors and the shipped policy
# ---------------------------------------------------------------------------
@pytest.fixture
def good_ckpt(tmp_path):
    sim = SimParams()
    rng = np.random.default_rng(0)
    net = {"layers": {"0": {"kernel": rng.normal(size=(sim.obs_size, 8)).astype(np.float32),
                            "bias": np.zeros(8, np.float32)},
                      "1": {"kernel": rng.normal(size=(8, 2)).astype(np.float32),
                            "bias": np.zeros(2, np.float32)}}}
    meta = {"algo": "ppo", "backend": "rejax", "sim": sim.to_dict(), "seed": 0,
            "step": 10, "activation": "tanh", "head": "gaussian_mean", "config": {}}
    path = tmp_path / "good.ckpt"
    ckpt.save_policy(path, net, meta)
    return path, net, meta


def test_checkpoint_roundtrip(good_ckpt):
    path, net, meta = good_ckpt
    pol = load_policy(path)
    np.testing.assert_array_equal(pol.net["layers"]["1"]["kernel"], net["layers"]["1"]["kernel"])
    assert pol.step == 10 and pol.meta["versions"]["reload"]
    assert not any(p.name.endswith(".tmp") for p in path.parent.iterdir())


def test_corrupted_checkpoints_raise_checkpoint_error(good_ckpt, tmp_path):
    path, net, meta = good_ckpt
    data = path.read_bytes()
    cases = {
        "truncated.ckpt": (data[: len(data) // 2], "truncated or corrupted"),
        "flipped.ckpt": (data[:-20] + bytes([data[-20] ^ 0xFF]) + data[-19:], "checksum"),
        "notckpt.ckpt": (b"hello world\n", "not a reload checkpoint"),
        "empty.ckpt": (b"", "not a reload checkpoint"),
        "future.ckpt": (data.replace(b"RELOAD-CKPT 1", b"RELOAD-CKPT 9", 1), "format version"),
    }
    for name, (content, why) in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(CheckpointError, match=why) as e:
            load_policy(p)
        assert str(p) in str(e.value)
    with pytest.raises(CheckpointError, match="no such file"):
        load_policy(tmp_path / "missing.ckpt")
    # incompatible: shapes that do not fit the observation, and a wrong kind
    bad = {"layers": {"0": {"kernel": np.zeros((3, 2), np.float32),
                            "bias": np.zeros(2, np.float32)}}}
    ckpt.save_policy(tmp_path / "shape.ckpt", bad, meta)
    with pytest.raises(CheckpointError, match="incompatible: layer 0"):
        load_policy(tmp_path / "shape.ckpt")
    ckpt.write_file(tmp_path / "state.ckpt", {"kind": "train_state"}, {"x": np.zeros(1)})
    with pytest.raises(CheckpointError, match="not a policy"):
        load_policy(tmp_path / "state.ckpt")


@pytest.mark.parametrize(("layer", "part", "value", "why"), [
    ("0", "kernel", np.nan, "layer 0 kernel has 1 non-finite weight.*NaN"),
    ("1", "bias", np.inf, "layer 1 bias has 1 non-finite weight.*inf"),
    ("1", "kernel", -np.inf, "layer 1 kernel has 1 non-finite weight.*inf"),
    ("0", "bias", 1e38, "layer 0 bias has a weight of magnitude 1e\\+38"),
    ("1", "kernel", -1e31, "layer 1 kernel has a weight of magnitude 1e\\+31"),
])
def test_checkpoints_with_bad_weights_are_refused(good_ckpt, tmp_path, layer, part, value,
                                                  why):
    """The checksum is valid (the file is as written) but the weights are unusable."""
    _, net, meta = good_ckpt
    import copy

    bad = copy.deepcopy(net)
    arr = np.array(bad["layers"][layer][part], dtype=np.float32)
    arr.flat[0] = value
    bad["layers"][layer][part] = arr
    p = tmp_path / "bad_weights.ckpt"
    ckpt.save_policy(p, bad, meta)
    with pytest.raises(CheckpointError, match=why) as e:
        load_policy(p)
    assert str(p) in str(e.value)


def test_large_but_finite_weights_still_load(good_ckpt, tmp_path):
    _, net, meta = good_ckpt
    import copy

    ok = copy.deepcopy(net)
    arr = np.array(ok["layers"]["0"]["kernel"], dtype=np.float32)
    arr.flat[0] = 1e6
    ok["layers"]["0"]["kernel"] = arr
    ckpt.save_policy(tmp_path / "ok.ckpt", ok, meta)
    load_policy(tmp_path / "ok.ckpt")


def test_checkpoints_of_the_old_dynamics_are_refused(good_ckpt, tmp_path):
    """reload 0.1 trained on semantics 1 (turn, then drive; a target under the
    robot in view): such a policy or training state is refused, naming why."""
    path, net, meta = good_ckpt
    assert ckpt.read_file(path)[0]["sim_semantics"] == core.SEMANTICS_VERSION
    old = dict(meta, sim_semantics=1, versions={"reload": "0.1.0"})
    ckpt.save_policy(tmp_path / "old.ckpt", net, old)
    with pytest.raises(CheckpointError, match="reload 0.1.0 for simulator semantics 1") as e:
        load_policy(tmp_path / "old.ckpt")
    assert "Retrain" in str(e.value)
    # a file written before the field existed (every 0.1.0 file) counts as semantics 1
    raw = {k: v for k, v in meta.items()}
    payload = ckpt.encode(dict(raw, kind="policy", versions={"reload": "0.1.0"}), net)
    (tmp_path / "none.ckpt").write_bytes(payload)
    with pytest.raises(CheckpointError, match="semantics 1"):
        load_policy(tmp_path / "none.ckpt")


def test_checkpoints_record_the_numerics_and_those_of_numerics_1_still_load(good_ckpt,
                                                                             tmp_path):
    """Numerics 1 and 2 share the semantics: a policy of numerics 1 (the field absent,
    as in every file before it existed, or 1) loads and acts as written; the meta of
    a file read says which numerics it was written under; an unknown one is refused."""
    from pathlib import Path

    from reload import ckpt as ckpt_file

    path, net, meta = good_ckpt
    assert ckpt.read_file(path)[0]["sim_numerics"] == core.NUMERICS_VERSION == 2
    new = load_policy(path)
    obs = jnp.linspace(-1.0, 1.0, new.sim.obs_size)
    for numerics, name in ((1, "one.ckpt"), (None, "none.ckpt")):
        m = dict(meta, kind="policy", sim_semantics=core.SEMANTICS_VERSION,
                 versions={"reload": "0.2.0"})
        if numerics is not None:
            m["sim_numerics"] = numerics
        (tmp_path / name).write_bytes(ckpt_file.encode(m, net))
        old = load_policy(tmp_path / name)
        assert old.meta["sim_numerics"] == 1
        k = jax.random.PRNGKey(0)
        np.testing.assert_array_equal(np.asarray(old.act(k, obs, (), None, old.sim)[0]),
                                      np.asarray(new.act(k, obs, (), None, new.sim)[0]))
    # the file reload 0.2 shipped, written under numerics 1 without the field
    shipped = Path(__file__).parent / "data" / "ppo-mlp-0.2.ckpt"
    assert "sim_numerics" not in json_meta(shipped)
    assert load_policy(shipped).meta["sim_numerics"] == 1
    bad = dict(meta, kind="policy", sim_semantics=core.SEMANTICS_VERSION, sim_numerics=3,
               versions={"reload": "9.0"})
    (tmp_path / "three.ckpt").write_bytes(ckpt_file.encode(bad, net))
    with pytest.raises(CheckpointError, match="under simulator numerics 3; this reload "
                                              "knows numerics 1, 2"):
        load_policy(tmp_path / "three.ckpt")


def json_meta(path) -> dict:
    """A checkpoint's meta as written, without read_file's defaults."""
    import json

    from flax import serialization

    payload = path.read_bytes().split(b"\n", 2)[2]
    return json.loads(serialization.msgpack_restore(payload)["meta"])


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown algorithm"):
        load_config("a2c")
    with pytest.raises(ConfigError, match="unknown section"):
        load_config("ppo", overrides={"rejx": {}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: [1, 2")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_config("ppo", bad)
    with pytest.raises(ConfigError, match="chunk_steps"):
        load_config("ppo", overrides={"train": {"chunk_steps": 0}})
    for algo in ("sac", "ppo", "dqn"):
        assert load_config(algo)["version"] >= 1


def test_env_config_is_read_once_checked_and_typed():
    from reload.train.config import EnvConfig

    assert EnvConfig.from_config({}) == EnvConfig(normalize=True, features="raw", reward="thesis")
    cfg = load_config("ppo")
    assert EnvConfig.from_config(cfg) == EnvConfig(True, cfg["env"]["features"],
                                                   cfg["env"]["reward"])
    with pytest.raises(ConfigError, match="config env.featurs: unknown key"):
        load_config("ppo", overrides={"env": {"featurs": "polar"}})
    with pytest.raises(ConfigError, match="config env.features='pol'"):
        EnvConfig.from_config({"env": {"features": "pol"}})


def test_pretrained_policy_loads_and_beats_random():
    pol = get_policy("pretrained")
    assert pol.name == "pretrained" and pol.jittable
    assert pretrained_path().stat().st_size < 5 * 1024 * 1024
    assert pretrained_path().name == "ppo-set.ckpt"  # named after what it is
    ours = evaluate(pol, 30, seed=0).episode_return.mean()
    rand = evaluate("random", 30, seed=0).episode_return.mean()
    assert ours > rand
    # its provenance is the evaluation a user can rerun (first episodes of seed 0)
    import json

    prov = json.loads(pretrained_path().with_suffix(".json").read_text())
    assert prov["evaluation"]["episodes"] == 1000 and prov["vs_handcrafted"]["ci95"][0] > 0
    assert pol.meta["sim_semantics"] == core.SEMANTICS_VERSION


def test_pretrained_worlds_is_shipped_beside_pretrained_with_its_worlds():
    import json

    pol = get_policy("pretrained-worlds")
    path = pretrained_path("worlds")
    assert pol.name == "pretrained-worlds" and path.parent.name == "worlds"
    assert path.stat().st_size < 5 * 1024 * 1024 and path != pretrained_path()
    prov = json.loads(path.with_suffix(".json").read_text())
    worlds = [{}, {"solid_targets": True}, {"known_targets": False}]
    assert pol.meta["worlds"] == prov["worlds"] == worlds
    assert pol.meta["sim_semantics"] == core.SEMANTICS_VERSION
    by = prov["evaluation_by_world"]
    assert list(by) == ["plain", "solid_targets=true", "known_targets=false"]
    # ahead of the hand-crafted policy in each of its worlds (paired CI above 0)
    assert all(w["episodes"] == 1000 and w["vs_handcrafted"]["ci95"][0] > 0
               for w in by.values())


def test_the_sb3_env_id_is_the_registered_one_of_the_runs_formats():
    """The sb3 backend picks its Gymnasium id from the run's action format and
    observation (reload.envs.ENV_IDS), not from the algorithm's name."""
    from reload.sim.params import SimParams
    from reload.train.sb3_backend import env_id

    base = SimParams()
    assert env_id(base) == "reload/SimpleSim-v0"
    assert env_id(base.replace(action="discrete")) == "reload/SimpleSimDiscrete-v0"
    assert env_id(base.replace(observation="absolute")) == "reload/SimpleSimAbsolute-v0"
    assert env_id(base.replace(observation="relative+counts")) == "reload/SimpleSim-v0"
