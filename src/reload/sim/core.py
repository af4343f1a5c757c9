"""SimpleSim as pure JAX functions (docs/semantics.md sections 1-5).

The style is gymnax's: explicit :class:`SimState`, a frozen
:class:`~reload.sim.params.SimParams`, and pure functions::

    obs, state = reset(key, params)
    obs, state, reward, done, info = step(key, state, action, params)

``step`` does not auto-reset (see :func:`step_autoreset` and the gymnax adapter
for that). Every function is jit-able and vmap-able; the work per step is O(1)
per target thanks to running sums of entropy, observation count and class
probabilities.

Semantics decided here where docs/semantics.md leaves a choice:

* **Motion order** (semantics §2, the original's): drive along the current heading,
  then turn, then clamp.
* **Target under the robot** (semantics §3). When the distance between the robot's
  centre and a target's centre is below ``params.under_robot_eps``, the target
  is *not* in view, at any heading: a camera does not see what it stands on,
  and turning in place on top of a target cannot choose the viewing angle (the
  original's bearing there is set by floating-point rounding). No NaN arises.
* **Non-finite actions** inside the pure core are replaced by 0 (stay). The
  Gymnasium front ends raise an error instead, before calling the core.
* **Out-of-range actions** are clipped to ``[-1, 1]`` (continuous) or
  ``[0, 4]`` (discrete) by the core.
* **Walls** (``num_walls > 0``) are axis-aligned rectangles drawn per episode;
  targets and the robot start outside them (rejection sampling with a fixed
  number of tries; the last try is kept if all fail).
* **Solid targets** (``solid_targets=True``, beyond the thesis; docs/scenarios.md).
  After the clamp and the walls, a robot whose centre is closer than
  ``robot_radius + target_radius`` to a target in use is pushed out radially
  to exactly that distance (straight back along its heading if the centres
  coincide), target after target; if the result still overlaps a target or a
  wall (a pinch between two targets, or a target and the world's edge), the
  move is refused and the robot keeps its position (the turn still happens).
  So a robot that starts clear never overlaps a target.
* **Unknown targets** (``known_targets=False``, beyond the thesis). A target is
  known from the first moment it is in view (in the FOV cone, sight not
  blocked, not under the robot), the start pose included; ``SimState.target_known``
  records it. Until then its slot reads as an absent slot in the observation
  (:func:`visible_mask`). The reward is unchanged: it counts every target in use.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from reload.sim import registry as _parts
from reload.sim import stream
from reload.sim.params import SimParams
from reload.versions import NUMERICS_VERSION, SEMANTICS_VERSION  # noqa: F401 (re-exported)

Array = jax.Array



class SimState(NamedTuple):
    """Everything that changes during an episode. Shapes for T = max_targets,
    N = num_classes, W = num_walls."""

    robot_pos: Array  # (2,) float32
    robot_heading: Array  # () float32, degrees in [0, 360)
    target_pos: Array  # (T, 2)
    target_heading: Array  # (T,) degrees in [0, 360)
    target_class: Array  # (T,) int32
    num_targets: Array  # () int32, M
    budget: Array  # () int32, remaining steps
    initial_budget: Array  # () int32, B
    entropy_sum: Array  # (T,) sum of H over the steps target m was in view
    obs_count: Array  # (T,) int32 number of observations of target m
    prob_sum: Array  # (T, N) sum of the observed probability vectors
    walls: Array  # (W, 4) [xmin, ymin, xmax, ymax]
    time: Array  # () int32, steps taken this episode
    episode_return: Array  # () float32
    # (T,) bool: the target has been in view at least once (known_targets=False), or
    # True everywhere (known_targets=True). Generators may leave it None: reset fills it
    # (see :func:`initial_known`).
    target_known: Array | None = None


# ---------------------------------------------------------------------------
# small geometry helpers
# ---------------------------------------------------------------------------
def mod360(deg: Array) -> Array:
    """``jnp.mod(deg, 360.0)`` (the same values, bar the last bit where ``deg / 360``
    rounds to an integer), as ``deg - 360 floor(deg / 360)``: XLA's CPU code for
    ``rem`` is a scalar call per element, 10% of a batched step's kernel time."""
    r = deg - 360.0 * jnp.floor(deg / 360.0)
    r = jnp.where(r < 0.0, r + 360.0, r)
    return jnp.where(r >= 360.0, r - 360.0, r)


