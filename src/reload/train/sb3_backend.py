"""The stable-baselines3 backend (``--backend sb3``): SB3's SAC, PPO or DQN on the
Gymnasium env (``reload/SimpleSim-v0``, ``reload/SimpleSimDiscrete-v0`` for DQN),
as the thesis trained. Seeds run one after another.

The observation is scaled by the same fixed constants as the rejax backend
(a ``TransformObservation`` wrapper), and after each evaluation the SB3 policy's
acting network is copied into the checkpoint's plain layer list, so its
checkpoints load as the same jittable :class:`~reload.policies.trained.TrainedPolicy`.
``--resume`` reloads each seed's SB3 model zip (``seed<S>/sb3_model.zip``) and
continues its step count; the replay buffer of SAC/DQN is not saved, so an
off-policy run resumes with an empty buffer.

Torch threads: torch's default (one intra-op thread per core) fights JAX's own
thread pools for the same cores and slows small-network SB3 training many
times over (measured: docs/training.md, "stable-baselines3 and torch threads").
Training therefore runs with :func:`torch_threads` threads, 1 unless the config's
``sb3.torch_threads``, the ``RELOAD_TORCH_THREADS`` environment variable or
``OMP_NUM_THREADS`` says otherwise, and torch's count is restored afterwards.
"""

from __future__ import annotations

import contextlib
import os
import time
from typing import Any

import numpy as np

from reload.ckpt import CheckpointError
from reload.fileio import atomic_write
from reload.sim.params import SimParams
from reload.train.config import ConfigError, EnvConfig
from reload.train.run import (
    Progress,
    RunFiles,
    TrainResult,
    finish,
    make_evaluator,
    policy_meta,
    save_policies,
)
from reload.train.spec import RunSpec

TORCH_THREADS_ENV = "RELOAD_TORCH_THREADS"


def torch_threads(configured: Any = None) -> int | None:
    """The intra-op thread count for torch while training beside JAX: ``configured``
    (the config's ``sb3.torch_threads``) if given, else ``$RELOAD_TORCH_THREADS``,
    else None (torch's own choice) when ``OMP_NUM_THREADS`` is set, else 1."""
    where = "config sb3.torch_threads"
    if configured is None and os.environ.get(TORCH_THREADS_ENV, "").strip():
        configured, where = os.environ[TORCH_THREADS_ENV].strip(), TORCH_THREADS_ENV
    if configured is None:
        return None if os.environ.get("OMP_NUM_THREADS", "").strip() else 1
    try:
        n = int(configured)
    except (TypeError, ValueError):
        n = 0
    if isinstance(configured, bool) or n < 1 or str(n) != str(configured).strip():
        raise ConfigError(f"{where}={configured!r}: must be an integer >= 1")
    return n


@contextlib.contextmanager
def _torch_thread_count(n: int | None):
    import torch

    before = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    try:
        yield torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


def env_id(sim: SimParams) -> str:
    """The registered Gymnasium id (:data:`reload.envs.ENV_IDS`) whose options ``sim``
    has, the first that names any (the action format before the observation), else
    the plain ``reload/SimpleSim-v0``; ``gymnasium.make`` is given ``sim`` itself."""
    from reload.envs import ENV_IDS

    for name, options in ENV_IDS.items():
        if options and all(getattr(sim, k) == v for k, v in options.items()):
            return name
    return "reload/SimpleSim-v0"


def make_env(algo: str, sim: SimParams, env_cfg: EnvConfig):
    """The Gymnasium env, its observation mapped to the network input exactly as
    :func:`reload.policies.features.obs_features` does for the rejax backend (if
    ``env_cfg.normalize``), and its reward redistributed if ``env_cfg.reward`` is
    ``"redistributed"`` (:mod:`reload.envs.reward`)."""
    import gymnasium as gym
    import jax

    import reload.envs  # noqa: F401  (registers the ids)
    from reload.envs.reward import reward_part
    from reload.policies.features import feature_size, obs_features

    # a TimeLimit of the run's own max_budget (the id's is the default budget's)
    env = gym.make(env_id(sim), params=sim, max_episode_steps=sim.max_budget)
    features = env_cfg.features
    env = reward_part(env_cfg.reward).wrap_gym(env)
    if env_cfg.normalize:
        fn = jax.jit(lambda o: obs_features(o, sim, features))
        space = gym.spaces.Box(-2.0, 2.0, (feature_size(sim, features),), np.float32)
        env = gym.wrappers.TransformObservation(
            env, lambda o: np.asarray(fn(np.asarray(o, np.float32)), np.float32), space)
    return env


