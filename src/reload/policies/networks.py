"""Permutation-invariant (and optionally recurrent) actor-critic networks over
target slots, and how they act.

A :class:`SetActorCritic` reads one observation as a *set* of targets: each
target slot becomes a feature vector (:func:`set_inputs`), the same small MLP
embeds every slot, and the embeddings are pooled over the slots in use (mean,
max, and an attention read-out whose query comes from the global features), so
the network is the same function whatever the order of the targets and however
many there are: a network trained with up to 5 targets acts with 10. With
``recurrent=True`` a GRU cell follows the pooling, so the policy keeps a memory
(its carry) across the steps of an episode.

Inputs (all fixed functions of the observation; the look counts come from the
``relative+counts`` format, zeros for the plain ``relative`` format):

* global: ``min(B_left, 400) / 400``, ``min(B_left / (M 80), 1)`` (time per
  target, saturating), ``1 / M``;
* per slot: offsets / 250, distance / 250, cosine and sine of the bearing, the
  in-FOV flag, exp(-d / 25), tanh(dx / 25), tanh(dy / 25), the mean entropy,
  log(1 + n) / log(401), 1 / (1 + n) and whether n > 0.

With a format that holds range readings (``relative+counts+rays``, ``..+map``),
the global features also hold, per ray, ``min(r, 200) / 200`` and
``exp(-(r - 25) / 25)`` (near a wall, fine resolution), so the network can see
and avoid walls and the world's edge; the ray count is fixed, so one network
acts with any number of walls.

Budgets above 400 saturate the budget features: a network trained on B <= 400
treats a longer budget as plenty, which is what it is for 10 targets or fewer.

A :class:`CNNActorCritic` (``--algo ppo-cnn``) reads a map observation
(:mod:`reload.sim.map_obs`) instead: its egocentric image through a small
convolutional encoder, plus the same three global features from the budget and
M. It never reads the target positions that the map observation's vector part
also holds, so it, too, acts with any number of targets.
"""

from __future__ import annotations

import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from reload.sim.map_obs import is_map
from reload.sim.observations import observation_format
from reload.sim.params import SimParams

ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu, "swish": jax.nn.swish,
               "gelu": jax.nn.gelu}
NUM_GLOBAL = 3
NUM_SLOT = 13
BUDGET_SCALE = 400.0
OFFSET_SCALE = 250.0
NEAR = 25.0
RAY_SCALE = 200.0


def global_inputs(budget: jax.Array, num_targets: jax.Array) -> jax.Array:
    """The 3 global features: ``min(B_left, 400) / 400``, ``min(B_left / (M 80), 1)``
    and ``1 / M``."""
    m = jnp.maximum(num_targets, 1.0)
    return jnp.stack([jnp.minimum(budget, BUDGET_SCALE) / BUDGET_SCALE,
                      jnp.minimum(budget / (m * 80.0), 1.0), 1.0 / m])


