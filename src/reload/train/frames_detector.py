"""``reload detector train --model frames``: train the box detector on auto-labelled frames.

The data are made on the fly, by the simulator itself: each frame is a random
world (:func:`reload.sim.core.reset`: targets, classes, headings), a robot pose
and the camera's frame of it (:func:`reload.sim.frames.render_frame`), whose
true boxes and visible fractions are the labels. Poses are biased to have
targets in view (:func:`sample_state`): with probability :data:`AIM_FRACTION`
the robot stands at a random distance and side of one target and looks
towards it, give or take most of its field of view; otherwise it keeps the
world's random start pose (mostly empty frames: negatives). A target is a box
to find when it is in use and at least :data:`MIN_VISIBLE` of its extent shows,
or it shows in at least :data:`MIN_COVERAGE` of the frame's pixels (a close
target that overflows the frame; its box is its extent clipped to the frame).
Aimed poses start at distance 0 (:data:`MIN_DISTANCE`): the robot on the target,
whose cylinder then surrounds the camera and fills the frame.

The network (:class:`reload.sim.boxnet.BoxNet`) trains with Adam on
CenterNet's loss: the penalty-reduced focal loss on the class heatmaps
(Gaussian peaks at the box centres' cells) plus L1 on the centre offset and
the log box size at those cells. The held-out evaluation (:func:`evaluate`)
draws frames from another key of the seed and reports mAP@0.5 overall, by
distance and by viewing angle (:mod:`reload.evaluate.box_map`).

The weights file (:func:`reload.sim.boxnet.weights_bytes`) and its provenance
JSON (command, seed, sizes, mAPs, sha256, versions, machine) are written
atomically (:mod:`reload.fileio`).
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
from reload.evaluate import box_map
from reload.fileio import atomic_write_bytes, atomic_write_json
from reload.progress import line_sayer, started_bar
from reload.sim import boxnet, core, frames
from reload.sim.frames_detector import DEFAULT_MAX_BOXES
from reload.sim.params import SimParams

#: share of training frames aimed at a target
AIM_FRACTION = 0.85
#: a target is a box to find when this much of its extent shows ...
MIN_VISIBLE = 0.3
#: ... or when it shows in this share of the frame's pixels (a close target that
#: overflows the frame: little of its extent is in the frame, but it fills it)
MIN_COVERAGE = 0.2
#: the aimed robot stands this far from its target, at least (0: also on it, inside
#: its cylinder, where the target fills the frame; policies drive there)
MIN_DISTANCE = 0.0
#: held-out frames are decoded with this low score threshold (the PR curve's tail)
EVAL_THRESHOLD = 0.05
DISTANCE_BINS = (0.0, 25.0, 60.0, 100.0, 200.0, 300.0, 450.0, 710.0)
ANGLE_BINS = (0.0, 45.0, 90.0, 135.0, 180.0)


@dataclass
class FramesTrainResult:
    weights: Path
    provenance: Path
    summary: dict[str, Any]


def sample_state(key: jax.Array, params: SimParams) -> core.SimState:
    """A random world and a robot pose biased to have a target in view (module
    docstring)."""
    k_reset, k_t, k_d, k_side, k_head, k_aim = jax.random.split(key, 6)
    _, s = core.reset(k_reset, params)
    t = jnp.minimum((jax.random.uniform(k_t) * s.num_targets).astype(jnp.int32),
                    s.num_targets - 1)
    far = 0.8 * params.diagonal - MIN_DISTANCE
    d = MIN_DISTANCE + far * jax.random.uniform(k_d) ** 2
    side = jax.random.uniform(k_side, minval=0.0, maxval=2 * jnp.pi)
    pos = s.target_pos[t] + d * jnp.stack([jnp.cos(side), jnp.sin(side)])
    pos = jnp.clip(pos, params.lo, params.hi)
    delta = s.target_pos[t] - pos
    bearing = jnp.rad2deg(jnp.arctan2(delta[1], delta[0]))
    heading = bearing + 0.6 * params.fov * jax.random.uniform(k_head, minval=-1.0, maxval=1.0)
    aim = jax.random.uniform(k_aim) < AIM_FRACTION
    return s._replace(robot_pos=jnp.where(aim, pos, s.robot_pos),
                      robot_heading=jnp.where(aim, jnp.mod(heading, 360.0), s.robot_heading))


def sample_frame(key: jax.Array, params: SimParams):
    """One labelled frame: ``(rgb, boxes (T, 4), classes (T,), positive (T,),
    ignore (T,), distance (T,), alpha (T,))``; ``ignore``: in use and partly
    visible, but under :data:`MIN_VISIBLE` and :data:`MIN_COVERAGE`."""
    k_state, k_frame = jax.random.split(key)
    s = sample_state(k_state, params)
    fr = frames.render_frame(k_frame, s, params)
    g = core.geometry(s, params)
    used = core.target_mask(s, params)
    size_ok = (fr.boxes[:, 2] - fr.boxes[:, 0] >= 1.0) & (fr.boxes[:, 3] - fr.boxes[:, 1] >= 1.0)
    positive = used & ((fr.visible >= MIN_VISIBLE) | (fr.coverage >= MIN_COVERAGE)) & size_ok
    ignore = used & (fr.visible > 0) & ~positive
    return fr.rgb, fr.boxes, s.target_class, positive, ignore, g.distance, g.alpha


def heatmap_targets(boxes, classes, positive, grid: int, num_classes: int):
    """CenterNet's training targets of one frame: ``(heat (G, G, N), cells (T, 2)
    int y, x, reg (T, 4))``: a Gaussian peak of 1 at each positive box centre's
    cell (sigma an eighth of the box's larger side in cells, at least 0.4), and
    the centre's offset in the cell and the log size in units of the stride."""
    s = boxnet.STRIDE
    cx = (boxes[:, 0] + boxes[:, 2]) / 2 / s
    cy = (boxes[:, 1] + boxes[:, 3]) / 2 / s
    w = jnp.maximum(boxes[:, 2] - boxes[:, 0], 1.0) / s
    h = jnp.maximum(boxes[:, 3] - boxes[:, 1], 1.0) / s
    ix = jnp.clip(jnp.floor(cx), 0, grid - 1)
    iy = jnp.clip(jnp.floor(cy), 0, grid - 1)
    sigma = jnp.maximum(jnp.maximum(w, h) / 8.0, 0.4)
    g = jnp.arange(grid, dtype=jnp.float32)
    d2 = (g[None, None, :] - ix[:, None, None]) ** 2 + (g[None, :, None] - iy[:, None, None]) ** 2
    peaks = jnp.exp(-d2 / (2 * sigma[:, None, None] ** 2)) * positive[:, None, None]
    onehot = jax.nn.one_hot(classes, num_classes)
    heat = jnp.max(peaks[..., None] * onehot[:, None, None, :], axis=0)
    reg = jnp.stack([cx - ix, cy - iy, jnp.log(w), jnp.log(h)], axis=-1)
    return heat, jnp.stack([iy, ix], -1).astype(jnp.int32), reg


def centernet_loss(heat_logits, reg_pred, heat_t, cells, reg_t, positive):
    """One frame's loss: focal loss (alpha 2, beta 4) over the heatmaps, divided by
    the number of positives (at least 1), plus L1 on offsets and log sizes."""
    logp = jax.nn.log_sigmoid(heat_logits)
    log1p = jax.nn.log_sigmoid(-heat_logits)
    p = jnp.exp(logp)
    pos = heat_t >= 1.0 - 1e-4
    focal = jnp.where(pos, (1 - p) ** 2 * logp, (1 - heat_t) ** 4 * p ** 2 * log1p)
    n_pos = jnp.maximum(jnp.sum(positive), 1.0)
    r = reg_pred[cells[:, 0], cells[:, 1]]
    r = jnp.concatenate([jax.nn.sigmoid(r[:, :2]), r[:, 2:]], axis=-1)
    l1 = jnp.sum(jnp.abs(r - reg_t) * positive[:, None])
    return -jnp.sum(focal) / n_pos + l1 / n_pos


def _batch_loss(model, net, rgb, boxes, classes, positive, params):
    heat, reg = model.apply({"params": net}, rgb)
    grid = params.frame_size // boxnet.STRIDE
    t_heat, cells, t_reg = jax.vmap(
        lambda b, c, p: heatmap_targets(b, c, p, grid, params.num_classes))(
        boxes, classes, positive)
    pf = positive.astype(jnp.float32)
    return jnp.mean(jax.vmap(centernet_loss)(heat, reg, t_heat, cells, t_reg, pf))


def evaluate(net: Any, model: boxnet.BoxNet, params: SimParams, key: jax.Array,
             n_frames: int, chunk: int = 256) -> dict[str, Any]:
    """mAP@0.5 of ``net`` on ``n_frames`` frames drawn from ``key``: overall, by
    distance (:data:`DISTANCE_BINS`) and by viewing angle (:data:`ANGLE_BINS`),
    each with its count of boxes to find."""
    def detect(rgb):
        heat, reg = model.apply({"params": net}, rgb)
        return jax.vmap(lambda h, r: boxnet.decode(h, r, DEFAULT_MAX_BOXES, EVAL_THRESHOLD))(
            heat, reg)

    return evaluate_detect(detect, params, key, n_frames, chunk)


def evaluate_detect(detect: Callable[[jax.Array], boxnet.Detections], params: SimParams,
                    key: jax.Array, n_frames: int, chunk: int = 256) -> dict[str, Any]:
    """:func:`evaluate` of any detector: ``detect`` maps a batch of frames to their
    :class:`~reload.sim.boxnet.Detections` under ``jit`` (a host detector through
    ``jax.pure_callback``, as :class:`reload.sim.yolo.YoloFramesDetector`). The same
    ``key`` and ``chunk`` give every detector the same frames."""
    chunk = max(1, min(chunk, n_frames))

    @jax.jit
    def run(k):
        rgb, boxes, cls, pos, ign, dist, alpha = jax.vmap(
            lambda kk: sample_frame(kk, params))(jax.random.split(k, chunk))
        return detect(rgb), boxes, cls, pos, ign, dist, alpha

    per_frame, dist_all, alpha_all = [], [], []
    for k in jax.random.split(key, max(1, -(-n_frames // chunk))):
        dets, boxes, cls, pos, ign, dist, alpha = jax.device_get(run(k))
        for i in range(chunk):
            keep = pos[i] | ign[i]
            v = dets.valid[i]
            per_frame.append((dets.boxes[i][v], dets.scores[i][v].argmax(-1), dets.score[i][v],
                              boxes[i][keep], cls[i][keep], ign[i][keep]))
            dist_all.append(dist[i][keep])
            alpha_all.append(alpha[i][keep])
    m = box_map.match(per_frame, 0.5)
    dist, alpha = np.concatenate(dist_all), np.concatenate(alpha_all)

    def by(values, edges):
        rows = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            ap, n = box_map.mean_ap(m, (values >= lo) & (values < hi), params.num_classes)
            rows.append({"lo": lo, "hi": hi, "map50": ap, "boxes": n})
        return rows

    overall, n = box_map.mean_ap(m, None, params.num_classes)
    return {"frames": len(per_frame), "boxes": n, "map50": overall,
            "by_distance": by(dist, DISTANCE_BINS), "by_angle": by(alpha, ANGLE_BINS)}


#: the temperatures tried by :func:`fit_temperature` (a log grid)
TEMPERATURES = tuple(float(t) for t in np.exp(np.linspace(np.log(0.05), np.log(5.0), 61)))


def fit_temperature(net: Any, model: boxnet.BoxNet, params: SimParams, key: jax.Array,
                    n_frames: int, chunk: int = 256) -> dict[str, Any]:
    """The temperature T of the class probabilities ``softmax(logits / T)`` at a
    box's cell (:meth:`reload.sim.frames_detector.FramesDetector.class_probs`):
    the grid value (:data:`TEMPERATURES`) of lowest negative log-likelihood of the
    true class at the centre cells of the positive boxes of ``n_frames`` frames
    from ``key``. Returns T, that NLL, the NLL at T = 1 and the accuracy there."""
    chunk = max(1, min(chunk, n_frames))
    grid = params.frame_size // boxnet.STRIDE
    temps = jnp.asarray(TEMPERATURES)

    @jax.jit
    def run(k):
        rgb, boxes, cls, pos, _, _, _ = jax.vmap(lambda kk: sample_frame(kk, params))(
            jax.random.split(k, chunk))
        heat, _ = model.apply({"params": net}, rgb)
        _, cells, _ = jax.vmap(lambda b, c, p: heatmap_targets(b, c, p, grid,
                                                              params.num_classes))(boxes, cls, pos)
        logit = jax.vmap(lambda h, c: h[c[:, 0], c[:, 1]])(heat, cells)  # (B, T, N)
        logp = jax.nn.log_softmax(logit[None] / temps[:, None, None, None], axis=-1)
        nll = -jnp.take_along_axis(logp, jnp.broadcast_to(cls[None, ..., None],
                                                         logp.shape[:-1] + (1,)), -1)[..., 0]
        w = pos.astype(jnp.float32)
        right = (jnp.argmax(logit, -1) == cls).astype(jnp.float32)
        return jnp.sum(nll * w, axis=(1, 2)), jnp.sum(w), jnp.sum(right * w)

    nll, n, right = np.zeros(len(TEMPERATURES)), 0.0, 0.0
    for k in jax.random.split(key, max(1, -(-n_frames // chunk))):
        a, b, c = jax.device_get(run(k))
        nll, n, right = nll + a, n + float(b), right + float(c)
    nll = nll / max(n, 1.0)
    best = int(np.argmin(nll))
    one = int(np.argmin(np.abs(np.asarray(TEMPERATURES) - 1.0)))
    return {"temperature": TEMPERATURES[best], "nll": float(nll[best]),
            "nll_at_1": float(nll[one]), "boxes": int(n), "accuracy": right / max(n, 1.0)}


def starting_point(init: str | Path | None, key: jax.Array, params: SimParams,
                   features: tuple[int, ...]):
    """``(net, features, init_info)``: the weights file ``init``'s parameters, its
    network shape and its provenance (path, sha256, meta), or fresh parameters of
    ``features`` drawn from ``key`` and None. A file for other classes or another frame
    size is refused naming both."""
    if init is None:
        net = boxnet.init_params(key, params.num_classes, params.frame_size, tuple(features))
        return net, features, None
    start = boxnet.load_weights(init)  # refuses a missing or corrupt file
    if (start.num_classes, start.frame_size) != (params.num_classes, params.frame_size):
        raise ValueError(f"--init {str(init)!r}: its weights are for {start.num_classes} "
                         f"classes and {start.frame_size}-pixel frames, not "
                         f"{params.num_classes} and {params.frame_size}")
    info = {"path": str(init), "sha256": hashlib.sha256(Path(init).read_bytes()).hexdigest(),
            "meta": start.meta}
    return jax.tree.map(jnp.asarray, start.params), start.features, info


def held_out(net, model, params: SimParams, key: jax.Array, frames: int, say):
    """``(evaluation, class calibration)`` of trained weights on ``frames`` held-out
    frames drawn from ``key`` (the mAP, then the class temperature fitted on others),
    each said in one line."""
    ev = evaluate(net, model, params, key, frames)
    say(f"[detector] held-out mAP@0.5 {ev['map50']:.3f} on {ev['frames']} frames "
        f"({ev['boxes']} boxes)")
    cal = fit_temperature(net, model, params, jax.random.fold_in(key, 1), frames)
    say(f"[detector] class temperature {cal['temperature']:.3f} (NLL {cal['nll']:.3f}, "
        f"{cal['nll_at_1']:.3f} at 1; accuracy at the box's cell {cal['accuracy']:.3f} on "
        f"{cal['boxes']} boxes)")
    return ev, cal


def train_frames_detector(out: str | Path, *, steps: int = 1500, batch: int = 32,
                          seed: int = 0, lr: float = 3e-3,
                          features: tuple[int, ...] = boxnet.DEFAULT_FEATURES,
                          eval_frames: int = 1024, params: SimParams = SimParams(),
                          init: str | Path | None = None,
                          progress: bool | Callable[[str], None] = True,
                          command: str | None = None) -> FramesTrainResult:
    """Train, evaluate and save a box detector; returns where the files went.
    ``init``: a weights file to start from (fine-tuning; its network shape is
    used, and its sha256 goes in the provenance) instead of fresh parameters."""
    if steps < (0 if init is not None else 1) or batch < 1 or eval_frames < 1:
        raise ValueError(f"train_frames_detector: steps ({steps}; 0 only with --init: "
                         f"evaluate and fit the temperature), batch ({batch}) and "
                         f"eval_frames ({eval_frames}) must be >= 1")
    out = Path(out)
    if out.suffix != ".msgpack":
        raise ValueError(f"detector weights file {str(out)!r}: the name must end in .msgpack")
    say = line_sayer(progress)
    k_init, k_train, k_test = jax.random.split(jax.random.PRNGKey(seed), 3)
    net, features, init_info = starting_point(init, k_init, params, features)
    model = boxnet.BoxNet(params.num_classes, tuple(features))
    opt = optax.adam(optax.cosine_decay_schedule(lr, max(steps, 1), alpha=0.05))
    opt_state = opt.init(net)

    @jax.jit
    def train_step(net, opt_state, key):
        rgb, boxes, cls, pos, _, _, _ = jax.vmap(lambda k: sample_frame(k, params))(
            jax.random.split(key, batch))
        loss, g = jax.value_and_grad(
            lambda p: _batch_loss(model, p, rgb, boxes, cls, pos, params))(net)
        upd, opt_state = opt.update(g, opt_state, net)
        return optax.apply_updates(net, upd), opt_state, loss

    say(f"[detector] frames: {steps} steps of {batch} frames ({params.frame_size}x"
        f"{params.frame_size}), features {tuple(features)}, seed {seed}"
        + (f", from {init}" if init is not None else ""))
    t0 = time.perf_counter()
    every, acc = max(1, steps // 20), 0.0
    bar, stop = started_bar(progress is True, "detector train (frames)", steps, "steps")
    for i, key in enumerate(jax.random.split(k_train, steps), start=1):
        net, opt_state, loss = train_step(net, opt_state, key)
        acc += float(loss)
        if bar is not None:
            bar.update(i, "training")
        if i % every == 0 or i == steps:
            el = time.perf_counter() - t0
            k = every if i % every == 0 else i % every
            say(f"[detector] step {i}/{steps}  loss {acc / k:.3f}"
                f"  {i * batch / el:,.0f} frames/s  {el:.0f} s")
            acc = 0.0
    stop()
    train_s = time.perf_counter() - t0
    ev, cal = held_out(net, model, params, k_test, eval_frames, say)
    summary = {"map50": ev["map50"], "eval": ev, "class_calibration": cal,
               "train_s": round(train_s, 1)}
    meta = {"seed": seed, "steps": steps, "batch": batch, "map50": ev["map50"],
            "temperature": cal["temperature"]}
    data = boxnet.weights_bytes(net, num_classes=params.num_classes,
                                frame_size=params.frame_size, features=tuple(features),
                                meta=meta)
    atomic_write_bytes(out, data)
    prov = out.with_suffix(".json")
    atomic_write_json(prov, {
        "what": "reload box-detector weights (reload.sim.boxnet, detector=frames)",
        "command": command or f"reload detector train --model frames --steps {steps} "
                              f"--batch {batch} --seed {seed} --out {out.name}",
        "seed": seed, "steps": steps, "batch": batch, "lr": lr, "features": list(features),
        "init": init_info,
        "frame_size": params.frame_size, "aim_fraction": AIM_FRACTION,
        "min_visible": MIN_VISIBLE, "min_coverage": MIN_COVERAGE,
        "min_distance": MIN_DISTANCE, **summary,
        "weights_sha256": hashlib.sha256(data).hexdigest(), "weights_bytes": len(data),
        "versions": provenance.versions(provenance.TRAINING_PACKAGES),
        "machine": provenance.machine(),
    })
    say(f"[detector] wrote {out} ({len(data) / 1024:.0f} KiB) and {prov}")
    return FramesTrainResult(out, prov, summary)