def _linear_layers(modules) -> list[Any]:
    import torch

    return [m for m in modules if isinstance(m, torch.nn.Linear)]


def _activation_name(policy) -> str:
    import torch

    fn = getattr(policy, "activation_fn", torch.nn.ReLU)
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu", torch.nn.SiLU: "swish",
             torch.nn.GELU: "gelu", torch.nn.ELU: "elu", torch.nn.LeakyReLU: "leaky_relu"}
    if fn not in names:
        raise ConfigError(f"sb3 activation_fn {fn.__name__} is not supported for checkpoints")
    return names[fn]


def _acting_layers(pol) -> list[Any]:
    """The linear layers of an SB3 policy's acting network, where its policy class keeps
    them: an actor (SAC's ``SACPolicy``), an actor-critic's policy branch and action
    head (PPO's ``ActorCriticPolicy``), else a Q network (DQN's ``DQNPolicy``)."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    if isinstance(pol, SACPolicy):
        return _linear_layers(pol.actor.latent_pi.modules()) + [pol.actor.mu]
    if isinstance(pol, ActorCriticPolicy):
        return _linear_layers(pol.mlp_extractor.policy_net.modules()) + [pol.action_net]
    return _linear_layers(pol.q_net.q_net.modules())


def _sb3_class(algo: str):
    """stable-baselines3's class of the same name (``ppo``: ``sb3.PPO``)."""
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo.upper(), None)
    if cls is None:
        raise ConfigError(f"--backend sb3: stable-baselines3 has no {algo.upper()}")
    return cls


def extract_net(model) -> tuple[dict[str, Any], str]:
    """The acting network of an SB3 model as ``(layer list, activation)``."""
    pol = model.policy
    layers = _acting_layers(pol)
    net = {"layers": {str(i): {"kernel": lay.weight.detach().cpu().numpy().T.copy(),
                               "bias": lay.bias.detach().cpu().numpy().copy()}
                      for i, lay in enumerate(layers)}}
    return net, _activation_name(pol)


def train_sb3(spec: RunSpec) -> TrainResult:
    """The stable-baselines3 training loop of :func:`reload.train.train` (in
    ``spec.run_dir``, locked), with :func:`torch_threads` torch threads."""
    threads = torch_threads(spec.cfg["sb3"].get("torch_threads"))
    with _torch_thread_count(threads):
        return _train_sb3(spec)


