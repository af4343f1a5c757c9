"""Scenarios: hand-made worlds in a small YAML format, and a world generator that
draws from a list of them (docs/scenarios.md).

A scenario file describes one world::

    name: corridor                  # optional (default: the file's stem)
    description: two rooms ...      # optional
    world_size: 500                 # optional (default 500)
    budget: 300                     # B, the episode's number of steps
    robot: {x: 60, y: 250, heading: 0}
    targets:                        # 1 or more: position, facing (degrees), class
      - {x: 430, y: 250, facing: 180, class: chair}    # class: a name or an index
    walls:                          # optional: [xmin, ymin, xmax, ymax] rectangles
      - [0, 0, 500, 200]

Coordinates are world units with y up, angles degrees counter-clockwise from +x
(docs/semantics.md section 1). Unknown keys are refused, so a typo is an error,
not a silently ignored line. Every error is a :class:`ScenarioError` naming the
file, the key (``targets[2].x``) and the problem.

A scenario is selected as a world generator by name: ``SimParams(generator=
"scenario:NAME")``, NAME a built-in scenario (the files in ``reload/scenarios/``,
:func:`builtin_names`) or a path to a file; ``"scenario:a,b,c"`` draws one of the
listed scenarios uniformly per episode. :func:`scenario_params` builds matching
``SimParams`` (world size, target slots, walls, budget) from a list of names.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from reload.sim import core, registry
from reload.sim.generators import Generator
from reload.sim.params import ParamError, SimParams

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"
PREFIX = "scenario:"
#: where padding walls go (a list of scenarios with different numbers of walls): a
#: zero-area rectangle far outside the world, which blocks neither sight nor motion
PAD_WALL = (-1000.0, -1000.0, -1000.0, -1000.0)
KEYS = {"name", "description", "world_size", "budget", "robot", "targets", "walls"}


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or invalid."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One world, as a scenario file describes it (classes still as written)."""

    name: str
    source: str  # the file it was read from
    world_size: float
    budget: int
    robot: tuple[float, float, float]  # x, y, heading
    targets: tuple[tuple[float, float, float, Any], ...]  # x, y, facing, class (name or index)
    walls: tuple[tuple[float, float, float, float], ...] = ()
    description: str = ""

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"scenario {self.source}: {key}: {problem}")

    def class_ids(self, params: SimParams) -> list[int]:
        """The targets' class indices under ``params.class_names``."""
        out = []
        for i, (*_, c) in enumerate(self.targets):
            if isinstance(c, str):
                if c not in params.class_names:
                    raise self.error(f"targets[{i}].class",
                                     f"unknown class {c!r}; classes are {list(params.class_names)}")
                out.append(params.class_names.index(c))
            else:
                if not 0 <= c < params.num_classes:
                    raise self.error(f"targets[{i}].class",
                                     f"class index {c} outside 0..{params.num_classes - 1}")
                out.append(int(c))
        return out

    def check(self, params: SimParams) -> None:
        """Raise a :class:`ScenarioError` if this world does not fit ``params``
        (world size, classes, a start overlapping a wall or, with ``solid_targets``,
        a target)."""
        if params.world_size != self.world_size:
            raise self.error("world_size", f"{self.world_size:g} but the simulator's world_size "
                             f"is {params.world_size:g}")
        if len(self.targets) > params.max_targets:
            raise self.error("targets", f"{len(self.targets)} targets but max_targets is "
                             f"{params.max_targets}")
        self.class_ids(params)
        x, y, _ = self.robot
        r = params.robot_radius
        for j, (x0, y0, x1, y1) in enumerate(self.walls):
            if x0 - r < x < x1 + r and y0 - r < y < y1 + r:
                raise self.error("robot", f"the start ({x:g}, {y:g}) overlaps walls[{j}] (the "
                                 f"robot is a disc of radius {r:g})")
        if params.solid_targets:
            gap = params.robot_radius + params.target_radius
            for i, (tx, ty, *_) in enumerate(self.targets):
                d = math.hypot(tx - x, ty - y)
                if d < gap:
                    raise self.error("robot", f"the start is {d:.1f} units from targets[{i}]; "
                                     f"with solid_targets it must be at least {gap:g}")


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
def builtin_names() -> list[str]:
    """The scenarios shipped with reload (``reload/scenarios/*.yaml``), by name."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def find(name: str | Path) -> Path:
    """The file of a scenario: ``name`` itself if it is a file, else the built-in
    scenario of that name."""
    p = Path(name)
    if p.is_file():
        return p
    builtin = BUILTIN_DIR / f"{name}.yaml"
    if isinstance(name, str) and "/" not in name and builtin.is_file():
        return builtin
    raise ScenarioError(f"scenario {str(name)!r}: no such file, and not a built-in scenario "
                        f"(built in: {', '.join(builtin_names())})")


#: sha256 of each scenario file's content as this process read it (resolved path ->
#: hash): a generator, once resolved, keeps the worlds it read (so do the programs
#: compiled with it), so a file edited since cannot take effect in this process
_READ: dict[str, str] = {}


def load_scenario(name: str | Path) -> Scenario:
    """Read and check one scenario file (a path, or a built-in name)."""
    import hashlib

    import yaml

    path = find(name)
    try:
        data_bytes = path.read_bytes()
        text = data_bytes.decode()
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"scenario {path}: cannot read: {getattr(e, 'strerror', e)}") from e
    _READ.setdefault(str(path.resolve()), hashlib.sha256(data_bytes).hexdigest())
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" (line {where.line + 1}, column {where.column + 1})" if where else ""
        raise ScenarioError(f"scenario {path}: not valid YAML{at}: "
                            f"{getattr(e, 'problem', None) or e}") from e
    return parse_scenario(data, str(path))


def _number(src: str, key: str, v: Any, lo: float | None = None, hi: float | None = None,
            integer: bool = False) -> float:
    bad = isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
    if integer and not bad and (not isinstance(v, int)):
        bad = True
    if bad:
        kind = "an integer" if integer else "a finite number"
        raise ScenarioError(f"scenario {src}: {key}: expected {kind}, got {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ScenarioError(f"scenario {src}: {key}: {v!r} is outside [{lo:g}, {hi:g}]")
    return v


def _mapping(src: str, key: str, v: Any, required: set[str], optional: set[str] = frozenset()):
    if not isinstance(v, dict):
        raise ScenarioError(f"scenario {src}: {key}: expected a mapping with keys "
                            f"{sorted(required | optional)}, got {v!r}")
    unknown = set(v) - required - optional
    if unknown:
        raise ScenarioError(f"scenario {src}: {key}: unknown key(s) {sorted(map(str, unknown))}; "
                            f"allowed: {sorted(required | optional)}")
    missing = required - set(v)
    if missing:
        raise ScenarioError(f"scenario {src}: {key}: missing key(s) {sorted(missing)}")
    return v


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """A :class:`Scenario` from parsed YAML (``source`` names it in errors)."""
    src = source
    d = _mapping(src, "top level", data, {"budget", "robot", "targets"},
                 KEYS - {"budget", "robot", "targets"})
    size = float(_number(src, "world_size", d.get("world_size", 500.0), 1.0, 1e6))
    budget = int(_number(src, "budget", d["budget"], 1, 100_000, integer=True))
    rob = _mapping(src, "robot", d["robot"], {"x", "y", "heading"})
    robot = (float(_number(src, "robot.x", rob["x"], 0, size)),
             float(_number(src, "robot.y", rob["y"], 0, size)),
             float(_number(src, "robot.heading", rob["heading"])) % 360.0)
    targets_in = d["targets"]
    if not isinstance(targets_in, list) or not targets_in:
        raise ScenarioError(f"scenario {src}: targets: expected a non-empty list, "
                            f"got {targets_in!r}")
    targets = []
    for i, t in enumerate(targets_in):
        key = f"targets[{i}]"
        t = _mapping(src, key, t, {"x", "y", "facing", "class"})
        c = t["class"]
        if isinstance(c, bool) or not isinstance(c, (int, str)) or (isinstance(c, str)
                                                                     and not c.strip()):
            raise ScenarioError(f"scenario {src}: {key}.class: expected a class name or index, "
                                f"got {c!r}")
        targets.append((float(_number(src, f"{key}.x", t["x"], 0, size)),
                        float(_number(src, f"{key}.y", t["y"], 0, size)),
                        float(_number(src, f"{key}.facing", t["facing"])) % 360.0, c))
    walls_in = d.get("walls") or []
    if not isinstance(walls_in, list):
        raise ScenarioError(f"scenario {src}: walls: expected a list of [xmin, ymin, xmax, ymax], "
                            f"got {walls_in!r}")
    walls = []
    for j, w in enumerate(walls_in):
        key = f"walls[{j}]"
        if not isinstance(w, list) or len(w) != 4:
            raise ScenarioError(f"scenario {src}: {key}: expected [xmin, ymin, xmax, ymax], "
                                f"got {w!r}")
        x0, y0, x1, y1 = (float(_number(src, f"{key}[{k}]", v, 0, size)) for k, v in enumerate(w))
        if not (x0 < x1 and y0 < y1):
            raise ScenarioError(f"scenario {src}: {key}: needs xmin < xmax and ymin < ymax, "
                                f"got {w!r}")
        walls.append((x0, y0, x1, y1))
    for i, (tx, ty, *_) in enumerate(targets):
        for j, (x0, y0, x1, y1) in enumerate(walls):
            if x0 < tx < x1 and y0 < ty < y1:
                raise ScenarioError(f"scenario {src}: targets[{i}]: its centre ({tx:g}, {ty:g}) "
                                    f"is inside walls[{j}], where it can never be seen")
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"scenario {src}: name: expected a non-empty string, got {name!r}")
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(f"scenario {src}: description: expected a string, got {desc!r}")
    return Scenario(name=name, source=source, world_size=size, budget=budget, robot=robot,
                    targets=tuple(targets), walls=tuple(walls), description=desc.strip())


def dump_scenario(s: Scenario) -> str:
    """The YAML text of a scenario (``parse_scenario(yaml.safe_load(text))`` gives it back)."""
    import yaml

    data = {"name": s.name, "world_size": s.world_size, "budget": s.budget,
            "robot": {"x": s.robot[0], "y": s.robot[1], "heading": s.robot[2]},
            "targets": [{"x": x, "y": y, "facing": f, "class": c} for x, y, f, c in s.targets],
            "walls": [list(w) for w in s.walls]}
    if s.description:
        data["description"] = s.description
    return yaml.safe_dump(data, sort_keys=False)


# ---------------------------------------------------------------------------
# the generator
# ---------------------------------------------------------------------------
class ScenarioGenerator(Generator):
    """Draws one of its scenarios uniformly per episode (one uniform per reset) and
    starts the episode exactly as the file says: M = its number of targets, B = its
    budget, its walls (padded with :data:`PAD_WALL` up to ``num_walls``), targets
    and robot pose."""

    def __init__(self, scenarios: Sequence[Scenario], name: str):
        if not scenarios:
            raise ScenarioError("ScenarioGenerator needs at least one scenario")
        self.scenarios = tuple(scenarios)
        self.name = name

    def draws(self, params):
        return {"scenario": ()}

    def check(self, params: SimParams) -> None:
        need_walls = max(len(s.walls) for s in self.scenarios)
        if params.num_walls != need_walls:
            raise ScenarioError(f"generator {self.name!r}: its scenarios need num_walls="
                                f"{need_walls}, SimParams has {params.num_walls} (use "
                                "reload.sim.scenarios.scenario_params)")
        for s in self.scenarios:
            s.check(params)

    def arrays(self, params: SimParams) -> dict[str, np.ndarray]:
        """The scenarios stacked: every field with a leading axis of scenarios."""
        self.check(params)
        t, w = params.max_targets, params.num_walls
        n = len(self.scenarios)
        out = {"robot_pos": np.zeros((n, 2), np.float32), "robot_heading": np.zeros(n, np.float32),
               "target_pos": np.zeros((n, t, 2), np.float32),
               "target_heading": np.zeros((n, t), np.float32),
               "target_class": np.zeros((n, t), np.int32), "num_targets": np.zeros(n, np.int32),
               "budget": np.zeros(n, np.int32),
               "walls": np.tile(np.asarray(PAD_WALL, np.float32), (n, w, 1))}
        for k, s in enumerate(self.scenarios):
            m = len(s.targets)
            out["robot_pos"][k] = np.clip(s.robot[:2], params.lo, params.hi)
            out["robot_heading"][k] = s.robot[2]
            out["target_pos"][k, :m] = [(x, y) for x, y, *_ in s.targets]
            out["target_heading"][k, :m] = [f for _, _, f, _ in s.targets]
            out["target_class"][k, :m] = s.class_ids(params)
            out["num_targets"][k] = m
            out["budget"][k] = min(s.budget, params.max_budget)
            if s.walls:
                out["walls"][k, : len(s.walls)] = s.walls
        return out

    def generate(self, u, params):
        a = self.arrays(params)
        n = len(self.scenarios)
        k = jnp.minimum(jnp.floor(u["scenario"] * n), n - 1).astype(jnp.int32)
        pick = {name: jnp.asarray(v)[k] for name, v in a.items()}
        t = params.max_targets
        return core.SimState(
            robot_pos=pick["robot_pos"], robot_heading=pick["robot_heading"],
            target_pos=pick["target_pos"], target_heading=pick["target_heading"],
            target_class=pick["target_class"], num_targets=pick["num_targets"],
            budget=pick["budget"], initial_budget=pick["budget"],
            entropy_sum=jnp.zeros((t,), jnp.float32), obs_count=jnp.zeros((t,), jnp.int32),
            prob_sum=jnp.zeros((t, params.num_classes), jnp.float32),
            walls=pick["walls"].reshape(params.num_walls, 4),
            time=jnp.zeros((), jnp.int32), episode_return=jnp.zeros((), jnp.float32),
        )


def split_names(spec: str | Sequence[str | Path]) -> list[str]:
    """``"scenario:a,b"``, ``"a,b"`` or ``["a", "b"]`` -> ``["a", "b"]``."""
    if isinstance(spec, (str, Path)):
        spec = str(spec).removeprefix(PREFIX).split(",")
    names = [str(s).strip() for s in spec if str(s).strip()]
    if not names:
        raise ScenarioError("no scenario named")
    return names


def scenario_files(params: SimParams) -> list[Path]:
    """The scenario files ``params`` runs (its generator ``scenario:A[,B...]``, each
    name a path or a built-in scenario), or ``[]`` for another generator: the
    inputs whose content a result file records (:func:`reload.provenance.input_hashes`)."""
    if not params.generator.startswith(PREFIX):
        return []
    return [find(n) for n in split_names(params.generator)]


def check_unchanged(hashes: dict[str, str]) -> None:
    """Refuse (:class:`ScenarioError`) to run scenario files (``{resolved path:
    sha256 now}``) edited since this process read them: it would run, and record,
    the old worlds under the new content's hash. A new process reads them anew."""
    for path, sha in hashes.items():
        if _READ.get(path, sha) != sha:
            raise ScenarioError(f"scenario {path}: edited since this process read it; its "
                                "old worlds would run: run it in a new process")


