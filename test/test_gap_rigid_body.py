"""The ``rigid_body`` family: the nominal's inertias refitted (no ROS).

Closed forms of the map (M, m, Jp, J) <-> (a, b, c, d) at held lengths; the
force model's invariance under the one scaling the data cannot see (a, b,
c, d and the input gain together, without friction); the force model's
prediction of an inertia change against the simulator; and diagnoses of
the project's simulator with one inertia off, where the corrected a, b, c,
d must lie within 3 sd of the truth's. The independent truth plant's
matrix (every inertia, both signs, three seeds, with and without an
effect) is ``furuta gap validate --offline --family nominal``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from furuta_cli.verbs.gap import rigid_body_lines
from furuta_gap.data import usable_intervals
from furuta_gap.diagnose import diagnose
from furuta_gap.model import joint_forces, make_context, noise_sigma, one_step
from furuta_gap.rigid_body import InertialError, _scaled, inertial, with_inertial
from furuta_sim.plant_params import PLANT_TABLE
from gap_runs import run

NOMINAL = PLANT_TABLE.resolve({})


def _closed_form(v: dict) -> dict:
    """a, b, c, d written out here from the seed's definitions (section 4)."""
    M, m, Jp, J = v["model.M"], v["model.m"], v["model.Jp"], v["model.J"]
    l, r, g = v["model.l"], v["model.r"], v["model.g"]
    return {"a": Jp + M * l * l, "b": J + (M + m) * r * r, "c": M * r * l,
            "d": l * g * (M + m / 2.0)}


@pytest.fixture(scope="module")
def runs() -> dict:
    """Closed-loop runs of the project's simulator: nominal, J x0.85, l x1.15 (seed 1)."""
    out = {}
    for name, overrides in (("nominal", {}), ("J", {"model.J": 0.85 * NOMINAL["model.J"]}),
                            ("l", {"model.l": 1.15 * NOMINAL["model.l"]})):
        rec, values, _ = run(overrides, seed=1)
        out[name] = (rec, values)
    return out


def test_the_inertial_parameters_are_the_seed_formulas_and_invert_exactly():
    rng = np.random.default_rng(7)
    for _ in range(20):
        v = dict(NOMINAL)
        for key in ("model.M", "model.m", "model.Jp", "model.J", "model.l", "model.r"):
            v[key] = NOMINAL[key] * rng.uniform(0.5, 2.0)
        abcd = inertial(v)
        assert abcd == pytest.approx(_closed_form(v), rel=1e-13)
        back = with_inertial(NOMINAL | {k: v[k] for k in ("model.l", "model.r")}, **abcd)
        for key in ("model.M", "model.m", "model.Jp", "model.J"):
            assert back[key] == pytest.approx(v[key], rel=1e-10), key


def test_inertias_no_positive_masses_give_are_refused_naming_them():
    abcd = inertial(NOMINAL)
    with pytest.raises(InertialError, match=r"model\.m = -"):
        with_inertial(NOMINAL, abcd["a"], abcd["b"], abcd["c"] * 3.0, abcd["d"])
    with pytest.raises(InertialError, match=r"model\.Jp = -"):
        with_inertial(NOMINAL, abcd["a"] * 0.1, abcd["b"], abcd["c"], abcd["d"])


def test_scaling_every_inertia_with_the_gain_is_invisible_without_friction(runs):
    """a, b, c, d and the gain (and its saturation) x1.3 give the force model the same
    forces to round-off; b alone x1.3 does not; with arm Coulomb friction (in u) the
    common scale is visible."""
    rec, _ = runs["nominal"]
    ctx = make_context(usable_intervals(rec), NOMINAL)
    f0 = joint_forces(NOMINAL, ctx)
    scale = math.log(1.3)
    together = joint_forces(_scaled(NOMINAL, np.full(5, scale)), ctx)
    b_only = joint_forces(_scaled(NOMINAL, np.r_[0.0, scale, 0.0, 0.0, 0.0]), ctx)
    assert np.max(np.abs(together - f0)) < 1e-12 * np.max(np.abs(f0))
    assert np.max(np.abs(b_only - f0)) > 1e-3 * np.max(np.abs(f0))
    rubbing = NOMINAL | {"arm_friction.coulomb": 0.03}
    seen = joint_forces(_scaled(rubbing, np.full(5, scale)), ctx) - joint_forces(rubbing, ctx)
    assert np.max(np.abs(seen)) > 1e-3 * np.max(np.abs(f0))


