"""Every script in examples/ runs, with small step counts (issue 18). Each runs in
its own interpreter, as a user runs it, with a timeout so a hang fails."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

SMALL = {  # script -> (arguments, a line its output must hold)
    "jax_vmap.py": (["--envs", "8"], "8 random-policy episodes: mean return"),
    "custom_policy.py": (["--episodes", "6"], "nearest_unseen - handcrafted:"),
    "sb3_train.py": (["--steps", "256", "--episodes", "4"], "sb3-ppo: mean return"),
    "rl_zoo.py": (["--steps", "2048", "--enjoy-steps", "20"],
                  "RL Zoo trained and replayed PPO on reload/SimpleSim-v0"),
}


# run by another module's test, beside what it needs
ELSEWHERE = {"onnx_policy.py": "tests/test_onnx.py (it needs an exported model)"}


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted([*SMALL, *ELSEWHERE])
    assert (EXAMPLES / "rl_zoo_ppo.yml").is_file()


@pytest.mark.parametrize("script", sorted(SMALL))
def test_example_runs(script, tmp_path):
    if script == "sb3_train.py":
        pytest.importorskip("stable_baselines3")
    if script == "rl_zoo.py" and importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl_zoo3 is not installed (not in the dev extra: pip install -e '.[zoo]' "
                    "to run examples/rl_zoo.py)")
    args, expect = SMALL[script]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    res = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600, env=env)
    assert res.returncode == 0, (res.stdout[-2000:], res.stderr[-4000:])
    assert expect in res.stdout, res.stdout[-2000:]


def test_the_rl_zoo_example_says_what_to_install_without_rl_zoo3(tmp_path):
    # a stand-in rl_zoo3 that cannot be found: the example exits 2 with the fix
    code = ("import importlib.util, runpy, sys\n"
            "real = importlib.util.find_spec\n"
            "importlib.util.find_spec = lambda n, *a: None if n == 'rl_zoo3' else real(n, *a)\n"
            f"sys.argv = [{str(EXAMPLES / 'rl_zoo.py')!r}]\n"
            f"runpy.run_path({str(EXAMPLES / 'rl_zoo.py')!r}, run_name='__main__')\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "pip install -e '.[zoo]'" in res.stderr
