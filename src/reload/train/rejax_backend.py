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
from typing import Any

import jax
import jax.numpy as jnp
import rejax
from rejax.algos.mixins import OnPolicyMixin
from rejax.buffers import ReplayBuffer

from reload.envs.gymnax_env import SimpleSimGymnax
from reload.sim.params import SimParams
from reload.train.config import ConfigError, EnvConfig, activation_of
from reload.train.run import TrainResult, make_evaluator, policy_meta, train_chunked
from reload.train.spec import RunSpec


def _tuples(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _tuples(v) for k, v in x.items()}
    if isinstance(x, list):
        return tuple(_tuples(v) for v in x)
    return x


_BATCHED: dict[type, type] = {}


def batched_autoreset(cls: type) -> type:
    """The rejax algorithm class ``cls`` stepping its envs with
    :meth:`SimpleSimGymnax.step_batch <reload.envs.gymnax_env.SimpleSimGymnax.step_batch>`
    instead of ``vmap(env.step)``: the same results to the last bit (the test
    trains a chunk both ways), without resetting every env at every step. rejax
    0.1.3 gives no other hook for how its envs are stepped; its ``vmap_step`` is a
    property of the algorithm, so this subclass overrides that property alone
    (its speed: docs/speed.md)."""
    if cls not in _BATCHED:
        def vmap_step(self):
            return self.env.step_batch

        # the same name: rejax names its train-state class after the algorithm's
        _BATCHED[cls] = type(cls.__name__, (cls,), {"vmap_step": property(vmap_step),
                                                    "__module__": __name__})
    return _BATCHED[cls]


def make_algo(algo: str, cfg: dict[str, Any], env_cfg: EnvConfig, sim: SimParams,
              total_timesteps: int, batched: bool = True):
    """The rejax algorithm object for ``algo`` on SimpleSim; with ``batched=False``
    rejax's own class, stepping its envs with ``vmap(env.step)`` (benchmarks, tests)."""
    try:
        env = SimpleSimGymnax(sim, normalize=env_cfg.normalize, features=env_cfg.features,
                              reward=env_cfg.reward)
    except ValueError as e:
        raise ConfigError(f"config section 'env': {e}") from None
    kw = _tuples(dict(cfg["rejax"]))
    kw.update(env=env, env_params=env.default_params, total_timesteps=int(total_timesteps),
              eval_freq=int(cfg["train"]["chunk_steps"]), skip_initial_evaluation=True)
    try:
        cls = rejax.get_algo(algo)
        return (batched_autoreset(cls) if batched else cls).create(**kw)
    except TypeError as e:
        raise ConfigError(f"config section 'rejax' for {algo}: {e}") from None


def steps_per_iteration(agent: Any) -> int:
    """Env steps per seed of one rejax ``train_iteration``: an on-policy algorithm's
    (rejax's ``OnPolicyMixin``: PPO) rollout of ``num_steps`` in each env, else one
    step of each env (SAC, DQN)."""
    if isinstance(agent, OnPolicyMixin):
        return agent.num_envs * agent.num_steps
    return agent.num_envs


def iterations_per_chunk(agent: Any, cfg: dict[str, Any]) -> int:
    return max(1, math.ceil(cfg["train"]["chunk_steps"] / steps_per_iteration(agent)))


def extract_net(ts: Any) -> dict[str, Any]:
    """The acting network of a rejax train state as a plain layer list: its actor's
    (``actor_ts``: SAC, PPO), else its Q network's (``q_ts``: DQN acts by argmax)."""
    if not hasattr(ts, "actor_ts"):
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
        self.iters = iterations_per_chunk(self.agent, cfg)
        self.chunk_steps = self.iters * steps_per_iteration(self.agent)
        agent, iters = self.agent, self.iters
        evaluate = make_evaluator(algo, cfg, sim, env)

        def chunk(ts):
            return jax.lax.fori_loop(0, iters, lambda _, s: agent.train_iteration(s), ts)

        def eval_ts(ts):
            return evaluate(extract_net(ts))

        self.init = jax.jit(jax.vmap(lambda k: _uniform_sampling(agent.init_state(k))))
        self.chunk = jax.jit(jax.vmap(chunk))
        self.evaluate = jax.jit(jax.vmap(eval_ts))
        self.nets = jax.jit(jax.vmap(extract_net))

    def init_state(self, seeds: list[int]):
        """The seeds' initial training states, typed as the chunk returns them: rejax's
        initial state has weakly typed leaves (the reward statistics as Python ints,
        SAC's ``log_alpha``), so the chunk, the evaluation and the network extraction
        would each compile twice, for the first state and again for every later one.
        The values are the same (an int 0 is a float 0.0)."""
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        ts = self.init(keys)
        out = jax.eval_shape(self.chunk, ts)
        return jax.tree.map(lambda x, o: jnp.asarray(x, o.dtype), ts, out)

    def extra_meta(self, ts) -> list[dict[str, Any]]:
        """Nothing beyond :func:`~reload.train.run.policy_meta`, for each seed."""
        return [{} for _ in range(int(jnp.asarray(ts.global_step).reshape(-1).shape[0]))]

    @staticmethod
    def global_step(ts) -> int:
        return int(jnp.asarray(ts.global_step).reshape(-1)[0])


def train_rejax(spec: RunSpec) -> TrainResult:
    """The rejax training loop of :func:`reload.train.train` (in ``spec.run_dir``, locked)."""
    algo, cfg, env, sim = spec.algo, spec.cfg, spec.env, spec.sim
    runner = RejaxRunner(algo, cfg, env, sim, spec.timesteps)
    activation, head = activation_of(algo, cfg), spec.algorithm.head

    def meta_of(**kw):
        return policy_meta(algo, "rejax", cfg, env, sim, activation=activation, head=head, **kw)

    return train_chunked(runner, spec, meta_of)
