"""First-person camera frames (reload.sim.frames): geometry on hand-computed cases.

The camera is a pinhole at the robot's centre with the simulator's field of view:
focal length f = (S/2) / tan(fov/2) pixels, a target at depth z and lateral offset x
(to the right) projects to column S/2 + f x / z; a cylinder of radius R whose centre
is at distance d dead ahead spans rows S/2 -+ f R / (d - R) (its nearest point is at
depth d - R, and the camera is at its mid-height, R above the floor; it is 2R tall).
Few parameter sets, so that few programs compile.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reload.sim import core, frames
from reload.sim.params import ParamError, SimParams

P = SimParams()  # fov 30, target_radius 25, frame 64
PW = SimParams(num_walls=1)
S = P.frame_size
F = 0.5 * S / math.tan(math.radians(0.5 * P.fov))
R = P.target_radius
KEY = jax.random.PRNGKey(7)

_render = {p: jax.jit(lambda k, s, p=p: frames.render_frame(k, s, p)) for p in (P, PW)}


def render(state, params=P, key=KEY):
    return jax.tree.map(np.asarray, _render[params](key, state))


def scene(targets, headings=None, classes=None, robot=(50.0, 250.0), heading=0.0,
          walls=None, params=P):
    """A state with the given targets, padded to max_targets with targets behind
    the robot's back (out of sight) so that every state has the same shapes."""
    t = [tuple(map(float, x)) for x in targets]
    n = len(t)
    pad = [(robot[0] - 40.0 - 60.0 * i, robot[1]) for i in range(params.max_targets - n)]
    hs = list(headings or [0.0] * n) + [0.0] * len(pad)
    cs = list(classes or [0] * n) + [0] * len(pad)
    w = None if walls is None else walls
    return core.make_state(params, robot_pos=robot, robot_heading=heading,
                           target_pos=t + pad, target_heading=hs, target_class=cs, walls=w)


def differing_box(a, b):
    """The bounding box (x0, y0, x1, y1) of the pixels where frames a and b differ."""
    ys, xs = np.nonzero(np.any(np.abs(a - b) > 1e-6, axis=-1))
    return xs.min(), ys.min(), xs.max() + 1, ys.max() + 1


def test_a_target_dead_ahead_is_centred_and_its_height_falls_as_one_over_depth():
    empty = render(scene([]))
    heights = []
    for d in (150.0, 300.0, 450.0):
        fr = render(scene([(50.0 + d, 250.0)]))
        x0, y0, x1, y1 = fr.boxes[0]
        assert fr.visible[0] == pytest.approx(1.0)
        assert 0.5 * (x0 + x1) == pytest.approx(S / 2, abs=1e-3)
        assert 0.5 * (y0 + y1) == pytest.approx(S / 2, abs=1e-3)
        assert y1 - y0 == pytest.approx(2 * F * R / (d - R), rel=1e-4)
        assert x1 - x0 == pytest.approx(2 * F * math.tan(math.asin(R / d)), rel=1e-4)
        assert tuple(fr.center[0]) == pytest.approx((S / 2, S / 2), abs=1e-3)
        heights.append((y1 - y0) * (d - R))
        # the pixels agree with the box: only the target's pixels changed
        px0, py0, px1, py1 = differing_box(fr.rgb, empty.rgb)
        assert abs(px0 - x0) <= 1 and abs(px1 - x1) <= 1, (d, (px0, px1), (x0, x1))
        assert abs(py0 - y0) <= 1 and abs(py1 - y1) <= 1, (d, (py0, py1), (y0, y1))
        assert fr.rgb.shape == (S, S, 3) and fr.rgb.dtype == np.float32
        assert fr.rgb.min() >= 0.0 and fr.rgb.max() <= 1.0
    assert heights == pytest.approx([heights[0]] * 3, rel=1e-4)  # height * depth = 2 f R
    assert heights[0] == pytest.approx(2 * F * R, rel=1e-4)


