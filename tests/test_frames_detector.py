"""detector="frames": the box detector (reload.sim.boxnet), its weights files, the
detector in the step under jit and vmap, training, and the CLI's refusals."""

from __future__ import annotations

import hashlib
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization
from typer.testing import CliRunner

from reload.sim import association, boxnet, core
from reload.sim.detectors import register_detector
from reload.sim.frames_detector import KEY_DRAWS, FramesDetector, key_from_uniforms
from reload.sim.learned import DetectorWeightsError
from reload.sim.params import ParamError, SimParams


@pytest.fixture(scope="module")
def fresh_weights(tmp_path_factory):
    """An untrained (freshly initialised) weights file: its outputs are not
    meaningful, its shapes and plumbing are the shipped detector's."""
    path = tmp_path_factory.mktemp("w") / "fresh.msgpack"
    net = boxnet.init_params(jax.random.PRNGKey(0), 10, 64)
    path.write_bytes(boxnet.weights_bytes(net, num_classes=10, frame_size=64,
                                          features=boxnet.DEFAULT_FEATURES))
    return path


def test_key_from_uniforms_carries_the_draws_random_bits():
    bits = jax.random.bits(jax.random.PRNGKey(7), (KEY_DRAWS,), jnp.uint32)
    key = np.asarray(key_from_uniforms(core.bits_to_uniform(bits)))
    b = np.asarray(bits) >> 9  # the 23 bits a uniform keeps
    assert key.dtype == np.uint32
    assert key[0] == (b[0] | ((b[2] << 23) & 0xFFFFFFFF))
    assert key[1] == (b[1] | ((b[3] << 23) & 0xFFFFFFFF))


def test_decode_finds_one_box_per_peak_where_the_regression_puts_it():
    g, n = 16, 3
    heat = jnp.full((g, g, n), -9.0)
    heat = heat.at[5, 9, 2].set(3.0)          # a peak of class 2 at row 5, column 9
    heat = heat.at[5:8, 1:4, 0].set(1.0)      # a flat 3 x 3 top of class 0: one peak
    reg = jnp.zeros((g, g, 4))               # offsets sigmoid(0) = 0.5, size exp(0) = 1 cell
    reg = reg.at[5, 9, 2:].set(jnp.log(3.0))  # 3 x 3 cells = 12 pixels
    d = boxnet.decode(heat, reg, 4, 0.3)
    assert d.boxes.shape == (4, 4) and d.scores.shape == (4, n)
    assert d.valid.tolist() == [True, True, False, False]
    cx, cy = (9 + 0.5) * boxnet.STRIDE, (5 + 0.5) * boxnet.STRIDE
    np.testing.assert_allclose(d.boxes[0], [cx - 6, cy - 6, cx + 6, cy + 6], rtol=1e-5)
    assert int(jnp.argmax(d.scores[0])) == 2
    assert float(d.score[0]) == pytest.approx(float(jax.nn.sigmoid(3.0)), rel=1e-6)
    assert int(jnp.argmax(d.scores[1])) == 0  # the flat top gave one box, not nine


