"""Running a sweep on Ray Tune: one trial trains one config (its seeds vmapped),
reporting after every evaluation; Optuna proposes configs, ASHA stops laggards;
:func:`sweep` drives it and resumes a killed one.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import json
import logging
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from reload.fileio import DiskFull, atomic_write_text
from reload.train.config import ConfigError, load_config
from reload.train.sweep.report import SweepResult, trial_rows, write_results
from reload.train.sweep.space import (
    ASHA_METRIC,
    METRIC,
    TIME_ATTR,
    Param,
    SweepSpaceError,
    baseline_point,
    default_space_path,
    overrides_of,
    parse_space,
)
from reload.train.sweep.state import (
    has_state,
    put_back_whole,
    set_aside_forgotten,
    set_aside_partial,
    whole_state_callback,
)


def _curve_best(run_dir: Path) -> tuple[float, int]:
    """(best mean-over-seeds evaluation, its step) in a run's curves.csv."""
    path = run_dir / "curves.csv"
    if not path.is_file():
        return -math.inf, 0
    by_step: dict[int, list[float]] = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            by_step.setdefault(int(r["step"]), []).append(float(r["eval_return"]))
    best = (-math.inf, 0)
    for step, rs in sorted(by_step.items()):
        m = sum(rs) / len(rs)
        if m > best[0]:
            best = (m, step)
    return best


def _trial(searched: dict[str, Any], *, spec: dict[str, Any]) -> None:
    """One Ray Tune trial: ``train(...)`` with ``searched``'s values, reporting after every
    evaluation. Resumes its own reload run directory when it is restarted."""
    import ray
    from ray import tune

    from reload.train.trainer import train

    node = ray.get_runtime_context().get_node_id()[:8]  # which Ray node ran it
    space = {k: Param(**{**v, "values": tuple(v["values"])}) for k, v in spec["space"].items()}
    trial_id = tune.get_context().get_trial_id()
    run_dir = Path(spec["runs_dir"]) / trial_id
    overrides = overrides_of(space, searched, spec["base"])
    resume = (run_dir / "config.yaml").is_file()
    best, _ = _curve_best(run_dir) if resume else (-math.inf, 0)
    t0 = time.time()

    def report(step: int, mean: float) -> None:
        nonlocal best
        best = max(best, mean)
        tune.report({TIME_ATTR: int(step), ASHA_METRIC: float(mean), METRIC: float(best),
                     "run_dir": str(run_dir), "trial_wall_s": time.time() - t0, "node": node})

    done = run_dir / "result.json"
    if done.is_file():  # it finished before the sweep was killed: report it, train nothing
        res = json.loads(done.read_text())
        steps, finals = res["steps"], res["final_eval_returns"]
    else:
        r = train(spec["algo"], spec["timesteps"], spec["seeds"], config=overrides,
                  out_dir=run_dir, resume=resume, progress=False, seed=spec["seed"],
                  on_eval=report)
        steps, finals = r.steps, r.final_eval_returns
    best = max(best, _curve_best(run_dir)[0])
    final = sum(finals.values()) / max(len(finals), 1)
    tune.report({TIME_ATTR: int(steps), ASHA_METRIC: float(final), METRIC: float(best),
                 "run_dir": str(run_dir), "trial_wall_s": time.time() - t0, "done": True,
                 "node": node})


