"""Calibrating the thesis's formula to a detector (``reload detector calibrate``,
docs/detector.md).

Three steps, each usable alone:

1. :func:`draw_scenes`: single-target scenes, the target in view, with distance
   uniform in [``target_radius``, 0.98 of the farthest two points of the world can
   be], viewing angle uniform in [0, 180], class uniform, the target's bearing
   uniform within 0.9 of the field of view, and the robot placed uniformly where
   robot and target both fit in the world.
2. :func:`measure`: any registered detector, through the :class:`Detector`
   interface only (``detect_observed``), on those scenes: the probability it gives
   the true class, whether it reports a detection, the false classes' mass, the
   largest false class and the entropy; then :func:`tables` bins them by distance,
   by angle, by both and by class.
3. :func:`fit_formula`: least squares (scipy) of the formula's
   ``distance_weight``, ``orientation_weight``, ``distance_falloff`` and
   ``noise_std`` to the binned means and spreads of the true class's confidence,
   with the clipping to [0, 1] in the model (see :func:`clipped_moments`).

:func:`calibrate` does all three and runs the thesis's formula and the fitted one
on the same scenes, for the figure and the comparison.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares
from scipy.special import ndtr

from reload.sim import core, detectors
from reload.sim.params import SimParams

#: the fitted fields, in the order of the fit's vector
FIELDS = ("distance_weight", "orientation_weight", "distance_falloff", "noise_std")
DEFAULT_SCENES = 10_000
DISTANCE_BINS = 10
ANGLE_BINS = 6
CHUNK = 1000
#: bounds of (distance share, distance_falloff, noise_std) in the fit (SimParams' ranges)
LOWER, UPPER = (0.0, 0.0, 0.0), (1.0, 50.0, 10.0)


@dataclasses.dataclass(frozen=True)
class Scenes:
    """A batch of single-target scenes: ``state`` (a :class:`core.SimState` with a
    leading axis of scenes, one target slot each) and their geometry as numpy."""

    params: SimParams
    state: core.SimState
    distance: np.ndarray
    alpha: np.ndarray
    bearing: np.ndarray
    target_class: np.ndarray
    seed: int

    @property
    def size(self) -> int:
        return int(self.distance.shape[0])

    @property
    def distance_range(self) -> tuple[float, float]:
        return distance_range(self.params)


def scene_params(params: SimParams) -> SimParams:
    """``params`` for single-target scenes: one target slot, no walls."""
    return params.replace(max_targets=1, min_targets=1, num_walls=0)


def distance_range(params: SimParams) -> tuple[float, float]:
    """The scenes' distances: from ``target_radius`` to 0.98 of the largest distance
    between two centres in the world (its diagonal less the margins)."""
    span = params.hi - params.lo
    return float(params.target_radius), float(0.98 * span * math.sqrt(2.0))


def draw_scenes(params: SimParams, n: int, seed: int) -> Scenes:
    """``n`` single-target scenes from ``seed`` (module docstring). The robot's
    position is drawn among those where the target also fits: for a distance d
    beyond the world's width the direction is drawn only from the arcs where
    ``|d cos| `` and ``|d sin|`` both fit, so every draw is kept."""
    if n < 1:
        raise ValueError(f"scenes: need at least 1, got {n}")
    p = scene_params(params)
    rng = np.random.default_rng(seed)
    lo, hi = p.lo, p.hi
    d_lo, d_hi = distance_range(p)
    if d_hi <= d_lo:
        raise ValueError(f"calibration: world_size {p.world_size:g} leaves no distances beyond "
                         f"target_radius {p.target_radius:g} to measure")
    d = rng.uniform(d_lo, d_hi, n)
    r = np.minimum(1.0, (hi - lo) / d)
    theta = rng.uniform(np.arccos(r), np.arcsin(r)) + rng.integers(0, 4, n) * (np.pi / 2)
    dx, dy = d * np.cos(theta), d * np.sin(theta)
    rx = rng.uniform(np.maximum(lo, lo - dx), np.minimum(hi, hi - dx))
    ry = rng.uniform(np.maximum(lo, lo - dy), np.minimum(hi, hi - dy))
    bearing = rng.uniform(-0.45 * p.fov, 0.45 * p.fov, n)
    alpha = rng.uniform(0.0, 180.0, n)
    side = rng.choice([-1.0, 1.0], n)
    cls = rng.integers(0, p.num_classes, n)
    theta_deg = np.degrees(theta)
    heading = np.mod(theta_deg - bearing, 360.0)
    facing = np.mod(theta_deg + 180.0 + side * alpha, 360.0)
    target = np.stack([rx + dx, ry + dy], -1)[:, None, :]

    def one(rp, rh, tp, th, tc):
        return core.make_state(p, robot_pos=rp, robot_heading=rh, target_pos=tp,
                               target_heading=th, target_class=tc)

    f32 = np.float32
    state = jax.jit(jax.vmap(one))(
        jnp.asarray(np.stack([rx, ry], -1), f32), jnp.asarray(heading, f32),
        jnp.asarray(target, f32), jnp.asarray(facing[:, None], f32),
        jnp.asarray(cls[:, None], jnp.int32))
    # the geometry the core computes (float32) is what a detector sees; keep that
    g = jax.jit(jax.vmap(lambda s: core.geometry(s, p)))(state)
    return Scenes(p, state, np.asarray(g.distance[:, 0], float), np.asarray(g.alpha[:, 0], float),
                  np.asarray(g.bearing_error[:, 0], float), cls.astype(np.int64), int(seed))


@functools.lru_cache(maxsize=8)
def _measure_fn(params: SimParams, chunk: int):
    """One jitted program: every scene's detection, ``chunk`` scenes at a time."""
    det = detectors.detector_of(params)
    n_draws = det.num_draws(params)
    n = params.num_classes

    def one(args):
        key, state = args
        u = core.bits_to_uniform(jax.random.bits(key, (n_draws,), jnp.uint32))
        g = core.geometry(state, params)
        probs, _, observed = det.detect_observed(u, state, g, params)
        p, cls = probs[0], state.target_class[0]
        is_true = jnp.arange(n) == cls
        return {"p_true": p[cls], "observed": observed[0], "in_view": g.in_fov[0],
                "false_mass": jnp.sum(jnp.where(is_true, 0.0, p)),
                "top_false": jnp.max(jnp.where(is_true, -jnp.inf, p)),
                "entropy": core.entropy(p, n)}

    return jax.jit(lambda keys, state: jax.lax.map(one, (keys, state), batch_size=chunk))


