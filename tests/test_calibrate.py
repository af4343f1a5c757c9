"""``reload detector calibrate``: the fit recovers the formula detector's own
parameters, the clipped-noise model, detectors that miss, the params file and the
CLI's errors."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.evaluate import calibrate as cal
from reload.sim import core
from reload.sim.detectors import Detector, FormulaDetector, detector_of, register_detector
from reload.sim.params import ParamError, SimParams, parse_options, read_params_file


def _fit(params: SimParams, n: int, seed: int) -> cal.Fit:
    scenes = cal.draw_scenes(params, n, seed)
    m = cal.measure(scenes, params.detector, seed)
    return cal.fit_formula(scenes, m, cal.edges(scenes))


@pytest.mark.parametrize("fields", [
    {},  # the thesis's 4, 1, 3, 0.1
    {"distance_weight": 3.0, "orientation_weight": 2.0, "distance_falloff": 1.5,
     "noise_std": 0.2},
])
def test_fit_recovers_the_formula_detectors_own_parameters(fields):
    """10,000 scenes, 60 bins of about 167 each. A bin's mean has a standard error
    of about noise_std / sqrt(167) = 0.008 (0.1) to 0.015 (0.2), and the fit pools
    60 of them, so the fit's standard errors (from its Jacobian, Fit.se) are a few
    thousandths for the share and the noise and about 0.01-0.02 for the falloff;
    they are checked to be that small, then every parameter must lie within 4 of
    them of the truth (two-sided, a false alarm about once in 16,000 per
    parameter). The fit starts from the thesis's values, not from the truth."""
    p = SimParams(**fields)
    fit = _fit(p, 10_000, 3)
    true_share = p.distance_weight / (p.distance_weight + p.orientation_weight)
    assert fit.scenes == 10_000 and fit.bins == 60
    assert fit.se["share"] < 0.01 and fit.se["noise_std"] < 0.005
    assert fit.se["distance_falloff"] < 0.05
    assert abs(fit.share - true_share) < 4 * fit.se["share"]
    assert abs(fit.values["distance_falloff"] - p.distance_falloff) < 4 * fit.se["distance_falloff"]
    assert abs(fit.values["noise_std"] - p.noise_std) < 4 * fit.se["noise_std"]
    # the scale is fixed at the thesis's sum of 5
    assert fit.values["distance_weight"] + fit.values["orientation_weight"] == pytest.approx(5.0)
    assert fit.rms < 2 * p.noise_std / np.sqrt(167)  # residuals of the size of the noise's


def test_clipped_moments_match_sampling():
    """Against 400,000 draws: the sample mean's standard error is at most
    0.25 / sqrt(4e5) = 4e-4, so 3e-3 is over 7 of them."""
    rng = np.random.default_rng(0)
    z = rng.standard_normal(400_000)
    mu = np.array([-0.2, 0.05, 0.5, 0.93, 1.3])
    m1, m2 = cal.clipped_moments(mu, 0.25)
    for i, m in enumerate(mu):
        x = np.clip(m + 0.25 * z, 0.0, 1.0)
        assert m1[i] == pytest.approx(x.mean(), abs=3e-3)
        assert m2[i] == pytest.approx((x**2).mean(), abs=3e-3)
    # no noise: the clipped value itself
    m1, m2 = cal.clipped_moments(np.array([-0.5, 0.3, 1.5]), 0.0)
    np.testing.assert_allclose(m1, [0.0, 0.3, 1.0], atol=1e-6)
    np.testing.assert_allclose(m2, [0.0, 0.09, 1.0], atol=1e-6)


class _FarBlind(Detector):
    """The formula's vectors, but no detection beyond distance 300."""

    name = "test-far-blind"

    def num_draws(self, params):
        return FormulaDetector().num_draws(params)

    def detect(self, u, state, geom, params):
        return FormulaDetector().detect(u, state, geom, params)

    def detect_observed(self, u, state, geom, params):
        probs, c = self.detect(u, state, geom, params)
        return probs, c, geom.distance < 300.0


register_detector(_FarBlind())


def test_detect_observed_default_reports_every_slot():
    p = SimParams()
    det = detector_of(p)
    scenes = cal.draw_scenes(p, 3, 0)
    state = jax.tree.map(lambda a: a[0], scenes.state)
    g = core.geometry(state, scenes.params)
    u = jnp.full((det.num_draws(scenes.params),), 0.5, jnp.float32)
    probs, c, observed = det.detect_observed(u, state, g, scenes.params)
    want_p, want_c = det.detect(u, state, g, scenes.params)
    assert observed.dtype == bool and observed.shape == c.shape and bool(observed.all())
    np.testing.assert_array_equal(probs, want_p)
    np.testing.assert_array_equal(c, want_c)


