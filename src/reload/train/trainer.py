"""``train(...)``: the one training entry point (CLI, reproduce pipeline, users).

A run writes, in ``out_dir``::

    config.yaml            the merged hyperparameters and the run's arguments
    curves.csv             algo, seed, step, eval_return, observation, backend
    tb/                    TensorBoard event files (eval_return per seed and mean)
    seed<S>/last.ckpt      each seed's latest policy; seed<S>/best.ckpt its best
    best.ckpt              the best policy over seeds and evaluations
    state.ckpt             the full training state, for --resume (rejax backend)
    result.json            the summary (also returned as TrainResult)

This module checks the arguments, merges the config, locks the run directory
and hands over to a backend: :func:`reload.train.rejax_backend.train_rejax` or
:func:`reload.train.sb3_backend.train_sb3` (imported when used: torch is heavy).
The plumbing they share is :mod:`reload.train.run`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from reload.fileio import atomic_write_bytes, lock_run_dir
from reload.sim import registry
from reload.sim.params import SimParams
from reload.train.backends import BACKENDS, DEFAULT_BACKEND, selectable_backends
from reload.train.config import ALGORITHMS, ConfigError, EnvConfig, algorithm, load_config
from reload.train.run import TrainResult
from reload.train.spec import RunSpec


def train(
    algo: str,
    timesteps: int,
    seeds: int = 1,
    config: str | Path | dict[str, Any] | None = None,
    out_dir: str | Path | None = None,
    observation: str | None = None,
    backend: str = DEFAULT_BACKEND,
    resume: bool = False,
    progress: bool | Callable[[str], None] = True,
    seed: int = 0,
    env_options: dict[str, Any] | None = None,
    on_eval: Callable[[int, float], None] | None = None,
    worlds: list[dict[str, Any]] | None = None,
    init: str | Path | None = None,
) -> TrainResult:
    """Train ``algo`` (a name of :data:`reload.train.config.ALGORITHMS`: "sac", "ppo", "dqn",
    "ppo-set", "ppo-rnn", "ppo-cnn", or one registered since) for ``timesteps``
    env steps per seed.

    ``seeds`` runs K seeds (``seed, seed + 1, ...``) in parallel (vmapped) with the
    rejax backend, one after the other with sb3. ``config`` is a YAML path or a dict of
    overrides on the packaged defaults. ``observation`` picks the observation format
    (default: "relative", "relative+counts" for ppo-set, "map+counts" for ppo-cnn, which
    reads only the map observations "map" and "map+counts"); SAC and PPO act on the
    continuous twist, DQN on the discrete variant. "ppo-set" and "ppo-rnn" train
    reload's own JAX PPO over target sets (without and with memory,
    :mod:`reload.train.ppo_set`), and "ppo-cnn" the same PPO with a CNN over the
    egocentric map image, whatever ``backend`` says but "sb3". ``env_options``
    sets other SimParams fields. ``worlds`` (ppo-set, ppo-rnn, ppo-cnn) trains in a
    mix of worlds, each a dict of SimParams overrides on top of ``env_options``
    (``{}``: no override), the env batch split evenly among them
    (:func:`reload.train.ppo_set.mix_worlds`). ``init`` (the same three) is a policy
    checkpoint of the same algorithm and network to start from: a fine-tune.
    ``resume`` continues the run in ``out_dir`` from its
    ``state.ckpt``. ``on_eval(step, mean)``, if given, is called after each training
    evaluation with the env steps per seed and the mean evaluation return over seeds
    (sb3: once every seed has that step). Returns a :class:`TrainResult` (paths to
    ``best.ckpt``, curves, TensorBoard events).
    """
    backend, observation = _backend_and_observation(algo, backend, observation)
    if not isinstance(timesteps, int) or isinstance(timesteps, bool) or timesteps < 1:
        raise ConfigError(f"timesteps={timesteps!r}: must be an integer >= 1")
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
        raise ConfigError(f"seeds={seeds!r}: must be an integer >= 1")
    if isinstance(config, dict):
        cfg = load_config(algo, overrides=config)
    else:
        cfg = load_config(algo, config)
    env = EnvConfig.from_config(cfg)  # the env section, read once for the whole run
    if observation == "absolute" and env.features != "raw":
        # polar features are body-frame quantities: the absolute-observation ablation
        # (thesis fig. 5.9) must see only its own observation, scaled
        cfg["env"]["features"] = "raw"
        env = dataclasses.replace(env, features="raw")
    sim_kw = dict(env_options or {})
    sim_kw.update(observation=observation, action=ALGORITHMS[algo].action)
    sim = SimParams().replace(**sim_kw)
    _check_start(algo, backend, cfg, sim, worlds, init)
    run_dir = Path(out_dir or f"runs/{algo}-{backend}-{observation}")
    run_dir.mkdir(parents=True, exist_ok=True)
    check_run_dir(run_dir, resume)
    seed_list = [seed + i for i in range(seeds)]
    run_args = _run_args(algo, timesteps, seed_list, observation, backend, env_options,
                         worlds, init, _input_hashes(config, sim, worlds, init))
    spec = RunSpec(algo=algo, backend=backend, timesteps=timesteps, seeds=tuple(seed_list),
                   cfg=cfg, env=env, sim=sim, run_dir=run_dir, observation=observation,
                   run_args=run_args, resume=resume, progress=progress, on_eval=on_eval,
                   worlds=worlds, init=init)
    # one writer per run directory: a second live train() into it raises RunDirBusy
    with lock_run_dir(run_dir):
        return _train_locked(spec)


def _run_args(algo, timesteps, seed_list, observation, backend, env_options, worlds, init,
              inputs) -> dict[str, Any]:
    """What ``config.yaml`` and ``state.ckpt`` record of the run's arguments."""
    run_args = {"algo": algo, "timesteps": timesteps, "seeds": seed_list,
                "observation": observation, "backend": backend,
                "env_options": env_options or {}}
    # only when used, so that runs without them (and their state files) are unchanged
    if worlds:
        run_args["worlds"] = [dict(w) for w in worlds]
    if init is not None:
        run_args["init"] = str(init)
    if inputs:
        run_args["inputs"] = dict(inputs)
    return run_args


