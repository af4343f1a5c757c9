"""Training with rejax 0.1.3 on :class:`reload.envs.gymnax_env.SimpleSimGymnax`.

The whole loop runs under ``jit`` and K seeds run in one process with ``vmap``.
We drive rejax's own ``train_iteration`` (the body of ``algo.train``) in chunks
of ``train.chunk_steps`` env steps per seed, so that progress, evaluation and
checkpoints happen between chunks while rejax's schedules still see the full
``total_timesteps``. :func:`train_rejax` is that loop (``reload train``'s default
backend); :class:`RejaxRunner` holds its jitted pieces.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import rejax
from flax import serialization
from rejax.buffers import ReplayBuffer

from reload.ckpt import CheckpointError, read_file, write_file
from reload.envs.gymnax_env import SimpleSimGymnax
from reload.policies.trained import HEAD_OF
from reload.sim.params import SimParams
from reload.train.config import ConfigError, EnvConfig, activation_of
from reload.train.run import (
    Progress,
    RunFiles,
    TrainResult,
    finish,
    make_evaluator,
    planned_message,
    planned_steps,
    policy_meta,
    save_policies,
)


def _tuples(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _tuples(v) for k, v in x.items()}
    if isinstance(x, list):
        return tuple(_tuples(v) for v in x)
    return x


def make_algo(algo: str, cfg: dict[str, Any], env_cfg: EnvConfig, sim: SimParams,
              total_timesteps: int):
    """The rejax algorithm object for ``algo`` on SimpleSim."""
    try:
        env = SimpleSimGymnax(sim, normalize=env_cfg.normalize, features=env_cfg.features,
                              reward=env_cfg.reward)
    except ValueError as e:
        raise ConfigError(f"config section 'env': {e}") from None
    kw = _tuples(dict(cfg["rejax"]))
    kw.update(env=env, env_params=env.default_params, total_timesteps=int(total_timesteps),
              eval_freq=int(cfg["train"]["chunk_steps"]), skip_initial_evaluation=True)
    try:
        return rejax.get_algo(algo).create(**kw)
    except TypeError as e:
        raise ConfigError(f"config section 'rejax' for {algo}: {e}") from None


def steps_per_iteration(algo: str, agent: Any) -> int:
    if algo == "ppo":
        return agent.num_envs * agent.num_steps
    return agent.num_envs


def iterations_per_chunk(algo: str, agent: Any, cfg: dict[str, Any]) -> int:
    return max(1, math.ceil(cfg["train"]["chunk_steps"] / steps_per_iteration(algo, agent)))


def extract_net(algo: str, ts: Any) -> dict[str, Any]:
    """The acting network of a rejax train state as a plain layer list."""
    if algo == "dqn":
        p = ts.q_ts.params["params"]
        names = sorted(p, key=lambda n: int(n.split("_")[1]))
        layers = [p[n] for n in names]
    else:
        p = ts.actor_ts.params["params"]
        feats = p["features"]
        names = sorted(feats, key=lambda n: int(n.split("_")[1]))
        layers = [feats[n] for n in names] + [p["action_mean"]]
    return {"layers": {str(i): {"kernel": lay["kernel"], "bias": lay["bias"]}
                       for i, lay in enumerate(layers)}}


class UniformReplayBuffer(ReplayBuffer):
    """rejax's replay buffer, sampling minibatches uniformly *with* replacement.

    rejax 0.1.3 samples without replacement through ``jax.random.choice(...,
    replace=False, p=...)`` over the whole buffer, which sorts all ``buffer_size``
    entries for every gradient update: with a 131,072-entry buffer that was most
    of SAC's and DQN's time on this CPU. Uniform sampling with replacement (what
    stable-baselines3 does) costs O(batch) and, for batches far smaller than the
    buffer, draws almost the same minibatches in distribution.
    """

    def sample(self, num: int, rng: jax.Array):
        idx = jax.random.randint(rng, (num,), 0, jnp.maximum(self.num_entries, 1))
        return jax.tree.map(lambda arr: arr[idx], self.data)


def _uniform_sampling(ts: Any) -> Any:
    buf = getattr(ts, "replay_buffer", None)
    if buf is None:
        return ts
    return ts.replace(replay_buffer=UniformReplayBuffer(
        size=buf.size, data=buf.data, index=buf.index, full=buf.full))


class RejaxRunner:
    """Jitted, seed-vmapped pieces of one rejax training run."""

    def __init__(self, algo: str, cfg: dict[str, Any], env: EnvConfig, sim: SimParams,
                 total_timesteps: int):
        self.algo_name = algo
        self.agent = make_algo(algo, cfg, env, sim, total_timesteps)
        self.iters = iterations_per_chunk(algo, self.agent, cfg)
        self.chunk_steps = self.iters * steps_per_iteration(algo, self.agent)
        agent, iters = self.agent, self.iters
        evaluate = make_evaluator(algo, cfg, sim, env)

        def chunk(ts):
            return jax.lax.fori_loop(0, iters, lambda _, s: agent.train_iteration(s), ts)

        def eval_ts(ts):
            return evaluate(extract_net(algo, ts))

        self.init = jax.jit(jax.vmap(lambda k: _uniform_sampling(agent.init_state(k))))
        self.chunk = jax.jit(jax.vmap(chunk))
        self.evaluate = jax.jit(jax.vmap(eval_ts))
        self.nets = jax.jit(jax.vmap(lambda ts: extract_net(algo, ts)))

    def init_state(self, seeds: list[int]):
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        return self.init(keys)

    @staticmethod
    def global_step(ts) -> int:
        return int(jnp.asarray(ts.global_step).reshape(-1)[0])


def train_rejax(algo: str, timesteps: int, seed_list: list[int], cfg: dict[str, Any],
                env: EnvConfig, sim: SimParams, run_dir: Path, observation: str, resume: bool,
                progress, run_args: dict[str, Any], on_eval=None) -> TrainResult:
    """The rejax training loop of :func:`reload.train.train` (in ``run_dir``, locked)."""
    t_start = time.perf_counter()
    runner = RejaxRunner(algo, cfg, env, sim, timesteps)
    ts = runner.init_state(seed_list)
    state_file = run_dir / "state.ckpt"
    start_step = 0
    if resume and state_file.exists():
        meta, arrays = read_file(state_file)
        where = f"checkpoint {str(state_file)!r}"
        if meta.get("kind") != "train_state":
            raise CheckpointError(f"{where}: not a training state")
        theirs = {k: meta["run"].get(k) for k in ("algo", "seeds", "observation", "backend",
                                                   "env_options")}
        mine = {k: run_args[k] for k in theirs}
        if theirs != mine or meta.get("config") != cfg:
            diff = [k for k in theirs if theirs[k] != mine[k]]
            if meta.get("config") != cfg:
                diff.append("config")
            raise CheckpointError(f"{where}: incompatible with this run: {diff} differ "
                                  "from the saved run's (resume with the same arguments)")
        try:
            ts = serialization.from_state_dict(ts, arrays)
        except Exception as e:
            raise CheckpointError(f"{where}: incompatible training state ({e})") from None
        start_step = runner.global_step(ts)
    elif resume:
        print(f"[{algo}] no {state_file} to resume from; starting a new run", file=sys.stderr)
    files = RunFiles(run_dir, algo, "rejax", observation, seed_list,
                     keep_rows_upto=start_step if start_step else None)
    activation, head = activation_of(algo, cfg), HEAD_OF[algo]

    def meta_of(**kw):
        return policy_meta(algo, "rejax", cfg, env, sim, activation=activation, head=head, **kw)

    def evaluate_and_save(ts, step):
        rets = np.asarray(jax.device_get(runner.evaluate(ts))).mean(axis=-1)
        returns = {s: float(r) for s, r in zip(seed_list, rets, strict=True)}
        files.log_eval(step, returns)
        nets = jax.device_get(runner.nets(ts))
        per_seed = {s: jax.tree.map(lambda a, i=i: np.asarray(a[i]), nets)
                    for i, s in enumerate(seed_list)}
        save_policies(files, per_seed, returns, step, meta_of)
        if on_eval is not None:
            on_eval(step, float(np.mean(list(returns.values()))))
        return returns

    def save_state(ts, step):
        meta = {"kind": "train_state", "run": run_args, "config": cfg, "step": step,
                "best": {str(s): b for s, b in files.best.items()}}
        write_file(state_file, meta, serialization.to_state_dict(jax.device_get(ts)))

    planned = planned_steps(timesteps, runner.chunk_steps, start_step)
    prog = Progress(progress, algo, planned, len(seed_list))
    if prog.out is not None and planned != timesteps:
        prog.out(f"[{algo}] " + planned_message(timesteps, runner.chunk_steps, start_step))
    step = start_step
    returns: dict[int, float] = dict(files.last_returns)
    if step == 0:
        returns = evaluate_and_save(ts, 0)
    prog(step, 0.0, float(np.mean(list(returns.values()))) if returns else None)
    n_chunks = 0
    train_time, train_steps = 0.0, 0
    while step < timesteps:
        t0 = time.perf_counter()
        ts = jax.block_until_ready(runner.chunk(ts))
        dt = time.perf_counter() - t0
        step = runner.global_step(ts)
        n_chunks += 1
        if n_chunks > 1:  # the first call includes compilation
            train_time += dt
            train_steps += runner.chunk_steps * len(seed_list)
        rate = (train_steps / train_time if train_time > 0
                else runner.chunk_steps * len(seed_list) / dt)
        last = n_chunks % cfg["train"]["eval_every"] == 0 or step >= timesteps
        if last:
            returns = evaluate_and_save(ts, step)
            save_state(ts, step)
        prog(step, rate, float(np.mean(list(returns.values()))) if returns else None)
    prog.close()
    if not returns:
        returns = evaluate_and_save(ts, step)
    wall = time.perf_counter() - t_start
    if train_time == 0:
        train_time, train_steps = wall, max(step - start_step, 1) * len(seed_list)
    return finish(files, algo, "rejax", observation, seed_list, step, returns, wall,
                  train_steps / train_time)
