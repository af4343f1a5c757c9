"""The thesis's metrics (docs/semantics.md sections 4 and 7) and the statistics beyond it.

* return: mean and standard deviation;
* % of max available: mean return / mean of 10 * (1 - 0.1717) * B (a ratio of
  means, as the thesis computes it);
* the same per number of targets (fig. 5.5);
* fraction of the episode each target spent in view, obs_count / B (fig. 5.6);
* each target's share of all observations of its episode (fig. 5.7);
* 95% bootstrap confidence intervals of the mean, of % of max and of the
  interquartile mean (IQM), as the rliable paper recommends (scipy's
  ``stats.bootstrap``, percentile method, seeded so reports are reproducible);
* a paired comparison of two policies over the same episodes.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from reload.evaluate.harness import EpisodeResults

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def _ci(data: tuple[np.ndarray, ...], statistic, paired: bool = False) -> tuple[float, float]:
    if len(data[0]) < 2:
        v = float(statistic(*data))
        return v, v
    res = stats.bootstrap(data, statistic, n_resamples=BOOTSTRAP_RESAMPLES, paired=paired,
                          vectorized=True, confidence_level=0.95, method="percentile",
                          random_state=np.random.default_rng(BOOTSTRAP_SEED))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _mean(x, axis=-1):
    return np.mean(x, axis=axis)


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% (scipy's trimmed mean)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def _pct(ret, mx, axis=-1):
    return 100.0 * np.mean(ret, axis=axis) / np.mean(mx, axis=axis)


def return_stats(ret: np.ndarray, max_avail: np.ndarray) -> dict[str, float]:
    """Mean, std, CI, IQM and % of max available of a set of episode returns."""
    ret = np.asarray(ret, np.float64)
    mx = np.asarray(max_avail, np.float64)
    if len(ret) == 0:
        return {"episodes": 0}
    lo, hi = _ci((ret,), _mean)
    iqm_lo, iqm_hi = _ci((ret,), iqm)
    p_lo, p_hi = _ci((ret, mx), _pct, paired=True)
    return {
        "episodes": int(len(ret)),
        "mean": float(ret.mean()),
        "std": float(ret.std()),
        "ci95": [lo, hi],
        "iqm": float(iqm(ret)),
        "iqm_ci95": [iqm_lo, iqm_hi],
        "mean_max_available": float(mx.mean()),
        "pct_max": float(_pct(ret, mx)),
        "pct_max_ci95": [p_lo, p_hi],
    }


def valid_slots(r: EpisodeResults) -> np.ndarray:
    """(E, T) bool: the target slots in use in each episode."""
    return np.arange(r.obs_count.shape[1])[None, :] < r.num_targets[:, None]


def in_view_fraction(r: EpisodeResults) -> np.ndarray:
    """(E, T) fraction of the episode each target was in view (NaN in unused slots)."""
    frac = r.obs_count / r.budget[:, None]
    return np.where(valid_slots(r), frac, np.nan)


def observation_share(r: EpisodeResults) -> np.ndarray:
    """(E, T) each target's share of its episode's observations (NaN in unused slots
    and in episodes without any observation)."""
    total = r.obs_count.sum(axis=1, keepdims=True)
    share = np.where(total > 0, r.obs_count / np.maximum(total, 1), np.nan)
    return np.where(valid_slots(r), share, np.nan)


def quartiles(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"n": 0}
    q1, q2, q3 = np.percentile(x, [25, 50, 75])
    return {"n": int(len(x)), "mean": float(x.mean()), "q1": float(q1), "median": float(q2),
            "q3": float(q3), "min": float(x.min()), "max": float(x.max())}


def summarize(r: EpisodeResults) -> dict:
    """Every metric of one policy's results, as a JSON-ready dict."""
    out = {"policy": r.policy, "seed": r.seed, **return_stats(r.episode_return, r.max_available)}
    frac, share = in_view_fraction(r), observation_share(r)
    by_m = {}
    for m in range(1, r.params.max_targets + 1):
        sel = r.num_targets == m
        if not np.any(sel):
            continue
        by_m[str(m)] = {
            **return_stats(r.episode_return[sel], r.max_available[sel]),
            "in_view_fraction": quartiles(frac[sel]),
            "observation_share": quartiles(share[sel]),
        }
    out["by_num_targets"] = by_m
    out["in_view_fraction"] = quartiles(frac)
    out["observation_share"] = quartiles(share)
    return out


def paired_comparison(a: EpisodeResults, b: EpisodeResults) -> dict:
    """Compare two policies over the same episodes: the difference of returns,
    its 95% bootstrap CI, the fraction of episodes where ``a`` wins, and a
    Wilcoxon signed-rank test."""
    if (a.seed != b.seed or a.num_episodes != b.num_episodes
            or not np.array_equal(a.budget, b.budget)
            or not np.array_equal(a.num_targets, b.num_targets)):
        raise ValueError(
            f"paired_comparison: {a.policy!r} and {b.policy!r} were not evaluated on the same "
            f"episodes (seeds {a.seed} vs {b.seed}, {a.num_episodes} vs {b.num_episodes} "
            "episodes); evaluate both with the same --seed, --episodes and env options"
        )
    d = a.episode_return - b.episode_return
    lo, hi = _ci((d,), _mean)
    nonzero = d[d != 0]
    p = float(stats.wilcoxon(nonzero).pvalue) if len(nonzero) >= 10 else float("nan")
    return {
        "a": a.policy, "b": b.policy, "episodes": int(len(d)),
        "mean_difference": float(d.mean()), "ci95": [lo, hi],
        "a_wins": float(np.mean(d > 0)), "ties": float(np.mean(d == 0)),
        "wilcoxon_p": p,
        "pct_max_difference": float(_pct(a.episode_return, a.max_available)
                                    - _pct(b.episode_return, b.max_available)),
    }
