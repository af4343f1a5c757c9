"""``reload export`` (issue 32): a trained network as an ONNX model that acts as the
JAX policy does, under onnxruntime, on observations recorded from the env.

The tolerance, 1e-5 on actions in [-1, 1]: both sides compute the same float32
operations (the features, a few dense layers, tanh, softmax pooling), but XLA and
onnxruntime may fuse them and order the sums differently. A reordered float32 dot
product of n <= 128 terms moves by about n * 2**-24 of its terms' sizes (< 1e-5 for
terms below 1, as tanh keeps them), and tanh and the final clip do not amplify it;
the measured differences are ~1e-7."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax2onnx")
ort = pytest.importorskip("onnxruntime")

import gymnasium as gym  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

import reload  # noqa: E402, F401  (registers the env ids)
from reload.cli import _register_all, app  # noqa: E402
from reload.policies import get_policy, networks  # noqa: E402
from reload.policies.onnx_export import export_onnx  # noqa: E402
from reload.policies.trained import TrainedPolicy  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N_OBS = 1000
TOL = 1e-5


def record(policy, options: dict, n: int = N_OBS, seed: int = 0):
    """``(observations, actions, carries)``: ``n`` steps of ``policy`` (the JAX
    policy, jitted, as the harness runs it) in the Gymnasium env of ``options``."""
    env = gym.make("reload/SimpleSim-v0", **options)
    params = env.unwrapped.params
    act = jax.jit(lambda o, c: policy.act(None, o, c, None, params))
    obs_list, act_list, carry_list = [], [], []
    episode = 0
    obs, _ = env.reset(seed=seed)
    carry = policy.init(params)
    while len(obs_list) < n:
        a, new_carry = act(jnp.asarray(obs), carry)
        obs_list.append(np.asarray(obs, np.float32))
        act_list.append(np.asarray(a))
        carry_list.append(np.asarray(carry, np.float32))
        obs, _, term, trunc, _ = env.step(np.asarray(a))
        carry = new_carry
        if term or trunc:
            episode += 1
            obs, _ = env.reset(seed=seed + episode)
            carry = policy.init(params)
    return np.stack(obs_list), np.stack(act_list), np.stack(carry_list)


def onnx_actions(model: Path, obs, carries=None):
    sess = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    feed = {"obs": obs}
    if carries is not None:
        feed["carry_in"] = carries
    return sess.run(None, feed)


@pytest.fixture(scope="module")
def pretrained_onnx(tmp_path_factory):
    out = tmp_path_factory.mktemp("onnx") / "pretrained.onnx"
    _register_all()
    res = CliRunner().invoke(app, ["export", "pretrained", str(out)])
    assert res.exit_code == 0, res.output
    assert "set network" in res.output
    return out


def test_pretrained_set_ppo_acts_as_in_jax(pretrained_onnx):
    import json

    info = json.loads(pretrained_onnx.with_suffix(".json").read_text())
    assert info["network"]["kind"] == "set" and info["env_options"] == {
        "observation": "relative+counts"}
    pol = get_policy("pretrained")
    obs, actions, _ = record(pol, info["env_options"])
    (got,) = onnx_actions(pretrained_onnx, obs)
    assert got.shape == actions.shape == (N_OBS, 2)
    assert np.abs(got - actions).max() <= TOL
    assert np.abs(actions).max() > 0  # a real policy, not zeros on both sides


def test_a_freshly_trained_mlp_acts_as_in_jax(tmp_path):
    from reload.train import train

    cfg = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
           "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                     "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}
    res = train("ppo", 512, seeds=1, config=cfg, out_dir=tmp_path / "run", progress=False)
    pol = get_policy(str(res.best_checkpoint))
    assert pol.module is None  # the plain MLP path
    info = export_onnx(pol, tmp_path / "mlp.onnx")
    assert info["network"]["kind"] == "mlp"
    obs, actions, _ = record(pol, info["env_options"], seed=5)
    (got,) = onnx_actions(tmp_path / "mlp.onnx", obs)
    assert np.abs(got - actions).max() <= TOL


def test_a_recurrent_set_network_exports_with_its_carry(tmp_path):
    # a GRU network as ppo-rnn writes it (fresh weights: the conversion is under test)
    sim = SimParams().replace(observation="relative+counts")
    cfg = {"kind": "set", "hidden": 16, "recurrent": True, "activation": "tanh"}
    net = networks.init_params(cfg, jax.random.PRNGKey(1), sim)
    meta = {"kind": "policy", "algo": "ppo-rnn", "sim": sim.to_dict(), "activation": "tanh",
            "head": "gaussian_mean", "network": cfg}
    pol = TrainedPolicy(net, meta, name="gru")
    info = export_onnx(pol, tmp_path / "gru.onnx")
    assert info["inputs"] == ["obs", "carry_in"] and info["outputs"] == ["action", "carry_out"]
    obs, actions, carries = record(pol, info["env_options"], n=300, seed=2)
    got, next_carry = onnx_actions(tmp_path / "gru.onnx", obs, carries)
    assert np.abs(got - actions).max() <= TOL
    # the carry it gives is the one the JAX policy carries to the next step
    assert np.abs(next_carry[:-1] - carries[1:])[np.any(carries[1:] != 0, axis=1)].max() <= TOL


@pytest.mark.parametrize("policy", ["planner", "handcrafted", "random"])
def test_policies_without_a_network_are_refused_in_one_line(policy, tmp_path):
    _register_all()
    out = tmp_path / "x.onnx"
    res = CliRunner().invoke(app, ["export", policy, str(out)])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "not a trained network" in \
        lines[0], res.output
    assert not out.exists()


def test_the_example_drives_the_env_with_onnxruntime(pretrained_onnx, tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "onnx_policy.py"),
                          str(pretrained_onnx), "--episodes", "2", "--max-steps", "40"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "SDL_VIDEODRIVER": "dummy"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert "pretrained under onnxruntime: mean return" in res.stdout
    assert res.stdout.count(" in 40 steps") == 2
