"""The controller's LQR design: the seed's Riccati iteration, its refusals, eq. 10, the config.

Reference solutions come from scipy (solve_discrete_are) and python-control
(control.dlqr); a scalar system is checked against the closed-form root of
its Riccati quadratic.
"""
import math

import control
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from furuta_control.control_params import (ARM_OUTPUT, CONTROL_TABLE, SEED_Q,
                                           config_from_values, design)
from furuta_control.lqr import LQRError, dlqr_iterative, reference_gain
from furuta_sim.linear import discrete_model
from furuta_sim.model import PendulumParameters

H = 0.01
METHOD_IDS = ("zoh", "bilinear")
SEED_QM = np.array(SEED_Q, dtype=float).reshape(4, 4)
R1 = np.array([[1.0]])
WEIGHTS = {
    "seed": (SEED_QM, R1),
    "identity_R10": (np.eye(4), np.array([[10.0]])),
    "heavy_theta": (np.diag([50.0, 1.0, 5.0, 0.5]), np.array([[0.2]])),
    # Q blind to the pendulum states still sees its unstable mode through the arm
    # (the mode moves the arm: A[3, 0] != 0), so the design exists and is unique.
    "arm_only": (np.diag([0.0, 0.0, 15.0, 0.1]), R1),
    # a full (non-diagonal) positive definite Q
    "coupled": (np.array([[2.0, 0.3, 0.0, 0.1],
                          [0.3, 0.5, 0.0, 0.0],
                          [0.0, 0.0, 10.0, 1.0],
                          [0.1, 0.0, 1.0, 0.4]]), np.array([[0.5]])),
}


def _model(method, h=H):
    return discrete_model(PendulumParameters(), h, method)


def _gain_from(P, A, B, R):
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


# --------------------------------------------------------------------------- the solution
@pytest.mark.parametrize("method", METHOD_IDS)
@pytest.mark.parametrize("weights", sorted(WEIGHTS))
def test_iteration_matches_scipy_and_python_control(method, weights):
    Q, R = WEIGHTS[weights]
    disc = _model(method)
    lqr = dlqr_iterative(disc.Ad, disc.Bd, Q, R)

    P_ref = solve_discrete_are(disc.Ad, disc.Bd, Q, R)
    L_ref = _gain_from(P_ref, disc.Ad, disc.Bd, R)
    np.testing.assert_allclose(lqr.P, P_ref, rtol=1e-6, atol=1e-9 * np.abs(P_ref).max())
    np.testing.assert_allclose(lqr.L, L_ref, rtol=1e-6, atol=1e-9 * np.abs(L_ref).max())

    K, S, E = control.dlqr(disc.Ad, disc.Bd, Q, R)
    np.testing.assert_allclose(lqr.L, np.asarray(K), rtol=1e-6,
                               atol=1e-9 * np.abs(K).max())
    np.testing.assert_allclose(lqr.P, np.asarray(S), rtol=1e-6,
                               atol=1e-9 * np.abs(S).max())
    np.testing.assert_allclose(np.sort_complex(lqr.closed_loop_poles),
                               np.sort_complex(np.asarray(E)), rtol=1e-6, atol=1e-9)

    assert lqr.L.shape == (1, 4) and lqr.P.shape == (4, 4)
    np.testing.assert_array_equal(lqr.P, lqr.P.T)
    assert np.min(np.linalg.eigvalsh(lqr.P)) > 0.0
    poles = np.linalg.eigvals(disc.Ad - disc.Bd @ lqr.L)
    assert np.max(np.abs(poles)) < 1.0
    assert 1 < lqr.iterations < 100_000


def test_seed_gain_signs_and_size():
    # u > 0 accelerates the arm forwards, which tips the pendulum backwards
    # (Bd[1] < 0): leaning forwards (theta > 0) needs u < 0, i.e. L[0] < 0.
    lqr = dlqr_iterative(_model("zoh").Ad, _model("zoh").Bd, SEED_QM, R1)
    L = lqr.L[0]
    assert L[0] < 0 and L[1] < 0 and L[2] < 0 and L[3] < 0
    assert L[0] == pytest.approx(-22.47, abs=0.01)    # measured -22.4728
    assert L[2] == pytest.approx(-2.531, abs=0.001)   # measured -2.5314


