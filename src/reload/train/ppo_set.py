"""PPO over target sets, with or without memory (``--algo ppo-set``, ``--algo ppo-rnn``),
and over map images (``--algo ppo-cnn``).

Written with flax and optax in the PureJaxRL manner, because rejax's PPO takes
only MLPs and has no recurrent variant: the whole training loop (rollouts on the
JAX core, advantage estimation, minibatch updates) runs under ``jit``, the seeds
under ``vmap``, and :func:`reload.train.run.train_chunked` drives it in chunks
with the evaluation, checkpoints and resume every backend shares.

The network is :class:`reload.policies.networks.SetActorCritic`: permutation
invariant over the target slots, so one network acts with any number of
targets; ``ppo-rnn`` adds a GRU after the pooling. ``ppo-cnn`` swaps in
:class:`reload.policies.networks.CNNActorCritic`, which reads the egocentric
image of a map observation (:mod:`reload.sim.map_obs`); everything else (the
loop, the losses, the checkpoints) is the same. The recurrent update runs the
network over each env's whole rollout (backpropagation through time over
``ppo.num_steps`` steps), its memory reset where an episode ended; minibatches are
groups of envs. Without recurrence, minibatches are random transitions.

Rewards: the config's ``env.reward`` (``redistributed`` by default, same returns
as the thesis's, see :mod:`reload.envs.reward`), scaled by a running standard
deviation of the discounted return (as rejax's and SB3's reward normalisation).
Episodes end by their budget, which the observation holds, so the end is
treated as terminal for bootstrapping (as the gymnax env does).

**A mix of worlds** (``worlds``, ``reload train --world``): the env batch is split
into one contiguous group of envs per world (as evenly as the batch allows), each
group stepped with its own :class:`SimParams`, so one network learns in several
worlds at once (for example the thesis's, solid targets and unknown targets). A
group keeps its world for the whole run; what the network reads (the observation's
layout and scales) must be the same in every world, and the training evaluation is
the mean over the worlds of their evaluation episodes. **A start** (``init``): the
actor-critic parameters of a checkpoint of the same network replace the fresh ones
(with a fresh optimiser, reward scale and learning-rate schedule): a fine-tune.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from reload.envs.reward import reward_part
from reload.policies import networks
from reload.sim import core
from reload.sim.params import SimParams
from reload.train.config import ALGORITHMS, ConfigError, EnvConfig
from reload.train.run import TrainResult, evaluation_returns, policy_meta, train_chunked
from reload.train.spec import RunSpec

#: SimParams fields that change what the network reads (the observation's layout,
#: scales and decoding): the worlds of a mix must agree on them (set them with -e)
NETWORK_FIELDS = ("observation", "action", "max_targets", "num_classes", "world_size",
                  "max_budget", "fov", "under_robot_eps", "robot_radius")
#: ppo-cnn's convolutions, (features, kernel, stride) each (recorded in every checkpoint)
CNN_CONVS = ((16, 4, 4), (32, 3, 2))


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """The config's ``ppo`` section (every key required; the packaged YAMLs hold
    the defaults)."""

    num_envs: int
    num_steps: int
    num_epochs: int
    num_minibatches: int
    learning_rate: float
    anneal_lr: bool
    max_grad_norm: float
    gamma: float
    gae_lambda: float
    clip_eps: float
    ent_coef: float
    vf_coef: float
    normalize_rewards: bool
    hidden: int
    activation: str

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> PPOConfig:
        sec = cfg.get("ppo")
        if not isinstance(sec, dict):
            raise ConfigError("config section 'ppo' must be a mapping")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for k in sec:
            if k not in fields:
                raise ConfigError(f"config ppo.{k}: unknown key; valid keys: {sorted(fields)}")
        out = {}
        for name, f in fields.items():
            if name not in sec:
                raise ConfigError(f"config ppo.{name}: missing")
            v = sec[name]
            want = {"int": int, "float": float, "bool": bool, "str": str}[f.type]
            if want is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, want) or (want is int and isinstance(v, bool)):
                raise ConfigError(f"config ppo.{name}={v!r}: must be a {f.type}")
            out[name] = v
        c = cls(**out)
        for name in ("num_envs", "num_steps", "num_epochs", "num_minibatches", "hidden"):
            if getattr(c, name) < 1:
                raise ConfigError(f"config ppo.{name}={getattr(c, name)}: must be >= 1")
        if c.num_envs % c.num_minibatches:
            raise ConfigError(f"config ppo.num_minibatches={c.num_minibatches}: must divide "
                              f"ppo.num_envs={c.num_envs}")
        if c.activation not in networks.ACTIVATIONS:
            raise ConfigError(f"config ppo.activation={c.activation!r}: one of "
                              f"{sorted(networks.ACTIVATIONS)}")
        return c


@dataclasses.dataclass(frozen=True)
class Network:
    """A network this PPO trains (an :attr:`AlgoSpec.network <reload.train.config.AlgoSpec>`
    kind): ``config(ppo)`` is the ``network`` meta of its checkpoints
    (:func:`reload.policies.networks.network_from_config` builds it from that), and
    ``host_loop`` says that its updates are driven from Python, one jitted call per
    minibatch, and its seeds vmapped only when there are several: XLA's CPU backend
    runs the gradients of convolutions many times slower inside a loop (a scan) than
    at the top level of a program, and with the batched kernels a vmap over the
    network's parameters makes (measured in docs/map-observation.md)."""

    config: Any
    host_loop: bool = False