def generator_name(spec: str | Sequence[str | Path]) -> str:
    return PREFIX + ",".join(split_names(spec))


def resolve(name: str) -> ScenarioGenerator:
    """The generator registered as ``name`` = ``"scenario:A[,B...]"`` (the registry calls
    this the first time such a name is looked up)."""
    return ScenarioGenerator([load_scenario(n) for n in split_names(name)], name)


def scenario_params(spec: str | Sequence[str | Path], params: SimParams | None = None,
                    **changes: Any) -> SimParams:
    """``params`` (default ``SimParams()``) changed to run the scenarios ``spec``
    (names or paths, a list or comma-separated): the generator, the scenarios' world
    size, as many wall slots as the most walled scenario, at least as many target
    slots as the most crowded one, and a ``max_budget`` of at least the longest
    budget. ``changes`` are further ``SimParams`` fields."""
    params = params or SimParams()
    name = generator_name(spec)
    gen = registry.get("generator", name)
    sizes = {s.world_size for s in gen.scenarios}
    if len(sizes) > 1:
        raise ScenarioError(f"scenarios {name}: their world sizes differ ({sorted(sizes)}); "
                            "a list of scenarios must share one world size")
    size = sizes.pop()
    fields = dict(
        generator=name, world_size=size,
        max_targets=max(params.max_targets, *(len(s.targets) for s in gen.scenarios)),
        num_walls=max(len(s.walls) for s in gen.scenarios),
        max_budget=max(params.max_budget, *(s.budget for s in gen.scenarios)),
    )
    fields.update(changes)
    # the uniform generator's wall sizes must stay valid in the scenario's world
    top = size - 4 * params.robot_radius
    fields.setdefault("wall_max_size", min(params.wall_max_size, top))
    fields.setdefault("wall_min_size", min(params.wall_min_size, fields["wall_max_size"]))
    try:
        out = params.replace(**fields)
    except ParamError as e:
        raise ScenarioError(f"scenarios {name}: {e}") from e
    gen.check(out)
    return out


def scenario_options(spec: str | Sequence[str | Path], options: Any = None) -> dict[str, Any]:
    """The ``SimParams`` fields (as a dict of the fields that differ from the defaults)
    that run the scenarios ``spec`` with the further ``options`` (``KEY=VALUE``
    strings, as ``-e`` gives them, or a dict): what ``reload evaluate --scenario``
    passes on as its environment options."""
    from reload.sim.params import field_names, parse_options

    p = scenario_params(spec, SimParams().replace(**parse_options(options, "--env-option")))
    default = SimParams()
    return {f: getattr(p, f) for f in field_names() if getattr(p, f) != getattr(default, f)}
