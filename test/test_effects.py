"""The plant's non-ideal effects, each seen through the Plant class.

Friction (stick-slip with stiction, Coulomb, viscous, offset), the arm spring,
the actuator (gain, dead zone, saturation, delay) and the sensors (noise,
offsets, quantisation, wrapping). Noise is off unless a test is about noise.
"""
import math

import numpy as np
import pytest

from furuta_sim.effects import (SEED_NOISE_SIGMA, Actuator, ArmSpring, JointFriction,
                                PlantEffects, Sensors)
from furuta_sim.model import PendulumParameters, total_energy
from furuta_sim.plant import HANGING_AT_REST, Plant

P = PendulumParameters()
NO_NOISE = Sensors(noise_sigma=(0.0, 0.0, 0.0, 0.0))
H = 0.01


def make_plant(initial_state=HANGING_AT_REST, sensors=NO_NOISE, **parts) -> Plant:
    return Plant(P, PlantEffects(sensors=sensors, **parts), h=H, substeps=10,
                 initial_state=initial_state)


def samples(seconds: float) -> int:
    return int(round(seconds / H))


# ------------------------------------------------------------------ stiction
STICTION = dict(coulomb=0.03, stiction=0.05)


@pytest.mark.parametrize("offset, u", [
    (0.0, 0.04),       # inside [-0.05, 0.05]
    (0.0, -0.04),
    (0.0, 0.0499),
    (0.01, 0.055),     # inside [fo - fs, fo + fs] = [-0.04, 0.06]
    (0.01, -0.035),
    (0.01, 0.0599),
    (0.01, -0.0399),
])
def test_stiction_holds_the_arm_exactly_inside_the_band(offset, u):
    plant = make_plant(arm_friction=JointFriction(offset=offset, **STICTION))
    states = plant.run([u] * samples(2.0))
    # The integrator sticks the joint: not small, exactly zero.
    assert np.all(states[:, 2] == 0.0)
    assert np.all(states[:, 3] == 0.0)
    assert plant.stuck[1]


@pytest.mark.parametrize("offset, u, direction", [
    (0.0, 0.06, +1),
    (0.0, -0.06, -1),
    (0.01, 0.0601, +1),
    (0.01, -0.045, -1),   # below fo - fs = -0.04: released backwards
    (0.01, -0.0401, -1),
])
def test_stiction_releases_the_arm_outside_the_band(offset, u, direction):
    plant = make_plant(arm_friction=JointFriction(offset=offset, **STICTION))
    states = plant.run([u] * 20)
    assert not plant.stuck[1]
    # Moving the way the command pushes after a few samples, and speeding up
    # (friction falls from the breakaway level to the Coulomb level).
    assert np.all(direction * states[3:, 3] > 0.0)
    assert direction * states[-1, 2] > 0.0
    assert direction * states[-1, 3] > direction * states[5, 3]


def test_stiction_band_below_coulomb_level_is_the_coulomb_level():
    # static_level is max(fs, fc): a stiction below Coulomb has no effect.
    friction = JointFriction(coulomb=0.03, stiction=0.01)
    assert friction.static_level == 0.03
    held = make_plant(arm_friction=friction).run([0.029] * 100)
    assert np.all(held[:, 3] == 0.0)
    moved = make_plant(arm_friction=friction).run([0.031] * 100)
    assert moved[-1, 3] > 0.0


# ------------------------------------------------------------- Coulomb stop
def test_coulomb_friction_brings_a_sliding_arm_to_an_exact_stop():
    fc, v0 = 0.03, 2.0
    plant = make_plant(arm_friction=JointFriction(coulomb=fc),
                       initial_state=(math.pi, 0.0, 0.0, v0))
    states = plant.run([0.0] * samples(3.0))
    phi_dot = states[:, 3]
    stopped = np.flatnonzero(phi_dot == 0.0)
    assert stopped.size > 0
    k = stopped[0]
    # Once stopped it stays exactly still for the rest of the run, never reversing.
    assert np.all(phi_dot[k:] == 0.0)
    assert np.all(states[k:, 2] == states[k, 2])
    assert np.all(phi_dot[:k] > 0.0)
    assert plant.stuck[1]
    # Constant deceleration g fc / b (the pendulum's reaction is small).
    t_stop = (k + 1) * H
    assert t_stop == pytest.approx(v0 * P.b / (P.g * fc), rel=0.1)
    # The pendulum was set swinging by the braking and still swings: only the arm sticks.
    assert not plant.stuck[0]
    assert np.ptp(states[k:, 0]) > 0.05


