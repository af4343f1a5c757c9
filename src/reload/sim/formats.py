"""Observation and action formats: one class each, chosen by name.

``SimParams.observation`` and ``SimParams.action`` name a format registered
here; everything that reads an observation vector or an action goes through
its format, never through the layout itself:

* :class:`ObservationFormat`: its ``size``, ``observe`` (state -> vector, in the
  core), ``decode`` (vector -> :class:`ObsView`, what the baselines read),
  ``bounds`` / ``space`` (the Gymnasium space), ``scale`` (the fixed divisor of
  the network input) and ``features`` (the network input itself, for trained
  policies and training).
* :class:`ActionFormat`: its ``shape``, ``to_twist`` (action -> motion, in the
  core), ``from_twist`` (a baseline's twist -> this format), ``space``,
  ``is_valid`` (the harness's check under jit), ``validate`` (actions from
  Python, with clear errors) and ``sample`` (the random baseline).

A new format is one new subclass plus ``register_observation_format(MyFormat())``
(or ``register_action_format``); ``SimParams(observation="my-format")`` then
selects it everywhere. The formats sit beside the core because the core's
``observe`` and motion *are* theirs; the Gymnasium spaces are built from their
bounds, importing Gymnasium only when asked.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import core, registry

if TYPE_CHECKING:
    from reload.sim.core import SimState
    from reload.sim.params import SimParams

Array = jax.Array

#: Network-input feature sets (see :meth:`ObservationFormat.features`).
FEATURES = ("raw", "polar", "near")
NEAR_SCALE = 25.0  # units: a target radius


class ActionError(ValueError):
    """An action given to a SimpleSim front end is malformed."""


class ObsView(NamedTuple):
    """The observation decoded, whatever its format (docs/semantics.md section 5), for one env."""

    budget: Array  # () remaining steps
    num_targets: Array  # () M
    dx: Array  # (T,) body-frame offset, to the right
    dy: Array  # (T,) body-frame offset, forward
    entropy: Array  # (T,) Hbar_m (0 in unused slots)
    mask: Array  # (T,) bool, slot in use
    count: Array | None = None  # (T,) looks n_m so far, where the format holds them
    rays: Array | None = None  # (K,) range to the nearest wall or world edge, per ray
    frame: Array | None = None  # (2,) cos and sin of the heading (map formats)
    world: Array | None = None  # (4,) the world square [xmin, ymin, xmax, ymax], robot-centred
    walls: Array | None = None  # (W, 4) the walls, robot-centred, world axes (map formats)

    @property
    def distance(self) -> Array:
        return jnp.sqrt(self.dx**2 + self.dy**2)

    @property
    def heading_error(self) -> Array:
        """Bearing to each target minus the heading, degrees in (-180, 180]
        (positive = to the left, counter-clockwise)."""
        return jnp.rad2deg(jnp.arctan2(-self.dx, self.dy))


# ---------------------------------------------------------------------------
# observations
# ---------------------------------------------------------------------------
class ObservationFormat:
    """Base class of observation formats. Subclasses set ``name`` and implement
    ``size``, ``observe``, ``decode``, ``bounds`` and ``scale``; ``feature_sets``
    lists the network-input features they support (``"raw"``, the scaled
    vector, is always one)."""

    name: str = ""
    feature_sets: tuple[str, ...] = ("raw",)

    def size(self, params: SimParams) -> int:
        raise NotImplementedError

    def observe(self, state: SimState, params: SimParams) -> Array:
        """The observation vector of ``state`` (float32, shape ``(size,)``)."""
        raise NotImplementedError

    def decode(self, obs: Array, params: SimParams) -> ObsView:
        """One observation vector as an :class:`ObsView` (body-frame offsets)."""
        raise NotImplementedError

    def budget(self, obs: Any) -> Any:
        """The remaining budget held by an observation (NumPy or JAX)."""
        return obs[..., 0]

    def bounds(self, params: SimParams) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 arrays of the Gymnasium ``Box``."""
        raise NotImplementedError

    def space(self, params: SimParams):
        """The Gymnasium observation space."""
        from gymnasium import spaces

        low, high = self.bounds(params)
        return spaces.Box(low, high, dtype=np.float32)

    def scale(self, params: SimParams) -> Array:
        """The fixed per-component divisor of the network input (float32, ``(size,)``)."""
        raise NotImplementedError

    def normalize(self, obs: Array, params: SimParams) -> Array:
        """Raw observation(s) ``(..., size)`` -> the scaled network input."""
        return obs / self.scale(params)

    def check_features(self, features: str) -> None:
        if features not in FEATURES:
            raise ValueError(f"features={features!r}: must be one of {FEATURES}")
        if features not in self.feature_sets:
            raise ValueError(f"features={features!r} needs the relative observation (the "
                             f"{self.name!r} observation supports {list(self.feature_sets)}; "
                             "the absolute ablation must not be given body-frame features)")

    def feature_size(self, params: SimParams, features: str = "raw") -> int:
        """Width of :meth:`features`."""
        self.check_features(features)
        return self.size(params)

    def features(self, obs: Array, params: SimParams, features: str = "raw") -> Array:
        """The network input for one raw observation (``"raw"``: the scaled vector)."""
        self.check_features(features)
        return self.normalize(obs, params)


