"""The identify experiment: its program, the controller's identify mode, the scenario,
the offline recording and the gap's advice (no ROS).

Plants are built from params/furuta_sim.yaml (the frictionless plant with the
seed's noise) and, where said, params/seed_like_plant.yaml on top. The
program runs at the controller's defaults unless a test changes a row.
The last test (``slow``) is the acceptance test of issue 14: an ambiguous
verdict on a constant-command recording becomes one right verdict on an
identify recording of the same truth plant.
"""
import math

import numpy as np
import pytest

from conftest import PARAMS
from furuta_bringup.gap_offline import record_offline, scenario_changes
from furuta_bringup.plant_config import plant_values as truth_values
from furuta_bringup.scenario import load_scenario
from furuta_common.params import ParamError, load_yaml_parameters
from furuta_control import identify
from furuta_control.control_params import CONTROL_TABLE, config_from_values, identify_config
from furuta_control.controller import FAULT, IDENTIFY, OFF, SWING_UP, Controller
from furuta_control.identify import DONE, PHASES, IdentifyConfig, IdentifyProgram, swing
from furuta_control.offline import run_closed_loop
from furuta_driver.driver_params import DRIVER_TABLE
from furuta_gap import experiments
from furuta_gap.candidates import AMBIGUOUS, CANDIDATES
from furuta_gap.diagnose import diagnose
from furuta_gap.sensor_pipelines import PipelineConfig
from furuta_sim.plant_params import PLANT_TABLE, plant_from_values

H = 0.01
HANGING = (math.pi, 0.0, 0.0, 0.0)


def identify_values(**changes):
    return CONTROL_TABLE.resolve({"mode": "identify", **changes})


def program(**changes) -> IdentifyProgram:
    return IdentifyProgram(identify_config(identify_values(**changes)))


def sampled(prog: IdentifyProgram, h: float = H):
    """(t, setpoints) every h over the program."""
    t = np.arange(int(prog.duration_s / h) + 1) * h
    return t, [prog.at(float(v)) for v in t]


def make_plant(seed_like=False, **overrides):
    files = [PARAMS / "furuta_sim.yaml"] + ([PARAMS / "seed_like_plant.yaml"] if seed_like
                                            else [])
    values = load_yaml_parameters(files, "furuta_sim")
    values.update(overrides)
    return plant_from_values(PLANT_TABLE.resolve(values))


