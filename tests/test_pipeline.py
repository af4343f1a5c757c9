"""The stage cache behind ``reload reproduce`` (independent of training)."""

from __future__ import annotations

import json

import pytest

from reload.reproduce.pipeline import Pipeline, Stage


def make_stages(calls, fail_on=None, cfg_a=1):
    def writer(name):
        def run(tmp, deps, work):
            calls.append(name)
            if name == fail_on:
                (tmp / "partial.txt").write_text("half")
                raise RuntimeError(f"{name} crashed")
            inputs = {d: (p / "out.txt").read_text() for d, p in deps.items()}
            (tmp / "out.txt").write_text(f"{name}<-{sorted(inputs.items())}")
            return {"n": len(calls)}
        return run

    return [Stage("a", {"x": cfg_a}, [], writer("a")),
            Stage("b", {"y": 2}, [], writer("b")),
            Stage("c", {}, ["a", "b"], writer("c"))]


def test_second_run_skips_everything(tmp_path):
    calls = []
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    assert calls == ["a", "b", "c"]
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    assert calls == ["a", "b", "c"]
    rec = json.loads((tmp_path / "stages" / "c" / "stage.json").read_text())
    assert rec["deps"] == ["a", "b"] and rec["wall_time_s"] >= 0


def test_deleting_a_stage_reruns_only_it_and_its_dependents(tmp_path):
    calls = []
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    import shutil

    shutil.rmtree(tmp_path / "stages" / "c")
    calls.clear()
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    assert calls == ["c"]


def test_config_change_invalidates_the_stage_and_its_dependents(tmp_path):
    calls = []
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    calls.clear()
    Pipeline(tmp_path, make_stages(calls, cfg_a=5), log=lambda s: None).run()
    assert calls == ["a", "c"]


def test_a_crash_leaves_no_half_written_stage_and_resumes(tmp_path):
    calls = []
    with pytest.raises(RuntimeError, match="b crashed"):
        Pipeline(tmp_path, make_stages(calls, fail_on="b"), log=lambda s: None).run()
    assert (tmp_path / "stages" / "a" / "stage.json").is_file()
    assert not (tmp_path / "stages" / "b").exists()
    calls.clear()
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run()
    assert calls == ["b", "c"]
    assert not (tmp_path / "stages" / ".b.tmp").exists()


def test_only_runs_a_stage_with_its_dependencies(tmp_path):
    calls = []
    Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run(["c"])
    assert sorted(calls) == ["a", "b", "c"]
    with pytest.raises(ValueError, match="unknown stage"):
        Pipeline(tmp_path, make_stages(calls), log=lambda s: None).run(["zzz"])