def test_scenes_and_a_detector_that_misses():
    """The scenes cover the distance range and angles, with the target in view; a
    detector's misses show in the detection rate (here 1 below 300, 0 above), and
    the confidences and the fit use the detected scenes only."""
    p = SimParams(detector="test-far-blind")
    scenes = cal.draw_scenes(p, 3000, 1)
    d_lo, d_hi = scenes.distance_range
    assert scenes.distance.min() >= d_lo - 1e-3 and scenes.distance.max() <= d_hi + 1e-3
    assert scenes.distance.max() > 0.9 * d_hi and scenes.alpha.max() > 170
    assert np.all(np.abs(scenes.bearing) <= 0.5 * p.fov)
    pos = np.asarray(scenes.state.robot_pos)
    tpos = np.asarray(scenes.state.target_pos)[:, 0]
    assert pos.min() >= p.lo - 1e-3 and pos.max() <= p.hi + 1e-3
    assert tpos.min() >= p.lo - 1e-3 and tpos.max() <= p.hi + 1e-3
    m = cal.measure(scenes, p.detector, 1)
    np.testing.assert_array_equal(m["observed"], scenes.distance < 300.0)
    be = cal.edges(scenes)
    t = cal.tables(scenes, m, be)["by_distance"]
    rate = np.array(t["detection_rate"])
    centre = 0.5 * (be[0][1:] + be[0][:-1])
    below, above = be[0][1:] < 300, be[0][:-1] > 300
    assert np.all(rate[below] == 1.0) and np.all(rate[above] == 0.0)
    assert all(v != v for v, a in zip(t["conf_mean"], above, strict=True) if a)  # NaN: none seen
    assert centre.size == 10
    fit = cal.fit_formula(scenes, m, be)
    assert fit.scenes == int((scenes.distance < 300).sum())


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """The CLI run once on the formula detector (600 scenes, a small fit)."""
    out = tmp_path_factory.mktemp("calib") / "formula"
    _register_all()
    res = CliRunner().invoke(app, ["detector", "calibrate", "--detector", "formula",
                                   "--scenes", "600", "--seed", "2", "-e", "fov=40",
                                   "--out", str(out)])
    assert res.exit_code == 0, (res.output, res.exception)
    return out, res.output


def test_the_params_file_loads_and_round_trips(calibrated):
    out, output = calibrated
    assert f"@{out / 'params.yaml'}" in output
    fields = read_params_file(str(out / "params.yaml"))
    report = json.loads((out / "calibration.json").read_text())
    want = dict(report["fit"]["values"], detector="formula", fov=40.0)
    assert fields == want
    p = SimParams().replace(**parse_options([f"@{out / 'params.yaml'}"]))
    assert all(getattr(p, k) == v for k, v in want.items())
    # later items override the file's; --world reads it too
    for items in ([f"@{out / 'params.yaml'}", "noise_std=0.05"],
                  ["noise_std=0.05", f"@{out / 'params.yaml'}"]):
        q = parse_options(items)
        assert q["noise_std"] == 0.05 and q["distance_falloff"] == want["distance_falloff"]
    other = out.parent / "other.yaml"
    other.write_text("format: reload-params\nformat_version: 1\nparams: {noise_std: 0.5}\n")
    with pytest.raises(ParamError, match="other.yaml"):
        parse_options([f"@{out / 'params.yaml'}", f"@{other}"])
    from reload.train.ppo_set import parse_world
    assert parse_world(f"@{out / 'params.yaml'}") == want
    prov = report["provenance"]
    assert (prov["detector"], prov["scenes"], prov["seed"], prov["weights"]) == (
        "formula", 600, 2, None)
    assert prov["versions"]["reload"] and "--scenes 600" in prov["command"]
    assert (out / "calibration.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the figure redraws from the JSON file alone (its NaNs written as null)
    from reload.render.calibration import calibration_figure
    again = calibration_figure(report, out.parent / "again.png")
    assert again.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_evaluation_loads_the_fit(calibrated, tmp_path):
    out, _ = calibrated
    res = CliRunner().invoke(app, ["evaluate", "-p", "handcrafted", "--episodes", "2",
                                   "--quiet", "-e", f"@{out / 'params.yaml'}",
                                   "--out", str(tmp_path / "ev")])
    assert res.exit_code == 0, (res.output, res.exception)
    summary = json.loads((tmp_path / "ev" / "handcrafted" / "summary.json").read_text())
    fields = read_params_file(str(out / "params.yaml"))
    assert all(summary["params"][k] == v for k, v in fields.items())


def test_bad_params_files_are_refused(tmp_path):
    bad = {"x.yaml": "format: reload-params\nformat_version: 1\nparams: {nosuch: 1}\n",
           "y.yaml": "format: reload-params\nformat_version: 1\nparams: {noise_std: high}\n",
           "z.yaml": "params: {noise_std: 0.1}\n", "w.yaml": "format: [unclosed\n"}
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ParamError, match=name):
            parse_options([f"@{tmp_path / name}"])
    with pytest.raises(ParamError, match="cannot read"):
        parse_options([f"@{tmp_path / 'missing.yaml'}"])


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    _register_all()
    a_file = tmp_path / "f"
    a_file.write_text("x")
    cases = {
        ("--detector", "nosuch"): "nosuch",
        ("-e", "detector=nosuch"): "nosuch",
        ("--scenes", "0"): "--scenes",
        ("--scenes", "-3"): "--scenes",
        ("--detector", "formula", "-e", "detector=learned"): "differ",
        ("--out", str(a_file)): "is a file",
        ("--out", str(a_file / "sub")): "cannot create",
        ("-e", "fov=500"): "fov",
    }
    for args, needle in cases.items():
        full = ["detector", "calibrate", "--scenes", "10", "--out", str(tmp_path / "o"), *args]
        res = CliRunner().invoke(app, full)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2, (args, res.output, res.exception)
        assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], (
            args, res.output)
    assert not (tmp_path / "o" / "params.yaml").exists()


def test_the_cli_default_is_the_modules():
    from reload.train import detector_cli

    assert detector_cli.CALIBRATE_SCENES == cal.DEFAULT_SCENES