def wrap_angle(deg: Array) -> Array:
    """Wrap degrees to (-180, 180]."""
    return 180.0 - mod360(180.0 - deg)


def arctan2(y: Array, x: Array) -> Array:
    """``jnp.arctan2(y, x)`` in radians, to float32 accuracy (at most 2.7e-7 rad from
    the exact value over 2M random points, as XLA's own), signs and zeros as
    ``jnp.arctan2``. Written out because XLA's CPU code for ``atan2`` does not
    vectorise: it was a quarter of a batched step's kernel time, 8x this one.
    Reduction to [0, tan(pi/8)] and Cephes' ``atanf`` polynomial."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    r = jnp.where(hi > 0, lo / jnp.where(hi > 0, hi, 1.0), 0.0)  # in [0, 1]
    big = r > 0.41421356237309503  # tan(pi/8)
    t = jnp.where(big, (r - 1.0) / (r + 1.0), r)
    z = t * t
    p = (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z
         - 3.33329491539e-1) * z * t + t
    a = jnp.where(big, 0.7853981633974483 + p, p)
    a = jnp.where(ay > ax, 1.5707963267948966 - a, a)
    a = jnp.where(x < 0, 3.141592653589793 - a, a)
    return jnp.where(jnp.signbit(y), -a, a)


def target_mask(state: SimState, params: SimParams) -> Array:
    """(T,) bool: which target slots are in use this episode."""
    return jnp.arange(params.max_targets) < state.num_targets


def visible_mask(state: SimState, params: SimParams) -> Array:
    """(T,) bool: the slots an observation shows, the slots in use whose target is
    known (all slots in use when ``params.known_targets``, the default)."""
    mask = target_mask(state, params)
    if params.known_targets:
        return mask
    return mask & state.target_known


def initial_known(state: SimState, params: SimParams) -> Array:
    """``SimState.target_known`` at an episode's start: all True by default; with
    ``known_targets=False``, the targets the generator marked known (none if it left
    the field None) and those in view from the start pose."""
    t = params.max_targets
    if params.known_targets:
        return jnp.ones((t,), bool)
    base = (jnp.zeros((t,), bool) if state.target_known is None
            else jnp.asarray(state.target_known, bool))
    return base | (geometry(state, params).in_fov & target_mask(state, params))


def mean_entropy(state: SimState) -> Array:
    """Hbar_m (semantics §4): the mean entropy of target m's observations, 1 while unseen."""
    count = state.obs_count.astype(jnp.float32)
    return jnp.where(state.obs_count > 0, state.entropy_sum / jnp.maximum(count, 1.0), 1.0)


def reward_level(state: SimState, params: SimParams, hbar: Array | None = None) -> Array:
    """The reward paid for being in ``state`` (semantics §4): 10 * (1/M) sum_m (1 - Hbar_m);
    0 before any target has been seen. ``hbar``: :func:`mean_entropy` of ``state``
    if the caller has it already."""
    hbar = mean_entropy(state) if hbar is None else hbar
    m = state.num_targets.astype(jnp.float32)
    mask = target_mask(state, params)
    return params.reward_scale * jnp.sum(jnp.where(mask, 1.0 - hbar, 0.0)) / m


def _segments_cross(p1: Array, p2: Array, q1: Array, q2: Array) -> Array:
    """Whether segment p1-p2 properly crosses segment q1-q2 (broadcasting)."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            c[..., 0] - a[..., 0]
        )

    d1 = orient(q1, q2, p1)
    d2 = orient(q1, q2, p2)
    d3 = orient(p1, p2, q1)
    d4 = orient(p1, p2, q2)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def sight_blocked(robot_pos: Array, target_pos: Array, walls: Array) -> Array:
    """(T,) bool: a wall blocks the robot-to-target line when the segment crosses
    either diagonal of the wall's rectangle (semantics §1)."""
    if walls.shape[0] == 0:
        return jnp.zeros(target_pos.shape[:-1], dtype=bool)
    p1 = robot_pos[None, None, :]  # (1,1,2)
    p2 = target_pos[:, None, :]  # (T,1,2)
    a = walls[None, :, 0:2]  # (1,W,2) lower-left
    c = walls[None, :, 2:4]  # upper-right
    b = jnp.stack([walls[:, 2], walls[:, 1]], axis=-1)[None]  # lower-right
    d = jnp.stack([walls[:, 0], walls[:, 3]], axis=-1)[None]  # upper-left
    crosses = _segments_cross(p1, p2, a, c) | _segments_cross(p1, p2, b, d)
    return jnp.any(crosses, axis=-1)


