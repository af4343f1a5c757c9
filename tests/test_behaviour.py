"""Refactors change no result: the code gives, to the last bit, what the commit
recorded in tests/data/behaviour-baseline.json gave (every built-in policy and the
shipped checkpoint in the harness, the Gymnasium fronts, the training evaluator).
The measurements are the functions of tests/data/make_behaviour_baseline.py, so
both sides run the same code paths."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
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


# A network's forward pass is not the same to the last bit on every CPU of the machine
# kind: XLA's CPU matrix kernels round differently with other vector instructions (seen
# on 2026-12-18: an AVX2-only EPYC gave 1190.9383544921875 for a return the baseline's
# machine gave as 1190.939453125). So the cases that run a network keep their integer
# outcomes exact and their floats to 1e-4 relative (returns) and 1e-3 absolute (mean
# entropies); every rule-based case stays exact.
NETWORK_CASES = {"default/pretrained"}


def _assert_close_case(got: dict, want: dict, case: str) -> None:
    assert got.keys() == want.keys(), case
    for key in ("obs_count", "num_targets", "budget"):
        assert got[key] == want[key], (case, key)
    np.testing.assert_allclose(got["return"], want["return"], rtol=1e-4, err_msg=case)
    np.testing.assert_allclose(got["final_entropy"], want["final_entropy"], atol=1e-3,
                               err_msg=case)


@pytest.mark.parametrize("case", sorted(BASELINE["harness"]))
def test_harness_episodes_unchanged(harness, case):
    if case in NETWORK_CASES:
        _assert_close_case(harness[case], BASELINE["harness"][case], case)
        return
    # exact equality: floats were stored as the repr of their float32 values
    assert harness[case] == BASELINE["harness"][case], case


def test_gymnasium_fronts_unchanged():
    assert MAKER.gym_part() == BASELINE["gym"]


def test_training_evaluator_unchanged():
    # the shipped network's returns on the training evaluator's episodes (see NETWORK_CASES)
    got, want = MAKER.evaluator_part(), BASELINE["evaluator"]
    assert got.keys() == want.keys()
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-4, err_msg=name)
