"""Progress of a long command: a rich bar on a terminal, plain lines elsewhere.

On a terminal the bar (rich's) shows a spinner, the task and its status (``compiling``
until the first unit of work is done), the bar, done/total, the rate, the time spent
and the ETA, and redraws itself four times a second, so it moves while XLA compiles
or a batch runs. When the output is not a terminal (a pipe, a log file, CI) it prints
a plain line at most every ``every`` seconds, one when the status changes, and a last
one when the task ends: a log that grows, without escape codes."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import IO

from rich.markup import escape


def _plain_time(s: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(max(s, 0.0)))


class ProgressBar:
    """``update(done, status=None)`` as the work goes, ``close()`` at its end (or use it
    as a context manager). ``file`` defaults to stderr; ``terminal`` to whether that
    is one (``True`` forces the bar, e.g. for a test)."""

    def __init__(self, description: str, total: int, unit: str = "it", *,
                 status: str = "compiling", file: IO[str] | None = None,
                 terminal: bool | None = None, every: float = 20.0):
        self.description, self.total, self.unit, self.every = description, total, unit, every
        self.file = file if file is not None else sys.stderr
        self.status = status
        self.done = 0
        self._t0 = time.perf_counter()
        self._last_line, self._last_status = -float("inf"), None
        self._lock = threading.Lock()
        if terminal is None:
            terminal = bool(getattr(self.file, "isatty", lambda: False)())
        self._bar = self._task = self._rate = None
        if terminal:
            self._start_bar()
        else:
            self._line(force=True)

    def _start_bar(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            SpinnerColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        console = Console(file=self.file, force_terminal=True)
        self._bar = Progress(
            SpinnerColumn(), TextColumn("{task.description}"),
            TextColumn("[dim]{task.fields[status]}"), BarColumn(bar_width=16),
            MofNCompleteColumn(), TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
            TextColumn("ETA"), TimeRemainingColumn(), console=console,
            refresh_per_second=4, transient=False)
        self._task = self._bar.add_task(escape(self.description), total=self.total,
                                        status=self.status, rate="")
        self._bar.start()

    def rate(self) -> float:
        """Units per second: the caller's (``update(rate=...)``), else since the start
        (0 before the first unit)."""
        if self._rate is not None:
            return self._rate
        dt = time.perf_counter() - self._t0
        return self.done / dt if dt > 0 and self.done else 0.0

    def update(self, done: int, status: str | None = None, rate: float | None = None) -> None:
        """``done`` units so far; ``status`` a word or two (``running``); ``rate`` the
        caller's own measure of units per second (e.g. without the compilation)."""
        with self._lock:
            if rate is not None:
                self._rate = rate
            changed = status is not None and status != self.status
            self.done = min(max(int(done), 0), self.total)
            if status is not None:
                self.status = status
            if self._bar is not None:
                r = self.rate()
                self._bar.update(self._task, total=self.total, completed=self.done,
                                 status=escape(self.status),
                                 rate=f"{r:,.1f} {self.unit}/s" if r else "")
            else:
                self._line(force=changed or self.done >= self.total)

    def _line(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_line < self.every:
            return
        self._last_line, self._last_status = now, self.status
        spent = now - self._t0
        r = self.rate()
        eta = _plain_time((self.total - self.done) / r) if r else "?"
        print(f"{self.description}: {self.done:,}/{self.total:,} {self.unit} "
              f"({100 * self.done / max(self.total, 1):.0f}%) {self.status}, "
              f"{r:,.1f} {self.unit}/s, {_plain_time(spent)} spent, ETA {eta}",
              file=self.file, flush=True)

    def tick(self) -> None:
        """A plain line if ``every`` seconds passed without one (call it from a loop or
        a watchdog); nothing on a terminal, where the bar redraws itself."""
        if self._bar is None:
            with self._lock:
                self._line()

    def close(self) -> None:
        with self._lock:
            if self.done >= self.total:
                self.status = "done"
            if self._bar is not None:
                self._bar.update(self._task, status=escape(self.status))
                self._bar.stop()
                self._bar = None
            elif self.done < self.total or self._last_status != self.status:
                self._line(force=True)

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def heartbeat(bar: ProgressBar, period: float = 1.0) -> Callable[[], None]:
    """Call ``bar.tick()`` every ``period`` seconds from a daemon thread (plain lines
    keep coming while one long call, a compilation or a batch, runs); returns the
    function that stops it."""
    stop = threading.Event()

    def run() -> None:
        while not stop.wait(period):
            bar.tick()

    threading.Thread(target=run, daemon=True).start()
    return stop.set


def started_bar(show: bool, description: str, total: int,
                unit: str = "it") -> tuple[ProgressBar | None, Callable[[], None]]:
    """``(bar, stop)``: a :class:`ProgressBar` with its :func:`heartbeat` running and
    the function that ends both, or ``(None, a no-op)`` when ``show`` is false."""
    if not show:
        return None, lambda: None
    bar = ProgressBar(description, total, unit)
    stop_beat = heartbeat(bar)

    def stop() -> None:
        stop_beat()
        bar.close()

    return bar, stop


def line_sayer(progress: bool | Callable[[str], None] | None) -> Callable[[str], None]:
    """Where a command's progress lines go: stderr for ``True``, the given function,
    or nowhere (``False`` or None)."""
    if progress is True:
        return lambda s: print(s, file=sys.stderr, flush=True)
    return progress or (lambda s: None)
