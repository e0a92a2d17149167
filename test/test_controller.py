"""The mode-switching controller, offline on the plant model (no ROS).

Plants are built from params/furuta_sim.yaml (the frictionless plant with
the seed's noise) and, where said, params/seed_like_plant.yaml on top (arm
friction). The controller runs on its defaults (the seed design) unless a
test changes a row with CONTROL_TABLE.resolve.
"""
import math

import numpy as np
import pytest

from conftest import PARAMS
from furuta_common.params import load_yaml_parameters
from furuta_control.control_params import CONTROL_TABLE, config_from_values
from furuta_control.controller import BALANCE, FAULT, SWING_UP, Controller
from furuta_control.offline import run_closed_loop
from furuta_control.reference import ReferenceProfile
from furuta_friction.models import evaluate
from furuta_sim.model import PendulumParameters, wrap_angle
from furuta_sim.plant_params import PLANT_TABLE, plant_from_values

NO_NOISE = {"noise.theta": 0.0, "noise.theta_dot": 0.0, "noise.phi": 0.0, "noise.phi_dot": 0.0}
HANGING = [math.pi, 0.0, 0.0, 0.0]
SEED_LIKE_FRICTION = (0.03, 0.002, 0.003)   # coulomb, viscous, offset of seed_like_plant.yaml
#: Unit tests that set a reference take it at once, not profiled: with these
#: limits the profile reaches any step below 10 rad in one sample and stops
#: on it (velocity 0, so u_ff = l_r r); test_fast_ref_is_an_immediate_step.
FAST_REF = {"reference.rate_limit": 1000.0, "reference.accel_limit": 1e6}


def plant_values(seed_like=False, **overrides):
    files = [PARAMS / "furuta_sim.yaml"]
    if seed_like:
        files.append(PARAMS / "seed_like_plant.yaml")
    values = load_yaml_parameters(files, "furuta_sim")
    values.update(overrides)
    return PLANT_TABLE.resolve(values)


def make_plant(seed_like=False, **overrides):
    return plant_from_values(plant_values(seed_like, **overrides))


def config(**changes):
    return config_from_values(CONTROL_TABLE.resolve(changes))


