"""``reload export``: a trained policy's network as an ONNX model (see
:mod:`reload.policies.onnx_export`)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_cmd(
        policy: str = typer.Argument(..., help="a checkpoint (RUN_DIR/best.ckpt or a run "
                                     "directory), pretrained or pretrained-worlds"),
        out: Path = typer.Argument(..., help="the ONNX model to write (OUT.onnx); what it "
                                   "is goes beside it as OUT.json"),
        env_option: list[str] | None = typer.Option(
            None, "--env-option", "-e", metavar="KEY=VALUE",
            help="SimParams field as KEY=VALUE (repeatable) for the observations the model "
            "reads, e.g. -e max_targets=10 for a set network [default: the simulator it "
            "was trained on]"),
    ) -> None:
        """Export a trained network (MLP, set, GRU) to ONNX, to act without JAX."""
        import importlib.util

        from reload.cliutil import fail

        if importlib.util.find_spec("jax2onnx") is None:
            fail("reload export needs jax2onnx: pip install 'reload[onnx]'")
        from reload.policies import get_policy
        from reload.policies.onnx_export import export_onnx
        from reload.sim.params import parse_options

        pol = get_policy(policy)
        params = None
        if env_option and hasattr(pol, "sim"):  # anything else export_onnx refuses
            params = pol.sim.replace(**parse_options(env_option, where="--env-option"))
        info = export_onnx(pol, out, params)
        ins = ", ".join(info["inputs"])
        typer.echo(f"{out}: {info['policy']} ({info['network']['kind']} network) takes "
                   f"{ins} (float32, obs (B, {info['obs_size']}): the {info['observation']} "
                   f"observation) and gives {', '.join(info['outputs'])}; see {out}.json "
                   "and examples/onnx_policy.py")