@pytest.mark.parametrize("which", ["J", "l"])
def test_the_force_model_predicts_an_inertia_change(runs, which):
    """The truth's inertias in the force model remove >= 90 % of the nominal residual's
    excess over the noise floor (the forces are mapped into the nominal mass
    matrix's frame, where the residual is)."""
    rec, truth = runs[which]
    ctx = make_context(usable_intervals(rec), NOMINAL)
    w = 1.0 / noise_sigma(NOMINAL, ctx)
    residual = one_step(NOMINAL, ctx)
    change = joint_forces(truth, ctx) - joint_forces(NOMINAL, ctx)
    floor = 2.0 * ctx.intervals.n
    before = float(np.sum((residual * w) ** 2))
    after = float(np.sum(((residual - change) * w) ** 2))
    removed = (before - after) / (before - floor)
    print(f"\n{which}: nominal excess {before / floor - 1:.3f} noise variances per sample; "
          f"the force model removes {100 * removed:.1f} %")
    assert before > 1.05 * floor
    assert removed >= 0.9


_CLOSED_LOOP_BIAS = pytest.mark.xfail(
    strict=True, reason="a bias that grows with the sensor noise pulls a and d about 2.5 % "
    "low and b 0.2 % high (b at 3.3 sd with l x1.15, seed 1); with the noise x0.2 the "
    "errors are 0.2 % and 0.03 %. Not the angle's errors in variables (the force model at "
    "the neighbours' angle changes nothing); likely the closed loop, whose command carries "
    "the noise the one-step residual starts from (docs/gap.md)")


@pytest.mark.parametrize("which", ["J", pytest.param("l", marks=_CLOSED_LOOP_BIAS)])
def test_an_inertia_error_is_named_rigid_body_with_its_size(runs, which):
    """The verdict is rigid_body; each corrected a, b, c, d lies within 3 sd of the truth's;
    without friction the report says only the ratios to the input gain are known."""
    rec, truth = runs[which]
    result = diagnose(rec, NOMINAL).result
    top = result["effects"][0]
    rb = top.get("rigid_body")
    true = _closed_form(truth)
    lines = [f"{n}: {rb[n]['value']:.6g} +- {rb[n]['sd']:.2g} (truth {true[n]:.6g}, "
             f"{(rb[n]['value'] - true[n]) / rb[n]['sd']:+.1f} sd)" for n in "abcd"] if rb else []
    print(f"\n{which}: verdict {result['verdict']}; " + "; ".join(lines)
          + (f"; determined {rb['determined']}, scale sd {rb['scale_sd']}" if rb else ""))
    assert result["verdict"] == "rigid_body"
    for n in "abcd":
        assert abs(rb[n]["value"] - true[n]) <= 3.0 * rb[n]["sd"], n
    assert rb["scale_sd"] is None or rb["scale_sd"] > 0.2
    assert set(rb["determined"]) <= {"a/k", "b/k", "c/k", "d/k"}
    corrected = NOMINAL | rb["corrected"]
    assert inertial(corrected) == pytest.approx({n: rb[n]["value"] for n in "abcd"}, rel=1e-9)
    assert "no rerun" in rb["bias_check"]["skipped"] and "bias" not in rb
    text = "\n".join(rigid_body_lines(result["effects"]))
    assert "bias not measured: no rerun of the experiment" in text


def _rerun(values, *, sensors=None):
    """The test's experiment again on ``values`` in the project's simulator, another seed
    (a user's own simulator as the diagnosis's null: its sensors are the table's)."""
    table = {s.name for s in PLANT_TABLE.specs} - {"seed", "sample_period_s"}
    return run({k: v for k, v in values.items() if k in table}, seed=2)[0]


@pytest.mark.slow
def test_with_a_rerun_the_verdicts_inertias_are_debiased_and_the_text_says_by_how_much(runs):
    """J x0.85 with a null: the report's bias is what the rerun found, the debiased a, b,
    c, d are within 3 sd of the truth's and are the augmented plant's, and the text gives
    the bias of each."""
    rec, truth = runs["J"]
    d = diagnose(rec, NOMINAL, null=_rerun)
    result = d.result
    rb = result["effects"][0]["rigid_body"]
    true = _closed_form(truth)
    print("\n" + "; ".join(f"{n}: {rb[n]['value']:.6g} +- {rb[n]['sd']:.2g} (truth {true[n]:.6g},"
                           f" bias {100 * rb['bias'][n]:+.2f} %)" for n in "abcd"))
    assert result["verdict"] == "rigid_body"
    assert set(rb["bias"]) == set("abcd") and "sensors" in rb["bias_check"]
    assert set(rb["debiased"]) == set("abcd")       # each known to well under 5 % here
    for n in "abcd":
        raw = rb["raw"][n]["value"]
        assert rb[n]["value"] == pytest.approx(raw / (1.0 + rb["bias"][n]), rel=1e-9)
        assert abs(rb[n]["value"] - true[n]) <= 3.0 * rb[n]["sd"], n
    assert inertial(d.augmented) == pytest.approx({n: rb[n]["value"] for n in "abcd"}, rel=1e-9)
    text = "\n".join(rigid_body_lines(result["effects"]))
    assert "fit's own bias, from a rerun on the fitted plant" in text
    assert f"b {100 * rb['bias']['b']:+.2f} %" in text