def test_a_target_just_outside_the_field_of_view_is_absent():
    empty = render(scene([]))
    d = 200.0
    edge = 0.5 * P.fov + math.degrees(math.asin(R / d))  # its extent's edge on the frame's
    for side in (1.0, -1.0):
        for bearing, shows in ((edge + 0.5, False), (edge - 1.0, True), (0.5 * P.fov + 0.5, True)):
            b = math.radians(side * bearing)
            fr = render(scene([(50.0 + d * math.cos(b), 250.0 + d * math.sin(b))]))
            if shows:  # partly in the frame: a box at the frame's edge, 0 < visible < 1
                assert 0.0 < fr.visible[0] < 1.0, (side, bearing, fr.visible[0])
                assert fr.boxes[0][0 if side > 0 else 2] == pytest.approx(0 if side > 0 else S)
            else:
                assert fr.visible[0] == 0.0 and not fr.boxes[0].any(), (side, bearing)
                np.testing.assert_array_equal(fr.rgb, empty.rgb)


def test_a_target_behind_a_wall_is_absent():
    wall = [[140.0, 200.0, 160.0, 300.0]]
    empty = render(scene([], walls=wall, params=PW), PW)
    fr = render(scene([(300.0, 250.0)], walls=wall, params=PW), PW)
    assert fr.visible[0] == 0.0 and not fr.boxes[0].any()
    np.testing.assert_array_equal(fr.rgb, empty.rgb)
    # the wall hides the target's right half only when it ends at the line of sight
    half = [[140.0, 150.0, 160.0, 250.0]]
    fr = render(scene([(300.0, 250.0)], walls=half, params=PW), PW)
    assert 0.35 < fr.visible[0] < 0.65, fr.visible[0]


def test_a_target_partly_behind_another_is_partly_visible():
    # A (150 ahead) covers columns within f tan(asin(R / 150)) of the centre; B's
    # extent, from its bearing and its own half-angle, reaches beyond that on the left
    fr = render(scene([(200.0, 250.0), (350.0, 290.0)]))
    assert fr.visible[0] == pytest.approx(1.0)
    a_half = F * math.tan(math.asin(R / 150.0))
    bearing, half = math.atan2(40.0, 300.0), math.asin(R / math.hypot(40.0, 300.0))
    b_lo, b_hi = F * math.tan(bearing - half), F * math.tan(bearing + half)
    expected = (b_hi - a_half) / (b_hi - b_lo)  # the share of B's columns not behind A
    assert 0.0 < fr.visible[1] < 1.0
    assert fr.visible[1] == pytest.approx(expected, abs=0.06)
    assert fr.boxes[1][0] == pytest.approx(S / 2 - b_hi, abs=1e-3)  # its whole extent
    # moved fully behind A it is hidden
    fr = render(scene([(200.0, 250.0), (350.0, 256.0)]))
    assert fr.visible[1] == 0.0 and not fr.boxes[1].any()


