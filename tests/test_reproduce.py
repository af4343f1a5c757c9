"""``reload reproduce --quick`` end to end (issue 6): the report, its sections and
figures, the no-op second run, and rerunning one deleted stage."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
from pathlib import Path

import imageio.v2 as imageio
import pytest
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.reproduce.report import REPORT_SECTIONS, training_story
from reload.reproduce.stages import evaluate_policies
from reload.reproduce.thesis import BASELINES, TRAIN_RUNS

FIGURES = ["fig4_3", "fig5_1", "fig5_2", "fig5_3", "fig5_4", "fig5_5", "fig5_6", "fig5_7",
           "fig5_8", "fig5_9"]


# A quick run through the same stages and code as ``reload reproduce --quick``, with
# the tests' tiny training configs and fewer episodes (the tests check the pipeline's
# plumbing, not what a quick run learns): about a third of the CPU time of the packaged
# --quick. The command line's own ``--quick`` runs in tests/test_faults.py (SIGTERM in
# eval-baselines, a full disk) and in test_the_command_line_finds_the_beyond_stage_done.
TINY_PPO = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                      "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}
TINY_OFF = {"train": {"chunk_steps": 256, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_epochs": 1, "batch_size": 32, "buffer_size": 2048,
                      "fill_buffer": 128}}
TINY_SAC = {**TINY_OFF, "rejax": {**TINY_OFF["rejax"], "hidden_layer_sizes": [16, 16]}}
TINY_DQN = {**TINY_OFF, "rejax": {**TINY_OFF["rejax"], "target_update_freq": 128}}
# 32 episodes: the first 16 are recorded (as in QUICK), and with eval seed 0 they hold
# the 2- and 3-target episodes fig5_4 and fig5_3 draw
BUDGET = {"timesteps": {"sac": 512, "ppo": 1024, "dqn": 512, "sac-absolute": 512},
          "train_config": {"sac": TINY_SAC, "ppo": TINY_PPO, "dqn": TINY_DQN,
                           "sac-absolute": TINY_SAC},
          "episodes": 32, "eval_seed": 0, "record_paths": 16}  # beyond: --quick's own


def _reproduce(out: Path) -> str:
    """A run of the tests' budget; returns what it printed (stdout and stderr)."""
    from reload.reproduce import reproduce

    text = io.StringIO()
    with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
        reproduce(out, quick=True, seeds=2, budget=BUDGET)
    return text.getvalue()


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    OUTPUT["first run"] = _reproduce(out)
    return out


OUTPUT: dict[str, str] = {}  # what the first run printed (stdout and stderr)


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
    # (an untrained SAC is labelled so: "SAC (ReLOaD), untrained network (...): mean return")
    assert re.search(r"\| SAC \(ReLOaD\)[^|]*: mean return \|", md)
    for what in ("hand-crafted", "random", "best training average reward, PPO",
                 "relative vs absolute positions"):
        assert what in md
    html = (quick_run / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= len(FIGURES)
    assert "<table>" in html


def test_second_run_is_a_no_op(quick_run):
    # no stage runs again: each reads its stage.json and says so (no wall-clock bound:
    # tests assert behaviour, and this machine may be shared)
    output = _reproduce(quick_run)
    assert "running" not in output
    assert output.count("up to date") >= 10


def test_the_command_line_finds_the_beyond_stage_done(quick_run):
    # --quick's beyond stage is the budget's: the command line finds it up to date
    _register_all()
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--seeds", "2", "--out",
                                   str(quick_run), "--stage", "beyond"])
    assert res.exit_code == 0, res.output
    assert "[beyond]" in res.output and "up to date" in res.output
    assert "running" not in res.output and "beyond.md" in res.output


def test_deleting_one_stage_reruns_only_it(quick_run):
    before = {p.name: p.stat().st_mtime for p in (quick_run / "stages").iterdir()}
    shutil.rmtree(quick_run / "stages" / "eval-dqn")
    ran = [line.split("]")[0].strip("[") for line in _reproduce(quick_run).splitlines()
           if "running" in line]
    # keys hash configs, not outputs: the dependents' keys are unchanged, so only it reruns
    assert ran == ["eval-dqn"], ran
    assert (quick_run / "stages" / "eval-dqn" / "dqn" / "episodes.csv").is_file()
    after = {p.name: p.stat().st_mtime for p in (quick_run / "stages").iterdir()}
    assert after["train-sac"] == before["train-sac"]


