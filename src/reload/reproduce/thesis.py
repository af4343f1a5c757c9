"""The thesis's Chapter 5 as data: its published numbers, the training runs it
reports, the budgets of a full and a quick reproduction, and the baselines."""

from __future__ import annotations

import sys

# The thesis's numbers (docs/semantics.md section 8).
THESIS = {
    "sac": {"mean": 849.21, "std": 643.68, "pct_max": 51.26},
    "handcrafted": {"mean": 906.98, "std": 637.06, "pct_max": 54.75},
    "random": {"mean": 580.21, "std": 568.24, "pct_max": 35.02},
    "best_training": {"sac": 880.0, "ppo": 440.0, "dqn": 270.0},
    "sac_share": [1.0, 0.5, 0.16, 0.12, 0.08],
}

#: the thesis's own learned policy (its SAC, "ReLOaD"), a :data:`TRAIN_RUNS` name: the
#: run the comparison with the thesis reads first
THESIS_RUN = "sac"
#: the thesis's observation ablation (fig. 5.9): the same algorithm trained on
#: relative and on absolute target positions, two :data:`TRAIN_RUNS` names
ABLATION_RUNS = ("sac", "sac-absolute")

TRAIN_RUNS = {  # stage suffix -> (algo, observation)
    "sac": ("sac", "relative"),
    "ppo": ("ppo", "relative"),
    "dqn": ("dqn", "relative"),
    "sac-absolute": ("sac", "absolute"),
}

# Timesteps per seed. Full: sized for the 60-minute budget with 3 seeds each;
# quick: the same code path in a few minutes.
FULL = {"timesteps": {"sac": 2_000_000, "ppo": 10_000_000, "dqn": 300_000,
                      "sac-absolute": 500_000},
        "episodes": 1000, "eval_seed": 0, "record_paths": 16}
QUICK = {"timesteps": {"sac": 3_000, "ppo": 30_000, "dqn": 10_000, "sac-absolute": 3_000},
         "episodes": 100, "eval_seed": 0, "record_paths": 16}
BASELINES = ["random", "handcrafted", "planner", "oracle", "pretrained"]


def available_baselines() -> list[str]:
    """The :data:`BASELINES` this installation can build (a shipped policy this
    version refuses is left out, with a line on stderr)."""
    from reload.ckpt import CheckpointError
    from reload.policies import get_policy

    names = []
    for b in BASELINES:
        try:
            get_policy(b)
            names.append(b)
        except (ImportError, AttributeError):
            continue
        except CheckpointError as e:  # a shipped policy this version refuses: say so, go on
            print(f"eval-baselines: leaving out {b!r}: {e}", file=sys.stderr)
    return names
