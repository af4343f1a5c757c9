"""``reload reproduce --quick`` end to end (issue 6): the report, its sections and
figures, the no-op second run, and rerunning one deleted stage."""

from __future__ import annotations

import json
import shutil
import time

import pytest
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.reproduce import REPORT_SECTIONS

FIGURES = ["fig4_3", "fig5_1", "fig5_2", "fig5_3", "fig5_4", "fig5_5", "fig5_6", "fig5_7",
           "fig5_8", "fig5_9"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    _register_all()
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--seeds", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_report_has_every_section_and_figure(quick_run):
    md = (quick_run / "report.md").read_text()
    for section in REPORT_SECTIONS:
        assert f"## {section}" in md, section
    figures = json.loads((quick_run / "stages" / "figures" / "stage.json").read_text())["meta"]
    for fig in FIGURES:
        names = [k for k in figures if k.startswith(fig)]
        assert names, f"{fig} missing from {sorted(figures)}"
        assert not str(figures[names[0]]).startswith("skipped"), figures[names[0]]
        assert f"![{names[0]}]" in md
    for what in ("SAC (ReLOaD): mean return", "hand-crafted", "random",
                 "best training average reward, PPO", "relative vs absolute positions"):
        assert what in md
    html = (quick_run / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= len(FIGURES)
    assert "<table>" in html


def test_second_run_is_a_no_op(quick_run):
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--seeds", "2", "--out",
                                   str(quick_run)])
    assert res.exit_code == 0, res.output
    assert "running" not in res.output
    assert res.output.count("up to date") >= 10
    assert time.perf_counter() - t0 < 60  # generous: it only reads stage.json files


def test_deleting_one_stage_reruns_only_it(quick_run):
    before = {p.name: p.stat().st_mtime for p in (quick_run / "stages").iterdir()}
    shutil.rmtree(quick_run / "stages" / "eval-dqn")
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--seeds", "2", "--out",
                                   str(quick_run)])
    assert res.exit_code == 0, res.output
    ran = [line.split("]")[0].strip("[") for line in res.output.splitlines()
           if "running" in line]
    # keys hash configs, not outputs: the dependents' keys are unchanged, so only it reruns
    assert ran == ["eval-dqn"], ran
    assert (quick_run / "stages" / "eval-dqn" / "dqn" / "episodes.csv").is_file()
    after = {p.name: p.stat().st_mtime for p in (quick_run / "stages").iterdir()}
    assert after["train-sac"] == before["train-sac"]
