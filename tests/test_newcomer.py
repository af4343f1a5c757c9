"""The newcomer's list (issue 32, item 9): detector weights by path from the command
line, and a docs example that does not clash with a built-in scenario."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from typer.testing import CliRunner

from reload.cli import _register_all, app

ROOT = Path(__file__).resolve().parents[1]


def test_evaluate_with_learned_detector_weights_given_by_path(tmp_path):
    from reload.sim.learned import DEFAULT_WEIGHTS

    mine = tmp_path / "mine.msgpack"
    shutil.copy(DEFAULT_WEIGHTS, mine)
    _register_all()
    args = ["evaluate", "-p", "handcrafted", "--episodes", "2", "--quiet", "-e",
            "max_budget=40", "-e", "min_budget=40"]
    runs = {}
    for name, detector in (("path", f"learned:{mine}"), ("shipped", "learned")):
        out = tmp_path / name
        res = CliRunner().invoke(app, [*args, "-e", f"detector={detector}", "--out", str(out)])
        assert res.exit_code == 0, res.output
        runs[name] = (out / "handcrafted" / "episodes.csv").read_text()
        summary = (out / "handcrafted" / "summary.json").read_text()
        assert detector in summary or name == "shipped"  # the result says what ran
    assert runs["path"] == runs["shipped"]  # the same weights: the same episodes


def test_a_missing_detector_weights_file_is_one_line_and_exit_2(tmp_path):
    _register_all()
    res = CliRunner().invoke(app, ["evaluate", "-p", "handcrafted", "--episodes", "2", "-e",
                                   f"detector=learned:{tmp_path / 'nope.msgpack'}"])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "nope.msgpack" in lines[0] and "cannot read" in lines[0]


def test_the_scenario_docs_example_is_its_own_scenario(tmp_path):
    from reload.sim.scenarios import builtin_names, load_scenario

    text = (ROOT / "docs" / "scenarios.md").read_text()
    example = re.search(r"here `([\w-]+\.yaml)`:\n\n```yaml\n(.*?)```", text, re.S)
    assert example, "the scenario file example"
    f = tmp_path / example.group(1)
    f.write_text(example.group(2))
    s = load_scenario(f)
    assert s.name == f.stem and s.name not in builtin_names()


def test_figures_label_an_untrained_policy_as_the_report_does():
    import pandas as pd

    from reload.render.figures import untrained_labels

    rows = []
    for seed in (0, 1):
        for step, sac, ppo in ((0, 900.0, 100.0), (512, 700.0 + seed, 400.0),
                               (1024, 800.0, 900.0 + seed)):
            rows += [{"algo": "sac", "observation": "relative", "seed": seed, "step": step,
                      "eval_return": sac},
                     {"algo": "sac", "observation": "absolute", "seed": seed, "step": step,
                      "eval_return": sac - 1000 + step},
                     {"algo": "ppo", "observation": "relative", "seed": seed, "step": step,
                      "eval_return": ppo}]
    labels = untrained_labels(pd.DataFrame(rows))
    assert labels == {"sac": "SAC (untrained)"}  # sac-absolute and ppo improved


def test_dqn_replay_buffer_of_the_discrete_action_space_warns_nothing():
    # `reproduce` printed JAX's "int64 requested in astype" UserWarning mid-run: gymnax's
    # Discrete said int64, which rejax's replay buffer asked JAX for
    import warnings

    import jax.numpy as jnp
    from rejax.buffers import ReplayBuffer

    from reload.envs.gymnax_env import SimpleSimGymnax
    from reload.sim.params import SimParams

    env = SimpleSimGymnax(SimParams().replace(action="discrete"))
    space = env.action_space()
    assert space.dtype == jnp.int32
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        buf = ReplayBuffer.empty(8, env.observation_space(), space)
    assert buf.action.dtype == jnp.int32
