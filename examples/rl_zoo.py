"""Train and replay PPO on reload's env with the RL Zoo (rl_zoo3), from a custom
hyperparameter file (examples/rl_zoo_ppo.yml).

    pip install -e ".[zoo]"                     # rl_zoo3 is not in reload's dev extra
    python examples/rl_zoo.py                   # 1M steps, as the yml says
    python examples/rl_zoo.py --steps 2048      # a smoke test (CI)

It runs RL Zoo's own command lines, which a user would type:

    python -m rl_zoo3.train --algo ppo --env reload/SimpleSim-v0 --gym-packages reload \\
        --conf-file examples/rl_zoo_ppo.yml -f LOGS --num-threads 1 --vec-env dummy
    python -m rl_zoo3.enjoy --algo ppo --env reload/SimpleSim-v0 --gym-packages reload \\
        -f LOGS -n 400 --no-render

``--gym-packages reload`` imports reload, which registers its ids; ``--num-threads 1``
keeps torch from fighting JAX for the cores; ``--vec-env dummy`` keeps the envs in
one process (RL Zoo's ``subproc`` uses forkserver workers, which also work).
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ENV_ID = "reload/SimpleSim-v0"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None,
                    help="training steps (default: the yml's n_timesteps)")
    ap.add_argument("--enjoy-steps", type=int, default=400, help="replay steps")
    ap.add_argument("--logs", type=Path, default=None, help="RL Zoo log folder (default: "
                    "a temporary one)")
    args = ap.parse_args()
    if importlib.util.find_spec("rl_zoo3") is None:
        print("rl_zoo3 is not installed: pip install -e '.[zoo]' (or pip install rl_zoo3)",
              file=sys.stderr)
        return 2

    with tempfile.TemporaryDirectory() as tmp:
        logs = str(args.logs or tmp)
        common = ["--algo", "ppo", "--env", ENV_ID, "--gym-packages", "reload", "-f", logs]
        train = [sys.executable, "-m", "rl_zoo3.train", *common,
                 "--conf-file", str(HERE / "rl_zoo_ppo.yml"), "--num-threads", "1",
                 "--vec-env", "dummy", "--eval-freq", "-1", "--seed", "0"]
        if args.steps is not None:
            train += ["-n", str(args.steps)]
        subprocess.run(train, check=True)
        enjoy = [sys.executable, "-m", "rl_zoo3.enjoy", *common, "--num-threads", "1",
                 "-n", str(args.enjoy_steps), "--no-render", "--exp-id", "0"]
        subprocess.run(enjoy, check=True)
    print(f"RL Zoo trained and replayed PPO on {ENV_ID}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
