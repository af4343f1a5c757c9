"""The approach table: the cost, in steps, of a first good look at a target from
any pose near it, by value iteration over the robot's exact kinematics, cached
in memory and on disk.

It is computed once per :class:`SimParams` in the target's frame with its facing
along +x; a facing hypothesis is a rotation of that frame.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from reload.fileio import atomic_write
from reload.policies.planner.tables import (
    FOV_SURE,
    PHI_STEP,
    PSI_STEP,
    R_GRID,
    contact,
    entropy_tables,
    lookup_da,
    lookup_dist,
    motion,
)
from reload.sim.actions import action_format
from reload.sim.params import SimParams


def r_cell(r):
    """The approach table's distance cell of ``r``: the last grid distance <= r
    (clipped to the grid)."""
    rg = jnp.asarray(R_GRID)
    rc = jnp.clip(r, 0.0, rg[-1])
    return jnp.clip(jnp.searchsorted(rg, rc, side="right") - 1, 0, len(R_GRID) - 2)


def _interp3(table, r, phi, psi_, cell=None):
    """Trilinear interpolation of an approach table at (r, phi, psi) (any
    shape); phi and psi are periodic; beyond the last distance the cost grows
    by one step per drive length (added by the caller)."""
    rg = jnp.asarray(R_GRID)
    rc = jnp.clip(r, 0.0, rg[-1])
    i = r_cell(r) if cell is None else cell
    fr = (rc - rg[i]) / (rg[i + 1] - rg[i])
    x = (phi + 180.0) / PHI_STEP
    y = (psi_ + 180.0) / PSI_STEP
    j0 = jnp.floor(x).astype(jnp.int32)
    k0 = jnp.floor(y).astype(jnp.int32)
    fj, fk = x - j0, y - k0
    nj, nk = table.shape[1], table.shape[2]
    j0, j1 = jnp.mod(j0, nj), jnp.mod(j0 + 1, nj)
    k0, k1 = jnp.mod(k0, nk), jnp.mod(k0 + 1, nk)

    def at(ii, f):
        a = table[ii, j0, k0] * (1 - fk) + table[ii, j0, k1] * fk
        b = table[ii, j1, k0] * (1 - fk) + table[ii, j1, k1] * fk
        return (a * (1 - fj) + b * fj) * f

    return at(i, 1 - fr) + at(i + 1, fr)


def _dp_actions(params: SimParams) -> tuple[np.ndarray, np.ndarray]:
    lin, ang = motion(params)
    fmt = action_format(params)
    if fmt.discrete:
        return fmt.moves(params)
    drives = np.array([-0.25, 0.0, 0.125, 0.25, 0.5, 0.75, 1.0], np.float32) * lin
    turns = np.linspace(-ang, ang, 9).astype(np.float32)
    s, t = np.meshgrid(drives, turns, indexing="ij")
    return s.ravel(), t.ravel()


def _np_wrap(deg: np.ndarray) -> np.ndarray:
    return 180.0 - np.mod(180.0 - deg, 360.0)


def _corners(r, phi, psi_, shape):
    """Flat indices (8, ...) and weights (8, ...) of the trilinear interpolation
    of a table of ``shape`` at (r, phi, psi) (NumPy; see :func:`_interp3`)."""
    nr, nj, nk = shape
    rc = np.clip(r, 0.0, R_GRID[-1])
    i = np.clip(np.searchsorted(R_GRID, rc, side="right") - 1, 0, nr - 2)
    fr = (rc - R_GRID[i]) / (R_GRID[i + 1] - R_GRID[i])
    x, y = (phi + 180.0) / PHI_STEP, (psi_ + 180.0) / PSI_STEP
    j0, k0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fj, fk = x - j0, y - k0
    idx, wts = [], []
    for di, wi in ((0, 1 - fr), (1, fr)):
        for dj, wj in ((0, 1 - fj), (1, fj)):
            for dk, wk in ((0, 1 - fk), (1, fk)):
                idx.append(((i + di) * nj + np.mod(j0 + dj, nj)) * nk + np.mod(k0 + dk, nk))
                wts.append(wi * wj * wk)
    return np.stack(idx).astype(np.int32), np.stack(wts).astype(np.float32)


TABLE_VERSION = 1  # bump whenever the value iteration below changes


def _cache_path(params: SimParams, look_weight: float, known_facing: bool) -> Path:
    root = os.environ.get("RELOAD_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "reload")
    key = json.dumps([TABLE_VERSION, params.to_dict(), float(look_weight), bool(known_facing)],
                     sort_keys=True)
    return Path(root) / f"approach-{hashlib.sha256(key.encode()).hexdigest()[:20]}.npy"


# the SimParams fields an approach table depends on (motion, sensing, detector);
# the others (numbers of targets and walls, budget, reward scale, ...) do not
# change it, so they are reset to their defaults before caching
TABLE_FIELDS = ("world_size", "fov", "num_classes", "linear_step", "angular_step",
                "discrete_move", "discrete_turn", "distance_weight", "orientation_weight",
                "distance_falloff", "noise_std", "under_robot_eps", "action", "solid_targets",
                "robot_radius", "target_radius")


def approach_table(params: SimParams, look_weight: float, known_facing: bool = True
                   ) -> np.ndarray:
    """:func:`solve_approach_table`, cached in memory and on disk (under
    ``$RELOAD_CACHE_DIR``, else ``~/.cache/reload``; the file name hashes the
    fields in ``TABLE_FIELDS`` and ``TABLE_VERSION``). A missing, unreadable or
    unwritable cache only means solving again (seconds)."""
    canon = SimParams(**{f: getattr(params, f) for f in TABLE_FIELDS})
    return _approach_table(canon, float(look_weight), bool(known_facing))


@functools.lru_cache(maxsize=16)
def _approach_table(params: SimParams, look_weight: float, known_facing: bool) -> np.ndarray:
    path = _cache_path(params, look_weight, known_facing)
    shape = (len(R_GRID), int(360 / PHI_STEP), int(360 / PSI_STEP))
    try:
        table = np.load(path)
        if table.shape == shape and np.all(np.isfinite(table)):
            return table
    except (OSError, ValueError):
        pass
    print(f"planner: solving an approach table (once per machine, about 10 s; cached in "
          f"{path.parent})", file=sys.stderr, flush=True)
    table = solve_approach_table(params, look_weight, known_facing)
    try:
        atomic_write(path, lambda tmp: np.save(tmp, table), suffix=".npy")
    except OSError:
        pass
    return table


def solve_approach_table(params: SimParams, look_weight: float, known_facing: bool = True
                         ) -> np.ndarray:
    """(Nr, Nphi, Npsi) cost, in steps, of the best way to a first look at a
    target, from the robot at distance r from it, at position angle phi around
    it (0 = straight in front of it) and with the target at bearing psi from the
    robot's heading. A step costs 1; the step that brings the target into view
    ends the approach at a cost of ``look_weight`` times the look's expected
    entropy E[H](d, alpha) (alpha = |phi| then; with ``known_facing=False`` the
    facing is unknown and the look's cost is E[H](d) averaged over alpha, so the
    table does not depend on phi). Value iteration to a fixed
    point over the exact kinematics (without the world's edge or walls); the
    geometry of every transition is computed once, so each sweep is a gather."""
    lin, _ = motion(params)
    tab = entropy_tables(params)
    phis = np.arange(-180.0, 180.0, PHI_STEP)
    psis = np.arange(-180.0, 180.0, PSI_STEP)
    r, ph, ps = np.meshgrid(R_GRID.astype(np.float64), phis, psis, indexing="ij")
    shape = r.shape
    x, y = r * np.cos(np.deg2rad(ph)), r * np.sin(np.deg2rad(ph))
    h = ph + 180.0 - ps  # heading: the target is at bearing psi
    s, t = _dp_actions(params)
    hr = np.deg2rad(h)[..., None]
    x2 = x[..., None] + s * np.cos(hr)
    y2 = y[..., None] + s * np.sin(hr)
    r2 = np.sqrt(x2**2 + y2**2)
    if params.solid_targets:  # the simulator pushes the robot radially out to contact
        out = np.where(r2 < contact(params), contact(params) / np.maximum(r2, 1e-9), 1.0)
        x2, y2 = x2 * out, y2 * out
        r2 = np.sqrt(x2**2 + y2**2)
    ph2 = np.rad2deg(np.arctan2(y2, x2))
    ps2 = _np_wrap(ph2 + 180.0 - (h[..., None] + t))
    seen = (np.abs(ps2) <= 0.5 * params.fov - FOV_SURE) & (r2 >= params.under_robot_eps)
    with jax.ensure_compile_time_eval():
        r2j = jnp.asarray(r2, jnp.float32)
        h_look = np.asarray(lookup_da(tab.h_da, r2j, jnp.asarray(np.abs(ph2), jnp.float32))
                            if known_facing else lookup_dist(tab.h_dist, r2j))
    fixed = np.where(seen, look_weight * h_look, 1.0 + np.maximum(r2 - R_GRID[-1], 0.0) / lin)
    idx, wts = _corners(r2, ph2, ps2, shape)
    wts = np.where(seen[None], 0.0, wts).astype(np.float32)
    v = (r / lin + look_weight).astype(np.float32).ravel()
    fixed = fixed.astype(np.float32)
    # NumPy sweeps (no jit: this runs once per SimParams, possibly while a
    # policy is being traced, where a jitted loop would be staged instead)
    for _ in range(200):
        q = fixed + np.einsum("c...,c...->...", wts, v[idx])
        nv = q.min(axis=-1).ravel()
        delta = float(np.max(np.abs(nv - v)))
        v = nv
        if delta < 1e-3:
            break
    return v.reshape(shape)


def approach_cost(table, r, phi, psi_, params: SimParams, cell=None):
    """:func:`approach_table` interpolated at any (r, phi, psi) (``cell``: the
    distance cells of ``r``, if already found, :func:`r_cell`)."""
    lin, _ = motion(params)
    return (_interp3(jnp.asarray(table), r, phi, psi_, cell)
            + jnp.maximum(r - R_GRID[-1], 0.0) / lin)