def _backend_and_observation(algo: str, backend: str, observation: str | None
                             ) -> tuple[str, str]:
    """The backend that trains ``algo`` and the observation it reads, checked."""
    spec = algorithm(algo)
    if backend not in selectable_backends():
        raise ConfigError(f"unknown backend {backend!r}: choose one of "
                          f"{selectable_backends()}")
    if backend not in spec.backends:
        if backend != DEFAULT_BACKEND:  # asked for by name: say why not
            raise ConfigError(f"{algo} trains with {BACKENDS[spec.backend].description}; "
                              f"--backend {backend} has no {spec.network} network")
        backend = spec.backend
    observation = spec.observation if observation is None else observation
    if observation not in registry.names("observation"):
        raise ConfigError(f"unknown observation {observation!r}: choose one of "
                          f"{list(registry.names('observation'))}")
    only = spec.observations  # the map images: read by their own algorithm
    if only is not None and observation not in only:
        raise ConfigError(f"{algo} reads a map image: --observation must be one of "
                          f"{list(only)}, not {observation!r}")
    readers = [n for n, a in ALGORITHMS.items() if a.observations and observation in
               a.observations]
    if only is None and readers:
        raise ConfigError(f"observation {observation!r} is a map image: train it with "
                          f"--algo {readers[0]} ({algo} reads a vector observation)")
    return backend, observation


def _check_start(algo, backend, cfg, sim, worlds, init) -> None:
    """Worlds and a start checkpoint only with a backend that trains them (reload's own
    PPO); bad ones fail here, before the run directory."""
    check = BACKENDS[backend].check_start
    if (worlds or init is not None) and check is None:
        own = [n for n, a in ALGORITHMS.items()
               if any(BACKENDS[b].check_start for b in a.backends if b in BACKENDS)]
        raise ConfigError(f"worlds and init (--world, --init) train with reload's own PPO "
                          f"({', '.join(own)}), not {algo} with {backend}")
    if check is not None:
        check(algo, cfg, sim, worlds, init)


#: the files of a training run directory (and of its seeds' subdirectories)
RUN_FILES = ("config.yaml", "state.ckpt", "result.json")


def check_run_dir(run_dir: Path, resume: bool) -> None:
    """Refuse a run directory that holds results of another kind (an evaluation, a
    reproduce pipeline, anything but a training run): ``--resume`` would otherwise
    start a new run beside them, and a new run would mix with them."""
    if not run_dir.is_dir() or any((run_dir / f).exists() for f in RUN_FILES):
        return
    others = sorted(p.name for p in run_dir.iterdir() if not p.name.startswith("."))
    if others:
        shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
        what = "--resume: " if resume else ""
        raise ConfigError(f"{what}{str(run_dir)!r} is not a training run (no "
                          f"{' or '.join(RUN_FILES)}; it holds {shown}): pass the --out of a "
                          "training run, or a new or empty directory")


def _input_hashes(config, sim: SimParams, worlds, init) -> dict[str, str]:
    """sha256 of each file the run reads: the ``--config`` file, the scenario files
    and detector weights of its worlds and the ``--init`` checkpoint (a resume
    refuses an edited one)."""
    from reload import provenance
    from reload.sim.inputs import world_files

    files: list[Any] = [config] if isinstance(config, (str, Path)) else []
    for w in [{}] + list(worlds or []):
        files += world_files(sim.replace(**w))
    if init is not None:
        files.append(init)
    return provenance.input_hashes(files)


def _train_locked(spec: RunSpec) -> TrainResult:
    run_dir, cfg = spec.run_dir, spec.cfg
    state_file = run_dir / "state.ckpt"
    if (state_file.exists() or (run_dir / "result.json").exists()) and not spec.resume:
        raise ConfigError(f"run directory {str(run_dir)!r} already holds a training run; "
                          "pass resume=True (--resume) to continue it or choose another out_dir")
    if not spec.resume or not (run_dir / "config.yaml").exists():
        text = yaml.safe_dump({"run": spec.run_args, "config": cfg}, sort_keys=False)
        atomic_write_bytes(run_dir / "config.yaml", text.encode())

    return BACKENDS[spec.backend].train(spec)
