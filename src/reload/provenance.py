"""Where a result comes from: package versions and the machine, one reader each.

Checkpoints, result files, the shipped policy's provenance and the reproduce
report all record these (and the simulator's semantics and numerics versions);
reading them in one place keeps them consistent (the reload version comes from
the imported package, not from installed metadata, which an editable install
leaves at the version it was installed with).
"""

from __future__ import annotations

import os
import platform
from importlib.metadata import PackageNotFoundError, version

from reload.sim.core import NUMERICS_VERSION, SEMANTICS_VERSION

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
