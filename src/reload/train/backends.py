"""The training backends, by name: what trains a :class:`~reload.train.spec.RunSpec`.

An algorithm's spec names the backends that can train it
(:attr:`reload.train.config.AlgoSpec.backends`, the first its default); this table
holds each one's runner, ``train(spec)``. Built in: ``rejax``
(:mod:`reload.train.rejax_backend`), ``sb3`` (:mod:`reload.train.sb3_backend`) and
``jax``, reload's own PPO (:mod:`reload.train.ppo_set`), which trains only the
algorithms that name it. :func:`register_backend` adds one. This module imports no
JAX: the command line reads its names for ``--backend``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from reload.train.run import TrainResult
    from reload.train.spec import RunSpec


@dataclasses.dataclass(frozen=True)
class Backend:
    """A way to train: ``train(spec)`` runs the checked, locked :class:`RunSpec` and
    returns its :class:`~reload.train.run.TrainResult`. ``check_start(algo, cfg, sim,
    worlds, init)``, if given, refuses a bad mix of worlds or start checkpoint before
    the run directory is made; a backend without it trains neither. ``selectable``:
    ``--backend NAME`` may pick it (else it trains only the algorithms that name it)."""

    name: str
    description: str
    train: Callable[[RunSpec], Any]
    check_start: Callable[..., None] | None = None
    selectable: bool = True


# The backends' trainers import their libraries when a run starts (rejax, torch and
# flax are heavy), so that the command line's ``reload --help`` loads none of them.
def _train_rejax(spec: RunSpec) -> TrainResult:
    from reload.train.rejax_backend import train_rejax

    return train_rejax(spec)


def _train_sb3(spec: RunSpec) -> TrainResult:
    from reload.train.sb3_backend import train_sb3

    return train_sb3(spec)


def _train_jax(spec: RunSpec) -> TrainResult:
    from reload.train.ppo_set import train_set_ppo

    return train_set_ppo(spec)


def _check_jax_start(algo, cfg, sim, worlds, init) -> None:
    from reload.train.ppo_set import PPOConfig, init_network, mix_worlds, network_config

    mix_worlds(sim, worlds)
    if init is not None:
        init_network(init, algo, network_config(algo, PPOConfig.from_config(cfg)))


#: every backend, by name: its runner (``train(spec)``). An algorithm's spec names the
#: backends that can train it (:attr:`reload.train.config.AlgoSpec.backends`)
BACKENDS: dict[str, Backend] = {b.name: b for b in (
    Backend("rejax", "rejax under jit, the seeds vmapped", _train_rejax),
    Backend("sb3", "stable-baselines3, the seeds one after another", _train_sb3),
    Backend("jax", "reload's own JAX PPO", _train_jax, check_start=_check_jax_start,
            selectable=False),
)}
#: the backend ``train()`` and ``reload train`` use unless told otherwise
DEFAULT_BACKEND = "rejax"


def register_backend(backend: Backend) -> Backend:
    """Make ``backend`` available to the algorithms whose spec names it."""
    if not isinstance(backend, Backend):
        raise TypeError(f"register_backend: {backend!r} is not a Backend")
    BACKENDS[backend.name] = backend
    return backend


def selectable_backends() -> list[str]:
    """The backends ``--backend`` may name (the others train their own algorithms)."""
    return [n for n, b in BACKENDS.items() if b.selectable]
