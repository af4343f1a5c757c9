"""The "how to add" recipes of docs/architecture.md, each run as a user would: a
plugin module registers a toy part, and the command line (``reload evaluate``,
``reload train``) uses it by name, in a fresh process."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import yaml

SRC = Path(__file__).resolve().parents[1] / "src"

PLUGIN = '''
import jax
import jax.numpy as jnp
import numpy as np

from reload.envs.reward import Reward, register_reward
from reload.sim.detectors import Detector, register_detector
from reload.sim.observations import RelativeObservation, register_observation_format


class WithTime(RelativeObservation):
    """The recipe's observation: the relative one plus the steps taken so far."""
    name = "recipe-relative+time"

    def size(self, params):
        return super().size(params) + 1

    def observe(self, state, params):
        return jnp.concatenate([super().observe(state, params),
                                state.time.astype(jnp.float32)[None]])

    def bounds(self, params):
        low, high = super().bounds(params)
        return np.append(low, np.float32(0)), np.append(high, np.float32(params.max_budget))

    def scale(self, params):
        return jnp.append(super().scale(params), float(params.max_budget))


class Perfect(Detector):
    """The recipe's detector: always certain of the true class."""
    name = "recipe-perfect"

    def num_draws(self, params):
        return 1

    def detect(self, u, state, geom, params):
        probs = jax.nn.one_hot(state.target_class, params.num_classes, dtype=jnp.float32)
        return probs, jnp.ones((params.max_targets,), jnp.float32)


class Half(Reward):
    """The recipe's reward: half the thesis's, every step."""
    name = "recipe-half"

    def step_reward(self, reward, before, budget_left, params):
        return 0.5 * reward

    def wrap_gym(self, env):
        raise NotImplementedError("recipe-half trains with the JAX backends only")


register_observation_format(WithTime())
register_detector(Perfect())
register_reward(Half())
'''


ALGO_PLUGIN = '''
import jax
import jax.numpy as jnp

from reload.policies.features import feature_size
from reload.sim.actions import action_format
from reload.train.backends import Backend, register_backend
from reload.train.config import AlgoSpec, register_algorithm
from reload.train.run import make_evaluator, policy_meta, train_chunked


class HillClimb:
    """The recipe's runner (reload.train.spec.Runner): a linear policy that keeps a
    random change of its weights when the change evaluates better."""

    def __init__(self, spec):
        self.spec, self.chunk_steps = spec, int(spec.cfg["train"]["chunk_steps"])
        n_in = feature_size(spec.sim, spec.env.features)
        self.shape = (n_in, action_format(spec.sim).output_size)
        self.score = make_evaluator(spec.algo, spec.cfg, spec.sim, spec.env)
        self.chunk = jax.jit(jax.vmap(self._chunk))
        self.evaluate = jax.jit(jax.vmap(lambda ts: self.score(ts["net"])))

    def init_state(self, seeds):
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        net = {"layers": {"0": {"kernel": jnp.zeros((len(seeds), *self.shape)),
                                "bias": jnp.zeros((len(seeds), self.shape[1]))}}}
        return {"net": net, "key": keys, "step": jnp.zeros((len(seeds),), jnp.int32)}

    def _chunk(self, ts):
        key, k = jax.random.split(ts["key"])
        leaves, tree = jax.tree.flatten(ts["net"])
        ks = jax.random.split(k, len(leaves))
        moved = jax.tree.unflatten(tree, [a + 0.3 * jax.random.normal(q, a.shape)
                                          for a, q in zip(leaves, ks)])
        better = self.score(moved).mean() > self.score(ts["net"]).mean()
        net = jax.tree.map(lambda a, b: jnp.where(better, a, b), moved, ts["net"])
        return {"net": net, "key": key, "step": ts["step"] + self.chunk_steps}

    def nets(self, ts):
        return ts["net"]

    def global_step(self, ts):
        return int(ts["step"][0])

    def extra_meta(self, ts):
        return [{} for _ in range(ts["step"].shape[0])]


def train_hill_climb(spec):
    meta_of = lambda **kw: policy_meta(spec.algo, spec.backend, spec.cfg, spec.env,  # noqa
                                       spec.sim, activation=spec.algorithm.activation,
                                       head=spec.algorithm.head, **kw)
    return train_chunked(HillClimb(spec), spec, meta_of)


register_backend(Backend("recipe-hill-climb", "the recipe's hill climbing", train_hill_climb,
                         selectable=False))
register_algorithm(AlgoSpec("recipe-climb", "hill climbing", backends=("recipe-hill-climb",),
                            activation="tanh", config_file=__file__.replace(".py", ".yaml"),
                            sections=("version", "algo", "env", "train")))