def test_weights_round_trip_and_bad_files_are_refused(tmp_path, fresh_weights):
    w = boxnet.load_weights(fresh_weights)
    assert (w.num_classes, w.frame_size, w.features) == (10, 64, boxnet.DEFAULT_FEATURES)
    with pytest.raises(DetectorWeightsError, match="cannot read"):
        boxnet.load_weights(tmp_path / "missing.msgpack")
    junk = tmp_path / "junk.msgpack"
    junk.write_bytes(b"\x00not weights" * 10)
    with pytest.raises(DetectorWeightsError, match="not a reload box-detector"):
        boxnet.load_weights(junk)
    # one parameter byte changed: the checksum catches it
    doc = serialization.msgpack_restore(fresh_weights.read_bytes())
    payload = bytearray(doc["params"])
    payload[len(payload) // 2] ^= 0xFF
    doc["params"] = bytes(payload)
    corrupt = tmp_path / "corrupt.msgpack"
    corrupt.write_bytes(serialization.msgpack_serialize(doc))
    with pytest.raises(DetectorWeightsError, match="corrupt"):
        boxnet.load_weights(corrupt)
    # parameters of another width under the shipped header: wrong shapes
    small = boxnet.init_params(jax.random.PRNGKey(0), 10, 64, (4, 4, 4))
    wrong = tmp_path / "wrong.msgpack"
    data = serialization.msgpack_restore(boxnet.weights_bytes(
        small, num_classes=10, frame_size=64, features=(4, 4, 4)))
    data["features"] = list(boxnet.DEFAULT_FEATURES)
    wrong.write_bytes(serialization.msgpack_serialize(data))
    with pytest.raises(DetectorWeightsError, match="do not fit"):
        boxnet.load_weights(wrong)
    det = FramesDetector(fresh_weights, name="frames-mismatch-test")
    with pytest.raises(DetectorWeightsError, match="num_classes=5"):
        det.weights(SimParams(num_classes=5))
    with pytest.raises(DetectorWeightsError, match="frame_size=32"):
        det.weights(SimParams(frame_size=32))
    # the frames: prefix reads the file when the params are made
    with pytest.raises(ParamError, match="cannot read"):
        SimParams(detector=f"frames:{tmp_path / 'missing.msgpack'}")


def _states(params, n, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return jax.vmap(lambda k: core.reset(k, params)[1])(keys)


def test_frames_detector_in_the_step_under_jit_and_vmap(fresh_weights):
    register_detector(FramesDetector(fresh_weights, name="frames-fresh-test"))
    p = SimParams(detector="frames-fresh-test", max_targets=3, max_budget=20, fov=90.0)
    states = _states(p, 6)
    keys = jax.random.split(jax.random.PRNGKey(1), 6)
    act = jnp.zeros((6, 2))
    step = jax.jit(jax.vmap(lambda k, s, a: core.step(k, s, a, p)))
    _, s1, r, _, info = step(keys, states, act)
    _, s1b, _, _, _ = step(keys, states, act)
    np.testing.assert_array_equal(s1.prob_sum, s1b.prob_sum)  # seeded
    assert np.all(np.isfinite(np.asarray(r)))
    # an observed slot adds a probability vector; others add nothing
    added = np.asarray(s1.prob_sum - states.prob_sum).sum(-1)
    np.testing.assert_allclose(added, np.asarray(info["in_view"], np.float32), atol=1e-5)
    # one episode alone agrees with its row of the batch
    _, one, _, _, _ = jax.jit(lambda k, s: core.step(k, s, jnp.zeros(2), p))(
        keys[2], jax.tree_util.tree_map(lambda x: x[2], states))
    np.testing.assert_allclose(one.prob_sum, s1.prob_sum[2], atol=1e-5)


def test_unobserved_rule_sees_no_more_than_the_uniform_rule(fresh_weights):
    register_detector(FramesDetector(fresh_weights, name="frames-fresh-test"))
    base = SimParams(detector="frames-fresh-test", max_targets=3, fov=90.0)
    states = _states(base, 16, seed=3)
    u = jax.vmap(lambda k: core._uniform_draws(k, KEY_DRAWS, False)[1])(
        jax.random.split(jax.random.PRNGKey(2), 16))
    seen = {}
    for rule in ("uniform", "unobserved"):
        p = base.replace(missed_detection=rule)
        f = jax.jit(jax.vmap(lambda uu, s, p=p: core.detect_observed(uu, s, p)))
        probs, c, observed, g = f(u, states)
        np.testing.assert_allclose(np.asarray(probs).sum(-1), 1.0, rtol=1e-5)
        seen[rule] = np.asarray(observed & g.in_fov)
    assert seen["uniform"].sum() >= seen["unobserved"].sum()
    assert np.all(seen["unobserved"] <= seen["uniform"])


class _TrueBoxes(FramesDetector):
    """An oracle: its boxes are the renderer's true ones (one per slot, its class
    scored 0.9), so that the association of the loop is tested apart from a network."""

    def associate(self, u, state, geom, params):
        from reload.sim import association, frames

        fr = frames.render_frame(key_from_uniforms(u), state, params)
        scores = 0.9 * jax.nn.one_hot(state.target_class, params.num_classes)
        cand = geom.in_fov & core.target_mask(state, params)
        return fr, None, association.associate(fr.boxes, scores, fr.visible > 0, fr.anchor,
                                               geom.distance, cand, params.missed_detection)


def test_a_target_the_robot_stands_on_or_that_overflows_the_frame_is_matched():
    # the default field of view is 30 degrees: a target 70 ahead overflows the frame
    # (here the whole of its width), and one 11 degrees off the heading projects its
    # centre near the frame's edge
    p = SimParams(max_targets=2, missed_detection="unobserved")
    det = _TrueBoxes(name="frames-true-boxes-test")
    u = jnp.full((KEY_DRAWS,), 0.5)
    on, near, far = (105.0, 251.0), (170.0, 236.0), (400.0, 250.0)
    for targets in ([on, far], [near, far]):
        st = core.make_state(p, robot_pos=(100.0, 250.0), robot_heading=0.0,
                             target_pos=targets, target_class=[3, 5])
        g = core.geometry(st, p)
        assert g.in_fov.tolist() == [True, True]
        fr, _, a = jax.jit(lambda u, s, g: det.associate(u, s, g, p))(u, st, g)
        assert a.matched.tolist()[0] and int(np.argmax(a.probs[0])) == 3, targets
        # the far one, in view by its bearing, is hidden behind the first: a miss,
        # not observed under this rule
        assert float(fr.visible[1]) == 0.0
        assert a.matched.tolist() == [True, False] and a.observed.tolist() == [True, False]
    assert float(fr.boxes[0][2]) == 64.0  # the near one's box is cut by the frame's edge
    assert abs(float(fr.center[0][0]) - float(fr.anchor[0][0])) > 5.0  # the anchor moved


def test_a_box_s_class_probabilities_are_the_softmax_of_its_logits_over_the_temperature(
        tmp_path):
    net = boxnet.init_params(jax.random.PRNGKey(0), 10, 64)
    path = tmp_path / "t.msgpack"
    path.write_bytes(boxnet.weights_bytes(net, num_classes=10, frame_size=64,
                                          features=boxnet.DEFAULT_FEATURES,
                                          meta={"temperature": 0.5}))
    scores = jnp.asarray([[0.6] + [0.05] * 9, [0.3] * 10])
    dets = boxnet.Detections(jnp.zeros((2, 4)), scores, scores.max(-1), jnp.ones(2, bool))
    p = np.asarray(FramesDetector(path).class_probs(dets, SimParams()))
    z = np.log(np.asarray(scores) / (1 - np.asarray(scores))) / 0.5
    np.testing.assert_allclose(p, np.exp(z) / np.exp(z).sum(-1, keepdims=True), rtol=1e-5)
    # sharper than the default rule (a box of top score 0.6 is mostly uniform there)
    assert p[0, 0] > 0.9 > 0.6 > float(association.box_probabilities(scores)[0, 0])
    np.testing.assert_allclose(p[1], 0.1, rtol=1e-5)  # equal logits: uniform
    path.write_bytes(boxnet.weights_bytes(net, num_classes=10, frame_size=64,
                                          features=boxnet.DEFAULT_FEATURES))
    boxnet.cached_weights.cache_clear()
    assert FramesDetector(path).class_probs(dets, SimParams()) is None  # no temperature


def test_training_writes_loadable_weights_and_provenance(tmp_path):
    from reload.train.frames_detector import train_frames_detector

    out = tmp_path / "tiny.msgpack"
    r = train_frames_detector(out, steps=2, batch=2, eval_frames=8, seed=3, progress=False)
    w = boxnet.load_weights(out)
    assert w.frame_size == 64 and w.meta["steps"] == 2
    prov = json.loads(r.provenance.read_text())
    assert prov["weights_sha256"] and prov["seed"] == 3 and prov["command"]
    assert {"by_distance", "by_angle"} <= set(prov["eval"])
    from reload.train.frames_detector import TEMPERATURES
    assert w.meta["temperature"] in TEMPERATURES
    assert prov["class_calibration"]["temperature"] == w.meta["temperature"]
    again = train_frames_detector(tmp_path / "again.msgpack", steps=2, batch=2, eval_frames=8,
                                  seed=3, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(boxnet.load_weights(again.weights).params),
                    jax.tree_util.tree_leaves(w.params), strict=True):
        np.testing.assert_array_equal(a, b)  # the same seed, the same weights
    # --init starts from a file's weights (a step of lr 1e-9 hardly moves them)
    ft = train_frames_detector(tmp_path / "ft.msgpack", steps=1, batch=2, eval_frames=8,
                               seed=4, init=out, lr=1e-9, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(boxnet.load_weights(ft.weights).params),
                    jax.tree_util.tree_leaves(w.params), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    init = json.loads(ft.provenance.read_text())["init"]
    assert init["sha256"] == hashlib.sha256(out.read_bytes()).hexdigest()
    with pytest.raises(DetectorWeightsError, match="missing.msgpack"):
        train_frames_detector(tmp_path / "x.msgpack", steps=1, init=tmp_path / "missing.msgpack",
                              progress=False)


def _cli(args):
    from reload.cli import _register_all, app

    _register_all()
    return CliRunner().invoke(app, args)


def test_cli_refuses_bad_detectors_and_weights_in_one_line(tmp_path):
    junk = tmp_path / "junk.msgpack"
    junk.write_bytes(b"garbage" * 9)
    junk_pt = tmp_path / "junk.pt"
    junk_pt.write_bytes(b"garbage" * 9)
    cases = [["-e", "detector=no_such_detector"],
             ["-e", f"detector=frames:{tmp_path / 'missing.msgpack'}"],
             ["-e", f"detector=frames:{junk}"],
             ["-e", "missed_detection=sometimes"],
             # without ultralytics (CI): "needs ultralytics"; with it, what is wrong
             *(["-e", f"detector={kind}:{f}"] for kind in ("yolo", "yolo-frames")
               for f in (tmp_path / "missing.pt", junk_pt))]
    for extra in cases:
        r = _cli(["evaluate", "-p", "random", "--episodes", "1", *extra])
        assert r.exit_code == 2, (extra, r.output)
        lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:"), (extra, r.output)
        assert "Traceback" not in r.output
    r = _cli(["detector", "train", "--model", "nope"])
    assert r.exit_code == 2 and "--model" in r.output
    for args, words in ((["--model", "yolo", "--steps", "3"], "--epochs"),
                        (["--model", "frames", "--epochs", "2"], "--model yolo"),
                        (["--model", "yolo", "--out", str(tmp_path / "y.msgpack")], ".pt")):
        r = _cli(["detector", "train", *args, "--quiet"])
        lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
        assert r.exit_code == 2 and len(lines) == 1 and words in lines[0], (args, r.output)


@pytest.mark.skipif(not boxnet.DEFAULT_WEIGHTS.is_file(), reason="no shipped weights")
def test_cli_evaluates_a_few_episodes_with_the_frames_detector(tmp_path):
    r = _cli(["evaluate", "-p", "handcrafted", "--episodes", "3", "--seed", "0",
              "-e", "detector=frames", "-e", "max_budget=40", "--out", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.output
    import json

    from reload import provenance

    # the result file records the detector's weights by content, as a scenario file's
    inputs = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["inputs"]
    assert inputs == {str(boxnet.DEFAULT_WEIGHTS.resolve()):
                      provenance.sha256_file(boxnet.DEFAULT_WEIGHTS)}
    r2 = _cli(["evaluate", "-p", "handcrafted", "--episodes", "3", "--seed", "0",
               "-e", "detector=frames", "-e", "max_budget=40", "-e",
               "missed_detection=unobserved", "--out", str(tmp_path / "ev2")])
    assert r2.exit_code == 0, r2.output


def test_yolo_dataset_of_frames_has_an_image_and_labels_per_frame(tmp_path):
    from reload.train.frames_yolo import write_yolo_dataset, yolo_label_lines

    lines = yolo_label_lines(np.asarray([[16, 8, 48, 40], [0, 0, 0, 0]], np.float32),
                             np.asarray([3, 1]), np.asarray([True, False]), 64)
    assert lines == ["3 0.500000 0.375000 0.500000 0.500000"]
    data = write_yolo_dataset(tmp_path / "yolo", 5, seed=1, chunk=5)
    text = data.read_text()
    assert "train: images/train" in text and "  9: coffee-mug" in text
    for split, count in (("val", 1), ("train", 4)):
        imgs = sorted((tmp_path / "yolo" / "images" / split).glob("*.png"))
        labels = sorted((tmp_path / "yolo" / "labels" / split).glob("*.txt"))
        assert len(imgs) == len(labels) == count
    for f in (tmp_path / "yolo" / "labels").rglob("*.txt"):
        for ln in f.read_text().splitlines():
            c, *box = ln.split()
            assert 0 <= int(c) < 10 and all(0.0 <= float(v) <= 1.0 for v in box)


def test_yolo_on_frames_through_the_adapter(tmp_path, monkeypatch):
    """Plumbing only (one epoch from the yaml config, not accuracy): skipped
    without the yolo extra, as in CI."""
    pytest.importorskip("ultralytics")
    import json

    from reload.sim.yolo import YoloFramesDetector
    from reload.train.frames_yolo import train_yolo

    monkeypatch.setenv("YOLO_CONFIG_DIR", str(tmp_path / "cfg"))  # no ~/.config writes
    res = train_yolo(tmp_path / "yolo.pt", frames=16, epochs=1, batch=8, eval_frames=8,
                     progress=False)
    best = res.weights
    prov = json.loads(res.provenance.read_text())
    assert prov["weights_sha256"] and prov["eval"]["frames"] == 8 and prov["frames"] == 16
    assert 0.0 <= prov["map50"] <= 1.0 and "ultralytics" in prov["versions"]
    register_detector(YoloFramesDetector(best, name="yolo-frames-test"))
    p = SimParams(detector="yolo-frames-test", max_targets=2)
    states = _states(p, 2)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    _, s1, _, _, _ = jax.jit(jax.vmap(lambda k, s: core.step(k, s, jnp.zeros(2), p)))(
        keys, states)
    assert np.all(np.isfinite(np.asarray(s1.prob_sum)))
