"""The plumbing of one training run, shared by every backend.

:class:`TrainResult` (what a run returns), :class:`Progress` (the progress
lines), :class:`RunFiles` (curves CSV, TensorBoard events, the best returns so
far), :func:`save_policies` and :func:`finish` (the policy checkpoints and
``result.json``), :func:`policy_meta` (what a policy checkpoint records), the
chunk arithmetic (:func:`planned_steps`) and the training evaluator
(:func:`make_evaluator`, on episodes of its own, seed :data:`EVAL_SEED`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from reload import provenance
from reload.ckpt import CheckpointError, read_file, save_policy, write_file
from reload.fileio import atomic_write, atomic_write_bytes
from reload.policies.trained import HEAD_OF, net_action
from reload.sim.params import SimParams
from reload.sim.rollout import rollout
from reload.train.config import EnvConfig, activation_of
from reload.train.spec import Runner, RunSpec
from reload.train.tracking import log_scalars

#: ``wall_s``: seconds of wall time since the run started (compilation included;
#: a resumed run goes on from where the killed one had got to at its last row)
CURVE_COLUMNS = ["algo", "seed", "step", "eval_return", "observation", "backend", "wall_s"]
EVAL_SEED = 1_000_003  # training evaluations use their own episodes, not the harness's


@dataclasses.dataclass
class TrainResult:
    """What a training run produced."""

    algo: str
    backend: str
    observation: str
    run_dir: Path
    best_checkpoint: Path
    checkpoints: dict[int, Path]  # seed -> its last checkpoint
    best_checkpoints: dict[int, Path]  # seed -> its best checkpoint
    curves_csv: Path
    tensorboard_dir: Path
    steps: int  # env steps per seed
    seeds: list[int]
    best_eval_return: float
    best_seed: int
    final_eval_returns: dict[int, float]
    wall_time_s: float
    env_steps_per_s: float  # all seeds together, compile time excluded

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return json.loads(json.dumps(d, default=str))


class Progress:
    """Prints one line per chunk, and, should a chunk take longer than
    ``every`` seconds, an estimated line from a watchdog thread in between."""

    def __init__(self, enabled: bool | Callable[[str], None], algo: str, total: int, k: int,
                 every: float = 25.0):
        if callable(enabled):
            self.out = enabled
        elif enabled:
            self.out = lambda s: print(s, file=sys.stderr, flush=True)
        else:
            self.out = None
        self.bar = None
        if enabled is True and sys.stderr.isatty():  # a moving bar (reload.progress)
            from reload.progress import ProgressBar

            self.bar = ProgressBar(f"train {algo}", total, "steps",
                                   status="compiling, first chunk")
            every = 1.0
        self.algo, self.total, self.k, self.every = algo, total, k, every
        self._t0 = time.perf_counter()
        self._last = (self._t0, 0, 0.0, None)
        self._stop = threading.Event()
        if self.out is not None:
            threading.Thread(target=self._watch, daemon=True).start()

    def _watch(self) -> None:
        while not self._stop.wait(1.0):
            t, step, rate, ev = self._last
            now = time.perf_counter()
            if now - t >= self.every and rate > 0:
                est = min(self.total, int(step + rate / self.k * (now - t)))
                self._line(est, rate, ev, "~")
                self._last = (now, est, rate, ev)
            elif now - t >= self.every and self.bar is None:  # XLA still compiling
                self.out(f"[{self.algo}] compiling the training program "
                         f"({now - self._t0:.0f} s so far)")
                self._last = (now, step, rate, ev)

    def close(self) -> None:
        self._stop.set()
        if self.bar is not None:
            self.bar.close()

    def __call__(self, step: int, rate: float, eval_mean: float | None) -> None:
        self._last = (time.perf_counter(), step, rate, eval_mean)
        if self.out is None:
            return
        self._line(step, rate, eval_mean, "")

    def _line(self, step: int, rate: float, eval_mean: float | None, approx: str) -> None:
        self.total = max(self.total, step)  # never more than 100%, whatever the backend did
        left = max(self.total - step, 0)
        eta = left * self.k / rate if rate > 0 else float("nan")
        ev = "-" if eval_mean is None else f"{eval_mean:.1f}"
        if self.bar is not None:
            self.bar.total = self.total
            status = "compiling, first chunk" if rate <= 0 else f"eval return {ev}"
            self.bar.update(step, status, rate=rate / self.k if rate > 0 else None)
            return
        eta_s = "?" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        self.out(f"[{self.algo}] step {approx}{step:,}/{self.total:,} per seed "
                 f"({100 * step / max(self.total, 1):.1f}%) | {rate:,.0f} env-steps/s "
                 f"({self.k} seeds) | ETA {eta_s} | eval return {ev} (mean over seeds)")


class RunFiles:
    """Curves CSV, TensorBoard writer and checkpoints of one run directory."""

    def __init__(self, run_dir: Path, algo: str, backend: str, observation: str,
                 seeds: list[int], keep_rows_upto: int | None):
        self.dir = run_dir
        self.algo, self.backend, self.observation = algo, backend, observation
        self.curves = run_dir / "curves.csv"
        rows = []
        if keep_rows_upto is not None and self.curves.is_file():
            with open(self.curves, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= keep_rows_upto]
        self._write_rows(rows, "w")
        self._t0 = time.perf_counter()
        self._wall_offset = max((float(r.get("wall_s") or 0.0) for r in rows), default=0.0)
        self.best = {s: -math.inf for s in seeds}
        last = max((int(r["step"]) for r in rows), default=None)
        self.last_returns = {int(r["seed"]): float(r["eval_return"]) for r in rows
                             if int(r["step"]) == last}
        for r in rows:
            s = int(r["seed"])
            if s in self.best:
                self.best[s] = max(self.best[s], float(r["eval_return"]))
        self.tb_dir = run_dir / "tb"
        try:
            from tensorboardX import SummaryWriter

            self.tb = SummaryWriter(str(self.tb_dir))
        except ImportError:  # tensorboardX is a dependency; be lenient anyway
            self.tb = None

    def _write_rows(self, rows: list[dict[str, Any]], mode: str) -> None:
        # the whole file is small; rewrite atomically so it is never half-written
        old = []
        if mode == "a" and self.curves.is_file():
            with open(self.curves, newline="") as f:
                old = list(csv.DictReader(f))

        def write(tmp: str) -> None:
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS, restval="")
                w.writeheader()
                w.writerows(old + rows)

        atomic_write(self.curves, write)

    def log_eval(self, step: int, returns: dict[int, float]) -> None:
        wall = self._wall_offset + time.perf_counter() - self._t0
        rows = [dict(algo=self.algo, seed=s, step=step, eval_return=f"{r:.4f}",
                     observation=self.observation, backend=self.backend, wall_s=f"{wall:.1f}")
                for s, r in returns.items()]
        self._write_rows(rows, "a")
        scalars = {f"eval_return/seed{s}": float(r) for s, r in returns.items()}
        scalars["eval_return/mean"] = float(np.mean(list(returns.values())))
        if self.tb is not None:
            for tag, value in scalars.items():
                self.tb.add_scalar(tag, value, step)
            self.tb.flush()
        log_scalars(scalars, step)  # the same scalars to a --track run, if one is open

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def policy_meta(algo: str, backend: str, cfg: dict[str, Any], env: EnvConfig, sim: SimParams,
                seed: int, step: int, eval_return: float, best_return: float, activation: str,
                head: str) -> dict[str, Any]:
    """The meta of a policy checkpoint written during training (see
    :mod:`reload.policies.trained` for how it is read)."""
    return {
        "algo": algo, "backend": backend, "config": cfg, "sim": sim.to_dict(),
        "seed": seed, "step": step, "eval_return": eval_return, "best_eval_return": best_return,
        "eval_episodes": cfg["train"]["eval_episodes"], "activation": activation, "head": head,
        "normalize": env.normalize, "features": env.features,
    }


def save_policies(files: RunFiles, nets: dict[int, Any], returns: dict[int, float],
                  step: int, meta_of: Callable[..., dict[str, Any]]) -> None:
    """Each seed's ``last.ckpt``, and its ``best.ckpt`` when its return improved."""
    for s, net in nets.items():
        r = returns[s]
        improved = r > files.best[s]
        files.best[s] = max(files.best[s], r)
        meta = meta_of(seed=s, step=step, eval_return=r, best_return=files.best[s])
        d = files.dir / f"seed{s}"
        save_policy(d / "last.ckpt", net, meta)
        if improved or not (d / "best.ckpt").is_file():
            save_policy(d / "best.ckpt", net, meta)


