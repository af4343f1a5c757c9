"""docs/figures/walls-paths.png: one world with 4 walls (episode E of seed 0, by default
the one of the first 12 where the rule around walls gains most), the paths of the
thesis's hand-crafted rule alone, the hand-crafted policy with its rule around walls,
and the planner. From the repository root: PYTHONPATH=src python
docs/figures/make_walls_paths.py [E]"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from reload.evaluate.harness import evaluate
from reload.policies.handcrafted import HandcraftedPolicy
from reload.policies.planner import PlannerPolicy
from reload.sim import core
from reload.sim.params import SimParams
from reload.sim.rollout import episode_keys


class Thesis(HandcraftedPolicy):
    name = "hand-crafted, thesis's rule alone"

    def params_override(self, params):
        return params


K = 12
p = SimParams(num_walls=4)
pols = [Thesis(), HandcraftedPolicy(), PlannerPolicy()]
labels = ["hand-crafted, thesis's rule alone", "hand-crafted, round walls", "planner"]
res = [evaluate(pol, K, 0, p, record_paths=K) for pol in pols]
gap = res[1].episode_return - res[0].episode_return
e = int(sys.argv[1]) if len(sys.argv) > 1 else int(np.argmax(gap))
env_k, _ = episode_keys(0, e, 1)
_, _, s = core.reset_stream(env_k[0], p)
fig, ax = plt.subplots(figsize=(6, 6))
for w in np.asarray(s.walls):
    ax.add_patch(Rectangle((w[0], w[1]), w[2] - w[0], w[3] - w[1], color="0.35"))
m = int(s.num_targets)
tp = np.asarray(s.target_pos)[:m]
ax.scatter(tp[:, 0], tp[:, 1], s=250, marker="o", facecolors="none", edgecolors="k", lw=1.5,
           label="targets")
b = int(s.initial_budget)
for r, lab, c in zip(res, labels, ["tab:red", "tab:blue", "tab:green"], strict=True):
    path = r.paths[e][: b + 1]
    pct = 100 * r.episode_return[e] / r.max_available[e]
    ax.plot(path[:, 0], path[:, 1], color=c, lw=1.6, label=f"{lab} ({pct:.0f}% of max)")
ax.plot(*np.asarray(s.robot_pos), "k^", ms=9, label="start")
ax.set_xlim(0, 500)
ax.set_ylim(0, 500)
ax.set_aspect("equal")
ax.set_title(f"4 walls, episode {e} of seed 0 (M = {m}, B = {b})")
ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), fontsize=8, ncol=1)
fig.tight_layout()
fig.savefig("docs/figures/walls-paths.png", dpi=110)
print("episode", e, [float(r.episode_return[e]) for r in res])