def known_slots(mask: Array, a: Array, b: Array, h: Array, params: SimParams) -> Array:
    """The decoded slot mask: ``mask`` (slot < M) and, with ``known_targets=False``,
    only the slots that hold something: an unknown target's slot is all zeros, as an
    unused slot is (a known target reads as unknown only if its offset (or world
    position) and its mean entropy are all exactly 0, a target with nothing left to
    gain)."""
    if params.known_targets:
        return mask
    return mask & ((a != 0) | (b != 0) | (h != 0))


def _head_mask_entropy(state: SimState, params: SimParams) -> tuple[Array, Array, Array]:
    """What both built-in layouts share: ``[budget, M]``, the slot mask (float) and
    the mean entropies (0 in unused slots, and in the slots of targets not yet known
    when ``known_targets=False``: those read exactly as unused slots)."""
    mask = core.visible_mask(state, params).astype(jnp.float32)
    hbar = core.mean_entropy(state) * mask
    head = jnp.stack([state.budget, state.num_targets]).astype(jnp.float32)
    return head, mask, hbar


class RelativeObservation(ObservationFormat):
    """``[budget, M, dx_0..dx_{T-1}, dy_0..dy_{T-1}, H_0..H_{T-1}]``: body-frame target
    offsets (x to the right, y forward) and mean entropies; slots beyond M are
    zeros; raw units, as in the thesis (semantics §5).

    Network features: ``"polar"`` adds, per slot, the distance / diagonal, the
    cosine and sine of the bearing off the heading and whether the target is in
    the FOV; ``"near"`` adds also exp(-d / 25), tanh(dx / 25), tanh(dy / 25) (fine
    resolution close to a target). Every extra number is a fixed function of the
    observation itself, 0 in unused slots."""

    name = "relative"
    feature_sets = FEATURES

    def size(self, params):
        return 2 + 3 * params.max_targets

    def observe(self, state, params):
        head, mask, hbar = _head_mask_entropy(state, params)
        off = core.body_frame_offsets(state) * mask[:, None]
        return jnp.concatenate([head, off[:, 0], off[:, 1], hbar]).astype(jnp.float32)

    def decode(self, obs, params):
        t = params.max_targets
        dx, dy, h = obs[2 : 2 + t], obs[2 + t : 2 + 2 * t], obs[2 + 2 * t : 2 + 3 * t]
        mask = known_slots(jnp.arange(t) < obs[1], dx, dy, h, params)
        return ObsView(obs[0], obs[1], dx, dy, h, mask)

    def bounds(self, params):
        t, d = params.max_targets, params.diagonal
        low = np.concatenate([[0.0, 0.0], np.full(2 * t, -d), np.zeros(t)]).astype(np.float32)
        high = np.concatenate(
            [[params.max_budget, params.max_targets], np.full(2 * t, d), np.ones(t)]
        ).astype(np.float32)
        return low, high

    def scale(self, params):
        t = params.max_targets
        d = [params.diagonal] * t
        scale = [float(params.max_budget), float(params.max_targets)] + d + d + [1.0] * t
        return jnp.asarray(scale, jnp.float32)

    def feature_size(self, params, features="raw"):
        self.check_features(features)
        extra = {"raw": 0, "polar": 4, "near": 7}[features]
        return self.size(params) + extra * params.max_targets

    def features(self, obs, params, features="raw"):
        self.check_features(features)
        x = self.normalize(obs, params)
        if features == "raw":
            return x
        t = params.max_targets
        dx, dy = obs[2 : 2 + t], obs[2 + t : 2 + 2 * t]
        mask = known_slots(jnp.arange(t) < obs[1], dx, dy, obs[2 + 2 * t : 2 + 3 * t],
                           params).astype(jnp.float32)
        dist = jnp.sqrt(dx**2 + dy**2)
        safe = jnp.maximum(dist, 1e-6)
        cos_b, sin_b = dy / safe, -dx / safe  # bearing measured counter-clockwise (left +)
        in_view = ((jnp.abs(jnp.arctan2(-dx, dy)) <= jnp.deg2rad(0.5 * params.fov))
                   & (dist >= params.under_robot_eps))  # semantics §3: not what it stands on
        extra = [dist / params.diagonal, cos_b, sin_b, in_view.astype(jnp.float32)]
        if features == "near":
            extra += [jnp.exp(-dist / NEAR_SCALE), jnp.tanh(dx / NEAR_SCALE),
                      jnp.tanh(dy / NEAR_SCALE)]
        return jnp.concatenate([x] + [e * mask for e in extra])


