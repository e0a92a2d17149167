"""The RLS friction estimator without ROS: RLS, the regression of eq. 17, the estimator."""
import math
from dataclasses import replace

import numpy as np
import pytest

from furuta_common.params import ParamError
from furuta_friction.estimator_params import (ESTIMATOR_TABLE, initial_values,
                                              settings_from_values)
from furuta_friction.models import FRICTION_MODELS, regressor
from furuta_friction.rls import (EstimatorError, EstimatorSettings, FrictionEstimator,
                                 FrictionRegression, RecursiveLeastSquares, RLSSettings)
from furuta_sim.effects import SEED_NOISE_SIGMA
from furuta_sim.linear import discrete_model
from furuta_sim.model import PendulumParameters

H = 0.01
ZOH = discrete_model(PendulumParameters(), H, "zoh")
BILINEAR = discrete_model(PendulumParameters(), H, "bilinear")
FC, FV, FO = 0.03, 0.002, 0.003
TRUTH = {"coulomb": FC, "viscous": FV, "offset": FO}


def rls(n, **kwargs):
    kwargs.setdefault("initial", (0.0,) * n)
    return RecursiveLeastSquares(RLSSettings(**kwargs))


def assert_healthy(P, max_trace):
    """P symmetric (exactly), positive definite, within the trace bound."""
    assert np.array_equal(P, P.T)
    assert np.all(np.isfinite(P))
    assert np.linalg.eigvalsh(P).min() > 0.0
    assert np.trace(P) <= max_trace * (1 + 1e-12)


# ------------------------------------------------------------------ plain RLS
@pytest.mark.parametrize("n", [1, 2, 3])
def test_rls_without_forgetting_is_batch_least_squares(n):
    rng = np.random.default_rng(n)
    N = 500
    Phi = rng.standard_normal((N, n)) * rng.uniform(0.2, 3.0, n)
    beta = rng.uniform(-1.0, 1.0, n)
    y = Phi @ beta + 0.1 * rng.standard_normal(N)
    est = rls(n, forgetting=1.0, initial_covariance=1e6, max_trace=1e12)
    for phi, yk in zip(Phi, y):
        est.update(phi, yk)
    batch = np.linalg.lstsq(Phi, y, rcond=None)[0]
    assert np.max(np.abs(batch - beta)) > 1e-4            # the noise matters ...
    np.testing.assert_allclose(est.beta, batch, rtol=0, atol=1e-7)   # ... and RLS is LS
    np.testing.assert_allclose(est.P, np.linalg.inv(Phi.T @ Phi), rtol=1e-6)
    assert est.updates == N


def test_rls_with_forgetting_tracks_a_parameter_change():
    lam = 0.98
    tau = round(1 / (1 - lam))                 # 50 samples
    rng = np.random.default_rng(3)
    before, after = np.array([1.0, -0.5]), np.array([0.4, 0.3])
    change = np.linalg.norm(after - before)

    def run(forgetting, n_after):
        est = rls(2, forgetting=forgetting)
        for k in range(2000 + n_after):
            phi = rng.standard_normal(2)
            beta = before if k < 2000 else after
            est.update(phi, phi @ beta + 0.01 * rng.standard_normal())
            if k == 1999:
                assert np.linalg.norm(est.beta - before) < 0.01
        return np.linalg.norm(est.beta - after) / change

    # About lambda^k of the old data's weight is left after k samples.
    assert 0.2 < run(lam, tau) < 0.55          # one time constant: about e^-1
    assert run(lam, 5 * tau) < 0.05            # five: there
    assert run(1.0, 5 * tau) > 0.5             # without forgetting it stays near the old value


