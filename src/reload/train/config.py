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

#: the top-level sections a config may hold (an algorithm's schema, AlgoSpec.sections)
SECTIONS = ("version", "algo", "env", "train", "rejax", "sb3", "ppo")


@dataclasses.dataclass(frozen=True)
class AlgoSpec:
    """The facts about one algorithm, in one place; code outside the module that
    registers it asks its spec, never its name.

    ``label``: how figures and reports name it. ``action``: the action format it acts
    in; ``observation``: the one it trains on unless told otherwise; ``observations``:
    the only ones it reads (None: any vector observation). ``backends``: the names of
    the backends that can train it (:data:`reload.train.trainer.BACKENDS`, which hold
    their runners), the first its default. ``network``: its network's kind (``mlp``,
    the layer list of :mod:`reload.policies.trained`; ``set``, ``rnn``, ``cnn``: the
    networks of :mod:`reload.policies.networks`), ``head`` how its output becomes an
    action (:data:`reload.policies.trained.HEADS`) and ``activation`` the hidden
    activation of its default network (rejax/sb3). Its config: the packaged defaults
    ``config_file`` (None: ``reload/configs/<name>.yaml``) and the schema, the
    top-level ``sections`` a config of it may hold."""

    name: str
    label: str
    action: str = "continuous"
    observation: str = "relative"
    backends: tuple[str, ...] = ("rejax", "sb3")
    network: str = "mlp"
    head: str = "gaussian_mean"
    activation: str | None = None
    observations: tuple[str, ...] | None = None
    config_file: str | Path | None = None
    sections: tuple[str, ...] = SECTIONS

    @property
    def backend(self) -> str:
        """The backend that trains it unless told otherwise."""
        return self.backends[0]

    def defaults_path(self) -> Path:
        """Its packaged config (the defaults every key of :attr:`sections` starts from)."""
        if self.config_file is not None:
            return Path(self.config_file)
        return Path(str(resources.files("reload") / "configs" / f"{self.name}.yaml"))


#: the observations that hold a map image (reload.sim.map_obs), read by ppo-cnn only
MAP_OBSERVATIONS = ("map", "map+counts")

#: every algorithm ``reload train`` knows, by name (:func:`register_algorithm` adds one)
ALGORITHMS: dict[str, AlgoSpec] = {a.name: a for a in (
    AlgoSpec("sac", "SAC", head="tanh_mean", activation="relu"),
    AlgoSpec("ppo", "PPO", activation="swish"),
    AlgoSpec("dqn", "DQN", action="discrete", head="argmax", activation="swish"),
    AlgoSpec("ppo-set", "PPO-set", observation="relative+counts", backends=("jax",),
             network="set"),
    AlgoSpec("ppo-rnn", "PPO-rnn", backends=("jax",), network="rnn"),
    AlgoSpec("ppo-cnn", "PPO-cnn", observation="map+counts", backends=("jax",), network="cnn",
             observations=MAP_OBSERVATIONS),
)}


def register_algorithm(spec: AlgoSpec) -> AlgoSpec:
    """Make ``spec`` trainable by name (``reload train --algo NAME``, :func:`reload.train.train`);
    its backends must be registered (:func:`reload.train.trainer.register_backend`)."""
    if not isinstance(spec, AlgoSpec):
        raise TypeError(f"register_algorithm: {spec!r} is not an AlgoSpec")
    ALGORITHMS[spec.name] = spec
    return spec


def algorithm(name: str) -> AlgoSpec:
    """The spec of algorithm ``name``; :class:`ConfigError` naming the choices otherwise."""
    check_algo(name)
    return ALGORITHMS[name]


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
    return cfg["rejax"].get("agent_kwargs", {}).get("activation",
                                                    ALGORITHMS[algo].activation)


def default_config_path(algo: str) -> Path:
    return algorithm(algo).defaults_path()


def check_algo(algo: str) -> None:
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}: choose one of {list(ALGORITHMS)}")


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
    spec = algorithm(algo)
    cfg = _read_yaml(spec.defaults_path())
    sources = []
    if path is not None:
        sources.append((str(path), _read_yaml(Path(path))))
    if overrides:
        sources.append(("overrides", overrides))
    for where, extra in sources:
        unknown = set(extra) - set(spec.sections)
        if unknown:
            raise ConfigError(f"config {where!r}: unknown section(s) {sorted(unknown)}; "
                              f"valid sections: {list(spec.sections)}")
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
