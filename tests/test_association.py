"""Boxes to targets (reload.sim.association) on built cases, and the core's
observed mask (Detector.detect_observed)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reload.sim import association, core
from reload.sim.detectors import Detector, FormulaDetector, register_detector
from reload.sim.params import ParamError, SimParams

N = 4


def _scores(cls: int, top: float) -> list[float]:
    s = [0.02] * N
    s[cls] = top
    return s


def _case(boxes, scores, centers, depth, candidates, missed="uniform", valid=None):
    boxes = jnp.asarray(boxes, jnp.float32).reshape(-1, 4)
    scores = jnp.asarray(scores, jnp.float32).reshape(-1, N)
    valid = jnp.ones(boxes.shape[0], bool) if valid is None else jnp.asarray(valid)
    return association.associate(boxes, scores, valid, jnp.asarray(centers, jnp.float32),
                                 jnp.asarray(depth, jnp.float32), jnp.asarray(candidates),
                                 missed)


def test_box_probabilities_keep_the_top_score_as_confidence():
    p = np.asarray(association.box_probabilities(jnp.asarray([_scores(2, 0.9),
                                                             [0.0] * N])))
    np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-6)
    # m s / sum(s) + (1 - m) / N with m = 0.9, s = (0.02, 0.02, 0.9, 0.02)
    assert p[0, 2] == pytest.approx(0.9 * 0.9 / 0.96 + 0.1 / N, rel=1e-6)
    np.testing.assert_allclose(p[1], 1.0 / N)  # no score at all: uniform


def test_a_box_covering_one_target_gives_it_the_box_scores():
    a = _case([[10, 10, 30, 40]], [_scores(1, 0.8)], [[20, 25], [50, 25]], [100, 80],
              [True, True])
    assert a.box_target.tolist() == [0]
    assert a.matched.tolist() == [True, False]
    np.testing.assert_allclose(a.probs[0], association.box_probabilities(
        jnp.asarray(_scores(1, 0.8))), rtol=1e-6)
    np.testing.assert_allclose(a.probs[1], 1.0 / N)  # target 1 in view, no box: uniform
    assert a.observed.tolist() == [True, True]


def test_a_box_covering_two_targets_goes_to_the_nearer_in_depth():
    # both centres inside the box; target 1 is nearer (depth 60 < 90)
    a = _case([[0, 0, 40, 40]], [_scores(3, 0.7)], [[10, 10], [30, 30]], [90, 60],
              [True, True])
    assert a.box_target.tolist() == [1]
    assert a.matched.tolist() == [False, True]
    # equal depths: the lower slot
    a = _case([[0, 0, 40, 40]], [_scores(3, 0.7)], [[10, 10], [30, 30]], [50, 50],
              [True, True])
    assert a.box_target.tolist() == [0]


def test_a_box_covering_no_target_is_a_dropped_false_detection():
    a = _case([[0, 0, 5, 5]], [_scores(0, 0.95)], [[20, 20]], [100], [True])
    assert a.box_target.tolist() == [-1]
    assert not bool(a.matched[0])
    np.testing.assert_allclose(a.probs[0], 1.0 / N)
    # a box over a target out of view (not a candidate) matches nothing either
    a = _case([[0, 0, 40, 40]], [_scores(0, 0.95)], [[20, 20]], [100], [False])
    assert a.box_target.tolist() == [-1]
    # nor does a box under the threshold (valid False)
    a = _case([[0, 0, 40, 40]], [_scores(0, 0.2)], [[20, 20]], [100], [True], valid=[False])
    assert a.box_target.tolist() == [-1]


def test_a_target_with_two_boxes_keeps_the_more_confident():
    a = _case([[0, 0, 40, 40], [5, 5, 30, 30]], [_scores(0, 0.5), _scores(2, 0.9)],
              [[20, 20]], [100], [True])
    assert a.box_target.tolist() == [0, 0]
    assert int(jnp.argmax(a.probs[0])) == 2


def test_a_missed_target_is_uniform_or_unobserved_by_the_rule():
    args = ([[60, 60, 64, 64]], [_scores(0, 0.9)], [[10, 10], [30, 30]], [50, 70],
            [True, False])
    uni = _case(*args, missed="uniform")
    unobs = _case(*args, missed="unobserved")
    np.testing.assert_allclose(uni.probs, unobs.probs)
    np.testing.assert_allclose(uni.probs[0], 1.0 / N)
    assert uni.observed.tolist() == [True, True]
    # the missed candidate (slot 0) is not observed; slot 1 is out of view (masked anyway)
    assert unobs.observed.tolist() == [False, True]
    with pytest.raises(ValueError, match="missed detection rule"):
        _case(*args, missed="maybe")


def test_association_runs_under_jit_and_vmap():
    boxes = jnp.asarray([[[0, 0, 40, 40]], [[50, 50, 60, 60]]], jnp.float32)
    scores = jnp.asarray([[_scores(1, 0.9)], [_scores(1, 0.9)]], jnp.float32)
    valid = jnp.ones((2, 1), bool)
    centers = jnp.asarray([[[20, 20]], [[20, 20]]], jnp.float32)
    depth = jnp.full((2, 1), 50.0)
    cand = jnp.ones((2, 1), bool)
    f = jax.jit(jax.vmap(lambda *a: association.associate(*a, missed="unobserved")))
    a = f(boxes, scores, valid, centers, depth, cand)
    assert a.matched[:, 0].tolist() == [True, False]
    assert a.observed[:, 0].tolist() == [True, False]


def test_missed_detection_is_a_validated_param():
    assert SimParams().missed_detection == "uniform"
    assert SimParams(missed_detection="unobserved").missed_detection == "unobserved"
    with pytest.raises(ParamError, match="missed_detection"):
        SimParams(missed_detection="sometimes")


class _HalfBlind(Detector):
    """The formula's vectors, but slot 0 is never observed."""

    name = "test-half-blind"

    def num_draws(self, params):
        return FormulaDetector().num_draws(params)

    def detect(self, u, state, geom, params):
        return FormulaDetector().detect(u, state, geom, params)

    def detect_observed(self, u, state, geom, params):
        probs, c = self.detect(u, state, geom, params)
        return probs, c, jnp.arange(c.shape[0]) != 0


