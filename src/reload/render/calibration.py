"""The figure of ``reload detector calibrate``: a detector's measured curves beside
the thesis's formula and the fitted one (docs/detector.md).

It reads the calibration's report (the JSON-ready dict of
:func:`reload.evaluate.calibrate.calibrate`, or ``calibration.json``), so a
figure can be redrawn from the file without measuring again.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from reload.fileio import atomic_write

STYLE = {"measured": dict(color="#1f5fa8", ls="-", lw=2.0, marker="o", ms=3),
         "thesis": dict(color="#777777", ls="--", lw=1.4),
         "fitted": dict(color="#d0641e", ls=":", lw=2.0)}


def _arr(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], float)


def _centres(e) -> np.ndarray:
    e = np.asarray(e, float)
    return 0.5 * (e[1:] + e[:-1])


def _label(report: dict[str, Any], which: str) -> str:
    if which == "measured":
        return f"measured: {report['detector']}"
    v = report["fit"]["values" if which == "fitted" else "thesis"]
    w = v["distance_weight"] / (v["distance_weight"] + v["orientation_weight"])
    return (f"{which} formula (w_d {w:.2f}, falloff {v['distance_falloff']:.2f}, "
            f"noise {v['noise_std']:.3f})")


def _panel(ax, report, table, key, x, xlabel, band=False):
    for which in ("measured", "thesis", "fitted"):
        t = report["tables"][which][table]
        y = _arr(t[key])
        ax.plot(x, y, label=_label(report, which), **STYLE[which])
        if band:
            s = _arr(t["conf_std"])
            ax.fill_between(x, y - s, y + s, color=STYLE[which]["color"],
                            alpha=0.15 if which == "measured" else 0.07, lw=0)
    ax.set_xlabel(xlabel)


def _front_back(ax, report, d):
    na = len(report["edges"]["angle"]) - 1
    groups = {"front": 0, "back": na - 1}
    for (name, j), color in zip(groups.items(), ("#1f5fa8", "#8a2be2"), strict=True):
        lo, hi = report["edges"]["angle"][j], report["edges"]["angle"][j + 1]
        for which in ("measured", "fitted"):
            y = _arr(report["tables"][which]["by_both"]["conf_mean"])[j::na]
            st = dict(STYLE[which], color=color)
            ax.plot(d, y, label=f"{which}, {name} ({lo:.0f}-{hi:.0f} deg)", **st)
    ax.set_xlabel("distance")
    ax.set_title("true-class confidence, front and back views")


def calibration_figure(report: dict[str, Any], out: str | os.PathLike) -> Path:
    """Six panels: the true class's mean confidence (band: +- one standard
    deviation) against distance and against viewing angle, its spread against
    distance, front against back views by distance, the detection rate, and the
    entropy and largest false class by distance; measured, thesis's formula and
    fitted formula, on the same scenes. Written atomically as a PNG."""
    d = _centres(report["edges"]["distance"])
    a = _centres(report["edges"]["angle"])
    fig = Figure(figsize=(15, 8.4), dpi=110, layout="constrained")
    ax = fig.subplots(2, 3)
    _panel(ax[0, 0], report, "by_distance", "conf_mean", d, "distance", band=True)
    ax[0, 0].set_title("true-class confidence (mean +- std) by distance")
    _panel(ax[0, 1], report, "by_angle", "conf_mean", a, "viewing angle alpha (deg)", band=True)
    ax[0, 1].set_title("true-class confidence (mean +- std) by angle")
    _panel(ax[0, 2], report, "by_distance", "conf_std", d, "distance")
    ax[0, 2].set_title("spread (std) of the true-class confidence")
    _front_back(ax[1, 0], report, d)
    for which, x, table, mk in (("distance", d, "by_distance", "o"),):
        y = _arr(report["tables"]["measured"][table]["detection_rate"])
        ax[1, 1].plot(x, y, marker=mk, color=STYLE["measured"]["color"],
                      label=f"measured: {report['detector']}, by {which}")
    ax[1, 1].axhline(1.0, **STYLE["fitted"], label="formula (always detects in view)")
    ax[1, 1].set_ylim(-0.02, 1.05)
    ax[1, 1].set_xlabel("distance")
    ax[1, 1].set_title("detection rate (target in view)")
    _panel(ax[1, 2], report, "by_distance", "entropy", d, "distance")
    for which in ("measured", "fitted"):
        y = _arr(report["tables"][which]["by_distance"]["top_false"])
        ax[1, 2].plot(d, y, alpha=0.6, lw=1.0, color=STYLE[which]["color"], ls=STYLE[which]["ls"],
                      label=f"largest false class, {which}")
    ax[1, 2].set_title("entropy (normalised) and largest false class")
    for i, axis in enumerate(ax.flat):
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7, loc="best")
        if i != 4:
            axis.set_ylim(0, 1.02)
    fig.suptitle(f"detector {report['detector']!r} against the formula: {report['scenes']:,} "
                 f"single-target scenes, seed {report['seed']}", fontsize=12)
    out = Path(out)
    atomic_write(out, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")
    return out
