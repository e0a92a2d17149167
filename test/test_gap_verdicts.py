"""Honest verdicts: unexplained, ambiguous, the bound flag, the floor from the data.

Each verdict kind is produced by a recording made for it (offline closed
loop on the project's simulated plant at the ``gap`` scenario's 10 ms):

* ``unexplained``: the arm encoder is mounted off centre (the logged arm
  angle is phi + 0.05 sin phi, and its velocity that angle's), an effect
  outside the library;
* ``ambiguous``: the amplifier saturates at 0.1 u, just below what the
  swing-up asks for, so a saturation, a lower gain and a dead zone remove
  the same force on these data;
* the bound flag: the input arrives 12 samples late, beyond the delays
  searched (0 to 6): the fitted delay sits on 6 and is never the verdict;
* the floor: the nominal file's noise levels scaled by 0.5 and 2 change
  nothing, because the floor is measured from the data.
"""
import numpy as np
import pytest

from furuta_gap.candidates import AMBIGUOUS, NONE, UNEXPLAINED
from furuta_gap.data import DELAY_HISTORY, Recording
from furuta_gap.diagnose import diagnose, held_out
from furuta_gap.sensor_pipelines import NOISE_KEYS
from furuta_sim.plant_params import PLANT_TABLE
from gap_runs import run

H = 0.01


def _record(truth: dict, seed: int = 1) -> Recording:
    """The ``gap`` excitation offline at H on the project's simulator with ``truth``."""
    return run(truth, seed=seed, h=H)[0]


def _nominal(**changes) -> dict:
    return PLANT_TABLE.resolve(changes)


@pytest.fixture(scope="module")
def eccentric():
    rec = _record({})
    x = rec.x.copy()
    phi = x[:, 2].copy()
    x[:, 2] = phi + 0.05 * np.sin(phi)
    x[:, 3] = x[:, 3] * (1.0 + 0.05 * np.cos(phi))      # the velocity of that angle
    return Recording(rec.t, x, rec.u, rec.mode)


def test_an_effect_outside_the_library_is_unexplained_with_where_it_lies(eccentric):
    d = diagnose(eccentric, _nominal())
    r = d.result
    assert r["gap"]["significant"]
    assert r["verdict"] == UNEXPLAINED, [(e["name"], e["heldout_reduction"]) for e in r["effects"]]
    assert d.augmented is None
    assert r["unexplained"]["channel"] in ("pendulum", "arm")
    assert {"arm_angle", "mode"} <= set(r["unexplained"])


def test_the_null_does_not_name_an_outside_effect_rigid_body(eccentric):
    # rigid_body leads input_gain here by about 7 sigma, inside the constant
    # tie; the null (the gap scenario again on input_gain's fitted plant)
    # must find that lead in noise too, not make it a cause.
    from furuta_bringup.gap_offline import null_recorder
    d = diagnose(eccentric, _nominal(), null=null_recorder(scenario="gap", h=H))
    r = d.result
    assert "rigid_body" not in r["verdict"], r.get("broad_null")
    # Measured: a lead of 6.8 sigma against 5.4 on the null, so the simpler
    # input_gain stays (and, at 72 % of the gap, is no verdict either).
    null = r["broad_null"]
    assert (null["broad"], null["simpler"], null["outcome"]) == ("rigid_body", "input_gain",
                                                                 "simpler")
    assert null["lead_sigma"] - null["null_lead_sigma"] <= 2.0


def test_a_tie_of_equally_simple_effects_is_ambiguous_with_an_experiment():
    d = diagnose(_record({"actuator.limit": 0.1}), _nominal())
    r = d.result
    assert r["verdict"].startswith(AMBIGUOUS), r["verdict"]
    names = r["verdict"][len(AMBIGUOUS):].split("|")
    assert len(names) >= 2 and "input_limit" in names
    assert r["tie"]["ambiguous"] and r["tie"]["effects"] == names
    assert "command" in r["tie"]["experiment"]


def test_a_parameter_on_its_bound_is_flagged_and_never_the_verdict():
    d = diagnose(_record({"actuator.delay_samples": 12}), _nominal())
    r = d.result
    delay = next(e for e in r["effects"] if e["name"] == "input_delay")
    assert delay["parameters"]["actuator.delay_samples"] == DELAY_HISTORY
    assert delay["at_bound"] and "actuator.delay_samples" in delay["at_bound"][0]
    assert "input_delay" not in r["verdict"].replace("|", "+").replace(":", "+").split("+")
    if delay["scored_by"] == "simulator":        # verified: its reason is given
        assert any("bound" in why for why in delay["not_taken_because"])


def test_the_nominal_files_noise_levels_do_not_change_verdict_or_values():
    rec = _record({"arm_friction.coulomb": 0.03})
    results = []
    for scale in (0.5, 1.0, 2.0):
        nominal = _nominal()
        for key in NOISE_KEYS:
            nominal[key] *= scale
        results.append(diagnose(rec, nominal).result)
    verdicts = {r["verdict"] for r in results}
    assert verdicts == {"coulomb_arm"}
    values = [r["effects"][0]["parameters"]["arm_friction.coulomb"] for r in results]
    assert values[0] == values[1] == values[2]
    floors = [r["data"]["velocity"]["floor"]["sensor_sigma"] for r in results]
    assert floors[0] == floors[1] == floors[2]