#: the networks of reload's own PPO, by kind
NETWORKS: dict[str, Network] = {
    "set": Network(lambda p: {"kind": "set", "hidden": p.hidden, "recurrent": False,
                              "activation": p.activation}),
    "rnn": Network(lambda p: {"kind": "set", "hidden": p.hidden, "recurrent": True,
                              "activation": p.activation}),
    "cnn": Network(lambda p: {"kind": "cnn", "hidden": p.hidden, "recurrent": False,
                              "activation": p.activation,
                              "convs": [list(c) for c in CNN_CONVS]}, host_loop=True),
}


def network_of(algo: str) -> Network:
    """The network ``algo`` trains with this PPO, or :class:`ConfigError` if none."""
    spec = ALGORITHMS.get(algo)
    if spec is None or "jax" not in spec.backends or spec.network not in NETWORKS:
        own = [n for n, a in ALGORITHMS.items() if "jax" in a.backends]
        raise ConfigError(f"SetPPO: algo {algo!r} must be one of {own}")
    return NETWORKS[spec.network]


def network_config(algo: str, ppo: PPOConfig) -> dict[str, Any]:
    """The ``network`` meta of this run's checkpoints."""
    return network_of(algo).config(ppo)


class RunningStats(NamedTuple):
    mean: jax.Array
    var: jax.Array
    count: jax.Array


class TrainState(NamedTuple):
    params: Any
    opt_state: Any
    env_state: Any  # core.SimState (N, ...); with a mix of worlds, a tuple, one per group
    env_key: jax.Array  # (N, 2) stream keys
    obs: jax.Array  # (N, obs_size)
    prev_done: jax.Array  # (N,) bool: the current obs starts an episode
    h: jax.Array  # (N, hidden) recurrent state after the last step
    disc_return: jax.Array  # (N,) discounted return, for the reward scale
    stats: RunningStats
    rng: jax.Array
    global_step: jax.Array  # () env steps per seed
    update: jax.Array  # () updates done


class Transition(NamedTuple):
    obs: jax.Array
    h_in: jax.Array
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


def _gauss_logp(a, mu, log_std):
    return jnp.sum(-0.5 * ((a - mu) / jnp.exp(log_std)) ** 2 - log_std
                   - 0.5 * math.log(2 * math.pi), axis=-1)


def _update_stats(s: RunningStats, x: jax.Array) -> RunningStats:
    """Welford's parallel update with a batch ``x``."""
    b_mean, b_var, b_n = jnp.mean(x), jnp.var(x), x.size
    delta = b_mean - s.mean
    tot = s.count + b_n
    mean = s.mean + delta * b_n / tot
    m2 = s.var * s.count + b_var * b_n + delta**2 * s.count * b_n / tot
    return RunningStats(mean, m2 / tot, tot)


