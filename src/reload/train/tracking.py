"""Experiment tracking beside the run directory's TensorBoard events: ``reload train
--track wandb`` logs the same scalars to Weights & Biases.

It is wandb's own TensorBoard sync (``wandb.init(sync_tensorboard=True)``): every
scalar the run writes to its TensorBoard events (``RUN/tb``) also goes to the wandb
run, so the two never disagree and the training code knows nothing of wandb.
``WANDB_MODE=offline`` keeps the wandb run on disk (``wandb sync`` uploads it later);
``WANDB_PROJECT`` names the project (default ``reload``)."""

from __future__ import annotations

import contextlib
import importlib.util
import os
from collections.abc import Iterator
from typing import Any

TRACKERS = ("wandb",)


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
                     sync_tensorboard=True,
                     reinit="finish_previous")
    ok = False
    try:
        yield run
        ok = True
    finally:
        run.finish(exit_code=0 if ok else 1)
