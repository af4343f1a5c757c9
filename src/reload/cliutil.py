"""Small helpers shared by the ``reload`` subcommands."""

from __future__ import annotations

import functools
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


def guard(fn: Callable) -> Callable:
    """Wrap a command so that an expected error (see :func:`expected_errors`) ends it
    with ``error: ...`` on stderr and exit code 2; anything else keeps its traceback."""
    if getattr(fn, "_reload_guarded", False):
        return fn

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            if isinstance(e, expected_errors()):
                fail(_message(e))
            raise

    wrapper._reload_guarded = True  # type: ignore[attr-defined]
    return wrapper