class Recorder(Controller):
    """A Controller that keeps every ControlOutput."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.outputs = []

    def step(self, x, reference=0.0):
        out = super().step(x, reference)
        self.outputs.append(out)
        return out


# ------------------------------------------------------------- the program
def test_phases_are_in_order_contiguous_and_cover_the_duration():
    prog = program()
    assert [p.name for p in prog.phases] == list(PHASES)
    assert prog.phases[0].start_s == 0.0
    assert prog.phases[-1].end_s == pytest.approx(prog.duration_s)
    for a, b in zip(prog.phases, prog.phases[1:]):
        assert a.end_s == pytest.approx(b.start_s) and a.end_s > a.start_s
    t, points = sampled(prog)
    for v, p in zip(t, points):
        inside = [ph.name for ph in prog.phases if ph.start_s <= v < ph.end_s]
        assert [p.phase] == (inside or [DONE])
    after = prog.at(prog.duration_s + 0.5)
    assert after.phase == DONE and after.kp == after.kd == after.feedforward == 0.0
    # A phase's length follows its parameter.
    longer = program(**{"identify.decay.duration_s": 25.0})
    assert longer.duration_s == pytest.approx(prog.duration_s + 10.0)


def test_reference_stays_in_range_and_commands_within_the_amplitude():
    rng = np.random.default_rng(3)
    for changes in ({}, {"identify.arm_range": 0.6, "identify.amplitude": 0.1,
                         "identify.decay.cycles": 6}):
        cfg = identify_config(identify_values(**changes))
        prog = IdentifyProgram(cfg)
        _, points = sampled(prog)
        assert max(abs(p.reference) for p in points) <= cfg.arm_range + 1e-12
        assert max(abs(p.feedforward) for p in points) <= cfg.amplitude + 1e-12
        for limit in (1.0, 0.5 * cfg.amplitude):
            for p in points[::7]:
                x = (math.pi + rng.normal(0, 0.5), rng.normal(0, 3), rng.normal(0, 2),
                     rng.normal(0, 3))
                out = identify.command(p, x, 0.0, cfg, limit)
                assert abs(out.u) <= min(cfg.amplitude, limit) + 1e-12
                assert abs(out.reference) <= cfg.arm_range + 1e-12


def test_arm_staircase_and_ramps_go_both_ways_over_the_range():
    prog = program()
    cfg = prog.config
    t, points = sampled(prog)
    by_phase = {name: [p for p in points if p.phase == name] for name in PHASES}
    # The staircase holds (reference velocity 0) at +-range, +-range/2 and 0,
    # reached going up and going down.
    held = [p.reference for p in by_phase["arm_steps"] if p.reference_velocity == 0.0]
    levels = sorted({round(r, 9) for r in held})
    assert levels == pytest.approx([-1.0, -0.5, 0.0, 0.5, 1.0])
    moves = np.sign([p.reference_velocity for p in by_phase["arm_steps"]])
    assert (moves > 0).any() and (moves < 0).any()
    # Each ramp speed is held both ways, over most of the range.
    ramps = by_phase["arm_ramps"]
    for speed in cfg.ramp_speeds:
        for sign in (1.0, -1.0):
            cruise = [p.reference for p in ramps
                      if abs(p.reference_velocity - sign * speed) < 1e-9]
            # From end to end but for the distances speeding up and slowing down.
            span = 2 * cfg.arm_range - speed ** 2 / cfg.ramp_accel
            assert max(cruise) - min(cruise) == pytest.approx(span, abs=speed * H), (speed, sign)
            assert span >= cfg.arm_range
    # The reference is continuous, and no faster or more accelerated than asked.
    r = np.array([p.reference for p in points])
    v = np.array([p.reference_velocity for p in points])
    a_phase = np.array([p.phase in ("arm_steps", "arm_ramps") for p in points])
    assert np.abs(np.diff(r)[a_phase[1:]]).max() <= max(cfg.ramp_speeds) * H + 1e-9
    assert np.abs(np.diff(v)[a_phase[1:] & a_phase[:-1]]).max() <= cfg.ramp_accel * H + 1e-9


def test_command_staircase_goes_up_and_down_through_both_signs():
    prog = program()
    cfg = prog.config
    _, points = sampled(prog)
    steps = [p for p in points if p.phase == "command_steps"]
    ff = np.array([0.0] + [p.feedforward for p in steps])     # from 0 (the chirp's end)
    wanted = sorted({round(s * v * cfg.amplitude, 12) for v in cfg.command_levels
                     for s in (1, -1)} | {0.0})
    assert sorted({round(v, 12) for v in ff}) == pytest.approx(wanted)
    jumps = np.diff(ff)[np.diff(ff) != 0.0]
    # Steps up and down, small to large: the first steps are the smallest level.
    assert (jumps > 0).any() and (jumps < 0).any()
    assert abs(jumps[0]) == pytest.approx(cfg.command_levels[0] * cfg.amplitude)
    assert np.abs(jumps).max() > 3 * np.abs(jumps).min()
    # Up and down steps on both sides of zero.
    before = ff[:-1][np.diff(ff) != 0.0]
    for side in (1.0, -1.0):
        on_side = jumps[side * before >= 0.0]
        assert (on_side > 0).any() and (on_side < 0).any()
    assert all(p.kp == cfg.weak_kp and p.reference == 0.0 for p in steps)


def test_chirp_sweeps_its_frequency_up_log():
    prog = program()
    cfg = prog.config
    chirp = next(p for p in prog.phases if p.name == "chirp")
    t = np.arange(chirp.start_s, chirp.end_s, 1e-3)
    u = np.array([prog.at(float(v)).feedforward for v in t])
    assert np.abs(u).max() == pytest.approx(cfg.chirp_share * cfg.amplitude, rel=1e-3)
    # The frequency from the zero crossings, against frequency_at.
    cross = t[1:][np.diff(np.sign(u)) != 0]
    f_measured = 0.5 / np.diff(cross)
    mid = 0.5 * (cross[1:] + cross[:-1])
    f_said = np.array([prog.frequency_at(float(v)) for v in mid])
    assert np.allclose(f_measured, f_said, rtol=0.1)
    assert f_measured[0] == pytest.approx(cfg.chirp_f0_hz, rel=0.15)
    assert f_measured[-1] == pytest.approx(cfg.chirp_f1_hz, rel=0.15)
    assert np.all(np.diff(f_said) > 0)
    # Log sweep: equal times multiply the frequency by equal factors.
    quarter = cfg.chirp_s / 4
    ratios = [prog.frequency_at(chirp.start_s + (k + 1) * quarter - 1e-9)
              / prog.frequency_at(chirp.start_s + k * quarter) for k in range(3)]
    assert ratios == pytest.approx([(cfg.chirp_f1_hz / cfg.chirp_f0_hz) ** 0.25] * 3, rel=1e-3)


def test_excitation_is_at_the_models_pendulum_frequency():
    values = identify_values(**{"model.l": 0.3})
    prog = IdentifyProgram(identify_config(values))
    a = 0.00090 + 0.01 * 0.3 ** 2                     # Jp + M l^2
    d = 0.3 * 9.81 * (0.01 + 0.02 / 2)                # l g (M + m/2)
    excite = next(p for p in prog.phases if p.name == "excite")
    cfg = prog.config
    assert excite.end_s - excite.start_s == pytest.approx(
        2 * math.pi * cfg.decay_cycles / math.sqrt(d / a))
    t = np.arange(excite.start_s, excite.end_s, 1e-3)
    r = np.array([prog.at(float(v)).reference for v in t])
    peaks = np.flatnonzero((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])) + 1
    assert len(peaks) == cfg.decay_cycles
    assert r.min() >= -1e-9 and r.max() <= cfg.arm_range


def test_impossible_programs_are_refused_in_identify_mode_only():
    bad = {"identify.decay.swing": 1.5, "identify.max_swing": 1.2}
    with pytest.raises(ParamError, match="max_swing"):
        CONTROL_TABLE.resolve({"mode": "identify", **bad})
    CONTROL_TABLE.resolve(bad)                         # auto mode: not checked
    for changes, text in (({"identify.amplitude": 0.5}, "weak"),
                          ({"identify.chirp.f1_hz": 30.0}, "quarter"),
                          ({"identify.command_levels": [0.5, 0.2]}, "increasing"),
                          ({"identify.decay.cycles": 1}, "cycles")):
        with pytest.raises(ParamError, match=text):
            CONTROL_TABLE.resolve({"mode": "identify", **changes})
    with pytest.raises(ValueError):
        IdentifyProgram(IdentifyConfig(ramp_speeds=()))


# ------------------------------------------------------- the identify mode
@pytest.fixture(scope="module")
def identify_run():
    """The whole program on the frictionless plant with the seed's noise."""
    cfg = config_from_values(identify_values())
    controller = Recorder(cfg)
    plant = make_plant()
    run = run_closed_loop(plant, controller, program().duration_s + 0.5)
    return run, controller


