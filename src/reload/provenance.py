"""Where a result comes from: package versions and the machine, one reader each.

Checkpoints, result files, the shipped policy's provenance and the reproduce
report all record these; reading them in one place keeps them consistent (the
reload version comes from the imported package, not from installed metadata,
which an editable install leaves at the version it was installed with).
"""

from __future__ import annotations

import os
import platform
from importlib.metadata import PackageNotFoundError, version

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


def machine() -> str:
    """The machine, as it describes itself (system, architecture, processor, cores)."""
    proc = platform.processor() or platform.machine()
    return f"{platform.platform()}, {proc}, {os.cpu_count()} CPU cores"
