"""The ``beyond`` stage of ``reload reproduce`` (issue 14): the policies in the worlds
past the thesis (walls, solid and unknown targets), its table, its cache and resume.

A small configuration (two worlds, the hand-crafted policy and a checkpoint) keeps it
to a few compiles; ``tests/test_reproduce.py`` runs the quick stage in the pipeline."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from reload.reproduce.beyond import (
    BEYOND_QUICK,
    WORLDS,
    beyond_stage,
    beyond_tables,
    cell_file,
    first_episodes,
    load_cell,
    parse_checkpoints,
    run_beyond,
)
from reload.reproduce.pipeline import Pipeline

CFG = {"episodes": 8, "planner_episodes": 0, "seed": 0, "worlds": ["plain", "2 walls"],
       "policies": ["handcrafted"]}


@pytest.fixture(scope="module")
def ckpt():
    from reload.policies.trained import pretrained_path

    return str(pretrained_path())


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, ckpt):
    out = tmp_path_factory.mktemp("beyond")
    logs: list[str] = []
    Pipeline(out, [beyond_stage(True, parse_checkpoints([f"mine={ckpt}"]), CFG)],
             log=logs.append).run()
    return out, logs


def _res(out):
    return json.loads((out / "stages" / "beyond" / "beyond.json").read_text())


def test_every_world_and_policy_has_a_cell_with_a_ci_around_it(small_run):
    out, _ = small_run
    res = _res(out)
    assert res["worlds"] == ["plain", "2 walls"] and res["policies"] == ["handcrafted",
                                                                              "mine"]
    for w in res["worlds"]:
        for p in res["policies"]:
            c = res["cells"][w][p]
            assert c["episodes"] == 8
            lo, hi = c["pct_max_ci95"]
            assert lo <= c["pct_max"] <= hi
            assert c["ci95"][0] <= c["mean"] <= c["ci95"][1]
            assert sum(v["episodes"] for v in c["by_num_targets"].values()) == 8
        # the same episodes: the paired difference is the difference of the two figures
        p = res["paired"][w]["mine"]
        assert p["pct_max_difference"] == pytest.approx(
            res["cells"][w]["mine"]["pct_max"] - res["cells"][w]["handcrafted"]["pct_max"])
        lo, hi = p["pct_max_difference_ci95"]
        assert lo <= p["pct_max_difference"] <= hi
    assert "handcrafted" not in res["paired"]["plain"]


def test_the_table_shows_every_column_policy_and_m(small_run):
    out, _ = small_run
    md = (out / "stages" / "beyond" / "beyond.md").read_text()
    assert "| policy | plain | 2 walls |" in md
    assert "reload reproduce --quick --out OUT --stage beyond --beyond-policy mine=" in md
    assert "The planner is left out" in md
    summary = md.split("**Paired difference")[0]
    for p in ("handcrafted (8 episodes)", "mine (checkpoint, 8 episodes)"):
        row = next(line for line in summary.splitlines() if line.startswith(f"| {p} |"))
        assert len(re.findall(r"\d+\.\d\d% \[\d+\.\d\d, \d+\.\d\d\]", row)) == 2, row
    by_m = md.split("**By number of targets M")[1]
    assert "| world | policy | M=1 |" in by_m
    for w in ("plain", "2 walls"):
        for p in ("handcrafted", "mine"):
            assert f"| {w} | {p} |" in by_m


def test_no_episodes_csv_for_the_figures_stage_to_pick_up(small_run):
    out, _ = small_run
    stage = out / "stages" / "beyond"
    assert not list(stage.rglob("episodes.csv")) and not list(stage.rglob("paths.npz"))
    assert len(list((stage / "cells").rglob("*.npz"))) == 4
    assert len(list((out / "cache" / "beyond").rglob("*.npz"))) == 4
    assert not (out / "work").exists()


def test_a_second_run_is_skipped(small_run, ckpt):
    out, _ = small_run
    logs: list[str] = []
    Pipeline(out, [beyond_stage(True, parse_checkpoints([f"mine={ckpt}"]), CFG)],
             log=logs.append).run()
    assert logs == [logs[0]] and "up to date" in logs[0]
    # another checkpoint (or none) is another table, made from the cells already
    # evaluated (the cache)
    logs.clear()
    other = Pipeline(out, [beyond_stage(True, [], CFG)], log=logs.append)
    assert not other.is_done("beyond")


def test_a_new_table_reuses_the_cells_it_shares(small_run, monkeypatch, capsys, tmp_path):
    out, _ = small_run
    shutil.copytree(out / "cache", tmp_path / "cache")

    def no_evaluation(*a, **k):
        raise AssertionError("a cached cell was evaluated again")

    monkeypatch.setattr("reload.evaluate.evaluate", no_evaluation)
    Pipeline(tmp_path, [beyond_stage(True, [], CFG)], log=lambda s: None).run()
    assert capsys.readouterr().err.count("done in an earlier run, read back") == 2
    assert _res(tmp_path)["policies"] == ["handcrafted"]


def test_a_killed_stage_resumes_from_its_finished_cells(small_run, tmp_path, monkeypatch,
                                                        capsys, ckpt):
    out, _ = small_run
    cache = tmp_path / "cache"
    shutil.copytree(out / "cache" / "beyond", cache)

    def no_evaluation(*a, **k):
        raise AssertionError("a finished cell was evaluated again")

    monkeypatch.setattr("reload.evaluate.evaluate", no_evaluation)
    (tmp_path / "tmp").mkdir()
    run_beyond(tmp_path / "tmp", cache, CFG, parse_checkpoints([f"mine={ckpt}"]))
    assert capsys.readouterr().err.count("done in an earlier run, read back") == 4
    got = json.loads((tmp_path / "tmp" / "beyond.json").read_text())
    first = _res(out)
    assert got["cells"] == first["cells"] and got["paired"] == first["paired"]


def test_the_first_n_episodes_are_an_n_episode_run(small_run):
    out, _ = small_run
    r = load_cell(out / "stages" / "beyond" / "cells" / "plain" / "handcrafted.npz",
                   "handcrafted", 0, WORLDS["plain"])
    cut = first_episodes(r, 3)
    assert cut.num_episodes == 3 and list(cut.episode) == [0, 1, 2]
    assert np.array_equal(cut.episode_return, r.episode_return[:3])
    assert cut.obs_count.shape == (3, r.obs_count.shape[1])


def test_checkpoint_labels(tmp_path, ckpt):
    run = tmp_path / "run" / "seed0"
    run.mkdir(parents=True)
    shutil.copy(ckpt, run / "best.ckpt")
    assert parse_checkpoints([str(run / "best.ckpt")]) == [
        ("run/seed0/best", str((run / "best.ckpt").resolve()))]
    assert parse_checkpoints([f"x={run / 'best.ckpt'}"])[0][0] == "x"
    with pytest.raises(ValueError, match="no checkpoint file"):
        parse_checkpoints([str(tmp_path / "missing.ckpt")])
    with pytest.raises(ValueError, match="is taken"):
        parse_checkpoints([f"pretrained={ckpt}"])
    with pytest.raises(ValueError, match="is taken"):
        parse_checkpoints([f"a={ckpt}", f"a={ckpt}"])


def test_the_full_table_says_how_many_planner_episodes():
    cell = {"episodes": 10, "mean": 1.0, "std": 0.0, "ci95": [1, 1], "mean_max_available": 2,
            "pct_max": 50.0, "pct_max_ci95": [40.0, 60.0],
            "by_num_targets": {"1": {"episodes": 10, "mean": 1.0, "pct_max": 50.0,
                                     "pct_max_ci95": [40.0, 60.0]}}}
    pair = {"pct_max_difference": 0.0, "pct_max_difference_ci95": [-1.0, 1.0], "a_wins": 0.5}
    res = {"worlds": list(WORLDS), "world_options": WORLDS, "policies": ["handcrafted", "planner"],
           "baseline": "handcrafted", "seed": 0, "episodes": 1000, "planner_episodes": 200,
           "cells": {w: {"handcrafted": cell, "planner": cell} for w in WORLDS},
           "paired": {w: {"planner": pair} for w in WORLDS}, "command": "reload reproduce"}
    md = "\n".join(beyond_tables(res))
    assert "The planner runs the first 200 of the 1000 episodes" in md
    assert "| planner (200 episodes) |" in md and "| handcrafted (1000 episodes) |" in md
    assert "`num_walls=4`" in md and "`known_targets=false`" in md
    # a policy given fewer episodes (the detector loop's planner-search) is labelled so
    res = dict(res, policies=["handcrafted", "planner", "planner-search"],
               policy_episodes={"handcrafted": 1000, "planner": 200, "planner-search": 50})
    res["cells"] = {w: {**c, "planner-search": cell} for w, c in res["cells"].items()}
    res["paired"] = {w: {**p, "planner-search": pair} for w, p in res["paired"].items()}
    md = "\n".join(beyond_tables(res))
    assert "| planner-search (50 episodes) |" in md and "| planner (200 episodes) |" in md


def test_the_quick_stage_is_small():
    assert BEYOND_QUICK["episodes"] <= 32 and BEYOND_QUICK["planner_episodes"] == 0


def test_cli_refuses_a_missing_checkpoint(tmp_path):
    from reload.cli import _register_all, app

    _register_all()
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(tmp_path / "o"),
                                   "--stage", "beyond", "--beyond-policy",
                                   str(tmp_path / "nope.ckpt")])
    assert res.exit_code != 0
    assert "no checkpoint file" in res.output


def test_a_cell_is_named_by_the_bytes_of_the_files_its_world_reads(tmp_path):
    """A world whose detector names a weights file (``frames:PATH``) or whose
    generator names a scenario file caches its cells by the files' bytes: new
    contents at the same path are a new cell."""
    from reload.sim import boxnet

    w = tmp_path / "boxes.msgpack"
    world = {"detector": f"frames:{w}"}
    shipped = boxnet.load_weights(boxnet.DEFAULT_WEIGHTS)

    def write(meta):
        w.write_bytes(boxnet.weights_bytes(shipped.params, num_classes=shipped.num_classes,
                                           frame_size=shipped.frame_size,
                                           features=shipped.features, meta=meta))

    def cell(world, name="frames"):
        return cell_file(tmp_path, name, world, "handcrafted", "handcrafted", 8, 0)

    write({"run": 1})
    first = cell(world)
    assert cell(world) == first
    write({"run": 2})  # other bytes at the same path
    assert cell(world) != first
    scenario = tmp_path / "room.yaml"
    scenario.write_text((Path(boxnet.__file__).parents[1] / "scenarios" / "corridor.yaml")
                        .read_text().replace("name: corridor", "name: room"))
    world = {"generator": f"scenario:{scenario}"}
    before = cell(world, "room")
    scenario.write_text(scenario.read_text() + "\n# edited\n")
    assert cell(world, "room") != before and before.parent.name == "room"
