"""The visibility graph of ``reload.policies.wall_paths`` against an older commit's:
its edges, distances and every path (length, first waypoint, direct) on worlds
drawn by ``core.reset``, compared bitwise, and ``plan()``'s time per call, both in
this process.

    python benchmarks/compare_wall_paths.py [--against 1ff3d6c~1] [--worlds 10]
                                            [--walls 64 8]

Prints one row per wall count. One run on a shared machine: give ``uptime``'s load
with the times (docs/reliability.md, Edge values).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

import jax
import jax.numpy as jnp

from reload.policies import wall_paths as new
from reload.policies.base import view
from reload.sim import core
from reload.sim.params import SimParams


def load_old(rev: str):
    """``wall_paths`` as it was at ``rev`` (``git show``), as a module."""
    src = subprocess.run(["git", "show", f"{rev}:src/reload/policies/wall_paths.py"],
                         capture_output=True, text=True, check=True).stdout
    path = os.path.join(tempfile.mkdtemp(), "old_wall_paths.py")
    with open(path, "w") as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location("old_wall_paths", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def per_call(f, obs, n=5) -> float:
    jax.block_until_ready(f(obs))
    t0 = time.perf_counter()
    for _ in range(n):
        jax.block_until_ready(f(obs))
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="1ff3d6c~1")
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--walls", type=int, nargs="+", default=[64, 8])
    args = ap.parse_args()
    old = load_old(args.against)
    print(f"load {os.getloadavg()[0]:.1f}; against {args.against}", flush=True)
    for walls in args.walls:
        p = SimParams().replace(num_walls=walls, observation="relative+counts+map")
        f_old = jax.jit(lambda ob, p=p: old.plan(view(ob, p), p))
        f_new = jax.jit(lambda ob, p=p: new.plan(view(ob, p), p))
        differ = 0
        for s in range(args.worlds):
            obs, _ = core.reset(jax.random.PRNGKey(100 + s), p)
            (go, po), (gn, pn) = f_old(obs), f_new(obs)
            pairs = [(go.edge, gn.edge), (go.dist, gn.dist), *zip(po, pn, strict=True)]
            differ += not all(bool(jnp.array_equal(a, b, equal_nan=True)) for a, b in pairs)
        obs, _ = core.reset(jax.random.PRNGKey(0), p)
        t_old, t_new = per_call(f_old, obs), per_call(f_new, obs)
        print(f"num_walls={walls}: {args.worlds} worlds, {differ} with any difference in "
              f"edges, distances or paths; plan() {1e3 * t_old:.0f} ms before, "
              f"{1e3 * t_new:.0f} ms now ({t_old / t_new:.1f}x); load "
              f"{os.getloadavg()[0]:.1f}", flush=True)
    sys.exit(0)


if __name__ == "__main__":
    main()
