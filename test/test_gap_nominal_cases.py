"""The validation's cases with the nominal itself off, and those outside the library.

Checked without running a diagnosis: the ``nominal`` family changes each
of M, J, Jp and l by 10-20 % both ways, alone and (a few) with a library
effect at its cases.py magnitude, and states every physical parameter; the
truth's a, b, c, d come out of the formulas (a case worked by hand, and the
project's model agrees); each parameter moves the combinations it should.
The ``outside`` family's parameters are the truth plant's own (not the
plant table's) and reach it; the backlash case's truth plant shows its
dead band where no library effect at its validation magnitude does (the
arm coasting after a reversal of a large command). The families and the
defensive reading of the diagnosis's a, b, c, d in the validation rows.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from furuta_bringup.gap_validate import (FAMILIES, _inertial_check, _row, _truth_split,
                                         family_cases)
from furuta_bringup.plant_config import plant_values
from furuta_gap.candidates import UNEXPLAINED
from furuta_gap.cases import EFFECT_VALUES, cases
from furuta_gap.cases_nominal import (CHANGED, COMBINED, NEW_EFFECTS, OUTSIDE_VALUES, PHYSICAL,
                                      RIGID_BODY, case_label, nominal_cases, outside_cases,
                                      physical, truth_inertial)
from furuta_gap.errors import GapError
from furuta_gap.truth_plant import EXTRA_KEYS, TruthPlant
from furuta_sim.plant_params import PLANT_TABLE

TABLE = {s.name for s in PLANT_TABLE.specs}
BASE = physical()


def _changes(case) -> dict:
    """The physical parameters a case changes, with their factors."""
    return {k: case.truth[k] / BASE[k] for k in PHYSICAL if case.truth[k] != BASE[k]}


def test_nominal_family_is_each_parameter_10_to_20_percent_off_both_ways():
    family = nominal_cases()
    alone = [c for c in family if c.effect == RIGID_BODY]
    combined = [c for c in family if c.effect != RIGID_BODY]
    signs = set()
    for case in family:
        assert set(PHYSICAL) <= set(case.truth)            # the truth's physics stated
        assert case.nominal == {}
        changed = _changes(case)
        assert len(changed) == 1, changed
        (key, factor), = changed.items()
        assert key in CHANGED and 0.1 - 1e-12 <= abs(factor - 1.0) <= 0.2 + 1e-12
        assert case_label(case).endswith(f"{key}x{factor:.3g}")
        if case in alone:
            signs.add((key, factor > 1.0))
            assert set(case.truth) == set(PHYSICAL)
    assert signs == {(k, s) for k in CHANGED for s in (False, True)}
    assert len({case_label(c) for c in family}) == len(family)     # names of their own
    assert len(combined) == len(COMBINED) >= 3
    for case, (key, _, effect) in zip(combined, COMBINED):
        assert set(case.effect.split("+")) == {RIGID_BODY, effect}
        assert {k: case.truth[k] for k in EFFECT_VALUES[effect]} == EFFECT_VALUES[effect]
        assert list(_changes(case)) == [key]
    # every truth plant is a valid plant table entry
    for case in family:
        plant_values(overrides=dict(case.truth))


def test_truth_inertial_of_a_hand_worked_case():
    """M x 1.15 = 0.0115 kg, l 0.413 m, r 0.235 m, m 0.02 kg, J 0.05, Jp 0.0009 kg m^2:

    a = 0.0009 + 0.0115 * 0.413^2          = 0.0028615435 kg m^2
    b = 0.05 + (0.0115 + 0.02) * 0.235^2   = 0.0517395875 kg m^2
    c = 0.0115 * 0.235 * 0.413             = 0.0011161325 kg m^2
    d = 0.413 * 9.81 * (0.0115 + 0.01)     = 0.087107895 N m
    """
    case = next(c for c in nominal_cases() if case_label(c) == "rigid_body:model.Mx1.15")
    got = truth_inertial(case.truth)
    want = {"a": 0.0028615435, "b": 0.0517395875, "c": 0.0011161325, "d": 0.087107895}
    for name in "abcd":
        assert got[name] == pytest.approx(want[name], rel=1e-12), name
    # the project's model (written separately) agrees on every case
    from furuta_sim.plant_params import pendulum_from_values
    for c in nominal_cases() + outside_cases():
        p = pendulum_from_values(plant_values(overrides=_truth_split(dict(c.truth))[0]))
        mine = truth_inertial(c.truth)
        assert [mine[n] for n in "abcd"] == pytest.approx([p.a, p.b, p.c, p.d], rel=1e-12)


@pytest.mark.parametrize("key, moved", [("model.l", "acd"), ("model.M", "abcd"),
                                        ("model.J", "b"), ("model.Jp", "a")])
def test_each_parameter_moves_the_combinations_it_enters(key, moved):
    nominal = truth_inertial(BASE)
    for case in nominal_cases():
        if case.effect == RIGID_BODY and list(_changes(case)) == [key]:
            got = truth_inertial(case.truth)
            assert {n for n in "abcd" if abs(got[n] / nominal[n] - 1.0) > 1e-12} == set(moved)


def test_outside_cases_use_the_truth_plants_own_parameters():
    family = outside_cases()
    assert [c.effect for c in family] == [UNEXPLAINED] * len(OUTSIDE_VALUES) and family
    for case in family:
        table, own = _truth_split(dict(case.truth))
        assert own and set(own) <= set(EXTRA_KEYS) and not set(own) & TABLE
        assert all(k in TABLE for k in table)
        assert truth_inertial(case.truth) == truth_inertial(BASE)   # the nominal's a, b, c, d
        plant_values(overrides=table)


def test_families():
    assert FAMILIES[0] == "cases"
    assert family_cases() == cases()
    assert family_cases("nominal") == nominal_cases()
    assert family_cases("outside") == outside_cases()
    present = [e for e in NEW_EFFECTS if e in EFFECT_VALUES]
    if present:
        assert [c.effect for c in family_cases("effects")] == present
    else:
        with pytest.raises(GapError, match="EFFECT_VALUES"):
            family_cases("effects")
    with pytest.raises(GapError, match="family"):
        family_cases("bogus")


# --------------------------------------------- backlash is not a library effect
def _coasting_samples(plant: TruthPlant, u0: float = 0.1, period_s: float = 0.4) -> int:
    """Samples with the command at +-u0 and the arm moving without being driven.

    A square wave of +-u0 from rest; "without being driven": the arm's
    acceleration below a twentieth of what u0 alone gives it.
    """
    half = int(round(period_s / 2 / plant.h))
    commands = np.tile(np.r_[np.full(half, u0), np.full(half, -u0)], 3)
    out = plant.run(commands)
    acc = np.abs(np.diff(out[:, 3])) / plant.h
    moving = np.abs(out[1:, 3]) > 0.05
    return int(np.sum((acc < 0.05 * plant.g * u0 / plant.B) & moving))


def test_backlash_dead_band_shows_where_no_library_effect_does():
    h = 0.002
    defaults = plant_values()
    backlash = next(c for c in outside_cases() if case_label(c) == "unexplained:backlash")
    table, own = _truth_split(dict(backlash.truth))
    coast = _coasting_samples(TruthPlant({**plant_values(overrides=table), **own}, h=h, seed=0))
    assert coast >= 10, coast          # some 5 samples (10 ms) after each reversal
    for name, values in EFFECT_VALUES.items():
        table, own = _truth_split(dict(values))
        plant = TruthPlant({**plant_values(overrides=table), **own}, h=h, seed=0)
        # a few samples where a lagged input (motor_lag: its 7 ms to pass through
        # zero) or a stop's force passes zero, a fifth of the backlash's at most
        assert _coasting_samples(plant) <= coast // 5, name
    assert _coasting_samples(TruthPlant(defaults, h=h, seed=0)) == 0


# ------------------------------------------------ the validation row's a, b, c, d
def _diagnosis(verdict: str, report=None) -> SimpleNamespace:
    row = {"name": verdict, "parameters": {"model.M": 0.0115}, "heldout_reduction": 0.9,
           "accepted": True}
    if report is not None:
        row[RIGID_BODY] = report
    return SimpleNamespace(augmented={}, result={"verdict": verdict, "effects": [row],
                                                 "gap": {"significance_sigma": 30.0},
                                                 "floor_check": {"below_floor": []}})


def test_rows_check_the_fitted_inertial_parameters_defensively():
    case = next(c for c in nominal_cases() if case_label(c) == "rigid_body:model.Mx1.15")
    truth = truth_inertial(case.truth)
    near = {n: {"value": truth[n] * 1.001, "sd": truth[n] * 0.01, "nominal": 1.0}
            for n in "abcd"}
    row = _row(case, 1, _diagnosis(RIGID_BODY, near))
    assert row["correct"] and row["case"] == "rigid_body:model.Mx1.15"
    assert row["inertial"]["all_within_3sd"] is True
    assert row["inertial"]["truth"] == truth
    far = {**near, "c": {"value": truth["c"] * 1.2, "sd": truth["c"] * 0.01}}
    check = _inertial_check(case, _diagnosis(RIGID_BODY, far).result, RIGID_BODY)
    assert check["within_3sd"] == {"a": True, "b": True, "c": False, "d": True}
    assert check["all_within_3sd"] is False
    # before the diagnosis reports them: recorded as unknown, not an error
    missing = _row(case, 1, _diagnosis(RIGID_BODY))["inertial"]
    assert missing["all_within_3sd"] is None and missing["fitted"]["a"]["value"] is None
    partial = {**near, "d": {"value": "x", "sd": None}}
    assert _inertial_check(case, _diagnosis(RIGID_BODY, partial).result,
                           RIGID_BODY)["all_within_3sd"] is None
    # a debiased report: the fit's own value and sd and the bias kept beside
    debiased = {**near, "raw": {n: {"value": truth[n] * 1.05, "sd": truth[n] * 0.005}
                                for n in "abcd"}, "bias": {n: 0.049 for n in "abcd"}}
    check = _inertial_check(case, _diagnosis(RIGID_BODY, debiased).result, RIGID_BODY)
    assert check["all_within_3sd"] is True
    assert check["raw"]["b"] == {"value": truth["b"] * 1.05, "sd": truth["b"] * 0.005}
    assert check["bias"] == {n: 0.049 for n in "abcd"}
    assert "raw" not in _inertial_check(case, _diagnosis(RIGID_BODY, near).result, RIGID_BODY)
    # no rigid_body in the verdict, or a case without one: nothing to check
    assert _row(case, 1, _diagnosis("input_gain"))["inertial"] is None
    assert not _row(case, 1, _diagnosis("input_gain"))["correct"]
    plain = cases()[0]
    assert _row(plain, 1, _diagnosis(plain.effect, near))["inertial"] is None
    # a combination is right in either order
    combined = next(c for c in nominal_cases() if "coulomb_arm" in c.effect)
    for verdict in ("coulomb_arm+rigid_body", "rigid_body+coulomb_arm"):
        assert _row(combined, 1, _diagnosis(verdict, near))["correct"]


def test_record_offline_hands_the_truth_plants_own_parameters_over():
    """The backlash case's truth plant runs the gap scenario (and is caught and balanced);
    a plant table key given as truth-only is refused."""
    from furuta_bringup.gap_offline import record_offline
    from furuta_gap.sensor_pipelines import PipelineConfig
    backlash = next(c for c in outside_cases() if case_label(c) == "unexplained:backlash")
    table, own = _truth_split(dict(backlash.truth))
    rec = record_offline(table, truth_only=own, pipeline=PipelineConfig("gaussian"), seed=2,
                         seconds=8.0)
    rigid = record_offline(table, pipeline=PipelineConfig("gaussian"), seed=2, seconds=8.0)
    assert np.all(rec.mode[rec.t >= 6.0] == 1) and np.abs(rec.x[rec.t >= 6.0, 0]).max() < 0.2
    assert not np.array_equal(rec.x, rigid.x)
    with pytest.raises(ValueError, match="model.J"):
        record_offline({}, truth_only={"model.J": 0.04}, pipeline=PipelineConfig("gaussian"),
                       seed=2, seconds=0.1)
