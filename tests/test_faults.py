"""Faults made to happen: a full disk (a small tmpfs, filled mid-run), kill -9, and SIGTERM /
Ctrl-C (SIGINT) during train, evaluate and reproduce. Each command stops with one
line, leaves every checkpoint and result file whole (no temporary file, no lock)
and a training run resumes to exactly the evaluations of an uninterrupted one."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
from typer.testing import CliRunner

from conftest import SmallDisks
from reload import ckpt
from reload.cli import _register_all, app
from reload.train import train

_register_all()
TINY_PPO = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                      "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}
# long enough that the fault (at step 1024 or 2048) lands mid-run, with 16 chunks to
# spare: each chunk trains, evaluates and writes its checkpoints, tens of ms at the
# least, against the 50 ms the tests poll at
TOTAL = 512 * 20
ENV = dict(os.environ, JAX_PLATFORMS="cpu")


def _curves(path):
    with open(path, newline="") as f:
        return {(int(r["step"]), r["seed"]): r["eval_return"] for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny config and an uninterrupted run of it (what every resume must equal)."""
    d = tmp_path_factory.mktemp("tiny")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY_PPO))
    straight = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=d / "straight", progress=False)
    return cfg, _curves(straight.curves_csv)


def _train_cmd(cfg, out):
    return [sys.executable, "-m", "reload", "train", "--algo", "ppo", "--timesteps", str(TOTAL),
            "--seeds", "1", "--config", str(cfg), "--out", str(out), "--quiet"]


def _wait_for_step(proc, state, step, timeout=300):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if state.is_file():
            try:
                if ckpt.read_file(state)[0]["step"] >= step:
                    return
            except ckpt.CheckpointError:  # being replaced right now: read again
                pass
        time.sleep(0.05)
    raise AssertionError(f"the run ended or stalled before step {step}: "
                         f"{proc.poll()} {proc.stderr.read() if proc.poll() is not None else ''}")


@contextlib.contextmanager
def _training_past(cfg, out, step):
    """A ``reload train`` process into ``out``, once its state is at ``step`` or later;
    killed on the way out if still running (a guard, whatever the test did to it)."""
    proc = subprocess.Popen(_train_cmd(cfg, out), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        _wait_for_step(proc, out / "state.ckpt", step)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()


def _one_error_line(stderr):
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("error: "), stderr[-2000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    return lines[-1]


def _whole(run_dir):
    """Every file is whole: checkpoints load, JSON parses, no temporary file or lock."""
    for f in run_dir.glob("**/*.ckpt"):
        ckpt.read_file(f)
    for f in run_dir.glob("**/*.json"):
        json.loads(f.read_text())
    left = [p.name for p in run_dir.rglob(".*") if p.is_file()]
    assert not left, f"left behind: {left}"


# --------------------------------------------------------------- SIGTERM, Ctrl-C
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_train_stops_cleanly_and_resumes(tiny, tmp_path, sig):
    cfg, straight = tiny
    out = tmp_path / "run"
    with _training_past(cfg, out, 2048) as proc:
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)  # a guard against a hang, not a speed test
    assert proc.returncode == 128 + sig, err[-2000:]
    line = _one_error_line(err)
    assert line.startswith(f"error: {signal.Signals(sig).name}: stopped;"), line
    _whole(out)  # the lock was released, not left for a stale-lock takeover
    saved = ckpt.read_file(out / "state.ckpt")[0]["step"]
    assert 2048 <= saved < TOTAL
    resumed = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=out, resume=True,
                    progress=False)
    assert _curves(resumed.curves_csv) == straight


def _interrupt(*args):
    raise KeyboardInterrupt