# ------------------------------------------------ Coulomb + viscous + offset
def steady_velocity(u: float, fc: float, fv: float, fo: float) -> float:
    """Solve sign(v) fc + fv v + fo = u for a sliding v."""
    forward = (u - fc - fo) / fv
    if forward > 0.0:
        return forward
    backward = (u + fc - fo) / fv
    assert backward < 0.0, "the command does not move the arm"
    return backward


@pytest.mark.parametrize("offset, u", [(0.0, 0.05), (0.005, -0.05), (0.005, 0.05)])
def test_coulomb_plus_viscous_steady_state_velocity(offset, u):
    fc, fv = 0.03, 0.01
    expected = steady_velocity(u, fc, fv, offset)
    if offset == 0.0:
        assert expected == pytest.approx(2.0)
    plant = make_plant(arm_friction=JointFriction(coulomb=fc, viscous=fv, offset=offset),
                       pendulum_friction=JointFriction(viscous=1e-3))
    states = plant.run([u] * samples(20.0))
    mean_last_5s = states[-samples(5.0):, 3].mean()
    assert mean_last_5s == pytest.approx(expected, rel=0.02)


def test_offset_makes_friction_direction_dependent():
    # Same |u| forwards and backwards: the offset fo = 0.005 makes the forward
    # friction fc + fo and the backward one fc - fo, so backwards is faster.
    fc, fv, fo = 0.03, 0.01, 0.005
    speeds = []
    for u in (0.05, -0.05):
        plant = make_plant(arm_friction=JointFriction(coulomb=fc, viscous=fv, offset=fo),
                           pendulum_friction=JointFriction(viscous=1e-3))
        speeds.append(plant.run([u] * samples(20.0))[-samples(5.0):, 3].mean())
    forward, backward = speeds
    assert forward == pytest.approx((0.05 - fc - fo) / fv, rel=0.02)
    assert backward == pytest.approx(-(0.05 - fc + fo) / fv, rel=0.02)
    assert abs(backward) - forward == pytest.approx(2 * fo / fv, rel=0.05)


# --------------------------------------------------------- pendulum friction
def test_pendulum_viscous_friction_never_adds_energy_and_decays_it():
    fv = 1e-3
    plant = make_plant(pendulum_friction=JointFriction(viscous=fv),
                       initial_state=(math.pi - 1.0, 0.0, 0.0, 0.0))
    energies = [total_energy(P, plant.state)]
    for _ in range(samples(3.0)):
        plant.step(0.0)
        energies.append(total_energy(P, plant.state))
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 0.0)
    # Decays (about exp(-g fv t / a) = exp(-11) over 3 s), but not to nothing at once.
    assert energies[-1] < 1e-3 * energies[0]
    assert energies[samples(0.5)] > 0.1 * energies[0]


def test_pendulum_coulomb_friction_sticks_the_pendulum_exactly():
    fc = 0.002
    plant = make_plant(pendulum_friction=JointFriction(coulomb=fc),
                       initial_state=(math.pi - 1.0, 0.0, 0.0, 0.0))
    states = plant.run([0.0] * samples(10.0))
    theta_dot = states[:, 1]
    moving = np.flatnonzero(theta_dot != 0.0)
    assert moving.size > 0                       # it did swing
    k = moving[-1] + 1
    assert k < samples(5.0)                      # and stopped well before the end
    assert np.all(theta_dot[k:] == 0.0)
    assert np.all(states[k:, 0] == states[k, 0])
    assert plant.stuck[0]
    # Stuck off the vertical, held by friction inside the band |d sin theta| <= g fc.
    theta = states[-1, 0]
    assert theta != math.pi
    assert abs(P.d * math.sin(theta)) <= P.g * fc


# -------------------------------------------------------------------- spring
def test_spring_arm_settles_at_neutral_plus_u_over_k():
    k, neutral, u = 0.05, 0.3, 0.01
    plant = make_plant(spring=ArmSpring(stiffness=k, neutral=neutral),
                       arm_friction=JointFriction(viscous=0.02))
    states = plant.run([u] * samples(10.0))
    expected = neutral + u / k
    assert states[-1, 2] == pytest.approx(expected, rel=0.01)
    assert states[-samples(2.0):, 2].mean() == pytest.approx(expected, rel=0.01)


def test_spring_torque_sign():
    spring = ArmSpring(stiffness=0.05, neutral=0.3)
    assert spring.torque(0.3) == 0.0
    assert spring.torque(0.5) == pytest.approx(-0.01)
    assert spring.torque(0.1) == pytest.approx(0.01)


# ------------------------------------------------------------------ actuator
def test_actuator_gain():
    assert Actuator(gain=2.0).shape(0.1) == pytest.approx(0.2)
    assert Actuator(gain=0.5).shape(-0.4) == pytest.approx(-0.2)
    assert Actuator().shape(0.123) == 0.123