# --------------------------------------------------------------------------- stopping
class SweepStopped(KeyboardInterrupt):
    """SIGTERM or SIGINT (Ctrl-C) stopped the sweep: Ray Tune saved its experiment
    state, the trials were stopped (each keeps its last whole ``state.ckpt``), and
    ``--resume`` continues it. The command line exits with 128 + ``signum``."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _no_tune_loop(signum, frame):  # SIGUSR1's handler until Tune's loop installs its own
    raise SweepStopped(signal.SIGTERM)


class _GracefulStop:
    """Within (main thread only), once :meth:`arm`ed: the first SIGTERM or SIGINT asks
    Ray Tune's loop to stop, the way Tune itself stops on Ctrl-C (Tune's SIGUSR1
    handler: the loop ends, Tune saves the experiment state one last time and stops the
    trials), and its number is kept in ``signals``. A second signal, or one before
    Tune's loop runs, raises :class:`SweepStopped` at once. Tune's own SIGINT handler
    is turned off (``TUNE_DISABLE_SIGINT_HANDLER``): it would return from the loop as if
    the sweep had finished. :meth:`arm` again after ``ray.init``, which sets a SIGTERM
    handler of its own (kill Ray's processes, exit 1)."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1)

    def __init__(self):
        self.signals: list[int] = []
        self.main = threading.current_thread() is threading.main_thread()

    def __enter__(self) -> _GracefulStop:
        if self.main:
            self._old = {s: signal.getsignal(s) for s in self.SIGNALS}
            self._env = os.environ.get("TUNE_DISABLE_SIGINT_HANDLER")
            os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"
            signal.signal(signal.SIGUSR1, _no_tune_loop)
            self.arm()
        return self

    def arm(self) -> None:
        if self.main:
            signal.signal(signal.SIGTERM, self._handler)
            signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame):
        if self.signals or not self.request(frame):
            raise SweepStopped(self.signals[0] if self.signals else signum)
        self.signals.append(signum)

    @staticmethod
    def request(frame=None) -> bool:
        """Ask Tune's loop to stop (its SIGUSR1 handler); False if it is not running.
        From another thread (a log record of Ray's) the handler is reached by sending
        SIGUSR1: it sets a signal handler, which only the main thread may."""
        tune_stop = signal.getsignal(signal.SIGUSR1)
        if not callable(tune_stop) or tune_stop is _no_tune_loop:
            return False
        if threading.current_thread() is threading.main_thread():
            tune_stop(signal.SIGUSR1, frame)
        else:
            os.kill(os.getpid(), signal.SIGUSR1)
        return True

    def __exit__(self, *exc) -> None:
        if not self.main:
            return
        for s, h in self._old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        if self._env is None:
            os.environ.pop("TUNE_DISABLE_SIGINT_HANDLER", None)
        else:
            os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = self._env


def _disk_full(exc: BaseException | None) -> OSError | None:
    """The ``ENOSPC`` error in ``exc``'s chain (Ray wraps a trial's error in a
    ``RayTaskError`` whose ``cause`` is the original), if any."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
            return exc
        exc = getattr(exc, "cause", None) or exc.__cause__ or exc.__context__
    return None


def _disk_full_error(e: OSError) -> DiskFull:
    if isinstance(e, DiskFull):
        return DiskFull(errno.ENOSPC, str(e))
    return DiskFull(errno.ENOSPC, f"no space left on device: Ray Tune could not write "
                    f"'{e.filename}'; free space and rerun with --resume")


class _DiskFullWatch(logging.Filter):
    """On Ray's log handlers while a sweep runs: a record whose error is a full disk
    (a trial's :class:`DiskFull`, Tune's own writes refused with ``ENOSPC``) is kept
    back, its first error remembered (``error``) and Tune's loop asked to stop, so
    that the command ends with one line (the trials after it would only fail the
    same way). After it, Ray's records without an error attached, its narration of
    the stop (Tune's "Stop signal received", "Trials did not complete", a trial's
    result file it cannot parse, cut short by the full disk), are kept back too: the
    one line says what happened. Other records pass."""

    def __init__(self):
        super().__init__()
        self.error: OSError | None = None

    def filter(self, record: logging.LogRecord) -> bool:
        e = _disk_full(record.exc_info[1] if record.exc_info else None)
        if e is None:
            return (self.error is None or record.exc_info is not None
                    or not record.name.startswith("ray"))
        if self.error is None:
            self.error = e
            _GracefulStop.request()
        return False

    def __enter__(self) -> _DiskFullWatch:
        self._on = [logging.getLogger(n) for n in ("", "ray", "ray.tune")]
        self._on += [h for lg in self._on for h in lg.handlers]
        for x in self._on:
            x.addFilter(self)
        return self

    def __exit__(self, *exc) -> None:
        for x in self._on:
            x.removeFilter(self)


# --------------------------------------------------------------------------- the sweep
def default_cpus_per_trial(seeds: int) -> int:
    """CPUs Ray reserves per trial: its vmapped seeds use every core XLA gets, so two
    (or one per seed, up to the machine's cores)."""
    return max(1, min(os.cpu_count() or 1, max(2, seeds)))


def _init_ray(address: str | None, quiet: bool) -> bool:
    """Start a local Ray on 127.0.0.1 (no dashboard), or join ``address``. Returns
    whether this call started/connected it (and so should shut it down)."""
    import logging

    import ray

    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # with verbose=0: no Tune tables
    kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=not quiet,
                              logging_level=logging.WARNING, configure_logging=True)
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(address="local", _node_ip_address="127.0.0.1", num_cpus=os.cpu_count() or 1,
                 object_store_memory=200 * 1024**2, **kw)
    return True


