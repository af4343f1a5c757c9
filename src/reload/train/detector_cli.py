"""``reload detector train``: train a detector (see
:func:`reload.train.detector.train_detector` for ``--model learned``, the icon
classifier, and :func:`reload.train.frames_detector.train_frames_detector` for
``--model frames``, the box detector on camera frames)."""

from __future__ import annotations

from pathlib import Path

import typer

#: per model: (default weights file, default steps, default batch)
MODELS = {"learned": (Path("runs/detector/learned-detector.msgpack"), 3500, 128),
          "frames": (Path("runs/detector/frames-detector.msgpack"), 1500, 32)}


def register(app: typer.Typer) -> None:
    det = typer.Typer(help="The learned detectors: train the icon classifier "
                      "(detector=learned) or the box detector on camera frames "
                      "(detector=frames).", no_args_is_help=True)

    @det.command("train")
    def train_cmd(
        model: str = typer.Option("learned", "--model",
                                  help="learned: the classifier of icons (detector=learned); "
                                  "frames: the box detector on camera frames "
                                  "(detector=frames)"),
        out: Path = typer.Option(None, "--out",
                                 help="weights file (.msgpack); its provenance goes beside "
                                 "it as .json [default: runs/detector/MODEL-detector.msgpack]"),
        steps: int = typer.Option(None, "--steps", min=1,
                                  help="training steps [default: learned 3500, frames 1500]"),
        batch: int = typer.Option(None, "--batch", min=1,
                                  help="renders or frames per step [default: learned 128, "
                                  "frames 32]"),
        seed: int = typer.Option(0, "--seed", help="seed of the weights and of every render"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress lines"),
    ) -> None:
        """Train a detector on images it renders itself; writes weights + provenance."""
        if model not in MODELS:
            typer.echo(f"error: --model {model!r}: must be one of {sorted(MODELS)}", err=True)
            raise typer.Exit(2)
        d_out, d_steps, d_batch = MODELS[model]
        out = d_out if out is None else out
        steps = d_steps if steps is None else steps
        batch = d_batch if batch is None else batch
        flag = "" if model == "learned" else f"--model {model} "
        command = (f"reload detector train {flag}--steps {steps} --batch {batch} "
                   f"--seed {seed} --out {out}")
        try:
            if model == "frames":
                _train_frames(out, steps, batch, seed, quiet, command)
            else:
                _train_learned(out, steps, batch, seed, quiet, command)
        except (ValueError, OSError) as e:  # bad input: one error line, as cliutil.fail
            typer.echo(f"error: {' '.join(str(e).split())}", err=True)
            raise typer.Exit(2) from None

    app.add_typer(det, name="detector")


def _train_learned(out, steps, batch, seed, quiet, command) -> None:
    from reload.train.detector import train_detector

    res = train_detector(out, steps=steps, batch=batch, seed=seed, progress=not quiet,
                         command=command)
    s = res.summary
    typer.echo(f"weights: {res.weights}  provenance: {res.provenance}")
    typer.echo(f"test accuracy {s['accuracy']:.3f} (near/front {s['accuracy_near_front']:.3f})"
               f", ECE {s['ece']:.3f}, {s['train_s']:.0f} s of training")


def _train_frames(out, steps, batch, seed, quiet, command) -> None:
    from reload.train.frames_detector import train_frames_detector

    res = train_frames_detector(out, steps=steps, batch=batch, seed=seed,
                                progress=not quiet, command=command)
    s = res.summary
    typer.echo(f"weights: {res.weights}  provenance: {res.provenance}")
    typer.echo(f"held-out mAP@0.5 {s['map50']:.3f} on {s['eval']['frames']} frames, "
               f"{s['train_s']:.0f} s of training")