@pytest.mark.parametrize("u, expected", [
    (0.0, 0.0), (0.03, 0.0), (-0.03, 0.0), (0.05, 0.0), (-0.05, 0.0),
    (0.08, 0.03), (-0.08, -0.03), (1.0, 0.95),
])
def test_actuator_deadzone(u, expected):
    assert Actuator(deadzone=0.05).shape(u) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize("u, expected", [(0.1, 0.1), (0.2, 0.2), (0.5, 0.2), (-0.5, -0.2),
                                         (-0.2, -0.2), (1e9, 0.2)])
def test_actuator_saturation(u, expected):
    assert Actuator(limit=0.2).shape(u) == expected


def test_actuator_order_gain_then_deadzone_then_saturation():
    act = Actuator(gain=2.0, deadzone=0.1, limit=0.5)
    assert act.shape(0.04) == 0.0                       # 0.08 inside the dead zone
    assert act.shape(0.2) == pytest.approx(0.3)         # 0.4 - 0.1
    assert act.shape(-0.2) == pytest.approx(-0.3)
    assert act.shape(1.0) == 0.5                        # 1.9 saturated


def test_plant_applies_the_shaped_command():
    act = Actuator(gain=2.0, deadzone=0.1, limit=0.5)
    plant = make_plant(actuator=act)
    for u in (0.2, 0.04, -1.0, 0.3):
        plant.step(u)
        assert plant.applied_input == act.shape(u)


def test_actuator_delay_of_three_samples():
    rng = np.random.default_rng(1)
    commands = list(rng.uniform(-0.2, 0.2, 30))
    delayed = make_plant(actuator=Actuator(delay_samples=3))
    applied = []
    states = []
    for u in commands:
        delayed.step(u)
        applied.append(delayed.applied_input)
        states.append(delayed.state)
    assert applied == [0.0, 0.0, 0.0] + commands[:-3]
    # The dynamics see the delayed command: the same as an undelayed plant fed it.
    direct = make_plant().run([0.0, 0.0, 0.0] + commands[:-3])
    np.testing.assert_array_equal(np.array(states), direct)


# ------------------------------------------------------------------- sensors
FIXED_STATE = (0.3, 0.5, 1.0, -0.7)
N_MEAS = 20000


def measurements(plant: Plant, n: int = N_MEAS) -> np.ndarray:
    return np.array([plant.measure() for _ in range(n)])


def test_noise_has_the_seed_sigmas_and_no_bias():
    plant = make_plant(initial_state=FIXED_STATE, sensors=Sensors(noise_sigma=SEED_NOISE_SIGMA))
    m = measurements(plant)
    sigma = np.array(SEED_NOISE_SIGMA)
    np.testing.assert_allclose(m.std(axis=0, ddof=1), sigma, rtol=0.03)
    bias = np.abs(m.mean(axis=0) - np.array(FIXED_STATE))
    assert np.all(bias < 4.0 * sigma / math.sqrt(N_MEAS))
    # Channels are independent.
    corr = np.corrcoef(m.T)
    assert np.all(np.abs(corr[~np.eye(4, dtype=bool)]) < 0.05)


def test_noise_is_off_with_zero_sigmas():
    plant = make_plant(initial_state=FIXED_STATE)
    for _ in range(10):
        theta, theta_dot, phi, phi_dot = plant.measure()
        # theta goes through the wrap to (-pi, pi], exact up to its rounding.
        assert theta == pytest.approx(FIXED_STATE[0], rel=0, abs=1e-15)
        assert (theta_dot, phi, phi_dot) == FIXED_STATE[1:]


def test_offsets_shift_the_measured_angles_exactly():
    off_theta, off_phi = 0.01, -0.02
    exact = make_plant(initial_state=FIXED_STATE,
                       sensors=Sensors(noise_sigma=(0.0,) * 4, offset_theta=off_theta,
                                       offset_phi=off_phi))
    theta, theta_dot, phi, phi_dot = exact.measure()
    assert theta == pytest.approx(FIXED_STATE[0] + off_theta, rel=0, abs=1e-15)  # wrap rounding
    assert phi == FIXED_STATE[2] + off_phi
    assert (theta_dot, phi_dot) == (FIXED_STATE[1], FIXED_STATE[3])

    # With noise, the same seed: the mean moves by the offset and nothing else.
    plain = make_plant(initial_state=FIXED_STATE, sensors=Sensors(SEED_NOISE_SIGMA))
    shifted = make_plant(initial_state=FIXED_STATE,
                         sensors=Sensors(SEED_NOISE_SIGMA, offset_theta=off_theta,
                                         offset_phi=off_phi))
    shift = measurements(shifted, 5000).mean(axis=0) - measurements(plain, 5000).mean(axis=0)
    np.testing.assert_allclose(shift, [off_theta, 0.0, off_phi, 0.0], rtol=0, atol=1e-12)


