"""Write tests/data/behaviour-baseline.json: what the code of one commit gives for a
few seeded episodes of every built-in policy, the shipped checkpoint, both
Gymnasium fronts and the training evaluator. tests/test_behaviour.py compares the
current code with it, exactly: a refactor must not change a single return.

    python tests/data/make_behaviour_baseline.py   # only when behaviour is *meant* to change

The file records the commit it was made at. Float values are stored as the
exact decimal of their float32 (repr of the float64 conversion)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import gymnasium as gym
import jax
import numpy as np

import reload.envs  # noqa: F401

EPISODES = 6
POLICIES = ["random", "handcrafted", "planner", "oracle", "pretrained"]
# "pretrained" is the policy reload 0.2 shipped, kept here so that the baseline
# stays the same network when a newer policy is shipped
PRETRAINED = Path(__file__).with_name("ppo-mlp-0.2.ckpt")


def _policy(name: str):
    from reload.policies import get_policy

    if name != "pretrained":
        return name
    pol = get_policy(str(PRETRAINED))
    pol.name = "pretrained"
    return pol


def harness_part() -> dict:
    from reload.evaluate import evaluate
    from reload.sim.params import SimParams

    out = {}
    for env, params in (("default", SimParams()), ("discrete", SimParams(action="discrete")),
                        ("absolute", SimParams(observation="absolute"))):
        for name in POLICIES:
            if env != "default" and name in ("pretrained", "oracle"):
                continue
            r = evaluate(_policy(name), EPISODES, seed=3, params=params, batch_size=EPISODES)
            out[f"{env}/{name}"] = {
                "return": [float(x) for x in r.episode_return],
                "obs_count": r.obs_count.tolist(),
                "final_entropy": [[float(x) for x in row] for row in r.final_entropy],
                "num_targets": r.num_targets.tolist(), "budget": r.budget.tolist(),
            }
    return out


def gym_part() -> dict:
    out = {}
    for env_id in ("reload/SimpleSim-v0", "reload/SimpleSimDiscrete-v0",
                   "reload/SimpleSimAbsolute-v0"):
        env = gym.make(env_id)
        env.action_space.seed(11)
        obs, _ = env.reset(seed=5)
        rewards, obs_sum = [], float(np.asarray(obs, np.float64).sum())
        for _ in range(60):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            rewards.append(float(r))
            obs_sum += float(np.asarray(obs, np.float64).sum())
        out[env_id] = {"rewards": rewards, "obs_sum": obs_sum}
        venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        venv.action_space.seed(12)
        venv.reset(seed=9)
        vr = []
        for _ in range(40):
            _, r, _, _, _ = venv.step(venv.action_space.sample())
            vr.append([float(x) for x in r])
        out[env_id + "/vector"] = {"rewards": vr}
    return out


def evaluator_part() -> dict:
    from reload.train.run import make_evaluator

    pol = _policy("pretrained")
    cfg = dict(pol.meta["config"])
    cfg["train"] = dict(cfg["train"], eval_episodes=4)
    fn = jax.jit(make_evaluator(pol.meta["algo"], cfg, pol.sim))
    return {"pretrained": [float(x) for x in np.asarray(fn(pol.net))]}


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()
    data = {"commit": commit, "episodes": EPISODES, "harness_seed": 3,
            "harness": harness_part(), "gym": gym_part(), "evaluator": evaluator_part()}
    dest = Path(__file__).with_name("behaviour-baseline.json")
    dest.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {dest} (commit {commit})")


if __name__ == "__main__":
    main()
