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


_COMMAND_MODULES = [
    "reload.evaluate.cli",
    "reload.reproduce",
    "reload.render.cli",
    "reload.train.cli",
    "reload.train.sweep_cli",
    "reload.train.detector_cli",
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
