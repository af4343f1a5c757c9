"""Result files say exactly what ran: the content hash of every input file, the
observation, action and detector each policy ran with, and refusals where a rerun
would mix or mislabel results (docs/reliability.md)."""

from __future__ import annotations

import hashlib
import json

import pytest
import yaml
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.evaluate import OutDirMismatch, run_evaluation
from reload.policies.trained import pretrained_path
from reload.sim.params import ParamError, parse_options
from reload.sim.scenarios import BUILTIN_DIR
from reload.train.config import ConfigError
from reload.train.ppo_set import parse_world

_register_all()
QUICK = ["max_budget=20", "min_budget=10"]  # short episodes: these tests are about files


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _subprocess_cli(*args):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "reload", *map(str, args)], text=True,
                          capture_output=True, env=dict(os.environ, JAX_PLATFORMS="cpu"))


def test_an_edited_scenario_file_is_refused_naming_the_file(tmp_path):
    from reload.sim.scenarios import ScenarioError, scenario_options

    scen = tmp_path / "corridor.yaml"
    scen.write_text((BUILTIN_DIR / "corridor.yaml").read_text())
    out = tmp_path / "out"
    args = ["evaluate", "-p", "random", "--episodes", "2", "--scenario", scen, "--out", out,
            "--quiet"]
    assert _cli(*args).exit_code == 0
    recorded = json.loads((out / "evaluation.json").read_text())["inputs"]
    assert recorded == {str(scen.resolve()): _sha(scen)}
    summary = json.loads((out / "random" / "summary.json").read_text())
    assert summary["inputs"] == recorded
    before = (out / "random" / "episodes.csv").read_bytes()
    assert "budget: 300" in scen.read_text()
    scen.write_text(scen.read_text().replace("budget: 300", "budget: 50"))
    # this process read the old content (its generator and compiled programs hold it)
    with pytest.raises(ScenarioError, match="edited since this process read it"):
        run_evaluation(["random"], episodes=2, env_options=scenario_options([str(scen)]))
    res = _subprocess_cli(*args)  # a new process reads the new content
    assert res.returncode == 2 and res.stderr.startswith("error:"), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert f"the content of '{scen.resolve()}' changed" in res.stderr
    assert (out / "random" / "episodes.csv").read_bytes() == before  # nothing touched
    # --overwrite replaces the old results with the new ones, recording the new hash
    res = _subprocess_cli(*args, "--overwrite")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "evaluation.json").read_text())["inputs"] == {
        str(scen.resolve()): _sha(scen)}
    budgets = (out / "random" / "episodes.csv").read_text().splitlines()[1].split(",")[4]
    assert budgets == "50"


def test_the_observation_that_ran_is_recorded_and_an_override_refused(tmp_path):
    with pytest.raises(ValueError, match="runs observation 'relative\\+counts', not the "
                                         "'absolute' asked for"):
        run_evaluation(["pretrained"], episodes=2, env_options=["observation=absolute"])
    res = _cli("evaluate", "-p", "pretrained", "--episodes", "2", "-e", "observation=absolute",
               "--out", tmp_path / "x")
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, res.output
    out = tmp_path / "out"
    run_evaluation(["pretrained", "random"], episodes=2, env_options=QUICK, out_dir=out)
    pols = json.loads((out / "evaluation.json").read_text())["policies"]
    ckpt = pretrained_path()
    assert pols["pretrained"] == {"observation": "relative+counts", "action": "continuous",
                                  "detector": "formula", "checkpoint": str(ckpt),
                                  "checkpoint_sha256": _sha(ckpt)}
    assert pols["random"] == {"observation": "relative", "action": "continuous",
                              "detector": "formula"}
    ran = json.loads((out / "pretrained" / "summary.json").read_text())["params"]
    assert ran["observation"] == "relative+counts"


