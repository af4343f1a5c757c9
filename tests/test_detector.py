"""The camera and the learned detector (detector="learned"): renders, the shipped
weights, the detector in the step function, and the weights file's errors."""

from __future__ import annotations

import json

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

import reload.envs  # noqa: F401
from reload.sim import camera, core
from reload.sim.learned import (
    DEFAULT_WEIGHTS,
    DetectorWeightsError,
    LearnedDetector,
    load_weights,
    weights_bytes,
)
from reload.sim.params import SimParams

render = jax.jit(camera.render)


def _quiet_uniforms() -> jnp.ndarray:
    """Uniforms with no shift, no noise and blobs of the smallest size in a corner."""
    u = jnp.full((camera.DRAWS_PER_IMAGE,), 0.5, jnp.float32)
    return u.at[6:6 + 4 * camera.NUM_BLOBS].set(1e-3)


def _uniforms(seed: int, n: int) -> jnp.ndarray:
    bits = jax.random.bits(jax.random.PRNGKey(seed), (n, camera.DRAWS_PER_IMAGE), jnp.uint32)
    return core.bits_to_uniform(bits)


def test_renders_are_seeded_and_change_with_angle_and_distance():
    u = _uniforms(0, 2)
    a = np.asarray(render(u[0], 2, 120.0, 30.0))
    assert a.shape == (camera.IMAGE_SIZE, camera.IMAGE_SIZE) and a.dtype == np.float32
    assert 0.0 <= a.min() and a.max() <= 1.0
    np.testing.assert_array_equal(a, np.asarray(render(u[0], 2, 120.0, 30.0)))
    assert np.abs(a - np.asarray(render(u[1], 2, 120.0, 30.0))).mean() > 0.02  # other draws

    q = _quiet_uniforms()
    bg = np.asarray(render(q, 0, 1e6, 0.0))  # the icon too small to see: background only

    def icon_pixels(cls, d, alpha):
        return int((np.abs(np.asarray(render(q, cls, d, alpha)) - bg) > 0.1).sum())

    for cls in range(10):
        # apparent size falls with distance; a side view is narrower than the front
        assert icon_pixels(cls, 80.0, 0.0) > 2 * icon_pixels(cls, 300.0, 0.0) > 0
        assert icon_pixels(cls, 80.0, 90.0) < icon_pixels(cls, 80.0, 0.0)
    def changed(cls, a, b):
        return int((np.abs(np.asarray(render(q, cls, 80.0, a))
                           - np.asarray(render(q, cls, 80.0, b))) > 0.1).sum())

    for cls in (2, 3, 4, 5, 6, 8, 9):  # faces, screens, titles: the front and back differ
        assert changed(cls, 0.0, 180.0) > 20, cls
    assert changed(7, 0.0, 180.0) == 0  # the potted plant looks the same from all sides


def test_shipped_weights_classify_held_out_renders_well_above_chance():
    w = load_weights(DEFAULT_WEIGHTS)
    assert DEFAULT_WEIGHTS.stat().st_size < 1_000_000
    prov = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    assert prov["command"].startswith("reload detector train") and "seed" in prov
    assert prov["weights_sha256"] and prov["versions"]["jax"]
    n = 400
    key = jax.random.PRNGKey(12345)  # not one of the training seed's keys
    kc, kd, ka = jax.random.split(key, 3)
    cls = jax.random.randint(kc, (n,), 0, 10)
    u = _uniforms(777, n)
    near = jax.random.uniform(kd, (n,), minval=50.0, maxval=150.0)
    front = jax.random.uniform(ka, (n,), minval=0.0, maxval=45.0)
    classify = jax.jit(lambda u, c, d, a: w.probabilities(jax.vmap(camera.render)(u, c, d, a)))
    p = np.asarray(classify(u, cls, near, front))
    acc = float((p.argmax(-1) == np.asarray(cls)).mean())
    assert acc > 0.8, acc  # chance is 0.1
    p_far = np.asarray(classify(u, cls, near + 500.0, front + 120.0))
    true = np.asarray(cls)
    # the detector is less sure of far targets seen from behind
    assert p_far[np.arange(n), true].mean() < p[np.arange(n), true].mean() - 0.2


