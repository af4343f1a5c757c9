"""``reload detector train``: train the learned detector (see
:func:`reload.train.detector.train_detector`); ``reload detector calibrate``: fit
the formula's parameters to a detector (:mod:`reload.evaluate.calibrate`)."""

from __future__ import annotations

from pathlib import Path

import typer

CALIBRATE_SCENES = 10_000  # reload.evaluate.calibrate.DEFAULT_SCENES (not imported: JAX)


def register(app: typer.Typer) -> None:
    det = typer.Typer(help="The learned detector (detector=learned): train its classifier "
                      "on camera renders.", no_args_is_help=True)

    @det.command("train")
    def train_cmd(
        out: Path = typer.Option(Path("runs/detector/learned-detector.msgpack"), "--out",
                                 help="weights file (.msgpack); its provenance goes beside "
                                 "it as .json"),
        steps: int = typer.Option(3500, "--steps", min=1,
                                  help="training steps (the shipped weights: 3500)"),
        batch: int = typer.Option(128, "--batch", min=1, help="renders per step"),
        seed: int = typer.Option(0, "--seed", help="seed of the weights and of every render"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress lines"),
    ) -> None:
        """Train the classifier on renders it makes itself; writes weights + provenance."""
        from reload.train.detector import train_detector

        command = (f"reload detector train --steps {steps} --batch {batch} --seed {seed} "
                   f"--out {out}")
        try:
            res = train_detector(out, steps=steps, batch=batch, seed=seed,
                                 progress=not quiet, command=command)
        except (ValueError, OSError) as e:  # bad input: one error line, as cliutil.fail
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(2) from None
        s = res.summary
        typer.echo(f"weights: {res.weights}  provenance: {res.provenance}")
        typer.echo(f"test accuracy {s['accuracy']:.3f} (near/front {s['accuracy_near_front']:.3f})"
                   f", ECE {s['ece']:.3f}, {s['train_s']:.0f} s of training")

    @det.command("calibrate")
    def calibrate_cmd(
        detector: str = typer.Option(None, "--detector", help="the detector to measure: any "
                                     "registered name (formula, learned, ...) [default: "
                                     "learned, or -e detector=NAME]"),
        env_option: list[str] = typer.Option(None, "--env-option", "-e", help="SimParams "
                                             "field KEY=VALUE or @FILE (repeatable): the "
                                             "world the scenes are drawn in"),
        scenes: int = typer.Option(CALIBRATE_SCENES, "--scenes", help="single-target "
                                   "scenes to measure"),
        seed: int = typer.Option(0, "--seed", help="seed of the scenes and the detector's "
                                 "draws"),
        out: Path = typer.Option(None, "--out", help="directory for params.yaml (the fit, "
                                 "for -e @FILE), calibration.json and calibration.png "
                                 "[default: runs/calibrate/DETECTOR]"),
    ) -> None:
        """Measure a detector on single-target scenes and fit the formula to it."""
        try:
            _calibrate(detector, env_option, scenes, seed, out)
        except (ValueError, OSError) as e:  # bad input: one error line, as cliutil.fail
            typer.echo("error: " + " ".join(str(e).split()), err=True)
            raise typer.Exit(2) from None

    app.add_typer(det, name="detector")


def _calibrate(detector: str | None, env_option: list[str] | None, scenes: int, seed: int,
               out: Path | None) -> None:
    import re

    from reload.sim.params import SimParams, parse_options

    opts = parse_options(env_option, where="--env-option")
    if detector is not None and opts.get("detector", detector) != detector:
        raise ValueError(f"--detector {detector!r} and -e detector={opts['detector']!r} differ")
    name = detector or opts.get("detector") or "learned"
    params = SimParams().replace(**dict(opts, detector=name))
    if scenes < 1:
        raise ValueError(f"--scenes must be at least 1, got {scenes}")
    from reload.evaluate import calibrate, calibration_file
    from reload.render.calibration import calibration_figure

    out = out if out is not None else Path("runs/calibrate") / re.sub(r"[^\w.-]+", "-", name)
    calibration_file.check_out_dir(out)
    base = {k: v for k, v in opts.items() if k != "detector"}
    command = " ".join(["reload detector calibrate", f"--detector {name}",
                        *(f"-e {o}" for o in env_option or []), f"--scenes {scenes}",
                        f"--seed {seed}", f"--out {out}"])
    report = calibrate.calibrate(params, scenes, seed)
    p, t = calibration_file.write(out, report, params, base, command)
    fig = calibration_figure(report, out / calibration_file.FIGURE_NAME)
    _print_fit(report, name)
    typer.echo(f"params: {p}  tables: {t}  figure: {fig}")
    typer.echo(f"use the fit: reload evaluate -e @{p}   (or --world @{p} in reload train)")


def _print_fit(report: dict, name: str) -> None:
    fit, thesis = report["fit"], report["fit"]["thesis"]
    se = fit["se"]
    wsum = thesis["distance_weight"] + thesis["orientation_weight"]
    rows = [("distance_weight", wsum * se["share"]), ("orientation_weight", wsum * se["share"]),
            ("distance_falloff", se["distance_falloff"]), ("noise_std", se["noise_std"])]
    typer.echo(f"detector {name!r}: {fit['detections']:,} detections in {report['scenes']:,} "
               f"scenes, {fit['bins']} bins; rms residual {fit['rms']:.4f}")
    for k, s in rows:
        typer.echo(f"  {k:<18} fitted {fit['values'][k]:8.4f} +- {s:.4f}   thesis {thesis[k]:g}")
    rate = report["tables"]["measured"]["overall"]["detection_rate"]
    typer.echo(f"  detection rate     {rate:.4f} of the targets in view")
    if rate < 1.0:
        by = [v for v in report["tables"]["measured"]["by_distance"]["detection_rate"]
              if v is not None]
        typer.echo(f"  note: this detector misses targets in view (by distance: "
                   f"{min(by):.3f} to {max(by):.3f}); the fitted formula world always "
                   "detects them (calibration.json holds the measured curve)")
