"""Accuracy of the plant's fixed-step RK4 integrator, and Plant's lifecycle.

The plant.py docstring claims: with h = 10 ms and 10 substeps the state after
5 s of a large swing is within 1e-8 rad of a tight adaptive reference, and
the frictionless energy drifts by less than 1e-8 relative over 20 s.

Measured (numpy/scipy of requirements.lock, DOP853 rtol = atol = 1e-12):

* free large swing, x0 = (2.5, 0, 0, 3), u = 0, 5 s: max |error| 6.5e-11
  (theta); the claim holds.
* x0 = (2.5, 0, 0, 3) with u = 0.1 held 5 s: the frictionless arm spins up
  to 94 rad/s and the pendulum whirls around horizontal; max |error| 9.5e-4
  (theta_dot, rad/s), theta 1.8e-6 rad, phi 8.1e-7 rad, phi_dot 9.1e-6
  rad/s. The claim does not hold for this case. It is truncation error, not
  a fault: substeps 10 -> 20 -> 40 converge at order 3.83 and 3.92.
* order at substeps 2, 4, 8 on the free swing: 4.00, 4.00.
* energy drift, u = 0, 20 s: 3.9e-13 from (2.5, 0, 0, 3), 8.2e-12 from
  (2.5, 0, 0, 0), 5.1e-12 from (0.3, 8, 1, -4).
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from furuta_sim.effects import (SEED_NOISE_SIGMA, Actuator, ArmSpring, JointFriction,
                                PlantEffects, Sensors)
from furuta_sim.model import PendulumParameters, derivative, total_energy
from furuta_sim.plant import Plant, with_effects

P = PendulumParameters()
NO_NOISE = PlantEffects(sensors=Sensors(noise_sigma=(0.0, 0.0, 0.0, 0.0)))
H = 0.01
LARGE_SWING = (2.5, 0.0, 0.0, 3.0)


def reference(x0, u, t_end, tol=1e-12) -> np.ndarray:
    sol = solve_ivp(lambda t, x: derivative(P, x, u), (0.0, t_end), x0,
                    method="DOP853", rtol=tol, atol=tol)
    assert sol.success
    return sol.y[:, -1]


def simulate(x0, u, t_end, substeps=10, h=H) -> np.ndarray:
    plant = Plant(P, NO_NOISE, h=h, substeps=substeps, initial_state=x0)
    for _ in range(int(round(t_end / h))):
        plant.step(u)
    assert plant.time == pytest.approx(t_end)
    return np.array(plant.state)


# --------------------------------------------------------------- accuracy
@pytest.mark.parametrize("x0, u", [
    (LARGE_SWING, 0.0),                # a large free swing: pendulum over the top, arm at 3 rad/s
    ((2.5, 0.0, 0.0, 0.0), 0.01),      # a large swing under a small constant torque
])
def test_rk4_within_1e_8_of_the_reference_on_a_large_swing(x0, u):
    error = np.abs(simulate(x0, u, 5.0) - reference(x0, u, 5.0))
    assert error.max() < 1e-8          # measured 6.5e-11 and 8.3e-10


def test_rk4_against_the_reference_with_u_0_1_held():
    # The case of the brief: x0 = (2.5, 0, 0, 3), u = 0.1 for 5 s. The
    # frictionless arm accelerates to about 94 rad/s, so this is a fast whirl,
    # not a swing; the integrator does NOT reach 1e-8 here. The bounds are what
    # it achieves (measured errors about 0.6x of each bound).
    x0, u = LARGE_SWING, 0.1
    ref = reference(x0, u, 5.0)
    assert ref[3] > 90.0
    error = np.abs(simulate(x0, u, 5.0) - ref)
    theta_err, theta_dot_err, phi_err, phi_dot_err = error
    assert theta_err < 3e-6            # measured 1.8e-6 rad
    assert phi_err < 1.5e-6            # measured 8.1e-7 rad
    assert theta_dot_err < 1.5e-3      # measured 9.5e-4 rad/s
    assert phi_dot_err < 1.5e-5        # measured 9.1e-6 rad/s


def observed_orders(x0, u, t_end, substeps):
    ref = reference(x0, u, t_end, tol=1e-13)
    errors = [np.abs(simulate(x0, u, t_end, n) - ref).max() for n in substeps]
    return errors, [math.log2(a / b) for a, b in zip(errors, errors[1:])]


def test_rk4_is_fourth_order():
    errors, orders = observed_orders(LARGE_SWING, 0.0, 5.0, (2, 4, 8))
    assert errors[-1] > 1e-11          # well above the reference's own error
    for order in orders:               # measured 4.00, 4.00
        assert 3.5 < order < 4.5


def test_rk4_is_fourth_order_on_the_fast_whirl_too():
    # The u = 0.1 error above is truncation error: at finer substeps it falls
    # at the fourth order (at 2, 4, 8 substeps the step is too coarse for the
    # 94 rad/s whirl and the errors are not yet asymptotic).
    _, orders = observed_orders(LARGE_SWING, 0.1, 5.0, (10, 20, 40))
    for order in orders:               # measured 3.83, 3.92
        assert 3.5 < order < 4.5


@pytest.mark.parametrize("x0", [LARGE_SWING, (2.5, 0.0, 0.0, 0.0), (0.3, 8.0, 1.0, -4.0)])
def test_energy_drift_over_20s_below_1e_8(x0):
    plant = Plant(P, NO_NOISE, h=H, substeps=10, initial_state=x0)
    e0 = total_energy(P, plant.state)
    drift = 0.0
    thetas = []
    for _ in range(2000):
        plant.step(0.0)
        drift = max(drift, abs(total_energy(P, plant.state) - e0) / e0)
        thetas.append(plant.state[0])
    assert np.ptp(thetas) > 1.0        # a large swing
    assert drift < 1e-8                # measured 3.9e-13, 8.2e-12, 5.1e-12


def test_zero_order_hold_of_the_command():
    # Each command is held over its sample: the plant equals the reference
    # integrated piecewise with the same commands.
    commands = [0.05, -0.03, 0.0, 0.02, 0.04]
    plant = Plant(P, NO_NOISE, h=H, substeps=10, initial_state=LARGE_SWING)
    x = np.array(LARGE_SWING)
    for u in commands:
        for _ in range(20):
            plant.step(u)
        x = reference(tuple(x), u, 20 * H)
    np.testing.assert_allclose(plant.state, x, rtol=0, atol=1e-8)


# ------------------------------------------------------------------- reset
def noisy_plant(seed=3, **parts) -> Plant:
    return Plant(P, PlantEffects(sensors=Sensors(SEED_NOISE_SIGMA), **parts), h=H,
                 substeps=10, seed=seed, initial_state=LARGE_SWING)


def record(plant: Plant, commands):
    states, meas, applied = [], [], []
    for u in commands:
        plant.step(u)
        states.append(plant.state)
        meas.append(plant.measure())
        applied.append(plant.applied_input)
    return states, meas, applied


def test_reset_restores_state_time_and_noise_sequence():
    commands = list(np.linspace(-0.1, 0.1, 50))
    plant = noisy_plant(actuator=Actuator(delay_samples=2),
                        arm_friction=JointFriction(coulomb=0.01, viscous=0.01))
    first = record(plant, commands)
    assert plant.state != LARGE_SWING and plant.time > 0.0
    plant.reset(LARGE_SWING)
    assert plant.state == LARGE_SWING
    assert plant.time == 0.0 and plant.samples == 0 and plant.applied_input == 0.0
    again = record(plant, commands)
    assert again == first              # bit for bit: states, measurements, delayed inputs
    # Another plant with the same seed draws the same noise; another seed does not.
    assert record(noisy_plant(actuator=Actuator(delay_samples=2),
                              arm_friction=JointFriction(coulomb=0.01, viscous=0.01)),
                  commands)[1] == first[1]
    plant.reset(LARGE_SWING, seed=4)
    assert record(plant, commands)[1] != first[1]


def test_reset_refuses_an_invalid_state():
    plant = noisy_plant()
    with pytest.raises(ValueError):
        plant.reset((0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        plant.reset((0.0, math.nan, 0.0, 0.0))


@pytest.mark.parametrize("command", [math.nan, math.inf, -math.inf])
def test_step_refuses_a_non_finite_command(command):
    plant = noisy_plant()
    plant.step(0.05)
    before = (plant.state, plant.time, plant.samples, plant.applied_input)
    with pytest.raises(ValueError):
        plant.step(command)
    assert (plant.state, plant.time, plant.samples, plant.applied_input) == before


# --------------------------------------------------------------- configure
def test_configure_changes_effects_in_flight_keeping_the_state():
    plant = Plant(P, NO_NOISE, initial_state=LARGE_SWING)
    plant.run([0.02] * 100)
    state = plant.state
    new = with_effects(plant, arm_friction=JointFriction(viscous=0.05),
                       spring=ArmSpring(stiffness=0.02, neutral=0.1))
    plant.configure(new)
    assert plant.state == state
    assert plant.effects == new
    continued = plant.run([0.02] * 100)
    # The same as a fresh plant with the new effects started from that state.
    fresh = Plant(P, new, initial_state=state).run([0.02] * 100)
    np.testing.assert_array_equal(continued, fresh)
    # And the new effects act: the old plant would have gone elsewhere.
    old = Plant(P, NO_NOISE, initial_state=state).run([0.02] * 100)
    assert np.abs(old - continued).max() > 0.1


def test_configure_changes_h_and_substeps():
    plant = Plant(P, NO_NOISE, initial_state=LARGE_SWING)
    plant.run([0.0] * 50)
    state = plant.state
    plant.configure(plant.effects, h=0.005, substeps=4)
    assert (plant.h, plant.substeps, plant.state) == (0.005, 4, state)
    continued = plant.run([0.01] * 40)
    fresh = Plant(P, NO_NOISE, h=0.005, substeps=4, initial_state=state).run([0.01] * 40)
    np.testing.assert_array_equal(continued, fresh)


def test_configure_keeps_time_continuous_when_h_changes():
    plant = Plant(P, NO_NOISE, initial_state=LARGE_SWING)
    plant.run([0.0] * 100)
    assert plant.time == pytest.approx(1.0)
    plant.configure(plant.effects, h=0.005)
    plant.step(0.0)
    # One more sample of 5 ms after 1 s: 1.005 s (time must not jump back).
    assert plant.time == pytest.approx(1.005)


def test_configure_keeps_pending_delayed_commands():
    effects = replace(NO_NOISE, actuator=Actuator(delay_samples=3))
    plant = Plant(P, effects, initial_state=LARGE_SWING)
    for u in (0.01, 0.02, 0.03):
        plant.step(u)
    assert plant.applied_input == 0.0
    plant.configure(with_effects(plant, arm_friction=JointFriction(viscous=0.01)))
    applied = []
    for _ in range(4):
        plant.step(0.0)
        applied.append(plant.applied_input)
    assert applied == [0.01, 0.02, 0.03, 0.0]


def test_configure_adding_dry_friction_to_a_moving_arm():
    plant = Plant(P, NO_NOISE, initial_state=(math.pi, 0.0, 0.0, 2.0))
    plant.run([0.0] * 10)
    plant.configure(with_effects(plant, arm_friction=JointFriction(coulomb=0.03)))
    assert not plant.stuck[1]                    # still sliding
    states = plant.run([0.0] * 100)
    assert plant.stuck[1]                        # braked to rest by the new friction
    assert states[-1, 3] == 0.0


def test_configure_keeps_a_stuck_arm_stuck():
    # The arm is braked to rest by Coulomb friction while the pendulum swings on;
    # re-applying the same effects (as the node does on any parameter change)
    # must not change the joints' stick/slip modes.
    effects = replace(NO_NOISE, arm_friction=JointFriction(coulomb=0.03))
    plant = Plant(P, effects, initial_state=(math.pi, 0.0, 0.0, 2.0))
    plant.run([0.0] * 100)
    assert plant.stuck == (False, True)
    assert plant.state[1] != 0.0 and plant.state[3] == 0.0
    plant.configure(effects)
    assert plant.stuck == (False, True)