def test_the_front_shows_only_from_the_front_half_plane():
    # a target at the origin of its own frame, heading 0; the camera at viewing angle
    # alpha from its front, looking at it
    d = 150.0
    views = []
    for alpha in range(0, 181, 15):
        a = math.radians(alpha)
        st = scene([(250.0, 250.0)], robot=(250.0 + d * math.cos(a), 250.0 + d * math.sin(a)),
                   heading=alpha + 180.0)
        views.append(int(frames.target_views(st)[0]))
        g = core.geometry(st, P)
        assert float(g.alpha[0]) == pytest.approx(alpha, abs=1e-3)
        assert views[-1] == (0 if alpha <= 90 else 1), alpha
    # the pixels: a tv-monitor's bright screen (its front layer) faces the camera from
    # the front, its dark frame from behind, whatever the light (3 draws)
    tv = 6
    below_centre = (slice(S // 2 + 4, S // 2 + 8), slice(S // 2 - 2, S // 2 + 2))
    for k in range(3):
        key = jax.random.PRNGKey(100 + k)
        front = render(scene([(250.0, 250.0)], [180.0], [tv], robot=(100.0, 250.0)), key=key)
        back = render(scene([(250.0, 250.0)], [0.0], [tv], robot=(100.0, 250.0)), key=key)
        assert front.rgb[below_centre].mean() > back.rgb[below_centre].mean() + 0.05, k
    atlas = frames.texture_atlas().reshape(2, -1, frames.TEX_U, frames.TEX_V, 3)
    u0, v0 = frames.TEX_U // 2, frames.TEX_V // 2 + 3  # the front's centre, below the middle
    assert atlas[0, tv, u0, v0].mean() > atlas[1, tv, u0, v0].mean() + 0.3


def test_a_camera_inside_a_target_sees_it_fill_the_frame_and_nothing_behind():
    st = scene([(55.0, 252.0), (200.0, 250.0)])  # the first under the robot
    fr = render(st)
    assert fr.visible[0] == pytest.approx(1.0) and fr.coverage[0] == pytest.approx(1.0)
    assert tuple(fr.boxes[0]) == (0.0, 0.0, S, S)
    assert tuple(fr.anchor[0]) == pytest.approx((S / 2, S / 2))
    assert fr.visible[1] == 0.0 and fr.coverage[1] == 0.0  # hidden behind the first
    alone = render(scene([(200.0, 250.0)]))
    assert np.abs(fr.rgb - alone.rgb).mean() > 0.05  # the frame shows the first, not the scene


def test_a_close_target_overflows_the_frame_with_its_box_clipped_and_its_anchor_inside():
    d, off = 70.0, 14.0  # its centre 11 degrees off the heading: in view, the box cut
    fr = render(scene([(50.0 + d, 250.0 - off)]))
    x0, y0, x1, y1 = fr.boxes[0]
    assert (y0, y1) == (0.0, S) and x1 == S and 0.0 < x0 < S / 2
    full_h = 2 * F * R / (math.hypot(d, off) * math.cos(math.atan2(off, d)) - R)
    assert fr.visible[0] < S / full_h  # the share of its extent in the frame
    assert fr.coverage[0] == pytest.approx((x1 - x0) / S, abs=0.02)  # whole columns
    cx = fr.center[0][0]
    assert x0 < cx < S  # the projected centre is in the frame, near its edge
    assert tuple(fr.anchor[0]) == pytest.approx((0.5 * (x0 + x1), S / 2))
    # a far target's anchor is its projected centre
    far = render(scene([(350.0, 250.0 - off)]))
    np.testing.assert_allclose(far.anchor[0], far.center[0])
    b = far.boxes[0]  # its box, in whole columns, all of it shows
    assert far.coverage[0] == pytest.approx((b[2] - b[0]) * (b[3] - b[1]) / S ** 2, rel=0.1)


def test_empty_slots_show_nothing():
    st = core.make_state(P, robot_pos=(50.0, 250.0), robot_heading=0.0,
                         target_pos=[(200.0, 250.0)] + [(0.0, 0.0)] * 4)
    st = st._replace(num_targets=jnp.asarray(1, jnp.int32))  # slots 1-4 empty
    fr = render(st)
    assert fr.visible[0] == pytest.approx(1.0) and not fr.visible[1:].any()
    assert not fr.boxes[1:].any()


def test_frames_run_under_jit_and_vmap_and_the_key_draws_the_look():
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    _, states = jax.vmap(lambda k: core.reset(k, P))(keys)
    batched = jax.jit(jax.vmap(lambda k, s: frames.render_frame(k, s, P)))(keys, states)
    assert batched.rgb.shape == (3, S, S, 3) and batched.boxes.shape == (3, P.max_targets, 4)
    assert batched.visible.shape == (3, P.max_targets) and batched.center.shape == (3, 5, 2)
    for i in range(3):
        one = render(jax.tree.map(lambda x, i=i: x[i], states), key=keys[i])
        np.testing.assert_allclose(np.asarray(batched.rgb[i]), one.rgb, atol=1e-5)
        np.testing.assert_allclose(np.asarray(batched.boxes[i]), one.boxes, atol=1e-3)
        np.testing.assert_allclose(np.asarray(batched.visible[i]), one.visible, atol=1e-5)
    st = jax.tree.map(lambda x: x[0], states)
    again = render(st, key=keys[0])
    np.testing.assert_array_equal(again.rgb, render(st, key=keys[0]).rgb)
    other = render(st, key=keys[1])
    assert np.abs(other.rgb - again.rgb).mean() > 0.01  # another key, another look
    np.testing.assert_array_equal(other.boxes, again.boxes)  # the same labels


def test_frame_size_is_validated_and_used():
    for bad in (0, 7, 513, 10_000, -64, 64.0, True):
        with pytest.raises(ParamError, match="frame_size"):
            SimParams(frame_size=bad)
    small = SimParams(frame_size=16)
    st = scene([(200.0, 250.0)])
    fr = jax.jit(lambda k, s: frames.render_frame(k, s, small))(KEY, st)
    assert fr.rgb.shape == (16, 16, 3)
    assert float(fr.boxes[0][3] - fr.boxes[0][1]) == pytest.approx(
        2 * (8 / math.tan(math.radians(15))) * R / (150.0 - R), rel=1e-4)


def test_a_bad_frame_size_on_the_command_line_is_one_error_line():
    from typer.testing import CliRunner

    from reload.cli import _register_all, app

    _register_all()
    for value in ("0", "100000", "abc"):
        res = CliRunner().invoke(app, ["evaluate", "-p", "random", "-e", f"frame_size={value}"])
        assert res.exit_code == 2, res.output
        errors = [ln for ln in res.output.splitlines() if ln.startswith("error: ")]
        assert len(errors) == 1 and "frame_size" in errors[0], res.output
        assert "Traceback" not in res.output


def test_draw_detections_outlines_each_box_in_its_class_colour():
    from reload.render import icons
    from reload.render.detections import draw_detections

    grey = np.full((8, 8, 3), 0.5, np.float32)
    img = draw_detections(grey, [[2.0, 4.0, 6.0, 8.0]], [3], [0.5], size=64,
                          class_names=P.class_names)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    color = icons.class_color(3)
    assert tuple(img[48, 16]) == color and tuple(img[40, 47]) == color  # left, right edges
    assert tuple(img[48, 32]) == (128, 128, 128)  # inside: the frame, enlarged
    assert tuple(img[10, 2]) == (128, 128, 128)  # outside
    empty = draw_detections(grey, np.zeros((0, 4)), [], None, size=16)
    assert (empty == 128).all()
    with pytest.raises(ValueError, match="labels"):
        draw_detections(grey, [[0, 0, 1, 1]], [1, 2])


def test_the_camera_column_shows_the_first_person_frame_with_any_detections(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from reload.render.renderer import CAMERA_W, FIRST_PERSON, WIDTH, WORLD_PX, SimRenderer

    st = scene([(200.0, 250.0)], [180.0], [6])
    seen = []

    def detections(frame, state):
        seen.append(np.asarray(frame.visible))
        return np.array([[0.0, 0.0, 10.0, 10.0]]), np.array([2]), np.array([0.9])

    out = {}
    for name, fn in (("true", None), ("given", detections)):
        r = SimRenderer(P, mode="rgb_array", camera=True, detections=fn)
        out[name] = r.draw(st, info={"in_view": np.array([True] + [False] * 4)})
        r.close()
    assert out["true"].shape == (720, WIDTH + CAMERA_W, 3)
    assert seen and seen[0][0] == pytest.approx(1.0)  # the detections saw the frame
    x0 = WORLD_PX + (CAMERA_W - FIRST_PERSON) // 2
    view = out["true"][28:28 + FIRST_PERSON, x0:x0 + FIRST_PERSON].astype(float)
    assert view.std() > 10
    assert not np.array_equal(out["true"], out["given"])  # other boxes drawn
