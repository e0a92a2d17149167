"""When rigid_body counts as evidence: furuta_gap.broad (no ROS)."""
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
    assert broad.refusal(41.0, report, min_sigma=10.0, min_change=0.03) is None


def test_a_ratio_within_its_spread_is_no_cause():
    # The same sizes with independent errors: a/d's sd is sqrt(2) x 2.2 %.
    report = _with_covariance(_report(a=(1.051, 0.023), c=(1.0, 0.022), d=(1.0, 0.022)),
                              0.022, 0.0)
    assert broad.largest_change(report) == ("", 0.0)
    why = broad.refusal(41.0, report, min_sigma=10.0, min_change=0.03)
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