def set_inputs(obs: jax.Array, params: SimParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(global (3 [+ 2K]), slots (T, 13), mask (T,))`` of one raw observation (the
    2K ray features only for a format with K range readings)."""
    o = observation_format(params).decode(obs, params)
    glob = global_inputs(o.budget, o.num_targets)
    if o.rays is not None:
        glob = jnp.concatenate([glob, jnp.minimum(o.rays, RAY_SCALE) / RAY_SCALE,
                                jnp.exp(-(o.rays - params.robot_radius) / NEAR)])
    dx, dy = o.dx, o.dy
    dist = jnp.sqrt(dx**2 + dy**2)
    safe = jnp.maximum(dist, 1e-6)
    in_view = ((jnp.abs(jnp.arctan2(-dx, dy)) <= jnp.deg2rad(0.5 * params.fov))
               & (dist >= params.under_robot_eps))
    n = o.count if o.count is not None else jnp.zeros_like(dx)
    slots = jnp.stack([
        dx / OFFSET_SCALE, dy / OFFSET_SCALE, dist / OFFSET_SCALE, dy / safe, -dx / safe,
        in_view.astype(jnp.float32), jnp.exp(-dist / NEAR), jnp.tanh(dx / NEAR),
        jnp.tanh(dy / NEAR), o.entropy, jnp.log1p(n) / math.log(401.0), 1.0 / (1.0 + n),
        (n > 0).astype(jnp.float32),
    ], axis=-1)
    mask = o.mask.astype(jnp.float32)
    return glob, slots * mask[:, None], mask


def heads(module: nn.Module, z: jax.Array, act) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The actor and critic heads every network here ends in, called inside the
    network's ``__call__`` (the layers become its own, under the names below, which
    checkpoints hold): ``(mu, log_std, value)`` from the trunk's features ``z``."""
    pi = act(nn.Dense(module.hidden, name="actor_0")(z))
    mu = nn.Dense(module.action_dim, name="actor_out",
                  kernel_init=nn.initializers.orthogonal(0.01))(pi)
    v = act(nn.Dense(module.hidden, name="critic_0")(z))
    value = nn.Dense(1, name="critic_out")(v)[..., 0]
    log_std = module.param("log_std", nn.initializers.zeros, (module.action_dim,))
    return mu, log_std, value


class QueryKey(nn.Module):
    """The attention scores ``(x_t K + b) . q`` of slots ``x`` (..., T, H) against a
    query ``q`` (..., H), computed as ``x_t . (K q) + b . q``: one matrix-vector product per
    observation instead of one per slot. Its parameters are an ``nn.Dense``'s (the
    same names, initialisers and draws), so checkpoints are unchanged."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array, q: jax.Array) -> jax.Array:
        kernel = self.param("kernel", nn.initializers.lecun_normal(),
                            (x.shape[-1], self.features))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.features,))
        # K q as q K^T, a plain matrix product under vmap, and the slot sum written out:
        # the forms jax2onnx converts (a batched matrix-vector product it does not)
        return (jnp.sum(x * (q @ kernel.T)[..., None, :], axis=-1)
                + jnp.sum(bias * q, axis=-1, keepdims=True))


class SetActorCritic(nn.Module):
    """Deep-sets encoder (mean, max and attention pooling over the slots in use),
    an optional GRU, and Gaussian-actor and critic heads."""

    hidden: int = 128
    recurrent: bool = False
    activation: str = "tanh"
    action_dim: int = 2

    @nn.compact
    def __call__(self, h: jax.Array, glob: jax.Array, slots: jax.Array, mask: jax.Array):
        act = ACTIVATIONS[self.activation]
        x = act(nn.Dense(self.hidden, name="slot_0")(slots))
        x = act(nn.Dense(self.hidden, name="slot_1")(x))  # (..., T, H)
        g = act(nn.Dense(self.hidden, name="global")(glob))  # (..., H)
        m = mask[..., None]
        count = jnp.maximum(jnp.sum(mask, axis=-1, keepdims=True), 1.0)
        mean = jnp.sum(x * m, axis=-2) / count
        mx = jnp.max(jnp.where(m > 0, x, -1e9), axis=-2)
        mx = jnp.where(jnp.sum(mask, axis=-1, keepdims=True) > 0, mx, 0.0)
        q = nn.Dense(self.hidden, name="query")(g)
        score = QueryKey(self.hidden, name="key")(x, q)
        score = jnp.where(mask > 0, score / math.sqrt(self.hidden), -1e9)
        w = jax.nn.softmax(score, axis=-1) * mask
        # sum_t w_t (x_t V + b) = (sum_t w_t x_t) V + b, as the weights sum to 1 over
        # the slots in use (and are all 0 when none is): the projection runs once per
        # observation instead of once per slot (docs/training.md, "Time to quality")
        att = nn.Dense(self.hidden, name="value_proj")(jnp.sum(w[..., None] * x, axis=-2))
        att = jnp.where(jnp.sum(mask, axis=-1, keepdims=True) > 0, att, 0.0)
        z = act(nn.Dense(self.hidden, name="trunk")(jnp.concatenate([g, mean, mx, att], -1)))
        if self.recurrent:
            h, z = nn.GRUCell(self.hidden, name="gru")(h, z)
        mu, log_std, value = heads(self, z, act)
        return h, mu, log_std, value


def map_inputs(obs: jax.Array, params: SimParams) -> tuple[jax.Array, jax.Array]:
    """``(global (3,), image (P, P, C))`` of one raw map observation; a
    ``ValueError`` naming the format when ``params.observation`` holds no image."""
    fmt = observation_format(params)
    if not is_map(fmt):
        raise ValueError(f"a cnn network reads a map observation ('map' or 'map+counts'); "
                         f"params.observation is {params.observation!r}")
    return global_inputs(obs[0], obs[1]), fmt.image(obs, params)


class CNNActorCritic(nn.Module):
    """A convolutional encoder of the egocentric map, its flattened output joined with
    the global features, then Gaussian-actor and critic heads as in
    :class:`SetActorCritic`. ``h`` is passed through (no memory).

    ``convs`` lists ``(features, kernel, stride)`` per layer. The default cuts the
    32 x 32 image into 4 x 4 patches (a 4 x 4 convolution of stride 4, 16 features:
    8 x 8 x 16), then a 3 x 3 convolution of stride 2 (4 x 4 x 32). Patches first
    because on the CPU that costs a third of three 3 x 3 convolutions of stride 2
    (docs/map-observation.md) for the same 4 x 4 x 32 output."""

    hidden: int = 64
    activation: str = "relu"
    convs: tuple[tuple[int, int, int], ...] = ((16, 4, 4), (32, 3, 2))
    action_dim: int = 2

    @nn.compact
    def __call__(self, h: jax.Array, glob: jax.Array, image: jax.Array):
        act = ACTIVATIONS[self.activation]
        x = image
        for i, (feat, k, stride) in enumerate(self.convs):
            pad = "VALID" if k == stride else "SAME"
            x = act(nn.Conv(feat, (k, k), strides=(stride, stride), padding=pad,
                            name=f"conv_{i}")(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        g = act(nn.Dense(self.hidden, name="global")(glob))
        z = act(nn.Dense(self.hidden, name="trunk")(jnp.concatenate([x, g], -1)))
        mu, log_std, value = heads(self, z, act)
        return h, mu, log_std, value


KINDS = ("set", "cnn")


def network_from_config(cfg: dict[str, Any]) -> SetActorCritic | CNNActorCritic:
    """The module a checkpoint's ``network`` meta describes."""
    kind = cfg.get("kind")
    if kind == "set":
        return SetActorCritic(hidden=int(cfg["hidden"]), recurrent=bool(cfg["recurrent"]),
                              activation=str(cfg["activation"]))
    if kind == "cnn":
        if cfg.get("recurrent"):
            raise ValueError("network kind 'cnn' has no recurrent variant")
        convs = tuple(tuple(int(v) for v in layer) for layer in cfg["convs"])
        if not convs or any(len(c) != 3 or min(c) < 1 for c in convs):
            raise ValueError(f"network convs {cfg['convs']!r}: a list of "
                             "[features, kernel, stride] with positive integers")
        return CNNActorCritic(hidden=int(cfg["hidden"]), activation=str(cfg["activation"]),
                              convs=convs)
    raise ValueError(f"network kind {kind!r}: this reload knows {list(KINDS)}")


def inputs(module: nn.Module, obs: jax.Array, params: SimParams) -> tuple[jax.Array, ...]:
    """The module's inputs (after the carry) for one raw observation."""
    if isinstance(module, CNNActorCritic):
        return map_inputs(obs, params)
    return set_inputs(obs, params)


def initial_carry(cfg: dict[str, Any]) -> jax.Array:
    """The recurrent state at an episode's start (zeros; shape ``(hidden,)``)."""
    return jnp.zeros((int(cfg["hidden"]),), jnp.float32)


def init_params(cfg: dict[str, Any], key: jax.Array, params: SimParams) -> Any:
    """Fresh network parameters for observations of ``params``."""
    module = network_from_config(cfg)
    obs = jnp.zeros((params.obs_size,), jnp.float32)
    return module.init(key, initial_carry(cfg), *inputs(module, obs, params))


def apply(module: nn.Module, net: Any, h: jax.Array, obs: jax.Array, params: SimParams):
    """``(h', mean, log_std, value)`` for one raw observation."""
    return module.apply(net, h, *inputs(module, obs, params))


def act(module: nn.Module, net: Any, recurrent: bool, h: jax.Array, obs: jax.Array,
        params: SimParams) -> tuple[jax.Array, jax.Array]:
    """The deterministic action (the mean, clipped to [-1, 1]) and the next carry: the
    GRU's state for a recurrent network, ``h`` unchanged otherwise."""
    h2, mu, _, _ = apply(module, net, h, obs, params)
    return jnp.clip(mu, -1.0, 1.0), (h2 if recurrent else h)
