"""Writing policy checkpoints (:func:`save_policy`).

The file format is :mod:`reload.ckpt`; loading and acting with a trained policy
is :mod:`reload.policies.trained`. The names below are re-exported from there
for code written against earlier versions (``from reload.train.checkpoint
import load_policy`` keeps working); new code should import them from their
modules.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from reload.ckpt import (
    FORMAT_VERSION,
    MAGIC,
    CheckpointError,
    encode,
    library_versions,
    read_file,
    write_file,
)
from reload.policies.trained import (
    HEAD_OF,
    HEADS,
    PRETRAINED_FILE,
    TrainedPolicy,
    load_policy,
    mlp_apply,
    net_action,
    pretrained_dir,
    pretrained_path,
    pretrained_policy,
)

__all__ = ["FORMAT_VERSION", "HEADS", "HEAD_OF", "MAGIC", "PRETRAINED_FILE", "CheckpointError",
           "TrainedPolicy", "encode", "library_versions", "load_policy", "mlp_apply",
           "net_action", "pretrained_dir", "pretrained_path", "pretrained_policy",
           "read_file", "save_policy", "write_file"]


def save_policy(path: str | os.PathLike, net: Any, meta: dict[str, Any]) -> Path:
    """Write a policy checkpoint (``meta`` must hold algo, sim, activation, head)."""
    meta = dict(meta, kind="policy")
    for k in ("algo", "sim", "activation", "head"):
        if k not in meta:
            raise ValueError(f"save_policy: meta lacks {k!r}")
    return write_file(path, meta, net)
