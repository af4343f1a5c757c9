"""Training speed: env-steps/s of each algorithm with the packaged configs.

    PYTHONPATH=src python benchmarks/bench_train.py                 # all three, rejax
    PYTHONPATH=src python benchmarks/bench_train.py --ppo-steps 4000000 --algos ppo
    PYTHONPATH=src python benchmarks/bench_train.py --sb3 --algos sac
    PYTHONPATH=src python benchmarks/bench_train.py --algos ppo ppo-set ppo-rnn
    PYTHONPATH=src python benchmarks/bench_train.py --ppo-variants   # PPO speed vs its config
    PYTHONPATH=src python benchmarks/bench_train.py --autoreset      # rejax's env stepping vs ours
    PYTHONPATH=src python benchmarks/bench_train.py --ppo-profile    # where a PPO iteration goes

Prints, per algorithm and backend: steps per seed, seeds, wall time (compile
included), env-steps/s over all seeds (compile excluded) and the training
evaluation reached. Figures, not assertions: this is not a test.
"""

from __future__ import annotations

import argparse
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", nargs="+", default=["ppo", "sac", "dqn"])
    ap.add_argument("--ppo-steps", type=int, default=1_048_576)
    ap.add_argument("--offpolicy-steps", type=int, default=262_144)
    ap.add_argument("--sb3-steps", type=int, default=2_000)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--sb3", action="store_true", help="also time the stable-baselines3 backend")
    ap.add_argument("--ppo-variants", action="store_true",
                    help="rejax PPO only, the packaged config and cheaper variants (issue 19)")
    ap.add_argument("--autoreset", action="store_true",
                    help="rejax PPO and SAC iterations with rejax's vmap(env.step) against "
                         "SimpleSimGymnax.step_batch, interleaved in one run (issue 19)")
    ap.add_argument("--ppo-profile", action="store_true",
                    help="rejax PPO's packaged config: rollouts against updates, the cost of a "
                         "minibatch step, and this machine's matmul speed (issue 19)")
    args = ap.parse_args()
    if args.ppo_profile:
        ppo_profile()
        return
    if args.autoreset:
        autoreset()
        return
    if args.ppo_variants:
        ppo_variants(args.ppo_steps)
        return

    from reload.train import train

    rows = []
    for algo in args.algos:
        backends = ["rejax"] + (["sb3"] if args.sb3 else [])
        for backend in backends:
            if backend == "sb3" and algo in ("ppo-set", "ppo-rnn"):
                continue  # reload's own JAX PPO only
            if backend == "sb3":
                import torch

                torch.set_num_threads(1)
                steps, seeds = args.sb3_steps, 1
            else:
                steps = args.ppo_steps if algo.startswith("ppo") else args.offpolicy_steps
                seeds = args.seeds
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                res = train(algo, steps, seeds, out_dir=d, backend=backend, progress=False)
                wall = time.perf_counter() - t0
            rows.append((algo, res.backend, res.steps, seeds, wall, res.env_steps_per_s,
                         res.best_eval_return))
            print(f"{algo:7s} {res.backend:6s} steps/seed={res.steps:>10,} seeds={seeds} "
                  f"wall={wall:7.1f}s env-steps/s={res.env_steps_per_s:>10,.0f} "
                  f"best-train-eval={res.best_eval_return:7.1f}", flush=True)
    for algo, backend, _steps, _seeds, _, rate, _ in rows:
        if algo == "ppo" and backend == "rejax":
            print(f"ppo rejax: 4,000,000 steps (one seed) would take about "
                  f"{4_000_000 / rate:.0f} s at {rate:,.0f} env-steps/s")


# What rejax PPO's speed depends on: the packaged config (64 envs x 128 steps, an MLP of
# 128 x 128 for actor and critic, 4 epochs of 8 minibatches) against variants with fewer
# FLOPs per env step, and what each learns (docs/speed.md has the table at 4M steps).
def _variant(envs: int, steps: int, epochs: int, minibatches: int, lr: float | None = None,
             hidden: int = 64) -> dict:
    rejax = {"num_envs": envs, "num_steps": steps, "num_epochs": epochs,
             "num_minibatches": minibatches}
    if lr is not None:
        rejax["learning_rate"] = lr
    if hidden != 128:
        rejax["agent_kwargs"] = {"hidden_layer_sizes": [hidden, hidden]}
    return {"rejax": rejax}


