"""The search space of a sweep: one :class:`Param` per searched hyperparameter (a
dotted key into the training config, its type and range), parsed and checked
against the algorithm's config without Ray (``sweep space KEY: ...`` errors).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import yaml

from reload.train.config import ConfigError, check_algo, load_config, merge

TYPES = ("loguniform", "uniform", "int", "choice")
METRIC = "best_return"  # what Optuna maximises: the best mean-over-seeds evaluation so far
ASHA_METRIC = "eval_return"  # what ASHA compares at its rungs: the latest evaluation
TIME_ATTR = "steps"  # env steps per seed


class SweepSpaceError(ConfigError):
    """A sweep's search-space file is invalid (the message names the key)."""


@dataclasses.dataclass(frozen=True)
class Param:
    """One searched hyperparameter: ``key`` is a dotted path into the training config."""

    key: str
    type: str
    low: float | int | None = None
    high: float | int | None = None
    values: tuple[Any, ...] = ()

    @property
    def _plain_choice(self) -> bool:
        return all(isinstance(v, (bool, int, float, str)) for v in self.values)

    def tune_domain(self):
        """The Ray Tune domain (a choice of lists is searched over indices)."""
        from ray import tune

        if self.type == "loguniform":
            return tune.loguniform(self.low, self.high)
        if self.type == "uniform":
            return tune.uniform(self.low, self.high)
        if self.type == "int":
            return tune.randint(self.low, self.high + 1)  # randint's upper end is excluded
        if self._plain_choice:
            return tune.choice(list(self.values))
        return tune.choice(list(range(len(self.values))))

    def optuna_distribution(self):
        import optuna

        if self.type in ("loguniform", "uniform"):
            return optuna.distributions.FloatDistribution(self.low, self.high,
                                                          log=self.type == "loguniform")
        if self.type == "int":
            return optuna.distributions.IntDistribution(self.low, self.high)
        if self._plain_choice:
            return optuna.distributions.CategoricalDistribution(list(self.values))
        return optuna.distributions.CategoricalDistribution(list(range(len(self.values))))

    def to_value(self, searched: Any) -> Any:
        """The config value of what the searcher drew."""
        if self.type == "choice" and not self._plain_choice:
            return copy.deepcopy(self.values[int(searched)])
        if self.type == "int":
            return int(searched)
        return searched

    def to_searched(self, value: Any) -> Any:
        """What the searcher would draw for the config value ``value`` (or KeyError)."""
        if self.type == "choice":
            for i, v in enumerate(self.values):
                if same_value(v, value):
                    return v if self._plain_choice else i
            raise KeyError(self.key)
        if not _number(value) or not (self.low <= value <= self.high):
            raise KeyError(self.key)
        return int(value) if self.type == "int" else float(value)


