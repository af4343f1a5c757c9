"""``reload sweep`` (reload.train.sweep): search-space checks, the ``on_eval`` hook of
``train``, a 4-trial Ray Tune sweep on a loopback Ray, kill and ``--resume``, and the
best-checkpoint export. The Ray tests need the ``reload[sweep]`` extra."""

from __future__ import annotations

import csv
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from reload.train import ConfigError, train
from reload.train.config import load_config
from reload.train.sweep import SweepSpaceError, load_space, parse_space

TINY = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
        "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                  "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}
SPACE = {"rejax.learning_rate": {"type": "loguniform", "low": 1.0e-4, "high": 1.0e-3},
         "rejax.clip_eps": {"type": "uniform", "low": 0.1, "high": 0.3},
         "rejax.num_epochs": {"type": "int", "low": 1, "high": 2},
         "rejax.agent_kwargs.hidden_layer_sizes": {"type": "choice",
                                                   "values": [[16, 16], [8, 8]]}}
STEPS = 2048  # 4 chunks of 512: evaluations at 0, 512, ..., 2048


def _need_ray():
    pytest.importorskip("ray.tune", reason="the sweep tests need Ray Tune: pip install "
                        "'.[sweep]'")
    pytest.importorskip("optuna", reason="the sweep tests need Optuna: pip install '.[sweep]'")


# ----------------------------------------------------------------- the search space


def test_packaged_space_is_valid():
    space = load_space("ppo")
    assert "rejax.learning_rate" in space and space["rejax.learning_rate"].type == "loguniform"
    # the recurrent policy's space reads its own config section (reload's own PPO)
    rnn = load_space("ppo-rnn")
    assert "ppo.hidden" in rnn and rnn["ppo.learning_rate"].type == "loguniform"


@pytest.mark.parametrize("key, spec, words", [
    ("rejax.learnin_rate", {"type": "uniform", "low": 0.1, "high": 0.2}, "unknown parameter"),
    ("rejax.clip_eps", {"type": "uniform", "low": 0.3, "high": 0.1}, "empty range"),
    ("rejax.clip_eps", {"type": "uniform", "low": 0.2, "high": 0.2}, "empty range"),
    ("rejax.clip_eps", {"type": "gaussian", "low": 0.1, "high": 0.2}, "type='gaussian'"),
    ("rejax.clip_eps", {"type": "uniform", "low": "small", "high": 0.2}, "not a number"),
    ("rejax.num_epochs", {"type": "uniform", "low": 1, "high": 8}, "wrong type"),
    ("rejax.normalize_rewards", {"type": "uniform", "low": 0, "high": 1}, "wrong type"),
    ("rejax.gamma", {"type": "choice", "values": []}, "empty choice list"),
    ("rejax.gamma", {"type": "choice", "values": ["high"]}, "wrong type"),
    ("rejax.learning_rate", {"type": "loguniform", "low": 0, "high": 1}, "low > 0"),
    ("rejax", {"type": "choice", "values": [1]}, "config section"),
    ("rejax.clip_eps", {"type": "uniform", "low": 0.1}, "missing 'high'"),
    ("train.chunk_steps", {"type": "int", "low": 0, "high": 4}, "must be an integer >= 1"),
])
def test_bad_space_names_the_key(key, spec, words):
    with pytest.raises(SweepSpaceError) as e:
        parse_space("ppo", {"rejax.gamma": {"type": "choice", "values": [0.99]}, key: spec})
    assert key in str(e.value) and words in str(e.value)
    assert isinstance(e.value, ConfigError)


def test_bad_space_cli_error_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("rejax.clip_eps: {type: uniform, low: 0.3, high: 0.1}\n")
    # in-process (the command line's real process runs in the kill-and-resume test)
    from typer.testing import CliRunner

    from reload.cli import _register_all, app

    _register_all()
    p = CliRunner().invoke(app, ["sweep", "--algo", "ppo", "--space", str(bad), "--trials", "2",
                                 "--out", str(tmp_path / "o")])
    assert p.exit_code == 2, p.output
    assert p.stdout == ""  # the line goes to stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "rejax.clip_eps" in lines[0]
    assert "empty range" in lines[0]
    assert not (tmp_path / "o" / "tune").exists()  # checked before Ray started


# ----------------------------------------------------------------- train(on_eval=...)