def test_every_image_the_report_links_opens(quick_run):
    for report in (quick_run / "report.md", quick_run / "stages" / "report" / "report.md"):
        links = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", report.read_text())
        assert len(links) >= len(FIGURES), (report, links)
        for link in links:
            image = imageio.imread(report.parent / link)  # relative to the report
            assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, link


def test_no_empty_work_folder_is_left_behind(quick_run):
    assert not (quick_run / "work").exists()


def test_the_report_says_which_policies_are_untrained_shipped_or_trained_here(quick_run):
    md = (quick_run / "report.md").read_text()
    summary = md.split("## Comparison with the thesis")[0]
    best = next(line for line in summary.splitlines() if line.startswith("Best learned policy"))
    assert "trained by this run" in best  # either "(trained by this run)" or "not trained by"
    if "`pretrained`" in best:
        assert "shipped with reload" in best and "not trained by this run" in best
    policies = md.split("## Policies")[1].split("## By number of targets")[0]
    if "pretrained" in policies:
        assert "pretrained (shipped, not trained by this run)" in policies
    for suffix in TRAIN_RUNS:
        train_dir = quick_run / "stages" / f"train-{suffix}"
        story = training_story(train_dir, json.loads((train_dir / "stage.json").read_text())
                                ["meta"])
        assert story["best_step"] is not None, suffix
        named = f"| {suffix} (untrained: its best checkpoint is step 0) |" in policies
        assert named == story["untrained"], (suffix, story)
        assert (f"**{suffix} learned nothing in this run**" in summary) == story["untrained"]
    if "learned nothing" in summary:
        assert "A quick run trains for only" in summary


def test_quick_training_figures_say_they_are_short(quick_run):
    md = (quick_run / "report.md").read_text()
    figures = md.split("## Figures")[1].split("## Where we differ")[0]
    assert figures.count("*A quick run: training stopped after a few evaluations") >= 2


def test_eval_stages_print_progress(quick_run):
    out = OUTPUT["first run"]
    for name in BASELINES:
        if f"[eval-baselines] {name} (" in out:
            assert re.search(rf"\[eval-baselines\] {name} \(\d/\d\): done in", out), name
    assert "[eval-baselines] random (1/" in out
    for suffix in TRAIN_RUNS:
        assert f"[eval-{suffix}] {suffix} (1/1): done in" in out


def test_eval_progress_lines_and_the_same_results_as_run_evaluation(tmp_path, capsys):
    from reload.evaluate import run_evaluation

    got = evaluate_policies(["random", "handcrafted"], ["random", "handcrafted"], tmp_path, 6, 1, 2,
                stage="eval-test")
    err = capsys.readouterr().err
    assert "[eval-test] random (1/2): evaluating 6 episodes" in err
    assert re.search(r"\[eval-test\] handcrafted \(2/2\): done in [\d.]+ s, mean return", err)
    ref = run_evaluation(["random", "handcrafted"], 6, 1, record_paths=2,
                         out_dir=tmp_path / "ref")
    for name in ("random", "handcrafted"):
        assert got[name]["mean"] == pytest.approx(ref[name].summary["mean"])
        for f in ("episodes.csv", "summary.json", "paths.npz"):
            assert (tmp_path / name / f).is_file()


def test_training_story_calls_a_best_checkpoint_of_step_0_untrained(tmp_path):
    import numpy as np

    from reload import ckpt
    from reload.sim.params import SimParams

    sim = SimParams()
    net = {"layers": {"0": {"kernel": np.zeros((sim.obs_size, 2), np.float32),
                            "bias": np.zeros(2, np.float32)}}}
    (tmp_path / "curves.csv").write_text(
        "algo,seed,step,eval_return,observation,backend\n"
        "sac,0,0,306.0,relative,rejax\nsac,1,0,300.0,relative,rejax\n"
        "sac,0,3000,200.0,relative,rejax\nsac,1,3000,210.0,relative,rejax\n")
    meta = {"algo": "sac", "backend": "rejax", "sim": sim.to_dict(), "activation": "relu",
            "head": "tanh_mean", "config": {}}
    for step, untrained in ((0, True), (3000, False)):
        ckpt.save_policy(tmp_path / "best.ckpt", net, dict(meta, step=step))
        story = training_story(tmp_path, {"best_checkpoint": "best.ckpt", "steps": 3000,
                                           "curves_csv": "curves.csv"})
        assert story["untrained"] is untrained and story["best_step"] == step
        assert story["first_return"] == pytest.approx(303.0)
        assert story["last_return"] == pytest.approx(205.0) and story["evaluations"] == 2


