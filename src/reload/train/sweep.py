"""Hyperparameter sweeps on Ray Tune: ``reload sweep`` and :func:`sweep`.

Each Ray Tune trial is one config, trained by :func:`reload.train.train` with its K
seeds vmapped in one process; after every training evaluation the trial reports the
mean evaluation return over seeds (``eval_return``), its running best
(``best_return``) and the env steps per seed (``steps``). Optuna
(``OptunaSearch``) proposes the configs and maximises ``best_return``; ASHA stops
trials whose ``eval_return`` lags at its rungs (measured in ``steps``).

Everything lies under the sweep directory ``DIR``::

    sweep.json          the sweep's arguments (``--resume`` reads them back)
    space.yaml          the search space as given
    tune/               Ray Tune's experiment (storage_path): state, trial results
    runs/<trial_id>/    each trial's reload run directory (checkpoints, curves)
    trials.csv, trials.md, returns.png, importance.png, report.md
    best.ckpt           the best trial's best checkpoint, an ordinary reload checkpoint

A killed sweep resumes with ``resume=True`` (``Tuner.restore``); a trial that was
running resumes its reload run from its ``state.ckpt``. Ray and Optuna are the
optional extra ``reload[sweep]``; this module imports them only when a sweep runs,
so the search space can be checked without them (:func:`load_space`).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from reload.fileio import atomic_write, atomic_write_bytes, atomic_write_text
from reload.train.config import ConfigError, check_algo, load_config, merge

TYPES = ("loguniform", "uniform", "int", "choice")
METRIC = "best_return"  # what Optuna maximises: the best mean-over-seeds evaluation so far
ASHA_METRIC = "eval_return"  # what ASHA compares at its rungs: the latest evaluation
TIME_ATTR = "steps"  # env steps per seed


class SweepSpaceError(ConfigError):
    """A sweep's search-space file is invalid (the message names the key)."""


