"""The planner's candidate moves and what each leads to: where every target lies
after it (drive, then turn), which looks it makes, and, with walls, where the
core's clamping and pushing leave the robot.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from reload.policies import wall_paths
from reload.policies.planner.tables import (
    FOV_MARGIN,
    FOV_SURE,
    PlanConfig,
    drive_then_turn,
    motion,
    psi,
    push_out,
)
from reload.sim import core
from reload.sim.actions import action_format
from reload.sim.params import SimParams


def candidates(params: SimParams, cfg: PlanConfig) -> tuple[jax.Array, jax.Array]:
    """(drive units, turn degrees) of every candidate move."""
    lin, ang = motion(params)
    fmt = action_format(params)
    if fmt.discrete:
        return tuple(jnp.asarray(x) for x in fmt.moves(params))
    drives = jnp.linspace(0.0, lin, cfg.drive_grid)
    if cfg.back_drive:
        drives = jnp.concatenate([jnp.array([-0.25 * lin]), drives])
    turns = jnp.linspace(-ang, ang, cfg.turn_grid)
    s, t = jnp.meshgrid(drives, turns, indexing="ij")
    return s.ravel(), t.ravel()


class Prediction(NamedTuple):
    dist: jax.Array  # (C, T) distance to each target after the move
    bearing: jax.Array  # (C, T) its bearing from the new heading
    from_t: jax.Array  # (C, T) direction target -> robot, planner's heading frame
    in_view: jax.Array  # (C, T) bool, may be in view (within FOV_MARGIN of the edge)
    sure: jax.Array  # (C, T) bool, certainly in view
    pos: jax.Array | None = None  # (C, 2) with walls: new position, robot-centred world frame
    heading_w: jax.Array | None = None  # (C,) with walls: new heading, world degrees


def predict(o, s, tau, heading, params: SimParams, pose=None,
            gr: wall_paths.Graph | None = None) -> Prediction:
    """Where every target would be after each candidate move (drive, then turn).
    ``pose`` (oracle only: world position and heading) clamps the drive at the
    world's edge as the simulator does. With walls (``gr``, from a map
    observation) the drive is clamped at the world's edge and pushed out of the
    walls as the core does, and a look that a wall blocks is not made."""
    new_pos = heading_w = None
    if gr is not None:
        c, sn = o.frame[0], o.frame[1]
        r = params.robot_radius
        lo, hi = o.world[0:2] + r, o.world[2:4] - r
        q = jnp.clip(jnp.stack([s * c, s * sn], axis=-1), lo, hi)
        q = jax.vmap(lambda x: core.push_out_of_walls(x, o.walls, r))(q)
        new_pos = jnp.clip(q, lo, hi)
        px, py = wall_paths.world_to_body(new_pos[:, 0], new_pos[:, 1], o.frame)
        heading_w = jnp.rad2deg(core.arctan2(sn, c)) + tau
    elif pose is not None:
        pos, head = pose
        hr = jnp.deg2rad(head)
        wx = jnp.clip(pos[0] + s * jnp.cos(hr), params.lo, params.hi) - pos[0]
        wy = jnp.clip(pos[1] + s * jnp.sin(hr), params.lo, params.hi) - pos[1]
        # the drive as a (right, forward) displacement in the body frame
        px, py = wx * jnp.sin(hr) - wy * jnp.cos(hr), wx * jnp.cos(hr) + wy * jnp.sin(hr)
    else:
        px, py = jnp.zeros_like(s), s
    if params.solid_targets:
        qx, qy = push_out(o.dx[None, :] - px[:, None], o.dy[None, :] - py[:, None],
                          o.mask[None, :], params)
        ndx, ndy = drive_then_turn(qx, qy, 0.0, tau[:, None])
    else:
        ndx, ndy = drive_then_turn(o.dx[None, :] - px[:, None], o.dy[None, :], py[:, None],
                                   tau[:, None])
    nd = jnp.sqrt(ndx**2 + ndy**2)
    nb = psi(ndx, ndy)
    from_t = heading + tau[:, None] + psi(-ndx, -ndy)
    # a look is certain only well inside the FOV; one near its edge may happen
    # (rounding): the looks a move may make by accident count with the margin
    ok = (nd >= params.under_robot_eps) & o.mask[None, :]
    if gr is not None:
        tx, ty = wall_paths.body_to_world(o.dx, o.dy, o.frame)
        tw = jnp.stack([tx, ty], axis=-1)
        blocked = jax.vmap(lambda x: core.sight_blocked(x, tw, o.walls))(new_pos)
        ok = ok & ~blocked
    in_view = (jnp.abs(nb) <= 0.5 * params.fov + FOV_MARGIN) & ok
    sure = (jnp.abs(nb) <= 0.5 * params.fov - FOV_SURE) & ok
    return Prediction(nd, nb, from_t, in_view, sure, new_pos, heading_w)
