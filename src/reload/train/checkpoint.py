"""Checkpoints: trained policies as files, and trained policies as :class:`Policy`.

A checkpoint file (``.ckpt``) is::

    RELOAD-CKPT 1\\n            magic line and format version
    <sha256 hex of payload>\\n
    <payload>                  flax msgpack: {"meta": JSON text, "net": arrays}

``meta`` records the algorithm, backend, the whole training config, the seed,
the step count, the latest (and best) evaluation return, the SimParams the
policy was trained on, and the package and library versions. ``net`` holds the
policy network as a plain layer list (``kernel``/``bias`` per dense layer, flax
layout ``(in, out)``), whichever library trained it, so one JAX function acts for
rejax and stable-baselines3 alike. Files are written atomically (temp file in
the same folder, then ``os.replace``).

A file that is not a checkpoint, is truncated, fails its checksum, or does not
match what this version of reload can load raises :class:`CheckpointError`
naming the file and the reason.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from reload import provenance
from reload.envs.gymnax_env import FEATURES, feature_size, obs_features
from reload.fileio import atomic_write_bytes
from reload.policies.base import Policy
from reload.sim.core import SEMANTICS_VERSION
from reload.sim.params import SimParams

MAGIC = b"RELOAD-CKPT"
FORMAT_VERSION = 1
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
PRETRAINED_FILE = "ppo-mlp.ckpt"  # where it is looked for when none is shipped


class CheckpointError(RuntimeError):
    """A checkpoint file cannot be loaded (the message names the file and why)."""


def library_versions() -> dict[str, str]:
    """Versions of reload and the libraries a checkpoint depends on."""
    return provenance.versions(provenance.TRAINING_PACKAGES)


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

    def params_override(self, params: SimParams) -> SimParams:
        return params.replace(observation=self.sim.observation, action=self.sim.action)

    def act(self, key, obs, carry, state, params):
        a = net_action(self.net, obs, self.sim, activation=self.activation, head=self.head,
                       normalize=self.normalize, features=self.features)
        return a, carry

    @property
    def step(self) -> int:
        return int(self.meta.get("step", 0))


# ---------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------
def _to_numpy(tree: Any) -> Any:
    return jax.tree.map(lambda a: np.asarray(a), tree)


def encode(meta: dict[str, Any], arrays: Any) -> bytes:
    payload = serialization.msgpack_serialize(
        {"meta": json.dumps(meta, sort_keys=True), "arrays": _to_numpy(arrays)})
    digest = hashlib.sha256(payload).hexdigest().encode()
    return MAGIC + b" " + str(FORMAT_VERSION).encode() + b"\n" + digest + b"\n" + payload


def write_file(path: str | os.PathLike, meta: dict[str, Any], arrays: Any) -> Path:
    """Write a checkpoint (policy or training state) atomically."""
    meta = dict(meta)
    meta.setdefault("sim_semantics", SEMANTICS_VERSION)
    meta.setdefault("versions", library_versions())
    meta.setdefault("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    atomic_write_bytes(path, encode(meta, arrays))
    return Path(path)


def read_file(path: str | os.PathLike) -> tuple[dict[str, Any], Any]:
    """``(meta, arrays)`` of a checkpoint file, or :class:`CheckpointError`."""
    path = Path(path)
    where = f"checkpoint {str(path)!r}"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise CheckpointError(f"{where}: is a directory, not a checkpoint file "
                              "(pass e.g. RUN_DIR/best.ckpt)") from None
    except OSError as e:
        raise CheckpointError(f"{where}: cannot be read ({e})") from None
    header, sep, rest = data.partition(b"\n")
    if not sep or not header.startswith(MAGIC):
        raise CheckpointError(f"{where}: not a reload checkpoint (bad magic header; "
                              f"expected a file written by `reload train`)")
    try:
        version = int(header[len(MAGIC):].strip())
    except ValueError:
        raise CheckpointError(f"{where}: corrupted header {header[:40]!r}") from None
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{where}: incompatible format version {version}; this reload "
                              f"reads version {FORMAT_VERSION}")
    digest, sep, payload = rest.partition(b"\n")
    if not sep or len(digest) != 64:
        raise CheckpointError(f"{where}: truncated (no checksum line)")
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise CheckpointError(f"{where}: truncated or corrupted (checksum mismatch: "
                              f"{len(payload)} payload bytes do not match the recorded sha256)")
    try:
        obj = serialization.msgpack_restore(payload)
        meta = json.loads(obj["meta"])
        arrays = obj["arrays"]
    except Exception as e:  # a checksum-valid payload that does not decode
        raise CheckpointError(f"{where}: corrupted payload ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or "kind" not in meta:
        raise CheckpointError(f"{where}: incompatible: metadata lacks 'kind'")
    semantics = meta.get("sim_semantics", 1)  # reload 0.1 wrote none
    if semantics != SEMANTICS_VERSION:
        made_by = meta.get("versions", {}).get("reload", "an unknown version")
        raise CheckpointError(
            f"{where}: written by reload {made_by} for simulator semantics {semantics}; this "
            f"reload simulates semantics {SEMANTICS_VERSION} (the thesis's motion order and "
            "under-the-robot rule, see CHANGELOG.md), on which that policy was never trained. "
            "Retrain it with `reload train` (a resumed run cannot carry over either)")
    return meta, arrays


def save_policy(path: str | os.PathLike, net: Any, meta: dict[str, Any]) -> Path:
    """Write a policy checkpoint (``meta`` must hold algo, sim, activation, head)."""
    meta = dict(meta, kind="policy")
    for k in ("algo", "sim", "activation", "head"):
        if k not in meta:
            raise ValueError(f"save_policy: meta lacks {k!r}")
    return write_file(path, meta, net)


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
    want = 5 if sim.action == "discrete" else 2
    if width != want:
        raise CheckpointError(f"{where}: incompatible: the network outputs {width} numbers; "
                              f"the {sim.action} action needs {want}")
    _check_weights(where, layers, n)


_MAX_WEIGHT = 1e30  # far above any trained weight; beyond it float32 products overflow


def _check_weights(where: str, layers: dict, n: int) -> None:
    """A valid checksum proves only that the bytes are those written: refuse weights
    that are NaN, infinite or absurd (|x| > 1e30), naming the layer."""
    for i in range(n):
        for part in ("kernel", "bias"):
            try:
                a = np.asarray(layers[str(i)][part], dtype=np.float64)
            except (TypeError, ValueError):
                raise CheckpointError(f"{where}: layer {i} {part} is not numeric") from None
            if a.size == 0:
                continue
            bad = ~np.isfinite(a)
            if bad.any():
                kinds = sorted({"NaN" if np.isnan(x) else "inf" for x in a[bad]})
                raise CheckpointError(
                    f"{where}: layer {i} {part} has {int(bad.sum())} non-finite weight(s) "
                    f"({', '.join(kinds)}); the file is intact but its content is not a "
                    "usable network")
            big = float(np.abs(a).max())
            if big > _MAX_WEIGHT:
                raise CheckpointError(
                    f"{where}: layer {i} {part} has a weight of magnitude {big:.3g} "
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
    return TrainedPolicy(net, meta, name=name or f"{meta['algo']}-{path.stem}")


def pretrained_dir() -> Path:
    return Path(str(resources.files("reload") / "pretrained"))


def pretrained_path() -> Path:
    """The shipped policy's checkpoint (the one ``*.ckpt`` in ``reload/pretrained``,
    named after what it is, e.g. ``ppo-mlp.ckpt``; its provenance is the ``.json``
    beside it)."""
    found = sorted(pretrained_dir().glob("*.ckpt"))
    return found[0] if found else pretrained_dir() / PRETRAINED_FILE


def pretrained_policy(**kw: Any) -> TrainedPolicy:
    """The policy shipped in the package (see its provenance JSON)."""
    path = pretrained_path()
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r}: the pretrained policy is missing "
                              "from this installation of reload")
    pol = load_policy(path)
    pol.name = "pretrained"
    return pol