def test_identify_mode_keeps_the_arm_in_range_and_the_command_in_limits(identify_run):
    run, controller = identify_run
    cfg = controller.config.identify
    assert np.all(run.mode == IDENTIFY)
    assert np.abs(run.u).max() <= cfg.amplitude + 1e-12
    assert np.abs(run.true[:, 2]).max() <= cfg.arm_range + 0.1
    assert max(swing(v) for v in run.true[:, 0]) < cfg.max_swing
    # The phases reported are the program's, from the first sample.
    prog = program()
    phases = [o.phase for o in controller.outputs]
    assert phases == [prog.at(k * H).phase for k in range(len(phases))]
    assert phases[-1] == DONE and run.u[-1] == 0.0
    # The arm follows the ramps: within 0.05 rad of the reference.
    ramps = np.array([p == "arm_ramps" for p in phases])
    ref = np.array([o.reference for o in controller.outputs])
    assert np.abs(run.true[ramps, 2] - ref[ramps]).max() < 0.05


def test_free_decay_leaves_the_pendulum_swinging_with_the_arm_nearly_still(identify_run):
    run, controller = identify_run
    prog = program()
    decay = next(p for p in prog.phases if p.name == "decay")
    inside = (run.t >= decay.start_s) & (run.t < decay.end_s)
    first = inside & (run.t < decay.start_s + 2.0)
    sw = np.array([swing(v) for v in run.true[:, 0]])
    assert 0.5 <= sw[first].max() <= 1.0              # the swing aimed at, 0.7 rad
    assert sw[inside & (run.t > decay.end_s - 2.0)].max() > 0.3   # no friction: still swinging
    assert np.ptp(run.true[inside, 2]) < 0.02          # the arm held
    assert np.abs(run.true[inside, 3]).max() < 0.2
    # The calm phase took the earlier phases' swing out first.
    calm = next(p for p in prog.phases if p.name == "calm")
    end_of_calm = (run.t >= calm.end_s - 0.5) & (run.t < calm.end_s)
    assert sw[end_of_calm].max() < 0.1


def test_identify_on_the_seed_like_plant_stays_in_its_limits():
    controller = Controller(config_from_values(identify_values()))
    run = run_closed_loop(make_plant(seed_like=True), controller, 60.0)
    assert np.all(run.mode == IDENTIFY)
    assert np.abs(run.true[:, 2]).max() <= 1.1 and np.abs(run.u).max() <= 0.2


