"""The files ``reload detector calibrate`` writes: the fit as a params file that
``-e @FILE`` and ``--world @FILE`` read (:func:`reload.sim.params.read_params_file`),
with its provenance, and the measured tables beside it as JSON."""

from __future__ import annotations

import datetime
import math
import os
from pathlib import Path
from typing import Any

import yaml

from reload import provenance
from reload.fileio import atomic_write_json, atomic_write_text
from reload.sim.inputs import detector_weights
from reload.sim.params import PARAMS_FORMAT, PARAMS_FORMAT_VERSION, SimParams

PARAMS_NAME = "params.yaml"
TABLES_NAME = "calibration.json"
FIGURE_NAME = "calibration.png"


def check_out_dir(out: Path) -> Path:
    """Make ``out`` (a directory) or raise an ``OSError`` naming why it cannot be
    written, before any measuring is done."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} is a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OSError(f"--out {str(out)!r}: cannot create it ({e.strerror or e})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise PermissionError(f"--out {str(out)!r}: not writable")
    return out


def weights_digest(params: SimParams) -> dict[str, Any] | None:
    """The detector's weights file and its sha256, for a detector that keeps its
    weights file's path in ``weights_path`` (the learned and YOLO detectors do);
    None for one without (the formula)."""
    path = detector_weights(params)
    return None if path is None else {"path": str(path), "sha256": provenance.sha256_file(path)}


def fitted_world(report: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """The calibrated world's SimParams fields: the options the calibration ran
    under (``base``, e.g. a world size; not the detector), the formula detector and
    the fitted fields."""
    fields = {k: v for k, v in base.items() if k != "detector"}
    fields["detector"] = "formula"
    fields.update({k: float(v) for k, v in report["fit"]["values"].items()})
    return fields


def _plain(x: Any) -> Any:
    """JSON/YAML-ready: NaN -> None, tuples -> lists, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def provenance_of(report: dict[str, Any], params: SimParams, command: str) -> dict[str, Any]:
    """Where a fit comes from: detector, its weights' digest, scenes, seed, the
    measured detection rate, versions, machine, time and command."""
    measured = report["tables"]["measured"]
    return {
        "detector": params.detector, "weights": weights_digest(params),
        "scenes": report["scenes"], "seed": report["seed"],
        "distance_range": [report["edges"]["distance"][0], report["edges"]["distance"][-1]],
        "bins": {"distance": len(report["edges"]["distance"]) - 1,
                 "angle": len(report["edges"]["angle"]) - 1},
        "fit": {k: report["fit"][k] for k in ("distance_share", "se", "rms", "bins",
                                                "detections")},
        "detection_rate": measured["overall"]["detection_rate"],
        "detection_rate_by_distance": measured["by_distance"]["detection_rate"],
        "command": command, "versions": provenance.versions(), "machine": provenance.machine(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write(out: Path, report: dict[str, Any], params: SimParams, base: dict[str, Any],
          command: str) -> tuple[Path, Path]:
    """Write ``out/params.yaml`` (the calibrated world and its provenance) and
    ``out/calibration.json`` (the report: fit and every table), atomically."""
    prov = provenance_of(report, params, command)
    doc = {"format": PARAMS_FORMAT, "format_version": PARAMS_FORMAT_VERSION,
           "description": f"the formula fitted to detector {params.detector!r} "
                          f"(reload detector calibrate)",
           "params": fitted_world(report, base), "provenance": prov}
    head = ("# A reload params file: the thesis's formula fitted to a detector.\n"
            "# Use it with -e @THIS_FILE (reload evaluate, train, play, record) or "
            "--world @THIS_FILE.\n")
    p = atomic_write_text(Path(out) / PARAMS_NAME,
                          head + yaml.safe_dump(_plain(doc), sort_keys=False))
    t = atomic_write_json(Path(out) / TABLES_NAME, _plain(dict(report, provenance=prov)))
    return p, t