def test_phi_encoder_quantisation():
    counts = 4096
    step = 2.0 * math.pi / counts
    plant = make_plant(sensors=Sensors(noise_sigma=(0.0,) * 4, counts_phi=counts))
    rng = np.random.default_rng(7)
    errors = []
    for phi in rng.uniform(-20.0, 20.0, N_MEAS):
        plant.reset((0.3, 0.0, float(phi), 0.0))
        measured = plant.measure()[2]
        n_steps = measured / step
        assert abs(n_steps - round(n_steps)) < 1e-9
        errors.append(measured - phi)
    errors = np.array(errors)
    assert np.max(np.abs(errors)) <= 0.5 * step * (1.0 + 1e-9)
    assert errors.std() == pytest.approx(step / math.sqrt(12.0), rel=0.05)
    assert abs(errors.mean()) < 0.05 * step
    # theta has no encoder here (counts_theta = 0): measured as is.
    assert plant.measure()[0] == pytest.approx(0.3, rel=0, abs=1e-15)


def test_theta_encoder_quantisation():
    counts = 2000
    step = 2.0 * math.pi / counts
    plant = make_plant(initial_state=(0.123456, 0.0, 0.0, 0.0),
                       sensors=Sensors(noise_sigma=(0.0,) * 4, counts_theta=counts))
    theta = plant.measure()[0]
    assert abs(theta / step - round(theta / step)) < 1e-9
    assert abs(theta - 0.123456) <= 0.5 * step


@pytest.mark.parametrize("true_theta, expected", [
    (math.pi, math.pi),
    (-math.pi, math.pi),
    (1.5 * math.pi, -0.5 * math.pi),
    (-1.5 * math.pi, 0.5 * math.pi),
    (7.0, 7.0 - 2.0 * math.pi),
    (0.2, 0.2),
])
def test_measured_theta_is_wrapped(true_theta, expected):
    plant = make_plant(initial_state=(true_theta, 0.0, 5.0, 0.0))
    theta, _, phi, _ = plant.measure()
    assert theta == pytest.approx(expected, abs=1e-12)
    assert -math.pi < theta <= math.pi
    assert phi == 5.0                    # phi is not wrapped


def test_measured_theta_is_wrapped_with_noise_over_many_turns():
    plant = make_plant(sensors=Sensors(SEED_NOISE_SIGMA))
    for theta in np.linspace(-30.0, 30.0, 301):
        plant.reset((float(theta), 0.0, 0.0, 0.0))
        measured = plant.measure()[0]
        assert -math.pi < measured <= math.pi
        assert abs(math.remainder(measured - theta, 2.0 * math.pi)) < 10 * SEED_NOISE_SIGMA[0]


# -------------------------------------------------------- invalid parameters
@pytest.mark.parametrize("kwargs", [
    dict(coulomb=-0.01), dict(viscous=-0.01), dict(stiction=-0.01),
    dict(stribeck_velocity=0.0), dict(stribeck_velocity=-1.0),
])
def test_joint_friction_refuses_invalid_values(kwargs):
    with pytest.raises(ValueError):
        JointFriction(**kwargs)


@pytest.mark.parametrize("kwargs", [
    dict(deadzone=-0.01), dict(limit=0.0), dict(limit=-1.0), dict(delay_samples=-1),
])
def test_actuator_refuses_invalid_values(kwargs):
    with pytest.raises(ValueError):
        Actuator(**kwargs)


def test_valid_values_are_accepted():
    JointFriction(coulomb=0.0, viscous=0.0, offset=-0.5, stiction=0.0)
    Actuator(deadzone=0.0, limit=math.inf, delay_samples=0)


@pytest.mark.parametrize("make", [
    lambda: JointFriction(coulomb=math.nan),
    lambda: JointFriction(viscous=math.nan),
    lambda: JointFriction(stiction=math.nan),
    lambda: JointFriction(offset=math.nan),
    lambda: JointFriction(stribeck_velocity=math.nan),
    lambda: Actuator(deadzone=math.nan),
    lambda: Actuator(limit=math.nan),
], ids=["coulomb", "viscous", "stiction", "offset", "stribeck", "deadzone", "limit"])
def test_nan_parameters_are_refused(make):
    # A NaN slips through "x < 0" checks; it would silently poison the state
    # (friction) or disable the saturation (limit).
    with pytest.raises(ValueError):
        make()
