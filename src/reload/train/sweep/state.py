"""Ray Tune's experiment state, kept whole through a full disk or a kill.

A Tune checkpoint of a sweep is three files of one session: the experiment state
(``experiment_state-<session>.json``), the search generator's
(``search_gen_state-<session>.json``) and the searcher's (``searcher-state-<session>.pkl``).
Tune writes them in its driver's staging directory and copies them into the sweep
directory in place (not through temporary files), so a full disk or a kill during
the copy leaves one cut short, or missing. A restore from such a set fails, or worse:
without the search generator's state, ``Tuner.restore`` runs a searcher that has no
search space (Optuna's "no search space has been defined"). Each time Tune rewrites
the set and it is whole (each file there, and parsing as JSON or ending in pickle's
STOP opcode), it is copied into a hidden snapshot directory, ``.whole-<session>``,
made beside and renamed into place; a set that is not whole is replaced by the
snapshot's files (renames: no space needed, on a full disk too) before a resume and
after Tune stops. Where no whole set was ever written, :func:`set_aside_partial` moves
the session's files into ``.partial-<session>`` so that the sweep starts again. The
snapshot is of Tune's last whole checkpoint the disk had room to copy; what a trial
did since is in its own run directory, which it resumes from.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

STATE_PREFIX, STATE_SUFFIX = "experiment_state-", ".json"
#: the other files of a session's checkpoint (ray.tune's SearchGenerator and Searcher)
COMPANIONS = ("search_gen_state-{}.json", "searcher-state-{}.pkl")


def _session(state: Path) -> str:
    return state.name[len(STATE_PREFIX):-len(STATE_SUFFIX)]


def _states(exp_dir: Path) -> list[Path]:
    return sorted(exp_dir.glob(f"{STATE_PREFIX}*{STATE_SUFFIX}"))


def has_state(exp_dir: str | os.PathLike) -> bool:
    """Whether ``exp_dir`` holds an experiment state to restore (Tune's own
    ``Tuner.can_restore`` asks only for its ``tuner.pkl``, written before any)."""
    return bool(_states(Path(exp_dir)))


def snapshot_dir(state: Path) -> Path:
    """The snapshot directory of the session of Tune's experiment state file ``state``."""
    return state.with_name(f".whole-{_session(state)}")


def session_files(state: Path) -> list[Path]:
    """Tune's state files of ``state``'s session: the experiment state, its searcher's
    and callbacks' states (``*-<session>.json``, ``*-<session>.pkl``)."""
    s = _session(state)
    return sorted(p for p in state.parent.iterdir() if p.is_file()
                  and not p.name.startswith(".") and p.name.endswith((f"-{s}.json", f"-{s}.pkl")))


def _parses(path: Path) -> bool:
    """A JSON file that parses, or a pickle (Tune pickles its search generator's state
    into a ``.json`` file too) that ends in its STOP opcode, which one cut short does
    not: a cheap check that needs none of the searcher's classes."""
    try:
        data = path.read_bytes()
        if data[:1] == b"\x80":  # pickle's PROTO opcode, protocol 2 and later
            return data[-1:] == b"."
        json.loads(data.decode(errors="replace"))
    except (OSError, ValueError):
        return False
    return True


def is_whole(state: Path) -> bool:
    """Whether the checkpoint of ``state``'s session is whole: the experiment state
    and both companions there and parsing."""
    s = _session(state)
    return all(_parses(p) for p in [state, *(state.with_name(c.format(s)) for c in COMPANIONS)])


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
        if is_whole(state):
            _snapshot(state, snap)
            if (snap / state.name).is_file():
                done.append(state)
    return done


def put_back_whole(exp_dir: str | os.PathLike) -> list[Path]:
    """Replace the state files of each session of ``exp_dir`` whose checkpoint is not
    whole by its snapshot's, where there is one. Returns the experiment states
    replaced."""
    replaced = []
    for state in _states(Path(exp_dir)):
        snap = snapshot_dir(state)
        if not snap.is_dir():
            snap = snap.with_name(snap.name + ".old")  # a swap cut short
        if not (snap / state.name).is_file() or is_whole(state):
            continue
        for f in sorted(snap.iterdir()):
            os.replace(f, state.parent / f.name)
        snap.rmdir()
        replaced.append(state)
    return replaced


def set_aside_partial(exp_dir: str | os.PathLike) -> list[Path]:
    """Move the state files of each session of ``exp_dir`` whose checkpoint is not
    whole, and that has no snapshot to put back, into ``.partial-<session>`` (kept,
    not deleted; Tune then sees no state to restore). Returns the experiment states
    moved; call it after :func:`put_back_whole`."""
    moved = []
    for state in _states(Path(exp_dir)):
        if is_whole(state):
            continue
        aside = state.with_name(f".partial-{_session(state)}")
        aside.mkdir(exist_ok=True)
        for f in session_files(state):
            os.replace(f, aside / f.name)
        moved.append(state)
    return moved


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


# The run directories of trials Tune's state does not hold. A trial that started
# after Tune's last whole checkpoint (above) is unknown to the restored sweep, which
# asks its searcher for another; the trial's own run directory stays behind.
TRAINED = ("state.ckpt", "curves.csv", "result.json", "best.ckpt")


def set_aside_forgotten(runs_dir: str | os.PathLike, trials: set[str]
                        ) -> list[tuple[Path, Path | None]]:
    """Take each directory under ``runs_dir`` named for no trial in ``trials`` out of
    it: removed when it holds nothing its trial trained or evaluated (its config and a
    dead lock at most: stopped as it started), else moved to ``forgotten/`` beside
    ``runs_dir``. Returns ``(directory, where it went or None)`` for each."""
    runs = Path(runs_dir)
    done: list[tuple[Path, Path | None]] = []
    for run in sorted(runs.iterdir()) if runs.is_dir() else []:
        if not run.is_dir() or run.name in trials:
            continue
        trained = any((run / n).exists() for n in TRAINED) or any(
            p.is_dir() for p in run.iterdir())
        if not trained:
            shutil.rmtree(run)
            done.append((run, None))
        else:
            dest = runs.parent / "forgotten" / run.name
            dest.parent.mkdir(exist_ok=True)
            os.replace(run, dest)
            done.append((run, dest))
    return done
