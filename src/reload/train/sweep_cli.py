"""``reload sweep``: a Ray Tune hyperparameter sweep (see :func:`reload.train.sweep.sweep`).

Expected errors (a bad search space, a bad argument) are :class:`ConfigError`s, which
the command line prints as one ``error:`` line with exit code 2."""

from enum import StrEnum
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    from reload.train.config import ALGORITHMS

    Algo = StrEnum("Algo", {a: a for a in ALGORITHMS})  # every algorithm train() knows

    @app.command("sweep")
    def sweep_cmd(
        algo: Algo | None = typer.Option(None, "--algo", help="the algorithm to tune "
                                         "(required unless --resume)"),
        space: Path | None = typer.Option(None, "--space", help="search-space YAML "
                                          "[default: reload/configs/sweeps/ALGO.yaml]"),
        trials: int | None = typer.Option(None, "--trials", min=1, help="number of trials "
                                          "(configs) to run (required unless --resume)"),
        out: Path = typer.Option(..., "--out", help="sweep directory: Ray's storage, every "
                                 "trial's run, the report and best.ckpt"),
        timesteps: int = typer.Option(1_000_000, "--timesteps", min=1,
                                      help="env steps per seed per trial"),
        seeds: int = typer.Option(1, "--seeds", min=1, help="K seeds per trial (vmapped)"),
        seed: int = typer.Option(0, "--seed", help="first training seed of every trial"),
        config: Path | None = typer.Option(None, "--config", help="base training config YAML "
                                           "the space's values are set on"),
        address: str | None = typer.Option(None, "--address", help="join this Ray cluster "
                                           "(e.g. 127.0.0.1:6379) instead of a local Ray"),
        resume: bool = typer.Option(False, "--resume", help="continue the sweep in --out "
                                    "(its saved arguments are used)"),
        cpus_per_trial: int | None = typer.Option(None, "--cpus-per-trial", min=1,
                                                  help="CPUs Ray reserves per trial "
                                                  "[default: min(cores, max(2, seeds))]"),
        concurrency: int | None = typer.Option(None, "--concurrency", min=1, help="trials at "
                                               "once [default: cluster CPUs / cpus-per-trial]"),
        grace: float = typer.Option(0.25, "--grace", help="ASHA's first rung, as a fraction "
                                    "of --timesteps"),
        baseline: bool = typer.Option(True, "--baseline/--no-baseline", help="first trial: "
                                      "the packaged (or --config) values"),
        search_seed: int = typer.Option(0, "--search-seed", help="Optuna's sampler seed"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress lines"),
        report_only: bool = typer.Option(False, "--report-only", help="only rewrite the "
                                         "table, plots, report.md and best.ckpt from --out's "
                                         "stored results (no Ray cluster)"),
    ) -> None:
        """Tune hyperparameters with Ray Tune (Optuna search, ASHA early stopping);
        writes a trial table, plots, report.md and the best trial's best.ckpt."""
        from reload.train.sweep import sweep, write_report

        if report_only:
            res = write_report(out)
            typer.echo(f"{len(res.trials)} trials; report: {res.report}")
            return
        res = sweep(algo.value if algo else None, space, trials, out, timesteps=timesteps,
                    seeds=seeds, seed=seed, config=config, address=address, resume=resume,
                    cpus_per_trial=cpus_per_trial, concurrency=concurrency, grace=grace,
                    baseline=baseline, search_seed=search_seed, progress=not quiet)
        best = res.best_trial
        if best is not None:
            typer.echo(f"best trial {best['trial']}: best return {best['best_return']:.1f} "
                       f"({best['status']}); checkpoint {res.best_checkpoint}")
        typer.echo(f"{len(res.trials)} trials; report: {res.report} "
                   f"({res.wall_time_s:.0f} s)")
