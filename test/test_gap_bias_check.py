"""The ``rigid_body`` fit's own bias, measured on a rerun and taken out (no ROS).

In closed loop the sensors' errors reach the command; a coarse encoder's
are neither white nor independent of the motion, and the fit of a, b, c, d
is biased by more than the spread its Jacobian gives (arm Coulomb friction
with 2048/4000-count encoders: b 1.9 % low at 5.6 sd). The diagnosis
records the experiment again on the fitted plant through sensors like the
recording's (:func:`furuta_gap.sensor_pipelines.pipeline_like`), fits it
the same way, and takes out what that fit finds beyond the plant it was
recorded on where that is known to 5 %; elsewhere it widens the sd by it
(:func:`furuta_gap.rigid_body.debiased`).

The truth plant here is :mod:`furuta_gap.truth_plant` (its own equations,
integrator and stick-slip), not the simulator the diagnosis fits.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from furuta_bringup.gap_offline import null_recorder, record_offline
from furuta_bringup.plant_config import plant_values
from furuta_gap.cases_nominal import truth_inertial
from furuta_gap.diagnose import Options, held_out, prepare, rerun_bias
from furuta_gap.candidates import BY_NAME
from furuta_gap.rigid_body import InertialError, debiased, inertial
from furuta_gap.search import EffectSearch
from furuta_gap.sensing_choice import sensor_report
from furuta_gap.sensor_pipelines import KINDS, pipeline_configs, pipeline_like

H = 0.01


def _chirp(t: float) -> float:
    """An open-loop arm command that moves both joints: 0.05 u at 0.3-3 Hz, u."""
    return 0.05 * math.sin(2.0 * math.pi * (0.3 + 0.135 * t) * t)


@pytest.mark.parametrize("kind", KINDS)
def test_the_rerun_pipeline_is_the_one_that_made_the_recording(kind):
    """From a recording's sensor report alone: the same kind, the same counts per turn,
    the filter's tau and the tracking loop's lag back to 2 %, Gaussian velocities' noise
    back to 10 % (the controller's filter of ``angles_only`` is not in the log)."""
    config = pipeline_configs(3)[kind]
    rec = record_offline(plant_values(), pipeline=config, seed=3, h=H, seconds=20.0,
                         command=_chirp)
    again, noise, description = pipeline_like(sensor_report(rec), H)
    print(f"\n{kind}: {config} -> {again}: {description}")
    assert again.kind == kind
    if kind == "gaussian":
        values = plant_values()
        assert set(noise) == {"noise.theta_dot", "noise.phi_dot"}
        for key, sigma in noise.items():
            assert sigma == pytest.approx(values[key], rel=0.1), key
        return
    assert noise == {}
    assert (again.counts_theta, again.counts_phi) == (config.counts_theta, config.counts_phi)
    if kind in ("encoder_filtered",):
        assert again.filter_tau_s == pytest.approx(config.filter_tau_s, rel=0.02)
    if kind == "encoder_lagged":
        assert again.lag_samples == pytest.approx(config.lag_samples, rel=0.02)


def _report(values: dict, sd: float) -> dict:
    nominal = inertial(plant_values())
    abcd = inertial(values)
    return {**{n: {"value": abcd[n], "sd": sd * abcd[n], "nominal": nominal[n],
                   "ratio": abcd[n] / nominal[n], "ratio_sd": sd * abcd[n] / nominal[n]}
               for n in "abcd"},
            "log_covariance": (np.eye(4) * sd * sd).tolist(), "gain": 1.0}


def test_debiasing_divides_out_the_rerun_bias_and_adds_its_variance():
    """Closed forms: value / (rerun / fitted), relative variances summed, the corrected
    nominal's a, b, c, d the debiased ones; a rerun 2 % high in b gives b 2 % lower (each
    known to 1 % and 2 %: under the 5 % line)."""
    fitted = plant_values()
    rerun_plant = {**fitted, "model.J": fitted["model.J"] + 0.02 * inertial(fitted)["b"]}
    out = debiased(_report(fitted, 0.01), _report(rerun_plant, 0.02), fitted)
    before = inertial(fitted)
    assert out["bias"]["b"] == pytest.approx(0.02, rel=1e-9)
    assert out["b"]["value"] == pytest.approx(before["b"] / 1.02, rel=1e-12)
    assert out["raw"]["b"] == {"value": before["b"], "sd": 0.01 * before["b"]}
    assert out["debiased"] == list("abcd")
    for n in "acd":
        assert out[n]["value"] == pytest.approx(before[n], rel=1e-12)
        assert out["bias"][n] == pytest.approx(0.0, abs=1e-12)
    assert out["b"]["sd"] == pytest.approx(out["b"]["value"] * math.hypot(0.01, 0.02), rel=1e-9)
    assert out["log_covariance"][1][1] == pytest.approx(0.01 ** 2 + 0.02 ** 2, rel=1e-12)
    assert inertial({**fitted, **out["corrected"]}) == pytest.approx(
        {n: out[n]["value"] for n in "abcd"}, rel=1e-9)


def test_a_bias_known_worse_than_five_percent_widens_the_sd_and_moves_nothing():
    """a, c, d known to 8 % and rerun to 6 % (10 % together): kept, their sd the fit's and
    the bias's together; b known to 1 % and 2 % is corrected."""
    fitted = plant_values()
    report = _report(fitted, 0.08)
    report["b"] = _report(fitted, 0.01)["b"]
    rerun = _report(fitted, 0.06)
    rerun["b"] = _report(fitted, 0.02)["b"]
    for n in "abcd":
        rerun[n] = {**rerun[n], "value": rerun[n]["value"] * 1.2}
    out = debiased(report, rerun, fitted)
    before = inertial(fitted)
    assert out["debiased"] == ["b"]
    assert out["b"]["value"] == pytest.approx(before["b"] / 1.2, rel=1e-12)
    for n in "acd":
        assert out[n]["value"] == before[n]
        assert out[n]["sd"] == pytest.approx(before[n] * math.hypot(0.08, math.log(1.2)),
                                             rel=1e-12)
        assert out["bias"][n] == pytest.approx(0.2, rel=1e-12)


def test_a_bias_that_leaves_no_positive_masses_is_refused():
    """Debiased a, b, c, d that need a negative inertia raise InertialError, naming them."""
    fitted = plant_values()
    report = _report(fitted, 0.01)
    rerun = {**report, "a": {**report["a"], "value": 10.0 * report["a"]["value"]}}
    with pytest.raises(InertialError, match="Jp"):
        debiased(report, rerun, fitted)


@pytest.fixture(scope="module")
def coarse_encoder_fit():
    """Arm Coulomb friction and Jp x1.15 on the truth plant, identify, 2048/4000-count
    encoders with a 1.1 ms filtered difference (pipeline seed 1): the fit of
    coulomb_arm+rigid_body, its report, the truth's a, b, c, d, and the rerun's report."""
    truth = {**plant_values(), "model.Jp": 1.15 * plant_values()["model.Jp"],
             "arm_friction.coulomb": 0.03}
    nominal = plant_values()
    rec = record_offline(truth, pipeline=pipeline_configs(1)["encoder_filtered"], seed=1, h=H,
                         scenario="identify")
    options = Options()
    prep = prepare(rec, nominal, options=options)
    test = held_out(rec.t[prep.ctx.k], options.block_s, options.holdout_every)
    search = EffectSearch(prep.nominal, prep.ctx, prep.residual, prep.weight, test,
                          lambda _: None)
    candidates = [BY_NAME["coulomb_arm"], BY_NAME["rigid_body"]]
    scored = search.refine(search.sim_score(search.fit(candidates)))
    report = search.inertial(scored.fit)
    rerun = rerun_bias(scored.fit, prep.nominal, prep.sensors,
                       null_recorder(scenario="identify", h=H), options=options)
    return scored.fit, report, truth_inertial(truth), rerun


@pytest.mark.slow
def test_a_coarse_encoders_bias_is_taken_out(coarse_encoder_fit):
    """As fitted, b is off by more than 3 sd; its bias, known to well under 5 %, is taken
    out and b lands within 3 sd of the truth's. a, c, d (known to about 9 % only) keep their
    values, their sd widened by the bias the rerun showed; none ends further off in sd."""
    fit, report, truth, rerun = coarse_encoder_fit
    out = debiased(report, rerun, fit.values)

    def z(r: dict, n: str) -> float:
        return (r[n]["value"] - truth[n]) / r[n]["sd"]

    print("\n" + "; ".join(f"{n}: as fitted {z(report, n):+.1f} sd, after {z(out, n):+.1f} sd"
                           f" (bias {100 * out['bias'][n]:+.2f} %)" for n in "abcd"))
    assert abs(z(report, "b")) > 3.0
    assert out["debiased"] == ["b"]
    assert abs(z(out, "b")) <= 3.0
    assert abs(out["b"]["value"] - truth["b"]) < abs(report["b"]["value"] - truth["b"])
    for n in "acd":
        assert out[n]["value"] == report[n]["value"] and out[n]["sd"] > report[n]["sd"]
    assert all(abs(z(out, n)) < abs(z(report, n)) for n in "abcd")
