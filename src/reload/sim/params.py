"""Every constant of SimpleSim, in one frozen, validated, hashable object.

The defaults are the thesis's final design (docs/semantics.md sections 1-5). A
:class:`SimParams` is a pytree with no leaves: every field is static, so it can
be passed straight to ``jax.jit``-compiled functions (a new value compiles a new
version, which is what we want for shapes such as ``max_targets``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax

from reload.sim import registry

DEFAULT_CLASS_NAMES: tuple[str, ...] = (
    "apple",
    "carrot",
    "cat",
    "dog",
    "person",
    "chair",
    "tv-monitor",
    "potted-plant",
    "book",
    "coffee-mug",
)

# Upper bounds that keep the float32 core finite and the shapes sane.
MAX_WORLD_SIZE = 1e6
MAX_REWARD_SCALE = 1e6
MAX_TARGETS = 64
MAX_CLASSES = 1000
MAX_WALLS = 64
MAX_BUDGET = 100_000
#: allowed side of the first-person camera frames (:mod:`reload.sim.frames`), in pixels
MIN_FRAME_SIZE, MAX_FRAME_SIZE = 8, 512
#: values of ``SimParams.missed_detection`` (reload.sim.association.MISSED_RULES)
MISSED_DETECTION_RULES = ("uniform", "unobserved")


class ParamError(ValueError):
    """A SimParams field is outside its allowed range."""


@dataclasses.dataclass(frozen=True)
class SimParams:
    """SimpleSim's constants. Units are world units and degrees.

    World (semantics §1): ``world_size``, ``robot_radius``, ``target_radius``.
    Spawning (semantics §1): ``max_targets``, ``max_budget`` (M and B are drawn
    from ``min_targets..max_targets`` and ``min_budget..max_budget``; the thesis's
    minimum is 1), ``num_walls``,
    ``wall_min_size``, ``wall_max_size``.
    Motion (semantics §2): ``linear_step`` (units per unit of v), ``angular_step``
    (degrees per unit of w), ``discrete_move``, ``discrete_turn``.
    Detector (semantics §3): ``fov``, ``num_classes``, ``class_names``,
    ``distance_weight``, ``orientation_weight`` (4:1), ``distance_falloff``,
    ``noise_std``, ``under_robot_eps``.
    Information and reward (semantics §4): ``reward_scale``,
    ``reference_min_entropy`` (the thesis's 0.1717, used for "max available").
    Interface (semantics §5): ``observation`` ("relative" or "absolute") and
    ``action`` ("continuous" or "discrete"), the names of formats
    (:mod:`reload.sim.formats`).
    Beyond the thesis (docs/scenarios.md), both off by default: ``solid_targets``
    (the robot's body cannot overlap a target's: centres stay at least
    ``robot_radius + target_radius`` apart) and ``known_targets`` (True: every
    target's position is observed from the start, as in the thesis; False: a
    target's slot stays empty until the target has first been in view).
    Parts: ``detector`` ("formula", the thesis's simulated detector,
    :mod:`reload.sim.detectors`) and ``generator`` ("uniform", the thesis's
    worlds, :mod:`reload.sim.generators`); any registered name
    (:mod:`reload.sim.registry`).
    Camera frames (:mod:`reload.sim.frames`): ``frame_size``, the side in pixels of
    the square first-person frames (64 by default). ``missed_detection``: what a
    box detector (``detector="frames"``) does with a target in view that no box
    matched: ``"uniform"`` observes it with the uniform vector, ``"unobserved"``
    does not count the step for it (:mod:`reload.sim.association`); the formula
    and learned detectors never miss, so for them it changes nothing.

    Allowed ranges (checked on construction; a :class:`ParamError` names the
    field and its range). Every float must be finite; the bounds keep the
    float32 core finite:

    - ``robot_radius``, ``target_radius``: > 0;
      ``world_size``: in (2 * max(robot_radius, target_radius), 1e6].
    - ``max_targets``: int in [1, 64]; ``max_budget``: int in [1, 100000];
      ``min_targets``: int in [1, max_targets]; ``min_budget``: int in [1, max_budget];
      ``num_walls``: int in [0, 64]; with walls, ``wall_min_size`` > 0 and
      ``wall_min_size`` <= ``wall_max_size`` <= world_size - 4 * robot_radius.
    - ``linear_step``, ``discrete_move``: in [0, world_size];
      ``angular_step``, ``discrete_turn``: in [0, 180] degrees.
    - ``fov``: in (0, 180) degrees; ``num_classes``: int in [2, 1000];
      ``class_names``: None or a sequence of num_classes distinct non-empty strings.
    - ``distance_weight``, ``orientation_weight``: in [0, 1e6], sum > 0;
      ``distance_falloff``: in [0, 50]; ``noise_std``: in [0, 10];
      ``under_robot_eps``: in (0, robot_radius).
    - ``reward_scale``: in (0, 1e6]; ``reference_min_entropy``: in [0, 1).
    - ``solid_targets``, ``known_targets``: bool.
    - ``frame_size``: int in [8, 512].
    - ``missed_detection``: "uniform" or "unobserved".
    - ``observation``, ``action``, ``detector``, ``generator``: a registered name
      (built in: "relative"/"absolute", "continuous"/"discrete", "formula", "uniform").
    """

    world_size: float = 500.0
    robot_radius: float = 25.0
    target_radius: float = 25.0
    fov: float = 30.0
    num_classes: int = 10
    class_names: tuple[str, ...] | None = None
    max_targets: int = 5
    max_budget: int = 400
    min_targets: int = 1
    min_budget: int = 1
    linear_step: float = 20.0
    angular_step: float = 20.0
    discrete_move: float = 6.0
    discrete_turn: float = 5.0
    distance_weight: float = 4.0
    orientation_weight: float = 1.0
    distance_falloff: float = 3.0
    noise_std: float = 0.1
    num_walls: int = 0
    wall_min_size: float = 50.0
    wall_max_size: float = 200.0
    reward_scale: float = 10.0
    reference_min_entropy: float = 0.1717
    under_robot_eps: float = 1e-3
    observation: str = "relative"
    action: str = "continuous"
    detector: str = "formula"
    generator: str = "uniform"
    solid_targets: bool = False
    known_targets: bool = True
    frame_size: int = 64
    missed_detection: str = "uniform"

    def __post_init__(self) -> None:
        for rule in RULES:  # in order: the first broken rule is the error
            if (rule.when is None or rule.when(self)) and not rule.ok(getattr(self, rule.field),
                                                                      self):
                _fail(self, rule.field, rule.must if isinstance(rule.must, str)
                      else rule.must(self))
        self._check_parts()
        self._set_class_names()

    def _check_parts(self) -> None:
        """Every part's name is registered (or one a resolver makes)."""
        for kind in registry.KINDS:
            value = getattr(self, kind)
            try:
                ok = isinstance(value, str) and registry.resolvable(kind, value)
            except ValueError as e:  # a name a resolver could not make (a bad scenario file)
                raise ParamError(f"SimParams.{kind}={value!r} is invalid: {e}") from e
            if not ok:
                _fail(self, kind, f"one of {registry.names(kind)} (the registered {kind}s)")

    def _set_class_names(self) -> None:
        """``class_names`` checked and made a tuple (default names when None)."""
        if self.class_names is not None:
            cn = self.class_names
            distinct = (f"a sequence of num_classes={self.num_classes} distinct non-empty "
                        "strings")
            if isinstance(cn, (str, bytes)) or not isinstance(cn, (tuple, list)):
                _fail(self, "class_names", f"None or {distinct}")
            names = tuple(cn)
            if len(names) != self.num_classes:
                _fail(self, "class_names", f"a sequence of num_classes={self.num_classes} names")
            if not all(isinstance(n, str) and n.strip() for n in names):
                _fail(self, "class_names", distinct)
            if len(set(names)) != len(names):
                _fail(self, "class_names", f"{distinct} (duplicates given)")
            object.__setattr__(self, "class_names", names)
        elif self.num_classes == len(DEFAULT_CLASS_NAMES):
            object.__setattr__(self, "class_names", DEFAULT_CLASS_NAMES)
        else:
            object.__setattr__(
                self, "class_names", tuple(f"class-{i}" for i in range(self.num_classes))
            )

    # Derived constants -------------------------------------------------------
    @property
    def diagonal(self) -> float:
        """D of semantics §3: the world's diagonal."""
        return self.world_size * math.sqrt(2.0)

    @property
    def lo(self) -> float:
        """Lowest allowed robot/target centre coordinate."""
        return self.robot_radius

    @property
    def hi(self) -> float:
        return self.world_size - self.robot_radius

    @property
    def obs_size(self) -> int:
        """Length of the observation vector (its format's ``size``)."""
        return registry.observation_format(self).size(self)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field (``from_dict`` reads it back)."""
        d = dataclasses.asdict(self)
        d["class_names"] = list(self.class_names)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimParams:
        d = dict(d)
        if d.get("class_names") is not None:
            d["class_names"] = tuple(d["class_names"])
        return cls(**d)

    def replace(self, **changes: Any) -> SimParams:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ParamError(
                f"unknown SimParams field(s) {sorted(unknown)}; valid fields: {field_names()}"
            )
        if ("num_classes" in changes and "class_names" not in changes
                and self.class_names == _generated_names(self.num_classes)):
            # names this instance generated for its own number of classes are not
            # the user's: the new number of classes generates its own
            changes["class_names"] = None
        return dataclasses.replace(self, **changes)


def _generated_names(n: int) -> tuple[str, ...]:
    """The class names ``SimParams`` gives ``n`` classes when none are given."""
    return DEFAULT_CLASS_NAMES if n == len(DEFAULT_CLASS_NAMES) else tuple(
        f"class-{i}" for i in range(n))


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(SimParams)]


def coerce_option(name: str, value: str) -> Any:
    """Turn a ``KEY=VALUE`` string from the command line into a typed field value."""
    fields = {f.name: f for f in dataclasses.fields(SimParams)}
    if name not in fields:
        raise ParamError(f"unknown env option {name!r}; valid options: {sorted(fields)}")
    default = getattr(SimParams(), name)
    try:
        if name == "class_names":
            return tuple(s.strip() for s in value.split(","))
        if isinstance(default, bool):
            word = value.lower()
            if word not in ("1", "true", "yes", "0", "false", "no"):
                raise ValueError(word)
            return word in ("1", "true", "yes")
        if isinstance(default, int):
            return int(value)
        if isinstance(default, float):
            return float(value)
    except ValueError as e:
        raise ParamError(
            f"env option {name}={value!r}: expected {type(default).__name__}"
        ) from e
    return value


def parse_options(items: Any, where: str = "env option") -> dict[str, Any]:
    """``["fov=45", "max_targets=3"]`` (``KEY=VALUE`` strings, as the command line
    gives them) -> typed SimParams fields, or a :class:`ParamError` naming the
    item. An item ``@PATH`` reads the fields of a params file
    (:func:`read_params_file`); a ``KEY=VALUE`` item overrides a file's field,
    wherever it stands (``-e @fit.yaml -e noise_std=0`` changes one fitted
    field). A KEY given twice as ``KEY=VALUE``, or two files that set one field to
    different values, are refused. A dict is taken as already parsed; None gives
    ``{}``."""
    if items is None:
        return {}
    if isinstance(items, dict):
        return dict(items)
    out: dict[str, Any] = {}
    from_files: dict[str, tuple[Any, str]] = {}
    for item in items:
        if isinstance(item, str) and item.startswith("@"):
            for k, v in read_params_file(item[1:]).items():
                if k in from_files and from_files[k][0] != v:
                    raise ParamError(f"{where} {item!r}: sets {k}={v!r}, but "
                                     f"{from_files[k][1]!r} set {k}={from_files[k][0]!r}")
                from_files[k] = (v, item)
            continue
        if not isinstance(item, str) or "=" not in item:
            raise ParamError(f"{where} {item!r}: expected KEY=VALUE or @FILE (a params file)")
        k, v = item.split("=", 1)
        k = k.strip()
        if k in out:  # the last one silently winning would hide a typo or a clash
            raise ParamError(f"{where} {item!r}: {k} is given twice ({k}={out[k]!r} before); "
                             "give each KEY once")
        out[k] = coerce_option(k, v.strip())
    return {**{k: v for k, (v, _) in from_files.items()}, **out}


PARAMS_FORMAT = "reload-params"
PARAMS_FORMAT_VERSION = 1


def _typed_field(name: str, value: Any, where: str) -> Any:
    """A params file's value for field ``name``, checked against the field's type."""
    fields = {f.name for f in dataclasses.fields(SimParams)}
    if name not in fields:
        raise ParamError(f"{where}: unknown SimParams field {name!r}; valid fields: "
                         f"{sorted(fields)}")
    default = getattr(SimParams(), name)
    if name == "class_names":
        ok = value is None or (isinstance(value, list) and all(isinstance(v, str) for v in value))
        if not ok:
            raise ParamError(f"{where}: class_names: expected a list of names, got {value!r}")
        return None if value is None else tuple(value)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, str)
    if not ok:
        raise ParamError(f"{where}: {name}: expected {type(default).__name__}, got {value!r}")
    return value


def read_params_file(path: str) -> dict[str, Any]:
    """The SimParams fields of a params file (YAML or JSON): a mapping with
    ``format: reload-params``, ``format_version: 1``, ``params:`` (a mapping of
    SimParams fields) and anything else (``provenance``, measurements) ignored
    here. ``reload detector calibrate`` writes them; ``-e @PATH`` and
    ``--world @PATH`` read them. A :class:`ParamError` names the file and the
    problem."""
    import yaml

    where = f"params file {path!r}"
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as e:
        raise ParamError(f"{where}: cannot read ({e.strerror or e})") from None
    except yaml.YAMLError as e:
        raise ParamError(f"{where}: not valid YAML ({getattr(e, 'problem', None) or e})") from None
    if not isinstance(doc, dict) or doc.get("format") != PARAMS_FORMAT:
        raise ParamError(f"{where}: not a reload params file (no 'format: {PARAMS_FORMAT}')")
    if doc.get("format_version") != PARAMS_FORMAT_VERSION:
        raise ParamError(f"{where}: format_version {doc.get('format_version')!r}, this reload "
                         f"reads {PARAMS_FORMAT_VERSION}")
    fields = doc.get("params")
    if not isinstance(fields, dict):
        raise ParamError(f"{where}: 'params' must be a mapping of SimParams fields")
    return {str(k): _typed_field(str(k), v, where) for k, v in fields.items()}


# A pytree with no leaves: params are static under jit and vmap.
jax.tree_util.register_pytree_node(SimParams, lambda p: ((), p), lambda p, _: p)


# --- validation: one table of rules, checked in order by SimParams.__post_init__ ------


def _fail(params: SimParams, field: str, allowed: str) -> None:
    raise ParamError(f"SimParams.{field}={getattr(params, field)!r} is invalid: must be {allowed}")


@dataclasses.dataclass(frozen=True)
class Rule:
    """One check of a :class:`SimParams` field: ``ok(value, params)`` must hold (when
    ``when(params)``, if given), else the error says the field "must be ``must``"
    (a string, or a function of the params)."""

    field: str
    ok: Callable[[Any, Any], bool]
    must: str | Callable[[Any], str]
    when: Callable[[Any], bool] | None = None


def _bound(b: float | str, params: Any) -> float:
    return getattr(params, b) if isinstance(b, str) else b


def within(field: str, lo: float | str, hi: float | str, lo_open: bool = False,
           hi_open: bool = False, when: Callable[[Any], bool] | None = None) -> Rule:
    """``field`` in [lo, hi] (``(`` / ``)`` where open); a bound may name another field."""
    def ok(v, p):
        a, b = _bound(lo, p), _bound(hi, p)
        return not ((v < a or (lo_open and v == a)) or (v > b or (hi_open and v == b)))

    def must(p):
        return (f"in {'(' if lo_open else '['}{_bound(lo, p):g}, "
                f"{_bound(hi, p):g}{')' if hi_open else ']'}")

    return Rule(field, ok, must, when)


def _finite(v, p) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _integer(v, p) -> bool:
    return not isinstance(v, bool) and isinstance(v, int)


def _walls(p) -> bool:
    return p.num_walls > 0


FINITE_FIELDS = ("world_size", "robot_radius", "target_radius", "fov", "linear_step",
                 "angular_step", "discrete_move", "discrete_turn", "distance_weight",
                 "orientation_weight", "distance_falloff", "noise_std", "wall_min_size",
                 "wall_max_size", "reward_scale", "reference_min_entropy", "under_robot_eps")
INTEGER_FIELDS = ("num_classes", "max_targets", "max_budget", "min_targets", "min_budget",
                  "num_walls", "frame_size")
BOOLEAN_FIELDS = ("solid_targets", "known_targets")

#: Every rule of :meth:`SimParams.__post_init__`, in the order they are checked (types
#: first, then ranges). A new field adds its rows here.
RULES: tuple[Rule, ...] = (
    *(Rule(f, _finite, "a finite number") for f in FINITE_FIELDS),
    *(Rule(f, _integer, "an integer") for f in INTEGER_FIELDS),
    *(Rule(f, lambda v, p: isinstance(v, bool), "True or False") for f in BOOLEAN_FIELDS),
    within("fov", 0.0, 180.0, lo_open=True, hi_open=True),
    within("num_classes", 2, MAX_CLASSES),
    within("max_targets", 1, MAX_TARGETS),
    within("max_budget", 1, MAX_BUDGET),
    within("num_walls", 0, MAX_WALLS),
    within("frame_size", MIN_FRAME_SIZE, MAX_FRAME_SIZE),
    within("min_targets", 1, "max_targets"),
    within("min_budget", 1, "max_budget"),
    Rule("robot_radius", lambda v, p: v > 0, "> 0"),
    Rule("target_radius", lambda v, p: v > 0, "> 0"),
    Rule("world_size", lambda v, p: v > 2 * max(p.robot_radius, p.target_radius),
         lambda p: f"> 2 * max(robot_radius, target_radius) = "
                   f"{2 * max(p.robot_radius, p.target_radius)} (the world must be larger "
                   "than the robot)"),
    Rule("world_size", lambda v, p: v <= MAX_WORLD_SIZE,
         f"in (2 * max(robot_radius, target_radius), {MAX_WORLD_SIZE:g}] "
         "(larger worlds lose float32 precision)"),
    within("noise_std", 0.0, 10.0),
    within("distance_weight", 0.0, 1e6),
    within("orientation_weight", 0.0, 1e6),
    Rule("distance_weight", lambda v, p: p.distance_weight + p.orientation_weight > 0,
         "such that distance_weight + orientation_weight > 0"),
    within("distance_falloff", 0.0, 50.0),
    within("linear_step", 0.0, "world_size"),
    within("discrete_move", 0.0, "world_size"),
    within("angular_step", 0.0, 180.0),
    within("discrete_turn", 0.0, 180.0),
    Rule("wall_min_size", lambda v, p: v > 0, "> 0", when=_walls),
    Rule("wall_max_size", lambda v, p: v >= p.wall_min_size,
         lambda p: f">= wall_min_size ({p.wall_min_size})", when=_walls),
    Rule("wall_max_size", lambda v, p: v <= p.world_size,
         lambda p: f"<= world_size ({p.world_size}) so walls fit", when=_walls),
    # a wall must leave room for the robot to move around it
    Rule("wall_max_size",
         lambda v, p: not v + 2 * p.robot_radius > p.world_size - 2 * p.robot_radius,
         lambda p: f"<= world_size - 4 * robot_radius ({p.world_size - 4 * p.robot_radius}) "
                   "so a wall cannot cut the world in two", when=_walls),
    within("reward_scale", 0.0, MAX_REWARD_SCALE, lo_open=True),
    within("reference_min_entropy", 0.0, 1.0, hi_open=True),
    within("under_robot_eps", 0.0, "robot_radius", lo_open=True, hi_open=True),
    Rule("missed_detection", lambda v, p: v in MISSED_DETECTION_RULES,
         f"one of {MISSED_DETECTION_RULES}"),
)