def test_a_non_finite_state_gives_zero_and_the_program_goes_on():
    c = Controller(config_from_values(identify_values()))
    assert c.step(HANGING).mode == IDENTIFY
    for bad in (None, (math.nan, 0.0, 0.0, 0.0), (math.pi, 0.0, math.inf, 0.0),
                (math.pi, 0.0, 0.0, -math.inf)):
        out = c.step(bad)
        assert out.u == 0.0 and out.mode == FAULT and "non-finite" in c.fault
    assert c.identify_time == pytest.approx(4 * H)
    out = c.step((math.pi, 0.0, 0.3, 0.0))
    assert out.mode == IDENTIFY and math.isfinite(out.u) and out.u < 0.0   # holds at 0


def test_a_far_swinging_pendulum_or_a_runaway_arm_latches_zero():
    c = Controller(config_from_values(identify_values()))
    c.step(HANGING)
    out = c.step((math.pi - 1.3, 0.0, 0.0, 0.0))
    assert out.u == 0.0 and out.mode == FAULT and "identify.max_swing" in c.fault
    assert "settle" in c.fault
    out = c.step(HANGING)                               # latched
    assert out.u == 0.0 and out.mode == FAULT
    c.reset()                                           # starts the program again
    assert c.step(HANGING).mode == IDENTIFY and c.identify_time == 0.0
    # The arm's range is about its angle at the start.
    c = Controller(config_from_values(identify_values()))
    assert c.step((math.pi, 0.0, 5.0, 0.0)).mode == IDENTIFY
    assert c.step((math.pi, 0.0, 6.4, 0.0)).mode == IDENTIFY      # 1.4 rad out: in margin
    out = c.step((math.pi, 0.0, 6.6, 0.0))
    assert out.u == 0.0 and out.mode == FAULT and "arm_margin" in c.fault
    assert c.step((math.pi, 0.0, 5.0, 0.0)).mode == FAULT


def test_entering_the_mode_starts_the_program_and_leaving_it_swings_up():
    values = identify_values()
    c = Controller(config_from_values(values))
    for _ in range(50):
        c.step(HANGING)
    assert c.identify_time == pytest.approx(49 * H)
    c.configure(config_from_values({**values, "mode": "auto"}))
    assert c.step(HANGING).mode == SWING_UP and c.identify_time is None
    c.configure(config_from_values({**values, "mode": "off"}))
    assert c.step(HANGING).mode == OFF
    c.configure(config_from_values(values))
    assert c.step(HANGING).mode == IDENTIFY and c.identify_time == 0.0


# -------------------------------------------------------------- the scenario
def test_scenario_sets_identify_at_zero_and_its_phases_are_the_programs():
    scenario = load_scenario("identify")
    assert scenario_changes("identify") == [(0.0, {"mode": "identify"})]
    prog = program()
    assert [p.name for p in scenario.phases] == [p.name for p in prog.phases]
    for a, b in zip(scenario.phases, prog.phases):
        assert a.start_s == pytest.approx(b.start_s, abs=H)
        assert a.end_s == pytest.approx(b.end_s, abs=H)
    assert prog.duration_s <= scenario.duration_s < prog.duration_s + 1.0


def test_the_program_is_inside_the_drivers_default_limits():
    driver = DRIVER_TABLE.resolve({})
    cfg = identify_config(identify_values())
    assert cfg.amplitude <= driver["command_limit"]
    assert cfg.arm_range + cfg.arm_margin < driver["arm_angle_limit"]


# ------------------------------------------------------ offline recordings
def test_offline_constant_command_spins_the_arm_up_to_a_constant_speed():
    truth = truth_values(overrides={"arm_friction.viscous": 0.01})
    rec = record_offline(truth, pipeline=PipelineConfig("gaussian"), seed=1, seconds=6.0,
                         command=lambda t: 0.05 if t >= 1.0 else 0.0)
    assert np.all(rec.mode == OFF)
    assert np.array_equal(rec.u, np.where(rec.t >= 1.0, 0.05, 0.0))
    speed = rec.x[:, 3]
    assert abs(speed[rec.t < 1.0]).max() < 0.02
    assert np.mean(speed[rec.t > 5.0]) == pytest.approx(0.05 / 0.01, rel=0.02)