PPO_VARIANTS = {
    "packaged (64 envs, 128x128, 4 epochs)": {},
    "64x64, 256x32, 2 epochs, 4 mb": _variant(256, 32, 2, 4),
    "64x64, 256x32, 1 epoch, 4 mb": _variant(256, 32, 1, 4),
    "128x128, 256x32, 1 epoch, 4 mb": _variant(256, 32, 1, 4, hidden=128),
    "64x64, 512x32, 2 epochs, 4 mb, lr 1e-3": _variant(512, 32, 2, 4, lr=0.001),
    "64x64, 1024x16, 2 epochs, 4 mb, lr 1e-3": _variant(1024, 16, 2, 4, lr=0.001),
    "64x64, 512x32, 2 epochs, 2 mb, lr 1e-3": _variant(512, 32, 2, 2, lr=0.001),
    "64x64, 512x32, 1 epoch, 2 mb, lr 2e-3": _variant(512, 32, 1, 2, lr=0.002),
}


def _rejax_run(algo: str, overrides: dict | None = None, batched: bool = True):
    """A rejax agent on the default world and its initial state for one seed, under
    the seeds vmap the trainer uses."""
    import jax

    from reload.sim.params import SimParams
    from reload.train.config import EnvConfig, load_config
    from reload.train.rejax_backend import make_algo

    cfg = load_config(algo, overrides=overrides)
    agent = make_algo(algo, cfg, EnvConfig.from_config(cfg), SimParams(), 4_000_000,
                      batched=batched)
    return agent, jax.jit(jax.vmap(agent.init_state))(jax.random.PRNGKey(0)[None])


def _looped(body, n: int):
    """``body`` applied ``n`` times to a train state, jitted under the seeds vmap."""
    import jax

    return jax.jit(jax.vmap(lambda s: jax.lax.fori_loop(0, n, lambda _, x: body(x), s)))


def ppo_variants(steps: int) -> None:
    from reload.train import train

    for name, overrides in PPO_VARIANTS.items():
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = train("ppo", steps, 1, config=overrides or None, out_dir=d, progress=False)
            wall = time.perf_counter() - t0
        print(f"ppo {name:<42} steps={res.steps:>10,} wall={wall:6.1f}s "
              f"env-steps/s={res.env_steps_per_s:>9,.0f} "
              f"best-train-eval={res.best_eval_return:7.1f}", flush=True)


