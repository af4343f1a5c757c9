"""The ``reload`` command line (Typer). Each subpackage adds its commands in a
``register(app)`` function of its own ``cli`` module."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="reload",
    help="ReLOaD: RL-based active object detection in SimpleSim (simulate, evaluate, "
    "train, plan, render, reproduce the thesis).",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    pretty_exceptions_show_locals=False,
)


def _print_version(value: bool) -> None:
    if value:
        from reload import __version__

        typer.echo(f"reload {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="print the version and exit"),
) -> None:
    """ReLOaD: RL-based active object detection in SimpleSim."""
    _persistent_compilation_cache()


def _persistent_compilation_cache() -> None:
    """Keep XLA's compiled programs on disk between ``reload`` commands (JAX's own
    persistent cache, in ``$RELOAD_CACHE_DIR/jax``, by default
    ``~/.cache/reload/jax``, where the planner keeps its tables): most of a
    short command's time is compilation, the same programs every time (docs/speed.md).
    ``RELOAD_JAX_CACHE=0`` turns it off; a cache directory set in JAX's own
    configuration (``JAX_COMPILATION_CACHE_DIR``) is left as it is."""
    import os
    import sys
    from pathlib import Path

    if os.environ.get("RELOAD_JAX_CACHE", "1") == "0":
        return
    base = os.environ.get("RELOAD_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "reload")
    # the evaluation's rollouts compile in 0.2-8 s each; smaller programs are not worth a file
    min_secs = 0.2
    jax = sys.modules.get("jax")
    if jax is None:
        # JAX reads these when it is imported: so the command line imports no JAX
        # before a command needs it (``reload evaluate --help`` stays quick)
        if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
            os.environ["JAX_COMPILATION_CACHE_DIR"] = str(Path(base) / "jax")
            os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(min_secs)
        return
    if jax.config.jax_compilation_cache_dir:
        return
    jax.config.update("jax_compilation_cache_dir", str(Path(base) / "jax"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_secs)


_COMMAND_MODULES = [
    "reload.evaluate.cli",
    "reload.reproduce",
    "reload.render.cli",
    "reload.train.cli",
    "reload.train.sweep_cli",
    "reload.train.detector_cli",
    "reload.policies.cli",
]


def _register_all() -> None:
    import importlib

    from reload.cliutil import guard

    if not app.registered_commands:
        for mod in _COMMAND_MODULES:
            importlib.import_module(mod).register(app)
    for cmd in app.registered_commands:  # expected errors -> one ``error:`` line, exit 2
        cmd.callback = guard(cmd.callback)


def main() -> None:
    _register_all()
    app(prog_name="reload")  # also under ``python -m reload``


if __name__ == "__main__":
    main()
