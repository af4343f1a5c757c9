"""Drive the Gymnasium env with an exported policy: onnxruntime and NumPy act, no JAX
in the policy (the robot's side). Export one first:

    reload export pretrained policy.onnx          # writes policy.onnx and policy.json
    python examples/onnx_policy.py policy.onnx --episodes 3

The env (reload/SimpleSim-v0, the simulator) is made with the options the model's
JSON names, so its observations are the ones the network reads.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import onnxruntime as ort

import reload  # noqa: F401  (registers the env ids; imports no JAX: the env does, the policy not)


class OnnxPolicy:
    """An exported reload policy: ``act(obs) -> action``; keeps a recurrent network's
    carry between steps (``reset()`` at an episode's start)."""

    def __init__(self, model: str | Path):
        self.info = json.loads(Path(model).with_suffix(".json").read_text())
        self.session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        self.hidden = int(self.info["network"].get("hidden", 0))
        self.reset()

    def reset(self) -> None:
        self.carry = np.zeros((1, self.hidden), np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        feed = {"obs": np.asarray(obs, np.float32)[None]}
        if self.info["recurrent"]:
            feed["carry_in"] = self.carry
        out = self.session.run(None, feed)
        if self.info["recurrent"]:
            self.carry = out[1]
        return out[0][0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", type=Path, help="OUT.onnx written by `reload export`")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=None,
                    help="cut each episode after this many steps (a smoke test)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    policy = OnnxPolicy(args.model)
    options = policy.info["env_options"]
    env = gym.make("reload/SimpleSim-v0", max_episode_steps=options.get("max_budget", 400),
                   **options)
    returns = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + episode)
        policy.reset()
        total, steps, done = 0.0, 0, False
        while not done and (args.max_steps is None or steps < args.max_steps):
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        print(f"episode {episode}: return {total:.1f} in {steps} steps")
    print(f"{policy.info['policy']} under onnxruntime: mean return {np.mean(returns):.1f} "
          f"over {len(returns)} episodes")


if __name__ == "__main__":
    main()