def _cluster_cpus() -> int:
    import ray

    return int(ray.cluster_resources().get("CPU", os.cpu_count() or 1))


@dataclasses.dataclass(frozen=True)
class SweepArgs:
    """A sweep's arguments as ``sweep.json`` keeps them (``--resume`` reads them back)."""

    algo: str
    trials: int
    timesteps: int
    seeds: int
    seed: int
    base: dict[str, Any]
    space_data: Any
    grace: float
    reduction_factor: float
    baseline: bool
    search_seed: int

    @property
    def steps(self) -> int:
        """The env steps per seed a full trial trains: ``timesteps`` rounded up to whole
        chunks of ``train.chunk_steps`` (what ASHA's rungs and the report count)."""
        from reload.train.run import planned_steps

        return planned_steps(self.timesteps, int(self.base["train"]["chunk_steps"]))

    def check(self) -> None:
        for name in ("trials", "timesteps", "seeds"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(f"{name}={v!r}: must be an integer >= 1")
        if not 0 < self.grace <= 1:
            raise ConfigError(f"grace={self.grace!r}: must be in (0, 1]")


def plan_line(args: SweepArgs, limit: int, cpus: int, out: Path) -> str:
    """The line a sweep starts with: what each trial trains (the steps that run, and
    what ``--timesteps`` was rounded up from when it was)."""
    chunk = int(args.base["train"]["chunk_steps"])
    rounded = (f" (--timesteps {args.timesteps:,} rounded up to whole chunks of {chunk:,}, "
               "train.chunk_steps)" if args.steps != args.timesteps else "")
    return (f"[sweep] {args.trials} trials of {args.algo}, {args.steps:,} steps x "
            f"{args.seeds} seed(s) each{rounded}, {limit} at a time ({cpus} CPU(s) per "
            f"trial) -> {out}")


def _read_space(algo: str, space: str | Path | None) -> Any:
    sp = Path(space) if space is not None else default_space_path(algo)
    try:
        return yaml.safe_load(sp.read_text())
    except OSError as e:
        raise SweepSpaceError(f"sweep space {str(sp)!r}: cannot be read ({e})") from None
    except yaml.YAMLError as e:
        raise SweepSpaceError(f"sweep space {str(sp)!r}: invalid YAML ({e})") from None


def _arguments(out: Path, resume: bool, given: dict[str, Any], say: Callable[[str], None]
               ) -> tuple[SweepArgs, bool]:
    """The sweep's arguments: saved in ``out`` when resuming (they win over the ones
    given), else the given ones; and whether this is a resume."""
    args_file = out / "sweep.json"
    if resume and args_file.is_file():
        saved = json.loads(args_file.read_text())
        saved.pop("steps_per_trial", None)
        differ = [k for k in ("algo", "trials") if given[k] is not None and given[k] != saved[k]]
        if differ:
            say(f"[sweep] resuming {out}: its saved {differ} win over the ones given")
        return SweepArgs(**saved), True
    if resume:
        say(f"[sweep] nothing to resume in {out}; starting a new sweep")
    algo, config = given["algo"], given.pop("config")
    if algo is None or given["trials"] is None:
        raise ConfigError("sweep: algo and trials are required for a new sweep")
    if (out / "tune").exists() or args_file.exists():
        raise ConfigError(f"sweep directory {str(out)!r} already holds a sweep; pass "
                          "resume=True (--resume) to continue it or choose another out_dir")
    base = (load_config(algo, config) if not isinstance(config, dict)
            else load_config(algo, overrides=config))
    space_data = _read_space(algo, given.pop("space"))
    return SweepArgs(base=base, space_data=space_data, **given), False


def _import_tune():
    try:
        import optuna
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch
    except ImportError as e:
        raise ConfigError(f"reload sweep needs Ray Tune and Optuna: pip install "
                          f"'reload[sweep]' ({e})") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # A resumed trial reports again from Tune's iteration 1 (the trial keeps its own
    # state.ckpt, not a Tune checkpoint), and OptunaSearch gives Optuna that iteration
    # as the step: Optuna keeps the value it has for the step and warns, once a report,
    # in the middle of the sweep's output. Its sampler reads only a trial's final
    # value, which the resumed run reports, so the warning says nothing to a user.
    warnings.filterwarnings("ignore", category=UserWarning, module=r"optuna\.",
                            message=r"The reported value is ignored because this `step=")
    return tune, ASHAScheduler, OptunaSearch


def _param_space(params: dict[str, Param]) -> dict[str, Any]:
    return {k: p.tune_domain() for k, p in params.items()}


def _tuner(args: SweepArgs, params: dict[str, Param], out: Path, resume: bool, limit: int,
           trainable, callbacks, say: Callable[[str], None]):
    """A new ``tune.Tuner`` for the sweep, or the restored one of a killed sweep."""
    tune, ASHAScheduler, OptunaSearch = _import_tune()
    exp_dir = out / "tune"
    put_back_whole(exp_dir)  # a state a full disk or a kill cut short
    if resume and set_aside_partial(exp_dir):
        say(f"[sweep] Tune's state in {exp_dir} was never written whole (the disk filled, or "
            "the sweep stopped, before its first whole checkpoint): starting the sweep again; "
            "its files are kept in .partial-*")
    if resume and has_state(exp_dir) and tune.Tuner.can_restore(str(exp_dir)):
        say(f"[sweep] resuming {exp_dir} (Tuner.restore)")
        # param_space again: without it a restored Tuner's searcher has a search space
        # only if its saved state is restored (else Optuna's suggest fails: "no search
        # space has been defined")
        return tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                  resume_errored=True, param_space=_param_space(params))
    points = baseline_point(params, args.base) if args.baseline else None
    searcher = OptunaSearch(metric=METRIC, mode="max", seed=args.search_seed,
                            points_to_evaluate=[points] if points else None)
    scheduler = ASHAScheduler(time_attr=TIME_ATTR, metric=ASHA_METRIC, mode="max",
                              max_t=args.steps, grace_period=max(1, int(args.steps * args.grace)),
                              reduction_factor=args.reduction_factor, stop_last_trials=False)
    run_config = tune.RunConfig(name="tune", storage_path=str(out), verbose=0,
                                callbacks=[*callbacks, whole_state_callback(exp_dir)],
                                failure_config=tune.FailureConfig(max_failures=1))
    return tune.Tuner(
        trainable, param_space=_param_space(params),
        # reuse_actors: a trial runs in the process of one that ended, where JAX and
        # reload are imported and the programs of the same shapes are compiled
        tune_config=tune.TuneConfig(search_alg=searcher, scheduler=scheduler,
                                    num_samples=args.trials, max_concurrent_trials=limit,
                                    reuse_actors=True),
        run_config=run_config)


