"""When rigid_body counts as evidence: furuta_gap.broad (no ROS)."""
import pytest

from furuta_gap import broad


def _report(**ratios):
    """A rigid_body report: ratio and ratio_sd of a, b, c, d (1 +- 1 % unless given)."""
    out = {}
    for name in "abcd":
        ratio, sd = ratios.get(name, (1.0, 0.01))
        out[name] = {"ratio": ratio, "ratio_sd": sd}
    return out


def test_a_gain_under_the_noise_level_is_refused():
    why = broad.refusal(7.7, _report(b=(0.85, 0.001)), min_sigma=10.0, min_change=0.03)
    assert why and why.startswith("7.7 sigma")


def test_a_material_change_of_one_inertia_is_evidence():
    assert broad.refusal(25.0, _report(b=(0.855, 0.001)), min_sigma=10.0,
                         min_change=0.03) is None


def test_a_small_change_is_no_cause():
    # The noise-driven fits: a, c, d about 2 % off at 1.5 sd.
    report = _report(a=(0.979, 0.014), c=(1.019, 0.014), d=(0.979, 0.014))
    why = broad.refusal(25.0, report, min_sigma=10.0, min_change=0.03)
    assert why and "materially" in why


def test_a_large_change_within_its_spread_is_no_cause():
    # 5 % off but at 2 sd: not a change the data show.
    report = _report(a=(0.95, 0.025))
    assert broad.largest_change(report) == ("", 0.0)
    assert broad.refusal(25.0, report, min_sigma=10.0, min_change=0.03)


def _with_covariance(report, sd_log, correlation):
    """``report`` with a log covariance: each sd_log, every pair correlated alike."""
    report["log_covariance"] = [[sd_log ** 2 * (1.0 if i == j else correlation)
                                 for j in range(4)] for i in range(4)]
    return report


def test_a_ratio_the_data_fix_is_a_material_change():
    # Jp x1.15 on identify: a 1.051 +- 0.023 alone (2.2 sd), d 1.000 +- 0.022,
    # but a and d move together, so a/d is known far better than either.
    report = _with_covariance(_report(a=(1.051, 0.023), c=(1.0, 0.022), d=(1.0, 0.022)),
                              0.022, 0.99)
    name, change = broad.largest_change(report)
    assert name in ("a/b", "a/c", "a/d") and abs(change - 0.051) < 1e-9
    # A ratio counts once the null shows the fit is more than the noise's.
    assert broad.refusal(41.0, report, min_sigma=10.0, min_change=0.03,
                         null_sigma=1.0) is None
    # Without a null only a, b, c, d alone count: in balancing data the noise
    # moves c against a and d.
    assert broad.largest_change(report, ratios=False) == ("", 0.0)
    why = broad.refusal(41.0, report, min_sigma=10.0, min_change=0.03)
    assert why and "materially" in why


def test_a_gain_the_null_makes_too_is_refused():
    report = _report(b=(0.855, 0.001))
    why = broad.refusal(12.0, report, min_sigma=10.0, min_change=0.03, null_sigma=11.0)
    assert why and "noise alone" in why and "11.0" in why
    assert broad.refusal(14.5, report, min_sigma=10.0, min_change=0.03,
                         null_sigma=11.0) is None


def test_a_ratio_within_its_spread_is_no_cause():
    # The same sizes with independent errors: a/d's sd is sqrt(2) x 2.2 %.
    report = _with_covariance(_report(a=(1.051, 0.023), c=(1.0, 0.022), d=(1.0, 0.022)),
                              0.022, 0.0)
    assert broad.largest_change(report) == ("", 0.0)
    why = broad.refusal(41.0, report, min_sigma=10.0, min_change=0.03, null_sigma=1.0)
    assert why and "materially" in why


def test_ratio_sds_follow_the_covariance():
    report = _with_covariance(_report(a=(1.1, 0.02), b=(1.0, 0.02)), 0.02, 0.5)
    spread = {name: sd for name, _, sd in broad.changes(report)}
    # var(log a - log b) = 2 s^2 (1 - rho) = s^2 here.
    assert abs(spread["a/b"] - 1.1 * 0.02) < 1e-12


def test_loose_inertias_are_named():
    why = broad.refusal(25.0, _report(b=(1.2, 0.9)), min_sigma=10.0, min_change=0.03)
    assert why and "b +-90 %" in why


def test_other_broad_families_need_only_the_gain():
    assert broad.refusal(12.0, None, min_sigma=10.0, min_change=0.03) is None


# ---------------------------------------------------------------- the null
def test_a_lead_well_above_its_null_names_the_broad_family():
    # J x0.85 on identify: rigid_body 5.6 sigma ahead of input_gain; an
    # input-gain truth gave it at most 1.0.
    assert broad.null_outcome(5.6, 0.6, tie_sigma=2.0) == broad.BROAD


def test_a_lead_the_null_makes_too_is_the_noise():
    # An input-gain truth on gap: 7.1 sigma, on noise alone.
    assert broad.null_outcome(7.1, 6.5, tie_sigma=2.0) == broad.SIMPLER