def inside_walls(points: Array, walls: Array, margin: float) -> Array:
    """(...,) bool: whether points lie within ``margin`` of any wall rectangle."""
    if walls.shape[0] == 0:
        return jnp.zeros(points.shape[:-1], dtype=bool)
    p = points[..., None, :]
    inside = (
        (p[..., 0] > walls[:, 0] - margin)
        & (p[..., 0] < walls[:, 2] + margin)
        & (p[..., 1] > walls[:, 1] - margin)
        & (p[..., 1] < walls[:, 3] + margin)
    )
    return jnp.any(inside, axis=-1)


def push_out_of_targets(pos: Array, target_pos: Array, mask: Array, min_dist: float,
                        back: Array) -> Array:
    """Push a robot centre that is closer than ``min_dist`` to a target in use
    (``mask``) radially out to exactly ``min_dist``, target after target (in slot
    order); ``back``, a unit vector, is the direction used when the centres coincide."""
    def push(i, pos):
        d = pos - target_pos[i]
        dist = jnp.sqrt(jnp.sum(d**2))
        direction = jnp.where(dist > 1e-6, d / jnp.maximum(dist, 1e-6), back)
        overlap = mask[i] & (dist < min_dist)
        return jnp.where(overlap, target_pos[i] + min_dist * direction, pos)

    return in_order(target_pos.shape[0], push, pos)


#: up to this many walls or targets, :func:`in_order` writes its loop out (the
#: program every figure so far was computed with); above it, a ``fori_loop``: a
#: written-out chain of 64 pushes took XLA minutes to compile (docs/reliability.md)
UNROLL_MAX = 16


def in_order(n: int, body: Callable[[int, Array], Array], x: Array) -> Array:
    """``x = body(i, x)`` for ``i`` in ``0 .. n-1`` (``n`` static): written out for
    ``n <= UNROLL_MAX``, else a ``lax.fori_loop`` (the same operations in the same
    order, compiled once: its compile time does not grow with ``n``)."""
    if n <= UNROLL_MAX:
        for i in range(n):
            x = body(i, x)
        return x
    return jax.lax.fori_loop(0, n, body, x)


def overlaps_targets(pos: Array, target_pos: Array, mask: Array, min_dist: float,
                     tol: float = 1e-3) -> Array:
    """() bool: whether a robot centre at ``pos`` is closer than ``min_dist - tol``
    to a target in use."""
    dist = jnp.sqrt(jnp.sum((target_pos - pos) ** 2, axis=-1))
    return jnp.any(mask & (dist < min_dist - tol))


def push_out_of_walls(pos: Array, walls: Array, radius: float) -> Array:
    """Push a robot that overlaps a wall out along the axis of larger centre
    offset (semantics §1), wall after wall. The robot is taken as its bounding square."""
    def push(i, pos):
        xmin, ymin, xmax, ymax = walls[i, 0], walls[i, 1], walls[i, 2], walls[i, 3]
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        hw, hh = 0.5 * (xmax - xmin) + radius, 0.5 * (ymax - ymin) + radius
        ox, oy = pos[0] - cx, pos[1] - cy
        overlap = (jnp.abs(ox) < hw) & (jnp.abs(oy) < hh)
        sx = jnp.where(ox >= 0, 1.0, -1.0)
        sy = jnp.where(oy >= 0, 1.0, -1.0)
        along_x = jnp.abs(ox) >= jnp.abs(oy)
        pushed = jnp.where(
            along_x, jnp.stack([cx + sx * hw, pos[1]]), jnp.stack([pos[0], cy + sy * hh])
        )
        return jnp.where(overlap, pushed, pos)

    return in_order(walls.shape[0], push, pos)


# ---------------------------------------------------------------------------
# reset
# ---------------------------------------------------------------------------
bits_to_uniform = stream.bits_to_uniform


def _uniform_draws(key: Array, n: int, with_key: bool, coarse: int = 0
                   ) -> tuple[Array | None, Array]:
    """One draw from the stream (:mod:`reload.sim.stream`): ``n`` uniforms in (0, 1),
    the last ``coarse`` of them with 16 bits, and (if ``with_key``) the stream's next
    key. The words are a counter hash of the key, a few integer operations each."""
    with jax.named_scope("random_bits"):  # named scopes only label profiles (benchmarks/)
        nxt = stream.next_key(key) if with_key else None
        return nxt, stream.uniforms(key, n - coarse, coarse)


