"""Rendering, interactive play, videos and figures (issue 5). Headless: SDL dummy driver."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import math  # noqa: E402

import gymnasium as gym  # noqa: E402
import imageio.v2 as imageio  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import reload  # noqa: E402, F401  (registers the envs)
from fixtures.render_results import episodes_frame, fake_curves, write_results  # noqa: E402
from reload.envs.keys import keys_to_action, parse_script  # noqa: E402
from reload.render import figures  # noqa: E402
from reload.render.play import play  # noqa: E402
from reload.render.renderer import COLORS, HEIGHT, WIDTH, SimRenderer  # noqa: E402
from reload.render.video import record  # noqa: E402
from reload.sim import core  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402

P = SimParams()


def _state(robot=(250.0, 250.0), heading=30.0, targets=((450.0, 60.0),), **kw):
    return core.make_state(P, robot_pos=robot, robot_heading=heading, target_pos=targets,
                           target_heading=[90.0] * len(targets),
                           target_class=list(range(len(targets))), **kw)


@pytest.fixture(scope="module")
def renderer():
    r = SimRenderer(P, mode="rgb_array")
    yield r
    r.close()


def _pixel(frame, r, x, y):
    col, row = r.world_to_px(x, y)
    return tuple(int(v) for v in frame[int(round(row)), int(round(col))])


# ---------------------------------------------------------------------------
# renderer
# ---------------------------------------------------------------------------
def test_frame_shape_and_it_changes_when_the_robot_moves(renderer):
    a = renderer.draw(_state(robot=(250.0, 250.0)))
    b = renderer.draw(_state(robot=(300.0, 250.0)))
    assert a.shape == (HEIGHT, WIDTH, 3) and a.dtype == np.uint8
    assert b.shape == a.shape
    world = slice(0, HEIGHT), slice(0, HEIGHT)  # the world view is the left square
    assert np.any(a[world] != b[world])
    # the robot's disc follows it
    assert _pixel(a, renderer, 250, 250) == COLORS["robot"]
    assert _pixel(b, renderer, 300, 250) == COLORS["robot"]
    assert _pixel(b, renderer, 250, 250) != COLORS["robot"]


def test_pixels_at_a_hand_set_pose(renderer):
    x, y, h = 250.0, 250.0, 30.0
    f = renderer.draw(_state(robot=(x, y), heading=h))
    assert _pixel(f, renderer, x, y) == COLORS["robot"]
    rad = math.radians(h)
    for d in (80.0, 150.0, 210.0):  # along the heading: inside the FOV cone
        assert _pixel(f, renderer, x + d * math.cos(rad), y + d * math.sin(rad)) == COLORS["fov"]
    # 10 degrees off the heading is inside the 30-degree cone, 25 degrees is not
    r10, r25 = math.radians(h + 10), math.radians(h + 25)
    assert _pixel(f, renderer, x + 150 * math.cos(r10), y + 150 * math.sin(r10)) == COLORS["fov"]
    assert _pixel(f, renderer, x + 150 * math.cos(r25),
                  y + 150 * math.sin(r25)) == COLORS["background"]
    # behind the robot: background
    assert _pixel(f, renderer, x - 150 * math.cos(rad), y - 150 * math.sin(rad)) == COLORS[
        "background"]


def test_world_y_is_up_on_screen(renderer):
    f = renderer.draw(_state(robot=(100.0, 420.0), heading=0.0))
    rows, cols = np.nonzero(np.all(f[:, :HEIGHT] == COLORS["robot"], axis=-1))
    assert len(rows)
    # y = 420 (near the top of the world) is near the top of the image
    assert abs(rows.mean() - (500 - 420) * HEIGHT / 500) < 3
    assert abs(cols.mean() - 100 * HEIGHT / 500) < 3


def test_numpy_and_jax_states_draw_the_same_frame(renderer):
    s = _state()
    a = renderer.draw(s, info={"in_view": np.array([True, False, False, False, False])})
    b = renderer.draw(jax.tree.map(np.asarray, s),
                      info={"in_view": np.array([True, False, False, False, False])})
    assert np.array_equal(a, b)


def test_histogram_panel_shows_the_mean_confidences(renderer):
    s = _state(targets=((450.0, 60.0), (60.0, 60.0)))
    probs = np.zeros((P.max_targets, P.num_classes), np.float32)
    probs[0, 0] = 4.0  # four observations, all certain of class 0
    seen = s._replace(prob_sum=probs, obs_count=np.array([4, 0, 0, 0, 0], np.int32),
                      entropy_sum=np.zeros(P.max_targets, np.float32))
    a, b = renderer.draw(s), renderer.draw(seen)
    assert np.array_equal(a[:, :HEIGHT], b[:, :HEIGHT])  # same world
    assert np.any(a[:, HEIGHT:] != b[:, HEIGHT:])  # different panel


def test_gym_env_renders_frames_that_follow_the_robot():
    env = gym.make("reload/SimpleSim-v0", render_mode="rgb_array", max_budget=20)
    env.reset(seed=0)
    a = env.render()
    env.step(np.array([1.0, 0.0], np.float32))
    b = env.render()
    env.close()
    assert a.shape == (HEIGHT, WIDTH, 3) and np.any(a != b)


def test_renderer_rejects_bad_modes():
    with pytest.raises(ValueError, match="mode"):
        SimRenderer(P, mode="ascii")


# ---------------------------------------------------------------------------
# play
# ---------------------------------------------------------------------------
def _expected_pose(pose, v, w, p=P):
    """The pose after twist (v, w): drive along the current heading, then turn
    (docs/semantics.md section 2)."""
    x, y, h = pose
    x = float(np.clip(x + p.linear_step * v * math.cos(math.radians(h)), p.lo, p.hi))
    y = float(np.clip(y + p.linear_step * v * math.sin(math.radians(h)), p.lo, p.hi))
    h = (h + p.angular_step * w) % 360.0
    return x, y, h


def test_scripted_play_moves_the_robot_as_the_keys_say():
    p = P.replace(max_budget=400)
    seed = 4
    script = ["up", "up", "left", "right", "up+left", "space", "down", "p", "up", "up", "p",
              "up"]
    printed = []
    log = play(p, seed=seed, fps=1000, scripted_keys=script, print_fn=printed.append)
    env = gym.make("reload/SimpleSim-v0", params=p).unwrapped
    env.reset(seed=seed)
    s = env.state
    pose = (float(s.robot_pos[0]), float(s.robot_pos[1]), float(s.robot_heading))
    twists = [(1, 0), (1, 0), (0, 1), (0, -1), (1, 1), (0, 0), (-1, 0), (1, 0)]  # paused: none
    assert len(log.poses) == 1 and len(log.poses[0]) == len(twists)
    for got, (v, w) in zip(log.poses[0], twists, strict=True):
        pose = _expected_pose(pose, v, w)
        assert got[0] == pytest.approx(pose[0], abs=1e-3)
        assert got[1] == pytest.approx(pose[1], abs=1e-3)
        assert got[2] == pytest.approx(pose[2], abs=1e-3)
    assert len(printed) == 0  # the episode did not end (no summary yet)


def test_play_r_starts_a_new_episode_and_esc_quits_with_a_summary():
    printed = []
    log = play(P.replace(max_budget=50), seed=0, fps=1000,
               scripted_keys=["up", "r", "left", "left", "esc", "up", "up"],
               print_fn=printed.append)
    assert [len(p) for p in log.poses] == [1, 2]  # nothing after Esc
    assert len(log.summaries) == 2 and all(s["ended_early"] for s in log.summaries)
    assert "ended early" in printed[0]


def test_play_prints_a_summary_when_the_budget_runs_out():
    p = P.replace(max_budget=1)  # every episode has B = 1
    printed = []
    log = play(p, seed=0, fps=1000, scripted_keys=["space", "space"], print_fn=printed.append)
    assert len(log.summaries) == 2 and not log.summaries[0]["ended_early"]
    assert log.summaries[0]["steps"] == log.summaries[0]["budget"] == 1
    assert "episode finished" in printed[0]


def test_key_parsing_and_discrete_mapping():
    with pytest.raises(ValueError, match="unknown key 'jump'"):
        parse_script(["up", "jump"])
    codes = parse_script(["up+left"])[0]
    np.testing.assert_array_equal(keys_to_action(set(codes), P), [1.0, 1.0])
    d = P.replace(action="discrete")
    assert [keys_to_action(set(parse_script([k])[0]), d)
            for k in ("space", "right", "up", "left", "down")] == [0, 1, 2, 3, 4]


# ---------------------------------------------------------------------------
# videos
# ---------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_recorded_mp4_and_gif_have_the_expected_frame_counts(tmp_path):
    from reload.evaluate.harness import evaluate

    p = P.replace(max_budget=12)
    mp4 = record("handcrafted", tmp_path / "h.mp4", episodes=2, seed=3, params=p)
    budgets = [e["budget"] for e in mp4["episodes"]]
    assert mp4["frames"] == sum(b + 1 for b in budgets)
    reader = imageio.get_reader(tmp_path / "h.mp4")
    assert reader.count_frames() == mp4["frames"]
    assert reader.get_data(0).shape == (HEIGHT, WIDTH, 3)
    reader.close()
    # the video shows the harness's episodes: same returns for the same seed
    ev = evaluate("handcrafted", num_episodes=2, seed=3, params=p)
    np.testing.assert_allclose([e["return"] for e in mp4["episodes"]], ev.episode_return,
                               rtol=1e-5)
    np.testing.assert_array_equal(budgets, ev.budget)

    gif = record("random", tmp_path / "r.gif", episodes=2, seed=3, params=p, scale=0.25,
                 max_steps=5)
    frames = imageio.mimread(tmp_path / "r.gif")
    assert gif["frames"] == len(frames) == sum(min(b, 5) + 1 for b in budgets)


def test_record_takes_a_numpy_policy_function(tmp_path):
    def spin(obs):
        return np.tile([0.0, 1.0], (len(obs), 1))

    p = P.replace(max_budget=6)
    res = record(spin, tmp_path / "s.gif", episodes=1, seed=0, params=p, scale=0.25)
    assert res["frames"] == res["episodes"][0]["budget"] + 1
    assert len(imageio.mimread(tmp_path / "s.gif")) == res["frames"]


def test_record_rejects_unknown_formats(tmp_path):
    with pytest.raises(ValueError, match=".mp4"):
        record("random", tmp_path / "x.avi")


def test_record_mp4_prints_no_fork_warning():
    # as a user runs it: ffmpeg's fork+exec must not print JAX's os.fork() warning
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        res = subprocess.run([sys.executable, "-m", "reload", "record", "-p", "random",
                              "-e", "max_budget=4", "--scale", "0.25", f"{d}/v.mp4"],
                             capture_output=True, text=True, timeout=300,
                             env={**os.environ, "PYTHONWARNINGS": "always"})
        assert res.returncode == 0, res.stderr
        assert os.path.getsize(f"{d}/v.mp4") > 0
    assert "fork" not in res.stderr, res.stderr


def test_record_into_a_path_under_a_file_or_onto_a_directory_says_so(tmp_path):
    from typer.testing import CliRunner

    from reload.cli import _register_all, app

    (tmp_path / "afile").write_text("not a directory")
    (tmp_path / "adir.mp4").mkdir()
    with pytest.raises(ValueError, match="'.*afile' is a file, not a directory"):
        record("random", tmp_path / "afile" / "sub" / "v.mp4")
    with pytest.raises(ValueError, match="is a directory"):
        record("random", tmp_path / "adir.mp4")
    if not any(c.name == "record" for c in app.registered_commands):
        _register_all()
    r = CliRunner().invoke(app, ["record", "-p", "random", str(tmp_path / "afile" / "v.gif")])
    assert r.exit_code == 2
    assert "not a directory" in r.output and "FileExistsError" not in r.output


def test_headless_play_without_a_display_says_what_to_do(monkeypatch):
    from typer.testing import CliRunner

    from reload.cli import _register_all, app
    from reload.render.play import display_problem

    assert display_problem({}, "linux") is not None
    assert display_problem({"DISPLAY": ":0"}, "linux") is None
    assert display_problem({"WAYLAND_DISPLAY": "wayland-0"}, "linux") is None
    assert display_problem({"SDL_VIDEODRIVER": "dummy"}, "linux") is None
    assert display_problem({}, "darwin") is None and display_problem({}, "win32") is None
    for var in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    if not any(c.name == "play" for c in app.registered_commands):
        _register_all()
    r = CliRunner().invoke(app, ["play"])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: no display")
    assert "SDL_VIDEODRIVER=dummy" in lines[0] and "DISPLAY" in lines[0]
    with pytest.raises(RuntimeError, match="no display"):
        play()
    # scripted play picks the dummy driver itself
    r = CliRunner().invoke(app, ["play", "--keys", "up,esc"])
    assert r.exit_code == 0, r.output


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from reload.evaluate.harness import evaluate

    root = tmp_path_factory.mktemp("results")
    p = P.replace(max_budget=60)
    out = {}
    for pol in ("random", "handcrafted"):
        r = evaluate(pol, num_episodes=80, seed=0, params=p, record_paths=30)
        write_results(r, root / "eval" / pol)
        out[pol] = r
    (root / "train").mkdir()
    curves = pd.concat([fake_curves(steps=12), fake_curves(algos=("sac",), steps=12,
                                                           observation="absolute", rng=1)])
    curves.to_csv(root / "train" / "curves.csv", index=False)
    episodes = pd.concat([episodes_frame(r) for r in out.values()], ignore_index=True)
    return {"root": root, "episodes": episodes, "curves": curves, "raw": out, "params": p}


def _check_png(path):
    assert path.suffix == ".png" and path.stat().st_size > 1000
    assert path.with_suffix(".pdf").stat().st_size > 1000
    img = imageio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    assert img.reshape(-1, img.shape[-1]).std(axis=0).max() > 1  # not a blank image


def test_every_figure_function_writes_a_png(results, tmp_path):
    eps, cur = results["episodes"], results["curves"]
    h = results["raw"]["handcrafted"]
    i3 = int(np.nonzero(h.num_targets[:30] == 3)[0][0])
    made = [
        figures.fig_training_curves(cur, tmp_path / "f51"),
        figures.fig_policy_comparison(eps, tmp_path / "f52"),
        figures.fig_episode_path(h.paths[i3], h.targets[i3], 3, int(h.budget[i3]),
                                 tmp_path / "f53", policy="handcrafted",
                                 episode_return=float(h.episode_return[i3]),
                                 obs_count=h.obs_count[i3, :3]),
        figures.fig_return_by_targets(eps, tmp_path / "f55"),
        figures.fig_looking_fraction(eps, tmp_path / "f56"),
        figures.fig_observation_share(eps, tmp_path / "f57"),
        figures.fig_algorithm_comparison(cur, tmp_path / "f58"),
        figures.fig_observation_ablation(cur, tmp_path / "f59"),
        figures.fig_confidence_histogram(np.array([[0.7, 0.2, 0.1], [0.1, 0.1, 0.8]]), [0, 2],
                                         tmp_path / "f43", class_names=["a", "b", "c"]),
    ]
    for m in made:
        _check_png(m)


def test_a_short_training_run_is_marked_and_scaled_to_its_data(tmp_path, monkeypatch):
    from pathlib import Path

    saved = []
    monkeypatch.setattr(figures, "_save", lambda fig, out: saved.append(fig) or Path(out))
    # what reload reproduce --quick logs: an evaluation at step 0 and one at the end
    short = fake_curves(algos=("sac", "ppo"), seeds=(0, 1), steps=2, total=3000,
                        plateau={"sac": 300.0, "ppo": 250.0})
    for fig_fn in (figures.fig_training_curves, figures.fig_algorithm_comparison):
        fig_fn(short, tmp_path / "f", max_available=1660.0)
        fig, ax = saved[-1], saved[-1].axes[0]
        assert "a short run: 2 evaluations per seed" in fig._suptitle.get_text()
        assert ax.get_ylim()[1] < 1660.0 / 2  # the axis fits the curves, not the max line
        assert any("1660 (off this scale)" in t.get_text() for t in ax.texts)
    # a real run: no note, and the max-available line on the axis
    figures.fig_training_curves(fake_curves(), tmp_path / "g", max_available=1660.0)
    fig, ax = saved[-1], saved[-1].axes[0]
    assert fig._suptitle is None and ax.get_ylim()[1] > 1660.0
    assert figures.short_run_note(fake_curves()) is None


def test_plot_all_draws_everything_its_inputs_allow(results, tmp_path):
    res = figures.plot_all(results["root"], tmp_path / "all", params=results["params"])
    assert set(res) == set(figures.FIGURES)
    for name, v in res.items():
        assert not isinstance(v, str), f"{name}: {v}"
        _check_png(v)


def test_plot_all_says_what_it_skipped_and_why(results, tmp_path):
    only_eval = results["root"] / "eval"
    res = figures.plot_all(only_eval, tmp_path / "some", params=results["params"])
    for k in ("fig5_1", "fig5_8", "fig5_9"):
        assert isinstance(res[k], str) and "curves.csv" in res[k]
    assert not isinstance(res["fig5_2"], str)
    # one algorithm only: 5.8 needs two, 5.9 needs both observation types
    d = tmp_path / "one_algo"
    d.mkdir()
    fake_curves(algos=("sac",), steps=6).to_csv(d / "curves.csv", index=False)
    res = figures.plot_all(d, tmp_path / "one_out", params=results["params"])
    assert not isinstance(res["fig5_1"], str)
    assert "at least 2 algorithms" in res["fig5_8"]
    assert "absolute" in res["fig5_9"]
    assert "episodes.csv" in res["fig5_2"] and "paths.npz" in res["fig5_3"]


def test_per_target_fractions_and_shares(results):
    eps = results["episodes"]
    share = figures._per_target_values(eps, "share")
    frac = figures._per_target_values(eps, "fraction")
    # one row per target in use; shares of an episode sum to 1
    assert len(frac) == int(eps["num_targets"].sum())
    seen = eps[eps[[f"obs_count_{i}" for i in range(5)]].sum(axis=1) > 0]
    assert len(share) == int(seen["num_targets"].sum())
    h = eps[eps.policy == "handcrafted"]
    counts = h[[f"obs_count_{i}" for i in range(5)]].to_numpy(float)
    used = np.arange(5)[None, :] < h["num_targets"].to_numpy()[:, None]
    expect = (counts / h["budget"].to_numpy(float)[:, None])[used]
    got = frac[frac.policy == "handcrafted"]["value"].to_numpy()
    np.testing.assert_allclose(np.sort(got), np.sort(expect))
    per_episode = share.groupby(np.repeat(np.arange(len(seen)), seen["num_targets"]))["value"]
    np.testing.assert_allclose(per_episode.sum().to_numpy(), 1.0, rtol=1e-9)
    assert got.max() <= 1.0 and share["value"].between(0, 1).all()


def test_curve_band_is_the_mean_and_sd_over_seeds():
    df = pd.DataFrame({"algo": "sac", "seed": [0, 0, 0, 1, 1],
                       "step": [0, 10, 20, 0, 20], "eval_return": [0.0, 10.0, 20.0, 2.0, 22.0]})
    x, mean, sd, n = figures.curve_band(df)
    assert n == 2
    np.testing.assert_array_equal(x, [0, 10, 20])
    np.testing.assert_allclose(mean, [1.0, 11.0, 21.0])  # seed 1 interpolated at 10 -> 12
    np.testing.assert_allclose(sd, [math.sqrt(2)] * 3)


def test_figure_inputs_are_checked():
    with pytest.raises(ValueError, match="missing column"):
        figures.fig_policy_comparison(pd.DataFrame({"policy": ["x"]}), "/tmp/never")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        figures.plot_all("/nonexistent/results", "/tmp/never")


def test_cli_plot_and_record(results, tmp_path):
    from typer.testing import CliRunner

    from reload.cli import _register_all, app

    if not any(c.name == "plot" for c in app.registered_commands):
        _register_all()
    runner = CliRunner()
    r = runner.invoke(app, ["plot", str(results["root"] / "eval"), "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "fig5_1: skipped" in r.output and (tmp_path / "fig5_2_policy_comparison.png").exists()
    r = runner.invoke(app, ["record", "--policy", "random", str(tmp_path / "x.avi")])
    assert r.exit_code != 0
    r = runner.invoke(app, ["record", "--policy", "handcrafted", "-e", "max_budget=5",
                            "--scale", "0.25", str(tmp_path / "v.gif")])
    assert r.exit_code == 0, r.output
    assert len(imageio.mimread(tmp_path / "v.gif")) > 1
