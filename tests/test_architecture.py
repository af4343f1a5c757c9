"""The package's layers, read from its source: every ``import reload...`` (at module
level or inside a function) points downward or sideways, never up; imports form
no circle, counting those inside functions; no module takes another's private
(underscored) names; and every module says in its docstring's first line what it
is for.

Layers, lowest first: utilities (fileio, provenance, versions, progress); the simulator (sim/);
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
    "reload.fileio": 0, "reload.provenance": 0, "reload.versions": 0, "reload.progress": 0,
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


def import_graph(module_level_only: bool) -> dict[str, set[str]]:
    """Module -> the reload modules it imports (a submodule's own packages left out:
    they are initialised before it anyway)."""
    graph = {m: set() for m in MODULES}
    for m, path in MODULES.items():
        for name, top in imports(path):
            target = resolve(name)
            if ((top or not module_level_only) and target
                    and not (m == target or m.startswith(target + "."))):
                graph[m].add(target)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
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
    # the package root imports its subpackages for their registrations; a module
    # importing ``reload`` itself (its version) closes no real circle
    return [c for c in cycles if "reload" not in c]


def test_no_import_circle_at_module_level():
    assert circles(import_graph(module_level_only=True)) == []


def test_no_import_circle_even_inside_functions():
    """An import inside a function is still a dependency: deferring it hides a circle
    from Python, not from the reader."""
    assert circles(import_graph(module_level_only=False)) == []


def test_the_circle_check_sees_imports_inside_functions():
    graph = {"reload.a": {"reload.b"}, "reload.b": set()}
    assert circles(graph) == []
    graph["reload.b"].add("reload.a")  # as if b imported a inside a function
    assert circles(graph) == [["reload.a", "reload.b", "reload.a"]]


def private_imports(mod: str, path: Path) -> list[str]:
    """``from x import _name`` (or ``import x._mod``) of another module's private name."""
    bad = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if not node.module.startswith("reload") or node.module == mod:
                continue
            bad += [f"{mod}: from {node.module} import {a.name}" for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if node.module else [])
            bad += [f"{mod}: import {n}" for n in names if n.startswith("reload") and any(
                p.startswith("_") and not p.startswith("__") for p in n.split("."))]
    return bad


def test_no_private_name_is_imported_across_modules():
    assert [x for m, p in MODULES.items() for x in private_imports(m, p)] == []


def test_the_private_import_check_refuses_one(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from reload.sim.core import _private\nfrom reload import __version__\n")
    assert private_imports("reload.other", f) == [
        "reload.other: from reload.sim.core import _private"]
    f.write_text("from reload.policies import _plan\n")
    assert private_imports("reload.other", f) == ["reload.other: from reload.policies import _plan"]


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_every_module_says_what_it_is_for(mod):
    """Its docstring's first line: one line of purpose."""
    doc = ast.get_docstring(ast.parse(MODULES[mod].read_text()), clean=False)
    assert doc and doc.strip(), f"{mod} has no docstring"
    first = doc.lstrip().splitlines()[0].strip()
    assert len(first) >= 20, f"{mod}: the docstring's first line says too little: {first!r}"


def test_evaluation_never_imports_training():
    for m, path in MODULES.items():
        if m.startswith(("reload.evaluate", "reload.policies", "reload.render")):
            assert not [n for n, _ in imports(path) if n.startswith("reload.train")], m


def test_import_reload_changes_no_jax_setting():
    """``import reload`` leaves every process-wide JAX setting as it found it (the
    single env's dispatch choice is made where that env is built, reload.envs.dispatch)."""
    import subprocess
    import sys

    code = ("import jax, os\n"
            "os.environ.pop('JAX_CPU_ENABLE_ASYNC_DISPATCH', None)\n"
            "before = {n: repr(v) for n, v in jax.config.values.items()}\n"
            "import reload, reload.policies, reload.evaluate, reload.train\n"
            "after = {n: repr(v) for n, v in jax.config.values.items()}\n"
            "print(sorted(n for n in after if before.get(n) != after[n]))\n"
            "from reload.envs import SimpleSimEnv\n"
            "SimpleSimEnv()\n"
            "print(jax.config.values['jax_cpu_enable_async_dispatch'])\n")
    env = {k: v for k, v in __import__("os").environ.items()
           if k != "JAX_CPU_ENABLE_ASYNC_DISPATCH"}
    env["PYTHONPATH"] = str(SRC.parent)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[:2] == ["[]", "False"]  # the env still makes its choice


def test_no_function_is_longer_than_a_screen():
    """At most 80 lines a function (its decorators left out)."""
    long = []
    for m, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long.append(f"{m}.{node.name}: {n} lines")
    assert long == []
