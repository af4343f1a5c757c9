"""The checkpoint file format (``.ckpt``): bytes on disk, nothing about what they hold.

A checkpoint file is::

    RELOAD-CKPT 1\\n            magic line and format version
    <sha256 hex of payload>\\n
    <payload>                  flax msgpack: {"meta": JSON text, "arrays": arrays}

``meta`` records what the file is (``kind``: ``"policy"`` or ``"train_state"``)
and, for a policy, the algorithm, backend, the whole training config, the seed,
the step count, the latest (and best) evaluation return, the SimParams the
policy was trained on, and the package and library versions. For a policy the
arrays are the network as a plain layer list (``kernel``/``bias`` per dense
layer, flax layout ``(in, out)``), whichever library trained it, so one JAX
function acts for rejax and stable-baselines3 alike
(:mod:`reload.policies.trained`). Files are written atomically (temp file in
the same folder, then ``os.replace``).

A file that is not a checkpoint, is truncated, fails its checksum, or does not
match what this version of reload can load (another format version, a
simulator semantics it no longer simulates, or a numerics version it does not
know) raises :class:`CheckpointError`
naming the file and the reason.

``sim_numerics`` records the simulator's numerics version
(:data:`~reload.sim.core.NUMERICS_VERSION`) the file was written under. Files of
numerics 1 (written before the field existed, or with 1) load: the semantics are
the same, only the random stream and the float code differ, so such a policy acts
as trained; its figures are measured again under the current numerics. The meta
of a file read without the field says ``sim_numerics: 1``.

Low level: this module imports nothing of reload but the simulator's versions,
provenance and file writing, so that acting (:mod:`reload.policies`),
evaluating and training can all read and write checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from reload import provenance
from reload.fileio import atomic_write_bytes
from reload.versions import NUMERICS_VERSION, SEMANTICS_VERSION

MAGIC = b"RELOAD-CKPT"
FORMAT_VERSION = 1
#: The numerics versions whose checkpoints this reload loads (all share the semantics).
KNOWN_NUMERICS = (1, 2)


class CheckpointError(RuntimeError):
    """A checkpoint file cannot be loaded (the message names the file and why)."""


def library_versions() -> dict[str, str]:
    """Versions of reload and the libraries a checkpoint depends on."""
    return provenance.versions(provenance.TRAINING_PACKAGES)


def _to_numpy(tree: Any) -> Any:
    return jax.tree.map(lambda a: np.asarray(a), tree)


def encode(meta: dict[str, Any], arrays: Any) -> bytes:
    """The bytes of a checkpoint file holding ``meta`` (JSON-able) and ``arrays``."""
    payload = serialization.msgpack_serialize(
        {"meta": json.dumps(meta, sort_keys=True), "arrays": _to_numpy(arrays)})
    digest = hashlib.sha256(payload).hexdigest().encode()
    return MAGIC + b" " + str(FORMAT_VERSION).encode() + b"\n" + digest + b"\n" + payload


def write_file(path: str | os.PathLike, meta: dict[str, Any], arrays: Any) -> Path:
    """Write a checkpoint (policy or training state) atomically."""
    meta = dict(meta)
    meta.setdefault("sim_semantics", SEMANTICS_VERSION)
    meta.setdefault("sim_numerics", NUMERICS_VERSION)
    meta.setdefault("versions", library_versions())
    meta.setdefault("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    atomic_write_bytes(path, encode(meta, arrays))
    return Path(path)


def read_file(path: str | os.PathLike) -> tuple[dict[str, Any], Any]:
    """``(meta, arrays)`` of a checkpoint file, or :class:`CheckpointError`."""
    path = Path(path)
    where = f"checkpoint {str(path)!r}"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise CheckpointError(f"{where}: is a directory, not a checkpoint file "
                              "(pass e.g. RUN_DIR/best.ckpt)") from None
    except OSError as e:
        raise CheckpointError(f"{where}: cannot be read ({e})") from None
    header, sep, rest = data.partition(b"\n")
    if not sep or not header.startswith(MAGIC):
        raise CheckpointError(f"{where}: not a reload checkpoint (bad magic header; "
                              f"expected a file written by `reload train`)")
    try:
        version = int(header[len(MAGIC):].strip())
    except ValueError:
        raise CheckpointError(f"{where}: corrupted header {header[:40]!r}") from None
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{where}: incompatible format version {version}; this reload "
                              f"reads version {FORMAT_VERSION}")
    digest, sep, payload = rest.partition(b"\n")
    if not sep or len(digest) != 64:
        raise CheckpointError(f"{where}: truncated (no checksum line)")
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise CheckpointError(f"{where}: truncated or corrupted (checksum mismatch: "
                              f"{len(payload)} payload bytes do not match the recorded sha256)")
    try:
        obj = serialization.msgpack_restore(payload)
        meta = json.loads(obj["meta"])
        arrays = obj["arrays"]
    except Exception as e:  # a checksum-valid payload that does not decode
        raise CheckpointError(f"{where}: corrupted payload ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or "kind" not in meta:
        raise CheckpointError(f"{where}: incompatible: metadata lacks 'kind'")
    semantics = meta.get("sim_semantics", 1)  # reload 0.1 wrote none
    if semantics != SEMANTICS_VERSION:
        made_by = meta.get("versions", {}).get("reload", "an unknown version")
        raise CheckpointError(
            f"{where}: written by reload {made_by} for simulator semantics {semantics}; this "
            f"reload simulates semantics {SEMANTICS_VERSION} (the thesis's motion order and "
            "under-the-robot rule, see CHANGELOG.md), on which that policy was never trained. "
            "Retrain it with `reload train` (a resumed run cannot carry over either)")
    numerics = meta.setdefault("sim_numerics", 1)  # numerics 1 wrote none
    if numerics not in KNOWN_NUMERICS or isinstance(numerics, bool):
        made_by = meta.get("versions", {}).get("reload", "an unknown version")
        raise CheckpointError(
            f"{where}: written by reload {made_by} under simulator numerics {numerics!r}; "
            f"this reload knows numerics {', '.join(map(str, KNOWN_NUMERICS))} "
            f"(it computes {NUMERICS_VERSION}). Upgrade reload to load it")
    return meta, arrays


def save_policy(path: str | os.PathLike, net: Any, meta: dict[str, Any]) -> Path:
    """Write a policy checkpoint (``meta`` must hold algo, sim, activation, head)."""
    meta = dict(meta, kind="policy")
    for k in ("algo", "sim", "activation", "head"):
        if k not in meta:
            raise ValueError(f"save_policy: meta lacks {k!r}")
    return write_file(path, meta, net)
