"""Pack a pytree of small arrays into one float32 vector, and back.

Why: a jitted call on this CPU costs about 13 us of dispatch plus about 2 us per
argument and result leaf. The single Gymnasium env steps one environment per
call, so it passes its whole state (and key) as one packed vector and gets one
vector back, which is what makes it fast (see benchmarks/bench_sim.py). Integer
and boolean leaves are bit-cast, so packing is exact.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Layout(NamedTuple):
    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[Any, ...]
    sizes: tuple[int, ...]

    @property
    def size(self) -> int:
        return int(sum(self.sizes))


def layout_of(tree: Any) -> Layout:
    """The layout of a pytree (of arrays or ``jax.ShapeDtypeStruct``)."""
    leaves, treedef = jax.tree.flatten(tree)
    shapes = tuple(tuple(x.shape) for x in leaves)
    dtypes = tuple(jnp.dtype(x.dtype) for x in leaves)
    sizes = tuple(int(np.prod(s)) for s in shapes)
    return Layout(treedef, shapes, dtypes, sizes)


def _to_f32(x: jax.Array) -> jax.Array:
    x = jnp.asarray(x)
    if x.dtype == jnp.float32:
        return x.ravel()
    if x.dtype == jnp.bool_:
        x = x.astype(jnp.int32)
    if x.dtype in (jnp.int32, jnp.uint32):
        return jax.lax.bitcast_convert_type(x, jnp.float32).ravel()
    return x.astype(jnp.float32).ravel()


def pack(tree: Any) -> jax.Array:
    """One float32 vector holding every leaf of ``tree`` (inside or outside jit)."""
    leaves = jax.tree.leaves(tree)
    if not leaves:
        return jnp.zeros((0,), jnp.float32)
    return jnp.concatenate([_to_f32(x) for x in leaves])


def unpack(vec: jax.Array, layout: Layout) -> Any:
    """Inverse of :func:`pack` under jit (JAX arrays)."""
    out, i = [], 0
    for shape, dtype, n in zip(layout.shapes, layout.dtypes, layout.sizes, strict=True):
        part = vec[i : i + n]
        i += n
        if dtype == jnp.float32:
            leaf = part
        elif dtype == jnp.bool_:
            leaf = jax.lax.bitcast_convert_type(part, jnp.int32).astype(jnp.bool_)
        elif dtype in (jnp.int32, jnp.uint32):
            leaf = jax.lax.bitcast_convert_type(part, dtype)
        else:
            leaf = part.astype(dtype)
        out.append(leaf.reshape(shape))
    return jax.tree.unflatten(layout.treedef, out)


def unpack_numpy(vec: np.ndarray, layout: Layout) -> Any:
    """Inverse of :func:`pack` in NumPy (views where possible; no JAX dispatch)."""
    vec = np.asarray(vec, dtype=np.float32)
    out, i = [], 0
    for shape, dtype, n in zip(layout.shapes, layout.dtypes, layout.sizes, strict=True):
        part = vec[i : i + n]
        i += n
        if dtype == np.float32:
            leaf = part
        elif dtype == np.bool_:
            leaf = part.view(np.int32).astype(bool)
        elif dtype in (np.int32, np.uint32):
            leaf = part.view(dtype)
        else:
            leaf = part.astype(dtype)
        out.append(leaf.reshape(shape))
    return jax.tree.unflatten(layout.treedef, out)