class Recorder(Controller):
    """A Controller that keeps every ControlOutput (and the state it was given)."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.outputs, self.inputs = [], []

    def step(self, x, reference=0.0):
        out = super().step(x, reference)
        self.outputs.append(out)
        self.inputs.append(x)
        return out


def wrapped(thetas):
    return np.array([wrap_angle(float(t)) for t in thetas])


def caught_controller(cfg, x=(0.0, 0.0, 0.0, 0.0)):
    """A controller put in BALANCE by one sample inside the catch region.

    The region is the (theta, theta_dot) ellipse with |phi_dot| <= catch.phi_dot
    and |L0 theta + L1 theta_dot| <= catch.max_command: theta = theta_dot = 0
    is inside, theta = 0.2 alone is not (|L0 0.2| = 4.5 u).
    """
    c = Controller(cfg)
    out = c.step(x)
    assert out.caught and c.mode == BALANCE
    return c


# --------------------------------------------------------------------------- swing-up
def test_swingup_energy_levels():
    swing = config().swing
    assert swing.energy(math.pi, 0.0) == pytest.approx(-2.0)
    assert swing.energy(-math.pi, 0.0) == pytest.approx(-2.0)
    assert swing.energy(0.0, 0.0) == 0.0
    # the separatrix: upright energy with the speed of the homoclinic orbit
    assert swing.energy(math.pi / 2, swing.omega * math.sqrt(2.0)) == pytest.approx(0.0)
    # E/d is the plant's pendulum energy over d
    from furuta_sim.model import pendulum_energy
    p = PendulumParameters()
    assert swing.energy(2.0, 3.0) == pytest.approx(pendulum_energy(p, 2.0, 3.0) / p.d)


def _swing_energy(sign, x0, seconds=5.0):
    """E/d along a run of sign * (the swing-up law) on the frictionless, noise-free plant."""
    swing = config().swing
    plant = make_plant(**NO_NOISE, initial_state=list(x0))
    energies = []
    for _ in range(int(round(seconds / plant.h))):
        theta, theta_dot, _, _ = plant.measure()
        plant.step(sign * swing.command(theta, theta_dot))
        energies.append(swing.energy(plant.state[0], plant.state[1]))
    return np.array(energies)


@pytest.mark.parametrize("x0", [HANGING, (math.pi + 0.05, 0.0, 0.0, 0.0),
                                (math.pi - 0.1, 0.3, 0.0, 0.0), (math.pi + 0.2, -0.4, 0.1, 0.2)])
def test_swingup_sign_pumps_energy_in(x0):
    # NOTES.md: verify the sign of eq. 8 in simulation. Measured: above -0.2
    # after 0.34 s from hanging at rest; the negated law stays below -1.99.
    right = _swing_energy(+1.0, x0)
    wrong = _swing_energy(-1.0, x0)
    assert right[0] < -1.8 and wrong[0] < -1.8
    assert right.max() > -0.2, f"the law only reached E/d = {right.max():.3f} in 5 s"
    assert wrong.max() < -1.5, f"the negated law reached E/d = {wrong.max():.3f}"


def test_swingup_kick_and_bang_bang():
    swing = config().swing
    assert swing.command(math.pi, 0.0) == swing.gain              # start kick at rest
    assert swing.command(math.pi - 0.05, 0.01) == swing.gain
    # hanging, moving: u = gain sign(cos theta theta_dot E/d); cos < 0, E < 0
    assert swing.command(math.pi, 1.0) == swing.gain
    assert swing.command(math.pi, -1.0) == -swing.gain
    assert swing.command(0.0, 0.0) == 0.0                          # upright at rest: E = 0


def test_controller_swings_up_with_the_law():
    c = Recorder(config())
    run_closed_loop(make_plant(True), c, 1.0)
    swing = c.config.swing
    for x, out in zip(c.inputs, c.outputs):
        assert out.mode == SWING_UP
        assert out.u_swing == swing.command(x[0], x[1], x[3])
        assert out.u == out.u_swing
        assert out.energy == pytest.approx(swing.energy(x[0], x[1]))


# --------------------------------------------------------------------------- modes
@pytest.fixture(scope="module")
def seed_like_run():
    """Hanging at rest on the seed-like plant, 36 s (measured: caught at 2.41 s)."""
    c = Recorder(config())
    run = run_closed_loop(make_plant(True), c, 36.0)
    return run, c


def test_caught_within_5_s_and_held(seed_like_run):
    run, _ = seed_like_run
    assert run.catch_time is not None and run.catch_time < 5.0
    held = (run.t >= run.catch_time + 0.5) & (run.t <= run.catch_time + 30.5)
    assert run.t[-1] >= run.catch_time + 30.5 - 1e-9
    theta = wrapped(run.true[held, 0])
    assert np.abs(theta).max() < 0.05          # measured 0.036 rad (in the first s), then 0.002
    assert np.all(run.mode[run.t >= run.catch_time] == BALANCE)


def test_catch_only_inside_the_ellipse(seed_like_run):
    run, c = seed_like_run
    cfg = c.config

    def inside(x):
        return (x[0] / cfg.catch_theta) ** 2 + (x[1] / cfg.catch_theta_dot) ** 2 <= 1.0

    def in_region(x):
        return (inside(x) and abs(x[3]) <= cfg.catch_phi_dot
                and abs(cfg.L[0] * x[0] + cfg.L[1] * x[1]) <= cfg.catch_max_command)

    caught = [k for k, out in enumerate(c.outputs) if out.caught]
    assert len(caught) == 1 and run.mode[caught[0]] == BALANCE
    assert inside(run.measured[caught[0]]) and in_region(run.measured[caught[0]])
    assert c.in_catch_region(*run.measured[caught[0], [0, 1, 3]])
    # every swing-up sample was outside the catch region (else it would have been caught)
    swing = np.flatnonzero(run.mode == SWING_UP)
    assert swing.size > 50
    assert not any(in_region(run.measured[k]) for k in swing)
    assert not any(c.in_catch_region(*run.measured[k, [0, 1, 3]]) for k in swing)


def test_catch_region_needs_a_slow_arm_and_a_command_the_lqr_can_follow():
    cfg = config()
    assert (cfg.catch_phi_dot, cfg.catch_max_command) == (5.0, 1.0)      # the defaults
    L0, L1 = cfg.L[0], cfg.L[1]
    c = Controller(cfg)
    assert c.in_catch_region(0.0, 0.0) and c.in_catch_region(0.0, 0.0, 0.0)
    # the ellipse alone is not enough: theta = 0.2 at rest asks |L0 0.2| = 4.5 u
    assert (0.2 / cfg.catch_theta) ** 2 <= 1.0 and abs(L0 * 0.2) > cfg.catch_max_command
    assert not c.in_catch_region(0.2, 0.0)
    # ... but moving toward the top, the pendulum part of the command is small
    toward = -L0 * 0.2 / L1                                   # L0 0.2 + L1 theta_dot = 0
    assert (0.2 / cfg.catch_theta) ** 2 + (toward / cfg.catch_theta_dot) ** 2 <= 1.0
    assert c.in_catch_region(0.2, toward) and not c.in_catch_region(0.2, -toward)
    # the command bound is |L0 theta + L1 theta_dot| <= catch.max_command, both signs
    edge = cfg.catch_max_command / abs(L0)
    assert c.in_catch_region(0.999 * edge, 0.0) and c.in_catch_region(-0.999 * edge, 0.0)
    assert not c.in_catch_region(1.001 * edge, 0.0) and not c.in_catch_region(-1.001 * edge, 0.0)
    # the arm must be slow: |phi_dot| <= catch.phi_dot, both signs
    assert c.in_catch_region(0.0, 0.0, 5.0) and c.in_catch_region(0.0, 0.0, -5.0)
    assert not c.in_catch_region(0.0, 0.0, 5.01) and not c.in_catch_region(0.0, 0.0, -5.01)
    # outside the ellipse nothing is caught, even with the arm at rest and no command
    theta = 0.28
    zero_command = -L0 * theta / L1
    assert (theta / cfg.catch_theta) ** 2 + (zero_command / cfg.catch_theta_dot) ** 2 > 1.0
    assert L0 * theta + L1 * zero_command == pytest.approx(0.0, abs=1e-12)
    assert not c.in_catch_region(theta, zero_command, 0.0)
    # step() uses the whole region: a fast arm or a large command stays in swing-up
    assert c.step((0.0, 0.0, 0.0, 6.0)).mode == SWING_UP
    assert c.step((0.2, 0.0, 0.0, 0.0)).mode == SWING_UP
    out = c.step((0.2, toward, 0.0, 4.0))
    assert out.caught and out.mode == BALANCE
    # the rows change the bounds
    loose = Controller(config(**{"catch.phi_dot": 10.0, "catch.max_command": 5.0}))
    assert loose.in_catch_region(0.2, 0.0, 6.0)


def test_phi_offset_is_the_arm_angle_at_the_catch(seed_like_run):
    run, _ = seed_like_run
    k = int(np.flatnonzero(run.mode == BALANCE)[0])
    assert run.phi_offset[k] == run.measured[k, 2]
    assert abs(run.phi_offset[k]) > 0.5          # the arm moved during the swing-up (7.6 rad)
    np.testing.assert_array_equal(run.phi_offset[k:], run.phi_offset[k])
    np.testing.assert_array_equal(run.phi_offset[:k], 0.0)
    # balanced about the catch position: the arm stays near it
    late = run.t > run.catch_time + 10.0
    assert np.abs(run.true[late, 2] - run.phi_offset[late]).max() < 0.1


def test_reference_profile_starts_at_the_arm_velocity_at_the_catch(seed_like_run):
    # At the catch the profile starts at the arm's position relative to the
    # catch (0: phi is reset) and its measured velocity, then runs on its own.
    run, c = seed_like_run
    cfg = c.config
    k = int(np.flatnonzero(run.mode == BALANCE)[0])
    assert c.outputs[k].caught
    phi_dot = run.measured[k, 3]
    assert abs(phi_dot) > 0.1                    # the arm was moving (measured 0.52 rad/s)
    profile = ReferenceProfile(cfg.reference_rate, cfg.reference_accel)
    profile.start(0.0, phi_dot)
    for out in c.outputs[k:]:
        r, r_dot = profile.advance(0.0, cfg.h)
        assert (out.reference, out.reference_velocity) == (r, r_dot)
        assert out.u_ff == pytest.approx(cfg.l_r * r + cfg.L[3] * r_dot, abs=1e-15)
    first = c.outputs[k]
    assert first.reference_velocity == pytest.approx(phi_dot - math.copysign(
        cfg.reference_accel * cfg.h, phi_dot))
    # back on the requested reference (0) and stopped there
    assert c.outputs[-1].reference == 0.0 and c.outputs[-1].reference_velocity == 0.0


def test_no_phi_reset_keeps_offset_zero():
    c = Controller(config(reset_phi_at_catch=False))
    run = run_closed_loop(make_plant(True), c, 8.0)
    assert run.catch_time is not None
    np.testing.assert_array_equal(run.phi_offset, 0.0)


def test_falling_returns_to_swing_up_unit():
    cfg = config(**{"integral.enabled": True})
    c = caught_controller(cfg)
    c.step((0.0, 0.0, -0.2, 0.0))
    assert c.integral != 0.0
    out = c.step((cfg.fall_theta - 0.01, 0.0, 0.0, 0.0))
    assert out.mode == BALANCE
    out = c.step((-(cfg.fall_theta + 0.01), 0.0, 0.0, 0.0))
    assert out.mode == SWING_UP and c.mode == SWING_UP
    assert c.integral == 0.0
    assert out.u == cfg.swing.command(-(cfg.fall_theta + 0.01), 0.0)
    # outside the ellipse it stays in swing-up, even below the fall angle
    assert c.step((0.5, 0.0, 0.0, 0.0)).mode == SWING_UP


def test_falling_returns_to_swing_up_closed_loop():
    # A command limit far too small to balance: it falls, and the first sample
    # with |theta| beyond the fall angle is back in swing-up. The start is
    # caught: |L0 0.04| = 0.9 u is within catch.max_command (0.05 would not be).
    cfg = config(command_limit=0.01)
    assert abs(cfg.L[0] * 0.04) <= cfg.catch_max_command < abs(cfg.L[0] * 0.05)
    plant = make_plant(**NO_NOISE, initial_state=[0.04, 0.0, 0.0, 0.0])
    run = run_closed_loop(plant, Controller(cfg), 3.0)
    assert run.mode[0] == BALANCE
    beyond = np.flatnonzero(np.abs(run.measured[:, 0]) > cfg.fall_theta)
    assert beyond.size
    first = int(beyond[0])
    assert np.all(run.mode[:first] == BALANCE)
    assert run.mode[first] == SWING_UP


# --------------------------------------------------------------------------- robustness
ROBUST_CASES = 50
ROBUST_SEED = 20240601


def _robust_draws():
    rng = np.random.default_rng(ROBUST_SEED)
    draws = []
    for _ in range(ROBUST_CASES):
        x0 = [math.pi + rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5),
              rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)]
        factors = dict(zip(("l", "M", "J", "Jp"), rng.uniform(0.8, 1.2, size=4)))
        draws.append((x0, factors))
    return draws


def _robust_case(index, x0, factors, cfg):
    """(passed, description) of one draw: caught within 10 s and held 10 s."""
    nominal = plant_values(True)
    scaled = {f"model.{k}": nominal[f"model.{k}"] * f for k, f in factors.items()}
    plant = make_plant(True, initial_state=x0, seed=index, **scaled)
    c = Controller(cfg)
    catch = []

    def stop(t, _x):
        if not catch and c.mode == BALANCE:
            catch.append(t)
        return (t >= catch[0] + 10.0) if catch else (t >= 10.0)

    run = run_closed_loop(plant, c, 21.0, stop=stop)
    ct = run.catch_time
    if ct is None or ct > 10.0:
        faults = np.flatnonzero(run.mode == FAULT)
        why = "not caught in 10 s"
        if faults.size:
            why += f" (arm-limit fault at {run.t[faults[0]]:.2f} s)"
        return False, why
    after = run.t >= ct
    k = int(np.flatnonzero(run.mode == BALANCE)[0])
    phi_dot = run.measured[k, 3]
    left = np.flatnonzero(run.mode[after] != BALANCE)
    if left.size:
        return False, (f"caught at {ct:.2f} s with phi_dot {phi_dot:+.2f} rad/s, left balance "
                       f"after {run.t[after][left[0]] - ct:.2f} s")
    held = (run.t >= ct + 1.0) & (run.t <= ct + 10.0)
    worst = np.abs(wrapped(run.true[held, 0])).max()
    if worst >= 0.05 or run.t[-1] < ct + 10.0 - 1e-9:
        return False, f"caught at {ct:.2f} s, |theta| reached {worst:.3f} rad"
    return True, f"caught at {ct:.2f} s, max |theta| {worst:.4f} rad"


@pytest.mark.parametrize("count", [pytest.param(10, id="quick"),
                                   pytest.param(ROBUST_CASES, id="full", marks=pytest.mark.slow)])
def test_offline_robustness_over_50_draws(count):
    # Issue requirement: >= 98 % of 50 draws near hanging, with l, M, J, Jp of
    # the plant each scaled by U(0.8, 1.2) (the controller keeps the nominal
    # model), seed-like friction and noise, caught within 10 s and held 10 s.
    #
    # Measured with the default controller (numpy seed 20240601): 50 of 50
    # pass. On held-out draws (numpy seeds 6-10, 50 draws each): 248/250.
    # Seeds 1-5 were used to choose catch.max_command and safety.arm_limit:
    # 249/250 there. The 3 failures over seeds 1-10: one draw not caught within
    # 10 s, two caught with |phi_dot| 3.8 and 4.9 rad/s and dropped within
    # 0.7 s. (Before the catch needed a slow arm and a followable
    # command, with swingup.gain 0.2 and a 20 rad arm limit: 29/50, the
    # failures arm-limit faults during the swing-up and catches with the arm
    # moving fast that the saturated LQR dropped.)
    # quick: the first 10 of the same draws, every one caught and held.
    cfg = config()
    draws = _robust_draws()[:count]
    results = [_robust_case(i, x0, f, cfg) for i, (x0, f) in enumerate(draws)]
    passed = sum(ok for ok, _ in results)
    print(f"\nrobustness: {passed}/{count} caught within 10 s and held")
    failures = [f"draw {i}: x0=({', '.join(f'{v:.3f}' for v in x0)}) "
                f"scale=({', '.join(f'{k}={v:.3f}' for k, v in fac.items())}): {why}"
                for i, ((x0, fac), (ok, why)) in enumerate(zip(draws, results))
                if not ok]
    for line in failures:
        print(line)
    assert passed >= 0.98 * count, (
        f"only {passed}/{count} draws caught and held:\n" + "\n".join(failures))


# --------------------------------------------------------------------------- integral action
def _arm_error_after_settling(integral):
    # Upright at start: a constant bias on a frictionless arm spins it during a
    # swing-up; this is about the integral, not the swing-up.
    plant = make_plant(initial_state=[0.0, 0.0, 0.0, 0.0], **{"arm_friction.offset": 0.01})
    c = Controller(config(**{"integral.enabled": integral}))
    run = run_closed_loop(plant, c, 40.0)
    assert run.catch_time is not None and run.catch_time < 5.0
    assert np.all(run.mode[run.t >= run.catch_time] == BALANCE)
    late = run.t > run.catch_time + 20.0
    return float(np.mean(run.true[late, 2] - run.phi_offset[late])), c


def test_integral_action_removes_a_constant_offset():
    without, c0 = _arm_error_after_settling(False)
    with_int, c1 = _arm_error_after_settling(True)
    print(f"\nmean arm error: without integral {without:.2e} rad, with {with_int:.2e} rad")
    # P-only: u = -L[2] phi must hold the 0.01 offset: phi = 0.01 / |L[2]| = 0.00395 rad
    assert without == pytest.approx(0.01 / abs(c0.config.L[2]), rel=0.1)
    assert abs(with_int) < abs(without) / 20.0         # measured 5.6e-5 vs 3.9e-3
    # the integral holds the offset as a reference correction of -phi_P
    assert c1.integral == pytest.approx(-without, rel=0.2)
    assert c0.integral == 0.0


def test_integral_is_clamped_to_its_limit():
    cfg = config(**{"integral.enabled": True, "integral.Ti": 0.05, "integral.limit": 0.05,
                    "command_limit": 10.0}, **FAST_REF)
    c = caught_controller(cfg)
    values = []
    for _ in range(20):
        out = c.step((0.0, 0.0, 0.0, 0.0), reference=0.5)
        assert abs(out.u) < cfg.command_limit            # not saturated
        values.append(out.integral)
    assert max(values) == cfg.integral_limit
    assert all(abs(v) <= cfg.integral_limit for v in values)
    out = c.step((0.0, 0.0, 0.0, 0.0), reference=0.5)
    assert out.u_int == pytest.approx(cfg.l_r * cfg.integral_limit)


def test_integral_does_not_wind_up_while_saturated():
    cfg = config(**{"integral.enabled": True, "integral.Ti": 0.05, "integral.limit": 0.5,
                    "command_limit": 0.001}, **FAST_REF)
    c = caught_controller(cfg)
    for _ in range(200):
        out = c.step((0.0, 0.0, 0.0, 0.0), reference=0.5)   # u_raw = l_r 0.5 = -1.27
        assert abs(out.u) == cfg.command_limit
        assert c.integral == 0.0                              # would push u further down
    for _ in range(200):
        out = c.step((0.0, 0.0, 0.3, 0.0), reference=0.0)   # u_raw = -L[2] 0.3 = +0.76
        assert out.u == cfg.command_limit
        assert c.integral == 0.0
    # saturated, but integrating unwinds the command: that is allowed, and clamped
    values = []
    for _ in range(200):
        out = c.step((0.1, 0.0, -0.2, 0.0), reference=0.0)  # u_raw = +1.74, error +0.2
        assert out.u == cfg.command_limit
        values.append(c.integral)
    assert values[0] > 0.0
    assert max(values) == cfg.integral_limit
    assert all(0.0 < v <= cfg.integral_limit for v in values)


def test_integral_stays_within_its_limit_over_a_saturating_run():
    cfg = config(**{"integral.enabled": True, "integral.Ti": 0.2, "integral.limit": 0.2,
                    "command_limit": 0.5}, **FAST_REF)
    c = Recorder(cfg)
    run = run_closed_loop(make_plant(True), c, 15.0,
                          reference=lambda t: 0.5 if t >= 6.0 else 0.0)
    assert run.catch_time is not None and run.catch_time < 5.0
    integrals = np.array([o.integral for o in c.outputs])
    u = np.array([o.u for o in c.outputs])
    assert np.abs(integrals).max() <= cfg.integral_limit
    saturated = np.abs(u) >= cfg.command_limit
    assert saturated[run.t >= 6.0].any()
    # while saturated, the integral never moves in the direction that deepens it
    checked = 0
    for k in np.flatnonzero(saturated[1:]) + 1:
        o = c.outputs[k]
        if o.mode == BALANCE and c.outputs[k - 1].mode == BALANCE and not o.caught:
            raw = o.u_lqr + o.u_ff + o.u_int + o.u_comp
            change = (integrals[k] - integrals[k - 1]) * cfg.l_r
            assert change * raw <= 0.0
            checked += 1
    assert checked > 0


# --------------------------------------------------------------------------- reference
@pytest.mark.parametrize("target", [0.5, -0.5])
def test_reference_feedforward_moves_the_arm(target):
    # The frictionless plant (exact tracking, no friction offset), started
    # upright and caught at once: from hanging at rest it is not caught with
    # the default swing-up gain 0.15 (the arm spins up to over 10 rad/s, the
    # pendulum stays beyond 0.5 rad of the top and the 50 rad arm limit
    # latches at 5.5 s); the swing-up is tested on the seed-like plant.
    step_at = 8.0
    c = Controller(config())
    run = run_closed_loop(make_plant(initial_state=[0.0, 0.0, 0.0, 0.0]), c, 20.0,
                          reference=lambda t: target if t >= step_at else 0.0)
    assert run.catch_time is not None and run.catch_time < step_at - 3.0
    assert np.all(run.mode[run.t >= run.catch_time] == BALANCE)
    arm = run.true[:, 2] - run.phi_offset
    settled = run.t >= step_at + 2.0
    assert np.abs(arm[settled] - target).max() < 0.02 * abs(target)
    assert abs(np.mean(arm[settled]) - target) < 0.002 * abs(target)
    before = (run.t > run.catch_time + 3.0) & (run.t < step_at)
    assert np.abs(arm[before]).max() < 0.02


def _profile_run(start, target, seconds=5.0, speed=2.0, accel=2.0, h=0.01):
    """(positions, velocities) of a ReferenceProfile, the start sample first."""
    profile = ReferenceProfile(speed, accel)
    profile.start(*start)
    samples = [start] + [profile.advance(target, h) for _ in range(int(round(seconds / h)))]
    r, v = np.array(samples).T
    return r, v


def _arrival(r, v, target):
    """Index of the first sample from which the profile rests exactly on target."""
    off = np.flatnonzero((r != target) | (v != 0.0))
    assert off.size < r.size, "never on the target"
    return int(off[-1]) + 1


@pytest.mark.parametrize("target", [0.5, -0.5, math.pi, -3.0, 0.001])
def test_reference_profile_step_is_a_limited_move_that_stops_on_target(target):
    speed, accel, h = 2.0, 2.0, 0.01                 # the defaults of the table
    defaults = CONTROL_TABLE.defaults()
    assert (defaults["reference.rate_limit"], defaults["reference.accel_limit"]) == (speed, accel)
    r, v = _profile_run((0.0, 0.0), target, speed=speed, accel=accel, h=h)
    # never faster than the speed limit, never a velocity change beyond accel h
    assert np.abs(v).max() <= speed
    assert np.abs(np.diff(v)).max() <= accel * h * (1 + 1e-12)
    # it starts at full acceleration toward the target
    assert v[1] == pytest.approx(math.copysign(min(accel * h, speed), target))
    # stops exactly on the target and stays there (no chatter)
    k = _arrival(r, v, target)
    np.testing.assert_array_equal(r[k:], target)
    np.testing.assert_array_equal(v[k:], 0.0)
    # about in the minimum time of a move with these limits (triangle or trapezoid)
    d = abs(target)
    t_min = d / speed + speed / accel if d >= speed ** 2 / accel else 2.0 * math.sqrt(d / accel)
    near = np.flatnonzero(np.abs(r - target) <= 1e-3 * max(d, 1.0))
    assert near[0] * h <= t_min + 2 * h                  # measured 0.93 s for 0.5 (t_min 1 s)
    assert k * h <= t_min + 0.3                          # measured 1.18 s for 0.5, 2.78 s for pi
    if d > speed ** 2 / accel:                           # a trapezoid: cruises at the limit
        cruise = np.flatnonzero(np.abs(v) == speed)
        assert cruise.size * h == pytest.approx(d / speed - speed / accel, abs=3 * h)


@pytest.mark.parametrize("target", [0.5, math.pi])
def test_reference_profile_from_rest_does_not_pass_the_target(target):
    # The old rate limiter never went beyond the requested reference; a
    # trapezoidal move from rest does not either, since the braking curve is
    # the discrete one (it passed 0.5 by 5.0e-3 rad with the continuous one).
    r, _ = _profile_run((0.0, 0.0), target)
    assert r.max() <= target + 1e-9


@pytest.mark.parametrize("v0", [5.0, -5.0, 3.0, 0.5])
def test_reference_profile_started_at_a_velocity_brakes_at_the_accel_limit(v0):
    # The catch: the arm moving at phi_dot (up to catch.phi_dot = 5 rad/s,
    # beyond the speed limit) and the requested reference 0.
    speed, accel, h = 2.0, 2.0, 0.01
    r, v = _profile_run((0.0, v0), 0.0, seconds=8.0, speed=speed, accel=accel, h=h)
    assert r[0] == 0.0 and v[0] == v0
    # braking at exactly the limit until the velocity has turned round
    turn = int(np.flatnonzero(v * v0 <= 0.0)[0])
    np.testing.assert_allclose(np.diff(v[:turn]), -math.copysign(accel * h, v0), rtol=1e-9)
    assert turn * h == pytest.approx(abs(v0) / accel, abs=2 * h)
    # so it runs on for v0^2 / (2 accel), the shortest stop within the limit
    far = np.abs(r).max()
    assert far == pytest.approx(v0 ** 2 / (2 * accel), abs=abs(v0) * h)
    assert np.all(r[:turn] * v0 >= 0.0)                  # running on in the arm's direction
    # never faster than the start, never a velocity change beyond accel h; once
    # below the speed limit it stays below it
    assert np.abs(v).max() <= abs(v0)
    assert np.abs(np.diff(v)).max() <= accel * h * (1 + 1e-12)
    slow = np.flatnonzero(np.abs(v) <= speed)[0]
    assert np.abs(v[slow:]).max() <= speed
    # and comes back to the reference, stopping exactly on it
    k = _arrival(r, v, 0.0)
    assert k < r.size - 1
    np.testing.assert_array_equal(r[k:], 0.0)


def test_reference_profile_without_accel_limit_is_a_rate_limiter():
    # ControllerConfig's default (accel_limit inf): a ramp of speed h per sample.
    speed, h = 2.0, 0.01
    r, v = _profile_run((0.0, 0.0), 0.5, seconds=0.3, speed=speed, accel=math.inf, h=h)
    step = speed * h
    assert r[1] == pytest.approx(step)
    np.testing.assert_allclose(np.diff(r[:25]), step, rtol=1e-9)
    np.testing.assert_allclose(v[1:25], speed, rtol=1e-9)
    assert r[-1] == 0.5 and r.max() == 0.5 and v[-1] == 0.0


def test_fast_ref_is_an_immediate_step():
    cfg = config(**FAST_REF)
    c = caught_controller(cfg)
    for target in (0.5, -0.3, 3.0, 0.0):
        out = c.step((0.0, 0.0, 0.0, 0.0), reference=target)
        assert out.reference == target and out.reference_velocity == 0.0
        assert out.u_ff == pytest.approx(cfg.l_r * target)


def test_controller_tracks_the_reference_profile():
    cfg = config()                                   # reference limits 2 rad/s, 2 rad/s^2
    assert (cfg.reference_rate, cfg.reference_accel) == (2.0, 2.0)
    c = caught_controller(cfg)
    profile = ReferenceProfile(cfg.reference_rate, cfg.reference_accel)
    profile.start(0.0, 0.0)
    tracked = [c.step((0.0, 0.0, 0.0, 0.0), reference=0.5) for _ in range(300)]
    for o in tracked:
        assert (o.reference, o.reference_velocity) == profile.advance(0.5, cfg.h)
        # eq. 9-10 with the profile's velocity fed forward through L_phi_dot
        assert o.u_ff == pytest.approx(cfg.l_r * o.reference + cfg.L[3] * o.reference_velocity)
    assert tracked[0].reference_velocity == pytest.approx(cfg.reference_accel * cfg.h)
    assert tracked[-1].reference == 0.5 and tracked[-1].reference_velocity == 0.0
    v = np.array([o.reference_velocity for o in tracked])
    assert np.abs(v).max() <= cfg.reference_rate
    assert np.abs(np.diff(v)).max() <= cfg.reference_accel * cfg.h * (1 + 1e-12)


def test_reference_profile_is_reset_at_the_catch_to_the_arm_velocity():
    cfg = config()
    accel_step = cfg.reference_accel * cfg.h
    c = caught_controller(cfg)
    for _ in range(30):
        c.step((0.0, 0.0, 0.0, 0.0), reference=0.5)   # part way: moving at 0.6 rad/s
    assert c.profile.velocity > 0.5
    # falling and a new catch, the arm at phi = 2 moving at 1 rad/s
    assert c.step((1.0, 0.0, 0.0, 0.0)).mode == SWING_UP
    out = c.step((0.0, 0.0, 2.0, 1.0), reference=0.0)
    assert out.caught and out.phi_offset == 2.0
    # the profile starts at the arm (0 from the catch position, 1 rad/s), not
    # where the last one was, and brakes at the limit toward the reference 0
    assert out.reference_velocity == pytest.approx(1.0 - accel_step)
    assert out.reference == pytest.approx((1.0 - accel_step) * cfg.h)
    # so the LQR does not try to stop the arm in one sample: the arm velocity
    # term is -L_phi_dot (phi_dot - r_dot), not -L_phi_dot phi_dot (phi = 0 here)
    assert out.u_lqr == pytest.approx(-cfg.L[3] * 1.0)
    assert out.u_lqr + out.u_ff == pytest.approx(
        -cfg.L[3] * (1.0 - out.reference_velocity) + cfg.l_r * out.reference)
    assert abs(out.u) < 0.05 < abs(cfg.L[3] * 1.0)
    # toward a reference ahead it keeps the arm's velocity and speeds up within the limit
    c.step((1.0, 0.0, 0.0, 0.0))
    out = c.step((0.0, 0.0, 2.0, 1.0), reference=0.5)
    assert out.caught and out.reference_velocity == pytest.approx(1.0 + accel_step)
    # a catch with the arm backwards, and one at rest
    c.step((1.0, 0.0, 0.0, 0.0))
    out = c.step((0.0, 0.0, -1.0, -3.0), reference=0.0)
    assert out.caught and out.reference_velocity == pytest.approx(-3.0 + accel_step)
    c.step((1.0, 0.0, 0.0, 0.0))
    out = c.step((0.0, 0.0, 0.0, 0.0), reference=0.5)
    assert out.caught and out.reference == pytest.approx(accel_step * cfg.h)


def test_reference_profile_starts_at_the_arm_position_without_phi_reset():
    cfg = config(reset_phi_at_catch=False)
    c = Controller(cfg)
    out = c.step((0.0, 0.0, 0.3, 0.0), reference=0.0)
    assert out.caught and out.phi_offset == 0.0
    # the arm is 0.3 from the reference: the profile starts there and moves to 0
    assert out.reference == pytest.approx(0.3 - cfg.reference_accel * cfg.h ** 2)
    assert out.reference_velocity == pytest.approx(-cfg.reference_accel * cfg.h)


# --------------------------------------------------------------------------- dead zones
def test_deadzone_u_zeroes_small_balance_commands():
    cfg0 = config()
    cfg = config(**{"deadzone.u": 0.05})
    small = (0.001, 0.0, 0.0, 0.0)            # u_lqr = 0.0225
    large = (0.01, 0.0, 0.0, 0.0)             # u_lqr = 0.225
    ref = caught_controller(cfg0)
    u_small = ref.step(small).u
    u_large = ref.step(large).u
    assert 0.0 < abs(u_small) < 0.05 and abs(u_large) > 0.05
    c = caught_controller(cfg)
    out = c.step(small)
    assert out.u == 0.0 and out.mode == BALANCE
    assert out.u_lqr == pytest.approx(u_small)           # the part is still reported
    assert c.step(large).u == u_large                    # not shrunk beyond the zone
    # swing-up commands are not affected
    assert Controller(cfg).step(HANGING).u == cfg.swing.gain


def test_deadzone_phi_treats_small_arm_errors_as_zero():
    cfg0 = config(**{"integral.enabled": True}, **FAST_REF)
    cfg = config(**{"integral.enabled": True, "deadzone.phi": 0.01}, **FAST_REF)
    ref, c = caught_controller(cfg0), caught_controller(cfg)
    # a small arm error: ignored with the dead zone
    x = (0.0, 0.0, 0.005, 0.0)
    assert ref.step(x).u == pytest.approx(-cfg0.L[2] * 0.005)
    out = c.step(x)
    assert out.u == 0.0 and out.u_lqr == 0.0
    assert c.integral == 0.0 and ref.integral != 0.0     # no integration of a zeroed error
    # around a reference the same: phi within the zone of r gives no arm term
    out = c.step((0.0, 0.0, 0.295, 0.0), reference=0.3)
    assert out.u == pytest.approx(0.0, abs=1e-12)
    # theta and the velocities still act inside the zone
    out = c.step((0.01, 0.0, -0.005, 0.0))
    assert out.u == pytest.approx(-cfg.L[0] * 0.01)
    # a larger arm error acts in full
    out = c.step((0.0, 0.0, 0.02, 0.0))
    assert out.u_lqr == pytest.approx(-cfg.L[2] * 0.02)
    assert c.integral != 0.0


# --------------------------------------------------------------------------- safety
@pytest.mark.parametrize("x", [None, (math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, math.inf),
                               (math.pi, math.nan, 0.0, 0.0)])
def test_missing_or_non_finite_state_gives_zero(x):
    c = caught_controller(config())
    out = c.step(x)
    assert out.u == 0.0 and out.mode == FAULT
    # that sample only: the next good state is balanced again
    assert c.step((0.0, 0.0, 0.0, 0.0)).mode == BALANCE
    s = Controller(config())
    assert s.step(x).u == 0.0
    assert s.step(HANGING).mode == SWING_UP


def test_non_finite_reference_gives_zero():
    c = caught_controller(config())
    out = c.step((0.01, 0.0, 0.0, 0.0), reference=math.nan)
    assert out.u == 0.0 and out.mode == FAULT


def test_arm_limit_latches_until_reset():
    cfg = config(**{"safety.arm_limit": 1.0})
    c = caught_controller(cfg, x=(0.0, 0.0, 0.5, 0.0))      # offset 0.5
    assert c.phi_offset == 0.5
    assert c.step((0.05, 0.0, 1.4, 0.0)).mode == BALANCE     # 0.9 from the catch position
    assert c.step((0.05, 0.0, -0.4, 0.0)).mode == BALANCE    # -0.9
    out = c.step((0.05, 0.0, 1.6, 0.0))
    assert out.u == 0.0 and out.mode == FAULT and c.mode == FAULT
    assert c.latched_fault is not None and "beyond the limit" in c.latched_fault
    for x in [(0.05, 0.0, 0.5, 0.0), (0.0, 0.0, 0.5, 0.0), HANGING]:
        out = c.step(x)
        assert out.u == 0.0 and out.mode == FAULT            # latched
    c.reset()
    assert c.mode == SWING_UP and c.latched_fault is None and c.phi_offset == 0.0
    out = c.step(HANGING)
    assert out.mode == SWING_UP and out.u == cfg.swing.gain
    # before any catch the limit is about phi = 0
    assert Controller(cfg).step((math.pi, 0.0, 0.9, 0.0)).mode == SWING_UP
    assert Controller(cfg).step((math.pi, 0.0, -1.1, 0.0)).mode == FAULT


def test_every_command_is_within_the_limit():
    cfg = config(command_limit=0.5, **FAST_REF)              # a step, not a profile: saturates
    c = Recorder(cfg)
    run = run_closed_loop(make_plant(True), c, 15.0,
                          reference=lambda t: 1.0 if t >= 7.0 else 0.0)
    assert run.catch_time is not None
    assert np.abs(run.u).max() <= cfg.command_limit
    assert np.abs(run.u).max() == cfg.command_limit           # the limit was reached
    raw = np.array([o.u_lqr + o.u_ff + o.u_int + o.u_comp for o in c.outputs])
    assert np.abs(raw[run.mode == BALANCE]).max() > cfg.command_limit
    np.testing.assert_array_equal(run.u, [o.u for o in c.outputs])


def test_swing_up_command_is_saturated_too():
    cfg = config(command_limit=0.1)                            # below swingup.gain 0.15
    assert cfg.swing.gain == 0.15 > cfg.command_limit
    c = Controller(cfg)
    out = c.step(HANGING)
    assert out.u_swing == 0.15 and out.u == 0.1


# --------------------------------------------------------------------------- compensation
def test_fixed_friction_compensation():
    fc, fv, fo = SEED_LIKE_FRICTION
    cfg = config(**{"compensation.enabled": True, "compensation.coulomb": fc,
                    "compensation.viscous": fv, "compensation.offset": fo})
    c = Recorder(cfg)
    run = run_closed_loop(make_plant(True), c, 10.0)
    assert run.catch_time is not None
    modes = {SWING_UP: 0, BALANCE: 0}
    near_rest = 0
    for x, out in zip(c.inputs, c.outputs):
        if out.mode == BALANCE:
            v = x[3]
            if abs(v) < cfg.compensation.stick_speed:
                # at rest: the friction opposing the motion the command asks for
                near_rest += 1
                intent = out.u_lqr + out.u_ff + out.u_int
                v = math.copysign(1e-12, intent) if intent else 0.0
            assert out.u_comp == evaluate("coulomb_viscous_offset", (fc, fv, fo), v)
            expected = out.u_lqr + out.u_ff + out.u_int + out.u_comp
            assert out.u == pytest.approx(max(-1.0, min(1.0, expected)), abs=1e-15)
        else:
            assert out.u_comp == 0.0
        modes[out.mode] += 1
    assert modes[SWING_UP] > 50 and modes[BALANCE] > 500 and near_rest > 10
    assert any(o.u_comp > 0.02 for o in c.outputs) and any(o.u_comp < -0.02 for o in c.outputs)


def test_compensation_off_or_at_rest():
    fc, fv, fo = SEED_LIKE_FRICTION
    on = {"compensation.coulomb": fc, "compensation.viscous": fv, "compensation.offset": fo}
    c = caught_controller(config(**on))                       # not enabled
    assert c.step((0.0, 0.0, 0.0, 0.5)).u_comp == 0.0
    c = caught_controller(config(**on, **{"compensation.enabled": True}))
    assert c.step((0.0, 0.0, 0.0, 0.0)).u_comp == fo          # sign(0) = 0: offset only
    assert c.step((0.0, 0.0, 0.0, -0.5)).u_comp == pytest.approx(-fc - 0.5 * fv + fo)


# --------------------------------------------------------------------------- configure
def test_configure_keeps_mode_and_clamps_integral():
    cfg = config(**{"integral.enabled": True, "integral.Ti": 0.05, "integral.limit": 0.5,
                    "command_limit": 10.0}, **FAST_REF)           # unsaturated: it integrates
    c = caught_controller(cfg, x=(0.0, 0.0, 1.5, 0.0))
    for _ in range(15):
        c.step((0.0, 0.0, 1.5, 0.0), reference=0.2)          # error 0.2, integral 0.04/step
    assert c.integral == pytest.approx(0.5)
    c.configure(config(**{"integral.enabled": True, "integral.limit": 0.1}))
    assert c.mode == BALANCE and c.integral == 0.1 and c.phi_offset == 1.5
    c.configure(config(**{"integral.enabled": True, "integral.limit": 0.3}))
    assert c.integral == 0.1                                  # kept, not re-grown
    # a negative integral is clamped symmetrically
    c.integral = -0.25
    c.configure(config(**{"integral.limit": 0.2}))
    assert c.integral == -0.2
    # the new gains are used at once, without a new catch
    new = config(sample_period_s=0.02)
    c.configure(new)
    out = c.step((0.01, 0.0, 1.5, 0.0))
    assert out.mode == BALANCE and not out.caught
    assert out.u_lqr == pytest.approx(-new.L[0] * 0.01)


def test_configure_in_swing_up_stays_in_swing_up():
    c = Controller(config())
    c.step(HANGING)
    c.configure(config(**{"swingup.gain": 0.3}))
    assert c.mode == SWING_UP
    assert c.step(HANGING).u == 0.3