def test_a_lead_between_is_undecided_and_under_the_tie_never_broad():
    assert broad.null_outcome(2.9, 0.4, tie_sigma=2.0) == broad.UNDECIDED
    # A negative null is no credit: the excess is counted from zero.
    assert broad.null_outcome(1.9, -3.0, tie_sigma=2.0) == broad.SIMPLER


def _scored(name, weighted):
    from furuta_gap.candidates import CANDIDATES
    from furuta_gap.fit import Fit
    from furuta_gap.search import Scored
    candidate = next(c for c in CANDIDATES if c.name == name)
    return Scored(Fit((candidate,), {"name": name}, {}, {}, 0.0), weighted, "simulator")


def _band(lead_sigma):
    """A rigid_body and an input_gain score, the first leading by ``lead_sigma``."""
    import numpy as np
    from furuta_gap.search import significance
    noise = np.random.default_rng(3).standard_normal((4000, 2))
    shape = np.zeros_like(noise)
    # A constant, made orthogonal to the noise: the lead is the shape's alone.
    shape[:, 0] = 1.0 - noise[:, 0] * noise[:, 0].sum() / (noise[:, 0] @ noise[:, 0])
    low, high = 0.0, 1.0
    for _ in range(80):             # the statistic grows with the scale, not linearly
        mid = 0.5 * (low + high)
        low, high = (mid, high) if significance(noise + mid * shape, noise) < lead_sigma \
            else (low, mid)
    scale = 0.5 * (low + high)
    top, simpler = _scored("rigid_body", noise), _scored("input_gain", noise + scale * shape)
    assert abs(significance(simpler.weighted, top.weighted) - lead_sigma) < 1e-6
    return top, simpler


@pytest.mark.parametrize("null_lead, verdict", [(0.5, "rigid_body"), (5.0, "input_gain"),
                                                (3.5, "ambiguous")])
def test_the_null_decides_where_only_the_broad_tie_did(monkeypatch, null_lead, verdict):
    from furuta_gap import diagnose as dg
    from furuta_gap.search import EffectSearch
    top, simpler = _band(6.0)
    choice = EffectSearch.choose_single([top, simpler], 2.0, 10.0)
    assert choice.best is simpler and not choice.ambiguous      # the constant tie
    recorded = []

    def null(values):
        recorded.append(values)
        return "null recording"

    monkeypatch.setattr(dg, "broad_lead", lambda rec, *a, **k: null_lead)
    after, report = dg.null_tie(choice, [top, simpler], {}, dg.Options(), null, lambda _: None)
    assert recorded == [simpler.fit.values]       # the simpler effect's plant, once
    assert report["lead_sigma"] == pytest.approx(6.0) and report["null_lead_sigma"] == null_lead
    if verdict == "ambiguous":
        tied = [s.fit.name for s in after.tied]
        assert after.ambiguous and tied == ["input_gain", "rigid_body"]
    else:
        assert not after.ambiguous and after.best.fit.name == verdict


def test_no_null_is_recorded_for_an_ordinary_tie_or_a_clear_lead(monkeypatch):
    from furuta_gap import diagnose as dg
    from furuta_gap.search import EffectSearch

    def null(values):
        raise AssertionError("no null is needed")

    for lead in (1.0, 12.0):
        top, simpler = _band(lead)
        choice = EffectSearch.choose_single([top, simpler], 2.0, 10.0)
        after, report = dg.null_tie(choice, [top, simpler], {}, dg.Options(), null,
                                    lambda _: None)
        assert report is None and after is choice


def test_without_a_null_the_constant_tie_decides_and_says_so():
    from furuta_gap import diagnose as dg
    from furuta_gap.search import EffectSearch
    top, simpler = _band(6.0)
    choice = EffectSearch.choose_single([top, simpler], 2.0, 10.0)
    after, report = dg.null_tie(choice, [top, simpler], {}, dg.Options(), None, lambda _: None)
    assert after is choice and report["outcome"] == broad.SIMPLER
    assert "broad_tie_sigma" in report["skipped"]
    _, told = dg.null_tie(choice, [top, simpler], {}, dg.Options(), None, lambda _: None,
                          "the log holds no scenario")
    assert told["skipped"].endswith("(the log holds no scenario)")


def test_a_fit_that_needs_the_masses_far_off_is_refused():
    # The cable case (an arm torque in sin theta) on identify: a, c, d x4.24.
    report = _report(a=(4.24, 0.03), c=(4.26, 0.024), d=(4.25, 0.03))
    why = broad.refusal(99.0, report, min_sigma=10.0, min_change=0.03, null_sigma=1.0)
    assert why and "masses far off" in why and "c x4.26" in why
    # An inertia alone may be far off (CAD against a rig: 5-25 x).
    assert broad.refusal(99.0, _report(b=(5.0, 0.01)), min_sigma=10.0, min_change=0.03,
                         null_sigma=1.0) is None
