"""Hyperparameter files: one versioned YAML per algorithm in ``reload/configs``.

``load_config(algo, path=None, overrides=None)`` returns the packaged defaults for
``algo``, deep-merged with a user's YAML file (any subset of the same keys) and
then with ``overrides`` (a dict). Unknown top-level sections are an error, so a
typo does not silently train with the defaults. Its ``env`` section is read once
per run into an :class:`EnvConfig`.
"""

from __future__ import annotations

import copy
import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


@dataclasses.dataclass(frozen=True)
class AlgoSpec:
    """The facts about one algorithm, in one place: the action format it acts in, the
    observation it trains on unless told otherwise, the backend that trains it
    (``rejax``, with ``sb3`` as the alternative, or reload's own ``jax`` PPO), its
    network, the hidden activation of its default network (rejax/sb3) and its packaged
    config, ``reload/configs/<name>.yaml`` (the schema: :data:`SECTIONS`)."""

    name: str
    action: str = "continuous"
    observation: str = "relative"
    backend: str = "rejax"
    network: str = "mlp"
    activation: str | None = None
    #: the only observations it reads (None: any vector observation)
    observations: tuple[str, ...] | None = None


#: the observations that hold a map image (reload.sim.map_obs), read by ppo-cnn only
MAP_OBSERVATIONS = ("map", "map+counts")

#: every algorithm ``reload train`` knows
ALGORITHMS: dict[str, AlgoSpec] = {a.name: a for a in (
    AlgoSpec("sac", activation="relu"),
    AlgoSpec("ppo", activation="swish"),
    AlgoSpec("dqn", action="discrete", activation="swish"),
    AlgoSpec("ppo-set", observation="relative+counts", backend="jax", network="set"),
    AlgoSpec("ppo-rnn", backend="jax", network="rnn"),
    AlgoSpec("ppo-cnn", observation="map+counts", backend="jax", network="cnn",
             observations=MAP_OBSERVATIONS),
)}
SECTIONS = ("version", "algo", "env", "train", "rejax", "sb3", "ppo")

# views of ALGORITHMS under their earlier names
ALGOS = tuple(ALGORITHMS)
ACTION_OF = {n: a.action for n, a in ALGORITHMS.items()}
#: the observation each algorithm trains on unless told otherwise
DEFAULT_OBSERVATION = {n: a.observation for n, a in ALGORITHMS.items()}
#: algorithms trained by reload's own JAX PPO (reload.train.ppo_set), not rejax or sb3
OWN_ALGOS = tuple(n for n, a in ALGORITHMS.items() if a.backend == "jax")
DEFAULT_ACTIVATION = {n: a.activation for n, a in ALGORITHMS.items() if a.activation}

class ConfigError(ValueError):
    """A training config file or value is invalid."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The config's ``env`` section: what the network sees and what it is paid.

    ``normalize`` scales the observation by fixed constants, ``features`` picks
    the network input (:data:`reload.policies.features.FEATURES`) and ``reward``
    the reward (:data:`reload.envs.reward.REWARDS`). A key the section leaves out
    takes the default here.
    """

    normalize: bool = True
    features: str = "raw"
    reward: str = "thesis"

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> EnvConfig:
        """The ``env`` section of a config (:func:`load_config`), checked: an
        unknown key or value raises :class:`ConfigError` naming ``config env.<key>``."""
        from reload.envs.reward import REWARDS
        from reload.policies.features import FEATURES

        section = cfg.get("env") or {}
        if not isinstance(section, dict):
            raise ConfigError("config section 'env' must be a mapping")
        known = [f.name for f in dataclasses.fields(cls)]
        for key in section:
            if key not in known:
                raise ConfigError(f"config env.{key}: unknown key; valid keys: {known}")
        for key, allowed in (("features", FEATURES), ("reward", REWARDS)):
            v = section.get(key)
            if v is not None and v not in allowed:
                raise ConfigError(f"config env.{key}={v!r}: must be one of {list(allowed)}")
        return cls(normalize=bool(section.get("normalize", True)),
                   features=section.get("features", "raw"),
                   reward=section.get("reward", "thesis"))


def activation_of(algo: str, cfg: dict[str, Any]) -> str:
    """The hidden-layer activation of ``algo``'s network under ``cfg`` (rejax's
    ``agent_kwargs.activation``, else the algorithm's default)."""
    return cfg["rejax"].get("agent_kwargs", {}).get("activation", DEFAULT_ACTIVATION[algo])


def default_config_path(algo: str) -> Path:
    check_algo(algo)
    return Path(str(resources.files("reload") / "configs" / f"{algo}.yaml"))


def check_algo(algo: str) -> None:
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}: choose one of {list(ALGOS)}")


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"config {str(path)!r}: cannot be read ({e})") from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"config {str(path)!r}: invalid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {str(path)!r}: expected a mapping at the top level")
    return data


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` deep-merged with ``extra`` (a copy; ``extra`` wins, mappings merge)."""
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_config(algo: str, path: str | Path | None = None,
                overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The config for ``algo``: packaged defaults <- file at ``path`` <- ``overrides``."""
    cfg = _read_yaml(default_config_path(algo))
    sources = []
    if path is not None:
        sources.append((str(path), _read_yaml(Path(path))))
    if overrides:
        sources.append(("overrides", overrides))
    for where, extra in sources:
        unknown = set(extra) - set(SECTIONS)
        if unknown:
            raise ConfigError(f"config {where!r}: unknown section(s) {sorted(unknown)}; "
                              f"valid sections: {list(SECTIONS)}")
        if "algo" in extra and extra["algo"] != algo:
            raise ConfigError(f"config {where!r} is for algo {extra['algo']!r}, "
                              f"but training {algo!r}")
        cfg = merge(cfg, extra)
    for sec in ("env", "train", "rejax", "sb3"):
        cfg.setdefault(sec, {})
        if not isinstance(cfg[sec], dict):
            raise ConfigError(f"config section {sec!r} must be a mapping")
    tr = cfg["train"]
    for key in ("chunk_steps", "eval_every", "eval_episodes"):
        v = tr.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ConfigError(f"config train.{key}={v!r}: must be an integer >= 1")
    EnvConfig.from_config(cfg)  # the env section's keys and values
    if cfg["rejax"].get("normalize_observations"):
        raise ConfigError("config rejax.normalize_observations: not supported (a trained "
                          "policy must be a pure function of the observation); use "
                          "env.normalize: true, the fixed scaling, instead")
    return cfg