def num_coarse_step_draws(params: SimParams) -> int:
    """How many of a step's ``num_step_draws(params)`` uniforms (the last ones) have
    16 bits: the detector's ``coarse_draws(params)`` if it has that method, else 0."""
    coarse = getattr(_parts.detector_of(params), "coarse_draws", None)
    return 0 if coarse is None else int(coarse(params))


def step_uniforms(key: Array, params: SimParams) -> Array:
    """The ``num_step_draws(params)`` uniforms a step from ``key`` gives the detector
    (:func:`step` and :func:`step_from_uniforms` agree on them)."""
    return _uniform_draws(key, num_step_draws(params), False,
                          num_coarse_step_draws(params))[1]


def _named(flat: Array, shapes: dict[str, tuple[int, ...]]) -> dict[str, Array]:
    out, i = {}, 0
    for name, shape in shapes.items():
        n = prod(shape)
        out[name] = flat[i : i + n].reshape(shape)
        i += n
    return out


def prod(shape: tuple[int, ...]) -> int:
    n = 1
    for d in shape:
        n *= d
    return n


def num_reset_draws(params: SimParams) -> int:
    """Uniforms one reset consumes: those of ``params.generator``."""
    return _parts.generator_of(params).num_draws(params)


def num_step_draws(params: SimParams) -> int:
    """Uniforms one step consumes: those of ``params.detector``."""
    return _parts.detector_of(params).num_draws(params)


def reset(key: Array, params: SimParams = SimParams()) -> tuple[Array, SimState]:
    """Start an episode: draw M, B, walls, targets and the robot's pose (semantics §1)."""
    _, u = _uniform_draws(key, num_reset_draws(params), with_key=False)
    return reset_from_uniforms(u, params)


def reset_from_uniforms(u: Array, params: SimParams) -> tuple[Array, SimState]:
    """:func:`reset` given its ``num_reset_draws(params)`` uniforms in (0, 1): the
    world of ``params.generator`` (:mod:`reload.sim.generators`)."""
    gen = _parts.generator_of(params)
    with jax.named_scope("reset"):
        state = gen.generate(_named(u, gen.draws(params)), params)
        state = state._replace(target_known=initial_known(state, params))
        return observe(state, params), state


def make_state(
    params: SimParams = SimParams(),
    *,
    robot_pos,
    robot_heading,
    target_pos,
    target_heading=None,
    target_class=None,
    budget: int = 100,
    walls=None,
    target_known=None,
) -> SimState:
    """Build a state by hand (tests, planners, demos). ``target_pos`` holds the M
    targets in use; the other slots are filled with zeros. ``target_known``
    (M bools, only read with ``known_targets=False``) marks targets known from the
    start; those in view from ``robot_pos`` are known in any case (:func:`initial_known`)."""
    tp = jnp.asarray(target_pos, jnp.float32).reshape(-1, 2)
    m = tp.shape[0]
    if not 1 <= m <= params.max_targets:
        raise ValueError(f"make_state: need 1..{params.max_targets} targets, got {m}")
    pad = params.max_targets - m
    th = jnp.zeros((m,)) if target_heading is None else jnp.asarray(target_heading, jnp.float32)
    tc = jnp.zeros((m,), jnp.int32) if target_class is None else jnp.asarray(target_class)
    w = jnp.zeros((0, 4)) if walls is None else jnp.asarray(walls, jnp.float32).reshape(-1, 4)
    state = SimState(
        robot_pos=jnp.asarray(robot_pos, jnp.float32),
        robot_heading=jnp.asarray(robot_heading, jnp.float32),
        target_pos=jnp.pad(tp, ((0, pad), (0, 0))),
        target_heading=jnp.pad(th.reshape(m), (0, pad)),
        target_class=jnp.pad(tc.reshape(m).astype(jnp.int32), (0, pad)),
        num_targets=jnp.asarray(m, jnp.int32),
        budget=jnp.asarray(budget, jnp.int32),
        initial_budget=jnp.asarray(budget, jnp.int32),
        entropy_sum=jnp.zeros((params.max_targets,), jnp.float32),
        obs_count=jnp.zeros((params.max_targets,), jnp.int32),
        prob_sum=jnp.zeros((params.max_targets, params.num_classes), jnp.float32),
        walls=w.astype(jnp.float32),
        time=jnp.zeros((), jnp.int32),
        episode_return=jnp.zeros((), jnp.float32),
        target_known=(None if target_known is None else
                      jnp.pad(jnp.asarray(target_known, bool).reshape(m), (0, pad))),
    )
    return state._replace(target_known=initial_known(state, params))


