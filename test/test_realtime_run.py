"""``furuta run --realtime`` on the simulated plant: the run starts at the scenario's t = 0."""
import json
import subprocess
import sys

import numpy as np
import pytest

from short_runs import SIZES, balance_run

pytestmark = pytest.mark.graph


@pytest.mark.timeout(300)
@pytest.mark.parametrize("size", SIZES)
def test_a_realtime_run_holds_the_plant_until_the_scenario_starts(size, ros_domain, tmp_path):
    """The plant stands silent at rest while the graph connects: the first recorded
    state is the hanging pendulum just after t = 0, and the swing-up is timed from there
    (quick: the first 11 s of ``balance``; full: all 40 s)."""
    from furuta_common.processes import ros_environment
    from furuta_analysis.analyze import signals_from_bag
    from furuta_bag.bagfile import read_bag
    bag = tmp_path / "realtime_run"
    scenario, _ = balance_run(size, tmp_path)
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "run", "--realtime",
                          "--scenario", scenario, "--bag", str(bag), "--json"],
                         capture_output=True, text=True, timeout=240,
                         env=ros_environment(ros_domain))
    assert out.returncode == 0, out.stderr[-3000:]
    run = json.loads(out.stdout)
    signals, facts = signals_from_bag(read_bag(bag))
    first = (signals.t[0], signals.theta[0], signals.phi[0], signals.phi_dot[0])
    print(f"\nfirst state at t = {first[0]:.4f} s: theta {first[1]:.4f}, phi {first[2]:.4f}; "
          f"caught at {run['catch_time_s']} s")
    assert run["clock"] == "realtime"
    # Released at t = 0: the first sample is the plant's first tick after the
    # release arrives (before the fix it was at -3.3 s, the swing-up under way).
    assert 0.0 <= signals.t[0] < 0.5
    assert abs(abs(signals.theta[0]) - np.pi) < 0.01 and abs(signals.phi[0]) < 0.01
    assert abs(signals.phi_dot[0]) < 0.01
    assert run["catch_time_s"] is not None and 0.5 < run["catch_time_s"] < 8.0
    assert facts["sample_period_s"] == pytest.approx(0.01, rel=0.05)


@pytest.mark.timeout(300)
def test_a_realtime_runs_t0_events_are_in_place_before_the_first_state(ros_domain, tmp_path):
    """A scenario's t = 0 events are applied before the plant is released: every state
    the controller answered is already in the mode set at t = 0 (before the fix some were
    answered in the default swing-up mode; on a rig running identify, a swing-up command)."""
    import yaml
    from furuta_common.processes import ros_environment
    from furuta_analysis.analyze import signals_from_bag
    from furuta_bag.bagfile import read_bag
    from furuta_control.controller import OFF
    scenario = tmp_path / "off_from_zero.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "off_from_zero", "duration_s": 3.0, "params": ["seed_like_plant.yaml"],
        "events": [{"at_s": 0, "set": {"furuta_controller": {"mode": "off"}}}]}))
    bag = tmp_path / "off_run"
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "run", "--realtime",
                          "--scenario", str(scenario), "--bag", str(bag), "--json"],
                         capture_output=True, text=True, timeout=240,
                         env=ros_environment(ros_domain))
    assert out.returncode == 0, out.stderr[-3000:]
    signals, _ = signals_from_bag(read_bag(bag))
    answered = signals.mode[signals.mode >= 0]      # -1: no status recorded for the state
    assert answered.size > 100                      # about 300 in 3 s
    assert set(answered.tolist()) == {OFF}
