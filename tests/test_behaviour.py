"""Refactors change no result: the code gives what the commit recorded in
tests/data/behaviour-baseline.json gave (every built-in policy and the shipped
checkpoint in the harness, the Gymnasium fronts, the training evaluator). The
measurements are the functions of tests/data/make_behaviour_baseline.py, so both
sides run the same code paths.

The baseline is a value pinned in the repository, made on one CPU, and the suite
runs on others: XLA compiles other float code for other vector instructions (an
AVX2-only EPYC against an AVX-512 CPU), so its floats are compared with a tolerance
argued from the arithmetic below, and its integers (observation counts, numbers of
targets, budgets) exactly. Integers stay exact because the float differences the
tolerances allow (about 1e-5 relative) would change a count only through a
comparison that falls within them (a target at the edge of the field of view, two
planner moves whose values tie to 1e-5); on these 66 episodes none does, on either
kind of CPU (issue #32's AVX-512 run passed them exactly)."""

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

# ------------------------------------------------------------ the tolerances ---
# What may change between CPUs is the order of a vectorised sum (the vector width
# sets it), not an element-wise operation (XLA's exp, log, sin and cos are its own
# polynomials, with fused multiply-adds on every x86-64 CPU with AVX2 or AVX-512).
# So, in float32 (unit roundoff U = 2**-24):
# - a detection's entropy h = -sum_c p_c log p_c / log N sums N = 10 terms of one
#   sign: another order moves it by at most (N - 1) U h, the log and the division
#   by a few U more: |dh| <= (N + 3) U h;
# - a target's mean entropy Hbar = (sum of its n detections' h) / n: the running
#   sum is taken in the same order everywhere, but of inputs off by (N + 3) U, and
#   each of its n additions may round its other input otherwise (U of the sum):
#   |dHbar| <= (N + 4 + n) U Hbar <= (N + 4 + n) U, as Hbar <= 1;
# - a step's reward R (1/M) sum_m (1 - Hbar_m) (R = reward_scale = 10): off by at
#   most R (N + 6 + n) U (n the largest count, 2 U for the target sum and the
#   scale), and a return, the running sum of B rewards, by
#   B U (R (N + 6 + n) + |G|), the last term the B roundings of the sum G itself.
# These are bounds on a worst case, and still tight enough to fail on small real
# mistakes (checked on the random and hand-crafted cases: every entropy scaled by
# 1 + 1e-5 fails both, a reward_scale of 10.01 fails the random one).
U = 2.0**-24
N_CLASSES = 10
REWARD_SCALE = 10.0


def _entropy_atol(obs_count) -> np.ndarray:
    return (N_CLASSES + 4 + np.asarray(obs_count, np.float64)) * U


def _return_atol(budget, obs_count, ret) -> np.ndarray:
    n = np.asarray(obs_count, np.float64).max(axis=-1)
    return np.asarray(budget) * U * (REWARD_SCALE * (N_CLASSES + 6 + n) + np.abs(ret))


# A network's forward pass also sums in another order on another CPU (its matrix
# kernels block and vectorise by the vector width), so its actions, and with them
# the robot's path, move by about (inputs + hidden) U relative each step. The loop
# closes over the path (where the robot goes sets what it sees next), so the shift
# grows along an episode and no bound follows from the arithmetic: the tolerance is
# the measured spread across CPUs with a margin. Measured against the baseline's
# machine: an AVX2-only EPYC gave 1190.9383544921875 for a return given as
# 1190.939453125 (9e-7 relative, 2026-12-18); an AVX-512 EPYC gave the training
# evaluator's first episode as 1682.08 against 1688.04 (3.5e-3 relative, its worst
# of 4) and the harness's 20 network episodes within 8.4e-6 (2026-12-25). The
# network cases allow 1e-2 relative (returns) and 1e-2 absolute (mean entropies),
# about three times the worst measured, and still fail on a small real change (every
# weight of the network scaled by 1.001 moves the evaluator's returns by up to 12%,
# checked on the AVX-512 EPYC). Their integers stayed exact on both CPUs and are kept
# exact.
NETWORK_CASES = {"default/pretrained"}
NETWORK_RTOL, NETWORK_ENTROPY_ATOL = 1e-2, 1e-2


def _assert_close_case(got: dict, want: dict, case: str) -> None:
    assert got.keys() == want.keys(), case
    for key in ("obs_count", "num_targets", "budget"):
        assert got[key] == want[key], (case, key)
    ret, want_ret = np.asarray(got["return"]), np.asarray(want["return"])
    ent, want_ent = np.asarray(got["final_entropy"]), np.asarray(want["final_entropy"])
    if case in NETWORK_CASES:
        np.testing.assert_allclose(ret, want_ret, rtol=NETWORK_RTOL, err_msg=case)
        np.testing.assert_allclose(ent, want_ent, atol=NETWORK_ENTROPY_ATOL, err_msg=case)
        return
    bad = np.abs(ret - want_ret) > _return_atol(want["budget"], want["obs_count"], want_ret)
    assert not bad.any(), (case, "return", ret[bad].tolist(), want_ret[bad].tolist())
    bad = np.abs(ent - want_ent) > _entropy_atol(want["obs_count"])
    assert not bad.any(), (case, "final_entropy", ent[bad].tolist(), want_ent[bad].tolist())


@pytest.fixture(scope="module")
def harness():
    return MAKER.harness_part()


@pytest.mark.parametrize("case", sorted(BASELINE["harness"]))
def test_harness_episodes_unchanged(harness, case):
    _assert_close_case(harness[case], BASELINE["harness"][case], case)


# The Gymnasium fronts' 60 steps (40 on the vector env): a step's reward as above,
# with n <= the steps so far; the sum of every observation seen, float64 of float32
# entries whose worst relative error is that of a mean entropy after 60 steps,
# (N + 4 + 60) U, plus one U per step for the positions (an addition of a rounded
# step each), over the sum of their sizes, at most 61 observations of at most 20
# entries of at most the world's diagonal (708 units; budgets are below 400).
GYM_STEPS = 60
OBS_SUM_ATOL = (N_CLASSES + 4 + 2 * GYM_STEPS) * U * (GYM_STEPS + 1) * 20 * 708


def test_gymnasium_fronts_unchanged():
    got, want = MAKER.gym_part(), BASELINE["gym"]
    assert got.keys() == want.keys()
    reward_atol = REWARD_SCALE * (N_CLASSES + 6 + GYM_STEPS) * U
    for name in want:
        assert got[name].keys() == want[name].keys(), name
        np.testing.assert_allclose(got[name]["rewards"], want[name]["rewards"], rtol=0,
                                   atol=reward_atol, err_msg=name)
        if "obs_sum" in want[name]:
            assert abs(got[name]["obs_sum"] - want[name]["obs_sum"]) <= OBS_SUM_ATOL, name


def test_training_evaluator_unchanged():
    # the shipped network's returns on the training evaluator's episodes (a network
    # case: see NETWORK_CASES)
    got, want = MAKER.evaluator_part(), BASELINE["evaluator"]
    assert got.keys() == want.keys()
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=NETWORK_RTOL, err_msg=name)
