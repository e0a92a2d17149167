"""The plant model: energy, linearisation, the seed's printed matrices, periods."""
import math

import numpy as np
import pytest

from furuta_sim.effects import PlantEffects, Sensors
from furuta_sim.linear import DiscretisationError, discrete_model, linearise
from furuta_sim.model import (PendulumParameters, derivative, pendulum_energy,
                              total_energy, wrap_angle)
from furuta_sim.plant import Plant

P = PendulumParameters()
NO_NOISE = PlantEffects(sensors=Sensors(noise_sigma=(0.0, 0.0, 0.0, 0.0)))


def test_seed_coefficients():
    assert P.a == pytest.approx(0.0009 + 0.01 * 0.413 ** 2)
    assert P.b == pytest.approx(0.05 + 0.03 * 0.235 ** 2)
    assert P.c == pytest.approx(0.01 * 0.235 * 0.413)
    assert P.d == pytest.approx(0.413 * 9.81 * 0.02)
    assert P.omega == pytest.approx(5.58, abs=0.005)   # NOTES.md: 5.58 rad/s


@pytest.mark.parametrize("x0", [(2.5, 0.0, 0.0, 3.0), (0.3, 8.0, 1.0, -4.0)])
def test_energy_is_conserved_without_friction(x0):
    plant = Plant(P, NO_NOISE, initial_state=x0)
    e0 = total_energy(P, plant.state)
    drift = 0.0
    thetas = []
    for _ in range(2000):          # 20 s at h = 10 ms
        plant.step(0.0)
        drift = max(drift, abs(total_energy(P, plant.state) - e0) / e0)
        thetas.append(plant.state[0])
    assert drift < 1e-6
    assert max(thetas) - min(thetas) > 1.0  # a large swing, not a rest


def test_linearisation_equals_numerical_jacobian():
    lin = linearise(P)
    eps = 1e-6
    jac_x = np.zeros((4, 4))
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = eps
        jac_x[:, j] = (np.array(derivative(P, dx, 0.0)) -
                       np.array(derivative(P, -dx, 0.0))) / (2 * eps)
    jac_u = (np.array(derivative(P, np.zeros(4), eps)) -
             np.array(derivative(P, np.zeros(4), -eps))) / (2 * eps)
    np.testing.assert_allclose(lin.A, jac_x, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(lin.B[:, 0], jac_u, rtol=1e-7, atol=1e-7)


def test_linearisation_is_the_seed_eq3():
    a, b, c, d, g = P.a, P.b, P.c, P.d, P.g
    det = a * b - c * c
    lin = linearise(P)
    assert lin.A[1, 0] == pytest.approx(b * d / det)
    assert lin.A[3, 0] == pytest.approx(-c * d / det)
    assert lin.B[1, 0] == pytest.approx(-c * g / det)
    assert lin.B[3, 0] == pytest.approx(a * g / det)


def test_zoh_reproduces_eq5_to_printed_digits():
    disc = discrete_model(P, 0.01, "zoh")
    eq5_ad = [[1.0016, 0.01, 0, 0], [0.3133, 1.0016, 0, 0], [0, 0, 1, 0.01], [-0.0059, 0, 0, 1]]
    eq5_bd = [-0.0036, -0.7127, 0.0096, 1.9125]
    np.testing.assert_array_equal(np.round(disc.Ad, 4), np.array(eq5_ad) + 0.0)
    np.testing.assert_array_equal(np.round(disc.Bd[:, 0], 4), eq5_bd)


def test_bilinear_reproduces_eq6_to_printed_digits():
    disc = discrete_model(P, 0.01, "bilinear")
    eq6_ad = [[1.0016, 0.01, 0, 0], [0.3134, 1.0016, 0, 0], [0, 0, 1, 0.01], [-0.0059, 0, 0, 1]]
    np.testing.assert_array_equal(np.round(disc.Ad, 4), np.array(eq6_ad) + 0.0)
    np.testing.assert_array_equal(np.round(disc.Bd[:, 0], 4), [0, -0.7123, 0, 1.9125])


def test_g_of_the_text_misses_the_printed_digits():
    # NOTES.md: with g = 9.8 the matrices are about 0.1 % off the print.
    disc = discrete_model(PendulumParameters(g=9.8), 0.01, "zoh")
    assert round(disc.Bd[3, 0], 4) != 1.9125


def test_discretisation_refuses_bad_input():
    with pytest.raises(DiscretisationError, match="positive"):
        discrete_model(P, 0.0)
    with pytest.raises(DiscretisationError, match="unknown"):
        discrete_model(P, 0.01, "euler")


def _period(plant: Plant, seconds: float) -> float:
    """Mean period from upward zero crossings of theta - pi."""
    times, values = [], []
    for _ in range(int(seconds / plant.h)):
        plant.step(0.0)
        times.append(plant.time)
        values.append(plant.state[0] - math.pi)
    t, v = np.array(times), np.array(values)
    idx = np.where((v[:-1] < 0) & (v[1:] >= 0))[0]
    crossings = t[idx] - v[idx] * (t[idx + 1] - t[idx]) / (v[idx + 1] - v[idx])
    return float(np.mean(np.diff(crossings)))


def test_small_hanging_oscillation_period_with_arm_held():
    from furuta_sim.effects import JointFriction
    held = PlantEffects(arm_friction=JointFriction(stiction=1.0, coulomb=1.0),
                        sensors=NO_NOISE.sensors)
    plant = Plant(P, held, h=0.001, substeps=2, initial_state=(math.pi + 0.01, 0, 0, 0))
    assert _period(plant, 10.0) == pytest.approx(2 * math.pi / P.omega, rel=1e-4)
    assert plant.state[2] == 0.0 and plant.state[3] == 0.0   # the arm never moved


def test_small_hanging_oscillation_period_with_arm_free():
    # The arm free, the pendulum swings slightly faster: omega^2 b / (b - c^2/a).
    plant = Plant(P, NO_NOISE, h=0.001, substeps=2, initial_state=(math.pi + 0.01, 0, 0, 0))
    omega_free = math.sqrt(P.d * P.b / (P.a * P.b - P.c ** 2))
    assert _period(plant, 10.0) == pytest.approx(2 * math.pi / omega_free, rel=1e-4)


def test_pendulum_energy_levels():
    assert pendulum_energy(P, 0.0, 0.0) == 0.0
    assert pendulum_energy(P, math.pi, 0.0) == pytest.approx(-2 * P.d)
    assert total_energy(P, (math.pi, 0, 0, 0)) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("angle, wrapped", [(math.pi, math.pi), (-math.pi, math.pi),
                                            (3 * math.pi, math.pi), (0.5, 0.5),
                                            (2 * math.pi + 0.5, 0.5), (-0.5, -0.5)])
def test_wrap_angle(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped)


def test_bad_physical_parameters_are_refused():
    with pytest.raises(ValueError, match="l = -1"):
        PendulumParameters(l=-1.0)