class AbsoluteObservation(ObservationFormat):
    """``[budget, M, x, y, heading, tx_0.., ty_0.., H_0..]``: the world-frame pose and
    target positions, the thesis's ablation (semantics §5). Raw features only."""

    name = "absolute"

    def size(self, params):
        return 5 + 3 * params.max_targets

    def observe(self, state, params):
        head, mask, hbar = _head_mask_entropy(state, params)
        pos = state.target_pos * mask[:, None]
        robot = jnp.concatenate([state.robot_pos, state.robot_heading[None]])
        return jnp.concatenate([head, robot, pos[:, 0], pos[:, 1], hbar]).astype(jnp.float32)

    def decode(self, obs, params):
        t = params.max_targets
        x, y, heading = obs[2], obs[3], obs[4]
        tx, ty, h = obs[5 : 5 + t], obs[5 + t : 5 + 2 * t], obs[5 + 2 * t : 5 + 3 * t]
        mask = known_slots(jnp.arange(t) < obs[1], tx, ty, h, params)
        rad = jnp.deg2rad(heading)
        ddx, ddy = tx - x, ty - y
        dx = jnp.where(mask, ddx * jnp.sin(rad) - ddy * jnp.cos(rad), 0.0)
        dy = jnp.where(mask, ddx * jnp.cos(rad) + ddy * jnp.sin(rad), 0.0)
        return ObsView(obs[0], obs[1], dx, dy, h, mask)

    def bounds(self, params):
        t, w = params.max_targets, params.world_size
        low = np.zeros(5 + 3 * t, np.float32)
        high = np.concatenate(
            [[params.max_budget, params.max_targets, w, w, 360.0], np.full(2 * t, w), np.ones(t)]
        ).astype(np.float32)
        return low, high

    def scale(self, params):
        t, w = params.max_targets, params.world_size
        scale = ([float(params.max_budget), float(params.max_targets), w, w, 360.0]
                 + [w] * t + [w] * t + [1.0] * t)
        return jnp.asarray(scale, jnp.float32)