def finish(files: RunFiles, algo: str, backend: str, observation: str, seeds: list[int],
           steps: int, last_returns: dict[int, float], wall: float, rate: float) -> TrainResult:
    """The run's ``best.ckpt`` (the best evaluation over seeds) and ``result.json``."""
    best_seed = max(seeds, key=lambda s: files.best[s])
    src = files.dir / f"seed{best_seed}" / "best.ckpt"
    atomic_write_bytes(files.dir / "best.ckpt", src.read_bytes())
    files.close()
    res = TrainResult(
        algo=algo, backend=backend, observation=observation, run_dir=files.dir,
        best_checkpoint=files.dir / "best.ckpt",
        checkpoints={s: files.dir / f"seed{s}" / "last.ckpt" for s in seeds},
        best_checkpoints={s: files.dir / f"seed{s}" / "best.ckpt" for s in seeds},
        curves_csv=files.curves, tensorboard_dir=files.tb_dir, steps=steps, seeds=seeds,
        best_eval_return=float(files.best[best_seed]), best_seed=best_seed,
        final_eval_returns=last_returns, wall_time_s=wall, env_steps_per_s=rate)
    atomic_write_bytes(files.dir / "result.json",
                       json.dumps({**res.to_json(), **provenance.simulator()},
                                  indent=2).encode())
    return res


