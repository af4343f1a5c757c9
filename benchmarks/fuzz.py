"""Fuzz campaign for the jitted SimpleSim core (issue 17).

    python benchmarks/fuzz.py [--steps N] [--seed S] [--batch B] [--chunk C]

Runs :func:`reload.sim.core.step_autoreset`, vmapped over ``--batch`` envs and
scanned over ``--chunk`` steps, for every parameter set in :func:`param_sets`
(``--steps`` env-steps in total, split evenly), with adversarial actions: uniform
in [-1, 1], the extremes +-1, NaN, +-inf, +-1e30 and values up to +-1e6 mixed per
env and step (discrete action sets get the same numbers, cast by the core).

Every env-step is checked by :func:`check` (in the compiled graph): the
observation and reward are finite, the reward is in [0, reward_scale], the
observation lies in ``observation_space`` bounds (reload.envs.spaces), the budget
is non-negative, every mean entropy is in [0, 1] and the robot is inside
[lo, hi]. It prints env-steps checked and anomalies found, per parameter set and
in total, and exits 1 if there was any anomaly.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from reload.envs.spaces import observation_space
from reload.sim import core
from reload.sim.params import SimParams

#: the anomaly kinds :func:`check` counts, in order
KINDS = (
    "obs_nonfinite", "obs_out_of_space", "reward_nonfinite", "reward_out_of_range",
    "budget_negative", "entropy_out_of_range", "robot_outside",
)


def param_sets() -> dict[str, dict]:
    """Named SimParams overrides covering the edges of each field's range."""
    return {
        "defaults": {},
        "fov_1": {"fov": 1.0},
        "fov_179": {"fov": 179.0},
        "max_targets_1": {"max_targets": 1},
        "max_targets_10": {"max_targets": 10},
        "walls_4": {"num_walls": 4},
        "walls_1_fov_179": {"num_walls": 1, "fov": 179.0},
        "discrete": {"action": "discrete"},
        "discrete_walls_4": {"action": "discrete", "num_walls": 4},
        "absolute": {"observation": "absolute"},
        "absolute_discrete_walls": {"observation": "absolute", "action": "discrete",
                                    "num_walls": 2},
        "tiny_world": {"world_size": 60.0},
        "huge_world": {"world_size": 1e5},
        "noise_0": {"noise_std": 0.0},
        "noise_1": {"noise_std": 1.0},
        "budget_1": {"max_budget": 1},
        "classes_2": {"num_classes": 2},
        "classes_100": {"num_classes": 100},
        "reward_scale_1e6": {"reward_scale": 1e6},
        "big_steps": {"linear_step": 400.0, "angular_step": 180.0},
        "under_robot_eps_20": {"under_robot_eps": 20.0, "max_targets": 10},
    }


def bounds(p: SimParams) -> tuple[np.ndarray, np.ndarray]:
    space = observation_space(p)
    return space.low, space.high


def check(obs, reward, budget, hbar, robot_pos, p: SimParams, low, high) -> jnp.ndarray:
    """Per-kind anomaly counts (int32, ``len(KINDS)``) over a batch of env-steps.

    ``obs`` (N, obs_size), ``reward`` (N,), ``budget`` (N,), ``hbar`` (N, T),
    ``robot_pos`` (N, 2). Each count is the number of env-steps with that anomaly.
    """
    obs = jnp.asarray(obs)
    low = jnp.asarray(low, jnp.float32)
    high = jnp.asarray(high, jnp.float32)
    tol = 1e-5 * jnp.maximum(1.0, jnp.maximum(jnp.abs(low), jnp.abs(high)))
    reward = jnp.asarray(reward)
    hbar = jnp.asarray(hbar)
    robot_pos = jnp.asarray(robot_pos)
    bad = [
        ~jnp.all(jnp.isfinite(obs), axis=-1),
        jnp.any((obs < low - tol) | (obs > high + tol), axis=-1),
        ~jnp.isfinite(reward),
        (reward < 0.0) | (reward > p.reward_scale * (1 + 1e-6)),
        jnp.asarray(budget) < 0,
        jnp.any(~((hbar >= 0.0) & (hbar <= 1.0)), axis=-1),
        jnp.any(~((robot_pos >= p.lo - 1e-3) & (robot_pos <= p.hi + 1e-3)), axis=-1),
    ]
    return jnp.stack([jnp.sum(b.astype(jnp.int32)) for b in bad])