class RelativeCountsObservation(RelativeObservation):
    """The relative observation plus each target's number of looks so far:
    ``[budget, M, dx.., dy.., H.., n_0..n_{T-1}]`` (0 in unused slots).

    With the counts the reward's dynamics are known from the observation: a look
    of entropy h moves Hbar_m to (n_m Hbar_m + h) / (n_m + 1), so what a look is
    worth no longer depends on a history the observation forgets. (The targets'
    facings stay hidden; the looks' entropies reveal them only over time.)
    Network features as the relative format's, the counts scaled by max_budget."""

    name = "relative+counts"

    def size(self, params):
        return super().size(params) + params.max_targets

    def observe(self, state, params):
        mask = core.visible_mask(state, params)
        counts = jnp.where(mask, state.obs_count, 0).astype(jnp.float32)
        return jnp.concatenate([super().observe(state, params), counts])

    def decode(self, obs, params):
        t = params.max_targets
        return super().decode(obs, params)._replace(count=obs[2 + 3 * t : 2 + 4 * t])

    def bounds(self, params):
        low, high = super().bounds(params)
        t = params.max_targets
        return (np.concatenate([low, np.zeros(t, np.float32)]),
                np.concatenate([high, np.full(t, params.max_budget, np.float32)]))

    def scale(self, params):
        return jnp.concatenate([super().scale(params),
                                jnp.full((params.max_targets,), float(params.max_budget))])

    def feature_size(self, params, features="raw"):
        return _RELATIVE.feature_size(params, features) + params.max_targets

    def features(self, obs, params, features="raw"):
        base = _RELATIVE.features(obs[: _RELATIVE.size(params)], params, features)
        t = params.max_targets
        return jnp.concatenate([base, obs[2 + 3 * t :] / float(params.max_budget)])


_RELATIVE = RelativeObservation()
_COUNTS = RelativeCountsObservation()

#: Body-frame directions of the range readings: K evenly spaced rays, the first
#: straight ahead, counter-clockwise (degrees off the heading).
NUM_RAYS = 16


def ray_angles(num_rays: int = NUM_RAYS) -> np.ndarray:
    """Directions of the rays, degrees counter-clockwise off the heading (float32)."""
    return (np.arange(num_rays) * (360.0 / num_rays)).astype(np.float32)


def ray_ranges(pos: Array, heading: Array, walls: Array, params: SimParams,
               num_rays: int = NUM_RAYS) -> Array:
    """(K,) distance from the robot's centre ``pos`` to the nearest wall face or
    world edge along each ray of :func:`ray_angles` (0 when the centre is inside
    a wall). Pure JAX, the slab method: O(K (W + 1)) work."""
    rad = jnp.deg2rad(heading + jnp.asarray(ray_angles(num_rays)))
    d = jnp.stack([jnp.cos(rad), jnp.sin(rad)], axis=-1)  # (K, 2)
    tiny = 1e-9
    safe = jnp.where(jnp.abs(d) < tiny, jnp.where(d < 0, -tiny, tiny), d)
    inv = 1.0 / safe
    # the world's edge, from inside: the first exit through x or y
    far = jnp.where(safe > 0, params.world_size - pos, -pos) * inv  # (K, 2), >= 0
    rng = jnp.min(jnp.maximum(far, 0.0), axis=-1)
    if walls.shape[0]:
        lo = (walls[None, :, 0:2] - pos) * inv[:, None, :]  # (K, W, 2)
        hi = (walls[None, :, 2:4] - pos) * inv[:, None, :]
        t_in = jnp.max(jnp.minimum(lo, hi), axis=-1)  # (K, W)
        t_out = jnp.min(jnp.maximum(lo, hi), axis=-1)
        hit = (t_in <= t_out) & (t_out >= 0.0)
        t_hit = jnp.where(hit, jnp.maximum(t_in, 0.0), jnp.inf)
        rng = jnp.minimum(rng, jnp.min(t_hit, axis=-1))
    return rng.astype(jnp.float32)


