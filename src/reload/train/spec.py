"""What one training run is, handed from :func:`reload.train.train` to a backend
(:mod:`reload.train.backends`) as one frozen :class:`RunSpec`, and what a chunked
backend's runner provides (:class:`Runner`, read by
:func:`reload.train.run.train_chunked`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from reload.sim.params import SimParams
from reload.train.config import ALGORITHMS, AlgoSpec, EnvConfig


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run, checked: what :func:`reload.train.train` resolved from its
    arguments and hands to a backend (``rejax``, ``sb3`` or reload's own ``jax`` PPO).

    ``cfg`` is the merged config, ``env`` its ``env`` section read once, ``sim`` the
    SimParams the run trains in, ``run_args`` what ``config.yaml`` and ``state.ckpt``
    record of the arguments (a resume must match them)."""

    algo: str
    backend: str
    timesteps: int
    seeds: tuple[int, ...]
    cfg: dict[str, Any]
    env: EnvConfig
    sim: SimParams
    run_dir: Path
    observation: str
    run_args: dict[str, Any]
    resume: bool = False
    progress: bool | Callable[[str], None] = True
    on_eval: Callable[[int, float], None] | None = None
    worlds: Sequence[dict[str, Any]] | None = None
    init: str | Path | None = None

    @property
    def seed_list(self) -> list[int]:
        return list(self.seeds)

    @property
    def algorithm(self) -> AlgoSpec:
        """The spec of the algorithm trained (what a backend asks instead of its name)."""
        return ALGORITHMS[self.algo]


class Runner(Protocol):
    """What :func:`reload.train.run.train_chunked` needs of a backend whose whole
    training runs under ``jit`` with the seeds vmapped (``ts``: its training state,
    a pytree with the seed axis first)."""

    #: env steps per seed of one :meth:`chunk`
    chunk_steps: int

    def init_state(self, seeds: Sequence[int]) -> Any:
        """The initial training state of every seed."""

    def chunk(self, ts: Any) -> Any:
        """``ts`` after ``chunk_steps`` more env steps per seed."""

    def evaluate(self, ts: Any) -> Any:
        """(K, E) evaluation returns: E episodes for each of the K seeds."""

    def nets(self, ts: Any) -> Any:
        """The acting networks' parameters, seed axis first."""

    def global_step(self, ts: Any) -> int:
        """Env steps per seed trained so far."""

    def extra_meta(self, ts: Any) -> list[dict[str, Any]]:
        """Per seed, what its checkpoints' meta adds."""