def _one_or_vmap(f):
    """``jax.vmap(f)`` over seeds, but with one seed ``f`` itself on the squeezed
    inputs: XLA's CPU convolutions are several times slower with the batched kernels
    that a vmap over the network's parameters makes (docs/map-observation.md). The
    shapes are static under jit, so this is decided when tracing."""
    vf = jax.vmap(f)

    def g(*args):
        if jax.tree.leaves(args)[0].shape[0] != 1:
            return vf(*args)
        out = f(*jax.tree.map(lambda a: a[0], args))
        return jax.tree.map(lambda a: a[None], out)

    return g


def mix_worlds(sim: SimParams, worlds: list[dict[str, Any]] | None
               ) -> tuple[SimParams, list[SimParams]]:
    """``(network sim, [one SimParams per world])`` of a run: each world is ``sim``
    with its overrides (``[]`` or None: the one world ``sim``). The network's sim is
    ``sim`` with ``known_targets`` off if any world has it off (its decoding then
    skips the empty slots of unknown targets; a known target's slot is never all
    zeros, :func:`reload.sim.observations.known_slots`). Raises :class:`ConfigError`
    naming the world whose options are invalid or change what the network reads."""
    if not worlds:
        return sim, [sim]
    sims = []
    for i, w in enumerate(worlds):
        if not isinstance(w, dict):
            raise ConfigError(f"world {i + 1} ({w!r}): must be a mapping of SimParams fields")
        where = f"world {i + 1} ({format_world(w)})"
        bad = [k for k in w if k in NETWORK_FIELDS and w[k] != getattr(sim, k, None)]
        if bad:
            raise ConfigError(f"{where}: {bad} change what the network reads; every world "
                              "of a mix must agree on them (set them with -e for all)")
        try:
            sims.append(sim.replace(**w))
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from None
    net = sim.replace(known_targets=all(s.known_targets for s in sims))
    return net, sims


def format_world(overrides: dict[str, Any]) -> str:
    """A world's options as ``--world`` takes them: ``KEY=VALUE,...``, or ``plain``."""
    if not overrides:
        return "plain"
    return ",".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}"
                    for k, v in overrides.items())


def parse_world(text: str) -> dict[str, Any]:
    """``--world`` text -> SimParams overrides: ``plain`` (none), or
    ``KEY=VALUE[,KEY=VALUE...]``; a :class:`ConfigError` names the bad item (an
    empty text is one: the plain world is written ``plain``)."""
    from reload.sim.params import ParamError, parse_options

    text = text.strip()
    if not text:  # an unset shell variable, most likely: not silently the plain world
        raise ConfigError("--world '': empty; pass --world plain for the world of -e alone")
    if text == "plain":
        return {}
    try:
        return parse_options([t for t in text.split(",") if t.strip()],
                             where=f"--world {text!r}: item")
    except ParamError as e:
        raise ConfigError(str(e)) from None


def _check_fits(params: Any, init: Any) -> None:
    """Refuse (:class:`ConfigError`, naming the first layer that differs) ``--init``
    parameters that do not fit this run's network (``params``, seeds' axis first)."""
    path_str = jax.tree_util.keystr
    mine = dict(jax.tree_util.tree_flatten_with_path(params)[0])
    theirs = dict(jax.tree_util.tree_flatten_with_path(init)[0])
    for key in sorted(set(mine) | set(theirs), key=path_str):
        if key not in theirs or key not in mine:
            side = "lacks" if key not in theirs else "has an extra"
            raise ConfigError(f"init: the checkpoint's network {side} layer "
                              f"{path_str(key)} of this run's")
        want, got = tuple(mine[key].shape[1:]), tuple(np.shape(theirs[key]))
        if want != got:
            raise ConfigError(f"init: the checkpoint's layer {path_str(key)} has shape {got}, "
                              f"this run's network needs {want} (another observation or "
                              "network: train from a checkpoint of the same observation)")


def _groups(n: int, k: int) -> list[tuple[int, int]]:
    """``k`` contiguous ``(start, end)`` slices of ``n`` envs, sizes differing by <= 1."""
    if n < k:
        raise ConfigError(f"ppo.num_envs={n}: a mix of {k} worlds needs at least {k} envs")
    edges = [round(i * n / k) for i in range(k + 1)]
    return list(zip(edges[:-1], edges[1:], strict=True))