def test_on_eval_reports_every_evaluation_and_changes_nothing(tmp_path):
    calls = []
    a = train("ppo", 1024, seeds=2, config=TINY, out_dir=tmp_path / "a", progress=False,
              on_eval=lambda step, mean: calls.append((step, mean)))
    b = train("ppo", 1024, seeds=2, config=TINY, out_dir=tmp_path / "b", progress=False)

    def curves(res):  # the training results, not the wall-clock columns
        with open(res.curves_csv) as f:
            return [(r["seed"], int(r["step"]), r["eval_return"]) for r in csv.DictReader(f)]

    by_step: dict[int, list[float]] = {}
    for _, step, ret in curves(a):
        by_step.setdefault(step, []).append(float(ret))
    assert [s for s, _ in calls] == sorted(by_step) == [0, 512, 1024]
    for step, mean in calls:
        assert mean == pytest.approx(sum(by_step[step]) / 2, abs=1e-3)
    assert curves(a) == curves(b)
    assert a.best_eval_return == b.best_eval_return


def test_sweep_says_the_steps_that_run_not_the_ones_asked(tmp_path):
    """``--timesteps 2048`` trains whole chunks (131,072 steps with the packaged
    chunk_steps): the plan line and report.md give the steps that run and say what
    --timesteps was rounded up from (issue #32)."""
    from reload.train.sweep.report import write_results
    from reload.train.sweep.tune import SweepArgs, plan_line

    base = load_config("ppo")
    chunk = int(base["train"]["chunk_steps"])
    assert chunk > 2048
    args = SweepArgs("ppo", 4, 2048, 2, 0, base, SPACE, 0.25, 2.0, True, 0)
    assert args.steps == chunk
    line = plan_line(args, 1, 2, tmp_path)
    assert f"{chunk:,} steps x 2 seed(s)" in line
    assert f"--timesteps 2,048 rounded up to whole chunks of {chunk:,}" in line
    exact = SweepArgs("ppo", 4, 3 * chunk, 2, 0, base, SPACE, 0.25, 2.0, True, 0)
    assert f"{3 * chunk:,} steps x 2" in plan_line(exact, 1, 2, tmp_path)
    assert "rounded" not in plan_line(exact, 1, 2, tmp_path)
    params = parse_space("ppo", SPACE, "sweep space", base)
    write_results(tmp_path, [], params, algo="ppo", timesteps=2048, steps=chunk, seeds=2,
                  base=base, wall=0.0)
    report = (tmp_path / "report.md").read_text()
    assert f"{chunk:,} env steps per seed x 2 seed(s)" in report
    assert "2,048 env steps" not in report and "--timesteps 2,048 rounded up" in report


# ----------------------------------------------------------------- Ray Tune


@pytest.fixture
def local_ray():
    _need_ray()
    import ray

    ray.init(address="local", _node_ip_address="127.0.0.1", include_dashboard=False,
             num_cpus=2, object_store_memory=100 * 1024**2, log_to_driver=False)
    yield ray
    ray.shutdown()


def _write(tmp_path: Path) -> tuple[Path, Path]:
    space, cfg = tmp_path / "space.yaml", tmp_path / "tiny.yaml"
    space.write_text(yaml.safe_dump(SPACE))
    cfg.write_text(yaml.safe_dump(TINY))
    return space, cfg