def _sweep_bar(progress: bool | None, total: int):
    """``(bar, stop)``: a bar over every trial's steps (rich on a terminal) and the
    heartbeat's stop, or ``(None, None)`` unless ``progress is True``."""
    if progress is not True:
        return None, None
    from reload.progress import ProgressBar, heartbeat

    bar = ProgressBar("sweep", total, "steps", status="starting")
    return bar, heartbeat(bar)


def _fit(tuner, bar, stop_beat):
    """Tune's ``fit()``, the bar closed after it: ``(grid, error)``, where ``error`` is
    the first full-disk error (Tune then stopped its loop; ``grid`` may be None)."""
    grid = None
    with _DiskFullWatch() as disk:
        try:
            grid = tuner.fit()
        except Exception as e:  # noqa: BLE001 - re-raised unless the disk filled
            # after a full disk, Tune's own failure (a file of its cut short) is its
            # consequence, not a second error
            if disk.error is None and _disk_full(e) is None:
                raise
            disk.error = disk.error or _disk_full(e)
        finally:
            if bar is not None:
                stop_beat()
                bar.close()
    if disk.error is None and grid is not None:  # a trial's full disk Ray did not log
        disk.error = next((d for d in (_disk_full(err) for err in grid.errors) if d), None)
    return grid, disk.error