@pytest.mark.parametrize("at", ["the file made", "its content half written"])
def test_an_interruption_as_a_temporary_file_is_made_leaves_none(tmp_path, monkeypatch, at):
    """An interruption (as reload.cliutil raises it) the moment ``atomic_write``'s
    temporary file exists, before or while its content is written: the file it
    replaces is as it was, and no temporary file is left. (With ``tempfile.mkstemp``
    the first case left one: a ``.curves.csv.XXXXXXXX.tmp`` after a Ctrl-C in the
    suite, 2026-12-25.)"""
    from reload import fileio

    target = tmp_path / "curves.csv"
    target.write_text("old\n")
    real_close = os.close

    def close_then_interrupt(fd):
        real_close(fd)
        _interrupt()

    def half_then_interrupt(tmp):
        with open(tmp, "w") as f:
            f.write("ne")
        _interrupt()

    if at == "the file made":
        monkeypatch.setattr(fileio.os, "close", close_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        fileio.atomic_write(target, half_then_interrupt)
    monkeypatch.undo()
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.csv"]


def _dropping_the_first_interruption(sig):
    """A command in which Python drops the first interruption, as C code that
    clears errors does (the cause of an evaluation that ran on to exit 0 in CI)."""
    try:
        os.kill(os.getpid(), sig)
        time.sleep(5)
    except KeyboardInterrupt:
        pass  # dropped
    for _ in range(500):  # the command runs on, one step at a time
        time.sleep(0.01)
    return "finished"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_an_interruption_python_dropped_is_sent_again(sig):
    import typer

    from reload.cliutil import guard

    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    with pytest.raises(typer.Exit) as stopped:
        guard(_dropping_the_first_interruption)(sig)
    assert stopped.value.exit_code == 128 + sig
    assert {s: signal.getsignal(s) for s in before} == before


def test_an_interruption_is_not_sent_again_after_the_command():
    import gc

    from reload.cliutil import Interrupted

    got = []
    old = signal.signal(signal.SIGTERM, lambda s, f: got.append(s))
    try:
        e = Interrupted(signal.SIGTERM)  # one that outlived its command (none running)
        del e
        gc.collect()
        time.sleep(0.2)  # past the timer a running command's would have used
    finally:
        signal.signal(signal.SIGTERM, old)
    assert got == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_evaluate_keeps_the_finished_policies(tmp_path, sig):
    out = tmp_path / "ev"
    cmd = [sys.executable, "-m", "reload", "evaluate", "-p", "random", "-p", "handcrafted",
           "--episodes", "300", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=ENV)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            if (out / "random" / "summary.json").is_file():
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        proc.send_signal(sig)  # while handcrafted compiles or runs
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err[-2000:]
    assert _one_error_line(err).startswith(f"error: {signal.Signals(sig).name}: stopped;")
    _whole(out)
    assert not (out / "handcrafted" / "summary.json").exists()
    first = (out / "random" / "episodes.csv").read_bytes()
    # the same evaluation again is accepted into it and gives the same episodes
    res = CliRunner().invoke(app, ["evaluate", "-p", "random", "--episodes", "300", "--out",
                                   str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    assert (out / "random" / "episodes.csv").read_bytes() == first


def test_sigterm_during_reproduce_leaves_no_half_written_stage(tmp_path):
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "reload", "reproduce", "--quick", "--stage", "eval-baselines",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=ENV)
    tmp_stage = out / "stages" / ".eval-baselines.tmp"
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not tmp_stage.exists():
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        time.sleep(1.0)  # into the stage's evaluations
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert _one_error_line(err).startswith("error: SIGTERM: stopped;")
    assert not (out / "stages" / "eval-baselines").exists()  # never a half-written stage
    assert not (out / ".reload.lock").exists()


# --------------------------------------------------------------- a full disk
@pytest.fixture
def small_disk(small_disks):
    """A 4 MiB tmpfs (tests/conftest.py)."""
    return small_disks.mount(4)


_fill = SmallDisks.fill


def test_a_full_disk_during_train_exits_2_and_resumes(tiny, small_disk):
    cfg, straight = tiny
    out = small_disk / "run"
    with _training_past(cfg, out, 1024) as proc:
        filler = _fill(small_disk)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err[-2000:]
    line = _one_error_line(err)
    assert "no space left on device" in line, line
    _whole(out)
    saved = ckpt.read_file(out / "state.ckpt")[0]["step"]
    assert 1024 <= saved < TOTAL
    filler.unlink()  # space freed: the run goes on from its last whole state
    # in this process, where the uninterrupted run compiled the same programs (the
    # command line's --resume runs in test_train.py's CLI test)
    resumed = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=out, resume=True,
                    progress=False)
    assert _curves(resumed.curves_csv) == straight


@pytest.mark.parametrize("leave_pages", [0, 1, 2, 3])
def test_a_full_disk_during_evaluate_exits_2_leaving_whole_files(small_disk, leave_pages):
    out = small_disk / "ev"
    filler = _fill(small_disk, leave_pages)
    args = ["evaluate", "-p", "random", "-p", "handcrafted", "--episodes", "4", "--out",
            str(out), "--quiet", "-e", "max_budget=30"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert len(res.output.strip().splitlines()) == 1
    assert "no space left on device" in res.output.lower(), res.output
    if out.exists():
        _whole(out)
    filler.unlink()
    res = CliRunner().invoke(app, args)  # with space, the same evaluation completes
    assert res.exit_code == 0, res.output
    _whole(out)
    assert (out / "handcrafted" / "summary.json").is_file()


def test_a_full_disk_during_reproduce_exits_2(small_disk):
    out = small_disk / "rep"
    _fill(small_disk, 1)
    res = subprocess.run([sys.executable, "-m", "reload", "reproduce", "--quick", "--stage",
                          "eval-baselines", "--out", str(out)], capture_output=True, text=True,
                         env=ENV, timeout=600)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "no space left on device" in _one_error_line(res.stderr).lower()
    assert not (out / "stages" / "eval-baselines").exists()
    assert not (out / ".reload.lock").exists()


# --------------------------------------------------------------- kill -9
def test_kill_9_then_resume_equals_an_uninterrupted_run(tiny, tmp_path):
    """What survives kill -9: a training run killed mid-way and resumed gives the same
    evaluations as one that was never interrupted (the module's uninterrupted run)."""
    cfg, straight = tiny
    killed = tmp_path / "killed"
    with _training_past(cfg, killed, 2048) as proc:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # whatever the kill interrupted, the files on disk are whole
    saved = ckpt.read_file(killed / "state.ckpt")[0]["step"]
    assert 2048 <= saved < TOTAL
    for f in killed.glob("**/*.ckpt"):  # every checkpoint file is whole
        ckpt.read_file(f)
    # a write the kill cut short may have left its temporary file: resuming
    # (which takes over the dead run's lock) removes it
    resumed = train("ppo", TOTAL, seeds=1, config=cfg, out_dir=killed, resume=True,
                    progress=False)
    assert not list(killed.glob("**/.*.tmp"))
    a = _curves(resumed.curves_csv)
    assert a == straight
    assert max(s for s, _ in a) == TOTAL and len(set(a.values())) > 1
