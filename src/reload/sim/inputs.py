"""The files a world reads: what a result file records by content (sha256,
:func:`reload.provenance.input_hashes`), so that a rerun with an edited file is
told apart from the run it would overwrite or resume."""

from __future__ import annotations

import os
from pathlib import Path

from reload.sim.detectors import detector_of
from reload.sim.params import SimParams
from reload.sim.scenarios import scenario_files


def detector_weights(params: SimParams) -> Path | None:
    """The weights file of the detector ``params`` runs, for a detector that keeps
    its path in ``weights_path`` (the learned, box and YOLO detectors do: a path
    given as ``learned:PATH``, ``frames:PATH`` or ``yolo-frames:PATH``, or the
    shipped weights); None for one without (the formula)."""
    path = getattr(detector_of(params), "weights_path", None)
    if not isinstance(path, (str, os.PathLike)) or not Path(path).is_file():
        return None
    return Path(path)


def world_files(params: SimParams) -> list[Path]:
    """Every file ``params`` reads: its scenario files and its detector's weights."""
    weights = detector_weights(params)
    return scenario_files(params) + ([weights] if weights is not None else [])