class RaysObservation(RelativeCountsObservation):
    """The relative+counts observation plus ``NUM_RAYS`` = 16 range readings:
    ``[budget, M, dx.., dy.., H.., n.., r_0..r_15]``, r_k the distance from the
    robot's centre to the nearest wall face or world edge along the body-frame
    direction k * 22.5 degrees counter-clockwise off the heading
    (:func:`ray_ranges`; a robot touching a wall reads ``robot_radius`` there).
    Its size does not depend on ``num_walls``, so one network acts with any
    number of walls. Scale and bounds: the world's diagonal. Network features:
    those of relative+counts, then the rays over the diagonal."""

    name = "relative+counts+rays"
    num_rays = NUM_RAYS

    def _base(self, params):
        return _COUNTS.size(params)

    def size(self, params):
        return self._base(params) + self.num_rays

    def observe(self, state, params):
        rays = ray_ranges(state.robot_pos, state.robot_heading, state.walls, params,
                          self.num_rays)
        return jnp.concatenate([_COUNTS.observe(state, params), rays])

    def decode(self, obs, params):
        b = self._base(params)
        return _COUNTS.decode(obs[:b], params)._replace(rays=obs[b : b + self.num_rays])

    def bounds(self, params):
        low, high = _COUNTS.bounds(params)
        k = self.num_rays
        return (np.concatenate([low, np.zeros(k, np.float32)]),
                np.concatenate([high, np.full(k, params.diagonal, np.float32)]))

    def scale(self, params):
        return jnp.concatenate([_COUNTS.scale(params),
                                jnp.full((self.num_rays,), float(params.diagonal))])

    def feature_size(self, params, features="raw"):
        return _COUNTS.feature_size(params, features) + self.num_rays

    def features(self, obs, params, features="raw"):
        b = self._base(params)
        base = _COUNTS.features(obs[:b], params, features)
        return jnp.concatenate([base, obs[b : b + self.num_rays] / float(params.diagonal)])


class MapObservation(RaysObservation):
    """The rays observation plus the known map, for planners:
    ``[.., r_0..r_15, cos h, sin h, world (4), walls (4 W)]``. ``cos h, sin h``
    rotate body-frame offsets to world axes (``x_w = dx sin h + dy cos h``,
    ``y_w = -dx cos h + dy sin h``); the world square and each wall are
    ``[xmin, ymin, xmax, ymax]`` minus the robot's position, in world axes (so
    axis-aligned rectangles stay axis-aligned). Like the targets' positions, the
    map is known in advance; what is relative is the robot's pose. Size
    ``2 + 4T + 16 + 6 + 4 W``. Network features: those of the rays format (the
    map is for planners)."""

    name = "relative+counts+map"

    def size(self, params):
        return super().size(params) + 6 + 4 * params.num_walls

    def observe(self, state, params):
        rad = jnp.deg2rad(state.robot_heading)
        frame = jnp.stack([jnp.cos(rad), jnp.sin(rad)])
        p = jnp.tile(state.robot_pos, 2)
        world = jnp.asarray([0.0, 0.0, params.world_size, params.world_size]) - p
        walls = (state.walls - p[None, :]).reshape(-1)
        return jnp.concatenate([super().observe(state, params), frame, world,
                                walls]).astype(jnp.float32)

    def decode(self, obs, params):
        b = RaysObservation.size(self, params)
        w = params.num_walls
        return super().decode(obs, params)._replace(
            frame=obs[b : b + 2], world=obs[b + 2 : b + 6],
            walls=obs[b + 6 : b + 6 + 4 * w].reshape(w, 4))

    def bounds(self, params):
        low, high = super().bounds(params)
        n, s = 6 + 4 * params.num_walls, params.world_size
        return (np.concatenate([low, np.array([-1.0, -1.0], np.float32),
                                np.full(n - 2, -s, np.float32)]),
                np.concatenate([high, np.array([1.0, 1.0], np.float32),
                                np.full(n - 2, s, np.float32)]))

    def scale(self, params):
        n = 4 + 4 * params.num_walls
        return jnp.concatenate([super().scale(params), jnp.ones((2,)),
                                jnp.full((n,), float(params.world_size))])

    def feature_size(self, params, features="raw"):
        return RaysObservation.feature_size(self, params, features)

    def features(self, obs, params, features="raw"):
        return RaysObservation.features(self, obs[: RaysObservation.size(self, params)],
                                        params, features)


