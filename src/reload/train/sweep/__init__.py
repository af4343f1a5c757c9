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

Its modules: :mod:`~reload.train.sweep.space` (the search space, checked without
Ray), :mod:`~reload.train.sweep.tune` (the trial and the driver on Ray Tune) and
:mod:`~reload.train.sweep.report` (the table, plots, report and best checkpoint).
"""

from reload.train.sweep.report import SweepResult, param_importances, trial_rows, write_results
from reload.train.sweep.space import (
    ASHA_METRIC,
    METRIC,
    TIME_ATTR,
    TYPES,
    Param,
    SweepSpaceError,
    default_space_path,
    load_space,
    overrides_of,
    parse_space,
)
from reload.train.sweep.tune import default_cpus_per_trial, sweep, write_report

__all__ = ["ASHA_METRIC", "METRIC", "TIME_ATTR", "TYPES", "Param", "SweepResult",
           "SweepSpaceError", "default_cpus_per_trial", "default_space_path", "load_space",
           "overrides_of", "param_importances", "parse_space", "sweep", "trial_rows",
           "write_report", "write_results"]
