"""Refactors change no result: the code gives, to the last bit, what the commit
recorded in tests/data/behaviour-baseline.json gave (every built-in policy and the
shipped checkpoint in the harness, the Gymnasium fronts, the training evaluator).
The measurements are the functions of tests/data/make_behaviour_baseline.py, so
both sides run the same code paths."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
BASELINE = json.loads((DATA / "behaviour-baseline.json").read_text())


def _maker():
    spec = importlib.util.spec_from_file_location("make_behaviour_baseline",
                                                  DATA / "make_behaviour_baseline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MAKER = _maker()


@pytest.fixture(scope="module")
def harness():
    return MAKER.harness_part()


@pytest.mark.parametrize("case", sorted(BASELINE["harness"]))
def test_harness_episodes_unchanged(harness, case):
    # exact equality: floats were stored as the repr of their float32 values
    assert harness[case] == BASELINE["harness"][case], case


def test_gymnasium_fronts_unchanged():
    assert MAKER.gym_part() == BASELINE["gym"]


def test_training_evaluator_unchanged():
    assert MAKER.evaluator_part() == BASELINE["evaluator"]