def test_covariance_stays_symmetric_positive_definite_and_bounded():
    rng = np.random.default_rng(11)
    max_trace = 10.0
    est = rls(3, forgetting=0.95, initial_covariance=1.0, max_trace=max_trace)
    bound_hits = 0
    for k in range(100_000):
        block = (k // 1000) % 4
        if block == 3:      # a quiet stretch: barely any excitation, P winds up
            phi = 1e-3 * rng.standard_normal(3)
        else:
            phi = rng.standard_normal(3) * 10.0 ** rng.uniform(-2.0, 1.5, 3)
        est.update(phi, float(rng.standard_normal()))
        P = est.P
        assert np.array_equal(P, P.T), k
        assert np.linalg.eigvalsh(P).min() > 0.0, k
        trace = np.trace(P)
        assert trace <= max_trace * (1 + 1e-12), k
        bound_hits += trace > 0.999 * max_trace
    assert np.all(np.isfinite(est.beta))
    assert bound_hits > 1000                    # the guard did bind in the quiet stretches


def test_windup_guard_with_one_excited_direction():
    lam, max_trace = 0.99, 10.0
    rng = np.random.default_rng(5)
    est = rls(3, forgetting=lam, initial=(0.0, 0.2, -0.1), max_trace=max_trace)
    for _ in range(100_000):
        est.update([1.0, 0.0, 0.0], 0.5 + 0.01 * rng.standard_normal())
    assert_healthy(est.P, max_trace)
    assert est.beta[0] == pytest.approx(0.5, abs=0.01)
    np.testing.assert_array_equal(est.beta[1:], [0.2, -0.1])   # no information, no change
    # Without the guard the unvisited directions grow as lambda^-k.
    free = rls(3, forgetting=lam, max_trace=1e300)
    for _ in range(1000):
        free.update([1.0, 0.0, 0.0], 0.5)
    assert np.trace(free.P) > 2 * lam ** -1000 * 0.99
    # The next burst in a fresh direction finds a bounded gain: the estimate stays finite.
    est.update([0.0, 1.0, 0.0], 0.3)
    assert np.all(np.isfinite(est.beta)) and abs(est.beta[1]) < 1.0
    assert_healthy(est.P, max_trace)


def settings(model="coulomb_viscous_offset", *, initial=None, forgetting=0.9999,
             initial_covariance=1.0, max_trace=10.0, row=3, discrete=ZOH, **kwargs):
    n = len(FRICTION_MODELS[model])
    return EstimatorSettings(
        model=model,
        rls=RLSSettings(forgetting=forgetting,
                        initial=tuple(initial) if initial is not None else (0.0,) * n,
                        initial_covariance=initial_covariance, max_trace=max_trace),
        regression=FrictionRegression(discrete.Ad, discrete.Bd, row), **kwargs)


def test_windup_guard_with_collinear_offset_and_one_sign_velocity():
    """Arm moving one way only: sign(v) and 1 are the same regressor."""
    est = FrictionEstimator(settings(forgetting=0.99, max_trace=10.0))
    samples, v, _ = _friction_data(100_000, seed=8, sign=1.0)
    assert v.min() > 0.0
    for k, (x_prev, u, x) in enumerate(samples):
        assert est.update(x_prev, u, x) is not None
        if k % 500 == 0:
            assert_healthy(est.rls.P, 10.0)
    assert_healthy(est.rls.P, 10.0)
    assert np.trace(est.rls.P) == pytest.approx(10.0)      # the guard binds: windup pressure
    assert np.all(np.isfinite(est.coefficients))
    assert np.all(np.abs(est.coefficients) < 1.0)
    # The identifiable combination is learnt ...
    assert est.friction_at(1.0) == pytest.approx(FC + FV + FO, rel=0.02)
    # ... and data of the other sign then separates Coulomb and offset.
    samples, _, _ = _friction_data(3000, seed=9)
    for x_prev, u, x in samples:
        est.update(x_prev, u, x)
    np.testing.assert_allclose(est.coefficients, [FC, FV, FO], rtol=0.1)
    assert_healthy(est.rls.P, 10.0)


# ---------------------------------------------------------------- regression
def _interval(discrete, rng, f):
    x_prev = rng.uniform(-0.2, 0.2, 4) * [1, 5, 5, 10]
    u = float(rng.uniform(-0.5, 0.5))
    x = discrete.Ad @ x_prev + discrete.Bd[:, 0] * (u - f)
    return x_prev.tolist(), u, x.tolist()


@pytest.mark.parametrize("row", [0, 1, 2, 3])
def test_measurement_is_exact_on_the_zoh_model(row):
    rng = np.random.default_rng(row)
    regression = FrictionRegression(ZOH.Ad, ZOH.Bd, row)
    for _ in range(50):
        f = float(rng.uniform(-0.1, 0.1))
        x_prev, u, x = _interval(ZOH, rng, f)
        assert regression.measurement(x_prev, u, x) == pytest.approx(f, abs=1e-10)


@pytest.mark.parametrize("row", [1, 3])
def test_measurement_is_exact_on_the_bilinear_model(row):
    rng = np.random.default_rng(10 + row)
    regression = FrictionRegression(BILINEAR.Ad, BILINEAR.Bd, row)
    f = 0.037
    x_prev, u, x = _interval(BILINEAR, rng, f)
    assert regression.measurement(x_prev, u, x) == pytest.approx(f, abs=1e-12)


@pytest.mark.parametrize("row", [0, 2])
def test_bilinear_rows_without_input_are_refused(row):
    assert BILINEAR.Bd[row, 0] == 0.0
    with pytest.raises(EstimatorError, match="Bd = 0"):
        FrictionRegression(BILINEAR.Ad, BILINEAR.Bd, row)


@pytest.mark.parametrize("row", [5, -1, 4])
def test_rows_outside_the_state_are_refused(row):
    with pytest.raises(EstimatorError, match="row"):
        FrictionRegression(ZOH.Ad, ZOH.Bd, row)


# ----------------------------------------------------------------- estimator
SKIP = settings(min_speed=0.05, max_theta=0.3)
GOOD_PREV = [0.1, 0.0, 0.0, 0.2]
GOOD = [0.1, 0.0, 0.002, 0.21]


def _unchanged(est):
    assert est.rls.updates == 0
    np.testing.assert_array_equal(est.coefficients, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(est.rls.P, np.eye(3))


def test_estimator_uses_a_qualifying_interval():
    est = FrictionEstimator(SKIP)
    y = est.update(GOOD_PREV, 0.1, GOOD)
    assert y == pytest.approx(SKIP.regression.measurement(GOOD_PREV, 0.1, GOOD))
    assert est.rls.updates == 1
    assert np.any(est.coefficients != 0.0)


def test_estimator_skips_when_disabled():
    est = FrictionEstimator(replace(SKIP, enabled=False))
    assert est.update(GOOD_PREV, 0.1, GOOD) is None
    _unchanged(est)


@pytest.mark.parametrize("end", ["prev", "now"])
@pytest.mark.parametrize("theta", [0.31, -0.31])
def test_estimator_skips_outside_the_linear_range(end, theta):
    est = FrictionEstimator(SKIP)
    x_prev, x = list(GOOD_PREV), list(GOOD)
    (x_prev if end == "prev" else x)[0] = theta
    assert est.update(x_prev, 0.1, x) is None
    _unchanged(est)


def test_estimator_skips_a_slow_arm_by_its_mean_velocity():
    est = FrictionEstimator(SKIP)
    # each end alone is faster than min_speed, the mean is not
    assert est.update([0.0, 0.0, 0.0, 0.09], 0.1, [0.0, 0.0, 0.0, -0.02]) is None
    _unchanged(est)
    assert est.update([0.0, 0.0, 0.0, -0.04], 0.1, [0.0, 0.0, 0.0, 0.03]) is None
    _unchanged(est)
    assert est.update([0.0, 0.0, 0.0, -0.04], 0.1, [0.0, 0.0, 0.0, -0.08]) is not None
    assert est.rls.updates == 1


def test_estimator_accepts_numpy_states():
    """States as numpy arrays (the Sequence[float] a numpy caller has) must work."""
    est = FrictionEstimator(SKIP)
    y = est.update(np.array(GOOD_PREV), 0.1, np.array(GOOD))
    assert y == pytest.approx(SKIP.regression.measurement(GOOD_PREV, 0.1, GOOD))
    assert est.rls.updates == 1
    assert math.isfinite(est.friction_at(np.float64(0.3)))
    assert regressor("coulomb", np.float64(-2.0)) == [-1.0]


def _friction_data(n, seed, sign=None):
    """Intervals of the zoh model with f = fc sign(v) + fv v + fo, v the interval's mean.

    Returns the measured (x_prev, u, x) with the seed's noise on both ends, and
    the true mean velocities and friction.
    """
    rng = np.random.default_rng(seed)
    Ad, Bd = ZOH.Ad, ZOH.Bd[:, 0]
    sigma = np.array(SEED_NOISE_SIGMA)
    samples, v_true, f_true = [], [], []
    for _ in range(n):
        x_prev = np.array([rng.uniform(-0.25, 0.25), rng.normal(0.0, 0.5),
                           rng.uniform(-1.0, 1.0),
                           (sign or rng.choice([-1.0, 1.0])) * rng.uniform(0.3, 5.0)])
        u_net = rng.uniform(-0.15, 0.15)           # what is left after the friction
        x = Ad @ x_prev + Bd * u_net
        v = 0.5 * (x_prev[3] + x[3])
        f = FC * np.sign(v) + FV * v + FO
        u = u_net + f                               # so x = Ad x_prev + Bd (u - f)
        samples.append(((x_prev + sigma * rng.standard_normal(4)).tolist(), float(u),
                        (x + sigma * rng.standard_normal(4)).tolist()))
        v_true.append(v)
        f_true.append(f)
    return samples, np.array(v_true), np.array(f_true)


@pytest.fixture(scope="module")
def friction_data():
    return _friction_data(20_000, seed=2024)


@pytest.mark.parametrize("model", list(FRICTION_MODELS))
def test_each_model_converges_to_its_least_squares_friction(model, friction_data):
    samples, v, f = friction_data
    values = ESTIMATOR_TABLE.resolve({"friction_model": model})
    s = settings_from_values(values)
    est = FrictionEstimator(s)
    for x_prev, u, x in samples:
        est.update(x_prev, u, x)
    assert est.rls.updates == len(samples)
    names = FRICTION_MODELS[model]

    # What RLS with forgetting minimises, on the noise-free data: the weighted
    # least-squares fit of the true friction by this model (plus the decayed prior).
    lam, N = s.rls.forgetting, len(samples)
    w = lam ** np.arange(N - 1, -1, -1)
    Phi = np.array([regressor(model, float(vk)) for vk in v])
    prior = lam ** N / s.rls.initial_covariance
    A = Phi.T @ (w[:, None] * Phi) + prior * np.eye(len(names))
    expected = np.linalg.solve(A, Phi.T @ (w * f))
    # The scatter the seed's noise gives (noise on both ends of each interval).
    r, Ad, Bd = 3, ZOH.Ad, ZOH.Bd
    sigma_y = math.hypot(np.linalg.norm(Ad[r] * SEED_NOISE_SIGMA), SEED_NOISE_SIGMA[r]) \
        / Bd[r, 0]
    Ainv = np.linalg.inv(A)
    std = sigma_y * np.sqrt(np.diag(Ainv @ (Phi.T @ ((w ** 2)[:, None] * Phi)) @ Ainv))
    assert np.all(np.abs(est.coefficients - expected) < 5 * std + 1e-7), \
        (est.coefficients, expected, std)

    truth = np.array([TRUTH[n] for n in names])
    wmean = lambda q: float(np.sum(w * q) / np.sum(w))   # noqa: E731
    if model == "coulomb_viscous_offset":
        np.testing.assert_allclose(expected, truth, rtol=1e-3)
        np.testing.assert_allclose(est.coefficients, truth, rtol=0.05)
    elif model == "coulomb_viscous":
        # the offset projects onto sign(v) by the sign imbalance only
        np.testing.assert_allclose(est.coefficients, truth, rtol=0.05)
    elif model == "coulomb_offset":
        # fv v projects onto sign(v): fc picks up fv E|v|, fo stays
        assert est.coefficients[1] == pytest.approx(FO, rel=0.05)
        assert expected[0] == pytest.approx(FC + FV * wmean(np.abs(v)), rel=0.01)
        assert est.coefficients[0] > FC * 1.1
    else:
        bias = FV * wmean(np.abs(v)) + FO * wmean(np.sign(v))
        assert expected[0] == pytest.approx(FC + bias, rel=1e-3)
        assert bias > 0.1 * FC                            # the bias is real ...
        assert est.coefficients[0] == pytest.approx(FC + bias, rel=0.02)   # ... and explained


# ----------------------------------------------------------------- configure
def _trained(model="coulomb_viscous_offset"):
    est = FrictionEstimator(settings(model))
    samples, _, _ = _friction_data(300, seed=4)
    for x_prev, u, x in samples:
        est.update(x_prev, u, x)
    assert est.rls.updates == 300
    return est


def test_configure_changing_forgetting_keeps_the_estimate():
    est = _trained()
    beta, P = est.coefficients.copy(), est.rls.P.copy()
    est.configure(settings(forgetting=0.99))
    assert est.rls.updates == 300
    np.testing.assert_array_equal(est.coefficients, beta)
    np.testing.assert_array_equal(est.rls.P, P)
    assert est.rls.settings.forgetting == 0.99 and est.settings.rls.forgetting == 0.99


def test_configure_changing_the_model_restarts():
    est = _trained()
    est.configure(settings("coulomb_offset", initial=(0.01, 0.002)))
    assert est.rls.updates == 0
    np.testing.assert_array_equal(est.coefficients, [0.01, 0.002])
    np.testing.assert_array_equal(est.rls.P, np.eye(2))
    assert est.friction_at(-1.0) == pytest.approx(-0.01 + 0.002)


def test_configure_changing_initial_values_restarts():
    est = _trained()
    est.configure(settings(initial=(0.02, 0.0, 0.0)))
    assert est.rls.updates == 0
    np.testing.assert_array_equal(est.coefficients, [0.02, 0.0, 0.0])
    np.testing.assert_array_equal(est.rls.P, np.eye(3))


def test_reset_restarts():
    est = _trained()
    est.reset()
    assert est.rls.updates == 0
    np.testing.assert_array_equal(est.coefficients, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(est.rls.P, np.eye(3))


# ------------------------------------------------------------------ settings
@pytest.mark.parametrize("lam", [0.0, -0.5, 1.0 + 1e-9, 1.5, math.nan])
def test_rls_settings_refuse_bad_forgetting(lam):
    with pytest.raises(EstimatorError, match="forgetting"):
        RLSSettings(forgetting=lam)


@pytest.mark.parametrize("lam", [1e-6, 0.5, 1.0])
def test_rls_settings_accept_forgetting_in_range(lam):
    assert RLSSettings(forgetting=lam).forgetting == lam


@pytest.mark.parametrize("cov", [0.0, -1.0, math.nan, math.inf])
def test_rls_settings_refuse_bad_covariance(cov):
    with pytest.raises(EstimatorError, match="covariance"):
        RLSSettings(initial_covariance=cov)


@pytest.mark.parametrize("max_trace", [0.0, -1.0, math.nan])
def test_rls_settings_refuse_bad_max_trace(max_trace):
    with pytest.raises(EstimatorError, match="max_trace"):
        RLSSettings(max_trace=max_trace)


@pytest.mark.parametrize("model,n", [("coulomb", 3), ("coulomb_viscous_offset", 2),
                                     ("coulomb_offset", 1), ("coulomb_viscous", 0)])
def test_estimator_settings_refuse_wrong_number_of_initial_values(model, n):
    with pytest.raises(EstimatorError, match="initial values"):
        EstimatorSettings(model=model, rls=RLSSettings(initial=(0.0,) * n),
                          regression=FrictionRegression(ZOH.Ad, ZOH.Bd))


def test_estimator_settings_refuse_unknown_model():
    with pytest.raises(EstimatorError, match="unknown friction model"):
        EstimatorSettings(model="stribeck", rls=RLSSettings(initial=(0.0,)),
                          regression=FrictionRegression(ZOH.Ad, ZOH.Bd))


# ------------------------------------------------------------- parameter table
def test_table_defaults_build_settings():
    values = ESTIMATOR_TABLE.resolve({})
    s = settings_from_values(values)
    assert s.model == "coulomb_viscous_offset" and s.enabled
    assert s.rls.forgetting == 0.9999 and tuple(s.rls.initial) == (0.0, 0.0, 0.0)
    assert s.rls.initial_covariance == 1.0 and s.rls.max_trace == 10.0
    assert s.regression.row == 3 and s.min_speed == 0.02 and s.max_theta == 0.3
    np.testing.assert_allclose(s.regression.Ad, ZOH.Ad, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.regression.Bd, ZOH.Bd, rtol=0, atol=1e-15)


def test_table_initial_values_follow_the_model():
    values = ESTIMATOR_TABLE.resolve({"friction_model": "coulomb_offset",
                                      "initial.coulomb": 0.01, "initial.viscous": 0.5,
                                      "initial.offset": -0.02})
    assert initial_values(values) == [0.01, -0.02]
    assert tuple(settings_from_values(values).rls.initial) == (0.01, -0.02)


def test_table_refuses_zero_forgetting_and_accepts_one():
    with pytest.raises(ParamError, match="out of range"):
        ESTIMATOR_TABLE.resolve({"forgetting": 0.0})
    with pytest.raises(ParamError, match="out of range"):
        ESTIMATOR_TABLE.resolve({"forgetting": 1.5})
    s = settings_from_values(ESTIMATOR_TABLE.resolve({"forgetting": 1.0}))
    assert s.rls.forgetting == 1.0


def test_table_bilinear_row_without_input_is_refused_by_prepare():
    values = ESTIMATOR_TABLE.resolve({"discretisation": "bilinear", "regression_row": 2})
    with pytest.raises(EstimatorError):
        settings_from_values(values)
