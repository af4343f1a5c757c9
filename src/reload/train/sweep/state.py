"""Ray Tune's experiment state, kept whole through a full disk or a kill.

Tune writes ``experiment_state-<session>.json`` in place (``open(..., "w")``, not
through a temporary file, unlike its searcher's state), so a full disk or a kill
during the write leaves it cut short, and ``Tuner.restore`` cannot read the sweep
back. Each time Tune rewrites it and it parses, the session's state files (the
experiment state and the searcher's beside it, which must agree on the trials
suggested) are copied into a hidden snapshot directory, ``.whole-<session>``, made
beside and renamed into place; an experiment state that does not parse is replaced
by the snapshot's files (renames: no space needed, on a full disk too) before a
resume and after Tune stops. The snapshot is of Tune's last whole checkpoint the disk
had room to copy; what a trial did since is in its own run directory, which it
resumes from.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

STATE_PREFIX, STATE_SUFFIX = "experiment_state-", ".json"


def _session(state: Path) -> str:
    return state.name[len(STATE_PREFIX):-len(STATE_SUFFIX)]


def _states(exp_dir: Path) -> list[Path]:
    return sorted(exp_dir.glob(f"{STATE_PREFIX}*{STATE_SUFFIX}"))


def snapshot_dir(state: Path) -> Path:
    """The snapshot directory of the session of Tune's experiment state file ``state``."""
    return state.with_name(f".whole-{_session(state)}")


def session_files(state: Path) -> list[Path]:
    """Tune's state files of ``state``'s session: the experiment state, its searcher's
    and callbacks' states (``*-<session>.json``, ``*-<session>.pkl``)."""
    s = _session(state)
    return sorted(p for p in state.parent.iterdir() if p.is_file()
                  and not p.name.startswith(".") and p.name.endswith((f"-{s}.json", f"-{s}.pkl")))


def _parses(state: Path) -> bool:
    try:
        json.loads(state.read_text(errors="replace"))
    except ValueError:
        return False
    return True


def _snapshot(state: Path, snap: Path) -> None:
    new, old = snap.with_name(snap.name + ".new"), snap.with_name(snap.name + ".old")
    shutil.rmtree(new, ignore_errors=True)
    try:
        new.mkdir()
        for f in session_files(state):
            shutil.copy2(f, new / f.name)  # copy2: the state's mtime marks the snapshot
        if snap.exists():
            os.replace(snap, old)
        os.replace(new, snap)
    except OSError:  # no space for the copy (or a file gone meanwhile): keep the last one
        shutil.rmtree(new, ignore_errors=True)
        if old.exists() and not snap.exists():
            os.replace(old, snap)
        return
    shutil.rmtree(old, ignore_errors=True)


def keep_whole(exp_dir: str | os.PathLike) -> list[Path]:
    """Snapshot each session of ``exp_dir`` whose experiment state changed since its
    snapshot and parses. Returns the experiment states snapshotted."""
    done = []
    for state in _states(Path(exp_dir)):
        snap = snapshot_dir(state)
        try:
            if (snap / state.name).stat().st_mtime_ns == state.stat().st_mtime_ns:
                continue
        except OSError:
            pass  # no snapshot yet (or the state went meanwhile)
        if state.is_file() and _parses(state):
            _snapshot(state, snap)
            if (snap / state.name).is_file():
                done.append(state)
    return done


def put_back_whole(exp_dir: str | os.PathLike) -> list[Path]:
    """Replace the state files of each session of ``exp_dir`` whose experiment state
    does not parse by its snapshot's, where there is one. Returns the experiment
    states replaced."""
    replaced = []
    for state in _states(Path(exp_dir)):
        snap = snapshot_dir(state)
        if not snap.is_dir():
            snap = snap.with_name(snap.name + ".old")  # a swap cut short
        if not (snap / state.name).is_file() or _parses(state):
            continue
        for f in sorted(snap.iterdir()):
            os.replace(f, state.parent / f.name)
        snap.rmdir()
        replaced.append(state)
    return replaced


def whole_state_callback(exp_dir: str | os.PathLike):
    """A Tune callback that runs :func:`keep_whole` on ``exp_dir`` after each step of
    Tune's loop (a step ends with Tune's checkpoint of its state when one is due; an
    unchanged state costs a ``stat``) and when the experiment ends."""
    from ray.tune import Callback

    exp = str(exp_dir)

    class KeepWhole(Callback):
        def on_step_end(self, iteration, trials, **info):
            keep_whole(exp)

        def on_experiment_end(self, trials, **info):
            keep_whole(exp)

    return KeepWhole()