def measure(scenes: Scenes, detector: str, seed: int, overrides: dict[str, Any] | None = None,
            chunk: int = CHUNK) -> dict[str, np.ndarray]:
    """Per-scene outputs of ``detector`` (a registered name) on ``scenes``, with
    ``overrides`` (SimParams fields) on top of the scenes' params: ``p_true`` (the
    probability vector's entry for the true class), ``observed`` (``detect_observed``'s
    flag), ``in_view``, ``false_mass`` (the other classes' sum), ``top_false`` (the
    largest other class) and ``entropy``. The detector's uniforms come from ``seed``
    (one key per scene), so two detectors with as many draws see the same ones;
    ``chunk`` scenes are detected at once (a vmap)."""
    params = scenes.params.replace(detector=detector, **(overrides or {}))
    n = scenes.size
    size = min(chunk, n)
    # padded (by wrapping round) to whole chunks: one program, not a second one for the rest
    idx = np.arange(-(-n // size) * size) % n
    keys = jax.random.split(jax.random.PRNGKey(seed), n)[idx]
    state = jax.tree.map(lambda a: a[idx], scenes.state)
    out = _measure_fn(params, size)(keys, state)
    res = {k: np.asarray(v)[:n] for k, v in out.items()}
    if not res["in_view"].all():  # the scenes put every target in view; a bug if not
        raise AssertionError(f"{int((~res['in_view']).sum())} scenes without the target in view")
    return res


# ---------------------------------------------------------------------------
# binning
# ---------------------------------------------------------------------------
def edges(scenes: Scenes, distance_bins: int = DISTANCE_BINS,
          angle_bins: int = ANGLE_BINS) -> tuple[np.ndarray, np.ndarray]:
    d_lo, d_hi = scenes.distance_range
    return np.linspace(d_lo, d_hi, distance_bins + 1), np.linspace(0.0, 180.0, angle_bins + 1)


def bin_index(values: np.ndarray, bin_edges: np.ndarray) -> np.ndarray:
    """0 .. len(bin_edges) - 2 for every value (the last edge belongs to the last bin)."""
    return np.clip(np.searchsorted(bin_edges, values, side="right") - 1, 0, len(bin_edges) - 2)


def _stats(idx: np.ndarray, k: int, m: dict[str, np.ndarray]) -> dict[str, list]:
    """Per-bin statistics of a measurement ``m`` for bin labels ``idx`` in 0..k-1;
    confidences, masses and entropies over the scenes with a detection."""
    obs = m["observed"].astype(bool)
    count = np.bincount(idx, minlength=k)
    n_obs = np.bincount(idx[obs], minlength=k)

    def mean(x):
        s = np.bincount(idx[obs], weights=x[obs], minlength=k)
        return np.where(n_obs > 0, s / np.maximum(n_obs, 1), np.nan)

    conf_mean = mean(m["p_true"])
    sq = np.bincount(idx[obs], weights=(m["p_true"][obs] - conf_mean[idx[obs]]) ** 2, minlength=k)
    conf_std = np.where(n_obs > 1, np.sqrt(sq / np.maximum(n_obs - 1, 1)), np.nan)
    return {"count": count.tolist(), "detected": n_obs.tolist(),
            "detection_rate": np.where(count > 0, n_obs / np.maximum(count, 1), np.nan).tolist(),
            "conf_mean": conf_mean.tolist(), "conf_std": conf_std.tolist(),
            "false_mass": mean(m["false_mass"]).tolist(),
            "top_false": mean(m["top_false"]).tolist(),
            "entropy": mean(m["entropy"]).tolist()}


def tables(scenes: Scenes, m: dict[str, np.ndarray], bin_edges: tuple[np.ndarray, np.ndarray]
           ) -> dict[str, Any]:
    """A measurement binned: ``by_distance``, ``by_angle``, ``by_both`` (distance-major,
    ``distance_bins * angle_bins`` entries) and ``by_class``, plus ``overall``."""
    de, ae = bin_edges
    di, ai = bin_index(scenes.distance, de), bin_index(scenes.alpha, ae)
    na = len(ae) - 1
    zero = np.zeros(scenes.size, np.int64)
    return {"by_distance": _stats(di, len(de) - 1, m), "by_angle": _stats(ai, na, m),
            "by_both": _stats(di * na + ai, (len(de) - 1) * na, m),
            "by_class": _stats(scenes.target_class, scenes.params.num_classes, m),
            "overall": {k: v[0] for k, v in _stats(zero, 1, m).items()}}


# ---------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------
def clipped_moments(mu: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """``E[X]`` and ``E[X^2]`` of ``X = clip(mu + sigma Z, 0, 1)``, Z standard normal:
    the formula detector's confidence, whose noise is clipped (the mass beyond 0 and 1
    sits on 0 and 1). With ``a = -mu / sigma``, ``b = (1 - mu) / sigma``:
    ``E[X] = mu (Phi(b) - Phi(a)) + sigma (phi(a) - phi(b)) + 1 - Phi(b)`` and
    ``E[X^2] = (mu^2 + sigma^2)(Phi(b) - Phi(a)) + 2 mu sigma (phi(a) - phi(b))
    + sigma^2 (a phi(a) - b phi(b)) + 1 - Phi(b)``."""
    s = max(float(sigma), 1e-9)
    a, b = -mu / s, (1.0 - mu) / s
    pa, pb = ndtr(a), ndtr(b)
    fa, fb = np.exp(-0.5 * a * a) / math.sqrt(2 * math.pi), np.exp(-0.5 * b * b) / math.sqrt(
        2 * math.pi)
    mass = pb - pa
    m1 = mu * mass + s * (fa - fb) + (1.0 - pb)
    m2 = (mu * mu + s * s) * mass + 2 * mu * s * (fa - fb) + s * s * (a * fa - b * fb) + (1.0 - pb)
    return m1, m2


@dataclasses.dataclass(frozen=True)
class Fit:
    """The fitted fields (``values``, SimParams names), the distance share
    ``w = distance_weight / (distance_weight + orientation_weight)`` that was fitted,
    approximate standard errors (``se``: share, falloff, noise), the root mean square
    residual and the number of bins used."""

    values: dict[str, float]
    share: float
    se: dict[str, float]
    rms: float
    bins: int
    scenes: int


def fit_formula(scenes: Scenes, m: dict[str, np.ndarray], bin_edges: tuple[np.ndarray,
                np.ndarray], start: SimParams | None = None) -> Fit:
    """Least squares of the formula to the (distance x angle) bins' mean and spread
    (sample standard deviation) of the true class's confidence, over the scenes
    with a detection.

    The model of a bin is exact for the scenes in it, with no bin-centre
    approximation: its mean is the mean over the bin's scenes of the clipped
    confidence's expectation at each scene's own distance and angle
    (:func:`clipped_moments`), and its variance the mean second moment less the
    squared mean (the noise's spread, clipped, plus the formula's own variation
    across the bin). A bin's two residuals are weighted by ``sqrt(n_bin / n_mean)``,
    so that every scene counts alike and the residuals have about equal variance
    (``sigma^2 / n_mean`` for a mean, half that for a spread), which is what makes
    ``s^2 (J^T J)^-1`` an estimate of the fit's covariance (``Fit.se``).
    The fit starts from ``start``'s values (default: the thesis's, SimParams'
    defaults, whatever the scenes' params say). Only the weights' ratio matters:
    their sum is kept at ``start``'s (by default 4 + 1 = 5, the thesis's), and the
    share of the distance term is fitted in [0, 1]."""
    start = start or SimParams()
    obs = m["observed"].astype(bool)
    de, ae = bin_edges
    na = len(ae) - 1
    k = (len(de) - 1) * na
    idx = (bin_index(scenes.distance, de) * na + bin_index(scenes.alpha, ae))[obs]
    d, alpha, y = scenes.distance[obs], scenes.alpha[obs], m["p_true"][obs].astype(float)
    n = np.bincount(idx, minlength=k)
    use = n >= 3
    if use.sum() < 4:
        raise ValueError(f"calibration: only {int(use.sum())} bins hold 3 or more detections; "
                         "draw more scenes")
    nn = np.maximum(n, 1)
    y_mean = np.bincount(idx, weights=y, minlength=k) / nn
    y_var = np.bincount(idx, weights=(y - y_mean[idx]) ** 2, minlength=k) / np.maximum(n - 1, 1)
    y_std = np.sqrt(y_var)
    wts = np.sqrt(n / n[use].mean())[use]
    diag = scenes.params.diagonal

    def model(x):
        w, fall, sig = x
        mu = w * np.exp(-fall * d / diag) + (1.0 - w) * (1.0 - alpha / 180.0)
        m1, m2 = clipped_moments(mu, sig)
        pm = np.bincount(idx, weights=m1, minlength=k) / nn
        pv = np.bincount(idx, weights=m2, minlength=k) / nn - pm**2
        return pm, np.sqrt(np.maximum(pv, 0.0))

    def resid(x):
        pm, ps = model(x)
        return np.concatenate([wts * (y_mean - pm)[use], wts * (y_std - ps)[use]])

    wsum = start.distance_weight + start.orientation_weight
    x0 = np.clip([start.distance_weight / wsum, start.distance_falloff,
                  max(start.noise_std, 0.02)], LOWER, UPPER)
    res = least_squares(resid, x0, bounds=(LOWER, UPPER), x_scale=[0.1, 1.0, 0.05])
    dof = max(res.fun.size - 3, 1)
    s2 = float(res.fun @ res.fun) / dof
    cov = np.linalg.pinv(res.jac.T @ res.jac) * s2
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    w, fall, sig = (float(v) for v in res.x)
    values = {"distance_weight": w * wsum, "orientation_weight": (1.0 - w) * wsum,
              "distance_falloff": fall, "noise_std": sig}
    return Fit(values, w, {"share": float(se[0]), "distance_falloff": float(se[1]),
                           "noise_std": float(se[2])},
               math.sqrt(float(res.fun @ res.fun) / res.fun.size), int(use.sum()), int(obs.sum()))


# ---------------------------------------------------------------------------
# everything together
# ---------------------------------------------------------------------------
def thesis_fields() -> dict[str, float]:
    """The thesis's values of the fitted fields (SimParams' defaults)."""
    default = SimParams()
    return {f: float(getattr(default, f)) for f in FIELDS}


def calibrate(params: SimParams, scenes: int = DEFAULT_SCENES, seed: int = 0,
              distance_bins: int = DISTANCE_BINS, angle_bins: int = ANGLE_BINS) -> dict[str, Any]:
    """Measure ``params.detector`` on ``scenes`` single-target scenes from ``seed``,
    fit the formula, and run the thesis's formula and the fitted one on the same
    scenes and uniforms. Returns a JSON-ready report: ``fit`` (the fitted fields,
    share, standard errors, rms), ``tables`` (``measured``, ``thesis``, ``fitted``,
    each :func:`tables`), ``edges`` and ``scenes``/``seed``/``detector``."""
    if scenes < 1:
        raise ValueError(f"--scenes must be at least 1, got {scenes}")
    sc = draw_scenes(params, scenes, seed)
    be = edges(sc, distance_bins, angle_bins)
    measured = measure(sc, params.detector, seed)
    fit = fit_formula(sc, measured, be)
    thesis = measure(sc, "formula", seed, thesis_fields())
    fitted = measure(sc, "formula", seed, fit.values)
    return {"detector": params.detector, "scenes": scenes, "seed": seed,
            "edges": {"distance": be[0].tolist(), "angle": be[1].tolist()},
            "fit": {"values": fit.values, "distance_share": fit.share, "se": fit.se,
                    "rms": fit.rms, "bins": fit.bins, "detections": fit.scenes,
                    "thesis": thesis_fields()},
            "tables": {"measured": tables(sc, measured, be), "thesis": tables(sc, thesis, be),
                       "fitted": tables(sc, fitted, be)}}
