"""``furuta run --plant driver``: the whole graph against the driver and the device emulator."""
import json
import subprocess
import sys

import pytest

from short_runs import SIZES, balance_run

pytestmark = pytest.mark.graph


def _furuta(*args, env, timeout=300):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.timeout(400)
@pytest.mark.parametrize("size", SIZES)
def test_swing_up_and_balance_through_the_driver_and_the_emulator(size, ros_domain, tmp_path):
    """As on the simulated plant: caught, then |theta| small for the whole balance phase;
    the bag says it came from the driver and holds what went to the motor (quick: the
    first 15 s of ``balance``; full: all 40 s)."""
    from furuta_common.processes import ros_environment
    from furuta_analysis.analyze import signals_from_bag
    from furuta_bag.bagfile import read_bag
    env = ros_environment(ros_domain)
    bag = tmp_path / "driver_run"
    scenario, seconds = balance_run(size, tmp_path)
    out = _furuta("run", "--plant", "driver", "--scenario", scenario, "--bag", bag, "--json",
                  env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    run = json.loads(out.stdout)
    print(f"\ncaught at {run['catch_time_s']} s; phases "
          + ", ".join(f"{p['name']}: theta_rms {p['theta_rms']:.4f}, phi_rms {p['phi_rms']:.4f}"
                      for p in run["phases"]))
    assert run["plant"] == "driver" and run["clock"] == "realtime"
    # The swing-up is part of the run: the driver is activated at the scenario's start.
    assert run["catch_time_s"] is not None and 0.5 < run["catch_time_s"] < 8.0
    balance = next(p for p in run["phases"] if p["name"] == "balance")
    assert balance["theta_rms"] < 0.02
    contents = read_bag(bag)
    assert contents.custom_data["plant"] == "driver"
    # Three quarters of the run's 100 Hz samples at least (3000 of the 40 s run's).
    assert contents.counts.get("/furuta/driver/output", 0) > 75 * seconds
    signals, facts = signals_from_bag(contents)
    after = signals.t > run["catch_time_s"] + 0.5
    assert abs(signals.theta[after]).max() < 0.05
    assert facts["sample_period_s"] == pytest.approx(0.01, rel=0.05)


def test_driver_runs_refuse_lockstep_and_devices_need_the_driver(tmp_path):
    """One-line refusals: a rig has no lockstep; --device is for the driver."""
    for args, reason in ((("--plant", "driver", "--lockstep"), "real time"),
                         (("--device", "/dev/ttyUSB0"), "--plant driver")):
        out = _furuta("run", "--scenario", "balance", "--bag", tmp_path / "x", *args,
                      env=None, timeout=60)
        assert out.returncode == 1
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and reason in lines[0], out.stderr


@pytest.mark.slow
@pytest.mark.timeout(500)
def test_the_identify_experiment_runs_through_the_driver_inside_its_limits(ros_domain, tmp_path):
    """The experiment a rig runs when a diagnosis is ambiguous, through the driver and
    its emulated device: every phase in identify mode (never a fault), the motor
    within identify.amplitude and never clipped by the driver, the arm within
    identify.arm_range (+ margin) of its start."""
    import numpy as np
    from furuta_common.processes import ros_environment
    from furuta_common.topics import DRIVER_OUTPUT
    from driver_rig import LIMITED, U
    from furuta_analysis.analyze import signals_from_bag
    from furuta_bag.bagfile import read_bag
    from furuta_control.controller import FAULT, IDENTIFY
    from furuta_control.control_params import CONTROL_TABLE
    from furuta_driver.driver_params import DRIVER_TABLE
    env = ros_environment(ros_domain)
    bag = tmp_path / "identify_driver"
    out = _furuta("run", "--plant", "driver", "--scenario", "identify", "--bag", bag,
                  "--json", env=env, timeout=420)
    assert out.returncode == 0, out.stderr[-3000:]
    run = json.loads(out.stdout)
    assert run["plant"] == "driver"
    assert [p["name"] for p in run["phases"]] == ["settle", "arm_steps", "arm_ramps", "chirp",
                                                  "command_steps", "calm", "excite", "decay"]
    control = CONTROL_TABLE.resolve({})
    driver = DRIVER_TABLE.resolve({})
    contents = read_bag(bag)
    signals, _ = signals_from_bag(contents)
    running = signals.t > 0.05
    mode = signals.mode[running]
    answered = mode >= 0        # -1: a state with no controller status recorded for it
    print(f"\n{answered.mean():.4f} of {mode.size} states answered; modes {set(mode.tolist())}")
    assert FAULT not in mode and set(mode[answered].tolist()) == {IDENTIFY}
    # Real time on a shared machine: a state the controller skipped has no status
    # (1.7 % with two validation workers beside it); the latency is bench's figure.
    assert answered.mean() > 0.95
    reach = control["identify.arm_range"] + control["identify.arm_margin"]
    assert np.abs(signals.phi[running] - signals.phi[running][0]).max() < reach
    # The program swings the whole range: the arm is not still.
    assert np.ptp(signals.phi[running]) > control["identify.arm_range"]
    outputs = np.array([m.data for _, m in contents.messages[DRIVER_OUTPUT]])
    u_sent, limited = outputs[:, U], outputs[:, LIMITED]
    assert np.abs(u_sent).max() <= control["identify.amplitude"] + 1e-9
    assert control["identify.amplitude"] < driver["command_limit"] and not limited.any()
    # It drives the motor: most of the amplitude is used.
    assert np.abs(u_sent).max() > 0.5 * control["identify.amplitude"]