class SetPPO:
    """The jittable pieces of one run (``init``, ``chunk``, ``evaluate``, ``nets``)."""

    def __init__(self, algo: str, cfg: dict[str, Any], env: EnvConfig, sim: SimParams,
                 total_timesteps: int, worlds: list[dict[str, Any]] | None = None,
                 init_params: Any = None):
        network = network_of(algo)
        # self.sim: what the network reads; self.worlds: one SimParams per env group
        self.sim, self.worlds = mix_worlds(sim, worlds)
        self.algo, self.env = algo, env
        self.init_params = init_params
        self.ppo = p = PPOConfig.from_config(cfg)
        self.groups = _groups(p.num_envs, len(self.worlds))
        self.net_cfg = network_config(algo, p)
        self.module = networks.network_from_config(self.net_cfg)
        self.recurrent = self.net_cfg["recurrent"]
        steps_per_update = p.num_envs * p.num_steps
        self.updates_per_chunk = max(1, math.ceil(int(cfg["train"]["chunk_steps"])
                                                  / steps_per_update))
        self.chunk_steps = self.updates_per_chunk * steps_per_update
        total_updates = max(1, math.ceil(total_timesteps / steps_per_update))
        n_mb = p.num_minibatches
        if p.anneal_lr:
            lr = optax.linear_schedule(p.learning_rate, 0.0, total_updates * p.num_epochs * n_mb)
        else:
            lr = p.learning_rate
        self.tx = optax.chain(optax.clip_by_global_norm(p.max_grad_norm),
                              optax.adam(lr, eps=1e-5))
        self.eval_episodes = int(cfg["train"]["eval_episodes"])
        over_seeds = _one_or_vmap if network.host_loop else jax.vmap
        self.init = jax.jit(over_seeds(self._init))
        if network.host_loop:
            # the updates driven from Python (Network.host_loop): one jitted rollout,
            # then one jitted call per minibatch
            self.collect = jax.jit(over_seeds(self._collect))
            self.shuffle = jax.jit(over_seeds(self._shuffle))
            self.sgd = jax.jit(over_seeds(self._sgd))
            self.finish = jax.jit(over_seeds(self._finish))
            self.chunk = self._chunk_host
        else:
            self.chunk = jax.jit(over_seeds(self._chunk))
        self.evaluate = jax.jit(over_seeds(self._evaluate))
        self.nets = jax.jit(over_seeds(lambda ts: ts.params))

    # ------------------------------------------------------------------ setup
    def init_state(self, seeds: list[int]) -> TrainState:
        ts = self.init(jnp.stack([jax.random.PRNGKey(s) for s in seeds]))
        if self.init_params is None:
            return ts
        _check_fits(ts.params, self.init_params)
        # every seed starts from the given parameters (the seeds' axis is first)
        params = jax.tree.map(
            lambda old, new: jnp.broadcast_to(jnp.asarray(new, old.dtype), old.shape),
            ts.params, self.init_params)
        return ts._replace(params=params, opt_state=jax.jit(jax.vmap(self.tx.init))(params))

    def extra_meta(self, ts: TrainState) -> list[dict[str, Any]]:
        """Per seed: the reward scale its critic's values are in (``reward_std``: the
        rewards were divided by it), for search (:mod:`reload.policies.search`)."""
        var = jax.device_get(ts.stats.var).reshape(-1)
        if not self.ppo.normalize_rewards:
            return [{"reward_std": 1.0} for _ in var]
        return [{"reward_std": float(math.sqrt(float(v) + 1e-8))} for v in var]

    @staticmethod
    def global_step(ts: TrainState) -> int:
        return int(jnp.asarray(ts.global_step).reshape(-1)[0])

    def _init(self, key: jax.Array) -> TrainState:
        p = self.ppo
        k_net, k_env, rng = jax.random.split(key, 3)
        params = networks.init_params(self.net_cfg, k_net, self.sim)
        env_keys = jax.random.split(k_env, p.num_envs)
        env_key, obs, state = self._by_world(
            lambda w, keys, _: jax.vmap(lambda k: core.reset_stream(k, w))(keys), env_keys)
        zeros = jnp.zeros((p.num_envs,), jnp.float32)
        return TrainState(
            params=params, opt_state=self.tx.init(params), env_state=state, env_key=env_key,
            obs=obs, prev_done=jnp.ones((p.num_envs,), bool),
            h=jnp.zeros((p.num_envs, p.hidden), jnp.float32), disc_return=zeros,
            stats=RunningStats(jnp.zeros(()), jnp.ones(()), jnp.full((), 1e-4)),
            rng=rng, global_step=jnp.zeros((), jnp.int32), update=jnp.zeros((), jnp.int32))

    def _apply(self, params, h, obs):
        """Batched network: ``(h', mu, log_std, value)`` for ``obs`` (N, obs_size)."""
        return jax.vmap(lambda hh, o: networks.apply(self.module, params, hh, o, self.sim))(
            h, obs)

    # --------------------------------------------------------------- rollout
    def _env_step(self, ts: TrainState, _):
        p = self.ppo
        rng, k_act = jax.random.split(ts.rng)
        h_in = jnp.where(ts.prev_done[:, None], 0.0, ts.h)
        h, mu, log_std, value = self._apply(ts.params, h_in, ts.obs)
        action = mu + jnp.exp(log_std) * jax.random.normal(k_act, mu.shape)
        logp = _gauss_logp(action, mu, log_std)
        env_key, obs, state, reward, done = self._step_envs(ts.env_key, ts.env_state, action)
        disc = ts.disc_return * p.gamma * (1.0 - ts.prev_done) + reward
        stats = _update_stats(ts.stats, disc) if p.normalize_rewards else ts.stats
        scaled = reward / jnp.sqrt(stats.var + 1e-8) if p.normalize_rewards else reward
        tr = Transition(ts.obs, h_in, action, logp, value, scaled, done)
        ts = ts._replace(env_state=state, env_key=env_key, obs=obs, prev_done=done, h=h,
                         disc_return=disc, stats=stats, rng=rng)
        return ts, tr

    def _by_world(self, f, *batched, states=None):
        """``f(sim, *slices, state)`` for each world's group of envs (``batched``:
        (N, ...) arrays, sliced to the group; ``states``: one env-state tree per
        group, or None). The outputs are concatenated on the env axis, but for
        output 2, the env states, which stay one tree per group (their shapes may
        differ: walls). With one world, ``f`` runs on the whole batch as it is."""
        if len(self.worlds) == 1:
            return f(self.worlds[0], *batched, states)
        outs = [f(w, *(a[i:j] for a in batched), None if states is None else states[g])
                for g, (w, (i, j)) in enumerate(zip(self.worlds, self.groups, strict=True))]
        return tuple(tuple(o[2] for o in outs) if n == 2
                     else jnp.concatenate([o[n] for o in outs]) for n in range(len(outs[0])))

    def _step_envs(self, env_key, env_states, action):
        """Every env's step (auto-reset), each group in its own world, with the
        config's reward: ``(env_key, obs, states, reward, done)``."""
        def one_world(sim, keys, act, before):
            # the same bits as vmap(core.step_autoreset), resetting only the ended envs;
            # training never reads prob_sum (the renderer's), so it is not kept
            env_key, obs, state, reward, done, _ = core.step_autoreset_batch(
                keys, before, act, sim, prob_sum=False)
            pay = reward_part(self.env.reward).step_reward
            reward = jax.vmap(lambda r, s, b: pay(r, s, b, sim))(reward, before,
                                                                 before.budget - 1)
            return env_key, obs, state, reward, done

        return self._by_world(one_world, env_key, action, states=env_states)

    def _gae(self, traj: Transition, last_value: jax.Array):
        p = self.ppo

        def back(carry, tr):
            gae, next_value = carry
            nonterm = 1.0 - tr.done
            delta = tr.reward + p.gamma * next_value * nonterm - tr.value
            gae = delta + p.gamma * p.gae_lambda * nonterm * gae
            return (gae, tr.value), gae

        _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), traj,
                              reverse=True)
        return adv, adv + traj.value

    # ---------------------------------------------------------------- update
    def _loss(self, params, batch: Transition, adv, targets, starts):
        p = self.ppo
        if self.recurrent:
            # re-run the memory over each env's sequence (T, B): reset where an
            # episode starts, from the hidden state stored at the rollout's start
            def step(h, x):
                obs, start = x
                h = jnp.where(start[:, None], 0.0, h)
                h, mu, log_std, v = self._apply(params, h, obs)
                return h, (mu, log_std, v)

            _, (mu, log_std, value) = jax.lax.scan(step, batch.h_in[0], (batch.obs, starts))
        else:
            t, b = batch.obs.shape[:2]
            _, mu, log_std, value = self._apply(params, batch.h_in.reshape(t * b, -1),
                                                batch.obs.reshape(t * b, -1))
            mu, value = mu.reshape(t, b, -1), value.reshape(t, b)
            log_std = log_std.reshape(t, b, -1)
        logp = _gauss_logp(batch.action, mu, log_std)
        ratio = jnp.exp(logp - batch.logp)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = -jnp.mean(jnp.minimum(ratio * adv,
                                   jnp.clip(ratio, 1 - p.clip_eps, 1 + p.clip_eps) * adv))
        v_clip = batch.value + jnp.clip(value - batch.value, -p.clip_eps, p.clip_eps)
        vf = 0.5 * jnp.mean(jnp.maximum((value - targets) ** 2, (v_clip - targets) ** 2))
        ent = jnp.mean(jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e), axis=-1))
        return pg + p.vf_coef * vf - p.ent_coef * ent

    def _update(self, ts: TrainState, _):
        p = self.ppo
        ts, traj = jax.lax.scan(self._env_step, ts, None, p.num_steps)  # (T, N, ...)
        h_last = jnp.where(ts.prev_done[:, None], 0.0, ts.h)
        _, _, _, last_value = self._apply(ts.params, h_last, ts.obs)
        adv, targets = self._gae(traj, last_value)
        # starts[t] = an episode began at step t (reset the memory there)
        first = jnp.zeros_like(traj.done[:1])
        starts = jnp.concatenate([first, traj.done[:-1]], axis=0)
        grad_fn = jax.grad(self._loss)

        def epoch(carry, _):
            params, opt_state, rng = carry
            rng, k = jax.random.split(rng)
            if self.recurrent:  # minibatches of whole env sequences
                perm = jax.random.permutation(k, p.num_envs).reshape(p.num_minibatches, -1)

                def take(x, idx):
                    return jnp.take(x, idx, axis=1)
            else:  # minibatches of transitions: shuffle the (T x N) grid, keep shape (T', B)
                n = p.num_steps * p.num_envs
                perm = jax.random.permutation(k, n).reshape(p.num_minibatches, -1)

                def take(x, idx):
                    flat = x.reshape((n,) + x.shape[2:])
                    return flat[idx][None]

            def minibatch(carry, idx):
                params, opt_state = carry
                sel = lambda x: take(x, idx)  # noqa: E731
                batch = jax.tree.map(sel, traj)
                g = grad_fn(params, batch, sel(adv), sel(targets), sel(starts))
                upd, opt_state = self.tx.update(g, opt_state, params)
                return (optax.apply_updates(params, upd), opt_state), None

            (params, opt_state), _ = jax.lax.scan(minibatch, (params, opt_state), perm)
            return (params, opt_state, rng), None

        (params, opt_state, rng), _ = jax.lax.scan(
            epoch, (ts.params, ts.opt_state, ts.rng), None, p.num_epochs)
        return ts._replace(params=params, opt_state=opt_state, rng=rng,
                           global_step=ts.global_step + p.num_envs * p.num_steps,
                           update=ts.update + 1), None

    # ------------------------------------- the same update, driven from Python
    def _collect(self, ts: TrainState):
        """The rollout and its advantages (the first half of :meth:`_update`)."""
        p = self.ppo
        ts, traj = jax.lax.scan(self._env_step, ts, None, p.num_steps)
        _, _, _, last_value = self._apply(ts.params, ts.h, ts.obs)
        adv, targets = self._gae(traj, last_value)
        starts = jnp.zeros_like(traj.done)  # no memory to reset
        return ts, traj, adv, targets, starts

    def _shuffle(self, rng):
        """An epoch's minibatches of transitions, as :meth:`_update` draws them."""
        p = self.ppo
        rng, k = jax.random.split(rng)
        n = p.num_steps * p.num_envs
        return rng, jax.random.permutation(k, n).reshape(p.num_minibatches, -1)

    def _sgd(self, params, opt_state, traj, adv, targets, starts, idx):
        """One minibatch's gradient step."""
        n = self.ppo.num_steps * self.ppo.num_envs

        def sel(x):
            return x.reshape((n,) + x.shape[2:])[idx][None]

        g = jax.grad(self._loss)(params, jax.tree.map(sel, traj), sel(adv), sel(targets),
                                 sel(starts))
        upd, opt_state = self.tx.update(g, opt_state, params)
        return optax.apply_updates(params, upd), opt_state

    def _finish(self, ts: TrainState, params, opt_state, rng) -> TrainState:
        p = self.ppo
        return ts._replace(params=params, opt_state=opt_state, rng=rng,
                           global_step=ts.global_step + p.num_envs * p.num_steps,
                           update=ts.update + 1)

    def _chunk_host(self, ts: TrainState) -> TrainState:
        """:meth:`_chunk` as a Python loop over jitted pieces (ppo-cnn)."""
        p = self.ppo
        for _ in range(self.updates_per_chunk):
            ts, traj, adv, targets, starts = self.collect(ts)
            params, opt_state, rng = ts.params, ts.opt_state, ts.rng
            for _ in range(p.num_epochs):
                rng, perm = self.shuffle(rng)
                for j in range(p.num_minibatches):
                    params, opt_state = self.sgd(params, opt_state, traj, adv, targets,
                                                 starts, perm[:, j])
            ts = self.finish(ts, params, opt_state, rng)
        return ts

    def _chunk(self, ts: TrainState) -> TrainState:
        ts, _ = jax.lax.scan(self._update, ts, None, self.updates_per_chunk)
        return ts

    # ------------------------------------------------------------ evaluation
    def _evaluate(self, ts: TrainState) -> jax.Array:
        """(E,) returns of the deterministic policy on the training evaluation's
        fixed episodes (the same keys as every other backend's); with a mix of K
        worlds, (K E,): the same episodes' keys in each world."""
        def act(k, obs, h, state):
            return networks.act(self.module, ts.params, self.recurrent, h, obs, self.sim)

        carry = networks.initial_carry(self.net_cfg)
        # a mix: each world's episodes, its own acting params (the network's decoding
        # is the same in every world, mix_worlds)
        return jnp.concatenate([evaluation_returns(act, carry, w, self.eval_episodes)
                                for w in self.worlds])