def _eval_callback(BaseCallback, evaluate, prog, eval_every: int, timesteps: int):
    """The sb3 callback class of a run: ``evaluate`` every ``eval_every`` env steps
    (the final one is done after ``learn()``), the model saved then, and a progress
    line every 10 s."""

    class EvalProgress(BaseCallback):
        def __init__(self, seed, zip_path):
            super().__init__()
            self.seed, self.zip_path = seed, zip_path
            self.next_eval = 0
            self.last_print = time.perf_counter()
            self.t0 = time.perf_counter()
            self.s0 = 0
            self.latest = None
            self.last_eval_step = -1

        def _on_training_start(self):
            self.s0 = self.num_timesteps
            self.next_eval = (self.num_timesteps // eval_every + 1) * eval_every

        def _on_step(self):
            n = self.num_timesteps
            now = time.perf_counter()
            if n >= self.next_eval and n < timesteps:  # the final one is done after learn()
                self.latest = evaluate(self.model, self.seed, n)
                self.last_eval_step = n
                self.next_eval += eval_every
                atomic_write(self.zip_path, self.model.save, suffix=".zip")
            if now - self.last_print >= 10.0:
                self.last_print = now
                rate = (n - self.s0) / max(now - self.t0, 1e-9)
                prog(n, rate, self.latest)
            return True

    return EvalProgress


def _train_sb3(spec: RunSpec) -> TrainResult:
    import jax
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    algo, timesteps, seed_list, cfg, env_cfg, sim = (spec.algo, spec.timesteps,
                                                      spec.seed_list, spec.cfg, spec.env,
                                                      spec.sim)
    run_dir, observation, resume, on_eval = (spec.run_dir, spec.observation, spec.resume,
                                             spec.on_eval)
    head = spec.algorithm.head
    sbcfg = cfg["sb3"]
    cls = _sb3_class(algo)
    eval_every = int(cfg["train"]["chunk_steps"]) * int(cfg["train"]["eval_every"])
    eval_every = int(sbcfg.get("eval_freq", eval_every))
    files = RunFiles(run_dir, algo, "sb3", observation, seed_list,
                     keep_rows_upto=None if not resume else 10**18)
    prog = Progress(spec.progress, algo, timesteps, 1)
    if prog.out is not None:
        import torch

        prog.out(f"[{algo}] stable-baselines3 with {torch.get_num_threads()} torch thread(s) "
                 f"(set sb3.torch_threads or ${TORCH_THREADS_ENV} to change)")
    evaluators: dict[str, Any] = {}
    t_start = time.perf_counter()
    total_steps, train_time = 0, 0.0
    last_returns: dict[int, float] = {}
    by_step: dict[int, dict[int, float]] = {}

    def evaluate(model, seed, step):
        net, act = extract_net(model)
        if act not in evaluators:
            evaluators[act] = jax.jit(make_evaluator(algo, cfg, sim, env_cfg, activation=act))
        r = float(np.mean(jax.device_get(evaluators[act](net))))
        files.log_eval(step, {seed: r})
        meta_of = lambda **kw: policy_meta(algo, "sb3", cfg, env_cfg, sim,  # noqa: E731
                                           activation=act, head=head, **kw)
        save_policies(files, {seed: net}, {seed: r}, step, meta_of)
        last_returns[seed] = r
        at_step = by_step.setdefault(step, {})  # seeds train one after the other
        at_step[seed] = r
        if on_eval is not None and len(at_step) == len(seed_list):
            on_eval(step, float(np.mean(list(at_step.values()))))
        return r

    EvalProgress = _eval_callback(BaseCallback, evaluate, prog, eval_every, timesteps)

    for s in seed_list:
        zip_path = run_dir / f"seed{s}" / "sb3_model.zip"
        zip_path.parent.mkdir(parents=True, exist_ok=True)
        env = make_vec_env(lambda: make_env(algo, sim, env_cfg),
                           n_envs=int(sbcfg.get("n_envs", 1)), seed=s)
        kwargs = dict(sbcfg.get("kwargs", {}))
        if resume and zip_path.is_file():
            try:
                model = cls.load(zip_path, env=env, seed=s)
            except Exception as e:
                raise CheckpointError(f"checkpoint {str(zip_path)!r}: cannot be loaded "
                                      f"by stable-baselines3 ({e})") from None
        else:
            model = cls(sbcfg.get("policy", "MlpPolicy"), env, seed=s, verbose=0, **kwargs)
            evaluate(model, s, 0)
        done = model.num_timesteps
        prog(done, 0.0, last_returns.get(s))
        cb = EvalProgress(s, zip_path)
        t0 = time.perf_counter()
        if done < timesteps:
            model.learn(total_timesteps=timesteps - done, callback=cb,
                        reset_num_timesteps=False)
        train_time += time.perf_counter() - t0
        total_steps += model.num_timesteps - done
        evaluate(model, s, model.num_timesteps)  # after the last update of learn()
        atomic_write(zip_path, model.save, suffix=".zip")
        prog(model.num_timesteps, total_steps / max(train_time, 1e-9), last_returns.get(s))
        env.close()
    prog.close()
    wall = time.perf_counter() - t_start
    return finish(files, algo, "sb3", observation, seed_list, timesteps, last_returns, wall,
                  total_steps / max(train_time, 1e-9))
