"""``furuta bench``: it runs and reports the contract's keys (no wall-clock assertion)."""
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph


@pytest.mark.timeout(300)
def test_bench_reports_latency_and_lockstep_speed_with_baselines(ros_domain):
    """Every period's row has the contract's keys, counts real samples, and carries its
    baseline; the lockstep factor and its in-process baseline are positive numbers."""
    from furuta_common.processes import ros_environment
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "bench", "--json",
                          "--periods", "0.01,0.005", "--seconds", "2", "--lockstep-s", "4"],
                         capture_output=True, text=True, timeout=280,
                         env=ros_environment(ros_domain))
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout)
    print("\n", json.dumps(r, indent=1))
    assert [row["period_s"] for row in r["latency"]] == [0.01, 0.005]
    for row in r["latency"]:
        for key in ("period_s", "median_us", "p99_us", "max_us", "deadline_misses", "samples",
                    "echo_median_us", "echo_p99_us", "baseline_median_us", "baseline_p99_us",
                    "floor_echo_median_us", "floor_echo_p99_us", "echo_median_ratio",
                    "echo_p99_ratio", "unanswered", "step_median_us", "publish_median_us"):
            assert key in row, key
        # the floor was measured in this run, and every echo figure is given against it
        assert 0 < row["floor_echo_median_us"] <= row["floor_echo_p99_us"]
        assert row["echo_median_ratio"] == pytest.approx(
            row["echo_median_us"] / row["floor_echo_median_us"])
        assert row["echo_p99_ratio"] == pytest.approx(
            row["echo_p99_us"] / row["floor_echo_p99_us"])
        assert 0 <= row["unanswered"] <= row["deadline_misses"]
        assert 10 < row["samples"] <= 1.05 * 2.0 / row["period_s"], row
        assert 0 <= row["median_us"] <= row["p99_us"] <= row["max_us"]
        assert 0 <= row["deadline_misses"] <= row["samples"]
        assert row["measured_period_s"] == pytest.approx(row["period_s"], rel=0.02)
    assert r["lockstep_realtime_factor"] > 0 and r["in_process_realtime_factor"] > 0


def test_bench_refuses_bad_periods():
    """A period outside the plant's range is refused in one line."""
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "bench", "--periods",
                          "0.5"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--periods" in lines[0]


def test_grid_lateness_is_measured_from_the_grid_not_from_a_late_sample():
    """A 5 ms grid with small jitter, one stamp 3.1 ms late (over half a period), one
    tick skipped and a slightly fast timer: lateness is the jitter, the late stamp is
    3.1 ms late (it once made every other one look 2.4 ms late), one skipped tick."""
    import numpy as np
    from furuta_bringup.bench import grid_lateness
    rng = np.random.default_rng(0)
    h = 0.005 * (1 - 2e-5)
    ticks = np.delete(np.arange(1000), 700)                 # tick 700 skipped
    jitter = rng.uniform(0.0, 2e-4, ticks.size)
    jitter[300] = 3.1e-3
    stamps = 1234.5 + ticks * h + jitter
    lateness, period, skipped = grid_lateness(stamps, 0.005)
    assert period == pytest.approx(h, rel=1e-6)
    assert skipped == 1
    assert lateness[300] == pytest.approx(3.1e-3, abs=3e-5)
    others = np.delete(lateness, 300)
    assert np.all(others >= 0) and np.max(np.abs(others - np.delete(jitter, 300)
                                                 + jitter.min())) < 3e-5


def test_the_mujoco_model_of_the_comparison_is_the_same_pendulum():
    """bench/mujoco_step.py times our plant against MuJoCo: only fair if MuJoCo's model is
    the same pendulum. From a tilt under a varying command, 3 s: the states agree to 1e-6 of
    the motion (both RK4 at 1 ms; they differ only by rounding); with plain g in MuJoCo (the
    seed's d = l g (M + m/2) then not matched) they do not."""
    import importlib.util
    from pathlib import Path
    import numpy as np
    from furuta_sim.model import PendulumParameters
    from furuta_sim.plant import Plant
    path = Path(__file__).resolve().parents[1] / "bench" / "mujoco_step.py"
    spec = importlib.util.spec_from_file_location("mujoco_step", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    p = PendulumParameters()
    commands = 0.3 * np.sin(2 * np.pi * 0.7 * 0.01 * np.arange(300))
    share = module.agreement(Plant(p, h=0.01, substeps=10), module.MujocoPlant(p, 0.01, 10),
                             commands)
    assert share < 1e-6, share
    wrong = module.MujocoPlant(p, 0.01, 10)
    wrong.model.opt.gravity[2] *= 0.5                  # the seed's d with plain g: not the same
    assert module.agreement(Plant(p, h=0.01, substeps=10), wrong, commands) > 1e-2
