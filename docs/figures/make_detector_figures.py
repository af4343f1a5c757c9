"""The learned detector's figures (docs/detector.md).

    PYTHONPATH=src python docs/figures/make_detector_figures.py [--weights W] [--out docs/figures]

Writes, from renders of keys that training does not use (seed 999):

- ``detector_vs_geometry.png``: the learned detector's mean true-class confidence
  and mean entropy against distance (front, side and back views) and against the
  viewing angle (near, middle and far), next to the thesis's formula detector
  (its noise and shares included) on the same geometry;
- ``detector_reliability.png``: the reliability diagram of the top-class
  confidence on held-out renders, with the expected calibration error;
- ``camera_samples.png``: sample camera renders of every class at several
  distances and viewing angles;
- on stdout, the accuracy table by distance and side of docs/detector.md
  (16,384 renders drawn like training's, key 4242).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from reload.sim import camera, core  # noqa: E402
from reload.sim.detectors import FormulaDetector  # noqa: E402
from reload.sim.learned import DEFAULT_WEIGHTS, load_weights  # noqa: E402
from reload.sim.params import DEFAULT_CLASS_NAMES, SimParams  # noqa: E402
from reload.train.detector import expected_calibration_error  # noqa: E402

P = SimParams()
N = P.num_classes


_JIT: dict = {}


def learned_probs(w, cls, dist, alpha, key):
    u = core.bits_to_uniform(jax.random.bits(key, (len(cls), camera.DRAWS_PER_IMAGE),
                                             jnp.uint32))
    out = []
    if id(w) not in _JIT:  # one compilation per batch shape, not one per call
        _JIT[id(w)] = jax.jit(lambda u, c, d, a: w.probabilities(
            jax.vmap(camera.render)(u, c, d, a)))
    f = _JIT[id(w)]
    for i in range(0, len(cls), 2048):
        s = slice(i, i + 2048)
        out.append(np.asarray(f(u[s], cls[s], dist[s], alpha[s])))
    return np.concatenate(out)


def formula_probs(cls, dist, alpha, key):
    p1 = SimParams(max_targets=1)
    det = FormulaDetector()
    u = core.bits_to_uniform(jax.random.bits(key, (len(cls), N + 1), jnp.uint32))

    def one(u, c, d, a):
        st = core.make_state(p1, robot_pos=[0.0, 0.0], robot_heading=0.0,
                             target_pos=[[1.0, 0.0]])._replace(target_class=c[None])
        g = core.Geometry(d[None], jnp.zeros(1), a[None], jnp.ones(1, bool))
        return det.detect(u, st, g, p1)[0][0]

    if "formula" not in _JIT:
        _JIT["formula"] = jax.jit(jax.vmap(one))
    return np.asarray(_JIT["formula"](u, cls, dist, alpha))


def entropy(p):
    return np.asarray(core.entropy(jnp.asarray(p), N))


def curves(w, xs, fixed, vary: str, n_per: int, key):
    """Mean true-class confidence and entropy at each x (distance or angle)."""
    res = {"learned": ([], []), "formula": ([], [])}
    for i, x in enumerate(xs):
        k1, k2, k3, k4 = jax.random.split(jax.random.fold_in(key, i), 4)
        cls = jax.random.randint(k1, (n_per,), 0, N)
        lo, hi = fixed
        other = jax.random.uniform(k2, (n_per,), minval=lo, maxval=hi)
        xv = jnp.full((n_per,), x, jnp.float32)
        d, a = (xv, other) if vary == "distance" else (other, xv)
        for name, p in (("learned", learned_probs(w, cls, d, a, k3)),
                        ("formula", formula_probs(cls, d, a, k4))):
            res[name][0].append(p[np.arange(n_per), np.asarray(cls)].mean())
            res[name][1].append(entropy(p).mean())
    return res


def fig_geometry(w, out: Path, key) -> Path:
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), sharey="row")
    dists = np.linspace(15, 700, 28)
    angles = np.linspace(0, 180, 19)
    colors = ("tab:blue", "tab:orange", "tab:red")
    for j, (lo, hi, lab) in enumerate(((0, 30, "front (alpha < 30)"),
                                       (75, 105, "side (75-105)"),
                                       (150, 180, "back (> 150)"))):
        r = curves(w, dists, (lo, hi), "distance", 600, jax.random.fold_in(key, j))
        for row in (0, 1):
            ax[row, 0].plot(dists, r["learned"][row], "-", color=colors[j], label=f"learned, {lab}")
            ax[row, 0].plot(dists, r["formula"][row], "--", color=colors[j],
                            label=f"formula, {lab}")
    for j, (lo, hi, lab) in enumerate(((40, 100, "near (40-100)"), (200, 300, "middle (200-300)"),
                                       (450, 650, "far (450-650)"))):
        r = curves(w, angles, (lo, hi), "alpha", 600, jax.random.fold_in(key, 10 + j))
        for row in (0, 1):
            ax[row, 1].plot(angles, r["learned"][row], "-", color=colors[j],
                            label=f"learned, {lab}")
            ax[row, 1].plot(angles, r["formula"][row], "--", color=colors[j],
                            label=f"formula, {lab}")
    ax[0, 0].set_ylabel("mean confidence on the true class")
    ax[1, 0].set_ylabel("mean entropy H (log base N)")
    ax[1, 0].set_xlabel("distance (world units)")
    ax[1, 1].set_xlabel("viewing angle alpha (degrees, 0 = front)")
    for a in ax.flat:
        a.grid(alpha=0.3)
    ax[0, 0].axhline(1 / N, color="grey", lw=0.8, ls=":")
    ax[0, 1].axhline(1 / N, color="grey", lw=0.8, ls=":")
    ax[0, 0].set_ylim(0, 1.32)  # room for the legends above the curves
    ax[1, 0].set_ylim(0, 1.0)
    ax[0, 0].legend(fontsize=7, ncol=2, loc="upper right")
    ax[0, 1].legend(fontsize=7, ncol=2, loc="upper right")
    fig.suptitle("Learned detector (solid) vs the thesis's formula (dashed); "
                 "dotted: chance 1/N", fontsize=11)
    fig.tight_layout()
    path = out / "detector_vs_geometry.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_reliability(w, out: Path, key, n: int = 20000) -> tuple[Path, float, float]:
    k1, k2, k3, k4 = jax.random.split(key, 4)
    cls = jax.random.randint(k1, (n,), 0, N)
    d = jax.random.uniform(k2, (n,), minval=10.0, maxval=P.diagonal)
    a = jax.random.uniform(k3, (n,), minval=0.0, maxval=180.0)
    p = learned_probs(w, cls, d, a, k4)
    conf, pred = p.max(-1), p.argmax(-1)
    correct = (pred == np.asarray(cls)).astype(float)
    ece = expected_calibration_error(conf, correct)
    edges = np.linspace(0, 1, 11)
    idx = np.clip(np.digitize(conf, edges[1:-1]), 0, 9)
    mids = 0.5 * (edges[1:] + edges[:-1])
    acc = np.array([correct[idx == b].mean() if (idx == b).any() else np.nan for b in range(10)])
    mc = np.array([conf[idx == b].mean() if (idx == b).any() else np.nan for b in range(10)])
    cnt = np.array([(idx == b).sum() for b in range(10)])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5.2, 6.5), height_ratios=(3, 1), sharex=True)
    a1.bar(mids, acc, width=0.095, color="tab:blue", alpha=0.8, label="accuracy in bin")
    a1.plot(mc, acc, "o", color="k", ms=4, label="(mean confidence, accuracy)")
    a1.plot([0, 1], [0, 1], "--", color="grey", label="perfect calibration")
    a1.set_ylabel("accuracy")
    a1.set_ylim(0, 1)
    a1.legend(fontsize=8, loc="upper left")
    a1.set_title(f"Reliability on {n:,} held-out renders\naccuracy {correct.mean():.3f}, "
                 f"ECE {ece:.3f}", fontsize=10)
    a2.bar(mids, cnt, width=0.095, color="tab:grey")
    a2.set_ylabel("renders")
    a2.set_xlabel("top-class confidence")
    a2.set_xlim(0, 1)
    fig.tight_layout()
    path = out / "detector_reliability.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, float(correct.mean()), ece


def fig_samples(out: Path, key) -> Path:
    conds = [(60, 0), (60, 90), (60, 180), (150, 0), (150, 135), (300, 0), (600, 0)]
    u = core.bits_to_uniform(jax.random.bits(key, (N, len(conds), camera.DRAWS_PER_IMAGE),
                                             jnp.uint32))
    r = jax.jit(camera.render)
    fig, ax = plt.subplots(N, len(conds), figsize=(1.3 * len(conds) + 1.4, 1.3 * N))
    for c in range(N):
        for j, (d, a) in enumerate(conds):
            ax[c, j].imshow(np.asarray(r(u[c, j], c, float(d), float(a))), cmap="gray",
                            vmin=0, vmax=1, interpolation="nearest")
            ax[c, j].set_xticks([])
            ax[c, j].set_yticks([])
            if c == 0:
                ax[c, j].set_title(f"d={d}\nalpha={a}", fontsize=8)
        ax[c, 0].set_ylabel(DEFAULT_CLASS_NAMES[c], fontsize=8)
    fig.suptitle("Camera renders (32x32), one random draw each", fontsize=10)
    fig.tight_layout()
    path = out / "camera_samples.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def accuracy_table(w, key) -> str:
    """Accuracy by distance and side on 16,384 renders drawn like training's."""
    from reload.train.detector import sample

    f = jax.jit(lambda k: (lambda s: (w.probabilities(s[0]), *s[1:]))(sample(k, 2048)))
    parts = [[np.asarray(v) for v in f(k)] for k in jax.random.split(key, 8)]
    p, y, d, a = (np.concatenate(x) for x in zip(*parts, strict=True))
    ok = p.argmax(-1) == y
    rows = ["| distance | all | front (alpha < 45) | side (67-113) | back (> 135) |",
            "| --- | --- | --- | --- | --- |"]
    for lo, hi in ((10, 75), (75, 150), (150, 250), (250, 400), (400, 710)):
        s = (d >= lo) & (d < hi)
        cells = [ok[s & m].mean() for m in (np.ones_like(s), a < 45, (a > 67) & (a < 113),
                                            a > 135)]
        rows.append(f"| {lo}-{hi} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    ap.add_argument("--only", action="append",
                    choices=["samples", "reliability", "geometry", "table"],
                    help="draw only this figure (repeatable)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    w = load_weights(args.weights)
    key = jax.random.PRNGKey(999)
    only = set(args.only or ["samples", "reliability", "geometry", "table"])
    if "table" in only:
        print(accuracy_table(w, jax.random.PRNGKey(4242)), flush=True)
    if "samples" in only:
        print(fig_samples(out, jax.random.fold_in(key, 0)), flush=True)
    if "reliability" in only:
        path, acc, ece = fig_reliability(w, out, jax.random.fold_in(key, 1))
        print(path, f"accuracy {acc:.4f} ECE {ece:.4f}", flush=True)
    if "geometry" in only:
        print(fig_geometry(w, out, jax.random.fold_in(key, 2)), flush=True)


if __name__ == "__main__":
    main()