def autoreset(repeats: int = 5) -> None:
    """Env-steps/s with rejax's own ``vmap(env.step)`` (a reset of every env at every
    step) and with ``step_batch`` (resets of the ended envs only; the same bits), each
    the best of ``repeats`` calls, the two interleaved so that both see the same
    machine, compilation excluded, under a vmap over one seed as the trainer runs
    them. PPO: its rollouts alone and whole iterations, 64k env steps per call. SAC:
    its rollouts alone (256 envs x 64 iterations per call); its iterations are its
    32 gradient steps per 256 env steps, which the env stepping does not change."""
    import jax

    for algo in ("ppo", "sac"):
        fns = {}
        for batched in (False, True):
            agent, ts = _rejax_run(algo, batched=batched)
            if algo == "ppo":
                per_iter = agent.num_envs * agent.num_steps
                parts = {"rollouts": lambda s, a=agent: a.collect_trajectories(s)[0],
                         "iterations": agent.train_iteration}
            else:
                per_iter = agent.num_envs
                parts = {"rollouts": lambda s, a=agent: a.collect_transitions(s)[0]}
            iters = max(1, 65536 // per_iter) if algo == "ppo" else 64
            for part, body in parts.items():
                f = _looped(body, iters)
                jax.block_until_ready(f(ts))
                fns[(part, batched)] = (f, ts, iters * per_iter)
        best = dict.fromkeys(fns, float("inf"))
        for _ in range(repeats):
            for k, (f, ts, _) in fns.items():
                t0 = time.perf_counter()
                jax.block_until_ready(f(ts))
                best[k] = min(best[k], time.perf_counter() - t0)
        for part in ("rollouts", "iterations"):
            if (part, True) not in fns:
                continue
            rates = [fns[(part, b)][2] / best[(part, b)] for b in (False, True)]
            print(f"{algo} {part:<10} vmap(env.step) {rates[0]:>10,.0f} env-steps/s   "
                  f"step_batch {rates[1]:>10,.0f} env-steps/s   x{rates[1] / rates[0]:.2f}",
                  flush=True)


def ppo_profile(repeats: int = 3) -> None:
    """Where an iteration of rejax PPO's packaged config goes: its rollouts alone
    against whole iterations, whole iterations with 2, 8 (packaged) and 32 minibatches
    per epoch (the slope is the cost of a minibatch step), the update's matmul FLOPs
    per env step, and this machine's jitted matmul speed at the update's shapes. Best
    of ``repeats``, compilation excluded, 64k env steps per call."""
    import jax
    import jax.numpy as jnp

    def best_time(f, x):
        jax.block_until_ready(f(x))
        t = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(f(x))
            t = min(t, time.perf_counter() - t0)
        return t

    rows = {}
    for mb in (2, 8, 32):
        agent, ts = _rejax_run("ppo", {"rejax": {"num_minibatches": mb}})
        iters = max(1, 65536 // (agent.num_envs * agent.num_steps))
        if mb == 8:
            t_roll = best_time(_looped(lambda s, a=agent: a.collect_trajectories(s)[0], iters), ts)
            rows["rollouts"] = t_roll / iters
        rows[mb] = best_time(_looped(agent.train_iteration, iters), ts) / iters
    obs = 52  # the packaged observation ("near" features)
    macs = sum(a * b for a, b in ((obs, 128), (128, 128), (128, 2))) + sum(
        a * b for a, b in ((obs, 128), (128, 128), (128, 1)))
    flop_per_step = 4 * 3 * 2 * macs  # 4 epochs, forward and backward, 2 FLOP per MAC
    print(f"ppo packaged, 8192 env steps per iteration: rollouts {8192 / rows['rollouts']:,.0f} "
          f"env-steps/s ({1e6 * rows['rollouts'] / 8192:.1f} us/step); whole iterations "
          f"{8192 / rows[8]:,.0f} env-steps/s ({1e6 * rows[8] / 8192:.1f} us/step)")
    print("  update per iteration with 2 / 8 / 32 minibatches per epoch: "
          + " / ".join(f"{1e3 * (rows[m] - rows['rollouts']):.1f}" for m in (2, 8, 32))
          + f" ms; a minibatch step's overhead about "
          f"{1e3 * (rows[32] - rows[2]) / (4 * 30):.2f} ms")
    print(f"  update matmuls: {macs:,} MACs per sample forward, {flop_per_step / 1e6:.2f} MFLOP "
          f"per env step over 4 epochs")
    for m, k, n in ((1024, 128, 128), (1024, 64, 64)):
        a, b = jnp.ones((m, k)), jnp.ones((k, n))
        f = jax.jit(lambda ab: jax.lax.fori_loop(
            0, 200, lambda i, acc, ab=ab: acc + (ab[0] * (1 + i * 1e-9)) @ ab[1],
            jnp.zeros((ab[0].shape[0], ab[1].shape[1]))))
        t = best_time(f, (a, b))
        rate = 200 * 2 * m * k * n / t
        print(f"  matmul {m}x{k} @ {k}x{n}: {rate / 1e9:.1f} GFLOP/s"
              + (f"; the update's matmuls alone then cap PPO at "
                 f"{rate / flop_per_step:,.0f} env-steps/s" if k == 128 else ""))


if __name__ == "__main__":
    main()