def same_value(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if _number(a) and _number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=0.0)
    return a == b


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def lookup(cfg: dict[str, Any], key: str) -> tuple[bool, Any]:
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _nest(key: str, value: Any) -> dict[str, Any]:
    out: Any = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def overrides_of(space: dict[str, Param], searched: dict[str, Any],
                 base: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``train(config=...)`` overrides of one trial: ``base`` with each drawn value."""
    out = copy.deepcopy(base or {})
    for key, p in space.items():
        out = merge(out, _nest(key, p.to_value(searched[key])))
    return out


def default_space_path(algo: str) -> Path:
    """The packaged search space for ``algo``, ``reload/configs/sweeps/ALGO.yaml``."""
    from importlib import resources

    check_algo(algo)
    return Path(str(resources.files("reload") / "configs" / "sweeps" / f"{algo}.yaml"))


def _bound(key: str, name: str, spec: dict[str, Any]) -> float:
    if name not in spec:
        raise SweepSpaceError(f"sweep space {key}: missing {name!r} (type {spec['type']} "
                              "needs low and high)")
    v = spec[name]
    if isinstance(v, str):  # PyYAML reads 1e-4 (no dot) as a string
        try:
            v = float(v)
        except ValueError:
            pass
    if not _number(v) or not math.isfinite(v):
        raise SweepSpaceError(f"sweep space {key}: {name}={spec[name]!r} is not a number")
    return v


def _compatible(default: Any, value: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return _number(value)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, (list, tuple)):
        return isinstance(value, (list, tuple))
    return default is None or value is None or type(value) is type(default)


def parse_space(algo: str, data: Any, where: str = "sweep space",
                base: str | Path | dict[str, Any] | None = None) -> dict[str, Param]:
    """Check a search space (the YAML's mapping) against ``algo``'s training config
    (packaged defaults merged with ``base``). Raises :class:`SweepSpaceError` naming
    the key: unknown parameter, wrong type, empty range, empty choice list."""
    check_algo(algo)
    cfg = (load_config(algo, overrides=base) if isinstance(base, dict)
           else load_config(algo, base))
    if not isinstance(data, dict) or not data:
        raise SweepSpaceError(f"{where}: expected a non-empty mapping of dotted config keys "
                              "(e.g. rejax.learning_rate) to {type: ..., ...}")
    space: dict[str, Param] = {}
    for key, spec in data.items():
        if not isinstance(key, str):
            raise SweepSpaceError(f"{where}: key {key!r} is not a dotted config key")
        found, default = lookup(cfg, key)
        if not found:
            raise SweepSpaceError(f"sweep space {key}: unknown parameter (not a key of the "
                                  f"{algo} training config; see reload/configs/{algo}.yaml, "
                                  "or add it with --config first)")
        if isinstance(default, dict):
            raise SweepSpaceError(f"sweep space {key}: is a config section, not a parameter; "
                                  "name one of its keys")
        if not isinstance(spec, dict):
            raise SweepSpaceError(f"sweep space {key}: expected a mapping like "
                                  "{type: uniform, low: 0.1, high: 0.3}, got " + repr(spec))
        t = spec.get("type")
        if t not in TYPES:
            raise SweepSpaceError(f"sweep space {key}: type={t!r}: must be one of {list(TYPES)}")
        allowed = {"type", "values"} if t == "choice" else {"type", "low", "high"}
        extra = set(spec) - allowed
        if extra:
            raise SweepSpaceError(f"sweep space {key}: unexpected field(s) {sorted(extra)} for "
                                  f"type {t} (expected {sorted(allowed)})")
        if t == "choice":
            values = spec.get("values")
            if not isinstance(values, list):
                raise SweepSpaceError(f"sweep space {key}: values={values!r}: must be a list")
            if not values:
                raise SweepSpaceError(f"sweep space {key}: empty choice list (values: [])")
            for v in values:
                if not _compatible(default, v):
                    raise SweepSpaceError(
                        f"sweep space {key}: value {v!r} has the wrong type: the config's "
                        f"{key} is {type(default).__name__} ({default!r})")
            p = Param(key, t, values=tuple(values))
        else:
            low, high = _bound(key, "low", spec), _bound(key, "high", spec)
            if t == "int":
                if not (float(low).is_integer() and float(high).is_integer()):
                    raise SweepSpaceError(f"sweep space {key}: type int needs integer low and "
                                          f"high, got {low!r}, {high!r}")
                low, high = int(low), int(high)
            if low >= high:
                raise SweepSpaceError(f"sweep space {key}: empty range (low={low!r} >= "
                                      f"high={high!r})")
            if t == "loguniform" and low <= 0:
                raise SweepSpaceError(f"sweep space {key}: loguniform needs low > 0, got {low!r}")
            if isinstance(default, bool) or not (_number(default) or default is None):
                raise SweepSpaceError(f"sweep space {key}: wrong type: type {t} draws numbers "
                                      f"but the config's {key} is {default!r}; use choice")
            if t != "int" and isinstance(default, int):
                raise SweepSpaceError(f"sweep space {key}: wrong type: the config's {key} is "
                                      f"an integer ({default!r}); use type int or choice")
            p = Param(key, t, low=low, high=high)
        space[key] = p
    # every corner of the space must still be a valid training config
    for p in space.values():
        corners = p.values if p.type == "choice" else (p.low, p.high)
        for v in corners:
            try:
                load_config(algo, overrides=merge(base if isinstance(base, dict) else {},
                                                   _nest(p.key, v)))
            except ConfigError as e:
                raise SweepSpaceError(f"sweep space {p.key}: value {v!r}: {e}") from None
    return space


def load_space(algo: str, path: str | Path | None = None,
               base: str | Path | dict[str, Any] | None = None) -> dict[str, Param]:
    """Read and check a search-space YAML file (default: the packaged one for
    ``algo``); see :func:`parse_space`."""
    path = Path(path) if path is not None else default_space_path(algo)
    try:
        text = path.read_text()
    except OSError as e:
        raise SweepSpaceError(f"sweep space {str(path)!r}: cannot be read ({e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SweepSpaceError(f"sweep space {str(path)!r}: invalid YAML ({e})") from None
    return parse_space(algo, data, f"sweep space {str(path)!r}", base)


# --------------------------------------------------------------------------- the trial
def baseline_point(params: dict[str, Param], base: dict[str, Any]) -> dict[str, Any] | None:
    point = {}
    for key, p in params.items():
        try:
            point[key] = p.to_searched(lookup(base, key)[1])
        except KeyError:
            return None
    return point
