"""A long run: env-steps through the Gymnasium VectorEnv and through training, with the
process's resident memory sampled every tenth of the run. A leak shows as a
resident size that keeps growing; the check is that every sample after the first
stays within 5% of it (the first sample is taken after a tenth of the run, so
compilation and the first allocations are behind it).

    python benchmarks/bench_longrun.py [--vector-steps 1e8] [--num-envs 4096]
                                       [--train-steps 1e6] [--algo ppo]
                                       [--train-chunk STEPS]

``--train-chunk`` (default: a tenth of the run) samples training more often than
every tenth: one chunk, one evaluation and one sample per STEPS; the samples
before the first tenth of the run are printed as warm-up and the verdict counts
from the first sample at or after a tenth.

Prints one row per sample (steps, resident MiB, change from the first sample,
env-steps/s since the last sample) and the verdict per part. One run on a shared
machine: give ``uptime``'s load with the figures (docs/reliability.md).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

SAMPLES = 10
TOLERANCE = 0.05


def rss_mib() -> float:
    """This process's resident set size (``/proc/self/statm``), in MiB."""
    with open("/proc/self/statm") as f:
        resident_pages = int(f.read().split()[1])
    return resident_pages * os.sysconf("SC_PAGE_SIZE") / 2**20


class Sampler:
    def __init__(self, part: str, baseline_at: int = 0):
        self.part, self.rows, self.baseline_at = part, [], baseline_at
        self._t, self._step = time.perf_counter(), 0
        print(f"[{part}] {'steps':>13} {'RSS MiB':>9} {'vs first':>9} {'env-steps/s':>12}")

    def __call__(self, step: int) -> None:
        now, rss = time.perf_counter(), rss_mib()
        rate = (step - self._step) / max(now - self._t, 1e-9)
        self._t, self._step = now, step
        if step < self.baseline_at:
            print(f"[{self.part}] {step:>13,} {rss:>9.1f} {'warm-up':>9} {rate:>12,.0f}",
                  flush=True)
            return
        self.rows.append((step, rss))
        first = self.rows[0][1]
        print(f"[{self.part}] {step:>13,} {rss:>9.1f} {100 * (rss / first - 1):>+8.2f}% "
              f"{rate:>12,.0f}", flush=True)

    def verdict(self) -> bool:
        first = self.rows[0][1]
        worst = max(abs(r / first - 1) for _, r in self.rows)
        ok = worst <= TOLERANCE
        print(f"[{self.part}] resident memory {'flat' if ok else 'NOT flat'}: largest change "
              f"from the first sample {100 * worst:.2f}% (limit {100 * TOLERANCE:.0f}%) over "
              f"{len(self.rows)} samples; load {os.getloadavg()[0]:.1f}", flush=True)
        return ok


def vector_part(total: int, num_envs: int) -> bool:
    from reload.envs import SimpleSimVectorEnv

    env = SimpleSimVectorEnv(num_envs=num_envs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, num_envs, 2)).astype(np.float32)  # cycled
    every = total // SAMPLES
    sample = Sampler(f"vector x{num_envs}")
    step, i, next_at = 0, 0, every
    while step < total:
        env.step(actions[i % len(actions)])
        i += 1
        step += num_envs
        if step >= next_at:
            sample(step)
            next_at += every
    env.close()
    return sample.verdict()


def train_part(total: int, algo: str, chunk: int = 0) -> bool:
    import tempfile

    from reload.train import train

    every = chunk or total // SAMPLES
    sample = Sampler(f"train {algo}", baseline_at=total // SAMPLES)
    # one chunk (and one evaluation, where the sample is taken) per ``every`` steps
    cfg = {"train": {"chunk_steps": every, "eval_every": 1, "eval_episodes": 8}}
    with tempfile.TemporaryDirectory() as d:
        train(algo, total, seeds=1, config=cfg, out_dir=d, progress=False,
              on_eval=lambda step, mean: sample(step) if step > 0 else None)
    return sample.verdict()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vector-steps", type=float, default=1e8)
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--train-steps", type=float, default=1e6)
    ap.add_argument("--algo", default="ppo")
    ap.add_argument("--train-chunk", type=float, default=0,
                    help="env steps per training chunk and sample (default: a tenth)")
    args = ap.parse_args()
    print(f"load at start: {os.getloadavg()[0]:.1f} (1-min)", flush=True)
    ok = True
    if args.vector_steps > 0:
        ok &= vector_part(int(args.vector_steps), args.num_envs)
    if args.train_steps > 0:
        ok &= train_part(int(args.train_steps), args.algo, int(args.train_chunk))
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
