"""Small helpers shared by the ``reload`` subcommands."""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` to stderr, on one line, and exit with ``code`` (no
    traceback)."""
    message = " ".join(str(message).split())
    Console(stderr=True).print(f"[bold red]error:[/] {escape(message)}", highlight=False,
                               soft_wrap=True)
    raise typer.Exit(code)


def expected_errors() -> tuple[type[BaseException], ...]:
    """The errors a command reports as one ``error:`` line (exit 2) rather than a
    traceback: bad input, not bugs. Imported lazily (some pull in JAX)."""
    from reload.ckpt import CheckpointError
    from reload.evaluate.harness import PolicyError
    from reload.sim.params import ParamError
    from reload.train.config import ConfigError

    return (CheckpointError, ConfigError, ParamError, PolicyError, ValueError, OSError)


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.strerror}: {e.filename}"
    return str(e) or type(e).__name__


class _Signals:
    """Where the command stands with SIGTERM and SIGINT: ``active`` inside
    :func:`interruptible`, ``unwinding`` while an :class:`Interrupted` is on its way
    to :func:`guard`."""

    active = 0
    unwinding = False


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT (Ctrl-C) arrived: raised in the main thread so that the
    command unwinds as from Ctrl-C (its ``finally`` blocks and locks release, a
    write cut short leaves only its temporary file, which is removed).

    Python drops an exception in a few places without a trace: C code that clears
    errors (``PyObject_HasAttr``, ``PyDict_GetItem`` running a Python ``__eq__``), a
    gc callback or ``__del__`` (JAX's ``_xla_gc_callback``, seen in a test). A
    command whose interruption was dropped would run on to its end and exit 0 (seen
    in CI). So an Interrupted that is freed before :func:`guard` reported it sends
    its signal again, from a timer thread (a finaliser may run in any thread, and a
    signal raises in the main thread at its next step)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.reported = False

    def __del__(self):
        if self.reported or not _Signals.active:
            return
        _Signals.unwinding = False
        threading.Timer(0.01, os.kill, (os.getpid(), self.signum)).start()


INTERRUPTED = ("{name}: stopped; every checkpoint and result file written is whole (rerun "
               "the same command to continue: train and sweep with --resume, reproduce and "
               "evaluate as they were)")


def _raise_interrupted(signum, frame):
    # one interruption: a second signal while the command unwinds is ignored, so
    # that the cleanup itself is not cut short (SIGKILL still ends it)
    if _Signals.unwinding:
        return
    _Signals.unwinding = True
    raise Interrupted(signum)


def _quiet_for_interrupted(previous_hook: Callable) -> Callable:
    """A ``sys.unraisablehook`` that prints nothing for an :class:`Interrupted` (it
    is sent again when freed, see there) and passes anything else on."""

    def hook(unraisable):
        if not isinstance(unraisable.exc_value, Interrupted):
            previous_hook(unraisable)

    return hook


@contextlib.contextmanager
def interruptible():
    """Within: SIGTERM and SIGINT raise :class:`Interrupted` (main thread only;
    elsewhere nothing changes), also when Python dropped the first one (see
    :class:`Interrupted`); the old handlers are restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _raise_interrupted) for s in (signal.SIGTERM, signal.SIGINT)}
    old_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_for_interrupted(old_hook)
    _Signals.active += 1
    _Signals.unwinding = False
    try:
        yield
    finally:
        _Signals.active -= 1
        sys.unraisablehook = old_hook
        for s, h in old.items():
            signal.signal(s, h)


def guard(fn: Callable) -> Callable:
    """Wrap a command so that an expected error (see :func:`expected_errors`) ends it
    with ``error: ...`` on stderr and exit code 2, and SIGTERM or Ctrl-C with one line
    and exit code 128 + the signal's number (143, 130); anything else keeps its
    traceback."""
    if getattr(fn, "_reload_guarded", False):
        return fn

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            with interruptible():
                return fn(*args, **kwargs)
        except KeyboardInterrupt as e:
            if isinstance(e, Interrupted):
                e.reported = True
            signum = getattr(e, "signum", signal.SIGINT)
            fail(INTERRUPTED.format(name=signal.Signals(signum).name), 128 + signum)
        except Exception as e:
            if isinstance(e, expected_errors()):
                fail(_message(e))
            raise

    wrapper._reload_guarded = True  # type: ignore[attr-defined]
    return wrapper
