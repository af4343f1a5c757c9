"""Where a result comes from: package versions and the machine, one reader each.

Checkpoints, result files, the shipped policy's provenance and the reproduce
report all record these (and the simulator's semantics and numerics versions);
reading them in one place keeps them consistent (the reload version comes from
the imported package, not from installed metadata, which an editable install
leaves at the version it was installed with).
"""

from __future__ import annotations

import hashlib
import os
import platform
from importlib.metadata import PackageNotFoundError, version

from reload.versions import NUMERICS_VERSION, SEMANTICS_VERSION

RESULT_PACKAGES = ("jax", "jaxlib", "numpy", "gymnasium")
TRAINING_PACKAGES = ("jax", "flax", "optax", "rejax", "gymnax", "stable-baselines3", "torch")


def versions(packages: tuple[str, ...] = RESULT_PACKAGES) -> dict[str, str]:
    """``{"reload": reload.__version__, pkg: installed version, ...}`` (packages
    that are not installed are left out)."""
    import reload

    out = {"reload": reload.__version__}
    for pkg in packages:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def simulator() -> dict[str, int]:
    """``{"sim_semantics": ..., "sim_numerics": ...}``: what a return means
    (:data:`~reload.sim.core.SEMANTICS_VERSION`) and which random stream and float
    code computed it (:data:`~reload.sim.core.NUMERICS_VERSION`). The same command
    gives the same bits only within one numerics version (docs/reliability.md)."""
    return {"sim_semantics": SEMANTICS_VERSION, "sim_numerics": NUMERICS_VERSION}


def machine() -> str:
    """The machine, as it describes itself (system, architecture, processor, cores)."""
    proc = platform.processor() or platform.machine()
    return f"{platform.platform()}, {proc}, {os.cpu_count()} CPU cores"


def sha256_file(path: str | os.PathLike) -> str:
    """The hex sha256 of a file's content: what a result file records of each input
    file (a scenario, a config, a checkpoint), so that an edited file is told from
    the one that ran even when its path is the same."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def input_hashes(paths) -> dict[str, str]:
    """``{str(path): sha256}`` for each input file in ``paths`` (resolved, so that
    two spellings of one file are one key)."""
    return {str(os.path.realpath(p)): sha256_file(p) for p in paths}


def input_difference(recorded: dict[str, str] | None, now: dict[str, str]) -> str | None:
    """What differs between two :func:`input_hashes` records, in words (the first
    difference), or None if they are the same."""
    recorded = recorded or {}
    for path in sorted(set(recorded) | set(now)):
        a, b = recorded.get(path), now.get(path)
        if a == b:
            continue
        if a is None:
            return f"input file '{path}' was not used by the recorded run"
        if b is None:
            return f"the recorded run used input file '{path}', this one does not"
        return (f"the content of '{path}' changed (sha256 {a[:12]}... recorded, "
                f"{b[:12]}... now)")
    return None
