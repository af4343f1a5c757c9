"""A generic cached pipeline: stages with a config and dependencies, each run
once and skipped while its key is unchanged.

A stage's key is a hash of its config, the package version and its
dependencies' keys. Its output lives in ``OUT/stages/<name>/`` with a
``stage.json`` holding that key; a stage whose ``stage.json`` matches is skipped.
A stage is built in ``OUT/stages/.<name>.tmp`` and renamed into place when it
has finished, so its output is never half-written. A stage's scratch folder is
``OUT/work/<name>-<key>/``: it survives a killed run (so the stage can resume
from it), is removed when the stage finishes, and ``OUT/work/`` goes once
nothing is left in it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from reload.fileio import atomic_write_json, lock_run_dir


@dataclasses.dataclass
class Stage:
    """One step of a :class:`Pipeline`: ``run(tmp, deps, work)`` writes its output into
    ``tmp``, reads its dependencies' outputs from ``deps`` (``{name: directory}``), may
    keep resumable state in ``work`` and returns the metadata stored in its
    ``stage.json``. ``key`` is set by the pipeline."""

    name: str
    config: dict[str, Any]
    deps: list[str]
    run: Callable[[Path, dict[str, Path], Path], dict[str, Any]]
    key: str = ""


def stage_hash(obj: Any) -> str:
    """A short, stable hash of a JSON-able config (a stage's cache key)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


class Pipeline:
    """Stages (in dependency order) run into ``out/stages/``, each skipped while its
    key is unchanged; ``log`` gets a line per stage skipped, started and finished."""

    def __init__(self, out: Path, stages: list[Stage], log: Callable[[str], None] = print,
                 progress: bool = False):
        from reload import __version__

        self.out, self.log, self.progress = out, log, progress
        self.stages = {s.name: s for s in stages}
        for s in stages:  # in dependency order
            s.key = stage_hash({"config": s.config, "version": __version__,
                           "deps": [self.stages[d].key for d in s.deps]})

    def stage_dir(self, name: str) -> Path:
        return self.out / "stages" / name

    def is_done(self, name: str) -> bool:
        marker = self.stage_dir(name) / "stage.json"
        if not marker.is_file():
            return False
        try:
            return json.loads(marker.read_text()).get("key") == self.stages[name].key
        except (OSError, json.JSONDecodeError):
            return False

    def run(self, only: list[str] | None = None) -> dict[str, dict]:
        """Run the wanted stages (and their dependencies) that are not up to date.
        Holds ``OUT/.reload.lock`` meanwhile: a second live pipeline on the same
        ``OUT`` raises :class:`reload.fileio.RunDirBusy`."""
        with lock_run_dir(self.out):
            wanted = set(self.stages) if not only else self._with_deps(only)
            if not self.progress:
                return self._run(wanted, lambda done, name: None)
            from reload.progress import ProgressBar, heartbeat

            # one bar over the stages (a rich bar on a terminal, redrawn while a stage
            # runs; plain lines elsewhere), the stages' own lines above it
            bar = ProgressBar("reproduce", len(wanted), "stages", status="starting")
            stop = heartbeat(bar)
            try:
                return self._run(wanted, lambda done, name: bar.update(done, name))
            finally:
                stop()
                bar.close()

    def _run(self, wanted: set[str], step: Callable[[int, str], None]) -> dict[str, dict]:
        records: dict[str, dict] = {}
        for name, st in self.stages.items():
            if name not in wanted:
                continue
            step(len(records), name)
            final = self.stage_dir(name)
            if self.is_done(name):
                self.log(f"[{name}] up to date ({st.key}), skipped")
                records[name] = json.loads((final / "stage.json").read_text())
                continue
            self.log(f"[{name}] running ({st.key})")
            tmp = final.parent / f".{name}.tmp"
            if tmp.exists():
                shutil.rmtree(tmp)
            tmp.mkdir(parents=True)
            work = self.out / "work" / f"{name}-{st.key}"
            t0 = time.perf_counter()
            meta = st.run(tmp, {d: self.stage_dir(d) for d in st.deps}, work)
            record = {"name": name, "key": st.key, "config": st.config, "deps": st.deps,
                      "wall_time_s": time.perf_counter() - t0,
                      "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
                      # how busy the machine was: wall times on a shared machine are
                      # upper bounds (1-minute load average when the stage finished)
                      "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                      "meta": meta}
            atomic_write_json(tmp / "stage.json", record)
            if final.exists():
                shutil.rmtree(final)
            os.replace(tmp, final)
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
            self.log(f"[{name}] done in {record['wall_time_s']:.1f} s")
            records[name] = record
        step(len(records), "done")
        try:  # training's scratch folder, once every run in it has moved into its stage
            (self.out / "work").rmdir()
        except OSError:  # absent, or a killed run's state waiting to be resumed
            pass
        return records

    def _with_deps(self, names: list[str]) -> set[str]:
        unknown = [n for n in names if n not in self.stages]
        if unknown:
            raise ValueError(f"unknown stage(s) {unknown}; stages: {list(self.stages)}")
        out: set[str] = set()
        todo = list(names)
        while todo:
            n = todo.pop()
            if n not in out:
                out.add(n)
                todo.extend(self.stages[n].deps)
        return out


class Heartbeat:
    """Progress lines for a long call: ``say(line)`` now, and every ``every`` seconds
    ``line_of(elapsed)`` from a thread until the block ends."""

    def __init__(self, line_of: Callable[[float], str], every: float = 20.0):
        import threading

        self.line_of, self.every = line_of, every
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            say(self.line_of(time.perf_counter() - self.t0))

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def file_digest(path: Path) -> str:
    """A short hash of a file's bytes (``"missing"`` if there is none): what a stage's
    key holds of a file it reads."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else "missing"


def say(line: str) -> None:
    """One progress line on stderr."""
    print(line, file=sys.stderr, flush=True)