def test_offline_identify_runs_the_program_on_the_truth_plant():
    rec = record_offline(truth_values(), pipeline=PipelineConfig("gaussian"), seed=1,
                         scenario="identify", seconds=30.0)
    assert np.all(rec.mode == IDENTIFY)
    steps = rec.t < 24.0
    assert rec.x[steps, 2].max() == pytest.approx(1.0, abs=0.05)
    assert rec.x[steps, 2].min() == pytest.approx(-1.0, abs=0.05)
    assert np.abs(rec.u).max() <= 0.2


def test_offline_scenarios_that_change_other_nodes_are_refused(tmp_path):
    path = tmp_path / "other.yaml"
    path.write_text("name: other\nduration_s: 5\nevents:\n"
                    "  - {at_s: 1, set: {furuta_sim: {arm_friction.coulomb: 0.01}}}\n")
    with pytest.raises(ValueError, match="offline"):
        scenario_changes(str(path))


# ------------------------------------------------------------ the advice
def test_every_effect_has_its_dependencies_experiments_and_identify_phases():
    for c in CANDIDATES:
        assert c.name in experiments.DEPENDS_ON, c.name
    variables = set().union(*experiments.DEPENDS_ON.values())
    assert variables <= set(experiments.EXPERIMENTS)
    assert set(experiments.IDENTIFY_PHASES) == set(experiments.EXPERIMENTS)
    assert set(experiments.IDENTIFY_PHASES.values()) <= set(PHASES)


@pytest.mark.parametrize("names, phase", [
    (["coulomb_arm", "input_deadzone", "input_gain"], "arm_ramps"),
    (["viscous_arm", "coulomb_arm"], "arm_ramps"),
    (["spring_arm", "end_stop_arm"], "arm_steps"),
    (["cogging_arm", "spring_arm"], "arm_ramps"),
    (["motor_lag", "input_delay"], "chirp"),
    (["rigid_body", "input_gain"], "decay"),
    (["input_deadzone", "input_gain"], "command_steps"),
    (["viscous_pendulum", "coulomb_pendulum"], "decay"),
])
def test_the_advice_names_the_identify_scenario_and_the_phase(names, phase):
    assert experiments.identify_phase(names) == phase
    text = experiments.separating_experiment(names)
    assert "furuta run --scenario identify" in text
    assert "--plant driver" in text and f"its {phase} phase" in text


def test_the_advice_without_a_separating_variable_is_the_whole_scenario():
    assert experiments.identify_phase(["friction_offset_arm", "friction_offset_arm"]) is None
    text = experiments.separating_experiment(["friction_offset_arm", "friction_offset_arm"])
    assert "furuta run --scenario identify" in text and "phase" not in text


# ------------------------------------------------------- the acceptance test
#: The truth: arm Coulomb friction 0.03 u (the seed's estimate) on a plant
#: whose arm viscous friction 0.01 u/(rad/s) the nominal knows (a motor's
#: back-EMF), so that a constant command spins the arm up and then holds a
#: constant speed, as a rig's step log does.
NOMINAL = {"arm_friction.viscous": 0.01}
TRUTH = {**NOMINAL, "arm_friction.coulomb": 0.03}


def _constant_command_verdict() -> tuple:
    """(nominal, truth, pipeline) and the constant-command run's verdict, checked ambiguous
    with the identify scenario as its experiment."""
    nominal = truth_values(overrides=NOMINAL)
    truth = truth_values(overrides=TRUTH)
    pipeline = PipelineConfig("gaussian")
    # 0.05 u from t = 1 s: 2 rad/s after about 1.5 s, constant to the end.
    step = record_offline(truth, pipeline=pipeline, seed=1, seconds=20.0,
                          command=lambda t: 0.05 if t >= 1.0 else 0.0)
    assert np.mean(step.x[step.t > 10.0, 3]) == pytest.approx(2.0, rel=0.02)
    first = diagnose(step, nominal).result
    assert first["verdict"].startswith(AMBIGUOUS), first["verdict"]
    assert "furuta run --scenario identify" in first["tie"]["experiment"]
    return nominal, truth, pipeline


def test_a_constant_command_is_ambiguous_and_names_the_identify_scenario():
    """The quick half of the acceptance test below."""
    _constant_command_verdict()


@pytest.mark.slow
def test_an_ambiguous_constant_command_verdict_is_one_right_verdict_on_identify():
    nominal, truth, pipeline = _constant_command_verdict()
    rec = record_offline(truth, pipeline=pipeline, seed=1, scenario="identify")
    second = diagnose(rec, nominal).result
    assert second["verdict"] == "coulomb_arm", (
        second["verdict"], [(e["name"], e["heldout_reduction"]) for e in second["effects"]])
