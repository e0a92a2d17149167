"""A run's summary against the simulator's truth when the recorder missed some of it (no ROS)."""
import numpy as np
import pytest

from furuta_bringup.scenario import parse_scenario
from furuta_analysis.signals import RunSignals
from furuta_analysis.summary import TRUE_COVERAGE, summarise
from furuta_sim.plant_params import PLANT_TABLE

PERIOD_S = 0.01


def _signals(true_arm_amplitude: float, missing: slice) -> RunSignals:
    t = np.arange(0.0, 10.0, PERIOD_S)
    n = t.size
    rng = np.random.default_rng(3)
    true_phi = true_arm_amplitude * np.sin(2.0 * np.pi * 0.5 * t)
    phi = true_phi + rng.normal(0.0, 1e-3, n)
    true = np.column_stack([np.zeros(n), np.zeros(n), true_phi, np.zeros(n)])
    true[missing] = np.nan
    zeros = np.zeros(n)
    return RunSignals(t=t, theta=zeros, theta_dot=zeros, phi=phi, phi_dot=zeros,
                      mode=np.full(n, 2), reference=zeros, phi_offset=zeros, u=zeros,
                      status=np.zeros((n, 0)), true=true,
                      estimate=np.zeros((0, 1)))


SCENARIO = parse_scenario({"name": "two_phases", "duration_s": 10.0,
                           "phases": [{"name": "early", "start_s": 0.0, "end_s": 5.0},
                                      {"name": "late", "start_s": 5.0, "end_s": 10.0}]})


def test_true_figures_come_from_the_samples_that_have_a_truth():
    # The recorder joined the true-state topic 0.1 s late: 10 of the first
    # phase's 500 samples have no truth.
    signals = _signals(0.02, slice(0, 10))
    early, late = summarise(signals, SCENARIO, PLANT_TABLE.defaults())["phases"]
    assert early["samples_true"] == 490 and late["samples_true"] == 500
    expected = 0.02 / np.sqrt(2.0)
    assert early["phi_rms_true"] == pytest.approx(expected, rel=0.02)
    assert late["phi_rms_true"] == pytest.approx(expected, rel=0.02)


def test_a_phase_mostly_without_truth_has_no_true_figures():
    missing = int(500 * (1.0 - TRUE_COVERAGE)) + 1
    signals = _signals(0.02, slice(500, 500 + missing))
    early, late = summarise(signals, SCENARIO, PLANT_TABLE.defaults())["phases"]
    assert "phi_rms_true" in early
    assert "phi_rms_true" not in late and late["samples_true"] == 500 - missing


def test_no_truth_without_the_plant_values():
    early, _ = summarise(_signals(0.02, slice(0, 0)), SCENARIO)["phases"]
    assert "phi_rms_true" not in early and "samples_true" not in early