# ---------------------------------------------------------------------------
# motion
# ---------------------------------------------------------------------------
def action_to_twist(action: Array, params: SimParams) -> tuple[Array, Array]:
    """(linear units, angular degrees) of one step, from the action format of
    ``params.action`` (:mod:`reload.sim.formats`)."""
    return _parts.action_format(params).to_twist(action, params)


def move(state: SimState, action: Array, params: SimParams) -> SimState:
    """Drive along the *current* heading, then turn, then clamp and leave walls
    (semantics §2: the original's ``set_velocity`` before ``set_rot_velocity``).

    A twist (v, w) thus moves the robot 20 v units straight ahead of where it
    was facing, and only then rotates it by 20 w degrees; each discrete action
    either turns or drives, so the order does not matter for them."""
    dist, turn = action_to_twist(action, params)
    rad = jnp.deg2rad(state.robot_heading)
    pos = state.robot_pos + dist * jnp.stack([jnp.cos(rad), jnp.sin(rad)])
    heading = mod360(state.robot_heading + turn)
    pos = jnp.clip(pos, params.lo, params.hi)
    if params.num_walls:
        pos = push_out_of_walls(pos, state.walls, params.robot_radius)
        pos = jnp.clip(pos, params.lo, params.hi)
    if params.solid_targets:
        pos = _solid_targets(pos, state, rad, params)
    return state._replace(robot_pos=pos, robot_heading=heading)


def _solid_targets(pos: Array, state: SimState, rad: Array, params: SimParams) -> Array:
    """The robot's position after the move ``state.robot_pos -> pos`` with solid
    targets (module docstring): pushed out of the targets, clamped and pushed out of
    the walls again; the old position if that still overlaps a target or a wall."""
    min_dist = params.robot_radius + params.target_radius
    mask = target_mask(state, params)
    back = -jnp.stack([jnp.cos(rad), jnp.sin(rad)])
    pos = push_out_of_targets(pos, state.target_pos, mask, min_dist, back)
    pos = jnp.clip(pos, params.lo, params.hi)
    bad = overlaps_targets(pos, state.target_pos, mask, min_dist)
    if params.num_walls:
        pos = push_out_of_walls(pos, state.walls, params.robot_radius)
        pos = jnp.clip(pos, params.lo, params.hi)
        bad = (overlaps_targets(pos, state.target_pos, mask, min_dist)
               | inside_walls(pos, state.walls, params.robot_radius - 1e-3))
    return jnp.where(bad, state.robot_pos, pos)


# ---------------------------------------------------------------------------
# sensing
# ---------------------------------------------------------------------------
class Geometry(NamedTuple):
    distance: Array  # (T,)
    bearing_error: Array  # (T,) bearing to target minus heading, in (-180, 180]
    alpha: Array  # (T,) viewing angle off the target's front, in [0, 180]
    in_fov: Array  # (T,) bool, within the cone and not blocked (slot mask not applied)


def geometry(state: SimState, params: SimParams) -> Geometry:
    """Distances, bearings and viewing angles of every target slot."""
    rad = jnp.deg2rad(state.robot_heading)
    fwd = jnp.stack([jnp.cos(rad), jnp.sin(rad)])
    delta = state.target_pos - state.robot_pos  # robot -> target
    dist = jnp.sqrt(jnp.sum(delta**2, axis=-1))
    # semantics §3: a target under the robot (closer than under_robot_eps) is not in
    # view, whatever the heading; its bearing is taken as straight ahead only to
    # keep the arithmetic finite (arctan2(0, 0) has no direction)
    under = dist < params.under_robot_eps
    safe = jnp.where(under[:, None], fwd[None, :], delta)
    bearing = jnp.rad2deg(arctan2(safe[:, 1], safe[:, 0]))
    err = wrap_angle(bearing - state.robot_heading)
    to_robot = bearing + 180.0  # direction from the target to the robot
    alpha = jnp.abs(wrap_angle(to_robot - state.target_heading))
    in_fov = (jnp.abs(err) <= 0.5 * params.fov) & ~under
    if params.num_walls:
        in_fov = in_fov & ~sight_blocked(state.robot_pos, state.target_pos, state.walls)
    return Geometry(dist, err, alpha, in_fov)