def planned_steps(timesteps: int, chunk_steps: int, start_step: int = 0) -> int:
    """The env steps per seed the rejax loop will have trained at its end: whole chunks
    from ``start_step`` until ``timesteps`` is reached (``start_step`` if already)."""
    left = max(timesteps - start_step, 0)
    return start_step + -(-left // chunk_steps) * chunk_steps


def planned_message(timesteps: int, chunk_steps: int, start_step: int = 0) -> str:
    """The line saying what :func:`planned_steps` rounded ``timesteps`` up to."""
    planned = planned_steps(timesteps, chunk_steps, start_step)
    if planned <= start_step:
        return (f"nothing to train: the run is at step {start_step:,} per seed, "
                f"--timesteps is {timesteps:,}")
    since = f" from step {start_step:,}" if start_step else ""
    return (f"training {planned:,} steps per seed: --timesteps {timesteps:,} rounded up to "
            f"whole chunks of {chunk_steps:,} (train.chunk_steps){since}")


def make_evaluator(algo: str, cfg: dict[str, Any], sim: SimParams, env: EnvConfig | None = None,
                   *, activation: str | None = None):
    """``eval(net) -> (E,) returns`` on fixed episodes (one seed, jittable).

    ``E`` is ``cfg``'s ``train.eval_episodes``; the network acts as its checkpoint
    will (``env``, by default read from ``cfg``; ``activation``, by default
    :func:`~reload.train.config.activation_of`)."""
    if env is None:
        env = EnvConfig.from_config(cfg)
    n = int(cfg["train"]["eval_episodes"])
    act_kw = dict(activation=activation or activation_of(algo, cfg), head=HEAD_OF[algo],
                  normalize=env.normalize, features=env.features)
    def evaluate(net):
        def act(k, obs, carry, state):
            return net_action(net, obs, sim, **act_kw), carry

        return evaluation_returns(act, (), sim, n)

    return evaluate


def evaluation_returns(act: Callable, carry: Any, sim: SimParams, episodes: int) -> jax.Array:
    """``(episodes,)`` returns of ``act`` (as :func:`reload.sim.rollout.rollout` takes
    it, starting from memory ``carry``) on the training evaluation's own fixed
    episodes: stream keys ``split(PRNGKey(EVAL_SEED), episodes)``, not the
    harness's seeds, the same for every backend. The policies evaluated are
    deterministic, so the policy key is a constant. Jittable."""
    keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), episodes)
    unused = jax.random.PRNGKey(0)
    return jax.vmap(lambda k: rollout(k, unused, act, carry, sim).final.episode_return)(keys)


