"""Progress that moves (issue 32): a rich bar on a terminal that redraws itself while a
long call runs, plain lines through a pipe, and the same results either way."""

from __future__ import annotations

import io
import os
import pty
import select
import subprocess
import sys
import time

import pytest

from reload.progress import ProgressBar


def test_the_bar_on_a_terminal_moves_without_updates_and_shows_rate_and_eta():
    out = io.StringIO()
    bar = ProgressBar("evaluate planner", 200, "ep", file=out, terminal=True)
    time.sleep(1.0)
    first = out.getvalue()
    time.sleep(2.0)  # nothing done: a compilation or a long batch
    assert len(out.getvalue()) > len(first)  # redrawn: the spinner and the time moved
    assert "compiling" in out.getvalue() and "\x1b[" in out.getvalue()
    bar.update(100, "running", rate=50.0)
    time.sleep(0.6)
    bar.close()
    text = out.getvalue()
    assert "100/200" in text and "50.0 ep/s" in text and "ETA" in text
    assert "━" in text and "done" not in text  # closed before the end: not "done"


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    bar = ProgressBar("train ppo", 1000, "steps", file=out, terminal=False, every=3600)
    bar.update(10, "running")  # a new status: a line
    bar.update(20)  # within `every`: no line
    bar.tick()
    bar.update(1000)  # the end: a line
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\x1b" not in out.getvalue()
    assert [ln.split(":")[1].split()[0] for ln in lines] == ["0/1,000", "10/1,000",
                                                             "1,000/1,000", "1,000/1,000"]
    assert "compiling" in lines[0] and "ETA" in lines[1] and " done, " in lines[-1]


def _evaluate(args, tmp_path, stderr):
    return subprocess.Popen([sys.executable, "-m", "reload", "evaluate", "-p", "handcrafted",
                             "--episodes", "12", "--seed", "4", *args], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=stderr,
                            env=dict(os.environ, COLUMNS="120"))


def test_evaluate_through_a_pipe_and_a_terminal_same_episodes(tmp_path):
    piped = _evaluate(["--out", str(tmp_path / "piped")], tmp_path, subprocess.PIPE)
    err = piped.communicate(timeout=600)[1].decode()
    assert piped.returncode == 0, err
    assert "\x1b" not in err
    assert "evaluate handcrafted: 12/12 ep (100%) done" in err, err

    master, slave = pty.openpty()
    tty = _evaluate(["--out", str(tmp_path / "tty")], tmp_path, slave)
    os.close(slave)
    seen = b""
    while True:
        ready, _, _ = select.select([master], [], [], 600)
        try:
            chunk = os.read(master, 4096) if ready else b""
        except OSError:  # the child closed the terminal
            chunk = b""
        if not chunk:
            break
        seen += chunk
    os.close(master)
    assert tty.wait(timeout=60) == 0, seen[-2000:]
    text = seen.decode(errors="replace")
    assert "\x1b[" in text and "━" in text and "12/12" in text and "ETA" in text

    quiet = _evaluate(["--quiet", "--out", str(tmp_path / "quiet")], tmp_path, subprocess.PIPE)
    assert quiet.wait(timeout=600) == 0
    files = [tmp_path / d / "handcrafted" / "episodes.csv" for d in ("piped", "tty", "quiet")]
    assert files[0].read_bytes() == files[1].read_bytes() == files[2].read_bytes()


def test_reproduce_shows_a_bar_over_its_stages_and_plain_lines_off_a_terminal(tmp_path, capsys):
    from reload.reproduce.pipeline import Pipeline, Stage

    def slow(tmp, deps, work):
        time.sleep(1.5)  # past the heartbeat's period: the bar is ticked meanwhile
        return {}

    stages = [Stage("a", {"n": 1}, [], slow), Stage("b", {"n": 2}, ["a"], lambda t, d, w: {})]
    Pipeline(tmp_path, stages, log=lambda s: None, progress=True).run()
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "\x1b" not in err
    assert lines[0].startswith("reproduce: 0/2 stages (0%) starting")
    assert any(ln.startswith("reproduce: 0/2 stages (0%) a,") for ln in lines)
    assert any(ln.startswith("reproduce: 1/2 stages (50%) b,") for ln in lines)
    assert lines[-1].startswith("reproduce: 2/2 stages (100%) done")
    # a second run skips both stages, and says so on the bar too
    Pipeline(tmp_path, stages, log=lambda s: None, progress=True).run()
    assert capsys.readouterr().err.splitlines()[-1].startswith("reproduce: 2/2 stages")
    Pipeline(tmp_path / "quiet", stages, log=lambda s: None).run()
    assert capsys.readouterr().err == ""


def test_detector_train_shows_a_bar_over_its_steps(tmp_path, capsys):
    from reload.sim.learned import load_weights
    from reload.train.detector import train_detector

    out = tmp_path / "det.msgpack"
    train_detector(out, steps=3, batch=4, eval_size=100, features=(4,), hidden=8)
    err = capsys.readouterr().err
    bar = [ln for ln in err.splitlines() if ln.startswith("detector train: ")]
    assert bar[0].startswith("detector train: 0/3 steps (0%) compiling")
    assert bar[-1].startswith("detector train: 3/3 steps (100%) done")
    assert "[detector] step 3/3" in err and "\x1b" not in err
    load_weights(out)  # and the weights it wrote load


def test_sweep_bar_moves_with_each_trials_reported_steps():
    pytest.importorskip("ray.tune", reason="the sweep needs Ray Tune: pip install '.[sweep]'")
    from types import SimpleNamespace

    from reload.train.sweep.tune import _Lines

    out, said = io.StringIO(), []
    bar = ProgressBar("sweep", 2 * 2048, "steps", file=out, terminal=False, every=3600)
    cb = _Lines(said.append, bar, 2048)
    a, b = (SimpleNamespace(trial_id=t, last_result={"best_return": 1.0, "steps": 1024},
                            path=t) for t in "ab")
    cb.on_trial_result(0, [], a, {"steps": 1024})
    assert bar.done == 1024
    cb.on_trial_result(0, [], b, {"steps": 512})
    assert bar.done == 1536
    cb.on_trial_complete(0, [], a)  # finished (or stopped by ASHA): all its steps
    assert bar.done == 2048 + 512 and len(said) == 1 and said[0].startswith("[sweep] trial a")
    cb.on_trial_complete(0, [], b)
    bar.close()
    assert out.getvalue().splitlines()[-1].startswith("sweep: 4,096/4,096 steps (100%) done")
