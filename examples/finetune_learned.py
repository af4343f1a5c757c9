"""Fine-tune a ppo-set checkpoint on another detector (or any SimParams change),
with the training, evaluation and checkpoints of ``reload train``.

    python examples/finetune_learned.py --init src/reload/pretrained/ppo-set.ckpt \\
        --timesteps 2000000 --out runs/ft-learned -e detector=learned

``reload train`` starts from freshly initialised networks; this script starts
``ppo-set`` from the actor-critic parameters of ``--init`` instead (a fresh
optimiser, reward normaliser and learning-rate schedule), by wrapping the
trainer's ``init_state``. The checkpoint must come from ``ppo-set`` with the
packaged network (hidden 64). The run directory is an ordinary one:
``reload evaluate -p OUT/best.ckpt`` reads its best checkpoint.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from reload.ckpt import read_file
from reload.sim.params import parse_options
from reload.train import ppo_set
from reload.train.trainer import train


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--init", required=True, help="a ppo-set policy checkpoint")
    ap.add_argument("--timesteps", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-e", "--env-option", action="append", default=[],
                    help="SimParams field as KEY=VALUE (repeatable)")
    args = ap.parse_args()
    meta, arrays = read_file(args.init)
    if meta.get("algo") != "ppo-set":
        raise SystemExit(f"{args.init}: a {meta.get('algo')!r} checkpoint, not ppo-set")
    start = arrays  # {"params": {...}}, the tree the trainer keeps in ts.params
    fresh = ppo_set.SetPPO.init_state

    def init_state(self, seeds):
        ts = fresh(self, seeds)
        # the trainer vmaps over seeds: give every seed the checkpoint's parameters
        params = jax.tree.map(lambda old, new: jnp.broadcast_to(jnp.asarray(new, old.dtype),
                                                                old.shape),
                              ts.params, start)
        return ts._replace(params=params, opt_state=jax.jit(jax.vmap(self.tx.init))(params))

    ppo_set.SetPPO.init_state = init_state
    res = train("ppo-set", args.timesteps, out_dir=args.out, seed=args.seed,
                env_options=parse_options(args.env_option))
    print(f"fine-tuned ppo-set from {args.init}: best eval return "
          f"{res.best_eval_return:.1f} -> {res.best_checkpoint}")


if __name__ == "__main__":
    main()
