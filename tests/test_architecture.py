"""The package's layers, read from its source: every ``import reload...`` (at module
level or inside a function) points downward or sideways, never up, and
module-level imports form no circle.

Layers, lowest first: utilities (fileio, provenance, progress); the simulator (sim/);
the checkpoint file format, Gymnasium/gymnax fronts and policies (ckpt, envs/,
policies/); evaluation and rendering (evaluate/, render/); training (train/);
the pipeline and the command line (reproduce/, cli, cliutil, every */cli.py).
The one upward import allowed: a Gymnasium front drawing with the renderer."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "reload"

LAYERS = {
    "reload.fileio": 0, "reload.provenance": 0, "reload.progress": 0,
    "reload.sim": 1,
    "reload.ckpt": 2, "reload.envs": 2, "reload.policies": 2, "reload.pretrained": 2,
    "reload.evaluate": 3, "reload.render": 3,
    "reload.train": 4,
    "reload.reproduce": 5, "reload.cli": 5, "reload.cliutil": 5, "reload.__main__": 5,
}
ALLOWED_UP = {("reload.envs.gym_env", "reload.render")}  # env.render() draws with the renderer


def module_name(path: Path) -> str:
    """``src/reload/sim/core.py`` -> ``reload.sim.core``."""
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def layer(mod: str) -> int | None:
    if mod.endswith(".cli"):  # a package's command-line registration is CLI code
        return 5
    best = None
    for prefix, n in LAYERS.items():
        if mod == prefix or mod.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, n)
    return None if best is None else best[1]


def imports(path: Path) -> list[tuple[str, bool]]:
    """``(imported reload module, at module level?)`` of one source file."""
    tree = ast.parse(path.read_text())
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # ``from pkg import sub`` imports the submodule; ``from mod import name`` mod
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES
                     else node.module for a in node.names]
        for n in names:
            if n.startswith("reload.") or n == "reload":
                out.append((n, id(node) in top))
    return out


def resolve(name: str) -> str | None:
    """The module an imported name lives in (``reload.sim.core.step`` -> ``reload.sim.core``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None



def test_every_module_has_a_layer():
    assert [m for m in MODULES if m != "reload" and layer(m) is None] == []


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if m != "reload"))
def test_imports_point_down(mod):
    mine = layer(mod)
    bad = []
    for name, _ in imports(MODULES[mod]):
        target = resolve(name)
        if target in (None, "reload"):  # the package root: its version, its registrations
            continue
        if layer(target) > mine and not any(mod == a and target.startswith(b)
                                            for a, b in ALLOWED_UP):
            bad.append(f"{mod} (layer {mine}) imports {target} (layer {layer(target)})")
    assert bad == []


def test_no_import_circle_at_module_level():
    graph = {m: set() for m in MODULES}
    for m, path in MODULES.items():
        for name, top in imports(path):
            target = resolve(name)
            # a submodule's own packages are initialised before it anyway
            if top and target and not (m == target or m.startswith(target + ".")):
                graph[m].add(target)
    seen, stack, on_stack, cycles = {}, [], set(), []

    def visit(m):
        seen[m] = True
        stack.append(m)
        on_stack.add(m)
        for n in sorted(graph[m]):
            if n in on_stack:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in seen:
                visit(n)
        stack.pop()
        on_stack.discard(m)

    for m in sorted(graph):
        if m not in seen:
            visit(m)
    assert cycles == []


def test_evaluation_never_imports_training():
    for m, path in MODULES.items():
        if m.startswith(("reload.evaluate", "reload.policies", "reload.render")):
            assert not [n for n, _ in imports(path) if n.startswith("reload.train")], m
