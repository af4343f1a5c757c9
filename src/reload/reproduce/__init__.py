"""``reload reproduce``: regenerate the thesis's Chapter 5 on one CPU.

The pipeline is a list of stages, each with a config and the stages it
depends on::

    train-sac, train-ppo, train-dqn, train-sac-absolute    (K seeds each, vmapped)
    eval-baselines  (random, hand-crafted, planner, oracle on the same episodes)
    eval-sac, eval-ppo, eval-dqn, eval-sac-absolute        (each run's best checkpoint)
    figures         (every figure of chapters 4 and 5)
    beyond          (hand-crafted, planner, pretrained and any checkpoints given in the
                     worlds past the thesis: walls, solid and unknown targets;
                     :mod:`reload.reproduce.beyond`)
    detector-loop   (the policies in the formula world, the formula calibrated to the
                     frames detector and the frames loop; docs/detector-loop.md,
                     :mod:`reload.reproduce.detector_loop`)
    report          (report.md and a self-contained report.html; both are copied
                     to OUT/, with the figures report.md links beside it)

The generic cache is :mod:`reload.reproduce.pipeline`, the thesis's numbers and
budgets are :mod:`reload.reproduce.thesis`, its stages :mod:`reload.reproduce.stages`
and the report :mod:`reload.reproduce.report`.

Caching: a stage's key is a hash of its config, the package version and its
dependencies' keys. Its output lives in ``OUT/stages/<name>/`` with a
``stage.json`` holding that key; a stage whose ``stage.json`` matches is skipped.
A stage is built in ``OUT/stages/.<name>.tmp`` and renamed into place when it
has finished, so its output is never half-written. Training works in
``OUT/work/<name>-<key>/`` and resumes from its last checkpoint if a run was
killed midway; ``OUT/work/`` is removed once nothing is left in it. Evaluation
stages print a line per policy started, batch finished and 20 s spent, to stderr.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from reload.reproduce.pipeline import Pipeline, Stage
from reload.reproduce.report import REPORT_SECTIONS, write_report
from reload.reproduce.stages import build_stages
from reload.reproduce.thesis import BASELINES, FULL, QUICK, THESIS, TRAIN_RUNS

__all__ = ["BASELINES", "FULL", "QUICK", "REPORT_SECTIONS", "THESIS", "TRAIN_RUNS", "Pipeline",
           "Stage", "build_stages", "register", "reproduce", "write_report"]


def reproduce(out: str | os.PathLike = "results/reproduce", quick: bool = False, seeds: int = 3,
              stages: list[str] | None = None, log: Callable[[str], None] = print,
              beyond_policies: list[str] | None = None,
              budget: dict[str, Any] | None = None, progress: bool = False,
              loop_policies: list[str] | None = None, loop_yolo: str | None = None
              ) -> Path:
    """Run (or resume) the pipeline; returns the path of ``report.md`` (or, when
    ``stages`` leaves the report out, of the last stage's directory's report: the
    ``beyond`` stage alone gives ``OUT/stages/beyond/beyond.md``).
    ``beyond_policies`` are checkpoints (``PATH`` or ``LABEL=PATH``) the ``beyond``
    stage evaluates beside the built-in policies; ``budget`` replaces the ``QUICK`` or
    ``FULL`` budgets (see :func:`build_stages`); ``progress``: a bar over the stages
    on stderr (:class:`reload.progress.ProgressBar`); ``loop_yolo``: a YOLO weights
    file whose frames loop the ``detector-loop`` stage adds as a world."""
    from reload.reproduce.beyond import parse_checkpoints

    if seeds < 1:
        raise ValueError(f"seeds={seeds}: must be >= 1")
    if loop_yolo is not None and not Path(loop_yolo).is_file():
        raise ValueError(f"--loop-yolo {loop_yolo!r}: no such weights file")
    out = Path(out)
    pipe = Pipeline(out, build_stages(quick, seeds, parse_checkpoints(beyond_policies), budget,
                                      parse_checkpoints(loop_policies, "--loop-policy"),
                                      loop_yolo),
                    log=log, progress=progress)
    t0 = time.perf_counter()
    pipe.run(stages)
    report = pipe.stage_dir("report") / "report.md"
    if not stages or "report" in stages:
        # report.md links its figures by bare name: they go beside it here too
        made = pipe.stage_dir("report")
        for f in ["report.md", "report.html", *sorted(p.name for p in made.glob("*.png"))]:
            shutil.copy(made / f, out / f)
        report = out / "report.md"
    elif stages == ["beyond"]:
        report = pipe.stage_dir("beyond") / "beyond.md"
    elif stages == ["detector-loop"]:
        report = pipe.stage_dir("detector-loop") / "worlds.md"
    log(f"finished in {time.perf_counter() - t0:.1f} s; report: {report}")
    return report


def register(app) -> None:
    import typer

    @app.command("reproduce")
    def reproduce_cmd(
        quick: bool = typer.Option(False, "--quick", help="short training and 100 episodes: "
                                   "the same code path in a few minutes"),
        out: Path = typer.Option(Path("results/reproduce"), help="output directory"),
        seeds: int = typer.Option(3, min=1, help="training seeds per algorithm"),
        stage: list[str] = typer.Option(None, "--stage", metavar="STAGE",
                                        help="run only this stage (and what "
                                        "it needs); repeatable; --stage beyond: only "
                                        "the table of docs/beyond.md"),
        beyond_policy: list[str] = typer.Option(None, "--beyond-policy", metavar="CKPT",
                                                help="a checkpoint "
                                                "(PATH or LABEL=PATH) the beyond stage "
                                                "evaluates with the built-in policies; "
                                                "repeatable"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress bar (the stages' "
                                   "lines stay)"),
        loop_policy: list[str] = typer.Option(None, "--loop-policy", metavar="CKPT",
                                              help="a checkpoint (PATH or LABEL=PATH) the "
                                              "detector-loop stage evaluates with the "
                                              "built-in policies; repeatable"),
        loop_yolo: Path = typer.Option(None, "--loop-yolo", metavar="WEIGHTS",
                                       help="a YOLO weights file (reload detector train "
                                       "--model yolo): the detector-loop stage adds its "
                                       "frames loop as a world (the yolo extra)"),
    ) -> None:
        """Train, evaluate, plot and report the thesis's Chapter 5 (cached, resumable)."""
        from reload.cliutil import fail

        try:
            report = reproduce(out, quick=quick, seeds=seeds, stages=stage or None,
                               beyond_policies=beyond_policy or None, progress=not quiet,
                               loop_policies=loop_policy or None,
                               loop_yolo=str(loop_yolo) if loop_yolo else None)
        except ValueError as e:
            fail(str(e))
        if report.name == "report.md":
            typer.echo(f"report: {report} (and {report.with_suffix('.html')})")
        else:
            typer.echo(f"report: {report}")
