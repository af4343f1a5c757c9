"""What survives kill -9: a training run killed mid-way and resumed gives the
same evaluations as one that was never interrupted."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import yaml

from reload import ckpt
from reload.train import train

TINY_PPO = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                      "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}
TOTAL = 512 * 40  # long enough that the kill lands mid-run


def _curves(path):
    with open(path, newline="") as f:
        return {(int(r["step"]), r["seed"]): r["eval_return"] for r in csv.DictReader(f)}


def test_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY_PPO))
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "reload", "train", "--algo", "ppo", "--timesteps", str(TOTAL),
           "--seeds", "1", "--config", str(cfg), "--out", str(killed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, JAX_PLATFORMS="cpu"))
    state = killed / "state.ckpt"
    deadline = time.time() + 240
    step = 0
    try:
        while time.time() < deadline and proc.poll() is None:
            if state.is_file():
                try:
                    step = ckpt.read_file(state)[0]["step"]
                except ckpt.CheckpointError:  # being replaced right now: read again
                    step = 0
                if step >= 2048:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    # whatever the kill interrupted, the files on disk are whole
    saved = ckpt.read_file(state)[0]["step"]
    assert 2048 <= saved < TOTAL
    for f in killed.glob("**/*.ckpt"):  # every checkpoint file is whole
        ckpt.read_file(f)
    # a write the kill cut short may have left its temporary file: resuming
    # (which takes over the dead run's lock) removes it
    resumed = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=killed, resume=True,
                    progress=False)
    assert not list(killed.glob("**/.*.tmp"))
    straight = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=tmp_path / "straight",
                     progress=False)
    a, b = _curves(resumed.curves_csv), _curves(straight.curves_csv)
    assert a == b
    assert max(s for s, _ in a) == TOTAL and len(set(a.values())) > 1