class _Sighted(_HalfBlind):
    """The same vectors, every slot observed (the base class's detect_observed)."""

    name = "test-sighted"
    detect_observed = Detector.detect_observed


def test_the_core_masks_with_in_fov_and_the_detectors_observed():
    register_detector(_HalfBlind())
    register_detector(_Sighted())
    p = SimParams(max_targets=2, fov=179.0, detector="test-sighted")
    blind = p.replace(detector="test-half-blind")
    # both targets straight ahead of the robot, in view
    s = core.make_state(p, robot_pos=[100.0, 250.0], robot_heading=0.0,
                        target_pos=[[200.0, 250.0], [300.0, 260.0]], target_class=[1, 2],
                        budget=10)
    key = jax.random.PRNGKey(3)
    _, s_ref, r_ref, _, i_ref = core.step(key, s, jnp.zeros(2), p)
    _, s_b, _, _, i_b = core.step(key, s, jnp.zeros(2), blind)
    assert i_ref["in_view"].tolist() == [True, True]
    assert i_b["in_view"].tolist() == [False, True]
    assert s_b.obs_count.tolist() == [0, 1]
    assert float(s_b.entropy_sum[0]) == 0.0
    np.testing.assert_array_equal(s_b.entropy_sum[1], s_ref.entropy_sum[1])
    np.testing.assert_array_equal(s_b.prob_sum[1], s_ref.prob_sum[1])
    # the default detect_observed observes every slot
    p = p.replace(detector="formula")
    g = core.geometry(s, p)
    u = jnp.full((core.num_step_draws(p),), 0.5)
    _, _, obs = FormulaDetector().detect_observed(u, s, g, p)
    assert obs.dtype == jnp.bool_ and obs.tolist() == [True, True]
