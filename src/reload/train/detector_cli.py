"""``reload detector train``: train the learned detector (see
:func:`reload.train.detector.train_detector`)."""

from __future__ import annotations

from pathlib import Path

import typer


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
        typer.echo(f"weights: {res.weights}  provenance: {res.provenance}  (use them: "
                   f"-e detector=learned:{res.weights})")
        typer.echo(f"test accuracy {s['accuracy']:.3f} (near/front {s['accuracy_near_front']:.3f})"
                   f", ECE {s['ece']:.3f}, {s['train_s']:.0f} s of training")

    app.add_typer(det, name="detector")