def _resume_state(runner: Runner, ts: Any, spec: RunSpec) -> tuple[Any, int]:
    """``(ts, start step)``: the saved training state of ``spec.run_dir`` when resuming
    (refused, naming what differs, unless the run's arguments and config match), else
    ``ts`` at step 0."""
    algo, cfg, run_args, resume = spec.algo, spec.cfg, spec.run_args, spec.resume
    state_file = spec.run_dir / "state.ckpt"
    start_step = 0
    if resume and state_file.exists():
        meta, arrays = read_file(state_file)
        where = f"checkpoint {str(state_file)!r}"
        if meta.get("kind") != "train_state":
            raise CheckpointError(f"{where}: not a training state")
        theirs = {k: meta["run"].get(k) for k in ("algo", "seeds", "observation", "backend",
                                                   "env_options", "worlds", "init",
                                                   "inputs")}
        mine = {k: run_args.get(k) for k in theirs}
        if theirs != mine or meta.get("config") != cfg:
            diff = [k for k in theirs if theirs[k] != mine[k]]
            if meta.get("config") != cfg:
                diff.append("config")
            why = ""
            if "inputs" in diff:  # name the file whose content changed
                why = f": {provenance.input_difference(theirs['inputs'], mine['inputs'])}"
            raise CheckpointError(f"{where}: incompatible with this run: {diff} differ "
                                  f"from the saved run's{why} (resume with the same arguments)")
        try:
            ts = serialization.from_state_dict(ts, arrays)
        except Exception as e:
            raise CheckpointError(f"{where}: incompatible training state ({e})") from None
        start_step = runner.global_step(ts)
    elif resume:
        print(f"[{algo}] no {state_file} to resume from; starting a new run", file=sys.stderr)
    return ts, start_step


def train_chunked(runner: Runner, spec: RunSpec, meta_of: Callable[..., dict[str, Any]]
                  ) -> TrainResult:
    """The training loop of every backend whose whole training runs under ``jit`` with
    the seeds vmapped: chunks of ``runner.chunk_steps`` env steps per seed, an
    evaluation (logged, policies saved, ``on_eval`` called) and the full training
    state (``state.ckpt``, for resume) every ``train.eval_every`` chunks and at the
    end. ``runner`` gives ``init_state(seeds)``, ``chunk(ts)``, ``evaluate(ts)`` ((K, E)
    returns), ``nets(ts)`` (the acting networks, seed axis first),
    ``global_step(ts)``, ``extra_meta(ts)`` (per seed, what its checkpoints' meta
    adds) and ``chunk_steps``; ``meta_of(seed=, step=, eval_return=, best_return=)``
    is a policy checkpoint's meta (:class:`reload.train.spec.Runner`)."""
    t_start = time.perf_counter()
    algo, backend, timesteps, seed_list, cfg = (spec.algo, spec.backend, spec.timesteps,
                                                spec.seed_list, spec.cfg)
    observation, progress, on_eval = spec.observation, spec.progress, spec.on_eval
    ts = runner.init_state(seed_list)
    ts, start_step = _resume_state(runner, ts, spec)
    state_file = spec.run_dir / "state.ckpt"
    files = RunFiles(spec.run_dir, algo, backend, observation, seed_list,
                     keep_rows_upto=start_step if start_step else None)

    def evaluate_and_save(ts, step):
        rets = np.asarray(jax.device_get(runner.evaluate(ts))).mean(axis=-1)
        returns = {s: float(r) for s, r in zip(seed_list, rets, strict=True)}
        files.log_eval(step, returns)
        nets = jax.device_get(runner.nets(ts))
        per_seed = {s: jax.tree.map(lambda a, i=i: np.asarray(a[i]), nets)
                    for i, s in enumerate(seed_list)}
        extra = dict(zip(seed_list, runner.extra_meta(ts), strict=True))
        save_policies(files, per_seed, returns, step,
                      lambda **kw: {**meta_of(**kw), **extra[kw["seed"]]})
        if on_eval is not None:
            on_eval(step, float(np.mean(list(returns.values()))))
        return returns

    def save_state(ts, step):
        meta = {"kind": "train_state", "run": spec.run_args, "config": cfg, "step": step,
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
    return finish(files, algo, backend, observation, seed_list, step, returns, wall,
                  train_steps / train_time)