def sweep(algo: str | None = None, space: str | Path | None = None, trials: int | None = None,
          out_dir: str | Path = "runs/sweep", *, timesteps: int = 1_000_000, seeds: int = 1,
          seed: int = 0, config: str | Path | dict[str, Any] | None = None,
          address: str | None = None, resume: bool = False,
          cpus_per_trial: int | None = None, concurrency: int | None = None,
          grace: float = 0.25, reduction_factor: float = 2.0, baseline: bool = True,
          search_seed: int = 0, progress: bool | Callable[[str], None] = True) -> SweepResult:
    """Run a Ray Tune sweep of ``trials`` configs of ``algo`` over the search ``space``
    (a YAML path; default the packaged ``reload/configs/sweeps/ALGO.yaml``), each
    trained for ``timesteps`` env steps per seed (rounded up to whole chunks of
    ``train.chunk_steps``, as every training run is; the output and report give the
    steps that run) with ``seeds`` seeds, into ``out_dir``.

    ``config`` is the base training config (a YAML path or overrides) the space's values
    are set on. ``address`` joins a running Ray cluster (default: start a local one on
    127.0.0.1). ``resume`` continues the sweep in ``out_dir`` (its saved arguments win).
    ``cpus_per_trial`` (default :func:`default_cpus_per_trial`) and ``concurrency``
    (default: the cluster's CPUs / cpus_per_trial) set how many trials run at once.
    ASHA's first rung is at ``grace`` x the steps per trial. ``baseline`` makes the first
    trial the base config's own values (when the space contains them). Writes the trial
    table, plots, ``report.md`` and ``best.ckpt``; returns a :class:`SweepResult`.
    """
    say = _printer(progress)
    out = Path(out_dir).resolve()
    given = dict(algo=algo, trials=trials, timesteps=timesteps, seeds=seeds, seed=seed,
                 config=config, space=space, grace=grace, reduction_factor=reduction_factor,
                 baseline=baseline, search_seed=search_seed)
    args, resume = _arguments(out, resume, given, say)
    args.check()
    params = parse_space(args.algo, args.space_data, "sweep space", args.base)  # before Ray
    tune = _import_tune()[0]
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        atomic_write_text(out / "space.yaml", yaml.safe_dump(args.space_data, sort_keys=False))
        atomic_write_text(out / "sweep.json", json.dumps(
            {**dataclasses.asdict(args), "steps_per_trial": args.steps}, indent=2))
    spec = dict(algo=args.algo, timesteps=args.timesteps, seeds=args.seeds, seed=args.seed,
                base=args.base, runs_dir=str(out / "runs"),
                space={k: dataclasses.asdict(p) for k, p in params.items()})
    t0 = time.perf_counter()
    with _GracefulStop() as stop:
        started = _init_ray(address, quiet=not progress)
        stop.arm()
        try:
            cpus = cpus_per_trial or default_cpus_per_trial(args.seeds)
            limit = concurrency or max(1, _cluster_cpus() // cpus)
            trainable = tune.with_resources(tune.with_parameters(_trial, spec=spec),
                                            {"cpu": cpus})
            bar, stop_beat = _sweep_bar(progress, args.trials * args.steps)
            tuner = _tuner(args, params, out, resume, limit, trainable,
                           [_Lines(say, bar, args.steps)] if progress else [], say)
            say(plan_line(args, limit, cpus, out))
            grid, disk_error = _fit(tuner, bar, stop_beat)
            put_back_whole(out / "tune")  # Tune's last write of its state, cut short
        finally:
            if started:
                import ray

                ray.shutdown()
    if disk_error is not None:  # Tune stopped at the first full-disk error
        raise _disk_full_error(disk_error)
    if stop.signals:  # Tune saved the experiment, stopped the trials: no report of a part
        raise SweepStopped(stop.signals[0])
    rows = trial_rows(grid, params, args.steps)
    _tidy_forgotten_runs(out / "runs", {r["trial"] for r in rows}, say)
    res = write_results(out, rows, params, algo=args.algo, timesteps=args.timesteps,
                        steps=args.steps, seeds=args.seeds, base=args.base,
                        wall=time.perf_counter() - t0)
    say(f"[sweep] report: {res.report}; best checkpoint: {res.best_checkpoint}")
    return res


def _tidy_forgotten_runs(runs_dir: Path, trials: set[str], say: Callable[[str], None]
                         ) -> None:
    """:func:`~reload.train.sweep.state.set_aside_forgotten` (a trial the disk filled, or
    a stop came, before Tune's state held it: the sweep ran another in its place),
    saying what went where."""
    for run, dest in set_aside_forgotten(runs_dir, trials):
        if dest is None:
            say(f"[sweep] removed {run}: a trial stopped as it started, before Tune's "
                "state held it (another trial ran in its place)")
        else:
            say(f"[sweep] moved {run} to {dest}: a trial stopped before Tune's state held "
                "it (another trial ran in its place); what it trained is kept there")


def write_report(out_dir: str | Path) -> SweepResult:
    """Rewrite a sweep directory's table, plots, ``report.md`` and ``best.ckpt`` from
    the trial results Ray Tune stored there (no Ray cluster needed; trials still
    running or killed count with what they reported)."""
    from ray.tune import ExperimentAnalysis, ResultGrid

    from reload.train.run import planned_steps

    out = Path(out_dir).resolve()
    if not (out / "sweep.json").is_file() or not (out / "tune").is_dir():
        raise ConfigError(f"sweep directory {str(out)!r}: no sweep there (sweep.json, tune/)")
    saved = json.loads((out / "sweep.json").read_text())
    params = parse_space(saved["algo"], saved["space_data"], "sweep space", saved["base"])
    max_t = planned_steps(saved["timesteps"], int(saved["base"]["train"]["chunk_steps"]))
    grid = ResultGrid(ExperimentAnalysis(str(out / "tune")))
    return write_results(out, trial_rows(grid, params, max_t), params, algo=saved["algo"],
                         timesteps=saved["timesteps"], steps=max_t, seeds=saved["seeds"],
                         base=saved["base"], wall=0.0)


def _printer(progress: bool | Callable[[str], None]) -> Callable[[str], None]:
    if callable(progress):
        return progress
    if progress:
        return lambda s: print(s, file=sys.stderr, flush=True)
    return lambda s: None


class _NotPickled:
    """Holds an object of this process only (a progress bar: a lock, a live terminal);
    a pickled copy holds None."""

    def __init__(self, obj):
        self.obj = obj

    def __reduce__(self):
        return (_NotPickled, (None,))


class _Lines:
    """A Tune callback printing one line per finished or failed trial, and moving
    ``bar`` (if any) by each trial's steps as it reports (a finished or stopped trial
    counts all ``steps``: what it leaves is never run)."""

    def __new__(cls, say, bar=None, steps: int = 0):
        from ray.tune import Callback

        done: dict[str, int] = {}
        live = _NotPickled(bar)  # Tune pickles its callbacks with the experiment

        def move(trial, n):
            if live.obj is not None:
                done[trial.trial_id] = n
                live.obj.update(sum(done.values()), f"{len(done)} trial(s) reported")

        class Lines(Callback):
            def on_trial_result(self, iteration, trials, trial, result, **info):
                move(trial, int(result.get(TIME_ATTR, 0)))

            def on_trial_complete(self, iteration, trials, trial, **info):
                move(trial, steps)
                r = trial.last_result or {}
                say(f"[sweep] trial {trial.trial_id} done: best return "
                    f"{r.get(METRIC, float('nan')):.1f} at {r.get(TIME_ATTR, 0):,} steps")

            def on_trial_error(self, iteration, trials, trial, **info):
                say(f"[sweep] trial {trial.trial_id} failed: see {trial.path}")

        return Lines()


# --------------------------------------------------------------------------- results
