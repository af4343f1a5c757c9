"""``reload detector train``: train a detector (see
:func:`reload.train.detector.train_detector` for ``--model learned``, the icon
classifier, and :func:`reload.train.frames_detector.train_frames_detector` for
``--model frames``, the box detector on camera frames, and
:func:`reload.train.frames_yolo.train_yolo` for ``--model yolo``, an ultralytics
YOLO model on those frames); ``reload detector
calibrate``: fit the formula's parameters to a detector
(:mod:`reload.evaluate.calibrate`)."""

from __future__ import annotations

from pathlib import Path

import typer

#: per model: (default weights file, default steps, default batch)
MODELS = {"learned": (Path("runs/detector/learned-detector.msgpack"), 3500, 128),
          "frames": (Path("runs/detector/frames-detector.msgpack"), 1500, 32),
          "yolo": (Path("runs/detector/yolo-frames.pt"), 0, 64)}
YOLO_FRAMES, YOLO_EPOCHS = 10_000, 15  # reload.train.frames_yolo.train_yolo's defaults
CALIBRATE_SCENES = 10_000  # reload.evaluate.calibrate.DEFAULT_SCENES (not imported: JAX)


def register(app: typer.Typer) -> None:
    det = typer.Typer(help="The learned detectors: train the icon classifier "
                      "(detector=learned), the box detector on camera frames "
                      "(detector=frames) or YOLOv8n on them (detector=yolo-frames:PATH); "
                      "calibrate the formula to a detector.",
                      no_args_is_help=True)
    _add_train(det)
    _add_calibrate(det)
    app.add_typer(det, name="detector")


def _add_train(det: typer.Typer) -> None:
    @det.command("train")
    def train_cmd(
        model: str = typer.Option("learned", "--model",
                                  help="learned: the classifier of icons (detector=learned); "
                                  "frames: the box detector on camera frames "
                                  "(detector=frames); yolo: ultralytics YOLOv8n from its "
                                  "config on those frames (detector=yolo-frames:PATH; the "
                                  "yolo extra)"),
        out: Path = typer.Option(None, "--out",
                                 help="weights file (.msgpack; yolo: .pt); its provenance goes "
                                 "beside it as .json [default: "
                                 "runs/detector/MODEL-detector.msgpack, yolo-frames.pt]"),
        steps: int = typer.Option(None, "--steps", min=0,
                                  help="training steps [default: learned 3500, frames 1500; "
                                  "frames with --init: 0 evaluates and fits the class "
                                  "temperature only]"),
        batch: int = typer.Option(None, "--batch", min=1,
                                  help="renders or frames per step [default: learned 128, "
                                  "frames 32, yolo 64]"),
        frames: int = typer.Option(None, "--frames", min=2, help="--model yolo: frames "
                                   f"written to train on [default: {YOLO_FRAMES:,}]"),
        epochs: int = typer.Option(None, "--epochs", min=1, help="--model yolo: passes over "
                                   f"them [default: {YOLO_EPOCHS}]"),
        seed: int = typer.Option(0, "--seed", help="seed of the weights and of every render"),
        init: Path = typer.Option(None, "--init", help="--model frames: start from this "
                                  "weights file (fine-tuning) instead of fresh weights"),
        lr: float = typer.Option(None, "--lr", min=0.0, help="--model frames: Adam's first "
                                 "learning rate, cosine-decayed [default: 3e-3]"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress lines"),
    ) -> None:
        """Train a detector on images it renders itself; writes weights + provenance."""
        if model not in MODELS:
            typer.echo(f"error: --model {model!r}: must be one of {sorted(MODELS)}", err=True)
            raise typer.Exit(2)
        d_out, d_steps, d_batch = MODELS[model]
        out = d_out if out is None else out
        steps_given, steps = steps is not None, d_steps if steps is None else steps
        batch = d_batch if batch is None else batch
        flag = "" if model == "learned" else f"--model {model} "
        command = (f"reload detector train {flag}--steps {steps} --batch {batch} "
                   f"--seed {seed} --out {out}")
        wrong = _misplaced_option(model, steps_given, init, lr, frames, epochs)
        if wrong:
            typer.echo(f"error: {wrong}", err=True)
            raise typer.Exit(2)
        if model == "yolo":
            frames = YOLO_FRAMES if frames is None else frames
            epochs = YOLO_EPOCHS if epochs is None else epochs
            command = (f"reload detector train --model yolo --frames {frames} --epochs "
                       f"{epochs} --batch {batch} --seed {seed} --out {out}")
        command += (f" --init {init}" if init is not None else "") + (
            f" --lr {lr:g}" if lr is not None else "")
        try:
            if model == "frames":
                _train_frames(out, steps, batch, seed, quiet, command, init, lr)
            elif model == "yolo":
                _train_yolo(out, frames, epochs, batch, seed, quiet, command)
            else:
                _train_learned(out, steps, batch, seed, quiet, command)
        except (ValueError, OSError) as e:  # bad input: one error line, as cliutil.fail
            typer.echo(f"error: {' '.join(str(e).split())}", err=True)
            raise typer.Exit(2) from None


def _add_calibrate(det: typer.Typer) -> None:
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


def _misplaced_option(model: str, steps_given: bool, init, lr, frames, epochs) -> str | None:
    """What is wrong with the options given for ``model``, or None."""
    if model != "frames" and (init is not None or lr is not None):
        return "--init and --lr are for --model frames"
    if model != "yolo" and (frames is not None or epochs is not None):
        return "--frames and --epochs are for --model yolo"
    if model == "yolo" and steps_given:
        return "--model yolo trains --epochs over --frames, not --steps"
    return None


def _train_learned(out, steps, batch, seed, quiet, command) -> None:
    from reload.train.detector import train_detector

    res = train_detector(out, steps=steps, batch=batch, seed=seed, progress=not quiet,
                         command=command)
    s = res.summary
    typer.echo(f"weights: {res.weights}  provenance: {res.provenance}  (use them: "
               f"-e detector=learned:{res.weights})")
    typer.echo(f"test accuracy {s['accuracy']:.3f} (near/front {s['accuracy_near_front']:.3f})"
               f", ECE {s['ece']:.3f}, {s['train_s']:.0f} s of training")


def _train_frames(out, steps, batch, seed, quiet, command, init=None, lr=None) -> None:
    from reload.sim.learned import DetectorWeightsError
    from reload.train.frames_detector import train_frames_detector

    extra = {} if lr is None else {"lr": lr}
    try:
        res = train_frames_detector(out, steps=steps, batch=batch, seed=seed, init=init,
                                    progress=not quiet, command=command, **extra)
    except DetectorWeightsError as e:
        raise ValueError(str(e)) from None
    s = res.summary
    typer.echo(f"weights: {res.weights}  provenance: {res.provenance}  (use them: "
               f"-e detector=frames:{res.weights})")
    typer.echo(f"held-out mAP@0.5 {s['map50']:.3f} on {s['eval']['frames']} frames, "
               f"{s['train_s']:.0f} s of training")


def _train_yolo(out, frames, epochs, batch, seed, quiet, command) -> None:
    from reload.train.frames_yolo import train_yolo

    res = train_yolo(out, frames=frames, epochs=epochs, batch=batch, seed=seed,
                     progress=not quiet, command=command)
    s = res.summary
    typer.echo(f"weights: {res.weights}  provenance: {res.provenance}  (use them: "
               f"-e detector=yolo-frames:{res.weights})")
    typer.echo(f"held-out mAP@0.5 {s['map50']:.3f} on {s['eval']['frames']} frames, "
               f"{s['train_s']:.0f} s of training")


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