def _trials(out: Path) -> list[dict[str, str]]:
    with open(out / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


def _sweep_cmd(tmp_path: Path, out: Path, steps: int = STEPS, quiet: bool = True) -> list[str]:
    """``reload sweep`` of 2 PPO trials of the tiny config into ``out``, as a command line."""
    space, cfg = _write(tmp_path)
    return [sys.executable, "-m", "reload", "sweep", "--algo", "ppo", "--space", str(space),
            "--config", str(cfg), "--trials", "2", "--timesteps", str(steps), "--seeds", "1",
            "--out", str(out)] + (["--quiet"] if quiet else [])


def _resume_cmd(out: Path, quiet: bool = True) -> list[str]:
    return [sys.executable, "-m", "reload", "sweep", "--out", str(out), "--resume"] + (
        ["--quiet"] if quiet else [])


def test_sweep_four_trials_exports_best(local_ray, tmp_path):
    from reload.policies import get_policy
    from reload.train.sweep import sweep

    space, cfg = _write(tmp_path)
    out = tmp_path / "sweep"
    t0 = time.perf_counter()
    res = sweep("ppo", space, 4, out, timesteps=STEPS, seeds=2, config=cfg, progress=False)
    wall = time.perf_counter() - t0
    print(f"4-trial sweep: {wall:.1f} s, load {open('/proc/loadavg').read().split()[:3]}")
    rows = _trials(out)
    assert len(rows) == 4 and len(res.trials) == 4
    assert {r["status"] for r in rows} <= {"completed", "stopped early (ASHA)"}
    assert rows[0]["baseline"] == "True"  # the first trial is the base config's values
    assert all(float(r["best_return"]) > 0 for r in rows)
    for name in ("trials.md", "report.md", "returns.png", "importance.png", "best.ckpt"):
        assert (out / name).is_file(), name
    # every trial's reload run lies under DIR, and DIR/best.ckpt is the best trial's
    runs = {p.name for p in (out / "runs").iterdir()}
    assert runs == {r["trial"] for r in rows}
    best = max(rows, key=lambda r: float(r["best_return"]))
    assert res.best_trial["trial"] == best["trial"]
    pol = get_policy(str(out / "best.ckpt"))
    assert pol.sim.action == "continuous"
    report = (out / "report.md").read_text()
    assert best["trial"] in report and "Parameter importances" in report
    # an ordinary reload checkpoint: `reload evaluate -p DIR/best.ckpt` takes it (in
    # process: the evaluate command's own process is tested in test_progress and test_cli)
    from typer.testing import CliRunner

    from reload.cli import _register_all, app

    _register_all()
    p = CliRunner().invoke(app, ["evaluate", "-p", str(out / "best.ckpt"), "--episodes", "4",
                                 "--out", str(tmp_path / "ev"), "--quiet"])
    assert p.exit_code == 0, p.output[-2000:]
    assert len(list((tmp_path / "ev").glob("*/summary.json"))) == 1


def _state_steps(out: Path) -> dict[str, int]:
    """Each trial's last state.ckpt step (a file being replaced is skipped)."""
    from reload import ckpt

    steps = {}
    for f in (out / "runs").glob("*/state.ckpt") if (out / "runs").is_dir() else []:
        try:
            steps[f.parent.name] = ckpt.read_file(f)[0]["step"]
        except ckpt.CheckpointError:
            pass
    return steps


def _first_state(out: Path, step: int) -> Path | None:
    """A trial's state.ckpt at ``step`` or later, if one is there yet."""
    return next((out / "runs" / run / "state.ckpt" for run, at in _state_steps(out).items()
                 if at >= step), None)


def _whole_sweep(out: Path) -> None:
    """Ray Tune's experiment state parses, every trial's checkpoints load, and no
    temporary file or lock is left in a trial's run."""
    from reload import ckpt

    states = list((out / "tune").glob("experiment_state*.json"))
    assert states, sorted(p.name for p in (out / "tune").iterdir())
    for f in states:
        json.loads(f.read_text())
    for f in (out / "runs").glob("*/*.ckpt"):
        ckpt.read_file(f)
    left = [str(p) for p in (out / "runs").rglob(".*") if p.is_file()]
    assert not left, f"left behind: {left}"


def _run_until(cmd: list[str], log_path: Path, ready, act) -> tuple[int, str]:
    """Run ``cmd`` until ``ready()`` holds, then ``act(proc)``; returns its exit code and
    what it printed, once it has exited."""
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            deadline, hit = time.time() + 900, False
            while time.time() < deadline and proc.poll() is None and not hit:
                hit = ready()
                time.sleep(0.2)
            assert hit, log_path.read_text()[-3000:]
            t0 = time.time()
            act(proc)
            proc.wait(timeout=300)  # a guard against a hang, not a speed test
            print(f"{log_path.stem}: the sweep stopped in {time.time() - t0:.1f} s")
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    return proc.returncode, log_path.read_text()


def _signal(sig: int):
    """An ``act`` for :func:`_run_until`: SIGINT to the whole process group, as a
    terminal's Ctrl-C sends it; another signal to the sweep's own process."""
    def act(proc):
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
    return act


def _one_error_line(code: int, err: str, want_code: int, start: str) -> None:
    """Exit ``want_code``, and the last line printed is one ``error:`` line starting
    with ``start``; no traceback, no Python warning (a resumed trial's reports made
    Optuna warn once a report before 2026-12-25)."""
    assert code == want_code, err[-3000:]
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines[-1].startswith(start), err[-3000:]
    assert "Traceback" not in err and "Warning:" not in err, err[-3000:]


# 24 chunks a trial: a stopped sweep's trials train on for the 2-3 s Tune takes to
# stop them (about 9 chunks, warm), and each of the four stops must find a trial
# still training
LONG_STEPS = 6 * STEPS


def test_one_sweep_through_sigterm_ctrl_c_a_full_disk_and_kill_9_loses_nothing(
        tmp_path, small_disk, small_disks):
    """One sweep (its directory on a 16 MiB tmpfs), stopped four times while a trial
    trains, each in a run resumed from the last:

    1. SIGTERM, once a trial has a state;
    2. Ctrl-C (SIGINT to the whole process group, as a terminal sends it), once a
       trial has gone further;
    3. the disk filled, once a trial has gone further again;
    4. kill -9 of the whole process group, once a trial has finished.

    Signals exit 128 + the signal and the full disk 2, each with one line (the
    disk's naming it); every time Tune's experiment state and every trial's files
    are whole and no report of a part is written. A last ``--resume`` finishes both
    trials, each from its last state (every evaluation once, none lost), and does
    not run the finished trial again. (One chain: each run starts Ray again, the
    suite's slowest part; three tests started it seven times, this one five.)"""
    _need_ray()
    out = small_disk / "sweep"
    resume = _resume_cmd(out)
    code, err = _run_until(_sweep_cmd(tmp_path, out, LONG_STEPS), tmp_path / "sigterm.log",
                           lambda: _first_state(out, 1024) is not None,
                           _signal(signal.SIGTERM))
    _one_error_line(code, err, 128 + signal.SIGTERM, "error: SIGTERM: stopped;")
    assert not (out / "report.md").exists()  # no report of a part of the sweep
    _whole_sweep(out)
    first = _state_steps(out)

    def went_further(before):  # a trial's state beyond where the last run left it
        def ready():
            now = _state_steps(out)
            return any(LONG_STEPS > v > before.get(k, -1) for k, v in now.items())
        return ready

    code, err = _run_until(resume, tmp_path / "sigint.log", went_further(first),
                           _signal(signal.SIGINT))
    _one_error_line(code, err, 128 + signal.SIGINT, "error: SIGINT: stopped;")
    assert not (out / "report.md").exists()
    _whole_sweep(out)

    code, err = _run_until(resume, tmp_path / "full.log", went_further(_state_steps(out)),
                           lambda proc: small_disks.fill(small_disk))  # to ENOSPC
    _one_error_line(code, err, 2, "error: ")
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "no space left on device" in lines[0].lower(), lines
    assert not (out / "report.md").exists()
    _whole_sweep(out)
    (small_disk / "filler").unlink()

    def finished():
        return next(iter((out / "runs").glob("*/result.json")), None)

    code, err = _run_until(resume, tmp_path / "kill.log", lambda: finished() is not None,
                           lambda proc: os.killpg(proc.pid, signal.SIGKILL))
    assert code == -signal.SIGKILL, err[-3000:]
    assert not (out / "report.md").exists()  # it did not get to the end
    done = finished()
    saved, saved_ckpt = done.read_text(), (done.parent / "best.ckpt").read_bytes()

    p = subprocess.run(resume, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Warning:" not in p.stderr + p.stdout, p.stderr[-3000:]
    rows = _trials(out)
    assert len(rows) == 2, rows
    assert all(r["status"] in ("completed", "stopped early (ASHA)") for r in rows), rows
    assert done.read_text() == saved  # the finished trial was not run again
    assert (done.parent / "best.ckpt").read_bytes() == saved_ckpt
    assert done.parent.name in {r["trial"] for r in rows}
    # one run directory for each trial of the table: a trial the disk stopped before
    # Tune's state held it is run again in its place, and its own directory (left in
    # runs/ before 2026-12-25) is removed, or moved to forgotten/ if it trained
    assert {d.name for d in (out / "runs").iterdir()} == {r["trial"] for r in rows}
    for run in (out / "forgotten").iterdir() if (out / "forgotten").is_dir() else []:
        assert (run / "curves.csv").is_file() or (run / "state.ckpt").is_file(), run
    for run in (out / "runs").iterdir():
        with open(run / "curves.csv", newline="") as f:
            steps = [int(r["step"]) for r in csv.DictReader(f)]
        # every trial went on from its state: every evaluation once, none lost
        assert steps == list(range(0, steps[-1] + 1, 512)), (run.name, steps)
        assert steps[-1] >= first.get(run.name, 0), (run.name, steps, first)
    assert (out / "best.ckpt").is_file() and (out / "report.md").is_file()
    assert json.loads((out / "sweep.json").read_text())["trials"] == 2
    _whole_sweep(out)


@pytest.fixture
def small_disk(small_disks):
    """A 16 MiB tmpfs (tests/conftest.py)."""
    return small_disks.mount(16)


def test_the_first_signal_asks_tunes_loop_to_stop_and_a_second_raises():
    """The sweep's handler (no Ray needed): before Tune's loop runs a signal raises at
    once; within it the first SIGTERM calls Tune's stop handler (SIGUSR1's) and is
    remembered, a second raises; the old handlers are back after."""
    from reload.train.sweep.tune import SweepStopped, _GracefulStop

    before = signal.getsignal(signal.SIGTERM)
    asked = []
    with _GracefulStop() as stop:
        with pytest.raises(SweepStopped) as e:  # Tune's loop is not running yet
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        assert e.value.signum == signal.SIGTERM
        signal.signal(signal.SIGUSR1, lambda s, f: asked.append(s))  # Tune's loop starts
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.1)
        assert stop.signals == [signal.SIGINT] and asked == [signal.SIGUSR1]
        with pytest.raises(SweepStopped) as e:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        assert e.value.signum == signal.SIGINT  # the command exits for the first signal
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("where", ["main thread", "other thread"])
def test_a_full_disk_in_a_trial_is_kept_out_of_the_log_and_stops_the_loop(where):
    """Ray wraps a trial's error (``cause``): a full disk anywhere in the chain is
    held back from Ray's log handlers, remembered, and asks Tune's loop to stop (from
    a thread of Ray's too, where no signal handler may be set); Ray's narration of
    the stop after it is held back, an error of another kind is not."""
    import logging
    import threading

    from reload.fileio import DiskFull
    from reload.train.sweep.tune import _DiskFullWatch, _GracefulStop

    class Wrapped(Exception):  # a RayTaskError's shape: the trial's error as .cause
        def __init__(self, cause):
            super().__init__("task failed")
            self.cause = cause

    full = DiskFull(errno.ENOSPC, "no space left on device: 'x' was not written")
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    log, handler = logging.getLogger("ray.tune.test_faults"), Keep()
    logging.getLogger("ray").addHandler(handler)
    asked = []
    try:
        with _GracefulStop():
            signal.signal(signal.SIGUSR1, lambda s, f: asked.append(s))
            with _DiskFullWatch() as disk:
                def records_of_ray():
                    log.error("Trial task failed", exc_info=Wrapped(full))
                    log.warning("Stop signal received (e.g. via SIGINT/Ctrl+C)")
                    log.error("Trial task failed", exc_info=Wrapped(RuntimeError("a bug")))

                if where == "main thread":
                    records_of_ray()
                else:
                    t = threading.Thread(target=records_of_ray)
                    t.start()
                    t.join()
                    for _ in range(200):  # the signal is handled in the main thread
                        if asked:
                            break
                        time.sleep(0.01)
    finally:
        logging.getLogger("ray").removeHandler(handler)
    assert disk.error is full and asked == [signal.SIGUSR1]
    assert [str(r.exc_info[1].cause) for r in records] == ["a bug"]  # other errors pass


def test_tunes_state_cut_short_is_put_back_with_its_searchers_state(tmp_path):
    """Tune rewrites its experiment state in place: a copy cut short (a full disk, a
    kill) is replaced by the last whole one, with the searcher's and the search
    generator's states of the same checkpoint (they must agree on the trials
    suggested); so is a set with one of them missing or cut short."""
    import pickle

    from reload.train.sweep.state import has_state, keep_whole, put_back_whole

    state = tmp_path / "experiment_state-S1.json"
    gen = tmp_path / "search_gen_state-S1.json"  # a pickle, whatever its name says
    searcher = tmp_path / "searcher-state-S1.pkl"
    other = tmp_path / "tuner.pkl"  # not the session's: never touched
    other.write_bytes(b"tuner")
    assert not has_state(tmp_path)

    def checkpoint(n: int, state_text: str | None = None) -> None:
        state.write_text(state_text or json.dumps({"trial_data": list(range(n))}))
        gen.write_bytes(pickle.dumps({"counter": n}))
        searcher.write_bytes(pickle.dumps(f"suggested {n}"))
        os.utime(state, ns=(n * 10**9, n * 10**9))  # each checkpoint a later mtime

    def files() -> dict[str, object]:
        return {"state": json.loads(state.read_text()), "gen": pickle.loads(gen.read_bytes()),
                "searcher": pickle.loads(searcher.read_bytes())}

    two = {"state": {"trial_data": [0, 1]}, "gen": {"counter": 2}, "searcher": "suggested 2"}
    checkpoint(1)
    assert has_state(tmp_path) and keep_whole(tmp_path) == [state]
    assert keep_whole(tmp_path) == []  # unchanged: no copy
    checkpoint(2)
    assert keep_whole(tmp_path) == [state]
    assert put_back_whole(tmp_path) == []  # whole: left as it is
    checkpoint(3, '{"trial_data": [0, 1, 2')  # Tune's next write, cut short
    assert keep_whole(tmp_path) == []  # a state that does not parse is not copied
    assert put_back_whole(tmp_path) == [state] and files() == two
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [state.name, gen.name, searcher.name, other.name])
    assert keep_whole(tmp_path) == [state]  # the set put back is snapshotted again
    checkpoint(4)
    gen.unlink()  # the search generator's state never made it to the disk
    assert keep_whole(tmp_path) == [] and put_back_whole(tmp_path) == [state]
    assert files() == two and keep_whole(tmp_path) == [state]
    checkpoint(5)
    searcher.write_bytes(searcher.read_bytes()[:-3])  # the searcher's pickle cut short
    assert keep_whole(tmp_path) == [] and put_back_whole(tmp_path) == [state]
    assert files() == two


