"""The seed's friction experiments on the graph: seed-like plant, lockstep, five seeds.

Each scenario runs once per seed (module-scoped, on first use), through the
same runner as ``furuta run``, on a ROS domain of its own. Every seed is
left to the full suite (seed 1 alone takes three minutes of lockstep runs
here); the quick loop checks the same parts in QUICK_COUNTERPARTS.
"""
import os

import pytest

from conftest import next_domain
from furuta_analysis.analyze import signals_from_bag
from furuta_bag.bagfile import read_bag
from furuta_bringup.runner import RunOptions, run_graph
from furuta_bringup.scenario import load_scenario, parse_scenario
from furuta_analysis.summary import summarise
from furuta_sim.effects import SEED_NOISE_SIGMA

pytestmark = [pytest.mark.graph, pytest.mark.slow]
#: The quick loop's checks of the same parts: the estimator node on the graph, the limit
#: cycle and the RLS offline (test_quick_loop.py holds every slow file to naming them).
QUICK_COUNTERPARTS = ("test/test_estimator_node.py", "test/test_seed_like_plant.py",
                      "test/test_rls.py")
SEEDS = (1, 2, 3, 4, 5)
SEED_PARAMS = list(SEEDS)
FRICTIONLESS = [f"furuta_sim.arm_friction.{name}=0.0"
                for name in ("coulomb", "viscous", "offset", "stiction")]
SIGMA_PHI = SEED_NOISE_SIGMA[2]


def _run(tmp_path_factory, scenario, seed, sets=()):
    os.environ["ROS_DOMAIN_ID"] = str(next_domain())
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    run_dir = tmp_path_factory.mktemp(f"{scenario.name}-{seed}")
    _, values = run_graph(RunOptions(scenario=scenario, run_dir=run_dir, seed=seed,
                                     sets=list(sets), bag_path=run_dir / "bag"))
    # Every sample, from the recorded bag (an in-process collector may lag on a loaded
    # machine; the recorder is waited for).
    signals, _ = signals_from_bag(read_bag(run_dir / "bag"))
    return summarise(signals, scenario, values["furuta_sim"])


class _Runs(dict):
    """seed -> a scenario's summary, run on first use (only the seeds a selection needs)."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, seed):
        self[seed] = self._make(seed)
        return self[seed]


@pytest.fixture(scope="module")
def seed_runs(tmp_path_factory):
    scenario = load_scenario("seed")
    return _Runs(lambda seed: _run(tmp_path_factory, scenario, seed))


@pytest.fixture(scope="module")
def frictionless_runs(tmp_path_factory):
    scenario = parse_scenario({"name": "frictionless", "duration_s": 36.0,
                               "params": ["seed_like_plant.yaml"],
                               "phases": [{"name": "balance_no_comp", "start_s": 20.0,
                                           "end_s": 36.0}]})
    return _Runs(lambda seed: _run(tmp_path_factory, scenario, seed, FRICTIONLESS))


@pytest.fixture(scope="module")
def rls_runs(tmp_path_factory):
    scenario = load_scenario("rls_convergence")
    return _Runs(lambda seed: _run(tmp_path_factory, scenario, seed))


@pytest.fixture(scope="module")
def sweep_runs(tmp_path_factory):
    scenario = load_scenario("friction_sweep")
    return _Runs(lambda seed: _run(tmp_path_factory, scenario, seed))


def _phase(result, name):
    return next(p for p in result["phases"] if p["name"] == name)


def _true_rms(phase):
    assert "phi_rms_true" in phase, (
        f"{phase['name']}: {phase.get('samples_true')} of {phase['samples']} samples "
        "have a recorded true state")
    return phase["phi_rms_true"]


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_limit_cycle_is_a_friction_effect(seed_runs, frictionless_runs, seed):
    with_friction = _phase(seed_runs[seed], "balance_no_comp")
    without = _phase(frictionless_runs[seed], "balance_no_comp")
    ratio = _true_rms(with_friction) / _true_rms(without)
    print(f"\nseed {seed}: arm RMS with/without friction {ratio:.2f}x (true state), "
          f"{with_friction['phi_rms'] / without['phi_rms']:.2f}x (measured)")
    assert ratio >= 3.0


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_compensation_cuts_the_limit_cycle(seed_runs, seed):
    result = seed_runs[seed]
    assert result["catch_time_s"] is not None and result["catch_time_s"] < 5.0
    off, on = _phase(result, "balance_no_comp"), _phase(result, "balance_comp")
    ratio = _true_rms(off) / _true_rms(on)
    print(f"\nseed {seed}: compensation cuts arm RMS {ratio:.2f}x (true state), "
          f"{off['phi_rms'] / on['phi_rms']:.2f}x (measured, noise included)")
    assert ratio >= 3.0


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_integral_action_removes_the_mean_arm_error(seed_runs, seed):
    phase = _phase(seed_runs[seed], "balance_comp_integral")
    print(f"\nseed {seed}: mean arm error with integral {phase['phi_mean_error']:.2e} rad")
    assert abs(phase["phi_mean_error"]) < 2.0 * SIGMA_PHI


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_rls_converges_with_excitation(rls_runs, seed):
    est = rls_runs[seed]["friction_estimate"]
    true = est["true"]["coulomb"]
    print(f"\nseed {seed}: coulomb {est['coulomb_at_6_s']:.4f} at 6 s, "
          f"{est['coulomb_at_15_s']:.4f} at 15 s (plant {true}); within 10 % after "
          f"{est['coulomb_within_10pct_s']} s, 5 % after {est['coulomb_within_5pct_s']} s")
    assert abs(est["coulomb_at_6_s"] / true - 1.0) < 0.10
    assert abs(est["coulomb_at_15_s"] / true - 1.0) < 0.05
    assert est["coulomb_within_5pct_s"] is not None and est["coulomb_within_5pct_s"] <= 15.0


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_rls_without_excitation_stays_bounded(rls_runs, seed):
    from furuta_friction.estimator_params import ESTIMATOR_TABLE
    est = rls_runs[seed]["friction_estimate"]
    quiet = est["no_excitation"]
    true = est["true"]["coulomb"]
    assert quiet["var_coulomb_max"] <= ESTIMATOR_TABLE.defaults()["max_trace"]
    assert 0.0 <= quiet["coulomb_min"] and quiet["coulomb_max"] <= 2.0 * true


@pytest.mark.parametrize("seed", SEED_PARAMS)
def test_friction_sweep_recovers_the_friction_curve(sweep_runs, seed):
    curve = sweep_runs[seed]["friction_curve"]
    assert len(curve) == 14
    worst = max(abs(p["relative_error"]) for p in curve)
    print(f"\nseed {seed}: friction curve within {100 * worst:.1f} % at every velocity")
    assert worst <= 0.10
    speeds = sorted({round(abs(p["target_velocity"]), 3) for p in curve})
    assert speeds == [0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 4.0]
