"""The command line's help (issue 32): quick because it imports no JAX, whole at 80
columns, every built-in policy named."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

_PROBE = """
import sys
sys.argv = ["reload", *sys.argv[1:]]
from reload.cli import main
try:
    main()
except SystemExit:
    pass
print("HEAVY:", sorted(m for m in ("jax", "scipy", "pandas", "flax") if m in sys.modules))
"""


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["evaluate", "--help"],
                                  ["train", "--help"], ["detector", "train", "--help"]])
def test_help_and_version_import_no_jax(args):
    res = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True,
                         text=True, timeout=120, env=dict(os.environ, RELOAD_JAX_CACHE="1"))
    assert res.returncode == 0, res.stderr
    assert "HEAVY: []" in res.stdout, res.stdout[-300:]


def test_import_reload_registers_the_envs_without_jax():
    code = ("import sys, reload, gymnasium as gym\n"
            "assert 'jax' not in sys.modules\n"
            "assert 'reload/SimpleSim-v0' in gym.registry\n"
            "print(reload.SimParams().max_budget, gym.spec('reload/SimpleSim-v0')"
            ".max_episode_steps)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    budget, steps = res.stdout.split()
    assert budget == steps  # envs.DEFAULT_MAX_BUDGET is SimParams().max_budget


def _help(*args: str) -> str:
    res = subprocess.run([sys.executable, "-m", "reload", *args, "--help"],
                         capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, COLUMNS="80", TERM="dumb"))
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_help_is_whole_at_80_columns_and_names_every_policy():
    from reload.policies import policy_names

    pages = {c: _help(*c.split()) for c in ("evaluate", "record", "train", "reproduce")}
    for command, text in pages.items():
        assert "…" not in text, command  # nothing cut off
        assert "<bool>" not in text and "list[" not in text, command
        # click wraps every line to 80 but a metavar it cannot break (train's choices)
        assert max(len(line) for line in text.splitlines()) <= 80 or command == "train"
    assert "reload/configs/ALGO.yaml" in pages["train"]
    for command in ("evaluate", "record"):
        flat = " ".join(pages[command].split())
        for name in policy_names():
            assert re.search(rf"[ (]{re.escape(name)}[,)]", flat), (command, name)