def test_a_run_the_restored_sweep_forgot_leaves_runs(tmp_path):
    """The run directory of a trial Tune's restored state does not hold leaves
    ``runs/``: removed when it has nothing trained in it (its config and a dead lock),
    moved to ``forgotten/`` and named when it has; the table's trials are not
    touched."""
    from reload.train.sweep.tune import _tidy_forgotten_runs

    runs = tmp_path / "runs"
    for name, files in (("intable", ["config.yaml"]), ("started", ["config.yaml", ".reload.lock"]),
                        ("trained", ["config.yaml", "state.ckpt"])):
        (runs / name).mkdir(parents=True)
        for f in files:
            (runs / name / f).write_text("x")
    said = []
    _tidy_forgotten_runs(runs, {"intable"}, said.append)
    assert sorted(p.name for p in runs.iterdir()) == ["intable"]
    assert (tmp_path / "forgotten" / "trained" / "state.ckpt").read_text() == "x"
    assert len(said) == 2 and "removed" in said[0] and "started" in said[0]
    assert "moved" in said[1] and str(tmp_path / "forgotten" / "trained") in said[1]
    _tidy_forgotten_runs(tmp_path / "none", set(), said.append)  # no runs yet
    assert len(said) == 2
    # a trial that reported nothing is named by its id, as its run directory is
    from reload.train.sweep.report import _trial_id_of

    assert _trial_id_of("_trial_4931f286_1_rejax.clip_eps=0.2000_2026-12-25_16-34-58") \
        == "4931f286"


def test_a_tune_state_never_written_whole_is_set_aside(tmp_path):
    """No whole checkpoint to put back (the disk filled before Tune's first): the
    session's files are moved aside, kept, and the sweep has no state to restore."""
    from reload.train.sweep.state import has_state, put_back_whole, set_aside_partial

    state = tmp_path / "experiment_state-S1.json"
    state.write_text('{"trial_data": []}')  # its companions never written
    (tmp_path / "tuner.pkl").write_bytes(b"tuner")
    assert put_back_whole(tmp_path) == []  # no snapshot
    assert set_aside_partial(tmp_path) == [state] and not has_state(tmp_path)
    assert (tmp_path / ".partial-S1" / state.name).read_text() == '{"trial_data": []}'
    assert (tmp_path / "tuner.pkl").is_file() and set_aside_partial(tmp_path) == []