def test_the_two_discretisations_give_close_but_different_gains():
    Lz = dlqr_iterative(_model("zoh").Ad, _model("zoh").Bd, SEED_QM, R1).L
    Lb = dlqr_iterative(_model("bilinear").Ad, _model("bilinear").Bd, SEED_QM, R1).L
    assert not np.allclose(Lz, Lb, rtol=1e-3)
    np.testing.assert_allclose(Lz, Lb, rtol=0.05)


@pytest.mark.parametrize("a, b, q, r", [(1.2, 0.5, 1.0, 1.0),     # unstable
                                        (0.9, 2.0, 3.0, 0.1),     # stable
                                        (-1.5, 0.3, 0.5, 2.0),    # unstable, negative
                                        (1.0, 1.0, 1.0, 1.0)])    # integrator
def test_scalar_system_matches_the_closed_form(a, b, q, r):
    # P = a^2 P - a^2 b^2 P^2 / (r + b^2 P) + q  <=>  b^2 P^2 + (r - a^2 r - q b^2) P - q r = 0
    beta = r - a * a * r - q * b * b
    P = (-beta + math.sqrt(beta * beta + 4.0 * b * b * q * r)) / (2.0 * b * b)
    L = a * b * P / (r + b * b * P)
    lqr = dlqr_iterative(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert lqr.P[0, 0] == pytest.approx(P, rel=1e-8)
    assert lqr.L[0, 0] == pytest.approx(L, rel=1e-8)
    assert abs(a - b * L) < 1.0
    assert lqr.closed_loop_poles[0] == pytest.approx(a - b * L, rel=1e-8)


def test_r_may_be_given_as_a_scalar():
    disc = _model("zoh")
    a = dlqr_iterative(disc.Ad, disc.Bd, SEED_QM, 1.0)
    b = dlqr_iterative(disc.Ad, disc.Bd, SEED_QM, R1)
    np.testing.assert_array_equal(a.L, b.L)


def test_a_tighter_tolerance_takes_more_iterations_and_gets_closer():
    disc = _model("zoh")
    P_ref = solve_discrete_are(disc.Ad, disc.Bd, SEED_QM, R1)
    loose = dlqr_iterative(disc.Ad, disc.Bd, SEED_QM, R1, tolerance=1e-4)
    tight = dlqr_iterative(disc.Ad, disc.Bd, SEED_QM, R1, tolerance=1e-12)
    assert loose.iterations < tight.iterations
    assert (np.abs(tight.P - P_ref).max() < np.abs(loose.P - P_ref).max())


# --------------------------------------------------------------------------- refusals
def _refused(match, A=None, B=None, Q=SEED_QM, R=R1, **kw):
    disc = _model("zoh")
    A = disc.Ad if A is None else A
    B = disc.Bd if B is None else B
    with pytest.raises(LQRError, match=match):
        dlqr_iterative(A, B, Q, R, **kw)


def test_non_symmetric_q_is_refused():
    Q = SEED_QM.copy()
    Q[0, 2] = 0.5
    _refused("Q must be symmetric", Q=Q)


def test_indefinite_q_is_refused():
    _refused("Q must be positive semi-definite", Q=np.diag([1.0, 0.1, -15.0, 0.1]))
    # symmetric, positive diagonal, but indefinite
    Q = np.diag([1.0, 1.0, 1.0, 1.0])
    Q[0, 2] = Q[2, 0] = 2.0
    _refused("positive semi-definite", Q=Q)


@pytest.mark.parametrize("R", [0.0, -1.0, np.array([[-1e-3]])])
def test_non_positive_r_is_refused(R):
    _refused("R must be positive definite", R=R)


def test_non_finite_weights_are_refused():
    Q = SEED_QM.copy()
    Q[1, 1] = np.nan
    _refused("Q and R must be finite", Q=Q)
    _refused("Q and R must be finite", R=np.array([[np.inf]]))


@pytest.mark.parametrize("Q, R, match", [
    (np.eye(3), R1, r"Q must be 4x4, got shape \(3, 3\)"),
    (np.array(SEED_Q), R1, r"Q must be 4x4, got shape \(16,\)"),
    (np.eye(5), R1, "Q must be 4x4"),
    (SEED_QM, np.eye(2), r"R must be 1x1, got shape \(2, 2\)"),
])
def test_wrong_weight_shapes_are_refused(Q, R, match):
    _refused(match, Q=Q, R=R)


def test_zero_input_matrix_is_not_stabilisable():
    _refused("not stabilisable", B=np.zeros((4, 1)))


def test_arm_unreachable_is_not_stabilisable():
    # The pendulum alone driven (an input that never moves the arm) leaves the
    # arm's integrator (a mode at z = 1) uncontrollable.
    B = _model("zoh").Bd.copy()
    B[2:, 0] = 0.0
    A = _model("zoh").Ad.copy()
    A[2:, :2] = 0.0          # and the pendulum does not drive the arm either
    _refused(r"not stabilisable: mode 1 is uncontrollable", A=A, B=B)


def test_an_iteration_cap_too_small_does_not_converge():
    _refused(r"did not converge in 10 steps", max_iterations=10)
    # the seed design needs about 255 steps at h = 10 ms
    iterations = dlqr_iterative(_model("zoh").Ad, _model("zoh").Bd, SEED_QM, R1).iterations
    _refused(f"did not converge in {iterations - 1} steps", max_iterations=iterations - 1)
    dlqr_iterative(_model("zoh").Ad, _model("zoh").Bd, SEED_QM, R1, max_iterations=iterations)


@pytest.mark.parametrize("method", METHOD_IDS)
def test_q_blind_to_the_unstable_mode_gives_an_unstable_closed_loop(method):
    # Q = 0: P stays 0 from the first step (converged), L = 0 and the
    # pendulum's unstable pole (1.0576 at h = 10 ms) is left in place. The
    # code reports it as an unstable closed loop, not as non-convergence.
    disc = _model(method)
    with pytest.raises(LQRError, match=r"closed loop A - B L is unstable.*1\.057"):
        dlqr_iterative(disc.Ad, disc.Bd, np.zeros((4, 4)), R1)
    # Q blind to the arm: the arm's double integrator (z = 1) is never penalised.
    with pytest.raises(LQRError, match=r"closed loop A - B L is unstable.*1\.0000"):
        dlqr_iterative(disc.Ad, disc.Bd, np.diag([1.0, 0.1, 0.0, 0.0]), R1)


def test_lqr_error_is_a_value_error():
    assert issubclass(LQRError, ValueError)


# --------------------------------------------------------------------------- eq. 10
def _closed_loop(method, Q=SEED_QM, R=R1):
    disc = _model(method)
    lqr = dlqr_iterative(disc.Ad, disc.Bd, Q, R)
    return disc, lqr.L, reference_gain(disc.Ad, disc.Bd, lqr.L, ARM_OUTPUT)


@pytest.mark.parametrize("method", METHOD_IDS)
@pytest.mark.parametrize("r", [0.5, -1.3])
def test_reference_gain_gives_static_gain_one_by_iteration(method, r):
    disc, L, l_r = _closed_loop(method)
    Acl = disc.Ad - disc.Bd @ L
    x = np.zeros(4)
    for _ in range(5000):                 # 50 s; the slowest pole is 0.949 per step
        x = Acl @ x + disc.Bd[:, 0] * l_r * r
    assert x[2] == pytest.approx(r, rel=1e-9)
    np.testing.assert_allclose(x[[0, 1, 3]], 0.0, atol=1e-9)
    x_next = Acl @ x + disc.Bd[:, 0] * l_r * r
    np.testing.assert_allclose(x_next, x, atol=1e-12)      # a steady state


@pytest.mark.parametrize("method", METHOD_IDS)
@pytest.mark.parametrize("weights", ["seed", "heavy_theta", "coupled"])
def test_reference_gain_closed_form(method, weights):
    disc, L, l_r = _closed_loop(method, *WEIGHTS[weights])
    x_ss = np.linalg.solve(np.eye(4) - disc.Ad + disc.Bd @ L, disc.Bd[:, 0] * l_r)
    assert (ARM_OUTPUT @ x_ss)[0] == pytest.approx(1.0, rel=1e-12)
    # the arm is an integrator: at rest u = 0, so l_r r = L x_ss = L[2] r
    assert l_r == pytest.approx(L[0, 2], rel=1e-9)
    np.testing.assert_allclose(x_ss[[0, 1, 3]], 0.0, atol=1e-9)


def test_reference_gain_refuses_an_output_without_static_gain():
    # theta has zero static gain in closed loop (it must be 0 at rest)
    disc, L, _ = _closed_loop("zoh")
    with pytest.raises(LQRError, match="no static gain"):
        reference_gain(disc.Ad, disc.Bd, L, np.array([[0.0, 1.0, 0.0, 0.0]]))


# --------------------------------------------------------------------------- the config
def _poles(values, L):
    disc = discrete_model(PendulumParameters(), values["sample_period_s"],
                          values["discretisation"])
    return np.linalg.eigvals(disc.Ad - disc.Bd @ np.array([L]))


def test_default_config_is_the_seed_design():
    values = CONTROL_TABLE.defaults()
    config = config_from_values(values)
    disc = _model("zoh")
    P = solve_discrete_are(disc.Ad, disc.Bd, SEED_QM, R1)
    np.testing.assert_allclose(config.L, _gain_from(P, disc.Ad, disc.Bd, R1)[0], rtol=1e-6)
    assert np.max(np.abs(_poles(values, config.L))) < 1.0
    assert config.h == 0.01
    assert config.l_r == pytest.approx(config.L[2], rel=1e-9)
    assert config.swing.omega == pytest.approx(PendulumParameters().omega)


@pytest.mark.parametrize("changes", [{"sample_period_s": 0.004}, {"sample_period_s": 0.02},
                                     {"discretisation": "bilinear"},
                                     {"sample_period_s": 0.02, "discretisation": "bilinear"}])
def test_config_is_redesigned_when_h_or_discretisation_change(changes):
    nominal = config_from_values(CONTROL_TABLE.defaults())
    values = CONTROL_TABLE.resolve(changes)
    config = config_from_values(values)
    assert config.h == values["sample_period_s"]
    assert not np.allclose(config.L, nominal.L, rtol=1e-4)
    poles = _poles(values, config.L)
    assert np.max(np.abs(poles)) < 1.0
    # the nominal gain is not the design for this model: its poles differ
    assert not np.allclose(np.sort(np.abs(poles)), np.sort(np.abs(_poles(values, nominal.L))),
                           rtol=1e-4)
    # the design is scipy's for the model at this h and method
    disc = discrete_model(PendulumParameters(), values["sample_period_s"],
                          values["discretisation"])
    P = solve_discrete_are(disc.Ad, disc.Bd, SEED_QM, R1)
    np.testing.assert_allclose(config.L, _gain_from(P, disc.Ad, disc.Bd, R1)[0], rtol=1e-6)
    lqr, l_r, _ = design(values)
    assert config.l_r == l_r


def test_config_uses_the_model_rows():
    values = CONTROL_TABLE.resolve({"model.l": 0.5, "model.M": 0.02})
    config = config_from_values(values)
    p = PendulumParameters(l=0.5, M=0.02)
    disc = discrete_model(p, 0.01, "zoh")
    P = solve_discrete_are(disc.Ad, disc.Bd, SEED_QM, R1)
    np.testing.assert_allclose(config.L, _gain_from(P, disc.Ad, disc.Bd, R1)[0], rtol=1e-6)
    assert config.swing.omega == pytest.approx(p.omega)
    assert config_from_values(CONTROL_TABLE.resolve({"swingup.omega": 4.0})).swing.omega == 4.0


@pytest.mark.parametrize("changes, match", [
    ({"lqr.Q": [1, 0, 0, 0, 0, 0.1, 0, 0, 0, 0, -15, 0, 0, 0, 0, 0.1]}, "positive semi-definite"),
    ({"lqr.Q": [1, 0.5, 0, 0, 0, 0.1, 0, 0, 0, 0, 15, 0, 0, 0, 0, 0.1]}, "symmetric"),
    ({"lqr.Q": [0.0] * 16}, "closed loop A - B L is unstable"),
    ({"lqr.max_iterations": 10}, "did not converge"),
])
def test_config_refuses_bad_designs(changes, match):
    with pytest.raises(LQRError, match=match):
        config_from_values(CONTROL_TABLE.resolve(changes))
