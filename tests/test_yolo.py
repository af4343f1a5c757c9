"""The ultralytics YOLO adapter (reload.sim.yolo): the box-to-probability rule
and the frames without ultralytics; with it (pip install reload[yolo]), a model
built from its own config, trained for a moment on the camera's renders and run
as the detector in the jitted, vmapped step. Skipped where ultralytics is not
importable (CI does not install it)."""

from __future__ import annotations

import numpy as np
import pytest

from reload.sim import camera
from reload.sim.yolo import boxes_to_probabilities, frames_to_rgb


def test_boxes_become_probability_vectors():
    p = boxes_to_probabilities(np.array([], int), np.array([]), 4)
    np.testing.assert_allclose(p, 0.25)  # nothing detected: uniform
    p = boxes_to_probabilities(np.array([2, 2, 0]), np.array([0.9, 0.5, 0.3]), 4)
    assert p.shape == (4,) and abs(p.sum() - 1.0) < 1e-6
    assert p.argmax() == 2 and p[2] > 0.6 and p[0] > p[1] == p[3] > 0  # max per class
    p = boxes_to_probabilities(np.array([1, 7]), np.array([1.0, 0.8]), 4)  # 7: not a class
    np.testing.assert_allclose(p, [0, 1, 0, 0], atol=1e-6)


def test_frames_are_upscaled_grey_rgb():
    imgs = np.random.default_rng(0).random((3, camera.IMAGE_SIZE, camera.IMAGE_SIZE))
    frames = frames_to_rgb(imgs, 64)
    assert len(frames) == 3 and frames[0].shape == (64, 64, 3) and frames[0].dtype == np.uint8
    assert np.array_equal(frames[1][..., 0], frames[1][..., 2])
    assert frames[2][1, 1, 0] == np.uint8(round(imgs[2, 0, 0] * 255))
    with pytest.raises(ValueError, match="multiple"):
        frames_to_rgb(imgs, 48)


def test_yolo_trained_on_renders_runs_as_the_detector(tmp_path, monkeypatch):
    pytest.importorskip("ultralytics")
    import jax

    from reload.sim import core
    from reload.sim.detectors import register_detector
    from reload.sim.params import SimParams
    from reload.sim.yolo import YoloDetector, offline, write_dataset

    monkeypatch.setenv("YOLO_CONFIG_DIR", str(tmp_path / "cfg"))  # no ~/.config writes
    offline()
    from ultralytics import YOLO

    data = write_dataset(tmp_path / "data", 48, seed=0)
    model = YOLO("yolov8n.yaml")  # built from its config: no weights fetched
    model.train(data=str(data), epochs=1, imgsz=64, batch=8, workers=0, device="cpu",
                plots=False, val=False, amp=False, project=str(tmp_path / "runs"),
                name="t", exist_ok=True, verbose=False)
    weights = model.trainer.last
    assert weights.is_file()

    register_detector(YoloDetector(weights, name="yolo-test"))
    p = SimParams(detector="yolo-test", max_targets=3)
    s = core.make_state(p, robot_pos=[100.0, 100.0], robot_heading=0.0,
                        target_pos=[[180.0, 100.0], [300.0, 110.0], [100.0, 300.0]],
                        target_class=[4, 6, 1])

    def detect(k, st):
        return core.detect(core._uniform_draws(k, core.num_step_draws(p), False)[1], st, p)

    probs, c, _ = jax.jit(detect)(jax.random.PRNGKey(0), s)
    probs = np.asarray(probs)
    assert probs.shape == (3, 10) and np.all(probs >= 0)
    np.testing.assert_allclose(probs.sum(-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(c), probs[np.arange(3), [4, 6, 1]], rtol=1e-6)
    keys = jax.random.split(jax.random.PRNGKey(1), 2)  # vmap: one callback for the batch
    batch = jax.tree.map(lambda a: np.stack([a, a]), s)
    pb, _, _ = jax.jit(jax.vmap(detect))(keys, batch)
    assert np.asarray(pb).shape == (2, 3, 10)
    np.testing.assert_allclose(np.asarray(pb).sum(-1), 1.0, atol=1e-5)
    with pytest.raises(FileNotFoundError, match="downloads nothing"):
        YoloDetector(tmp_path / "none.pt").probabilities(np.zeros((1, 32, 32)), 10)


@pytest.mark.parametrize("prefix", ["yolo", "yolo-frames"])
def test_a_yolo_prefix_loads_its_weights_file_at_once(prefix):
    """A missing file (or, without ultralytics, the missing extra) is refused when
    the name is resolved, in one message, not later inside the jitted step."""
    from reload.sim.params import ParamError, SimParams

    with pytest.raises((ParamError, FileNotFoundError)) as e:
        SimParams(detector=f"{prefix}:/no/such/best.pt")
    msg = str(e.value)
    assert "/no/such/best.pt" in msg and "downloads nothing" in msg or "ultralytics" in msg, msg


def test_frames_reach_yolo_as_bgr_and_its_boxes_come_back(monkeypatch):
    """ultralytics reads a NumPy image as OpenCV's BGR (it trained on files it read
    with OpenCV): the adapter reverses the channels; its boxes come back sorted by
    confidence, padded, with the confidence on the box's class. A stand-in model:
    this runs without ultralytics."""
    from reload.sim import yolo

    class Arr:
        def __init__(self, a):
            self.a = np.asarray(a)

        def cpu(self):
            return self

        def numpy(self):
            return self.a

    class Boxes:
        xyxy = Arr([[1, 2, 3, 4], [5, 6, 7, 8]])
        cls = Arr([2.0, 1.0])
        conf = Arr([0.3, 0.9])

    class Result:
        boxes = Boxes()

    seen = []

    class Model:
        names = {i: str(i) for i in range(3)}

        def predict(self, imgs, **kw):
            seen.extend(imgs)
            return [Result() for _ in imgs]

    monkeypatch.setattr(yolo, "load_model", lambda path: Model())
    det = yolo.YoloFramesDetector("stand-in.pt", max_boxes=3)
    rgb = np.zeros((2, 4, 4, 3), np.float32)
    rgb[..., 0] = 1.0  # pure red
    boxes, scores, valid = det._host_boxes(rgb, 3)
    assert len(seen) == 2 and seen[0].dtype == np.uint8
    assert np.all(seen[0][..., 2] == 255) and np.all(seen[0][..., :2] == 0)  # BGR: red last
    assert boxes.shape == (2, 3, 4) and valid.tolist() == [[True, True, False]] * 2
    np.testing.assert_allclose(boxes[0, 0], [5, 6, 7, 8])  # the surest box first
    np.testing.assert_allclose(scores[0, 0], [0, 0.9, 0], rtol=1e-6)
    np.testing.assert_allclose(scores[0, 1], [0, 0, 0.3], rtol=1e-6)