@dataclasses.dataclass(frozen=True)
class Param:
    """One searched hyperparameter: ``key`` is a dotted path into the training config."""

    key: str
    type: str
    low: float | int | None = None
    high: float | int | None = None
    values: tuple[Any, ...] = ()

    @property
    def _plain_choice(self) -> bool:
        return all(isinstance(v, (bool, int, float, str)) for v in self.values)

    def tune_domain(self):
        """The Ray Tune domain (a choice of lists is searched over indices)."""
        from ray import tune

        if self.type == "loguniform":
            return tune.loguniform(self.low, self.high)
        if self.type == "uniform":
            return tune.uniform(self.low, self.high)
        if self.type == "int":
            return tune.randint(self.low, self.high + 1)  # randint's upper end is excluded
        if self._plain_choice:
            return tune.choice(list(self.values))
        return tune.choice(list(range(len(self.values))))

    def optuna_distribution(self):
        import optuna

        if self.type in ("loguniform", "uniform"):
            return optuna.distributions.FloatDistribution(self.low, self.high,
                                                          log=self.type == "loguniform")
        if self.type == "int":
            return optuna.distributions.IntDistribution(self.low, self.high)
        if self._plain_choice:
            return optuna.distributions.CategoricalDistribution(list(self.values))
        return optuna.distributions.CategoricalDistribution(list(range(len(self.values))))

    def to_value(self, searched: Any) -> Any:
        """The config value of what the searcher drew."""
        if self.type == "choice" and not self._plain_choice:
            return copy.deepcopy(self.values[int(searched)])
        if self.type == "int":
            return int(searched)
        return searched

    def to_searched(self, value: Any) -> Any:
        """What the searcher would draw for the config value ``value`` (or KeyError)."""
        if self.type == "choice":
            for i, v in enumerate(self.values):
                if _same(v, value):
                    return v if self._plain_choice else i
            raise KeyError(self.key)
        if not _number(value) or not (self.low <= value <= self.high):
            raise KeyError(self.key)
        return int(value) if self.type == "int" else float(value)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if _number(a) and _number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=0.0)
    return a == b


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _lookup(cfg: dict[str, Any], key: str) -> tuple[bool, Any]:
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _nest(key: str, value: Any) -> dict[str, Any]:
    out: Any = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def overrides_of(space: dict[str, Param], searched: dict[str, Any],
                 base: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``train(config=...)`` overrides of one trial: ``base`` with each drawn value."""
    out = copy.deepcopy(base or {})
    for key, p in space.items():
        out = merge(out, _nest(key, p.to_value(searched[key])))
    return out


def default_space_path(algo: str) -> Path:
    """The packaged search space for ``algo``, ``reload/configs/sweeps/ALGO.yaml``."""
    from importlib import resources

    check_algo(algo)
    return Path(str(resources.files("reload") / "configs" / "sweeps" / f"{algo}.yaml"))


def _bound(key: str, name: str, spec: dict[str, Any]) -> float:
    if name not in spec:
        raise SweepSpaceError(f"sweep space {key}: missing {name!r} (type {spec['type']} "
                              "needs low and high)")
    v = spec[name]
    if isinstance(v, str):  # PyYAML reads 1e-4 (no dot) as a string
        try:
            v = float(v)
        except ValueError:
            pass
    if not _number(v) or not math.isfinite(v):
        raise SweepSpaceError(f"sweep space {key}: {name}={spec[name]!r} is not a number")
    return v


def _compatible(default: Any, value: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return _number(value)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, (list, tuple)):
        return isinstance(value, (list, tuple))
    return default is None or value is None or type(value) is type(default)


def parse_space(algo: str, data: Any, where: str = "sweep space",
                base: str | Path | dict[str, Any] | None = None) -> dict[str, Param]:
    """Check a search space (the YAML's mapping) against ``algo``'s training config
    (packaged defaults merged with ``base``). Raises :class:`SweepSpaceError` naming
    the key: unknown parameter, wrong type, empty range, empty choice list."""
    check_algo(algo)
    cfg = (load_config(algo, overrides=base) if isinstance(base, dict)
           else load_config(algo, base))
    if not isinstance(data, dict) or not data:
        raise SweepSpaceError(f"{where}: expected a non-empty mapping of dotted config keys "
                              "(e.g. rejax.learning_rate) to {type: ..., ...}")
    space: dict[str, Param] = {}
    for key, spec in data.items():
        if not isinstance(key, str):
            raise SweepSpaceError(f"{where}: key {key!r} is not a dotted config key")
        found, default = _lookup(cfg, key)
        if not found:
            raise SweepSpaceError(f"sweep space {key}: unknown parameter (not a key of the "
                                  f"{algo} training config; see reload/configs/{algo}.yaml, "
                                  "or add it with --config first)")
        if isinstance(default, dict):
            raise SweepSpaceError(f"sweep space {key}: is a config section, not a parameter; "
                                  "name one of its keys")
        if not isinstance(spec, dict):
            raise SweepSpaceError(f"sweep space {key}: expected a mapping like "
                                  "{type: uniform, low: 0.1, high: 0.3}, got " + repr(spec))
        t = spec.get("type")
        if t not in TYPES:
            raise SweepSpaceError(f"sweep space {key}: type={t!r}: must be one of {list(TYPES)}")
        allowed = {"type", "values"} if t == "choice" else {"type", "low", "high"}
        extra = set(spec) - allowed
        if extra:
            raise SweepSpaceError(f"sweep space {key}: unexpected field(s) {sorted(extra)} for "
                                  f"type {t} (expected {sorted(allowed)})")
        if t == "choice":
            values = spec.get("values")
            if not isinstance(values, list):
                raise SweepSpaceError(f"sweep space {key}: values={values!r}: must be a list")
            if not values:
                raise SweepSpaceError(f"sweep space {key}: empty choice list (values: [])")
            for v in values:
                if not _compatible(default, v):
                    raise SweepSpaceError(
                        f"sweep space {key}: value {v!r} has the wrong type: the config's "
                        f"{key} is {type(default).__name__} ({default!r})")
            p = Param(key, t, values=tuple(values))
        else:
            low, high = _bound(key, "low", spec), _bound(key, "high", spec)
            if t == "int":
                if not (float(low).is_integer() and float(high).is_integer()):
                    raise SweepSpaceError(f"sweep space {key}: type int needs integer low and "
                                          f"high, got {low!r}, {high!r}")
                low, high = int(low), int(high)
            if low >= high:
                raise SweepSpaceError(f"sweep space {key}: empty range (low={low!r} >= "
                                      f"high={high!r})")
            if t == "loguniform" and low <= 0:
                raise SweepSpaceError(f"sweep space {key}: loguniform needs low > 0, got {low!r}")
            if isinstance(default, bool) or not (_number(default) or default is None):
                raise SweepSpaceError(f"sweep space {key}: wrong type: type {t} draws numbers "
                                      f"but the config's {key} is {default!r}; use choice")
            if t != "int" and isinstance(default, int):
                raise SweepSpaceError(f"sweep space {key}: wrong type: the config's {key} is "
                                      f"an integer ({default!r}); use type int or choice")
            p = Param(key, t, low=low, high=high)
        space[key] = p
    # every corner of the space must still be a valid training config
    for p in space.values():
        corners = p.values if p.type == "choice" else (p.low, p.high)
        for v in corners:
            try:
                load_config(algo, overrides=merge(base if isinstance(base, dict) else {},
                                                   _nest(p.key, v)))
            except ConfigError as e:
                raise SweepSpaceError(f"sweep space {p.key}: value {v!r}: {e}") from None
    return space


def load_space(algo: str, path: str | Path | None = None,
               base: str | Path | dict[str, Any] | None = None) -> dict[str, Param]:
    """Read and check a search-space YAML file (default: the packaged one for
    ``algo``); see :func:`parse_space`."""
    path = Path(path) if path is not None else default_space_path(algo)
    try:
        text = path.read_text()
    except OSError as e:
        raise SweepSpaceError(f"sweep space {str(path)!r}: cannot be read ({e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SweepSpaceError(f"sweep space {str(path)!r}: invalid YAML ({e})") from None
    return parse_space(algo, data, f"sweep space {str(path)!r}", base)


# --------------------------------------------------------------------------- the trial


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


# --------------------------------------------------------------------------- the sweep


@dataclasses.dataclass
class SweepResult:
    """What :func:`sweep` produced (all paths inside ``out_dir``)."""

    out_dir: Path
    best_checkpoint: Path | None
    best_trial: dict[str, Any] | None
    trials: list[dict[str, Any]]
    report: Path
    wall_time_s: float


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


def sweep(algo: str | None = None, space: str | Path | None = None, trials: int | None = None,
          out_dir: str | Path = "runs/sweep", *, timesteps: int = 1_000_000, seeds: int = 1,
          seed: int = 0, config: str | Path | dict[str, Any] | None = None,
          address: str | None = None, resume: bool = False,
          cpus_per_trial: int | None = None, concurrency: int | None = None,
          grace: float = 0.25, reduction_factor: float = 2.0, baseline: bool = True,
          search_seed: int = 0, progress: bool | Callable[[str], None] = True) -> SweepResult:
    """Run a Ray Tune sweep of ``trials`` configs of ``algo`` over the search ``space``
    (a YAML path; default the packaged ``reload/configs/sweeps/ALGO.yaml``), each
    trained for ``timesteps`` env steps per seed with ``seeds`` seeds, into ``out_dir``.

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
    args_file = out / "sweep.json"
    exp_dir = out / "tune"
    if resume and args_file.is_file():
        saved = json.loads(args_file.read_text())
        given = dict(algo=algo, trials=trials, timesteps=timesteps, seeds=seeds)
        algo, trials = saved["algo"], saved["trials"]
        timesteps, seeds, seed = saved["timesteps"], saved["seeds"], saved["seed"]
        base, space_data = saved["base"], saved["space_data"]
        grace, reduction_factor = saved["grace"], saved["reduction_factor"]
        baseline, search_seed = saved["baseline"], saved["search_seed"]
        differ = [k for k, v in given.items() if k in ("algo", "trials") and v is not None
                  and v != saved[k]]
        if differ:
            say(f"[sweep] resuming {out}: its saved {differ} win over the ones given")
    else:
        if resume:
            say(f"[sweep] nothing to resume in {out}; starting a new sweep")
            resume = False
        if algo is None or trials is None:
            raise ConfigError("sweep: algo and trials are required for a new sweep")
        if (exp_dir).exists() or args_file.exists():
            raise ConfigError(f"sweep directory {str(out)!r} already holds a sweep; pass "
                              "resume=True (--resume) to continue it or choose another out_dir")
        base = (load_config(algo, config) if not isinstance(config, dict)
                else load_config(algo, overrides=config))
        sp = Path(space) if space is not None else default_space_path(algo)
        try:
            space_data = yaml.safe_load(sp.read_text())
        except OSError as e:
            raise SweepSpaceError(f"sweep space {str(sp)!r}: cannot be read ({e})") from None
        except yaml.YAMLError as e:
            raise SweepSpaceError(f"sweep space {str(sp)!r}: invalid YAML ({e})") from None
    if not isinstance(trials, int) or isinstance(trials, bool) or trials < 1:
        raise ConfigError(f"trials={trials!r}: must be an integer >= 1")
    if not isinstance(timesteps, int) or isinstance(timesteps, bool) or timesteps < 1:
        raise ConfigError(f"timesteps={timesteps!r}: must be an integer >= 1")
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
        raise ConfigError(f"seeds={seeds!r}: must be an integer >= 1")
    if not 0 < grace <= 1:
        raise ConfigError(f"grace={grace!r}: must be in (0, 1]")
    params = parse_space(algo, space_data, "sweep space", base)  # before Ray starts

    try:
        import optuna
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch
    except ImportError as e:
        raise ConfigError(f"reload sweep needs Ray Tune and Optuna: pip install "
                          f"'reload[sweep]' ({e})") from None

    from reload.train.run import planned_steps

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        atomic_write_text(out / "space.yaml", yaml.safe_dump(space_data, sort_keys=False))
        atomic_write_text(args_file, json.dumps(dict(
            algo=algo, trials=trials, timesteps=timesteps, seeds=seeds, seed=seed, base=base,
            space_data=space_data, grace=grace, reduction_factor=reduction_factor,
            baseline=baseline, search_seed=search_seed), indent=2))
    # the steps a full trial ends at (whole chunks), for ASHA's rungs and the status
    max_t = planned_steps(timesteps, int(base["train"]["chunk_steps"]))

    spec = dict(algo=algo, timesteps=timesteps, seeds=seeds, seed=seed, base=base,
                runs_dir=str(out / "runs"),
                space={k: dataclasses.asdict(p) for k, p in params.items()})
    t0 = time.perf_counter()
    started = _init_ray(address, quiet=not progress)
    try:
        cpus = cpus_per_trial or default_cpus_per_trial(seeds)
        limit = concurrency or max(1, _cluster_cpus() // cpus)
        trainable = tune.with_resources(tune.with_parameters(_trial, spec=spec), {"cpu": cpus})
        callbacks = [_Lines(say)] if progress else []
        run_config = tune.RunConfig(name="tune", storage_path=str(out), verbose=0,
                                    callbacks=callbacks,
                                    failure_config=tune.FailureConfig(max_failures=1))
        if resume and tune.Tuner.can_restore(str(exp_dir)):
            say(f"[sweep] resuming {exp_dir} (Tuner.restore)")
            tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                       resume_errored=True)
        else:
            points = _baseline_point(params, base) if baseline else None
            searcher = OptunaSearch(metric=METRIC, mode="max", seed=search_seed,
                                    points_to_evaluate=[points] if points else None)
            grace_t = max(1, int(max_t * grace))
            scheduler = ASHAScheduler(time_attr=TIME_ATTR, metric=ASHA_METRIC, mode="max",
                                      max_t=max_t, grace_period=grace_t,
                                      reduction_factor=reduction_factor,
                                      stop_last_trials=False)
            tuner = tune.Tuner(
                trainable,
                param_space={k: p.tune_domain() for k, p in params.items()},
                tune_config=tune.TuneConfig(search_alg=searcher, scheduler=scheduler,
                                            num_samples=trials, max_concurrent_trials=limit),
                run_config=run_config)
            say(f"[sweep] {trials} trials of {algo}, {timesteps:,} steps x {seeds} seed(s) "
                f"each, {limit} at a time ({cpus} CPU(s) per trial) -> {out}")
        grid = tuner.fit()
    finally:
        if started:
            import ray

            ray.shutdown()
    rows = trial_rows(grid, params, max_t)
    res = write_results(out, rows, params, algo=algo, timesteps=timesteps, seeds=seeds,
                        base=base, wall=time.perf_counter() - t0)
    say(f"[sweep] report: {res.report}; best checkpoint: {res.best_checkpoint}")
    return res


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
                         timesteps=saved["timesteps"], seeds=saved["seeds"],
                         base=saved["base"], wall=0.0)


def _baseline_point(params: dict[str, Param], base: dict[str, Any]) -> dict[str, Any] | None:
    point = {}
    for key, p in params.items():
        try:
            point[key] = p.to_searched(_lookup(base, key)[1])
        except KeyError:
            return None
    return point


def _printer(progress: bool | Callable[[str], None]) -> Callable[[str], None]:
    if callable(progress):
        return progress
    if progress:
        return lambda s: print(s, file=sys.stderr, flush=True)
    return lambda s: None


class _Lines:
    """A Tune callback printing one line per finished or failed trial."""

    def __new__(cls, say):
        from ray.tune import Callback

        class Lines(Callback):
            def on_trial_complete(self, iteration, trials, trial, **info):
                r = trial.last_result or {}
                say(f"[sweep] trial {trial.trial_id} done: best return "
                    f"{r.get(METRIC, float('nan')):.1f} at {r.get(TIME_ATTR, 0):,} steps")

            def on_trial_error(self, iteration, trials, trial, **info):
                say(f"[sweep] trial {trial.trial_id} failed: see {trial.path}")

        return Lines()


# --------------------------------------------------------------------------- results


def trial_rows(grid, params: dict[str, Param], max_t: int) -> list[dict[str, Any]]:
    """One row per trial of a Ray Tune ``ResultGrid``: its config, best and last
    evaluation, steps, wall time and status."""
    rows = []
    for r in grid:
        m = r.metrics or {}
        cfg = r.config or {}
        trial_id = m.get("trial_id") or Path(r.path).name
        run_dir = Path(m["run_dir"]) if m.get("run_dir") else None
        best = m.get(METRIC)
        df = r.metrics_dataframe
        if df is not None and METRIC in df and len(df):
            best = float(df[METRIC].max())
        steps = int(m.get(TIME_ATTR, 0) or 0)
        if r.error is not None:
            status = "error"
        elif run_dir is not None and (run_dir / "result.json").is_file():
            status = "completed"
        elif steps >= max_t:
            status = "completed"
        else:
            status = "stopped early (ASHA)"
        # Tune names a trial's directory <trainable>_<id>_<N>_<params>: N is its creation order
        order = re.search(rf"{re.escape(str(trial_id))}_(\d+)", Path(r.path).name)
        row = {"trial": trial_id, "_order": int(order.group(1)) if order else 10**9}
        for key, p in params.items():
            row[key] = p.to_value(cfg[key]) if key in cfg else None
        row.update(best_return=None if best is None else float(best),
                   last_return=m.get(ASHA_METRIC), steps=steps,
                   wall_s=float(m.get("time_total_s") or 0.0), status=status,
                   node=m.get("node", ""),
                   run_dir=str(run_dir) if run_dir else "")
        rows.append(row)
    rows.sort(key=lambda r: (r["_order"], r["trial"]))
    for i, row in enumerate(rows):
        row["index"] = i
        del row["_order"]
    return rows


def _best_ckpt_of(run_dir: Path) -> Path | None:
    """The run's best.ckpt, or (a trial stopped before its end) its seeds' best."""
    if (run_dir / "best.ckpt").is_file():
        return run_dir / "best.ckpt"
    from reload.ckpt import CheckpointError, read_file

    best = None
    for p in sorted(run_dir.glob("seed*/best.ckpt")):
        try:
            meta, _ = read_file(p)
        except CheckpointError:
            continue
        r = float(meta.get("best_eval_return", meta.get("eval_return", -math.inf)))
        if best is None or r > best[0]:
            best = (r, p)
    return None if best is None else best[1]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1 else f"{v:.1f}"
    return "-" if v is None else str(v)


def write_results(out: Path, rows: list[dict[str, Any]], params: dict[str, Param], *,
                  algo: str, timesteps: int, seeds: int, base: dict[str, Any],
                  wall: float) -> SweepResult:
    """``trials.csv``, ``trials.md``, ``returns.png``, ``importance.png``, ``report.md``
    and ``best.ckpt`` (atomically copied from the best trial's run)."""
    keys = list(params)
    cols = ["index", "trial", *keys, "best_return", "last_return", "steps", "wall_s", "status",
            "node"]
    point = _baseline_point(params, base)
    for row in rows:
        row["baseline"] = point is not None and all(
            _same(row[k], params[k].to_value(point[k])) for k in keys)

    def write_csv(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=[*cols, "baseline", "run_dir"])
            w.writeheader()
            for row in rows:
                w.writerow({k: json.dumps(row[k]) if isinstance(row[k], (list, dict))
                            else row[k] for k in [*cols, "baseline", "run_dir"]})

    atomic_write(out / "trials.csv", write_csv)
    md = io.StringIO()
    md.write("| " + " | ".join(cols) + " |\n|" + " --- |" * len(cols) + "\n")
    for row in rows:
        cells = [_fmt(row[c]) for c in cols]
        if row["baseline"]:
            cells[1] += " (base config)"
        md.write("| " + " | ".join(cells) + " |\n")
    table = md.getvalue()
    atomic_write_text(out / "trials.md", table)

    scored = [r for r in rows if r["best_return"] is not None and math.isfinite(r["best_return"])]
    best = max(scored, key=lambda r: r["best_return"]) if scored else None
    base_row = next((r for r in rows if r["baseline"]), None)
    best_ckpt = None
    if best is not None and best["run_dir"]:
        src = _best_ckpt_of(Path(best["run_dir"]))
        if src is not None:
            best_ckpt = atomic_write_bytes(out / "best.ckpt", src.read_bytes())
    importances, why = param_importances(rows, params)
    _plot_returns(out / "returns.png", rows)
    _plot_importance(out / "importance.png", importances, why)

    lines = [f"# Sweep report: {algo}", "",
             f"{len(rows)} trials, {timesteps:,} env steps per seed x {seeds} seed(s) each; "
             f"Optuna search maximising the best training evaluation (mean over seeds of "
             f"{base['train']['eval_episodes']} episodes), ASHA early stopping on the latest "
             f"one. Statuses: " + ", ".join(
                 f"{n} {s}" for s, n in sorted(_count(r['status'] for r in rows).items()))
             + (f". Wall time of this invocation: {wall:.0f} s." if wall else "."), ""]
    if best is not None:
        lines += [f"**Best trial** {best['trial']}: best return {best['best_return']:.1f} at "
                  f"{best['steps']:,} steps ({best['status']}); "
                  + ", ".join(f"`{k}` = {_fmt(best[k])}" for k in keys) + ".",
                  f"Its best checkpoint is `best.ckpt` (`reload evaluate -p {out / 'best.ckpt'}`).",
                  ""]
    if base_row is not None and best is not None and base_row is best:
        lines += ["**Base config** (the packaged one unless --config): it is the best trial; "
                  "no searched config beat it under the same budget.", ""]
    elif base_row is not None and best is not None:
        d = (best["best_return"] or 0) - (base_row["best_return"] or 0)
        lines += [f"**Base config** (the packaged one unless --config; trial "
                  f"{base_row['trial']}, same budget): best return "
                  f"{_fmt(base_row['best_return'])} ({base_row['status']}); the best trial is "
                  f"{d:+.1f} {'better' if d > 0 else 'not better' if d < 0 else 'level'}.", ""]
    lines += ["## Trials", "", table, "", "## Return per trial", "", "![returns](returns.png)",
              "", "## Parameter importances", ""]
    if importances:
        lines += [f"Optuna's `get_param_importances` ({why}) on a study rebuilt from the "
                  "trials' best returns:", ""]
        lines += [f"- `{k}`: {v:.3f}" for k, v in importances.items()]
    else:
        lines += [f"Not computed: {why}."]
    lines += ["", "![importance](importance.png)", ""]
    report = atomic_write_text(out / "report.md", "\n".join(lines))
    return SweepResult(out_dir=out, best_checkpoint=best_ckpt, best_trial=best, trials=rows,
                       report=report, wall_time_s=wall)


def _count(items) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return out


def param_importances(rows: list[dict[str, Any]], params: dict[str, Param]
                      ) -> tuple[dict[str, float], str]:
    """Optuna's parameter importances on a study rebuilt from the trials' best returns,
    and the evaluator used (fANOVA with scikit-learn, else PED-ANOVA); empty, with the
    reason, when too few trials were scored."""
    import optuna

    scored = [r for r in rows if r["best_return"] is not None and math.isfinite(r["best_return"])]
    if len(scored) < 2:
        return {}, f"{len(scored)} scored trial(s); at least 2 are needed"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize")
    dists = {k: p.optuna_distribution() for k, p in params.items()}
    for r in scored:
        searched = {k: params[k].to_searched(r[k]) for k in params}
        study.add_trial(optuna.trial.create_trial(params=searched, distributions=dists,
                                                  value=float(r["best_return"])))
    oi = optuna.importance
    try:
        try:  # fANOVA, Optuna's default, needs scikit-learn; PedANOVA does not
            imp, how = oi.get_param_importances(study, evaluator=oi.FanovaImportanceEvaluator(
                seed=0)), "fANOVA"
        except ImportError:
            imp, how = oi.get_param_importances(
                study, evaluator=oi.PedAnovaImportanceEvaluator()), "PED-ANOVA"
    except Exception as e:  # e.g. every trial scored the same
        return {}, f"optuna could not compute them ({type(e).__name__}: {e})"
    return {k: float(v) for k, v in imp.items()}, how


def _plot_returns(path: Path, rows: list[dict[str, Any]]) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    colors = {"completed": "tab:blue", "stopped early (ASHA)": "tab:orange", "error": "tab:red"}
    running = -math.inf
    xs, ys = [], []
    for r in rows:
        b = r["best_return"]
        if b is None or not math.isfinite(b):
            continue
        ax.scatter(r["index"], b, color=colors.get(r["status"], "gray"), zorder=3,
                   marker="*" if r["baseline"] else "o", s=120 if r["baseline"] else 36)
        running = max(running, b)
        xs.append(r["index"])
        ys.append(running)
    if xs:
        ax.step(xs, ys, where="post", color="black", lw=1, label="best so far")
    for s, c in colors.items():
        ax.scatter([], [], color=c, label=s)
    if any(r["baseline"] for r in rows):
        ax.scatter([], [], color="gray", marker="*", s=120,
                   label="base (packaged) config, dashed")
    base = next((r for r in rows if r["baseline"] and r["best_return"] is not None), None)
    if base is not None:
        ax.axhline(base["best_return"], color="gray", ls="--", lw=1)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial (in the order Ray created them)")
    ax.set_ylabel("best training evaluation (mean over seeds)")
    ax.set_title("Return per trial")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")


def _plot_importance(path: Path, importances: dict[str, float], why: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.5), dpi=110)
    ax = fig.add_subplot()
    if importances:
        names = list(importances)[::-1]
        ax.barh(names, [importances[n] for n in names], color="tab:blue")
        ax.set_xlabel(f"importance (Optuna {why}, sums to 1)")
    else:
        ax.text(0.5, 0.5, f"not computed: {why}", ha="center", va="center", wrap=True)
        ax.set_axis_off()
    ax.set_title("Parameter importances")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")
