"""``reload detector train``: train the learned detector's classifier on camera renders.

The data are made on the fly: each batch draws classes uniformly, distances
``MIN_DISTANCE + (diagonal - MIN_DISTANCE) U²`` (U uniform: half of them
closer than about 180 units, where a policy looks from and where an icon has
pixels to learn from), viewing angles uniformly in
[0, 180] and every render's uniforms from one key, and renders them with
:func:`reload.sim.camera.render`, the function the detector calls in the
simulator's step; no image is downloaded or stored. The classifier
(:class:`reload.sim.learned.Classifier`) trains with Adam on the cross entropy.
A temperature is then fitted on a calibration set of renders (the one that
minimises its negative log-likelihood, on a grid), and the accuracy and
expected calibration error are measured on a test set. The three sets come
from three different keys of the seed.

The weights file (:func:`reload.sim.learned.weights_bytes`) and its provenance
JSON (the command, seed, accuracies, versions and machine) are written
atomically.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from reload import provenance
from reload.fileio import atomic_write_bytes, atomic_write_json
from reload.progress import line_sayer, started_bar
from reload.sim import camera
from reload.sim.learned import DEFAULT_FEATURES, Classifier, weights_bytes
from reload.sim.params import SimParams

MIN_DISTANCE = 10.0
ECE_BINS = 10


@dataclass
class DetectorTrainResult:
    weights: Path
    provenance: Path
    summary: dict[str, Any]


def sample(key: jax.Array, n: int, params: SimParams = SimParams()):
    """``n`` renders with their labels: ``(images (n, H, W), classes, distances, alphas)``
    (:func:`reload.sim.camera.sample_renders`, distances up to the world's diagonal)."""
    imgs, classes, dist, alpha, _ = camera.sample_renders(
        key, n, params.num_classes, params.diagonal, params.target_radius, MIN_DISTANCE)
    return imgs, classes, dist, alpha


def expected_calibration_error(conf: np.ndarray, correct: np.ndarray,
                               bins: int = ECE_BINS) -> float:
    """The gap between confidence and accuracy, weighted by each bin's share."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    idx = np.clip(np.digitize(conf, edges[1:-1]), 0, bins - 1)
    ece = 0.0
    for b in range(bins):
        sel = idx == b
        if sel.any():
            ece += sel.mean() * abs(conf[sel].mean() - correct[sel].mean())
    return float(ece)


def _calibrate_and_test(held_out, k_cal, k_test, train_s: float) -> tuple[float, dict]:
    """The temperature (the grid value with the lowest NLL on the calibration renders)
    and the test summary on the test renders of ``held_out(key)``."""
    logits, y, _, _ = held_out(k_cal)
    temps = np.exp(np.linspace(np.log(0.25), np.log(4.0), 81))

    def nll(t):
        z = logits / t
        z = z - z.max(-1, keepdims=True)
        return float(np.mean(np.log(np.exp(z).sum(-1)) - z[np.arange(len(y)), y]))

    temperature = float(temps[np.argmin([nll(t) for t in temps])])
    logits, y, d, a = held_out(k_test)
    z = logits / temperature
    p = np.exp(z - z.max(-1, keepdims=True))
    p /= p.sum(-1, keepdims=True)
    pred, conf = p.argmax(-1), p.max(-1)
    correct = (pred == y).astype(np.float64)
    near_front = (d < 150) & (a < 45)
    far = d > 400
    summary = {
        "test_renders": int(len(y)),
        "accuracy": float(correct.mean()),
        "accuracy_near_front": float(correct[near_front].mean()),
        "accuracy_far": float(correct[far].mean()),
        "ece": expected_calibration_error(conf, correct),
        "ece_untempered": expected_calibration_error(
            *_conf_correct(logits, y)),
        "temperature": temperature,
        "train_s": round(train_s, 1),
    }
    return temperature, summary


def _write_files(out: Path, net, n: int, features, hidden: int, temperature: float,
                 summary: dict, *, seed: int, steps: int, batch: int, lr: float,
                 command: str | None) -> tuple[bytes, Path]:
    """Write the weights file and its provenance beside it (``.json``)."""
    meta = {"seed": seed, "steps": steps, "batch": batch, **summary}
    data = weights_bytes(net, num_classes=n, features=tuple(features), hidden=hidden,
                         temperature=temperature, meta=meta)
    atomic_write_bytes(out, data)
    prov = out.with_suffix(".json")
    atomic_write_json(prov, {
        "what": "reload learned-detector weights (reload.sim.learned)",
        "command": command or f"reload detector train --steps {steps} --batch {batch} "
                              f"--seed {seed} --out {out.name}",
        "seed": seed, "steps": steps, "batch": batch, "lr": lr,
        "features": list(features), "hidden": hidden,
        "camera": {"image_size": camera.IMAGE_SIZE, "focal": camera.FOCAL,
                   "pixel_noise": camera.PIXEL_NOISE, "blobs": camera.NUM_BLOBS},
        **summary,
        "weights_sha256": hashlib.sha256(data).hexdigest(),
        "weights_bytes": len(data),
        "versions": provenance.versions(provenance.TRAINING_PACKAGES),
        "machine": provenance.machine(),
    })
    return data, prov


def train_detector(out: str | Path, *, steps: int = 3500, batch: int = 128, seed: int = 0,
                   lr: float = 3e-3, features: tuple[int, ...] = DEFAULT_FEATURES,
                   hidden: int = 64, eval_size: int = 8192,
                   progress: bool | Callable[[str], None] = True,
                   command: str | None = None) -> DetectorTrainResult:
    """Train, calibrate, test and save a detector; returns where the files went."""
    if steps < 1 or batch < 1 or eval_size < 100:
        raise ValueError(f"train_detector: steps ({steps}) and batch ({batch}) must be >= 1 "
                         f"and eval_size ({eval_size}) >= 100")
    out = Path(out)
    if out.suffix != ".msgpack":
        raise ValueError(f"detector weights file {str(out)!r}: the name must end in .msgpack")
    say = line_sayer(progress)
    params = SimParams()
    n = params.num_classes
    model = Classifier(n, tuple(features), hidden)
    k_init, k_train, k_cal, k_test = jax.random.split(jax.random.PRNGKey(seed), 4)
    shape = (1, camera.IMAGE_SIZE, camera.IMAGE_SIZE, 1)
    net = model.init(k_init, jnp.zeros(shape))["params"]
    sched = optax.cosine_decay_schedule(lr, steps, alpha=0.05)
    opt = optax.adam(sched)
    opt_state = opt.init(net)

    @jax.jit
    def train_step(net, opt_state, key):
        imgs, y, _, _ = sample(key, batch, params)

        def loss_fn(p):
            logits = model.apply({"params": p}, imgs[..., None])
            loss = optax.softmax_cross_entropy_with_integer_labels(logits, y).mean()
            return loss, jnp.mean(jnp.argmax(logits, -1) == y)

        (loss, acc), g = jax.value_and_grad(loss_fn, has_aux=True)(net)
        upd, opt_state = opt.update(g, opt_state, net)
        return optax.apply_updates(net, upd), opt_state, loss, acc

    @jax.jit
    def logits_of(net, key):
        imgs, y, d, a = sample(key, 1024, params)
        return model.apply({"params": net}, imgs[..., None]), y, d, a

    def held_out(key):
        parts = [logits_of(net, k) for k in jax.random.split(key, max(1, eval_size // 1024))]
        return [np.concatenate([np.asarray(p[i]) for p in parts]) for i in range(4)]

    say(f"[detector] {steps} steps of {batch} renders ({camera.IMAGE_SIZE}x{camera.IMAGE_SIZE}),"
        f" features {tuple(features)}, seed {seed}")
    t0 = time.perf_counter()
    every = max(1, steps // 20)
    loss_acc, acc_acc = 0.0, 0.0
    bar, stop = started_bar(progress is True, "detector train", steps, "steps")
    for i, key in enumerate(jax.random.split(k_train, steps), start=1):
        net, opt_state, loss, acc = train_step(net, opt_state, key)
        loss_acc += float(loss)
        acc_acc += float(acc)
        if bar is not None:
            bar.update(i, "training")
        if i % every == 0 or i == steps:
            k = every if i % every == 0 else i % every
            el = time.perf_counter() - t0
            say(f"[detector] step {i}/{steps}  loss {loss_acc / k:.3f}  train acc "
                f"{acc_acc / k:.3f}  {i * batch / el:,.0f} renders/s  {el:.0f} s")
            loss_acc, acc_acc = 0.0, 0.0
    stop()
    train_s = time.perf_counter() - t0

    temperature, summary = _calibrate_and_test(held_out, k_cal, k_test, train_s)
    say(f"[detector] test accuracy {summary['accuracy']:.3f} (near/front "
        f"{summary['accuracy_near_front']:.3f}, far {summary['accuracy_far']:.3f}), "
        f"ECE {summary['ece']:.3f} at temperature {temperature:.2f}")

    data, prov = _write_files(out, net, n, features, hidden, temperature, summary, seed=seed,
                              steps=steps, batch=batch, lr=lr, command=command)
    say(f"[detector] wrote {out} ({len(data) / 1024:.0f} KiB) and {prov}")
    return DetectorTrainResult(out, prov, summary)


def _conf_correct(logits: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = logits - logits.max(-1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(-1, keepdims=True)
    return p.max(-1), (p.argmax(-1) == y).astype(np.float64)