def true_class_confidence(distance: Array, alpha: Array, params: SimParams) -> Array:
    """The noiseless detector confidence on the true class (semantics §3)."""
    wsum = params.distance_weight + params.orientation_weight
    dist_factor = jnp.exp(-params.distance_falloff * distance / params.diagonal)
    orient_factor = 1.0 - alpha / 180.0
    return (params.distance_weight * dist_factor + params.orientation_weight * orient_factor) / wsum


def entropy(p: Array, num_classes: int) -> Array:
    """H = -sum p log_N p over the last axis, with 0 log 0 = 0."""
    return -jnp.sum(jax.scipy.special.xlogy(p, p), axis=-1) / jnp.log(float(num_classes))


def detect(u: Array, state: SimState, params: SimParams) -> tuple[Array, Array, Geometry]:
    """Detections of every target slot by ``params.detector``
    (:mod:`reload.sim.detectors`): ((T, N) probability vectors, (T,) noisy
    true-class confidence, geometry), from ``num_step_draws(params)`` uniforms
    ``u`` in (0, 1). Rows of targets out of view are still computed; callers
    mask them with ``geometry.in_fov``."""
    g = geometry(state, params)
    probs, c = _parts.detector_of(params).detect(u, state, g, params)
    return probs, c, g


def detect_observed(u: Array, state: SimState, params: SimParams
                    ) -> tuple[Array, Array, Array, Geometry]:
    """:func:`detect` and the detector's ``(T,)`` observed mask
    (``Detector.detect_observed``): ``(probs, confidence, observed, geometry)``.
    A slot counts as seen this step where ``geometry.in_fov & observed`` and it is
    in use."""
    g = geometry(state, params)
    probs, c, observed = _parts.detector_of(params).detect_observed(u, state, g, params)
    return probs, c, observed, g


# ---------------------------------------------------------------------------
# observation
# ---------------------------------------------------------------------------
def body_frame_offsets(state: SimState) -> Array:
    """(T, 2) target offsets in the robot's body frame: x to the right, y forward."""
    rad = jnp.deg2rad(state.robot_heading)
    c, s = jnp.cos(rad), jnp.sin(rad)
    delta = state.target_pos - state.robot_pos
    right = delta[:, 0] * s - delta[:, 1] * c
    fwd = delta[:, 0] * c + delta[:, 1] * s
    return jnp.stack([right, fwd], axis=-1)


def observe(state: SimState, params: SimParams) -> Array:
    """The observation vector (semantics §5), float32, in the observation format of
    ``params.observation`` (:mod:`reload.sim.formats`: "relative" or "absolute")."""
    return _parts.observation_format(params).observe(state, params)


def max_available(initial_budget: Array, params: SimParams) -> Array:
    """The thesis's "maximum available reward" 10 * (1 - 0.1717) * B (semantics §4)."""
    return params.reward_scale * (1.0 - params.reference_min_entropy) * initial_budget


# ---------------------------------------------------------------------------
# step
# ---------------------------------------------------------------------------
def step(
    key: Array, state: SimState, action: Array, params: SimParams = SimParams(),
    prob_sum: bool = True,
) -> tuple[Array, SimState, Array, Array, dict[str, Any]]:
    """One step: move, clamp, budget -= 1, sense every target, reward (semantics §2-4).

    ``done`` is True when the budget reaches 0 (a truncation: the episode has
    exactly B steps). No auto-reset. ``prob_sum=False`` leaves ``state.prob_sum``
    as it was (nothing but the renderer's fig. 4.3 reads it; the trainers step
    without it), which spares the formula detector its (T, N) vectors.
    """
    return _advance(lambda st: sense(key, st, params, prob_sum), state, action, params)


def sense(key: Array, state: SimState, params: SimParams, with_probs: bool = True
          ) -> tuple[Array | None, Array, Array, Geometry]:
    """A step's detections from the stream key ``key``: ``((T, N) probability vectors
    or None, (T,) noisy true-class confidence, (T,) entropies, geometry)``.

    A detector with a ``detect_entropy(key, state, geom, params, with_probs)`` method
    (the formula detector: its entropies from its shares, batch-minor under
    ``vmap``) computes them itself; any other gets :func:`step_uniforms` through
    ``detect_observed(u, state, geom, params)``, and the entropy of its vectors; the
    geometry's ``in_fov`` is then also False where the detector observed nothing."""
    with jax.named_scope("detect"):
        g = geometry(state, params)
        det = _parts.detector_of(params)
        fast = getattr(det, "detect_entropy", None)
        if fast is not None:
            probs, c, h = fast(key, state, g, params, with_probs)
            return probs, c, h, g
        probs, c, observed = det.detect_observed(step_uniforms(key, params), state, g,
                                                 params)
        # a target in view that the detector missed (``observed`` False, e.g. the
        # frames detector's "no observation" rule) is not seen this step
        g = g._replace(in_fov=g.in_fov & observed)
    with jax.named_scope("entropy"):
        h = entropy(probs, params.num_classes)
    return (probs if with_probs else None), c, h, g