def test_learned_detector_gives_distributions_in_the_step_and_the_env_steps():
    p = SimParams(detector="learned", max_targets=3, max_budget=30)
    assert core.num_step_draws(p) == 3 * camera.DRAWS_PER_IMAGE
    s = core.make_state(p, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[180.0, 100.0], [300.0, 110.0], [100.0, 300.0]],
                        target_heading=[180.0, 0.0, 0.0], target_class=[4, 6, 1], budget=10)
    detect = jax.jit(lambda k, s: core.detect(
        core._uniform_draws(k, core.num_step_draws(p), False)[1], s, p))
    probs, c, g = detect(jax.random.PRNGKey(0), s)
    probs, c = np.asarray(probs), np.asarray(c)
    assert np.all(probs >= 0) and np.allclose(probs.sum(-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(c, probs[np.arange(3), [4, 6, 1]], rtol=1e-6)
    assert list(np.asarray(g.in_fov)) == [True, True, False]
    again, _, _ = detect(jax.random.PRNGKey(0), s)
    np.testing.assert_array_equal(probs, np.asarray(again))  # seeded
    other, _, _ = detect(jax.random.PRNGKey(1), s)
    assert not np.array_equal(probs, np.asarray(other))

    env = gym.make("reload/SimpleSim-v0", detector="learned", max_targets=3, max_budget=30)
    obs, _ = env.reset(seed=3)
    total, hbar = 0.0, None
    for _ in range(12):
        obs, r, term, trunc, info = env.step(np.array([0.0, 1.0], np.float32))
        total += r
        hbar = np.asarray(info["mean_entropy"])
        if trunc:
            break
    assert env.observation_space.contains(obs)
    assert np.all((0 <= hbar) & (hbar <= 1)) and np.isfinite(total)


def test_bad_weights_files_are_refused_with_the_reason(tmp_path):
    missing = tmp_path / "none.msgpack"
    with pytest.raises(DetectorWeightsError, match="none.msgpack.*cannot read"):
        load_weights(missing)
    junk = tmp_path / "junk.msgpack"
    junk.write_bytes(b"\x00not msgpack at all" * 10)
    with pytest.raises(DetectorWeightsError, match="junk.msgpack.*not a reload detector"):
        load_weights(junk)
    good = load_weights(DEFAULT_WEIGHTS)
    wrong = tmp_path / "wrong.msgpack"
    wrong.write_bytes(weights_bytes(good.params, num_classes=10, features=(4, 4, 4),
                                    hidden=good.hidden, temperature=1.0))
    with pytest.raises(DetectorWeightsError, match=r"wrong.msgpack.*do not fit.*\(4, 4, 4\)"):
        load_weights(wrong)
    det = LearnedDetector(DEFAULT_WEIGHTS, name="learned-test")
    with pytest.raises(DetectorWeightsError, match="classify 10 classes.*num_classes=5"):
        det.weights(SimParams(num_classes=5))


def test_detector_train_cli_refuses_a_bad_output_name(tmp_path):
    from reload.cli import _register_all, app

    _register_all()
    res = CliRunner().invoke(app, ["detector", "train", "--out", str(tmp_path / "w.bin")])
    assert res.exit_code == 2 and "must end in .msgpack" in res.output
    assert not (tmp_path / "w.bin").exists()


def test_renderer_shows_the_camera_beside_the_world(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from reload.render.renderer import CAMERA_W, WIDTH, WORLD_PX, SimRenderer

    p = SimParams(max_targets=2)
    s = core.make_state(p, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[160.0, 100.0], [100.0, 400.0]], target_class=[6, 2])
    info = {"in_view": np.array([True, False])}
    frames = []
    for camera_on in (False, True):
        r = SimRenderer(p, mode="rgb_array", camera=camera_on)
        frames.append(r.draw(s, info=info))
        r.close()
    plain, cam = frames
    assert plain.shape == (720, WIDTH, 3) and cam.shape == (720, WIDTH + CAMERA_W, 3)
    np.testing.assert_array_equal(plain[:, :WORLD_PX], cam[:, :WORLD_PX])  # the same world
    np.testing.assert_array_equal(plain[:, WORLD_PX:], cam[:, WORLD_PX + CAMERA_W:])  # panel
    # the first target tile, under the first-person frame (300 px from row 28)
    tile = cam[370:470, WORLD_PX + 38:WORLD_PX + 138].astype(float)
    assert tile.std() > 10  # the in-view target's camera image, not an empty column


def test_harness_evaluates_with_the_learned_detector():
    from reload.evaluate import evaluate

    p = SimParams(detector="learned", max_targets=2, max_budget=12)
    r = evaluate("handcrafted", 4, seed=0, params=p, batch_size=4)  # vmap over episodes
    again = evaluate("handcrafted", 4, seed=0, params=p, batch_size=4)
    np.testing.assert_array_equal(r.episode_return, again.episode_return)  # seeded
    assert np.all(np.isfinite(r.episode_return)) and np.all(r.episode_return >= 0)
    assert r.episode_return.max() > 0  # some target was seen and classified


def test_fast_path_gives_the_reference_detections_for_targets_in_view():
    """detector="learned" renders and classifies only the slots in view (gathered
    into a buffer, lax.switch on their count, batched over episodes by a
    custom_vmap rule); fast=False renders every slot. Same uniforms, same
    probabilities for every slot in view, however many are in view."""
    from reload.sim.detectors import register_detector

    register_detector(LearnedDetector(name="learned-reference-test", fast=False))
    fast = SimParams(detector="learned", max_targets=3, fov=120.0)
    ref = SimParams(detector="learned-reference-test", max_targets=3, fov=120.0)

    def detect(p):
        return lambda k, s: core.detect(
            core._uniform_draws(k, core.num_step_draws(p), False)[1], s, p)

    keys = jax.random.split(jax.random.PRNGKey(7), 8)
    _, st = jax.vmap(lambda k: core.reset(k, fast))(keys)
    pf, cf, g = jax.jit(jax.vmap(detect(fast)))(keys, st)
    pr, cr, _ = jax.jit(jax.vmap(detect(ref)))(keys, st)
    seen = np.asarray(g.in_fov & jax.vmap(lambda s: core.target_mask(s, fast))(st))
    assert 0 < seen.sum() < seen.size  # some slots in view, some not
    np.testing.assert_allclose(np.asarray(pf)[seen], np.asarray(pr)[seen], atol=1e-5)
    np.testing.assert_allclose(np.asarray(cf)[seen], np.asarray(cr)[seen], atol=1e-5)
    np.testing.assert_allclose(np.asarray(pf)[~seen], 0.1, rtol=1e-6)  # uniform, masked away

    # nested vmap flattens again: the same probabilities
    pn, _, _ = jax.jit(jax.vmap(jax.vmap(detect(fast))))(
        keys.reshape(2, 4, -1), jax.tree.map(lambda a: a.reshape((2, 4) + a.shape[1:]), st))
    np.testing.assert_allclose(np.asarray(pn).reshape(pf.shape)[seen], np.asarray(pf)[seen],
                               atol=1e-5)

    # one episode (no vmap): every slot in view, then none
    one_f, one_r = jax.jit(detect(fast)), jax.jit(detect(ref))
    k = jax.random.PRNGKey(3)
    for heading, n_in_view in ((0.0, 3), (180.0, 0)):
        s = core.make_state(fast, robot_pos=[100.0, 300.0], robot_heading=heading,
                            target_pos=[[180.0, 300.0], [300.0, 340.0], [400.0, 250.0]],
                            target_heading=[180.0, 90.0, 0.0], target_class=[4, 6, 1])
        p1, c1, g1 = one_f(k, s)
        assert int(np.asarray(g1.in_fov).sum()) == n_in_view
        if n_in_view:
            np.testing.assert_allclose(np.asarray(p1), np.asarray(one_r(k, s)[0]), atol=1e-5)
        else:
            np.testing.assert_allclose(np.asarray(p1), 0.1, rtol=1e-6)