def adversarial_actions(key, batch: int, p: SimParams):
    """(batch, 2) float32 (or (batch,) for discrete) actions, mixing the kinds."""
    k1, k2, k3 = jax.random.split(key, 3)
    uni = jax.random.uniform(k1, (batch, 2), minval=-1.0, maxval=1.0)
    big = jax.random.uniform(k2, (batch, 2), minval=-1e6, maxval=1e6)
    special = jnp.array([1.0, -1.0, jnp.nan, jnp.inf, -jnp.inf, 1e30, -1e30, 0.0])
    kind = jax.random.randint(k3, (batch, 2), 0, 12)
    spec = special[jnp.clip(kind - 4, 0, 7)]
    a = jnp.where(kind < 3, uni, jnp.where(kind == 3, big, spec)).astype(jnp.float32)
    if p.action == "discrete":
        # the core casts and clips indices; feed it integers well outside [0, 4]
        return jnp.where(kind[:, 0] < 6, jnp.floor(5 * (uni[:, 0] + 1) / 2),
                         jnp.clip(big[:, 0], -1e6, 1e6)).astype(jnp.int32)
    return a


def make_runner(p: SimParams, batch: int, chunk: int):
    low, high = bounds(p)
    step = jax.vmap(lambda k, s, a: core.step_autoreset(k, s, a, p))

    @jax.jit
    def run(keys, states, akey):
        def body(carry, _):
            keys, states, akey, counts = carry
            akey, sub = jax.random.split(akey)
            actions = adversarial_actions(sub, batch, p)
            keys, obs, states, reward, _, info = step(keys, states, actions)
            c = check(obs, reward, states.budget, info["mean_entropy"],
                      states.robot_pos, p, low, high)
            # the ended episodes' last observations too
            c = c + check(info["final_obs"], reward, states.budget,
                          info["mean_entropy"], states.robot_pos, p, low, high
                          ).at[4:].set(0)
            return (keys, states, akey, counts + c), None

        init = (keys, states, akey, jnp.zeros(len(KINDS), jnp.int32))
        (keys, states, akey, counts), _ = jax.lax.scan(body, init, None, length=chunk)
        return keys, states, akey, counts

    reset = jax.jit(jax.vmap(lambda k: core.reset_stream(k, p)))
    return run, reset


def fuzz_one(p: SimParams, steps: int, seed: int, batch: int, chunk: int) -> tuple[int, np.ndarray]:
    """Run ``steps`` (rounded up to whole chunks) checked env-steps of ``p``;
    returns (env-steps checked, per-kind anomaly counts)."""
    run, reset = make_runner(p, batch, chunk)
    key = jax.random.key(seed)
    kr, akey = jax.random.split(key)
    keys, obs, states = reset(jax.random.split(kr, batch))
    low, high = bounds(p)
    counts = np.asarray(check(obs, jnp.zeros(batch), states.budget,
                              jnp.zeros((batch, p.max_targets)), states.robot_pos,
                              p, low, high), np.int64)
    done = 0
    while done < steps:
        keys, states, akey, c = run(keys, states, akey)
        counts += np.asarray(c, np.int64)
        done += batch * chunk
    return done, counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2_000_000, help="env-steps in total")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--chunk", type=int, default=256)
    args = ap.parse_args(argv)
    sets = param_sets()
    per = max(1, args.steps // len(sets))
    total, total_bad, ran = 0, 0, 0
    t0 = time.perf_counter()
    print(f"fuzz: {len(sets)} parameter sets, {per:,} env-steps each, seed {args.seed}, "
          f"jax {jax.__version__} on {jax.default_backend()}")
    for i, (name, over) in enumerate(sets.items()):
        try:
            p = SimParams(**over)
        except ValueError as e:  # a set outside SimParams' checked ranges
            print(f"  {name:26s} skipped: {e}")
            continue
        t = time.perf_counter()
        n, counts = fuzz_one(p, per, args.seed + i, args.batch, args.chunk)
        bad = int(counts.sum())
        total += n
        ran += 1
        total_bad += bad
        detail = ", ".join(f"{k}={int(c)}" for k, c in zip(KINDS, counts, strict=True)
                           if c) or "none"
        print(f"  {name:26s} {n:>13,} env-steps checked, {bad:,} anomalies ({detail}) "
              f"[{time.perf_counter() - t:.1f}s]", flush=True)
    dt = time.perf_counter() - t0
    print(f"total: {total:,} env-steps checked, {total_bad:,} anomalies, "
          f"{ran} parameter sets, {dt:.0f}s ({total / dt:,.0f} env-steps/s)")
    return 1 if total_bad else 0


if __name__ == "__main__":
    sys.exit(main())
