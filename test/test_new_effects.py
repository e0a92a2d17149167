"""Three plant effects of issue 14: arm end stops, arm cogging, a motor lag.

Each is checked as a part (closed forms), in the simulator (the lag's step
response and its integration against a tight reference, energy with the
conservative ones), in the parameter table, and in the gap analysis' force
model (:func:`furuta_gap.model.joint_forces` against the simulator's own
one-step residual, on recordings made by ``furuta_sim.plant`` directly).
No ROS; the whole file takes a few seconds.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from furuta_common.params import ParamError
from furuta_gap.candidates import BY_NAME, MIN_STOP_STIFFNESS, VOCABULARY
from furuta_gap.cases import EFFECT_VALUES
from furuta_gap.data import Recording, usable_intervals
from furuta_gap.model import (applied_input, joint_forces, lag_states, make_context, noise_sigma,
                              one_step)
from furuta_sim.effects import Actuator, Cogging, EndStops, JointFriction, PlantEffects, Sensors
from furuta_sim.model import PendulumParameters, derivative, mass_matrix, total_energy
from furuta_sim.plant import HANGING_AT_REST, Plant
from furuta_sim.plant_params import PLANT_TABLE, effects_from_values, plant_from_values

P = PendulumParameters()
NO_NOISE = Sensors(noise_sigma=(0.0, 0.0, 0.0, 0.0))
H = 0.01
TAU = 0.007          # the validation case's lag: 0.7 of a sample


def make_plant(initial_state=HANGING_AT_REST, substeps=10, **parts) -> Plant:
    return Plant(P, PlantEffects(sensors=NO_NOISE, **parts), h=H, substeps=substeps,
                 initial_state=initial_state)


# ---------------------------------------------------------------- end stops
STOPS = EndStops(lower=-0.5, upper=0.8, stiffness=2.0, damping=0.1)


@pytest.mark.parametrize("phi, phi_dot, expected", [
    (0.0, 3.0, 0.0),                         # inside: nothing, whatever the speed
    (0.79, 1.0, 0.0),
    (0.9, 0.5, -2.0 * 0.1 - 0.1 * 0.5),      # beyond upper, pressing in
    (0.9, -0.5, -2.0 * 0.1 + 0.1 * 0.5),     # beyond upper, leaving: damper gives back
    (0.9, -3.0, 0.0),                        # leaving fast: the damper would pull, cut at 0
    (-0.7, -0.5, 2.0 * 0.2 + 0.1 * 0.5),     # below lower, pressing in
    (-0.7, 0.5, 2.0 * 0.2 - 0.1 * 0.5),
    (-0.7, 5.0, 0.0),                        # leaving fast
])
def test_end_stop_force_on_both_sides_and_inside(phi, phi_dot, expected):
    assert STOPS.torque(phi, phi_dot) == pytest.approx(expected, abs=1e-15)
    # Arrays give the same values as floats.
    array = STOPS.torque(np.array([phi, phi]), np.array([phi_dot, phi_dot]))
    np.testing.assert_allclose(array, expected, rtol=0, atol=1e-15)


def test_end_stop_can_only_push():
    rng = np.random.default_rng(1)
    phi = rng.uniform(-3.0, 3.0, 10000)
    phi_dot = rng.uniform(-20.0, 20.0, 10000)
    force = STOPS.torque(phi, phi_dot)
    assert np.all(force[phi > STOPS.upper] <= 0.0)
    assert np.all(force[phi < STOPS.lower] >= 0.0)
    assert np.all(force[(phi >= STOPS.lower) & (phi <= STOPS.upper)] == 0.0)
    assert np.any(force != 0.0)
    # Without stiffness and damping there is no stop.
    assert not EndStops().active and EndStops(stiffness=1.0).active
    assert EndStops().torque(150.0, 1.0) == 0.0 and STOPS.potential(0.1) == 0.0
    assert STOPS.potential(0.9) == pytest.approx(0.5 * 2.0 * 0.1 ** 2)


# ---------------------------------------------------------------- cogging
def test_cogging_torque_and_its_average_over_a_sweep():
    cog = Cogging(amplitude=0.01, periods=12, phase=0.5)
    for phi in (0.0, 0.3, -2.0, 7.0):
        assert cog.torque(phi) == pytest.approx(0.01 * math.sin(12 * phi + 0.5), abs=1e-15)
    phi = np.linspace(-3.0, 3.0, 7)
    np.testing.assert_allclose(cog.torque(phi), 0.01 * np.sin(12 * phi + 0.5), atol=1e-15)
    # The sweep average is the mean over a constant-speed pass (fine quadrature).
    for centre, sweep in ((0.2, 0.08), (1.0, -0.3), (2.0, 0.0)):
        s = np.linspace(-0.5, 0.5, 200001)
        mean = np.trapezoid(cog.torque(centre + s * sweep), s)
        assert float(cog.swept(centre, sweep)) == pytest.approx(mean, abs=1e-11)
    # The potential's slope is minus the torque.
    d = 1e-6
    for phi in (0.0, 0.4, 1.3):
        slope = (cog.potential(phi + d) - cog.potential(phi - d)) / (2 * d)
        assert -slope == pytest.approx(cog.torque(phi), abs=1e-9)


# ------------------------------------------------------------- the lag
def test_actuator_lag_closed_forms():
    act = Actuator(lag_s=TAU)
    assert act.lagged(1.0, 0.0, H) == pytest.approx(1.0 - math.exp(-H / TAU), abs=1e-15)
    mean = 1.0 - TAU / H * (1.0 - math.exp(-H / TAU))
    assert act.lag_mean(1.0, 0.0, H) == pytest.approx(mean, abs=1e-15)
    assert Actuator().lag_mean(0.3, 0.0, H) == 0.3 and Actuator().lag_decay(H) == 0.0
    arr = act.lag_mean(np.array([1.0, 2.0]), np.array([0.0, 2.0]), H)
    np.testing.assert_allclose(arr, [mean, 2.0], atol=1e-15)


def _step_response(substeps: int):
    """A step of 0.1 u from a lag state of 0, the pendulum held by its friction."""
    plant = make_plant(substeps=substeps, actuator=Actuator(lag_s=TAU),
                       pendulum_friction=JointFriction(coulomb=1.0))
    plant.reset(HANGING_AT_REST, lag_state=0.0)
    rows = []
    for _ in range(30):
        start = plant.lag_state
        plant.step(0.1)
        assert plant.stuck[0] and plant.state[0] == math.pi
        rows.append((start, plant.lag_state, plant.applied_input, plant.state[3]))
    return np.array(rows)


def test_lag_step_response_at_sample_times():
    """A step of u = 0.1 from a lag state of 0, with the pendulum held by its friction.

    The lag's output equals u (1 - exp(-t / tau)) at every sample and the
    sample's mean input u + (a - u) (tau / h) (1 - exp(-h / tau)), to 1e-12.
    The arm is then a pure inertia m22 (theta = pi): phi_dot = (g / m22) u
    (t - tau (1 - exp(-t / tau))). RK4 with the input at its stage times is
    Simpson's rule for that integral: its error is (dt^4 / 2880) times the
    input's third derivative's change, (g / m22) (dt^4 / 2880) (u / tau^3)
    (1 - exp(-t / tau)) (2e-8 rad/s at dt = 1 ms), and 16 times smaller at
    half the substep (fourth order); the measured error is that to 2 %.
    """
    u, m22 = 0.1, mass_matrix(P, math.pi)[2]
    t = np.arange(1, 31) * H
    errors = {}
    for substeps in (10, 20):
        rows = _step_response(substeps)
        start, lag, applied, rate = rows.T
        np.testing.assert_allclose(lag, u * (1.0 - np.exp(-t / TAU)), rtol=0, atol=1e-12)
        mean = u + (start - u) * TAU / H * (1.0 - math.exp(-H / TAU))
        np.testing.assert_allclose(applied, mean, rtol=0, atol=1e-12)
        exact = P.g / m22 * u * (t - TAU * (1.0 - np.exp(-t / TAU)))
        dt = H / substeps
        simpson = P.g / m22 * dt ** 4 / 2880.0 * u / TAU ** 3 * (1.0 - np.exp(-t / TAU))
        errors[substeps] = exact - rate
        np.testing.assert_allclose(errors[substeps], simpson, rtol=0.02, atol=1e-13)
    assert np.max(np.abs(errors[10])) < 3e-8


def test_zero_lag_is_the_plant_without_a_lag():
    """lag_s = 0: the very same numbers as the actuator without one (bit for bit)."""
    commands = 0.08 * np.sin(np.arange(300) * 0.07)
    runs = []
    for actuator in (Actuator(), Actuator(lag_s=0.0), Actuator(gain=1.0, lag_s=0.0)):
        plant = make_plant((2.5, 0.0, 0.0, 3.0), actuator=actuator)
        runs.append((plant.run(commands), plant.applied_input, plant.lag_state))
    for states, applied, lag in runs[1:]:
        assert np.array_equal(states, runs[0][0])
        assert applied == runs[0][1] == commands[-1] and lag == commands[-1]


def _lag_reference(x0, commands, tau, a0):
    """The plant with the lag as a fifth state, DOP853 at 1e-12, sample by sample."""
    y = np.array([*x0, a0], float)
    out = []
    for u in commands:
        def f(_, y, u=u):
            return [*derivative(P, tuple(y[:4]), y[4]), (u - y[4]) / tau]
        sol = solve_ivp(f, (0.0, H), y, method="DOP853", rtol=1e-12, atol=1e-12)
        y = sol.y[:, -1]
        out.append(y.copy())
    return np.array(out)


def test_lag_integration_against_a_tight_reference():
    """A large swing under a bang-bang command through a 7 ms lag, 2 s, against DOP853.

    The lagged input is evaluated at each RK4 stage's time, so the plant keeps
    RK4's fourth order: measured max |error| 4.5e-7, 2.9e-8, 1.9e-9 at 5, 10,
    20 substeps (the lag's fast transient after each command step, Simpson's
    error of its integral). The input's exact mean over each substep, held,
    would be 2.1e-4 at 10 substeps: the position's error then is first order.
    The lag's own output is exact (1e-16).
    """
    x0 = (2.5, 0.0, 0.0, 3.0)
    commands = 0.1 * np.sign(np.sin(np.arange(200) * 0.3)) + 0.02 * np.arange(200) / 200
    ref = _lag_reference(x0, commands, TAU, 0.0)
    errors = {}
    for substeps in (10, 20):
        plant = make_plant(x0, substeps=substeps, actuator=Actuator(lag_s=TAU))
        plant.reset(x0, lag_state=0.0)
        states, lags = [], []
        for u in commands:
            plant.step(float(u))
            states.append(plant.state)
            lags.append(plant.lag_state)
        errors[substeps] = np.abs(np.array(states) - ref[:, :4]).max()
        assert np.abs(np.array(lags) - ref[:, 4]).max() < 1e-12
    assert errors[10] < 1e-7
    assert 3.5 < math.log2(errors[10] / errors[20]) < 4.5


def test_reset_and_configure_keep_the_lag_state():
    plant = make_plant(actuator=Actuator(lag_s=TAU))
    assert plant.lag_state is None
    plant.step(0.05)                       # default: settled on the first command
    assert plant.applied_input == 0.05 and plant.lag_state == 0.05
    plant.reset(HANGING_AT_REST, lag_state=0.02)
    plant.step(0.02)
    assert plant.lag_state == 0.02         # settled: stays
    plant.step(0.1)
    lag = plant.lag_state
    plant.configure(PlantEffects(sensors=NO_NOISE, actuator=Actuator(lag_s=2 * TAU)))
    assert plant.lag_state == lag
    plant.step(0.1)
    assert plant.lag_state == pytest.approx(0.1 + (lag - 0.1) * math.exp(-H / (2 * TAU)))
    # Without a lag the output is the shaped command; a lag switched on starts there.
    plant.configure(PlantEffects(sensors=NO_NOISE, actuator=Actuator(gain=0.5)))
    plant.step(0.1)
    assert plant.lag_state == 0.05
    plant.configure(PlantEffects(sensors=NO_NOISE, actuator=Actuator(gain=0.5, lag_s=TAU)))
    plant.step(0.0)
    assert plant.lag_state == pytest.approx(0.05 * math.exp(-H / TAU))
    with pytest.raises(ValueError, match="lag_state"):
        plant.reset(HANGING_AT_REST, lag_state=math.nan)


# ---------------------------------------------------------------- energy
def test_stops_and_cogging_conserve_energy_in_free_motion():
    """No friction, stops without damping, cogging: the energy is conserved.

    E = T + V (rigid body, :func:`furuta_sim.model.total_energy`) plus g times
    the stops' potential k (phi - limit)^2 / 2 beyond a limit and the cogging's
    A cos(N phi + phase) / N. The arm starts at 3 rad/s and bounces between
    stops at -0.6 and 0.9 rad for 4 s, the pendulum swinging. Relative drift
    below 1e-8 (measured 1.9e-9; 2.7e-10 with the stops alone, 4e-11 with the
    cogging alone). The plant locates each crossing of a stop's limit (the
    force's kink); without that the drift was 5e-6.
    """
    stops = EndStops(lower=-0.6, upper=0.9, stiffness=0.5)
    cog = Cogging(amplitude=0.01, periods=12, phase=0.3)
    plant = make_plant((2.0, 0.0, 0.0, 3.0), end_stops=stops, cogging=cog)

    def energy(x):
        return total_energy(P, x) + P.g * (stops.potential(x[2]) + cog.potential(x[2]))

    e0 = energy(plant.state)
    drift, phis = 0.0, []
    for _ in range(400):
        plant.step(0.0)
        drift = max(drift, abs(energy(plant.state) - e0) / e0)
        phis.append(plant.state[2])
    bounces = np.sum(np.diff(np.sign(np.diff(phis))) != 0)
    assert max(phis) > 0.9 and min(phis) < -0.6 and bounces >= 4
    assert drift < 1e-8


# --------------------------------------------------------- parameter table
@pytest.mark.parametrize("changes, reason", [
    ({"end_stop.lower": 1.0, "end_stop.upper": 1.0}, "end_stop.lower .* must be below"),
    ({"end_stop.lower": 2.0, "end_stop.upper": 1.0}, "end_stop.lower .* must be below"),
    ({"end_stop.stiffness": -1.0}, r"end_stop.stiffness = -1 u/rad is out of range"),
    ({"end_stop.damping": 200.0}, "end_stop.damping = 200 .* out of range"),
    ({"end_stop.upper": 101.0}, "end_stop.upper .* out of range"),
    ({"cogging.amplitude": -0.1}, "cogging.amplitude .* out of range"),
    ({"cogging.periods": 0}, "cogging.periods = 0 is out of range"),
    ({"cogging.periods": 2.5}, "cogging.periods must be int"),
    ({"cogging.phase": float("nan")}, "not a finite"),
    ({"actuator.lag_s": 2.0}, r"actuator.lag_s = 2 s is out of range \[0, 1\]"),
    ({"actuator.lag_s": -0.001}, "actuator.lag_s .* out of range"),
])
def test_table_refuses_bad_values_with_a_reason(changes, reason):
    with pytest.raises(ParamError, match=reason):
        PLANT_TABLE.check(PLANT_TABLE.defaults(), changes, live=True)


def test_table_builds_the_new_parts_and_they_are_live():
    values = PLANT_TABLE.resolve({"end_stop.lower": -2.0, "end_stop.upper": 2.5,
                                  "end_stop.stiffness": 5.0, "end_stop.damping": 0.2,
                                  "cogging.amplitude": 0.003, "cogging.periods": 36,
                                  "cogging.phase": 1.0, "actuator.lag_s": 0.004})
    effects = effects_from_values(values)
    assert effects.end_stops == EndStops(-2.0, 2.5, 5.0, 0.2)
    assert effects.cogging == Cogging(0.003, 36, 1.0)
    assert effects.actuator.lag_s == 0.004
    # Defaults leave the plant as it was: no stops, no cogging, no lag.
    neutral = effects_from_values(PLANT_TABLE.resolve({}))
    assert not neutral.end_stops.active and neutral.cogging.amplitude == 0.0
    assert neutral.actuator.lag_s == 0.0
    # None is read-only: the plant node applies a change live (it rebuilds the
    # effects from the table on every change, SimPlantNode._apply).
    for name in ("end_stop.lower", "end_stop.upper", "end_stop.stiffness", "end_stop.damping",
                 "cogging.amplitude", "cogging.periods", "cogging.phase", "actuator.lag_s"):
        assert not PLANT_TABLE.spec(name).read_only
    merged = PLANT_TABLE.check(values, {"cogging.periods": 20}, live=True)
    assert effects_from_values(merged).cogging.periods == 20


@pytest.mark.parametrize("make", [
    lambda: EndStops(stiffness=-1.0), lambda: EndStops(damping=math.nan),
    lambda: EndStops(upper=math.inf), lambda: Cogging(amplitude=-0.1),
    lambda: Cogging(periods=0), lambda: Cogging(periods=2.5), lambda: Cogging(phase=math.nan),
    lambda: Actuator(lag_s=-0.1), lambda: Actuator(lag_s=math.nan),
])
def test_parts_refuse_invalid_values(make):
    with pytest.raises(ValueError):
        make()


# ------------------------------------------------ the gap's force model
#: A tenth of the seed's sensor noise: the force model's own error then shows
#: against a floor 100 times lower than at the seed's noise.
QUIET = {"noise.theta": 0.209e-4, "noise.theta_dot": 3.847e-4, "noise.phi": 2.282e-4,
         "noise.phi_dot": 1.585e-4}


def _recording(overrides: dict, seconds: float = 6.0, seed: int = 4):
    """A recording of ``furuta_sim.plant`` under a PD arm control, a tenth of the seed's noise.

    The arm follows a reference swinging +-1.3 rad (0.4 Hz) with the pendulum
    hanging: it sweeps several cogging periods, presses stops at +-1 rad and
    the command varies every sample (the lag). The PD acts on the measured
    state, as a controller would; the first command is 0 (what a delay's
    line holds before the recording).
    """
    values = PLANT_TABLE.resolve({**QUIET, **overrides, "seed": seed})
    plant = plant_from_values(values)
    n = int(round(seconds / H))
    t = np.arange(n + 1) * H
    x = np.empty((n + 1, 4))
    u = np.empty(n + 1)
    truth_lag = np.full(n + 1, np.nan)
    for k in range(n + 1):
        x[k] = plant.measure()
        reference = 1.3 * math.sin(2 * math.pi * 0.4 * t[k]) if k else 0.0
        u[k] = float(np.clip(0.2 * (reference - x[k, 2]) - 0.08 * x[k, 3], -0.3, 0.3)) if k else 0.0
        truth_lag[k] = plant.lag_state if plant.lag_state is not None else np.nan
        if k < n:
            plant.step(u[k])
    return Recording(t, x, u, np.zeros(n + 1, int)), values, truth_lag


NEW_EFFECTS = {
    "end_stop_arm": {"end_stop.lower": -1.0, "end_stop.upper": 1.0,
                     "end_stop.stiffness": 0.3, "end_stop.damping": 0.01},
    "cogging_arm": {"cogging.amplitude": 0.002, "cogging.periods": 12, "cogging.phase": 0.5},
    "motor_lag": {"actuator.lag_s": TAU},
    "motor_lag+delay": {"actuator.lag_s": TAU, "actuator.delay_samples": 2},
}


@pytest.mark.parametrize("effect", list(NEW_EFFECTS))
def test_force_model_predicts_the_simulator_residual(effect):
    """``joint_forces(truth) - joint_forces(nominal)`` removes >= 95 % of the residual's excess.

    As test_gap_core's test of the same name, on recordings of the simulator:
    the excess is the nominal simulator's weighted sum of squares above the
    noise floor; the truth's own simulator residual (started with the lag's
    state from the command history) is at the floor. At a tenth of the
    seed's noise the excess is 7 to 72 noise variances per sample; measured
    100.00, 100.02, 100.22 and 100.15 % removed (above 100 by the floor's
    own chance), truth mean z^2 within 0.05 of 1.
    """
    truth_over = NEW_EFFECTS[effect]
    rec, truth, _ = _recording(truth_over)
    nominal_over = {"actuator.delay_samples": truth_over.get("actuator.delay_samples", 0)}
    nominal = PLANT_TABLE.resolve({**QUIET, **nominal_over})
    ctx = make_context(usable_intervals(rec), nominal)
    w = 1.0 / noise_sigma(nominal, ctx)
    residual = one_step(nominal, ctx)
    change = joint_forces(truth, ctx) - joint_forces(nominal, ctx)
    n = ctx.intervals.n
    floor = 2.0 * n
    before = float(np.sum((residual * w) ** 2))
    after = float(np.sum(((residual - change) * w) ** 2))
    truth_chi = np.mean((one_step(truth, ctx) * w) ** 2, axis=0)
    removed = (before - after) / (before - floor)
    print(f"\n{effect}: nominal excess {before / floor - 1:.2f} noise variances per sample; "
          f"force model removes {100 * removed:.2f} %; truth simulator mean z^2 "
          f"{truth_chi.round(4)}")
    assert before > 2.0 * floor
    assert np.all(np.abs(truth_chi - 1.0) < 4.0 * math.sqrt(3.0 / n))
    assert removed >= 0.95


def test_lag_states_follow_the_plant_and_restart_after_an_unknown_command():
    """The recursion over the command history is the plant's own lag state at every sample.

    With a 2-sample delay in front of the lag: samples 0 and 1 apply commands
    from before the recording (unknown: no state). After an unknown command
    the lag is taken as settled on the next known shaped command.
    """
    over = {"actuator.lag_s": TAU, "actuator.delay_samples": 2}
    rec, values, truth_lag = _recording(over, seconds=4.0)
    iv = usable_intervals(rec)
    act = effects_from_values(values).actuator
    states = lag_states(act, iv)[iv.grid]
    assert np.isnan(states[:2]).all() and np.isfinite(truth_lag[1:]).all()
    np.testing.assert_allclose(states[2:], truth_lag[2:], rtol=0, atol=1e-15)
    assert np.abs(np.diff(states[2:])).max() > 0.005         # the lag moves
    # The input over each interval is the lag's mean from there.
    k = iv.k
    mean = act.lag_mean(act.shape(iv.command(k, 2)), truth_lag[k], H)
    np.testing.assert_allclose(applied_input(act, iv, k), mean, rtol=0, atol=1e-15)
    # Command 200 unknown: it is applied over sample 202 (the delay), whose
    # start state is still known; sample 203 starts settled on command 201.
    u = rec.u.copy()
    u[200] = np.nan
    damaged = usable_intervals(Recording(rec.t, rec.x, u, rec.mode))
    states = lag_states(act, damaged)[damaged.grid]
    np.testing.assert_allclose(states[2:203], truth_lag[2:203], rtol=0, atol=1e-15)
    assert states[203] == act.shape(u[201]) != truth_lag[203]
    assert abs(states[212] - truth_lag[212]) < 1e-3 * abs(states[203] - truth_lag[203])


# ----------------------------------------------------------- candidates
def test_candidates_and_validation_cases_of_the_new_effects():
    for name in ("end_stop_arm", "cogging_arm", "motor_lag"):
        c = BY_NAME[name]
        assert name in VOCABULARY and name in EFFECT_VALUES
        for key, (low, high) in zip(c.keys, c.bounds):
            spec = PLANT_TABLE.spec(key)
            assert spec.min_value <= low < high <= spec.max_value
        assert set(EFFECT_VALUES[name]) <= set(PLANT_TABLE.defaults())
    nominal = PLANT_TABLE.resolve({})
    scales = {"command": 0.1, "command_peak": 0.15, "phi": 5.4}
    # End stops: one limit at a time, inside the arm's range, at the least stiffness.
    stops = BY_NAME["end_stop_arm"].starts(nominal, scales)
    assert all(s[2] == MIN_STOP_STIFFNESS for s in stops)
    assert all((s[0] == -100.0) != (s[1] == 100.0) for s in stops)
    ranged = BY_NAME["end_stop_arm"].starts(nominal, {**scales, "phi_min": 0.0, "phi_max": 6.6})
    assert all(0.0 < s[1] < 6.6 for s in ranged if s[0] == -100.0)
    assert all(0.0 < s[0] < 6.6 for s in ranged if s[1] == 100.0)
    # Cogging: three phases a third of a period apart, within the searched range.
    cog = BY_NAME["cogging_arm"]
    phases = sorted(s[1] for s in cog.starts(nominal, scales))
    assert np.allclose(np.diff(phases), 2 * math.pi / 3)
    assert all(cog.bounds[1][0] < p < cog.bounds[1][1] for p in phases)
    # The validation end stops: the upper one pressed by gap's arm steps, not by
    # the swing-up that starts at 0; the lower one by identify's staircase and
    # ramps to -1 rad, which gap's arm never reaches (see furuta_gap.cases).
    stop = EFFECT_VALUES["end_stop_arm"]
    assert stop["end_stop.upper"] > 5.9 and -1.0 < stop["end_stop.lower"] < -0.5
    values = PLANT_TABLE.resolve(EFFECT_VALUES["end_stop_arm"])
    assert effects_from_values(values).end_stops.active