'''

ALGO_CONFIG = {"version": 1, "algo": "recipe-climb", "env": {"normalize": True},
               "train": {"chunk_steps": 100, "eval_every": 1, "eval_episodes": 4}}


def _reload(tmp: Path, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    """``reload ARGS`` in a fresh process that first imports the plugins."""
    (tmp / "recipe_plugin.py").write_text(PLUGIN + ALGO_PLUGIN)
    (tmp / "recipe_plugin.yaml").write_text(yaml.safe_dump(ALGO_CONFIG))
    code = ("import sys, recipe_plugin\n"
            "from reload.cli import main\n"
            f"sys.argv = ['reload', *{list(args)!r}]\n"
            "main()\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp), str(SRC)]))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=timeout, cwd=tmp)


def _summary(out: Path, policy: str = "handcrafted") -> dict:
    return json.loads((out / policy / "summary.json").read_text())


def test_recipes_an_observation_and_a_detector_run_through_the_cli(tmp_path):
    """Both against one run of the packaged parts (each run is a fresh process)."""
    base = _reload(tmp_path, "evaluate", "-p", "handcrafted", "--episodes", "3", "--quiet",
                   "--out", str(tmp_path / "base"))
    mine = _reload(tmp_path, "evaluate", "-p", "handcrafted", "--episodes", "3", "--quiet",
                   "-e", "observation=recipe-relative+time", "--out", str(tmp_path / "mine"))
    perfect = _reload(tmp_path, "evaluate", "-p", "handcrafted", "--episodes", "3", "--quiet",
                      "-e", "detector=recipe-perfect", "--out", str(tmp_path / "perfect"))
    for p in (base, mine, perfect):
        assert p.returncode == 0, p.stderr[-2000:]
    # the baseline reads the observation through its format: the same episodes
    assert (_summary(tmp_path / "mine")["mean"]
            == _summary(tmp_path / "base")["mean"])
    # a certain detector's looks have entropy 0: every look pays the most it can
    assert (_summary(tmp_path / "perfect")["mean"]
            > _summary(tmp_path / "base")["mean"])


def test_recipe_a_reward_trains_through_the_cli(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "env": {"reward": "recipe-half"},
        "train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
        "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                  "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}))
    out = tmp_path / "run"
    r = _reload(tmp_path, "train", "--algo", "ppo", "--timesteps", "512", "--config", str(cfg),
                "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["config"]["env"]["reward"] == "recipe-half"
    assert (out / "best.ckpt").is_file()
    # an unregistered reward is one clear line and exit code 2
    cfg.write_text(cfg.read_text().replace("recipe-half", "no-such-reward"))
    bad = _reload(tmp_path, "train", "--algo", "ppo", "--timesteps", "512", "--config",
                  str(cfg), "--out", str(tmp_path / "bad"), "--quiet")
    assert bad.returncode == 2 and "no-such-reward" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_recipe_an_algorithm_trains_through_the_cli(tmp_path):
    """An algorithm and its backend registered by a plugin: listed by ``reload train
    --help``, trained by ``reload train --algo``, evaluated from its checkpoint, with
    no edit to reload."""
    helped = _reload(tmp_path, "train", "--help")
    assert helped.returncode == 0 and "recipe-climb" in helped.stdout, helped.stderr[-2000:]
    out = tmp_path / "run"
    r = _reload(tmp_path, "train", "--algo", "recipe-climb", "--timesteps", "500",
                "--seeds", "2", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    with open(out / "curves.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {(r["algo"], r["backend"]) for r in rows} == {("recipe-climb", "recipe-hill-climb")}
    for seed in ("0", "1"):  # the runner keeps a change only when it evaluates better
        rets = [float(r["eval_return"]) for r in rows if r["seed"] == seed]
        assert len(rets) == 6 and rets == sorted(rets), rets
    ev = _reload(tmp_path, "evaluate", "-p", str(out / "best.ckpt"), "--episodes", "3",
                 "--quiet", "--out", str(tmp_path / "ev"))
    assert ev.returncode == 0, ev.stderr[-2000:]
    # the spec's schema is its own: a section it does not read is refused, in one line
    bad = _reload(tmp_path, "train", "--algo", "recipe-climb", "--timesteps", "100",
                  "--config", str(_write(tmp_path / "bad.yaml", {"rejax": {}})),
                  "--out", str(tmp_path / "bad"), "--quiet")
    assert bad.returncode == 2 and "rejax" in bad.stderr and "Traceback" not in bad.stderr


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_plugin_is_what_the_docs_show():
    """docs/architecture.md's recipes are the plugin's classes (kept in step by hand;
    this test fails when one of them drifts)."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    for name in ("class WithTime(RelativeObservation)", "class Perfect(Detector)",
                 "class Half(Reward)", "register_reward(Half())",
                 "register_detector(Perfect())", "register_observation_format(WithTime())",
                 "def train_hill_climb(spec)", 'register_backend(Backend("recipe-hill-climb"',
                 'AlgoSpec("recipe-climb", "hill climbing", backends=("recipe-hill-climb",)'):
        assert name in doc and name in PLUGIN + ALGO_PLUGIN, name
    assert textwrap.dedent(PLUGIN)  # the plugin is importable text
