"""``reload train``: train SAC, PPO, DQN, or the set and recurrent PPO (see
:func:`reload.train.train`)."""

from enum import StrEnum
from pathlib import Path

import typer

from reload.train.backends import DEFAULT_BACKEND, selectable_backends


class Observation(StrEnum):
    relative = "relative"
    absolute = "absolute"
    relative_counts = "relative+counts"
    relative_counts_rays = "relative+counts+rays"
    relative_counts_map = "relative+counts+map"
    map = "map"
    map_counts = "map+counts"


def _choices() -> tuple[type[StrEnum], type[StrEnum]]:
    """The ``--algo`` and ``--backend`` choices: every algorithm and backend registered
    when the command is made (a plugin imported before registers its own)."""
    from reload.train.config import ALGORITHMS

    return (StrEnum("Algo", {a: a for a in ALGORITHMS}),
            StrEnum("Backend", {b: b for b in selectable_backends()}))


def register(app: typer.Typer) -> None:
    Algo, Backend = _choices()

    @app.command("train")
    def train_cmd(
        algo: Algo = typer.Option(..., "--algo", help="sac and ppo act on the continuous "
                                  "twist, dqn on the 5-action discrete variant; ppo-set "
                                  "and ppo-rnn are PPO over target sets, without and with "
                                  "memory, ppo-cnn the same PPO with a CNN over the map "
                                  "image (reload's own JAX PPO)"),
        timesteps: int = typer.Option(..., "--timesteps", min=1,
                                      help="env steps per seed"),
        seeds: int = typer.Option(1, "--seeds", min=1,
                                  help="K seeds, trained in parallel (vmap) with rejax"),
        seed: int = typer.Option(0, "--seed", help="first seed (seeds are seed..seed+K-1)"),
        config: Path | None = typer.Option(None, "--config", help="YAML file overriding the "
                                           "packaged hyperparameters (reload/configs/ALGO.yaml)"),
        out: Path | None = typer.Option(None, "--out", help="run directory "
                                        "[default: runs/ALGO-BACKEND-OBSERVATION]"),
        observation: Observation | None = typer.Option(
            None, "--observation", help="the observation format [default: relative; "
            "relative+counts for ppo-set; map+counts for ppo-cnn, which reads map or "
            "map+counts only]"),
        backend: Backend = typer.Option(Backend(DEFAULT_BACKEND), "--backend"),
        env_option: list[str] | None = typer.Option(
            None, "--env-option", "-e", metavar="KEY=VALUE",
            help="SimParams field as KEY=VALUE, or @FILE: a params file (repeatable), "
            "e.g. -e num_walls=4 or -e known_targets=false; observation and action are set "
            "by --observation and --algo"),
        world: list[str] | None = typer.Option(
            None, "--world", metavar="WORLD",
            help="train in a mix of worlds (repeatable; ppo-set, ppo-rnn, "
            "ppo-cnn): each is 'plain' or KEY=VALUE[,KEY=VALUE...] (or @FILE, a params "
            "file) on top of -e, e.g. "
            "--world plain --world solid_targets=true --world known_targets=false; the "
            "envs are split evenly among them; an empty --world '' is an error"),
        init: Path | None = typer.Option(
            None, "--init", help="start from this policy checkpoint's network (same algo "
            "and network; ppo-set, ppo-rnn, ppo-cnn): a fine-tune"),
        resume: bool = typer.Option(False, "--resume", help="continue the run in --out from "
                                    "its last checkpoint"),
        quiet: bool = typer.Option(False, "--quiet", help="no progress lines"),
        track: str | None = typer.Option(
            None, "--track", metavar="wandb", help="also log the TensorBoard scalars to "
            "Weights & Biases (pip install 'reload[track]'; WANDB_MODE=offline keeps them "
            "on disk)"),
    ) -> None:
        """Train a policy; writes checkpoints (best.ckpt), curves.csv and TensorBoard events."""
        from reload.cliutil import fail
        from reload.sim.params import ParamError, parse_options
        from reload.train import CheckpointError, ConfigError, train
        from reload.train.ppo_set import parse_world

        try:
            env_options = parse_options(env_option, where="--env-option") or None
            worlds = [parse_world(w) for w in world] if world else None
        except (ParamError, ConfigError) as e:
            fail(str(e))
        for key in ("observation", "action"):
            if key in (env_options or {}):
                fail(f"-e {key}=...: set by --observation / --algo, not -e")
        from reload.train.tracking import TrackingError, tracking

        run_config = {"algo": algo.value, "timesteps": timesteps, "seeds": seeds, "seed": seed,
                      "backend": backend.value, "env_options": env_options or {}}
        try:
            with tracking(track, run_config):
                res = train(algo.value, timesteps, seeds, config=config, out_dir=out,
                            observation=observation.value if observation else None,
                            backend=backend.value, resume=resume, progress=not quiet,
                            seed=seed, env_options=env_options, worlds=worlds, init=init)
        except (ConfigError, CheckpointError, ParamError, TrackingError) as e:
            fail(str(e))
        typer.echo(f"best checkpoint: {res.best_checkpoint} (seed {res.best_seed}, training "
                   f"evaluation {res.best_eval_return:.1f})")
        typer.echo(f"curves: {res.curves_csv}  tensorboard: {res.tensorboard_dir}")
        typer.echo(f"{res.steps:,} steps per seed x {len(res.seeds)} seeds in "
                   f"{res.wall_time_s:.0f} s ({res.env_steps_per_s:,.0f} env-steps/s)")