def step_from_uniforms(
    u: Array, state: SimState, action: Array, params: SimParams
) -> tuple[Array, SimState, Array, Array, dict[str, Any]]:
    """:func:`step` given its ``num_step_draws(params)`` uniforms in (0, 1) (those of
    :func:`step_uniforms`): the detector's ``detect_observed`` and the entropy of its vectors.
    For the formula detector this is the reference :func:`step` is tested against
    (the same values; the last bits of the entropy may differ)."""

    def generic(st):
        with jax.named_scope("detect"):
            probs, c, observed, g = detect_observed(u, st, params)
            g = g._replace(in_fov=g.in_fov & observed)  # as in :func:`sense`
        with jax.named_scope("entropy"):
            return probs, c, entropy(probs, params.num_classes), g

    return _advance(generic, state, action, params)


def _advance(sense_fn, state: SimState, action: Array, params: SimParams
             ) -> tuple[Array, SimState, Array, Array, dict[str, Any]]:
    """Move, then ``sense_fn(state) -> (probs or None, conf, entropy, geometry)``, then
    the running sums, the reward and the observation."""
    with jax.named_scope("move"):
        state = move(state, action, params)
    state = state._replace(budget=state.budget - 1, time=state.time + 1)
    probs, conf, h, g = sense_fn(state)
    mask = target_mask(state, params)
    seen = g.in_fov & mask
    seen_f = seen.astype(jnp.float32)
    state = state._replace(
        entropy_sum=state.entropy_sum + h * seen_f,
        obs_count=state.obs_count + seen.astype(jnp.int32),
    )
    if probs is not None:
        state = state._replace(prob_sum=state.prob_sum + probs * seen_f[:, None])
    if not params.known_targets:
        state = state._replace(target_known=state.target_known | seen)
    hbar = mean_entropy(state)
    reward = reward_level(state, params, hbar)
    state = state._replace(episode_return=state.episode_return + reward)
    done = state.budget <= 0
    info = {
        "mean_entropy": jnp.where(mask, hbar, 0.0),
        "in_view": seen,
        "confidence": jnp.where(seen, conf, 0.0),
        "max_available": max_available(state.initial_budget, params),
    }
    with jax.named_scope("observe"):
        obs = observe(state, params)
    return obs, state, reward, done, info


# ---------------------------------------------------------------------------
# key streams: how the Gymnasium fronts (and the evaluation harness) draw
# ---------------------------------------------------------------------------
def reset_stream(key: Array, params: SimParams = SimParams()) -> tuple[Array, Array, SimState]:
    """Reset from a stream key: ``(next_key, obs, state)``."""
    nxt, u = _uniform_draws(key, num_reset_draws(params), with_key=True)
    obs, state = reset_from_uniforms(u, params)
    return nxt, obs, state


def step_stream(
    key: Array, state: SimState, action: Array, params: SimParams = SimParams(),
    prob_sum: bool = True,
) -> tuple[Array, Array, SimState, Array, Array, dict[str, Any]]:
    """Step from a stream key: ``(next_key, obs, state, reward, done, info)``, the
    step's draws and the next key from one key (:mod:`reload.sim.stream`);
    ``prob_sum`` as in :func:`step`."""
    with jax.named_scope("random_bits"):
        nxt = stream.next_key(key)
    return (nxt, *step(key, state, action, params, prob_sum))


