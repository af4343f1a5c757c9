"""A trained policy's network as an ONNX model (``reload export``), for robots without
JAX: onnxruntime and NumPy run it.

The model maps a batch of *raw* observations, exactly as the Gymnasium env gives
them, to the deterministic actions :class:`~reload.policies.trained.TrainedPolicy`
takes: the observation's decoding and features are part of the graph. Its inputs
and outputs:

* ``obs``: ``float32 (B, obs_size)``, the env's observation (``B`` is dynamic);
* ``action``: ``float32 (B, 2)`` (twist, in [-1, 1]) or ``int32 (B,)`` (DQN's greedy
  discrete action);
* a recurrent (GRU) network also takes ``carry_in`` ``float32 (B, hidden)`` (zeros at
  an episode's start) and gives ``carry_out``, to feed back at the next step.

The conversion is jax2onnx's (the library made for JAX-to-ONNX); this module only
chooses the function it converts. Planners, baselines and other non-network
policies cannot be exported: :func:`export_onnx` refuses them with an
:class:`ExportError`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from reload.policies import networks
from reload.policies.base import Policy
from reload.policies.trained import TrainedPolicy, net_action
from reload.sim.params import SimParams

OPSET = 17  # onnxruntime has run opset 17 since 1.13; newer opsets add nothing used here


class ExportError(ValueError):
    """This policy cannot be exported (not a trained network, or an operation ONNX
    lacks)."""


def onnx_function(policy: TrainedPolicy, params: SimParams):
    """``(fn, inputs, input_names, output_names)``: the batched function of the raw
    observation (and the carry, for a recurrent network) that the model computes."""
    if policy.module is None:  # an MLP over the flat features: vmap it
        def mlp(obs):
            act = jax.vmap(lambda o: net_action(
                policy.net, o, policy.sim, activation=policy.activation, head=policy.head,
                normalize=policy.normalize, features=policy.features))
            return act(obs)

        return mlp, [("B", params.obs_size)], ["obs"], ["action"]
    module, net = policy.module, policy.net
    hidden = int(policy.network["hidden"])

    # the network takes a leading batch axis itself (its layers read the last axes); only
    # the observation's decoding is vmapped (jax2onnx's flax layers have no batching rule)
    def features(obs):
        return jax.vmap(lambda o: networks.inputs(module, o, params))(obs)

    if policy.recurrent:
        def gru(obs, carry):
            h, mu, _, _ = module.apply(net, carry, *features(obs))
            return jnp.clip(mu, -1.0, 1.0), h

        return (gru, [("B", params.obs_size), ("B", hidden)], ["obs", "carry_in"],
                ["action", "carry_out"])

    def feedforward(obs):
        h0 = jnp.zeros((obs.shape[0], hidden), jnp.float32)
        _, mu, _, _ = module.apply(net, h0, *features(obs))
        return jnp.clip(mu, -1.0, 1.0)

    return feedforward, [("B", params.obs_size)], ["obs"], ["action"]


def env_options(params: SimParams) -> dict[str, Any]:
    """The SimParams fields of ``params`` that differ from the defaults (JSON values):
    ``gymnasium.make("reload/SimpleSim-v0", **env_options)`` makes the env whose
    observations the model reads."""
    default = SimParams().to_dict()
    return json.loads(json.dumps({k: v for k, v in params.to_dict().items()
                                  if default.get(k) != v}))


def export_onnx(policy: Policy, out: str | os.PathLike, params: SimParams | None = None
                ) -> dict[str, Any]:
    """Write ``policy``'s network to ``out`` (an ONNX model) for observations of
    ``params`` (default: the simulator the policy was trained on), and a JSON of what
    it is beside it (``out`` with ``.json``: its inputs and outputs, and the env
    options, :func:`env_options`, of the observations it reads); returns that
    description. An
    :class:`ExportError` for a policy that is not a trained network."""
    if not isinstance(policy, TrainedPolicy):
        raise ExportError(
            f"policy {policy.name!r} is not a trained network (planners and baselines "
            "compute their actions in JAX code that has no ONNX form); export a "
            "checkpoint from `reload train`, or pretrained / pretrained-worlds")
    from jax2onnx import to_onnx

    from reload.fileio import atomic_write_bytes, atomic_write_json

    params = policy.params_override(params or policy.sim)
    fn, inputs, in_names, out_names = onnx_function(policy, params)
    try:
        model = to_onnx(fn, inputs, model_name=f"reload-{policy.name}", opset=OPSET,
                        input_names=in_names, output_names=out_names)
    except (NotImplementedError, ValueError, TypeError) as e:
        kind = (policy.network or {}).get("kind", "mlp")
        raise ExportError(f"policy {policy.name!r} ({kind} network): jax2onnx cannot "
                          f"convert it: {str(e).splitlines()[0]}") from None
    out = Path(out)
    atomic_write_bytes(out, model.SerializeToString())
    info = {"policy": policy.name, "algo": policy.meta.get("algo"),
            "network": policy.network or {"kind": "mlp", "activation": policy.activation},
            "head": policy.head, "recurrent": policy.recurrent,
            "observation": params.observation, "action": params.action,
            "obs_size": params.obs_size, "inputs": in_names, "outputs": out_names,
            "env_options": env_options(params), "opset": OPSET}
    atomic_write_json(out.with_suffix(".json"), info)
    return info
