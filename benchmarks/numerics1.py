"""The simulator's numerics 1 (reload up to 0.2), rebuilt for the benchmarks' "before"
column: threefry draws (``jax.random.bits``, one call of N + 1 words per target and
the next key per step), the formula detector's (T, N) probability vectors and the
entropy of those vectors (``xlogy``), XLA's ``atan2`` and ``rem``, under plain ``vmap``.

    with numerics1():
        fn = jax.jit(...)   # traced here: numerics 1 is compiled in

Inside the context, ``core.step``, ``step_stream``, ``reset``, ``reset_stream``,
``arctan2`` and ``mod360`` are numerics 1's, and so is the detector named "formula";
everything built on them (``step_autoreset_batch``, the Gymnasium fronts, the harness) traces the
old code. :func:`check` compares the Gymnasium fronts under it with the behaviour
pins of the last numerics-1 commit (bits are only comparable on the machine that
made them).
"""

from __future__ import annotations

import contextlib
import json
import subprocess
from pathlib import Path

import jax
import jax.numpy as jnp

from reload.sim import core, registry
from reload.sim.detectors import Detector

#: The last commit of numerics 1 (its behaviour pins are numerics 1's).
NUMERICS1_COMMIT = "ab9f317"


class FormulaDetectorN1(Detector):
    """Numerics 1's formula detector: N + 1 uniforms per slot, the noise first, the
    shares of all N classes with the true class's zeroed, the vectors built."""

    name = "formula"

    def num_draws(self, params):
        return params.max_targets * (params.num_classes + 1)

    def detect(self, u, state, geom, params):
        t, n = params.max_targets, params.num_classes
        u = u.reshape(t, n + 1)
        c = core.true_class_confidence(geom.distance, geom.alpha, params)
        c = jnp.clip(c + params.noise_std * jax.scipy.special.ndtri(u[:, 0]), 0.0, 1.0)
        onehot = jax.nn.one_hot(state.target_class, n, dtype=jnp.float32)
        s = u[:, 1:] * (1.0 - onehot)
        share = s / jnp.maximum(jnp.sum(s, axis=-1, keepdims=True), 1e-12)
        return onehot * c[:, None] + share * (1.0 - c)[:, None], c


def _draws(key, n, with_key):
    extra = 2 if with_key else 0
    bits = jax.random.bits(key, (n + extra,), jnp.uint32)
    return (bits[:2] if with_key else None), core.bits_to_uniform(bits[extra:])


def reset(key, params=core.SimParams()):
    return core.reset_from_uniforms(_draws(key, core.num_reset_draws(params), False)[1],
                                    params)


def reset_stream(key, params=core.SimParams()):
    nxt, u = _draws(key, core.num_reset_draws(params), True)
    return (nxt, *core.reset_from_uniforms(u, params))


def step(key, state, action, params=core.SimParams(), prob_sum=True):
    u = _draws(key, core.num_step_draws(params), False)[1]
    return core.step_from_uniforms(u, state, action, params)


def step_stream(key, state, action, params=core.SimParams(), prob_sum=True):
    nxt, u = _draws(key, core.num_step_draws(params), True)
    return (nxt, *core.step_from_uniforms(u, state, action, params))


@contextlib.contextmanager
def numerics1():
    """Numerics 1 for whatever is traced inside (see the module's docstring)."""
    names = ("reset", "reset_stream", "step", "step_stream", "arctan2", "mod360")
    saved = {k: getattr(core, k) for k in names}
    table = registry._PARTS["detector"]  # the benchmark swaps a built-in part back
    formula = table["formula"]
    try:
        core.reset, core.reset_stream = reset, reset_stream
        core.step, core.step_stream = step, step_stream
        core.arctan2, core.mod360 = jnp.arctan2, lambda x: jnp.mod(x, 360.0)
        table["formula"] = FormulaDetectorN1()
        yield
    finally:
        for k, v in saved.items():
            setattr(core, k, v)
        table["formula"] = formula


def check() -> str:
    """Whether the Gymnasium fronts under :func:`numerics1` give numerics 1's pins."""
    here = Path(__file__).resolve().parent
    try:
        old = json.loads(subprocess.run(
            ["git", "show", f"{NUMERICS1_COMMIT}:tests/data/behaviour-baseline.json"],
            capture_output=True, text=True, check=True, cwd=here).stdout)
    except (OSError, subprocess.CalledProcessError, ValueError):
        return "not checked (no git history)"
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_behaviour_baseline", here.parent / "tests" / "data" / "make_behaviour_baseline.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    with numerics1():
        got = maker.gym_part()
    same = got == old["gym"]
    return ("the Gymnasium fronts give numerics 1's pins to the bit" if same else
            "the Gymnasium fronts differ from numerics 1's pins (another CPU, or not numerics 1)")