def step_autoreset(
    key: Array, state: SimState, action: Array, params: SimParams = SimParams(),
    prob_sum: bool = True,
) -> tuple[Array, Array, SimState, Array, Array, dict[str, Any]]:
    """:func:`step_stream`, then, when the episode ends, :func:`reset_stream`
    from the next key, exactly as a single env would on ``reset()``.

    Returns ``(key, obs, state, reward, done, info)``; ``info`` also holds
    ``final_obs`` (the last observation of the ended episode, or the current one)
    and ``final_return``.
    """
    key, obs, state, reward, done, info = step_stream(key, state, action, params, prob_sum)
    key_re, obs_re, state_re = reset_stream(key, params)
    info = dict(info, final_obs=obs, final_return=state.episode_return)
    with jax.named_scope("autoreset_select"):
        state = jax.tree.map(lambda a, b: jnp.where(done, a, b), state_re, state)
        obs = jnp.where(done, obs_re, obs)
        key = jnp.where(done, key_re, key)
    return key, obs, state, reward, done, info


def step_autoreset_batch(
    keys: Array, state: SimState, action: Array, params: SimParams = SimParams(),
    max_resets: int | None = None, prob_sum: bool = True,
) -> tuple[Array, Array, SimState, Array, Array, dict[str, Any]]:
    """``jax.vmap(step_autoreset)`` over the leading axis of ``keys``, ``state`` and
    ``action`` (one batch of envs), with the same results to the last bit, but
    resetting only the envs whose episode ended.

    Under ``vmap`` :func:`step_autoreset` draws a new episode for every env at every
    step and keeps it where ``done``, for the 1 env in about 200 whose episode ends.
    Here only the ended envs are reset, by :func:`reset_where_done` (at most
    ``max_resets`` gathered, by default a 16th of the batch; more fall back to
    resetting all); with ``max_resets >= n`` it is ``vmap(step_autoreset)`` itself.
    It stays cheap under a further ``vmap`` (the trainers' seeds).
    """
    n = keys.shape[0]
    if max_resets is not None and int(max_resets) >= n:
        return jax.vmap(lambda kk, s, a: step_autoreset(kk, s, a, params, prob_sum))(
            keys, state, action)
    keys, obs, state, reward, done, info = jax.vmap(
        lambda kk, s, a: step_stream(kk, s, a, params, prob_sum))(keys, state, action)
    info = dict(info, final_obs=obs, final_return=state.episode_return)
    keys, obs, state = reset_where_done(lambda kk: reset_stream(kk, params), keys,
                                        (keys, obs, state), done, max_resets)
    return keys, obs, state, reward, done, info


def reset_where_done(reset_fn, keys: Array, current: Any, done: Array,
                     max_resets: int | None = None) -> Any:
    """``current`` (a pytree of arrays over a batch of envs, the leading axis) with
    each env where ``done`` replaced by ``reset_fn(keys[i])``, to the last bit what
    ``jnp.where(done, vmap(reset_fn)(keys), current)`` gives, but calling
    ``reset_fn`` only for the ended envs.

    The ended envs (at most ``max_resets``, by default a 16th of the batch) are
    gathered, reset and scattered back; a call where more envs ended than that
    resets all of them and selects (one ``lax.cond``). Under a further ``vmap``
    (the trainers' seeds) a cond would become a select that runs both branches, so
    this is a ``custom_vmap`` whose batching rule flattens the outer axis into the
    batch: the cond is that of all the envs together (nested ``vmap`` flattens
    again). :func:`step_autoreset_batch` uses it.
    """

    @jax.custom_batching.custom_vmap
    def resets(keys, current, done):
        n = keys.shape[0]
        k = min(n, max(1, n // 16) if max_resets is None else int(max_resets))

        def reset_all(_):
            fresh = jax.vmap(reset_fn)(keys)

            def sel(a, b):
                return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

            return jax.tree.map(sel, fresh, current)

        def reset_ended(_):
            idx = jnp.nonzero(done, size=k, fill_value=n)[0]  # n: a slot with nothing to do
            fresh = jax.vmap(reset_fn)(keys[jnp.minimum(idx, n - 1)])
            return jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), current, fresh)

        return jax.lax.cond(jnp.sum(done) <= k, reset_ended, reset_all, None)

    @resets.def_vmap
    def _flattened(axis_size, in_batched, keys, current, done):
        args = jax.tree.map(lambda a, b: a if b else jnp.broadcast_to(a, (axis_size,) + a.shape),
                            (keys, current, done), tuple(in_batched))
        n = args[0].shape[1]
        flat = jax.tree.map(lambda a: a.reshape((axis_size * n,) + a.shape[2:]), args)
        out = jax.tree.map(lambda a: a.reshape((axis_size, n) + a.shape[1:]), resets(*flat))
        return out, jax.tree.map(lambda _: True, out)

    return resets(keys, current, done)
