"""Numerics 2 (docs/reliability.md): the counter-hash stream's statistics, and the
formula detector's fast path (entropy from the shares, batch-minor under vmap)
against its reference, ``detect(u, ...)`` and the entropy of its vectors.

The statistical tests use fixed keys, so each is deterministic on one machine;
their thresholds (p > 1e-4, correlations within 5 standard errors) would fail a
stream that is off by far less than the thesis's figures could show."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from reload.sim import core, stream
from reload.sim.params import SimParams

N = 200_000


def _keys(n: int, seed: int = 0) -> jax.Array:
    return jax.vmap(jax.random.PRNGKey)(jnp.arange(seed, seed + n))


@pytest.fixture(scope="module")
def draws():
    """Uniforms of 20,000 keys x 10 draws (fine) and x 20 (coarse), and raw words."""
    keys = _keys(N // 10)
    fine = jax.jit(jax.vmap(lambda k: stream.uniforms(k, 10)))(keys)
    coarse = jax.jit(jax.vmap(lambda k: stream.uniforms(k, 0, 10)))(keys)
    words = jax.jit(jax.vmap(lambda k: stream.words(k, 0, 12)))(keys)
    return np.asarray(fine), np.asarray(coarse), np.asarray(words)


def test_uniforms_are_uniform_in_the_open_interval(draws):
    fine, coarse, _ = draws
    for u, bits in ((fine, 23), (coarse, 16)):
        assert u.min() > 0.0 and u.max() < 1.0
        assert stats.kstest(u.ravel(), "uniform").pvalue > 1e-4
        # every draw position alone, too (a counter that hashes badly shows here)
        for j in range(u.shape[1]):
            assert stats.kstest(u[:, j], "uniform").pvalue > 1e-4, (bits, j)
        # the resolution is what it says: values on the grid (k + 0.5) / 2**bits
        k = u * (1 << bits) - 0.5
        np.testing.assert_array_equal(k, np.round(k))


def test_words_are_uncorrelated_across_counters_keys_and_bits(draws):
    _, _, words = draws
    limit = 5.0 / np.sqrt(words.shape[0])
    x = (words >> 8).astype(np.float64)  # 24 high bits
    c = np.corrcoef(x.T)
    off = c[~np.eye(c.shape[0], dtype=bool)]
    assert np.abs(off).max() < limit  # counter i against counter j, one key
    # neighbouring keys (PRNGKey(i) and PRNGKey(i + 1)), the same counter
    assert abs(np.corrcoef(x[:-1, 5], x[1:, 5])[0, 1]) < limit
    # a key against its next key's words (the stream's chain)
    keys = _keys(N // 10)
    nxt = jax.vmap(stream.next_key)(keys)
    after = np.asarray(jax.vmap(lambda k: stream.words(k, 2, 4))(nxt) >> 8, np.float64)
    for j in range(4):
        assert abs(np.corrcoef(x[:, 2 + j], after[:, j])[0, 1]) < limit
    # each bit is a fair coin (32 bits x 12 counters)
    ones = np.stack([(words >> b) & 1 for b in range(32)]).mean(axis=1)
    assert np.abs(ones - 0.5).max() < 5 * 0.5 / np.sqrt(words.shape[0])


def test_next_key_is_the_streams_words_0_and_1_and_typed_keys_work():
    k = jax.random.PRNGKey(3)
    np.testing.assert_array_equal(stream.next_key(k), stream.words(k, 0, 2))
    typed = jax.random.key(3)
    np.testing.assert_array_equal(stream.uniforms(typed, 4, 3), stream.uniforms(k, 4, 3))
    assert not np.array_equal(stream.uniforms(k, 4), stream.uniforms(jax.random.PRNGKey(4), 4))


def _in_view_state(params: SimParams, key) -> core.SimState:
    """A reset world with the robot 40 units from target 0, facing it."""
    _, st = core.reset(key, params)
    return st._replace(robot_pos=st.target_pos[0] - jnp.array([40.0, 0.0]),
                       robot_heading=jnp.float32(0.0))


def test_the_noise_is_gaussian_and_the_shares_proportional_to_uniforms():
    """The formula's distribution (semantics §3): c = clip(c0 + std z) with z standard
    normal, and the other classes' probabilities (1 - c) s_k / S with s_k uniform."""
    p = SimParams(noise_std=0.05)
    keys = _keys(N // 5, seed=7)
    st = _in_view_state(p, jax.random.PRNGKey(0))
    g = core.geometry(st, p)
    c0 = float(core.true_class_confidence(g.distance, g.alpha, p)[0])
    probs, c, _ = jax.jit(jax.vmap(lambda k: core.detect(core.step_uniforms(k, p), st, p)))(keys)
    z = (np.asarray(c[:, 0], np.float64) - c0) / p.noise_std  # c0 +- 6 std stays in [0, 1]
    assert 0.2 < c0 < 0.8
    assert stats.kstest(z, "norm").pvalue > 1e-4
    true = int(st.target_class[0])
    others = np.delete(np.asarray(probs[:, 0], np.float64), true, axis=1)
    rest = others / (1.0 - np.asarray(c[:, 0], np.float64))[:, None]  # s_k / S
    np.testing.assert_allclose(rest.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(probs[:, 0, true]), np.asarray(c[:, 0]))
    # s_k / s_0 (the S cancels) is the ratio of two independent uniforms
    ratio = rest[:, 1] / rest[:, 0]
    cdf = lambda r: np.where(r <= 1, r / 2, 1 - 1 / (2 * r))  # noqa: E731
    assert stats.kstest(ratio, cdf).pvalue > 1e-4


@pytest.mark.parametrize("kw", [{}, {"num_classes": 2}, {"num_classes": 37, "max_targets": 3},
                                {"num_classes": 1000, "max_targets": 2}])
def test_the_fast_step_is_the_reference_step(kw):
    """core.step (the formula detector's detect_entropy: entropy from the shares,
    batch-minor under vmap and nested vmap) gives what step_from_uniforms gives on
    the same draws (detect and the entropy of its vectors): the same integers and
    vectors, the entropies within a few float32 ulps."""
    p = SimParams(**kw)
    keys = _keys(96)
    _, states = jax.vmap(lambda k: core.reset(k, p))(keys)
    # face each env's first target from 40 units, so that every step sees something
    states = states._replace(robot_pos=states.target_pos[:, 0] - jnp.array([40.0, 0.0]),
                             robot_heading=jnp.zeros(96))
    act = jnp.zeros((96, 2))
    ref = jax.jit(jax.vmap(lambda k, s, a: core.step_from_uniforms(
        core.step_uniforms(k, p), s, a, p)))(keys, states, act)
    fast = jax.jit(jax.vmap(lambda k, s, a: core.step(k, s, a, p)))(keys, states, act)
    nested = jax.jit(jax.vmap(jax.vmap(lambda k, s, a: core.step(k, s, a, p))))(
        *jax.tree.map(lambda x: x.reshape((4, 24) + x.shape[1:]), (keys, states, act)))
    one = core.step(keys[5], jax.tree.map(lambda x: x[5], states), act[5], p)
    assert int(ref[1].obs_count.sum()) >= 96
    for got in (fast, jax.tree.map(lambda x: x.reshape((96,) + x.shape[2:]), nested)):
        _, s_got, r_got, _, info = got
        _, s_ref, r_ref, _, info_ref = ref
        np.testing.assert_array_equal(s_got.obs_count, s_ref.obs_count)
        np.testing.assert_array_equal(info["confidence"], info_ref["confidence"])
        np.testing.assert_allclose(s_got.prob_sum, s_ref.prob_sum, atol=1e-6)
        np.testing.assert_allclose(s_got.entropy_sum, s_ref.entropy_sum, atol=1e-6)
        np.testing.assert_allclose(r_got, r_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(one[1].entropy_sum, ref[1].entropy_sum[5], atol=1e-6)


def test_without_prob_sum_only_prob_sum_stays():
    p = SimParams()
    keys = _keys(64)
    _, states = jax.vmap(lambda k: core.reset(k, p))(keys)
    act = jnp.full((64, 2), 0.3)

    def run(prob_sum):
        def body(c, _):
            k, s = c
            k, _, s, r, _, _ = core.step_autoreset_batch(k, s, act, p, prob_sum=prob_sum)
            return (k, s), r
        return jax.lax.scan(body, (keys, states), None, length=30)

    (_, with_p), r1 = jax.jit(lambda: run(True))()
    (_, without), r2 = jax.jit(lambda: run(False))()
    assert float(with_p.prob_sum.sum()) > 0 and float(without.prob_sum.sum()) == 0
    np.testing.assert_array_equal(r1, r2)
    for a, b in zip(with_p._replace(prob_sum=None), without._replace(prob_sum=None),
                    strict=True):
        if a is not None:
            np.testing.assert_array_equal(a, b)


def test_the_vectorised_atan2_and_mod_agree_with_numpy():
    rng = np.random.default_rng(0)
    y = (rng.normal(size=100_000) * rng.choice([1e-3, 1.0, 100.0], 100_000)).astype(np.float32)
    x = rng.normal(size=100_000).astype(np.float32)
    got = np.asarray(jax.jit(core.arctan2)(y, x), np.float64)
    assert np.abs(got - np.arctan2(y.astype(np.float64), x.astype(np.float64))).max() < 3e-7
    for yy, xx in ((0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.0)):
        assert float(core.arctan2(jnp.float32(yy), jnp.float32(xx))) == float(
            np.arctan2(np.float32(yy), np.float32(xx)))
    d = rng.uniform(-1000, 1000, 100_000).astype(np.float32)
    m = np.asarray(jax.jit(core.mod360)(d))
    assert m.min() >= 0.0 and m.max() < 360.0
    np.testing.assert_allclose(m, np.mod(d.astype(np.float64), 360.0), atol=1e-4)
