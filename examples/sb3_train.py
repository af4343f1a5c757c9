"""Train stable-baselines3 on reload's Gymnasium ids, then evaluate the model on
the harness's seeded episodes beside the hand-crafted baseline.

    python examples/sb3_train.py                       # PPO, 50k steps (a few minutes)
    python examples/sb3_train.py --algo sac --steps 20000
    python examples/sb3_train.py --steps 300 --episodes 4   # a smoke test (CI)

Torch's default of one thread per core fights JAX's threads in the same process
(SAC ran 12x slower here), so the script sets one torch thread, as reload's own
sb3 backend does (``reload train --backend sb3``).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC

import reload  # noqa: F401  (registers reload/SimpleSim-v0 and the other ids)
from reload.evaluate import run_evaluation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", choices=["ppo", "sac"], default="ppo")
    ap.add_argument("--steps", type=int, default=50_000, help="training env steps")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    torch.set_num_threads(1)
    env = gym.make("reload/SimpleSim-v0")  # a TimeLimit of spec.max_episode_steps (400)
    cls = {"ppo": PPO, "sac": SAC}[args.algo]
    # PPO's rollout: a multiple of its 64-sample mini-batches, at most SB3's default 2048
    kwargs = {"n_steps": max(64, min(2048, args.steps // 64 * 64))} if args.algo == "ppo" else {
        "learning_starts": min(1000, args.steps // 2)}
    model = cls("MlpPolicy", env, seed=args.seed, verbose=0, **kwargs)
    model.learn(total_timesteps=args.steps)

    # any function obs_batch -> action_batch is a policy for the harness
    def sb3_policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return action

    sb3_policy.__name__ = f"sb3-{args.algo}"
    out = run_evaluation(["handcrafted", sb3_policy], episodes=args.episodes, seed=0)
    for name, ev in out.items():
        s = ev.summary
        print(f"{name:>12}: mean return {s['mean']:7.1f}, {s['pct_max']:5.2f}% of max "
              f"available over {s['episodes']} episodes")


if __name__ == "__main__":
    main()
