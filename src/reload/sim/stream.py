"""The simulator's random stream (numerics 2): random words from a counter hash.

A stream key is two uint32 words (a raw ``jax.random.PRNGKey``). Word ``i`` of a
key is a hash of the key and the counter ``i`` (:func:`words`), so any word is
computed on its own, in any layout, with a few integer operations. Words 0 and 1
are the stream's next key (:func:`next_key`); a reset's or a step's draws are the
words from 2 on.

- :func:`uniforms`: float32 uniforms in (0, 1) with 23 random bits each, one word
  each (a reset's draws, the detector's noise).
- :func:`coarse_uniforms`: uniforms with 16 random bits, two per word (the
  formula detector's class shares: their resolution of 2**-16 is far below what
  any of its figures can resolve, and they halve the words a step draws).

Why not ``jax.random``: on the CPU, JAX lowers threefry-2x32 to a rolled loop of
5 iterations whose kernels and loop-carry copies were 27% of a batched step's
kernel time (docs/speed.md). The hash is the 32-bit finaliser of MurmurHash3
(``fmix32``), applied twice with one key word mixed in before each application.
It passes the statistical tests of tests/test_sim.py (Kolmogorov-Smirnov on the
uniforms, correlations between neighbouring words, counters and keys); it is not
a cryptographic generator, and nothing here needs one. Numerics 1 (reload up to
0.2) drew with ``jax.random.bits``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array

#: The counter of a reset's or a step's first draw (0 and 1 are the next key).
FIRST_DRAW = 2

_GOLDEN = 0x9E3779B9  # 2**32 / golden ratio: spreads consecutive counters


def _fmix32(h: Array) -> Array:
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


def hash_words(k0: Array, k1: Array, counter: Array) -> Array:
    """The words of the keys ``(k0, k1)`` at ``counter`` (uint32, broadcasting):
    ``fmix32(fmix32(counter * golden + k1) ^ k0)``. Elementwise, so a caller can
    lay the batch out as it likes (the formula detector puts it last)."""
    c = counter.astype(jnp.uint32) * jnp.uint32(_GOLDEN)
    return _fmix32(_fmix32(c + k1.astype(jnp.uint32)) ^ k0.astype(jnp.uint32))


def words(key: Array, start: int, n: int) -> Array:
    """``(n,)`` uint32: words ``start .. start + n - 1`` of the stream key ``key``."""
    key = raw_key(key)
    return hash_words(key[0], key[1], jnp.arange(start, start + n, dtype=jnp.uint32))


def raw_key(key: Array) -> Array:
    """``key`` as its two uint32 words (a typed ``jax.random.key`` gives its data)."""
    key = jnp.asarray(key)
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return key.astype(jnp.uint32)


def next_key(key: Array) -> Array:
    """The stream's next key after ``key`` (its words 0 and 1)."""
    return words(key, 0, 2)


def bits_to_uniform(bits: Array) -> Array:
    """uint32 random bits -> float32 uniforms in the open interval (0, 1)
    (23 mantissa bits, offset by half a step so that 0 and 1 never occur, which
    keeps the inverse normal CDF finite)."""
    return ((bits >> 9).astype(jnp.float32) + 0.5) * (1.0 / (1 << 23))


def halves_to_uniform(w: Array) -> Array:
    """``(k, ...)`` uint32 words -> ``(2 k, ...)`` float32 uniforms in (0, 1) with 16
    bits each: each word's low half, then its high half (the leading axis)."""
    lo = (w & jnp.uint32(0xFFFF)).astype(jnp.float32)
    hi = (w >> 16).astype(jnp.float32)
    both = jnp.stack([lo, hi], axis=1).reshape((2 * w.shape[0],) + w.shape[1:])
    return (both + 0.5) * (1.0 / (1 << 16))


def num_words(fine: int, coarse: int) -> int:
    """Words that ``fine`` 23-bit and ``coarse`` 16-bit uniforms take."""
    return fine + (coarse + 1) // 2


def uniforms(key: Array, fine: int, coarse: int = 0) -> Array:
    """``(fine + coarse,)`` uniforms in (0, 1) from the draws of ``key``: ``fine`` of
    23 bits (one word each), then ``coarse`` of 16 bits (two per word)."""
    w = words(key, FIRST_DRAW, num_words(fine, coarse))
    u = bits_to_uniform(w[:fine])
    if not coarse:
        return u
    return jnp.concatenate([u, halves_to_uniform(w[fine:])[:coarse]])