def test_another_checkpoint_under_a_policy_name_is_refused(tmp_path):
    from reload.ckpt import read_file, write_file

    meta, net = read_file(pretrained_path())
    ckpt = tmp_path / "p.ckpt"
    write_file(ckpt, meta, net)
    out = tmp_path / "out"
    run_evaluation([str(ckpt)], episodes=2, env_options=QUICK, out_dir=out)
    write_file(ckpt, {**meta, "step": meta.get("step", 0) + 1}, net)  # another checkpoint
    with pytest.raises(OutDirMismatch, match="checkpoint_sha256"):
        run_evaluation([str(ckpt)], episodes=2, env_options=QUICK, out_dir=out)


def test_repeated_env_option_and_empty_world_are_errors():
    with pytest.raises(ParamError, match="fov is given twice"):
        parse_options(["fov=30", "fov=60"])
    assert parse_options(["fov=30", "max_targets=3"]) == {"fov": 30.0, "max_targets": 3}
    res = _cli("evaluate", "-p", "random", "-e", "fov=30", "-e", "fov=60", "--episodes", "2")
    assert res.exit_code == 2 and "fov is given twice" in res.output, res.output
    with pytest.raises(ConfigError, match="--world plain"):
        parse_world("")
    with pytest.raises(ConfigError, match="empty"):
        parse_world("  ")
    assert parse_world("plain") == {}
    res = _cli("train", "--algo", "ppo-set", "--timesteps", "10", "--world", "")
    assert res.exit_code == 2 and "--world '': empty" in res.output, res.output


def test_resume_refuses_a_directory_that_is_not_a_training_run(tmp_path):
    out = tmp_path / "ev"
    run_evaluation(["random"], episodes=2, env_options=QUICK, out_dir=out)
    before = sorted(p.name for p in out.rglob("*"))
    for extra in (["--resume"], []):
        res = _cli("train", "--algo", "ppo", "--timesteps", "10", "--out", out, *extra)
        assert res.exit_code == 2, res.output
        assert "is not a training run" in res.output
        assert len(res.output.strip().splitlines()) == 1
    assert sorted(p.name for p in out.rglob("*")) == before  # nothing written beside it


TINY = {"train": {"chunk_steps": 256, "eval_every": 1, "eval_episodes": 2},
        "rejax": {"num_envs": 4, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                  "agent_kwargs": {"hidden_layer_sizes": [8]}}}


def test_resume_refuses_an_edited_config_file_naming_it(tmp_path):
    from reload.train import train

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    run = tmp_path / "run"
    train("ppo", 256, config=cfg, out_dir=run, progress=False)
    recorded = yaml.safe_load((run / "config.yaml").read_text())["run"]["inputs"]
    assert recorded == {str(cfg.resolve()): _sha(cfg)}
    cfg.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "eval_episodes": 3}}))
    res = _cli("train", "--algo", "ppo", "--timesteps", "512", "--config", cfg, "--out", run,
               "--resume")
    assert res.exit_code == 2, res.output
    assert f"the content of '{cfg.resolve()}' changed" in res.output


def test_an_init_network_that_does_not_fit_names_the_layer():
    import numpy as np

    from reload.train.ppo_set import _check_fits

    mine = {"params": {"Dense_0": {"kernel": np.zeros((2, 12, 8)), "bias": np.zeros((2, 8))}}}
    _check_fits(mine, {"params": {"Dense_0": {"kernel": np.zeros((12, 8)),
                                              "bias": np.zeros(8)}}})
    with pytest.raises(ConfigError, match=r"layer \['params'\]\['Dense_0'\]\['kernel'\] has "
                                          r"shape \(14, 8\), this run's network needs \(12, 8\)"):
        _check_fits(mine, {"params": {"Dense_0": {"kernel": np.zeros((14, 8)),
                                                  "bias": np.zeros(8)}}})
    with pytest.raises(ConfigError, match="lacks layer"):
        _check_fits(mine, {"params": {"Dense_0": {"kernel": np.zeros((12, 8))}}})
