"""``reload play``, ``reload record`` and ``reload plot``."""

from __future__ import annotations

from pathlib import Path

import typer

from reload.cliutil import fail

_ENV_HELP = ("A SimParams field for the simulator, KEY=VALUE, or @FILE: a params file "
             "(repeatable), e.g. -e max_targets=3")


_SCENARIO_HELP = ("A scenario file (or a built-in scenario's name: cluttered-room, corridor, "
                  "open-field, two-rooms) instead of random worlds; repeat to draw one of "
                  "several per episode (docs/scenarios.md).")


def _params(env: list[str] | None, scenario: list[str] | None = None):
    from reload.sim.params import ParamError, SimParams, parse_options
    from reload.sim.scenarios import ScenarioError, scenario_params

    try:
        params = SimParams().replace(**parse_options(env, where="--env-option"))
    except ParamError as e:
        fail(f"--env-option: {e}" if not str(e).startswith("--env-option") else str(e))
    if scenario:
        try:
            params = scenario_params(scenario, params)
        except (ScenarioError, ParamError) as e:
            fail(f"--scenario: {e}")
    return params


def register(app: typer.Typer) -> None:
    """Add ``reload play``, ``record`` and ``plot`` to the command line."""
    _register_play(app)
    _register_record(app)
    _register_plot(app)


def _register_play(app: typer.Typer) -> None:
    @app.command("play")
    def play_cmd(
        seed: int = typer.Option(0, "--seed", "-s", help="Seed of the first episode (then +1)."),
        fps: int = typer.Option(15, "--fps", help="Frames per second of the window."),
        env: list[str] = typer.Option(None, "--env-option", "-e", metavar="KEY=VALUE",
                                     help=_ENV_HELP),
        keys: str = typer.Option(None, "--keys", help="A scripted key sequence instead of the "
                                 "keyboard, comma separated, e.g. 'up,up,left+up,space,esc' "
                                 "(for demos and headless checks)."),
        camera: bool = typer.Option(False, "--camera", help="Show the robot's first-person "
                                    "camera frame, with boxes and scores, and its view of "
                                    "each target beside the world."),
        scenario: list[str] = typer.Option(None, "--scenario", metavar="SCENARIO",
                                          help=_SCENARIO_HELP),
    ) -> None:
        """Drive the robot yourself: arrows = twist, space = stay, P = pause,
        R = new episode, Esc = quit. The episode's summary is printed at its end."""
        import os

        from reload.render.play import display_problem, play

        if keys is not None:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        problem = display_problem()
        if problem is not None:  # one line, not a wrapped panel: say what to do and stop
            fail(problem)
        script = [k for k in keys.split(",") if k.strip()] if keys is not None else None
        try:
            log = play(_params(env, scenario), seed=seed, fps=fps, scripted_keys=script,
                       camera=camera)
        except ValueError as e:
            fail(f"--keys: {e}")
        typer.echo(f"{sum(len(p) for p in log.poses)} steps over {len(log.poses)} episode(s)")


def _register_record(app: typer.Typer) -> None:
    @app.command("record")
    def record_cmd(
        out: Path = typer.Argument(..., help="Output video: OUT.mp4 or OUT.gif."),
        policy: str = typer.Option(..., "--policy", "-p", help="A policy name (random, "
                                   "handcrafted, planner, oracle, pretrained, pretrained-worlds, "
                                   "search, planner-search) or a checkpoint."),
        episodes: int = typer.Option(1, "--episodes", "-k", min=1, help="Episodes to record."),
        seed: int = typer.Option(0, "--seed", "-s", help="Evaluation seed: episode e is the "
                                 "harness's episode e of this seed."),
        fps: int = typer.Option(15, "--fps", min=1),
        max_steps: int = typer.Option(None, "--max-steps", min=1,
                                      help="Cut each episode after this many steps."),
        scale: float = typer.Option(None, "--scale", min=0.1, max=2.0,
                                    help="Frame scale (default 1 for mp4, 0.5 for gif)."),
        env: list[str] = typer.Option(None, "--env-option", "-e", metavar="KEY=VALUE",
                                     help=_ENV_HELP),
        camera: bool = typer.Option(False, "--camera", help="Add the robot's first-person "
                                    "camera frame, with boxes and scores, and its view of "
                                    "each target beside the world (frames 320 px wider)."),
        scenario: list[str] = typer.Option(None, "--scenario", metavar="SCENARIO",
                                          help=_SCENARIO_HELP),
    ) -> None:
        """Record videos of any policy with the scoreboard."""
        from reload.render.video import FORMATS, check_output, record

        if out.suffix.lower() not in FORMATS:
            fail(f"OUT {str(out)!r} must end in .mp4 or .gif")
        try:
            check_output(out)
        except ValueError as e:
            fail(f"OUT: {str(e).removeprefix('record: ')}")
        if scale is None:
            scale = 0.5 if out.suffix.lower() == ".gif" else 1.0
        try:
            res = record(policy, out, episodes=episodes, seed=seed,
                         params=_params(env, scenario), fps=fps, max_steps=max_steps,
                         scale=scale, camera=camera)
        except ValueError as e:
            fail(f"--policy: {e}")
        for s in res["episodes"]:
            pct = 100 * s["return"] / s["max_available"]
            typer.echo(f"episode {s['episode']}: {s['num_targets']} targets, {s['steps']} of "
                       f"{s['budget']} steps, return {s['return']:.1f} ({pct:.1f}% of max)")
        typer.echo(f"wrote {res['frames']} frames to {res['path']}")


def _register_plot(app: typer.Typer) -> None:
    @app.command("plot")
    def plot_cmd(
        results_dir: Path = typer.Argument(..., help="Directory searched for episodes.csv, "
                                           "paths.npz and curves.csv (recursively)."),
        out: Path = typer.Option(None, "--out", "-o", help="Figure directory "
                                 "(default RESULTS_DIR/figures)."),
    ) -> None:
        """Draw the thesis's figures (4.3, 5.1-5.9) from saved results, as PNG and PDF."""
        from reload.render.figures import plot_all

        if not results_dir.is_dir():
            fail(f"RESULTS_DIR {str(results_dir)!r} is not a directory")
        try:
            res = plot_all(results_dir, out)
        except ValueError as e:
            fail(str(e))
        made = 0
        for name, v in res.items():
            if isinstance(v, Path):
                made += 1
                typer.echo(f"{name}: {v} (+ .pdf)")
            else:
                typer.echo(f"{name}: {v}")
        typer.echo(f"{made} of {len(res)} figures drawn")
