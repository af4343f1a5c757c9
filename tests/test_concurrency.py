"""One writer per run directory (issue 17): evaluate, train and reproduce hold
``DIR/.reload.lock``; a second live writer is refused, a stale lock taken over,
and an evaluation never mixes with another's results in one ``--out``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.evaluate import OutDirMismatch, run_evaluation
from reload.fileio import LOCK_NAME, RunDirBusy, lock_run_dir

_register_all()


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def foreign_lock(d, pid: int, cmd: str = "reload evaluate --seed 1") -> None:
    """A lock file as another process would leave it."""
    d.mkdir(parents=True, exist_ok=True)
    (d / LOCK_NAME).write_text(f"{pid}\n{cmd}\n")


@pytest.fixture
def other_process():
    """A live process other than this one, standing for a second writer."""
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield p.pid
    p.kill()
    p.wait()


def test_lock_is_exclusive_and_released(tmp_path, other_process):
    with lock_run_dir(tmp_path / "run", "test") as lk:
        text = (tmp_path / "run" / LOCK_NAME).read_text().split("\n")
        assert text[0] == str(os.getpid()) and text[1] == "test"
        with lk:  # re-entrant in one process
            pass
        assert (tmp_path / "run" / LOCK_NAME).exists()
    assert not (tmp_path / "run" / LOCK_NAME).exists()
    foreign_lock(tmp_path / "run", other_process)
    with pytest.raises(RunDirBusy) as e:
        lock_run_dir(tmp_path / "run").acquire()
    assert isinstance(e.value, OSError)
    msg = str(e.value)
    assert str(tmp_path / "run") in msg and f"pid {other_process}" in msg
    assert "reload evaluate --seed 1" in msg


def test_concurrent_evaluate_is_refused(tmp_path, other_process):
    out = tmp_path / "out"
    foreign_lock(out, other_process)
    with pytest.raises(RunDirBusy, match="in use by another reload process"):
        run_evaluation(["random"], episodes=4, seed=0, out_dir=out)
    assert not (out / "random").exists()
    res = CliRunner().invoke(app, ["evaluate", "-p", "random", "--episodes", "4",
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    assert f"pid {other_process}" in res.output and "Traceback" not in res.output


def test_stale_lock_is_taken_over(tmp_path):
    out = tmp_path / "out"
    foreign_lock(out, dead_pid())
    # a write of the dead run that its death cut short, beside a whole file
    (out / "random").mkdir()
    cut = out / "random" / ".episodes.csv.k3j9x_2a.tmp"
    cut.write_text("half a fi")
    (out / "random" / "notes.txt").write_text("mine")
    run_evaluation(["random"], episodes=4, seed=0, out_dir=out)
    assert (out / "random" / "summary.json").is_file()
    assert not (out / LOCK_NAME).exists()
    assert not cut.exists() and (out / "random" / "notes.txt").read_text() == "mine"


def test_evaluate_into_another_seeds_results_is_refused(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["evaluate", "-p", "handcrafted", "-p", "random",
                                   "--episodes", "6", "--seed", "0", "--out", str(out),
                                   "--quiet"])
    assert res.exit_code == 0, res.output
    before = {p: (out / p / "episodes.csv").read_bytes() for p in ("handcrafted", "random")}
    comparison = (out / "comparison.json").read_bytes()
    res = CliRunner().invoke(app, ["evaluate", "-p", "random", "--episodes", "6",
                                   "--seed", "1", "--out", str(out), "--quiet"])
    assert res.exit_code == 2 and res.output.startswith("error:"), res.output
    assert "seed 0" in res.output and "new --out" in res.output
    # nothing was touched
    assert {p: (out / p / "episodes.csv").read_bytes() for p in before} == before
    assert (out / "comparison.json").read_bytes() == comparison
    with pytest.raises(OutDirMismatch):
        run_evaluation(["random"], episodes=7, seed=0, out_dir=out)
    with pytest.raises(OutDirMismatch, match="environment"):
        run_evaluation(["random"], episodes=6, seed=0, env_options=["fov=45"], out_dir=out)
    # the same evaluation again may write (its episodes are the same)
    run_evaluation(["random"], episodes=6, seed=0, out_dir=out)
    assert (out / "random" / "episodes.csv").read_bytes() == before["random"]
    assert json.loads((out / "evaluation.json").read_text())["seed"] == 0


def test_concurrent_train_is_refused(tmp_path, other_process):
    from reload.train import train

    run = tmp_path / "run"
    foreign_lock(run, other_process, "reload train ppo")
    with pytest.raises(RunDirBusy, match="reload train ppo"):
        train("ppo", timesteps=1000, out_dir=run, progress=False)
    assert not (run / "config.yaml").exists()


def test_concurrent_reproduce_is_refused(tmp_path, other_process):
    from reload.reproduce.pipeline import Pipeline

    foreign_lock(tmp_path, other_process, "reload reproduce")
    with pytest.raises(RunDirBusy, match="reload reproduce"):
        Pipeline(tmp_path, [], log=lambda s: None).run()
    (tmp_path / LOCK_NAME).unlink()
    assert Pipeline(tmp_path, [], log=lambda s: None).run() == {}
    assert not (tmp_path / LOCK_NAME).exists()


def test_results_record_the_numerics_and_never_mix_with_numerics_1(tmp_path):
    """Result files say which numerics computed them (docs/reliability.md); an --out
    of numerics 1 (its evaluation.json has no field) holds other draws of the same
    episodes, so a numerics-2 evaluation into it is refused like another seed."""
    from reload.sim.core import NUMERICS_VERSION, SEMANTICS_VERSION

    out = tmp_path / "ev"
    run_evaluation(["random"], episodes=4, seed=0, out_dir=out)
    ident = json.loads((out / "evaluation.json").read_text())
    summary = json.loads((out / "random" / "summary.json").read_text())
    for rec in (ident, summary):
        assert rec["sim_numerics"] == NUMERICS_VERSION == 2
        assert rec["sim_semantics"] == SEMANTICS_VERSION
    old = tmp_path / "old"
    old.mkdir()
    del ident["sim_numerics"]
    (old / "evaluation.json").write_text(json.dumps(ident))
    with pytest.raises(OutDirMismatch, match="simulator numerics 1"):
        run_evaluation(["random"], episodes=4, seed=0, out_dir=old)
    assert not (old / "random").exists()
