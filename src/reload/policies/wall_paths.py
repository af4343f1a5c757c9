"""Walls for the policies that plan: the map of a map observation, and shortest
paths around the walls (pure JAX at act time).

A map observation (``relative+counts+map``, :class:`reload.sim.observations.MapObservation`)
holds the walls and the world square in the *robot-centred world frame*: world
axes, the robot at the origin. The targets' body-frame offsets are rotated into
that frame, so that every rectangle stays axis-aligned.

Where the robot's centre can go: outside every wall grown by ``robot_radius``
(the core pushes a robot out of that region, semantics section 1) and inside
the world shrunk by ``robot_radius`` (it clamps there). Shortest paths for such
a point around axis-aligned rectangles bend only at the grown rectangles'
corners, so the paths are those of a **visibility graph**: its nodes are the
targets and the corners of every wall grown by ``robot_radius + NODE_GAP``
(those inside the world and clear of every other wall), its edges the segments
that cross no grown wall, weighted by their length; all-pairs shortest paths by
Floyd-Warshall over the ``T + 4 W`` nodes (21 for 5 targets and 4 walls), a
few thousand slab tests and a ``(T + 4W)^3`` min-plus per step. The robot is
joined to the nodes it sees.

:func:`plan` gives, for each target, the path length from the robot and the
first waypoint of that path (the target itself when the straight line is
clear); :func:`path_length_from` the path length from any points to one
target (the planner's candidates).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim.params import SimParams

NODE_GAP = 3.0  # units: corner nodes lie this far outside the grown walls
SLACK = 0.5  # units: segments may graze a grown wall by this much (the core's push-out)
REACHED = 1.0  # units: a waypoint this close is passed


def has_map(o) -> bool:
    """Whether a decoded observation holds the map (a map observation format)."""
    return o.walls is not None and o.world is not None and o.frame is not None


def body_to_world(dx, dy, frame):
    """Body-frame offsets (right, forward) -> robot-centred world axes."""
    c, s = frame[0], frame[1]
    return dx * s + dy * c, -dx * c + dy * s


def world_to_body(x, y, frame):
    """Robot-centred world axes -> body-frame offsets (right, forward)."""
    c, s = frame[0], frame[1]
    return x * s - y * c, x * c + y * s


def segment_hits(p: jax.Array, q: jax.Array, rects: jax.Array, margin: float) -> jax.Array:
    """(...,) bool: whether segment p-q (points (..., 2)) passes through the open
    interior of any rectangle of ``rects`` (W, 4) grown by ``margin`` (a segment along
    a face does not count).

    The separating-axis test of a segment and an axis-aligned box: they meet iff
    their projections overlap, strictly, on the x axis, the y axis and the segment's
    normal. It needs no division, so it is many times cheaper than the slab method
    (``(lo - p) / d`` per axis) it replaced, and it is what made ``num_walls=64``
    affordable for the policies that plan (the ``(T + 4W)^2`` node pairs times ``W``
    walls of :func:`graph`, 4.4 million tests per step there). The two tests agree
    on every pair of 30 worlds of 64 walls (2 million tests, the nodes' segments and
    the robot's; docs/reliability.md). An axis along which the segment is flat
    (``|d| < 1e-9``) is tested at ``p``, as before; a segment flat on both (a point)
    hits a box that holds it."""
    if rects.shape[0] == 0:
        return jnp.zeros(jnp.broadcast_shapes(p.shape, q.shape)[:-1], bool)
    lo = rects[:, 0:2] - margin
    hi = rects[:, 2:4] + margin
    centre, half = (lo + hi) * 0.5, (hi - lo) * 0.5
    d = q - p
    flat = jnp.abs(d) < 1e-9
    p_lo = jnp.where(flat, p, jnp.minimum(p, q))[..., None, :]
    p_hi = jnp.where(flat, p, jnp.maximum(p, q))[..., None, :]
    boxes = jnp.all((p_lo < hi) & (p_hi > lo), axis=-1)  # (..., W) the x and y axes
    nx, ny = -d[..., 1:2], d[..., 0:1]  # the segment's normal, (..., 1) against (W,)
    reach = jnp.abs(nx) * half[:, 0] + jnp.abs(ny) * half[:, 1]
    off = jnp.abs(nx * (centre[:, 0] - p[..., 0:1]) + ny * (centre[:, 1] - p[..., 1:2]))
    normal = (off < reach) | jnp.all(flat, axis=-1)[..., None]
    return jnp.any(boxes & normal, axis=-1)


class Graph(NamedTuple):
    nodes: jax.Array  # (N, 2) robot-centred world frame: T targets, then 4 W corners
    valid: jax.Array  # (N,) bool
    dist: jax.Array  # (N, N) shortest path lengths between nodes (inf: none)
    edge: jax.Array  # (N, N) lengths of the direct edges (inf: none)
    walls: jax.Array  # (W, 4)
    margin: float  # the grown walls' margin of the segment tests


def graph(o, params: SimParams) -> Graph:
    """The visibility graph of a decoded map observation ``o``."""
    r = params.robot_radius
    tx, ty = body_to_world(o.dx, o.dy, o.frame)
    targets = jnp.stack([tx, ty], axis=-1)
    w = o.walls
    g = r + NODE_GAP
    corners = jnp.stack([jnp.stack([w[:, 0] - g, w[:, 1] - g], -1),
                         jnp.stack([w[:, 2] + g, w[:, 1] - g], -1),
                         jnp.stack([w[:, 2] + g, w[:, 3] + g], -1),
                         jnp.stack([w[:, 0] - g, w[:, 3] + g], -1)], axis=1).reshape(-1, 2)
    lo, hi = o.world[0:2] + r, o.world[2:4] - r
    margin = r - SLACK
    in_world = jnp.all((corners >= lo) & (corners <= hi), axis=-1)
    inside = jnp.all((corners[:, None, :] > w[None, :, 0:2] - margin)
                     & (corners[:, None, :] < w[None, :, 2:4] + margin), axis=-1)  # (4W, W)
    clear = ~jnp.any(inside, axis=-1)
    nodes = jnp.concatenate([targets, corners])
    valid = jnp.concatenate([o.mask, in_world & clear])
    # a segment is tested once, from its lower-numbered node (the graph is undirected;
    # half the tests of every pair both ways)
    n = nodes.shape[0]
    i, j = np.triu_indices(n, 1)
    seg = jnp.zeros((n, n), bool).at[i, j].set(segment_hits(nodes[i], nodes[j], w, margin))
    seg = seg | seg.T
    length = jnp.sqrt(jnp.sum((nodes[:, None, :] - nodes[None, :, :]) ** 2, axis=-1))
    ok = valid[:, None] & valid[None, :] & ~seg
    dist = jnp.where(ok, length, jnp.inf)
    dist = jnp.where(jnp.eye(n, dtype=bool), 0.0, dist)
    edge = dist
    def relax(k, d):  # Floyd-Warshall, one intermediate node at a time
        col = jax.lax.dynamic_slice_in_dim(d, k, 1, axis=1)
        row = jax.lax.dynamic_slice_in_dim(d, k, 1, axis=0)
        return jnp.minimum(d, col + row)

    dist = jax.lax.fori_loop(0, n, relax, dist)
    return Graph(nodes, valid, dist, edge, w, margin)


def path_length_from(gr: Graph, points: jax.Array, goal: jax.Array
                     ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Shortest path length from each of ``points`` (..., 2) to target slot ``goal``
    (inf if none), its first waypoint (..., 2), and whether that is the target
    itself (the straight line is clear), and the waypoint's node index. Nodes
    within ``REACHED`` of a point are taken as passed."""
    seen = ~segment_hits(points[..., None, :], gr.nodes, gr.walls, gr.margin) & gr.valid
    leg = jnp.sqrt(jnp.sum((points[..., None, :] - gr.nodes) ** 2, axis=-1))
    total = jnp.where(seen & (leg > REACHED), leg + gr.dist[:, goal], jnp.inf)
    j = jnp.argmin(total, axis=-1)
    via = jnp.take_along_axis(total, j[..., None], axis=-1)[..., 0]
    direct = seen[..., goal]
    best = jnp.where(direct, leg[..., goal], via)
    j = jnp.where(direct, goal, j)
    return best, gr.nodes[j], direct, j


def turn_angle(a: jax.Array, b: jax.Array, c: jax.Array) -> jax.Array:
    """Degrees in [0, 180] the heading turns at ``b`` on the way a -> b -> c."""
    u, v = b - a, c - b
    cu = jnp.sum(u * v, axis=-1)
    cr = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return jnp.abs(jnp.rad2deg(jnp.arctan2(cr, cu)))


def corner_costs(gr: Graph, goal: jax.Array, cost_of_turn) -> tuple[jax.Array, jax.Array]:
    """For every node j: the next node on its shortest path to target slot
    ``goal``, and the sum of ``cost_of_turn(degrees)`` over the corners of that
    path after j (0 at the goal; inf where there is no path)."""
    n = gr.nodes.shape[0]
    nxt = jnp.argmin(gr.edge + gr.dist[:, goal][None, :]
                     + jnp.where(jnp.eye(n, dtype=bool), jnp.inf, 0.0), axis=1)
    nxt = jnp.where(jnp.arange(n) == goal, goal, nxt)
    nn = nxt[nxt]
    turn = jnp.where((nxt == goal) | (nn == nxt), 0.0,
                     cost_of_turn(turn_angle(gr.nodes, gr.nodes[nxt], gr.nodes[nn])))
    def back(_, total):  # a shortest path visits each node at most once
        return jnp.where(nxt == goal, 0.0, turn + total[nxt])

    total = jax.lax.fori_loop(0, n, back, jnp.zeros((n,)))
    return nxt, jnp.where(jnp.isfinite(gr.dist[:, goal]), total, jnp.inf)


class Paths(NamedTuple):
    length: jax.Array  # (T,) path length from the robot to each target (inf: none)
    hop_dx: jax.Array  # (T,) body-frame offset of the first waypoint to each target
    hop_dy: jax.Array
    direct: jax.Array  # (T,) bool: the first waypoint is the target itself


def plan(o, params: SimParams) -> tuple[Graph, Paths]:
    """The visibility graph and, for every target, the shortest path from the robot."""
    gr = graph(o, params)
    t = params.max_targets
    robot = jnp.zeros((2,))
    length, hop, direct, _ = jax.vmap(lambda g: path_length_from(gr, robot, g))(
        jnp.arange(t))
    hx, hy = world_to_body(hop[:, 0], hop[:, 1], o.frame)
    return gr, Paths(jnp.where(o.mask, length, jnp.inf), hx, hy, direct)
