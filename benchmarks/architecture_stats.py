"""The package's shape, read from its source: the longest files and functions,
the import circles (module level, and counting imports inside functions), the
string comparisons on part names, and the time of ``import reload``.

    python benchmarks/architecture_stats.py [--src src/reload] [--repeat 5]

It prints its figures; it asserts nothing (tests/test_architecture.py does).
"""

from __future__ import annotations

import argparse
import ast
import os
import subprocess
import sys
import time
from pathlib import Path

#: names of algorithms and rewards: a comparison against one of these literals
#: is a branch on a part's name
PART_NAMES = {"sac", "ppo", "dqn", "ppo-set", "ppo-rnn", "ppo-cnn",
              "thesis", "redistributed"}


def module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def function_lengths(tree: ast.AST, mod: str) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.append((node.end_lineno - node.lineno + 1, f"{mod}.{node.name}"))
    return out


def reload_imports(tree: ast.Module, modules: set[str]) -> list[tuple[str, bool]]:
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules
                     else node.module for a in node.names]
        out += [(n, id(node) in top) for n in names if n == "reload" or n.startswith("reload.")]
    return out


def resolve(name: str, modules: set[str]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def private_imports(tree: ast.Module, mod: str) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("reload"):
            for a in node.names:
                if (a.name.startswith("_") and not a.name.startswith("__")
                        and node.module != mod):
                    out.append(f"{mod}: from {node.module} import {a.name}")
    return out


def part_name_comparisons(tree: ast.AST) -> int:
    def is_part(e):
        if isinstance(e, ast.Constant) and isinstance(e.value, str):
            return e.value in PART_NAMES
        if isinstance(e, (ast.Tuple, ast.List, ast.Set)):
            return any(is_part(x) for x in e.elts)
        return False

    count = 0
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            count += sum(is_part(e) for e in [node.left, *node.comparators])
        elif isinstance(node, ast.match_case) and isinstance(node.pattern, ast.MatchValue):
            count += is_part(node.pattern.value)
    return count


def import_time(src: Path, repeat: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(src.parent))
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import reload"], env=env, check=True)
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--src", default=str(Path(__file__).resolve().parents[1] / "src" / "reload"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args()
    src = Path(args.src).resolve()
    paths = {module_name(p, src): p for p in sorted(src.rglob("*.py"))}
    modules = set(paths)
    trees = {m: ast.parse(p.read_text()) for m, p in paths.items()}

    files = sorted(((len(p.read_text().splitlines()), m) for m, p in paths.items()), reverse=True)
    funcs = sorted((x for m, t in trees.items() for x in function_lengths(t, m)), reverse=True)
    print(f"files: {len(files)}, lines: {sum(n for n, _ in files)}")
    print("longest files:", ", ".join(f"{m} {n}" for n, m in files[:args.top]))
    print("longest functions:", ", ".join(f"{m} {n}" for n, m in funcs[:args.top]))
    print(f"functions over 80 lines: {sum(n > 80 for n, _ in funcs)}")

    for label, only_top in (("module-level", True), ("all (incl. inside functions)", False)):
        graph = {m: set() for m in modules}
        for m, t in trees.items():
            for name, top in reload_imports(t, modules):
                target = resolve(name, modules)
                if (top or not only_top) and target and not (m == target
                                                             or m.startswith(target + ".")):
                    graph[m].add(target)
        cyc = [c for c in cycles(graph) if c != ["reload"]]
        print(f"import circles, {label}: {len(cyc)}")
        for c in cyc:
            print("   ", " <-> ".join(c))
    n_in = sum(not top for t in trees.values() for _, top in reload_imports(t, modules))
    n_all = sum(1 for t in trees.values() for _ in reload_imports(t, modules))
    print(f"reload imports inside functions: {n_in} of {n_all}")
    priv = [x for m, t in trees.items() for x in private_imports(t, m)]
    print(f"private names imported across modules: {len(priv)}")
    for x in priv:
        print("   ", x)
    comps = {m: part_name_comparisons(t) for m, t in trees.items()}
    print(f"string comparisons on part names: {sum(comps.values())} in "
          f"{sum(v > 0 for v in comps.values())} files: "
          + ", ".join(f"{m} {v}" for m, v in sorted(comps.items()) if v))
    print(f"import reload: {import_time(src, args.repeat) * 1000:.0f} ms "
          f"(best of {args.repeat}, a fresh interpreter each)")


if __name__ == "__main__":
    main()