# ---------------------------------------------------------------------------
# actions
# ---------------------------------------------------------------------------
class ActionFormat:
    """Base class of action formats. Subclasses set ``name``, ``shape`` (of one
    action), ``dtype`` and ``num_actions`` (None for a continuous format), and
    implement ``to_twist``, ``from_twist``, ``is_valid``, ``validate``, ``sample``
    and ``space``."""

    name: str = ""
    shape: tuple[int, ...] = ()
    dtype: Any = jnp.float32
    num_actions: int | None = None

    @property
    def discrete(self) -> bool:
        return self.num_actions is not None

    @property
    def output_size(self) -> int:
        """Numbers a policy network outputs for one action (logits or a mean)."""
        return self.num_actions if self.discrete else int(np.prod(self.shape))

    def to_twist(self, action: Array, params: SimParams) -> tuple[Array, Array]:
        """``(linear units, angular degrees)`` of one step; out-of-range actions are
        clipped, non-finite ones taken as 0 (stay)."""
        raise NotImplementedError

    def from_twist(self, v: Array, w: Array, params: SimParams) -> Array:
        """A twist ``(v, w)`` in [-1, 1]^2 (units of 20 and 20 deg) in this format."""
        raise NotImplementedError

    def is_valid(self, action: Array) -> Array:
        """() bool under jit: a finite, in-range action."""
        raise NotImplementedError

    def validate(self, action: Any, params: SimParams, batch: int | None = None,
                 where: str = "action") -> np.ndarray:
        """Check and clip actions from Python; a NumPy array ready for the core, or
        :class:`ActionError` naming ``where`` and what is wrong."""
        raise NotImplementedError

    def sample(self, key: Array, params: SimParams) -> Array:
        """A uniform random action (the random baseline)."""
        raise NotImplementedError

    def space(self, params: SimParams):
        """The Gymnasium action space."""
        raise NotImplementedError