def test_nominal_data_get_none_and_no_reduction_figure():
    r = diagnose(_record({}, seed=2), _nominal()).result
    assert r["verdict"] == NONE
    assert not r["gap"]["significant"]
    assert all(e["heldout_reduction"] is None for e in r["effects"])


def _noisy_off_the_floor(truth: dict, held_out_scale: float, other_scale: float) -> Recording:
    """A run recorded without noise, then given the nominal's Gaussian noise times
    ``held_out_scale`` on the held-out blocks and ``other_scale`` elsewhere."""
    quiet = {k: 0.0 for k in NOISE_KEYS}
    rec = _record({**truth, **quiet})
    sigma = np.array([_nominal()[k] for k in NOISE_KEYS])
    scale = np.where(held_out(rec.t, 1.0, 3), held_out_scale, other_scale)[:, None]
    x = rec.x + np.random.default_rng(5).standard_normal(rec.x.shape) * sigma * scale
    return Recording(rec.t, x, rec.u, rec.mode)


def test_a_fit_that_leaves_less_than_the_floor_gets_no_name():
    """The quick version of the backlash case below: the held-out rows carry a third
    of the noise the floor was measured with, so input_gain's fit (the truth's
    effect) leaves several sigma less than the floor. The floor is then no measure
    of the gap and of a share of it: ``unexplained``, saying so. The same noise on a
    nominal plant removes nothing and stays ``none``; with even noise the
    verdict is input_gain."""
    r = diagnose(_noisy_off_the_floor({"actuator.gain": 1.1}, 0.3, 1.6), _nominal()).result
    assert r["verdict"] == UNEXPLAINED, r["floor_check"]
    assert "input_gain" in r["floor_check"]["below_floor"]
    assert r["floor_check"]["left_sigma"]["input_gain"] < -r["floor_check"]["slack_sigma"]
    assert r["unexplained"]["because"].startswith("the floor is not noise alone")
    even = diagnose(_noisy_off_the_floor({"actuator.gain": 1.1}, 1.0, 1.0), _nominal()).result
    assert even["verdict"] == "input_gain" and not even["floor_check"]["below_floor"]
    nominal = diagnose(_noisy_off_the_floor({}, 0.3, 1.6), _nominal()).result
    assert nominal["verdict"] == NONE, nominal["floor_check"]
    assert nominal["gap"]["significance_sigma"] < -5.0


@pytest.mark.slow
def test_backlash_that_the_floor_takes_for_noise_is_unexplained_not_motor_lag():
    """The outside family's one confident wrong name (2026-12-21): backlash on the
    independent truth plant, Gaussian sensors, seed 3, the ``identify`` scenario. The
    whole held-out gap measured 0.5 sigma, yet motor_lag gained 24 sigma in its own
    direction and was named. On top of it input_gain+motor_lag gained 54 sigma more, and
    was refused for worsening the open-loop prediction: motor_lag explains 17 % of what
    the library sees (gains squared), so it is no name. Where it lies: the arm within
    0.01 rad of zero, the backlash's dead band."""
    from furuta_bringup.gap_validate import validate_offline
    r = validate_offline([3], ["gaussian"], family="outside", scenario="identify",
                         only=["unexplained:backlash"], workers=1)
    (row,) = r["cases"]
    assert row["verdict"] == UNEXPLAINED, row
    assert "of what the library sees" in row["unexplained_because"], row


def test_a_floor_error_names_nothing_only_where_it_can_move_a_share():
    """check_floor: a significant single 3.8 sd under the floor flags it under a gap of
    8.8 sigma (the error is 30 % of the corrected gap), not under 5700 sigma (0.07 %);
    a single that removes nothing significant is never flagged."""
    from types import SimpleNamespace
    from furuta_gap.diagnose import Options, check_floor
    n_test, sd = 100, 20.0
    z_nom = 3.0 * np.random.default_rng(3).standard_normal((n_test, 2))
    deep = SimpleNamespace(total=2.0 * n_test - 3.8 * sd, weighted=0.3 * z_nom)
    idle = SimpleNamespace(total=2.0 * n_test - 3.8 * sd, weighted=z_nom.copy())
    verified = {"input_gain": deep, "viscous_pendulum": idle}
    small = check_floor(verified, z_nom, n_test, sd, 8.8, Options())
    assert small["below_floor"] == ["input_gain"]
    assert small["left_sigma"]["input_gain"] == pytest.approx(-3.8)
    large = check_floor(verified, z_nom, n_test, sd, 5700.0, Options())
    assert large["below_floor"] == []
    # The line is min_explained's: under 50 sigma 3.8 sd matters where a verdict needs 95 %.
    assert check_floor(verified, z_nom, n_test, sd, 50.0, Options(min_explained=0.95)
                       )["below_floor"] == ["input_gain"]
    assert check_floor(verified, z_nom, n_test, sd, 50.0, Options())["below_floor"] == []