def train_set_ppo(spec: RunSpec) -> TrainResult:
    """The ``ppo-set`` / ``ppo-rnn`` / ``ppo-cnn`` training of :func:`reload.train.train`
    (``spec.worlds`` and ``spec.init``: the module docstring)."""
    algo, cfg, env, sim, worlds, init = (spec.algo, spec.cfg, spec.env, spec.sim, spec.worlds,
                                         spec.init)
    timesteps = spec.timesteps
    net_cfg = network_config(algo, PPOConfig.from_config(cfg))
    start = None if init is None else init_network(init, algo, net_cfg)
    runner = SetPPO(algo, cfg, env, sim, timesteps, worlds=worlds, init_params=start)

    def meta_of(**kw):
        meta = policy_meta(algo, "jax", cfg, env, runner.sim, activation=runner.ppo.activation,
                           head=spec.algorithm.head, **kw)
        extra = {"network": runner.net_cfg}
        if worlds:
            extra["worlds"] = [dict(w) for w in worlds]
        if init is not None:
            extra["init"] = str(init)
        return dict(meta, **extra)

    return train_chunked(runner, spec, meta_of)


def init_network(path: str | Path, algo: str, net_cfg: dict[str, Any]) -> Any:
    """The network parameters of policy checkpoint ``path`` to start ``algo``'s run
    from, or :class:`ConfigError` naming the file and what does not match (its
    algorithm, or its network's kind, width, memory or activation)."""
    from reload.ckpt import CheckpointError, read_file

    where = f"--init {str(path)!r}"
    try:
        meta, arrays = read_file(path)
    except CheckpointError as e:
        raise ConfigError(f"{where}: {e}") from None
    if meta.get("kind") == "train_state":
        raise ConfigError(f"{where}: a training state; pass a policy checkpoint "
                          "(RUN/best.ckpt or RUN/seedS/last.ckpt)")
    if meta.get("algo") != algo:
        raise ConfigError(f"{where}: a {meta.get('algo')!r} checkpoint; this run trains {algo}")
    theirs = meta.get("network")
    if theirs != net_cfg:
        raise ConfigError(f"{where}: its network {theirs} differs from this run's {net_cfg} "
                          "(the config's ppo.hidden and ppo.activation set it)")
    return arrays