class ContinuousAction(ActionFormat):
    """A twist ``(v, w)`` in [-1, 1]^2: drive 20 v units, then turn 20 w degrees (semantics §2)."""

    name = "continuous"
    shape = (2,)
    dtype = jnp.float32

    def to_twist(self, action, params):
        a = jnp.asarray(action, jnp.float32).reshape(2)
        a = jnp.clip(jnp.where(jnp.isfinite(a), a, 0.0), -1.0, 1.0)
        return params.linear_step * a[0], params.angular_step * a[1]

    def from_twist(self, v, w, params):
        return jnp.stack([v, w]).astype(jnp.float32)

    def is_valid(self, action):
        return jnp.all(jnp.isfinite(action))

    def validate(self, action, params, batch=None, where="action"):
        a = np.asarray(action)
        if batch is None and a.shape == (2,) and a.dtype.kind in "fiu":
            # fast path for one twist (the single env's hot path): plain floats
            # are several times cheaper than NumPy ufuncs on two numbers
            v, w = float(a[0]), float(a[1])
            if not (math.isfinite(v) and math.isfinite(w)):
                raise ActionError(f"{where}: actions must be finite, got {[v, w]}")
            return np.array([min(1.0, max(-1.0, v)), min(1.0, max(-1.0, w))], np.float32)
        want = (2,) if batch is None else (batch, 2)
        if a.shape != want:
            raise ActionError(f"{where}: expected shape {want} for a continuous twist (v, w), "
                              f"got shape {a.shape}")
        if a.dtype.kind not in "fiu":
            raise ActionError(f"{where}: expected a real-valued (float) array, got dtype {a.dtype}")
        if not np.isfinite(a).all():
            raise ActionError(f"{where}: actions must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def sample(self, key, params):
        return jax.random.uniform(key, (2,), minval=-1.0, maxval=1.0)

    def space(self, params):
        from gymnasium import spaces

        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class DiscreteAction(ActionFormat):
    """Five actions (the thesis's DQN variant): 0 stay, 1 turn right
    ``discrete_turn`` degrees, 2 forward ``discrete_move`` units, 3 turn left,
    4 backward."""

    name = "discrete"
    shape = ()
    dtype = jnp.int32
    num_actions = 5

    def moves(self, params) -> tuple[np.ndarray, np.ndarray]:
        """(drive units, turn degrees) of each action, by index (float32 NumPy)."""
        m, t = params.discrete_move, params.discrete_turn
        return (np.array([0.0, 0.0, m, 0.0, -m], np.float32),
                np.array([0.0, -t, 0.0, t, 0.0], np.float32))

    def to_twist(self, action, params):
        a = jnp.clip(jnp.asarray(action).astype(jnp.int32).reshape(()), 0, self.num_actions - 1)
        move, turn = (jnp.asarray(x) for x in self.moves(params))
        return move[a], turn[a]

    def from_twist(self, v, w, params):
        """The closest of the 5 actions: turn first while the turn is larger than
        half a discrete turn step, else drive."""
        turn_deg = w * params.angular_step
        move_units = v * params.linear_step
        half_turn = 0.5 * params.discrete_turn
        half_move = 0.5 * params.discrete_move
        return jnp.where(
            jnp.abs(turn_deg) > half_turn,
            jnp.where(turn_deg > 0, 3, 1),
            jnp.where(move_units > half_move, 2, jnp.where(move_units < -half_move, 4, 0)),
        ).astype(jnp.int32)

    def is_valid(self, action):
        return (action >= 0) & (action <= self.num_actions - 1)

    def validate(self, action, params, batch=None, where="action"):
        top = self.num_actions - 1
        a = np.asarray(action)
        want = () if batch is None else (batch,)
        if a.shape != want and not (batch is None and a.shape == (1,)):
            raise ActionError(f"{where}: expected shape {want} for a discrete action, "
                              f"got {a.shape}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.isfinite(a).all() and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise ActionError(f"{where}: expected an integer action in [0, {top}], got "
                                  f"{a.tolist()} (dtype {a.dtype})")
        if np.any((a < 0) | (a > top)):
            raise ActionError(f"{where}: discrete actions must be in [0, {top}], "
                              f"got {a.tolist()}")
        return a.reshape(want).astype(np.int32)

    def sample(self, key, params):
        return jax.random.randint(key, (), 0, self.num_actions, dtype=jnp.int32)

    def space(self, params):
        from gymnasium import spaces

        return spaces.Discrete(self.num_actions)


# ---------------------------------------------------------------------------
# registration
# ---------------------------------------------------------------------------
def register_observation_format(fmt: ObservationFormat) -> ObservationFormat:
    """Make ``SimParams(observation=fmt.name)`` select ``fmt``."""
    if not isinstance(fmt, ObservationFormat):
        raise TypeError("register_observation_format needs an ObservationFormat instance")
    return registry.register("observation", fmt)


def register_action_format(fmt: ActionFormat) -> ActionFormat:
    """Make ``SimParams(action=fmt.name)`` select ``fmt``."""
    if not isinstance(fmt, ActionFormat):
        raise TypeError("register_action_format needs an ActionFormat instance")
    return registry.register("action", fmt)


observation_format = registry.observation_format
action_format = registry.action_format


def feature_size(params: SimParams, features: str = "raw") -> int:
    """Width of the network input (:meth:`ObservationFormat.feature_size` of ``params``)."""
    return observation_format(params).feature_size(params, features)


def obs_features(obs: Array, params: SimParams, features: str = "raw") -> Array:
    """The network input for one raw observation (:meth:`ObservationFormat.features`)."""
    return observation_format(params).features(obs, params, features)
