"""What a candidate move's looks at the targets other than the goal are worth;
the expected entropy of a look under the facing posterior, evaluated sparsely
under vmap with the dense call's bits.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from reload.policies.planner.belief import Memory, hypotheses
from reload.policies.planner.goal import Goal
from reload.policies.planner.moves import Prediction
from reload.policies.planner.tables import (
    A_STEP,
    D_STEP,
    PlanConfig,
    Tables,
    entropy_tables,
    lookup_da,
    near_index,
    wrap,
)
from reload.sim.params import SimParams


def expected_look_entropy(tab: Tables, d, from_t, w):
    """E[H] of a look at distance ``d`` from direction ``from_t`` (target -> robot,
    planner's frame), averaged over the facing posterior ``w`` (..., K)."""
    a = jnp.abs(wrap(from_t[..., None] - hypotheses()))
    h = lookup_da(tab.h_da, jnp.broadcast_to(d[..., None], a.shape), a)
    return jnp.sum(h * w, axis=-1)


def _fma32(a, b, c):
    """fl32(a * b + c) rounded once, as a fused multiply-add (which JAX does not
    expose): the product of two float32 is exact in float64, the float64 sum is
    made round-to-odd (its exact error by TwoSum decides the last bit), and
    rounding that to float32 is then the correctly rounded result (Boldo and
    Melquiond, "Emulation of FMA and correctly rounded sums: proved algorithms
    using rounding to odd", 2008)."""
    with jax.enable_x64(True):
        x = a.astype(jnp.float64) * b.astype(jnp.float64)
        y = c.astype(jnp.float64)
        s = x + y
        bb = s - x
        err = (x - (s - bb)) + (y - bb)
        bits = jax.lax.bitcast_convert_type(s, jnp.uint64)
        fix = (err != 0) & ((bits & 1) == 0)
        bits = jnp.where(fix, jnp.where((err > 0) == (s > 0), bits + 1, bits - 1), bits)
        return jax.lax.bitcast_convert_type(bits, jnp.float64).astype(jnp.float32)


def _lookup_da_unfused(table: np.ndarray, d: jax.Array, alpha: jax.Array,
                       zero: jax.Array) -> jax.Array:
    """:func:`lookup_da` with every product rounded before it is added, as the
    dense call's fused reduction computes it; XLA's own loop fusions would
    contract ``a * b + c * d`` into a fused multiply-add (rounded once). Each
    product passes through its bits or'ed with ``zero`` (an int32 0 that the
    compiler cannot see is 0), so no add can be fused with it."""
    def rounded(p):
        bits = jax.lax.bitcast_convert_type(p, jnp.int32) | zero
        return jax.lax.bitcast_convert_type(bits, jnp.float32)

    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    y = jnp.clip(alpha / A_STEP, 0.0, table.shape[1] - 1.001)
    i, j = jnp.floor(x).astype(jnp.int32), jnp.floor(y).astype(jnp.int32)
    fx, fy = x - i, y - j
    t = jnp.asarray(table)
    a = rounded(t[i, j] * (1 - fy)) + rounded(t[i, j + 1] * fy)
    b = rounded(t[i + 1, j] * (1 - fy)) + rounded(t[i + 1, j + 1] * fy)
    return rounded(a * (1 - fx)) + rounded(b * fx)


def _dense_order_mean(tab: Tables, d, from_t, w, zero):
    """:func:`expected_look_entropy` of looks (N,) under posteriors ``w`` (N, K),
    summed over the hypotheses in the order the dense call's fused reduction
    (XLA CPU's YNN fusion of the vmapped (B, C, T, K) sum) uses: two running
    sums, of the even and of the odd hypotheses, each a chain of fused
    multiply-adds, then added, each product of the interpolation rounded
    (:func:`_lookup_da_unfused`). Found by reading the compiled HLO and matching
    emulations against it (jaxlib 0.10.2, x86 CPU); the values are the dense
    call's to the bit on the harness's episodes (tests/test_planner.py), and a
    compiler that sums otherwise fails that test."""
    a = jnp.abs(wrap(from_t[..., None] - hypotheses()))
    h = _lookup_da_unfused(tab.h_da, jnp.broadcast_to(d[..., None], a.shape), a, zero)
    acc = [jnp.zeros(d.shape, jnp.float32), jnp.zeros(d.shape, jnp.float32)]
    for k in range(h.shape[-1]):
        acc[k % 2] = _fma32(h[..., k], w[..., k], acc[k % 2])
    return acc[0] + acc[1]


# a batch of decisions (the harness's vmap) evaluates only the looks that count:
# on the harness's episodes about 5% of the (candidate, target) pairs bring their
# target into view, and the others' look values are discarded, so computing the
# expected entropy of every pair under each of the FACING_BINS hypotheses was
# most of a decision's time. A batch evaluates its counted pairs in the smallest
# of these capacities (pairs // share) that holds them, or, with more, densely.
SPARSE_SHARES = (32, 16, 8)


@functools.lru_cache(maxsize=16)
def _look_entropy_fn(params: SimParams) -> Callable:
    """``f(d, from_t, w, active) -> (C, T)``: :func:`expected_look_entropy` of the
    looks from distances ``d`` and directions ``from_t`` (C, T) under the facing
    posteriors ``w`` (T, K), exact where ``active`` and unspecified (finite)
    elsewhere. One call computes every pair; under ``vmap`` (a batch of decisions)
    only the active pairs of the whole batch are, by :func:`_dense_order_mean`,
    which rounds and sums as XLA's compilation of the dense batch does, so the
    active values are the dense ones to the bit (tests/test_planner.py). A batch
    with more active pairs than the largest capacity runs the dense computation."""
    tab = entropy_tables(params)

    def dense(d, from_t, w):
        return expected_look_entropy(tab, d, from_t, w[None])

    @jax.custom_batching.custom_vmap
    def f(d, from_t, w, active):
        return dense(d, from_t, w)

    @f.def_vmap
    def _batched(axis_size, in_batched, d, from_t, w, active):
        d, from_t, w, active = (x if b else jnp.broadcast_to(x, (axis_size,) + x.shape)
                                for x, b in zip((d, from_t, w, active), in_batched, strict=True))
        shape = d.shape  # (B, C, T)
        n = math.prod(shape)
        caps = sorted({max(n // share, 1) for share in SPARSE_SHARES})

        def sparse(cap):
            flat = active.reshape(-1)
            (idx,) = jnp.nonzero(flat, size=cap, fill_value=n)
            ok = idx < n
            i = jnp.where(ok, idx, 0)
            lane, t = i // (shape[1] * shape[2]), i % shape[2]
            h = _dense_order_mean(tab, d.reshape(-1)[i], from_t.reshape(-1)[i], w[lane, t],
                                  zero)
            return jnp.zeros((n,), h.dtype).at[idx].set(h, mode="drop").reshape(shape)

        def full():
            return jax.vmap(dense)(d, from_t, w)

        count = jnp.sum(active.astype(jnp.int32))
        zero = (count < 0).astype(jnp.int32)  # 0, but not a constant
        tier = sum((count > cap).astype(jnp.int32) for cap in caps)
        branches = [functools.partial(sparse, cap) for cap in caps] + [full]
        return jax.lax.switch(tier, branches), True

    return f


def look_values(o, mem: Memory, goal: Goal, pred: Prediction, params: SimParams,
                cfg: PlanConfig, stalled=False) -> jax.Array:
    """(C,) what each candidate's looks are worth, in entropy-steps, for every
    target but the goal (whose looks :func:`goal_cost` prices).

    A visited target: R * (Hbar - Hbar'), the exact expected change of its mean
    over the rest of the episode. A target still to be visited (planned arrival
    t_k): the gain until its visit minus the loss after it, since a look now
    dilutes the close looks to come (``dwell_guess`` of them). While
    ``stalled``, looks stop counting against a move (only gains count)."""
    tab = entropy_tables(params)
    budget = o.budget.astype(jnp.float32)
    hbar = jnp.where(o.mask, o.entropy, 1.0)[None, :]
    n = mem.count.astype(jnp.float32)[None, :]
    is_goal = (jnp.arange(params.max_targets) == goal.index)[None, :] & goal.has
    counted = pred.in_view & ~is_goal
    # only the counted pairs' values are used below (the rest are masked out)
    h_new = _look_entropy_fn(params)(pred.dist, pred.from_t, mem.facing_w, counted)
    h_close = float(tab.h_dist[near_index(params)])
    new_mean = (n * hbar + h_new) / (n + 1.0)
    v_known = budget * (hbar - new_mean)
    d = cfg.dwell_guess
    tk = jnp.where(jnp.isfinite(goal.arrive), jnp.minimum(goal.arrive, budget), budget)[None, :]
    without = (n * hbar + d * h_close) / (n + d)
    with_ = (n * hbar + h_new + d * h_close) / (n + 1.0 + d)
    v_future = tk * (hbar - new_mean) - (budget - tk) * (with_ - without)
    v = jnp.where(mem.visited[None, :], v_known, v_future)
    v = jnp.where(stalled, jnp.maximum(v, 0.0), v)
    return jnp.sum(jnp.where(counted, v, 0.0), axis=1)
