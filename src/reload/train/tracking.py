"""Experiment tracking beside the run directory's TensorBoard events: ``reload train
--track wandb`` logs the same scalars to Weights & Biases.

Every scalar the run writes to its TensorBoard events (``RUN/tb``) is handed, in the
same call, to :func:`log_scalars`, which logs it with ``wandb.log`` to the active run
(against the metric ``env_step``, the x-axis of the TensorBoard events). wandb's own
TensorBoard sync (``sync_tensorboard=True``) is not used: it tails the event files from
a thread, and a scalar written just before the run finished could be missed (a test
once lost a tag that way).
``WANDB_MODE=offline`` keeps the wandb run on disk (``wandb sync`` uploads it later);
``WANDB_PROJECT`` names the project (default ``reload``)."""

from __future__ import annotations

import contextlib
import importlib.util
import os
from collections.abc import Iterator
from typing import Any

TRACKERS = ("wandb",)
_ACTIVE: list[Any] = []  # the tracker runs now open (tracking()'s), innermost last


class TrackingError(ValueError):
    """The tracker asked for cannot run (not installed, unknown)."""


@contextlib.contextmanager
def tracking(tracker: str | None, config: dict[str, Any]) -> Iterator[Any]:
    """Within it, a ``tracker`` run (None: nothing) receives every TensorBoard scalar
    written; its files go to wandb's own place, ``./wandb`` (or ``$WANDB_DIR/wandb``),
    not into the run directory, which holds the run alone (``--resume`` checks it)."""
    if tracker is None:
        yield None
        return
    if tracker not in TRACKERS:
        raise TrackingError(f"--track {tracker}: one of {list(TRACKERS)}")
    if importlib.util.find_spec("wandb") is None:
        raise TrackingError("--track wandb needs wandb: pip install 'reload[track]'")
    import wandb

    run = wandb.init(project=os.environ.get("WANDB_PROJECT", "reload"), config=config,
                     reinit="finish_previous")
    run.define_metric("env_step")
    run.define_metric("*", step_metric="env_step")
    _ACTIVE.append(run)
    ok = False
    try:
        yield run
        ok = True
    finally:
        _ACTIVE.remove(run)
        run.finish(exit_code=0 if ok else 1)


def log_scalars(scalars: dict[str, float], step: int) -> None:
    """Log ``scalars`` (TensorBoard tag -> value) at env step ``step`` to the open
    tracker run, if any (called beside every TensorBoard write; nothing otherwise)."""
    for run in _ACTIVE[-1:]:
        run.log({"env_step": step, **scalars})
