"""The headline figures reproduce on this machine within their published 95% CIs
(issue 30's promise: bits are not portable across CPUs, the figures are).

The published figures are the shipped policy's provenance (``pretrained/ppo-set.json``,
written by ``python -m reload.train.ship``): ``pretrained`` and the hand-crafted policy
over the same 1000 harness episodes (seed 0). On the machine and version that measured
them the means come out to the bit; on another CPU XLA's other float code moves some
episodes, and the mean must stay inside the published CI. The README's headline rows
must be those figures.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from reload.evaluate import run_evaluation
from reload.policies.trained import pretrained_path
from reload.versions import NUMERICS_VERSION

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def published() -> dict:
    return json.loads(pretrained_path().with_suffix(".json").read_text())


def test_the_published_figures_are_of_this_numerics(published):
    assert published["evaluation_sim_numerics"] == NUMERICS_VERSION, (
        "the shipped policy's figures are of another numerics: "
        "python -m reload.train.ship --reevaluate")


def test_handcrafted_and_pretrained_reproduce_within_their_published_ci(published):
    n = published["evaluation"]["episodes"]
    ev = run_evaluation(["handcrafted", "pretrained"], n, seed=published["evaluation"]["seed"])
    for name, key in (("handcrafted", "handcrafted_evaluation"), ("pretrained", "evaluation")):
        ref, got = published[key], ev[name].summary
        assert got["episodes"] == ref["episodes"]
        lo, hi = ref["ci95"]
        assert lo <= got["mean"] <= hi, (name, got["mean"], ref["ci95"])
        lo, hi = ref["pct_max_ci95"]
        assert lo <= got["pct_max"] <= hi, (name, got["pct_max"], ref["pct_max_ci95"])
        # and the other way round: the published mean inside this machine's CI
        assert got["ci95"][0] <= ref["mean"] <= got["ci95"][1], name


def test_the_readme_headline_shows_the_published_figures(published):
    text = README.read_text()
    for row, key in (("hand-crafted", "handcrafted_evaluation"), ("`pretrained`", "evaluation")):
        line = next(x for x in text.splitlines() if x.startswith(f"| {row}"))
        e = published[key]
        assert f"{e['mean']:.1f} ± {e['std']:.1f}" in line, line
        assert re.search(rf"\b{e['pct_max']:.2f}%", line), line


def test_reevaluate_measures_a_shipped_policy_again_and_keeps_what_it_replaces(
        tmp_path, monkeypatch, published):
    import shutil

    from reload.policies import trained
    from reload.train import ship

    shutil.copytree(trained.pretrained_dir(), tmp_path / "pretrained")
    monkeypatch.setattr(trained, "pretrained_dir",
                        lambda variant=None: tmp_path / "pretrained" / (variant or ""))
    path = ship.reevaluate(episodes=16)
    new = json.loads(path.read_text())
    assert path.parent == tmp_path / "pretrained"
    assert new["evaluation"]["episodes"] == new["handcrafted_evaluation"]["episodes"] == 16
    assert new["vs_handcrafted"]["episodes"] == 16
    assert new["evaluation_sim_numerics"] == NUMERICS_VERSION
    for key in ("command", "steps", "config", "training_wall_time_s", "machine"):
        assert new[key] == published[key], key  # what describes the training is kept
    replaced = new["earlier_evaluations"][-1]
    assert replaced["mean"] == published["evaluation"]["mean"]
    assert replaced["sim_numerics"] == published["evaluation_sim_numerics"]
    assert new["earlier_evaluations"][:-1] == published.get("earlier_evaluations", [])
