"""Trained policies as :class:`~reload.policies.base.Policy`: a network from a
checkpoint file (:mod:`reload.ckpt`) acting on the observation alone, pure JAX.

A policy checkpoint's arrays are the acting network as a plain layer list
(``{"layers": {"0": {"kernel", "bias"}, ...}}``, flax layout ``(in, out)``),
whichever library trained it; its meta says how to act with it: ``activation``,
``head`` (how the network's output becomes an action, one of :data:`HEADS`; an
algorithm's is its :attr:`reload.train.config.AlgoSpec.head`),
``normalize`` and ``features`` (the network's input, see
:func:`reload.policies.features.obs_features`) and the ``sim`` (SimParams) it was
trained on. :func:`load_policy` checks all of it before acting, naming the file
and the reason in a :class:`~reload.ckpt.CheckpointError`.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from reload.ckpt import CheckpointError, read_file
from reload.policies import networks
from reload.policies.base import Policy
from reload.policies.features import FEATURES, feature_size, obs_features
from reload.sim.actions import action_format
from reload.sim.params import SimParams

HEADS = ("gaussian_mean", "tanh_mean", "argmax")
_ACTIVATIONS = {
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "swish": jax.nn.swish,
    "silu": jax.nn.silu,
    "gelu": jax.nn.gelu,
    "elu": jax.nn.elu,
    "leaky_relu": jax.nn.leaky_relu,
}
PRETRAINED_FILE = "ppo-set.ckpt"  # where it is looked for when none is shipped


# ---------------------------------------------------------------------------
# the network as a pure function
# ---------------------------------------------------------------------------
def mlp_apply(net: dict[str, Any], x: jax.Array, activation: str) -> jax.Array:
    """Apply a layer list ``{"layers": [{"kernel", "bias"}, ...]}``: activation
    after every layer but the last. Written out (five lines) rather than built as
    a flax module, so the same function serves nets trained by any library."""
    act = _ACTIVATIONS[activation]
    layers = net["layers"]
    for i in range(len(layers)):
        layer = layers[str(i)] if isinstance(layers, dict) else layers[i]
        x = x @ layer["kernel"] + layer["bias"]
        if i < len(layers) - 1:
            x = act(x)
    return x


def net_action(net: dict[str, Any], obs: jax.Array, sim: SimParams, *, activation: str,
               head: str, normalize: bool, features: str = "raw") -> jax.Array:
    """The deterministic action of a policy network for one raw observation."""
    x = obs_features(obs, sim, features) if normalize else obs
    out = mlp_apply(net, x.astype(jnp.float32), activation)
    if head == "argmax":
        return jnp.argmax(out, axis=-1).astype(jnp.int32)
    if head == "tanh_mean":
        return jnp.tanh(out)
    return jnp.clip(out, -1.0, 1.0)


class TrainedPolicy(Policy):
    """A trained network acting on the observation alone, pure JAX (jittable).

    It acts deterministically (the mean action, or the greedy one for DQN).
    ``params_override`` gives the evaluation harness the observation and action
    format the network was trained on.
    """

    def __init__(self, net: dict[str, Any], meta: dict[str, Any], name: str | None = None):
        self.net = jax.tree.map(jnp.asarray, net)
        self.meta = meta
        self.sim = SimParams.from_dict(meta["sim"])
        self.activation = meta["activation"]
        self.head = meta["head"]
        self.normalize = bool(meta.get("normalize", True))
        self.features = meta.get("features", "raw")
        self.name = name or f"{meta.get('algo', 'trained')}"
        self.source: Path | None = None  # the checkpoint file, if read from one
        # a set network (reload.policies.networks) reads any number of target slots;
        # an MLP reads the flat layout it was trained on
        self.network = meta.get("network")
        self.module = networks.network_from_config(self.network) if self.network else None

    @property
    def recurrent(self) -> bool:
        return bool(self.network and self.network.get("recurrent"))

    def params_override(self, params: SimParams) -> SimParams:
        return params.replace(observation=self.sim.observation, action=self.sim.action)

    def init(self, params: SimParams) -> Any:
        return networks.initial_carry(self.network) if self.recurrent else ()

    def act(self, key, obs, carry, state, params):
        if self.module is None:
            a = net_action(self.net, obs, self.sim, activation=self.activation, head=self.head,
                           normalize=self.normalize, features=self.features)
            return a, carry
        h = carry if self.recurrent else networks.initial_carry(self.network)
        a, h = networks.act(self.module, self.net, self.recurrent, h, obs, params)
        return a, (h if self.recurrent else carry)

    @property
    def step(self) -> int:
        return int(self.meta.get("step", 0))


# ---------------------------------------------------------------------------
# policy checkpoints
# ---------------------------------------------------------------------------
def _check_policy(path: Path, meta: dict[str, Any], net: Any) -> None:
    where = f"checkpoint {str(path)!r}"
    if meta.get("kind") != "policy":
        raise CheckpointError(f"{where}: holds a {meta.get('kind')!r}, not a policy "
                              "(load RUN_DIR/best.ckpt or a seed's checkpoint instead)")
    for k in ("algo", "sim", "activation", "head"):
        if k not in meta:
            raise CheckpointError(f"{where}: incompatible: metadata lacks {k!r}")
    if meta["activation"] not in _ACTIVATIONS:
        raise CheckpointError(f"{where}: incompatible: unknown activation "
                              f"{meta['activation']!r} (known: {sorted(_ACTIVATIONS)})")
    if meta["head"] not in HEADS:
        raise CheckpointError(f"{where}: incompatible: unknown head {meta['head']!r}")
    try:
        sim = SimParams.from_dict(meta["sim"])
    except Exception as e:
        raise CheckpointError(f"{where}: incompatible simulator parameters ({e})") from None
    if meta.get("network"):
        _check_set_network(where, meta["network"], net, sim)
        return
    layers = net.get("layers") if isinstance(net, dict) else None
    if not layers:
        raise CheckpointError(f"{where}: incompatible: no network layers stored")
    n = len(layers)
    try:
        shapes = [(np.shape(layers[str(i)]["kernel"]), np.shape(layers[str(i)]["bias"]))
                  for i in range(n)]
    except (KeyError, TypeError):
        raise CheckpointError(f"{where}: incompatible: layers are not kernel/bias pairs") from None
    features = meta.get("features", "raw")
    if features not in FEATURES:
        raise CheckpointError(f"{where}: incompatible: unknown features {features!r}")
    width = feature_size(sim, features) if meta.get("normalize", True) else sim.obs_size
    for i, (k, b) in enumerate(shapes):
        if len(k) != 2 or k[0] != width or b != (k[1],):
            raise CheckpointError(
                f"{where}: incompatible: layer {i} has kernel {k} and bias {b}, expected "
                f"input width {width}")
        width = k[1]
    want = action_format(sim).output_size
    if width != want:
        raise CheckpointError(f"{where}: incompatible: the network outputs {width} numbers; "
                              f"the {sim.action} action needs {want}")
    _check_weights(where, [(f"layer {i} {part}", layers[str(i)][part])
                           for i in range(n) for part in ("kernel", "bias")])


_MAX_WEIGHT = 1e30  # far above any trained weight; beyond it float32 products overflow


def _check_set_network(where: str, cfg: Any, net: Any, sim: SimParams) -> None:
    """A set network's stored parameters must have exactly the tree and shapes the
    module its meta describes initialises, and usable weights."""
    try:
        want = networks.init_params(cfg, jax.random.PRNGKey(0), sim)
    except Exception as e:  # unknown kind, missing or bad fields
        raise CheckpointError(f"{where}: incompatible network description {cfg!r} ({e})") \
            from None
    flat_want = {jax.tree_util.keystr(k): np.shape(v)
                 for k, v in jax.tree_util.tree_leaves_with_path(want)}
    try:
        leaves = [(jax.tree_util.keystr(k), v) for k, v in
                  jax.tree_util.tree_leaves_with_path(net)]
        flat_have = {k: np.shape(v) for k, v in leaves}
    except Exception:
        raise CheckpointError(f"{where}: incompatible: the network is not an array tree") from None
    if flat_have != flat_want:
        diff = sorted(set(flat_have.items()) ^ set(flat_want.items()))[:3]
        raise CheckpointError(f"{where}: incompatible: the stored network does not match its "
                              f"description (first differences: {diff})")
    _check_weights(where, [(f"parameter {k}", v) for k, v in leaves])


def _check_weights(where: str, arrays: list[tuple[str, Any]]) -> None:
    """A valid checksum proves only that the bytes are those written: refuse weights
    that are NaN, infinite or absurd (|x| > 1e30), naming the array (``label``)."""
    for label, value in arrays:
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise CheckpointError(f"{where}: {label} is not numeric") from None
        if a.size == 0:
            continue
        bad = ~np.isfinite(a)
        if bad.any():
            kinds = sorted({"NaN" if np.isnan(x) else "inf" for x in a[bad]})
            raise CheckpointError(
                f"{where}: {label} has {int(bad.sum())} non-finite weight(s) "
                f"({', '.join(kinds)}); the file is intact but its content is not a "
                "usable network")
        big = float(np.abs(a).max())
        if big > _MAX_WEIGHT:
            raise CheckpointError(
                f"{where}: {label} has a weight of magnitude {big:.3g} "
                f"(> {_MAX_WEIGHT:.0e}); the file is intact but its content is not a "
                "usable network")


def load_policy(path: str | os.PathLike, name: str | None = None, **kw: Any) -> TrainedPolicy:
    """Load a policy checkpoint written by ``reload train`` (or its Python API)."""
    path = Path(path)
    if path.is_dir():
        if (path / "best.ckpt").is_file():
            path = path / "best.ckpt"
    meta, net = read_file(path)
    _check_policy(path, meta, net)
    pol = TrainedPolicy(net, meta, name=name or f"{meta['algo']}-{path.stem}")
    pol.source = path  # the file it was read from (result files record its hash)
    return pol


#: the shipped policies beside the main one: subdirectory -> policy name
PRETRAINED_VARIANTS = {"worlds": "pretrained-worlds"}


def pretrained_dir(variant: str | None = None) -> Path:
    """Where a shipped policy lies: ``reload/pretrained`` (the main one, the policy
    ``pretrained``), or its subdirectory ``variant`` (``"worlds"``: the policy
    ``pretrained-worlds``, the main one fine-tuned in a mix of worlds)."""
    base = Path(str(resources.files("reload") / "pretrained"))
    if variant is None:
        return base
    if variant not in PRETRAINED_VARIANTS:
        raise ValueError(f"pretrained variant {variant!r}: one of {sorted(PRETRAINED_VARIANTS)}")
    return base / variant


def pretrained_path(variant: str | None = None) -> Path:
    """A shipped policy's checkpoint (the one ``*.ckpt`` in :func:`pretrained_dir`,
    named after what it is, e.g. ``ppo-set.ckpt``; its provenance is the ``.json``
    beside it)."""
    found = sorted(pretrained_dir(variant).glob("*.ckpt"))
    return found[0] if found else pretrained_dir(variant) / PRETRAINED_FILE


def pretrained_policy(variant: str | None = None, **kw: Any) -> TrainedPolicy:
    """The policy shipped in the package (see its provenance JSON); ``variant``: one
    beside it (:func:`pretrained_dir`)."""
    path = pretrained_path(variant)
    name = "pretrained" if variant is None else PRETRAINED_VARIANTS[variant]
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r}: the {name} policy is missing "
                              "from this installation of reload")
    pol = load_policy(path)
    pol.name = name
    return pol


def pretrained_worlds_policy(**kw: Any) -> TrainedPolicy:
    """``pretrained-worlds``: the shipped policy fine-tuned in the thesis's world, with
    solid targets and with unknown targets at once (docs/beyond.md)."""
    return pretrained_policy("worlds", **kw)
