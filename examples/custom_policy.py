"""Evaluate your own policy with reload's harness: the thesis's metrics, on the
same seeded episodes as the built-in policies.

Two ways to write one:

* a NumPy function ``obs_batch -> action_batch`` (anything: a torch model, a
  rule), called between jitted simulator steps;
* a :class:`reload.policies.Policy` in pure JAX, which the harness vmaps and
  jits over every episode (much faster).

    python examples/custom_policy.py                   # 1000 episodes
    python examples/custom_policy.py --episodes 8      # a smoke test (CI)
"""

from __future__ import annotations

import argparse

import jax.numpy as jnp
import numpy as np

from reload.evaluate import paired_comparison, run_evaluation
from reload.policies import Policy, view
from reload.sim import SimParams

P = SimParams()
T = P.max_targets


def nearest_unseen(obs: np.ndarray) -> np.ndarray:
    """NumPy: turn towards the target with the highest mean entropy, drive when it
    is roughly ahead. obs rows: [budget, M, dx_1..dx_T, dy_1..dy_T, H_1..H_T]."""
    m = obs[:, 1].astype(int)
    dx, dy, h = obs[:, 2:2 + T], obs[:, 2 + T:2 + 2 * T], obs[:, 2 + 2 * T:2 + 3 * T]
    h = np.where(np.arange(T)[None, :] < m[:, None], h, -np.inf)
    i = np.argmax(h, axis=1)
    rows = np.arange(len(obs))
    bearing = np.degrees(np.arctan2(-dx[rows, i], dy[rows, i]))  # + = to the left
    w = np.clip(bearing / 20.0, -1.0, 1.0)
    v = np.where(np.abs(bearing) < 30.0, 1.0, 0.0)
    return np.stack([v, w], axis=1).astype(np.float32)


class SpiralPolicy(Policy):
    """JAX: drive forward while turning, a little less every step (no memory
    beyond the remaining budget in the observation)."""

    name = "spiral"

    def act(self, key, obs, carry, state, params):
        o = view(obs, params)  # decodes either observation format
        w = jnp.clip(o.budget / params.max_budget, 0.1, 1.0)
        return jnp.stack([jnp.float32(1.0), w]).astype(jnp.float32), carry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    out = run_evaluation(["handcrafted", nearest_unseen, SpiralPolicy()],
                         episodes=args.episodes, seed=args.seed)
    for name, ev in out.items():
        s = ev.summary
        print(f"{name:>14}: {s['mean']:7.1f} ± {s['std']:6.1f}, 95% CI "
              f"[{s['ci95'][0]:.1f}, {s['ci95'][1]:.1f}], {s['pct_max']:5.2f}% of max")
    c = paired_comparison(out["nearest_unseen"].results, out["handcrafted"].results)
    print(f"nearest_unseen - handcrafted: {c['mean_difference']:+.1f} per episode "
          f"(95% CI [{c['ci95'][0]:+.1f}, {c['ci95'][1]:+.1f}])")


if __name__ == "__main__":
    main()