def test_the_report_has_the_beyond_table_of_every_world(quick_run):
    from reload.reproduce.beyond import WORLDS
    from reload.reproduce.report import BEYOND_SECTION

    md = (quick_run / "report.md").read_text()
    section = md.split(f"## {BEYOND_SECTION}")[1].split("## Machine and versions")[0]
    assert "| policy | " + " | ".join(WORLDS) + " |" in section
    assert "    reload reproduce --quick --out OUT --stage beyond" in section
    res = json.loads((quick_run / "stages" / "beyond" / "beyond.json").read_text())
    assert res["policies"] == ["handcrafted", "pretrained"]  # a quick run leaves the planner out
    for name in res["policies"]:
        assert section.count(f"| {name} (") >= 1
        for w in WORLDS:
            c = res["cells"][w][name]
            assert c["pct_max_ci95"][0] <= c["pct_max"] <= c["pct_max_ci95"][1]
            assert f"| {w} | {name} |" in section
    assert "--stage beyond" in md.split("## Rerun")[1]


def test_the_detector_loop_stage_has_its_three_worlds_and_the_calibration(quick_run):
    from reload.reproduce.detector_loop import LOOP_QUICK, WORLD_NAMES

    stage = quick_run / "stages" / "detector-loop"
    res = json.loads((stage / "worlds.json").read_text())
    assert sorted(res["worlds"]) == sorted(WORLD_NAMES)
    assert res["policies"] == LOOP_QUICK["policies"]
    fit = res["world_options"]["calibrated"]
    assert fit["detector"] == "formula" and 0.0 <= fit["noise_std"]
    assert (stage / "calibration" / "params.yaml").is_file()
    assert res["world_options"]["frames"] == {"detector": "frames"}
    for name in res["policies"]:
        row = res["rows"][name]
        assert row["episodes"] == LOOP_QUICK["episodes"]
        for w in WORLD_NAMES:
            assert row[w]["pct_max_ci95"][0] <= row[w]["pct_max"] <= row[w]["pct_max_ci95"][1]
        d = row["frames-formula"]["pct_max_difference"]
        assert d == pytest.approx(row["frames"]["pct_max"] - row["formula"]["pct_max"], abs=1e-6)
    md = (stage / "worlds.md").read_text()
    assert "    reload reproduce --quick --out OUT --stage detector-loop" in md
    # a second run reads every cell back (the no-op test above reruns nothing at all)
    assert (quick_run / "cache" / "detector-loop").is_dir()


def test_the_worlds_table_has_a_column_per_world_a_yolo_one_too():
    from reload.reproduce.detector_loop import loop_command, worlds_tables

    # the command it gives to regenerate it names what was added to the stage
    assert loop_command(False, [("ft", "RUN/best.ckpt")], "y.pt") == (
        "reload reproduce --out OUT --stage detector-loop --loop-policy ft=RUN/best.ckpt "
        "--loop-yolo y.pt")
    c = {"pct_max": 50.0, "pct_max_ci95": [45.0, 55.0], "mean": 1.0}
    d = {"pct_max_difference": 1.5, "ci95": [0.5, 2.5], "wilcoxon_p": 0.1}
    worlds = ["formula", "frames", "yolo", "calibrated"]  # the order they are evaluated
    row = {"episodes": 2, "gap_closed": 0.5, **{w: c for w in worlds},
           **{f"{w}-formula": d for w in worlds[1:]}}
    res = {"worlds": worlds, "policies": ["handcrafted"], "rows": {"handcrafted": row},
           "spearman_with_frames": {"formula": 0.5, "calibrated": 0.5},
           "mean_abs_error_vs_frames": {"formula": 1.0, "calibrated": 1.0},
           "spearman_with": {lp: {"formula": 0.25, "calibrated": 0.75}
                             for lp in ("frames", "yolo")},
           "mean_abs_error_vs": {lp: {"formula": 3.0, "calibrated": 1.0}
                                 for lp in ("frames", "yolo")}}
    lines = worlds_tables(res, None)
    header = next(ln for ln in lines if ln.startswith("| policy"))
    assert header == ("| policy | episodes | formula | calibrated | frames | yolo | calibrated"
                      " - formula | frames - formula | yolo - formula | gap closed |")
    body = next(ln for ln in lines if ln.startswith("| handcrafted"))
    assert body.count("|") == header.count("|") and body.endswith("| 50% |")
    assert "+1.50 [+0.50, +2.50]" in body and "in the 4 worlds" in lines[0]
    for lp in ("frames", "yolo"):  # how well each world predicts each loop's ranking
        line = next(ln for ln in lines if ln.startswith(f"Ranking agreement with the {lp} "))
        assert "formula: rho +0.25, error 3.00 points; calibrated: rho +0.75" in line
