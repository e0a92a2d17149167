"""``furuta gap BAG``: the diagnosis of bags, seen from the command line.

What the README and CONTRACT.md promise of ``furuta gap``, checked from the
outside on bags written by another program (rosbags' Writer, joints in
another order, commands without a stamp echo, received a little after the
state, the sensor's own velocities): a truth plant with one effect gets
that effect as the verdict, with the fitted parameter near the truth, the
contract's keys, a gap mostly in the right equation and an augmented plant
file the simulator accepts; a plant without an effect gets ``none``;
missing and repeated samples are skipped and counted; bad input gives one
line on stderr and exit code 1; the HTML report holds its figures; and (on
the graph) a recorded run with an arm spring is diagnosed, re-run in closed
loop and matched.

Every diagnosis here runs with ``--no-rerun`` except the graph test's.
"""
from __future__ import annotations

import base64
import functools
import json
import math
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from bag_writer import write_contract_bag
from furuta_gap.data import DELAY_HISTORY

#: Every test here is left to the full suite (the foreign bags' diagnoses take half a
#: minute); the quick loop's checks of the same parts (test_quick_loop.py):
QUICK_COUNTERPARTS = ("test/test_gap_pipelines.py", "test/test_gap_block.py")
pytestmark = pytest.mark.slow
CMD = "/furuta/command"
#: 200 Hz: a foreign rig sampling twice as fast as the project's plant.
H_FAST = 0.005
#: A recording on a wall clock (stamps near 2023-11-14), as a real rig's driver stamps.
EPOCH_S = 1_700_000_000.0
CONTRACT_DATA = ("intervals", "usable", "irregular", "missing_samples", "non_finite_state",
                 "unknown_command", "sample_period_s", "duplicate_states")


# --------------------------------------------------------------------- helpers
def furuta(*args, env=None, timeout=600):
    """``python -m furuta_cli.cli ARGS`` as a user would run ``furuta``."""
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ) if env is None else env)


def furuta_many(commands, env=None, workers=2):
    """Several ``furuta`` invocations, two at a time (the machine has two cores)."""
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda args: furuta(*args, env=env), commands))


def steps_reference(t: float) -> float:
    """Balance at 0 until 6 s, then arm steps of +-1 rad every 3 s (the gap scenario's)."""
    return 0.0 if t < 6 else (1.0 if (t // 3) % 2 == 0 else -1.0)


@functools.lru_cache(maxsize=None)
def simulate(truth: tuple, h: float, seconds: float = 20.0):
    """Offline closed loop (no ROS) of the truth plant ``dict(truth)`` at sample period ``h``."""
    from furuta_control.control_params import CONTROL_TABLE, config_from_values
    from furuta_control.controller import Controller
    from furuta_control.offline import run_closed_loop
    from furuta_sim.plant_params import PLANT_TABLE, plant_from_values
    values = PLANT_TABLE.resolve({**dict(truth), "seed": 1, "sample_period_s": h})
    controller = Controller(config_from_values(CONTROL_TABLE.resolve({"sample_period_s": h})))
    run = run_closed_loop(plant_from_values(values), controller, seconds,
                          reference=steps_reference)
    assert run.catch_time is not None and run.catch_time < 5.0, run.catch_time
    # Up from the catch to the end: every sample is in the diagnosis' regime.
    assert np.all(np.abs(run.measured[run.t >= run.catch_time + 0.5, 0]) < 0.3)
    return run


def write_run(path: Path, run, *, t0: float = 1.0, names=("arm", "pendulum"),
              cmd_delay_ns: int = 1_500_000, keep=None, repeat=()) -> Path:
    """``run`` as a foreign contract bag: measured angles and the sensor's velocities."""
    m = run.measured
    keep = np.arange(run.t.size) if keep is None else np.asarray(keep)
    write_contract_bag(path, t0 + run.t[keep], m[keep, 0], m[keep, 2], run.u[keep],
                       names=names, cmd_delay_ns=cmd_delay_ns, theta_dot=m[keep, 1],
                       phi_dot=m[keep, 3],
                       repeat_states=[int(np.searchsorted(keep, k)) for k in repeat])
    return path


def gap_json(out) -> dict:
    """The one JSON object a successful ``furuta gap --json`` prints."""
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1, out.stdout[:2000]
    return json.loads(lines[0])


def effect(result: dict, name: str) -> dict:
    return next(e for e in result["effects"] if e["name"] == name)


def assert_one_line_error(out, *reasons: str) -> str:
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 1, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert len(lines) == 1, out.stderr[-2000:]
    assert lines[0].startswith("furuta gap: error: "), lines[0]
    for reason in reasons:
        assert reason in lines[0], (reason, lines[0])
    assert out.stdout == "", out.stdout[:500]
    return lines[0]


def summary(r: dict) -> str:
    top = ", ".join(f"{e['name']} {e['heldout_reduction'] or 0.0:.3f} "
                    f"{ {k: round(v, 5) for k, v in e['parameters'].items()} }"
                    for e in r["effects"][:3])
    return (f"verdict {r['verdict']}; channels "
            f"{[(c['name'], round(c['share'], 3)) for c in r['channels']]}; "
            f"gap {r['gap']['significance_sigma']:.1f} sigma; effects {top}")


# ------------------------------------------------------------------ the bags
#: name -> (truth plant, sample period, bag writing options, expected verdict,
#: fitted key -> (truth value, tolerance), dominant channel or None)
FOREIGN = {
    "coulomb_arm": ({"arm_friction.coulomb": 0.03}, H_FAST, {}, "coulomb_arm",
                    {"arm_friction.coulomb": (0.03, 0.003)}, "arm"),
    "input_delay": ({"actuator.delay_samples": 2}, H_FAST, {}, "input_delay",
                    {"actuator.delay_samples": (2, 0)}, "arm"),
    # 100 Hz, but stamped on a wall clock, the joints in the contract's
    # order and the command received 4 ms after the state.
    "sensor_offset_pendulum": ({"sensor.offset_theta": 0.015}, 0.01,
                               {"t0": EPOCH_S, "names": ("pendulum", "arm"),
                                "cmd_delay_ns": 4_000_000},
                               "sensor_offset_pendulum", {"sensor.offset_theta": (0.015, 0.002)},
                               "pendulum"),
    "nominal": ({}, H_FAST, {}, "none", {}, None),
}

#: States dropped from the coulomb_arm run (ten single ones and a run of
#: five) and states written twice: 15 missing samples in 11 gaps, 12 repeats.
DROPPED = [400, 733, 1010, 1499, 1777, 2100, 2345, 2901, 3333, 3700, *range(2600, 2605)]
REPEATED = [100, 250, 900, 1300, 1600, 2000, 2200, 2750, 3000, 3400, 3600, 3900]


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    """name -> (bag, out dir, the diagnosis' JSON) of every foreign bag, and the gappy one."""
    root = tmp_path_factory.mktemp("gap_bags")
    jobs = {}
    for name, (truth, h, options, *_rest) in FOREIGN.items():
        bag = write_run(root / name, simulate(tuple(sorted(truth.items())), h), **options)
        jobs[name] = bag
    run = simulate((("arm_friction.coulomb", 0.03),), H_FAST)
    keep = np.setdiff1d(np.arange(run.t.size), DROPPED)
    jobs["gappy"] = write_run(root / "gappy", run, keep=keep, repeat=REPEATED)
    # One bag with --out, the others in the default BAG.gap/.
    commands = [("gap", bag, "--json", "--no-rerun") + (("--out", root / "coulomb_out")
                                                         if name == "coulomb_arm" else ())
                for name, bag in jobs.items()]
    outs = furuta_many(commands)
    results = {}
    for (name, bag), out in zip(jobs.items(), outs):
        r = gap_json(out)
        print(f"{name}: {summary(r)}")
        folder = root / "coulomb_out" if name == "coulomb_arm" else Path(str(bag) + ".gap")
        results[name] = (bag, folder, r)
    return results


# ------------------------------------------------------ 1. another program's bag
@pytest.mark.parametrize("name", list(FOREIGN))
def test_a_foreign_bag_gets_the_truth_plants_effect(diagnosed, name):
    """A bag of another program, from a truth plant with one effect (or none), gets that
    effect as the verdict, its parameter near the truth, the gap in the right equation
    and the contract's keys; the augmented plant file loads with the fitted value."""
    from furuta_bringup.plant_config import plant_values
    from furuta_gap.candidates import VOCABULARY
    truth, h, _, verdict, fitted, dominant = FOREIGN[name]
    bag, folder, r = diagnosed[name]
    assert r["verdict"] == verdict, summary(r)

    # The contract's keys and types.
    assert isinstance(r["channels"], list) and len(r["channels"]) == 2
    assert {c["name"] for c in r["channels"]} == {"pendulum", "arm"}
    for c in r["channels"]:
        assert isinstance(c["share"], float) and 0.0 <= c["share"] <= 1.0
    assert isinstance(r["effects"], list) and r["effects"]
    for e in r["effects"]:
        assert e["name"] in VOCABULARY or all(p in VOCABULARY for p in e["name"].split("+"))
        assert isinstance(e["parameters"], dict) and e["parameters"]
        assert all(isinstance(v, (int, float)) for v in e["parameters"].values())
        # A reduction only of a significant gap (none: no figure at all).
        if r["gap"]["significant"]:
            assert isinstance(e["heldout_reduction"], float)
        else:
            assert e["heldout_reduction"] is None
    assert {e["name"] for e in r["effects"]} >= set(VOCABULARY) - {"none"}
    ranked = r["effects"][1:] if verdict != "none" else r["effects"]
    reductions = [e["heldout_reduction"] or 0.0 for e in ranked]
    assert reductions == sorted(reductions, reverse=True)          # best first
    for key in CONTRACT_DATA:
        assert key in r["data"], key
    assert all(isinstance(r["data"][k], int) for k in CONTRACT_DATA if k != "sample_period_s")
    assert r["data"]["sample_period_s"] == pytest.approx(h, rel=1e-6)
    n = int(round(20.0 / h))
    # Every interval is usable but the first DELAY_HISTORY, which lack the
    # commands before them (a delayed command would be unknown).
    assert r["data"]["intervals"] == n - 1
    assert r["data"]["short_command_history"] == DELAY_HISTORY
    assert r["data"]["usable"] == n - 1 - DELAY_HISTORY
    assert r["data"]["missing_samples"] == r["data"]["duplicate_states"] == 0
    assert r["bag"] == str(bag)
    assert Path(r["report"]) == folder / "report.html" and Path(r["report"]).is_file()
    assert (folder / "gap.json").is_file()
    assert "closed_loop" not in r                                  # --no-rerun

    shares = [c["share"] for c in r["channels"]]
    by_channel = {c["name"]: c["share"] for c in r["channels"]}
    if dominant is None:
        # No effect: the held-out gap is noise, and no reduction of it is given.
        assert r["gap"]["significance_sigma"] < 5.0, summary(r)
        assert not r["gap"]["significant"]
        assert all(e["heldout_reduction"] is None for e in r["effects"]), summary(r)
        assert "augmented_params" not in r
        assert not (folder / "augmented_plant.yaml").exists()
        assert sum(shares) == pytest.approx(1.0) or sum(shares) == 0.0
        return
    assert sum(shares) == pytest.approx(1.0, abs=1e-9)
    assert by_channel[dominant] > 0.8, r["channels"]

    top = r["effects"][0]
    assert top["name"] == verdict
    assert top["heldout_reduction"] > 0.8, summary(r)
    for key, (value, tolerance) in fitted.items():
        assert top["parameters"][key] == pytest.approx(value, abs=tolerance), top
    path = Path(r["augmented_params"])
    assert path == folder / "augmented_plant.yaml" and path.is_file()
    loaded = plant_values([str(path)])
    for key in fitted:
        assert loaded[key] == pytest.approx(top["parameters"][key], rel=1e-6, abs=1e-12), key
    # Everything else is the nominal plant, at the recording's sample period
    # (a delay in samples means the recording's samples).
    nominal = plant_values()
    assert loaded["sample_period_s"] == pytest.approx(h)
    changed = {k for k in nominal if loaded[k] != nominal[k]} - {"sample_period_s", "substeps"}
    assert changed <= set(fitted) | {"spring.neutral"}, changed


def test_a_delay_found_at_200_hz_is_the_recordings_delay_in_seconds(diagnosed):
    """The delay of a 200 Hz bag (2 samples of 5 ms) is reported as 10 ms, and the
    augmented plant file delays the command by 10 ms too (whatever its sample period)."""
    from furuta_bringup.plant_config import plant_values
    _, _, r = diagnosed["input_delay"]
    top = r["effects"][0]
    assert top["parameters"]["actuator.delay_samples"] == 2
    loaded = plant_values([r["augmented_params"]])
    seconds = loaded["actuator.delay_samples"] * loaded["sample_period_s"]
    print(f"delay_s {top['parameters']['delay_s']}; augmented plant: "
          f"{loaded['actuator.delay_samples']} samples of {loaded['sample_period_s']} s")
    assert top["parameters"]["delay_s"] == pytest.approx(2 * H_FAST, rel=1e-6)
    assert seconds == pytest.approx(2 * H_FAST, rel=1e-6)


# ------------------------------------------- 2. missing and repeated samples
def test_missing_and_repeated_samples_are_skipped_and_counted(diagnosed):
    """A foreign bag with 15 states lost (11 gaps) and 12 states sent twice is still
    diagnosed, and ``data`` counts them: the intervals across a gap are skipped."""
    _, _, r = diagnosed["gappy"]
    d = r["data"]
    n = int(round(20.0 / H_FAST)) - len(DROPPED)
    print("gappy data:", {k: d[k] for k in CONTRACT_DATA})
    assert d["missing_samples"] == len(DROPPED) == 15
    assert d["duplicate_states"] == len(REPEATED) == 12
    assert d["intervals"] == n - 1
    assert d["irregular"] == 11
    # After each gap the next DELAY_HISTORY intervals lack a command slot.
    present = np.ones(int(round(20.0 / H_FAST)), bool)
    present[list(DROPPED)] = False
    grid = np.flatnonzero(present)
    short = sum(1 for j in range(grid.size - 1) if grid[j + 1] - grid[j] == 1
                and (grid[j] < DELAY_HISTORY or not present[grid[j] - DELAY_HISTORY:grid[j]].all()))
    assert d["short_command_history"] == short
    assert d["usable"] == n - 1 - 11 - short
    assert d["non_finite_state"] == d["unknown_command"] == 0
    assert d["sample_period_s"] == pytest.approx(H_FAST, rel=1e-6)
    assert r["verdict"] == "coulomb_arm", summary(r)
    assert r["effects"][0]["parameters"]["arm_friction.coulomb"] == pytest.approx(0.03,
                                                                                  abs=0.003)
    # furuta analyze reads the same bag the same way.
    out = furuta("analyze", diagnosed["gappy"][0], "--json", timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    a = json.loads(out.stdout)
    assert a["samples"] == n and a["missing_samples"] == 15 and a["duplicate_states"] == 12


# ----------------------------------------------------------------- 3. errors
@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory, diagnosed):
    """name -> (argv after ``furuta``, reasons expected in the line, bag or None)."""
    root = tmp_path_factory.mktemp("gap_bad")
    run = simulate((), H_FAST)
    good = diagnosed["nominal"][0]
    cases = {}
    no_command = root / "no_command"
    m = run.measured
    write_contract_bag(no_command, run.t, m[:, 0], m[:, 2], None, theta_dot=m[:, 1],
                       phi_dot=m[:, 3])
    cases["no_command"] = (no_command, [f"no messages on {CMD}"])
    short = root / "short"
    write_run(short, run, keep=np.arange(3))
    cases["short"] = (short, ["too short"])
    # 1.5 s: a bag, readable, but fewer usable intervals than the diagnosis needs.
    brief = root / "brief"
    write_run(brief, run, keep=np.arange(300))
    cases["brief"] = (brief, [f"only {299 - DELAY_HISTORY} usable sample intervals",
                              "at least 300"])
    truncated = root / "truncated"
    write_run(truncated, run)
    (mcap_file,) = list(truncated.glob("*.mcap"))
    with open(mcap_file, "r+b") as stream:
        stream.truncate(20)       # inside the header: nothing readable
    cases["truncated"] = (truncated, ["unreadable bag"])
    garbage = root / "garbage"
    garbage.mkdir()
    (garbage / "metadata.yaml").write_text("rosbag2_bagfile_information: [\x00 {{ not a bag\n")
    (garbage / "garbage_0.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(4000))
    cases["garbage_metadata"] = (garbage, ["unreadable bag"])
    cases["missing"] = (root / "does_not_exist", ["no such bag"])
    # The bag reader's lines name the bag; the diagnosis' own (brief) gives its count.
    out = {name: (("gap", bag, "--json", "--no-rerun"),
                  [*([] if name == "brief" else [str(bag)]), *reasons], bag)
           for name, (bag, reasons) in cases.items()}
    bad_params = root / "bad_gain.yaml"
    bad_params.write_text("furuta_sim: {ros__parameters: {actuator.gain: -5}}\n")
    out["params_out_of_range"] = (("gap", good, "--params", bad_params, "--json", "--no-rerun",
                                   "--out", root / "bad_params_out"),
                                  ["actuator.gain", "-5", "out of range"], None)
    out["validate_seeds_0"] = (("gap", "validate", "--seeds", "0", "--json",
                                "--work", root / "validate_work"), ["--seeds", "at least 1"],
                               None)
    out["validate_unknown_effect"] = (("gap", "validate", "--effects", "nonsense", "--json",
                                       "--work", root / "validate_work"),
                                      ["--effects", "unknown nonsense"], None)
    return root, out


def test_bad_input_gives_one_line_and_exit_code_1(bad_inputs):
    """Each bad input (no command topic, too short, too few usable intervals, truncated,
    garbage, missing bag, an out-of-range nominal parameter, bad validate options)
    gives one line with its reason on stderr, exit code 1, nothing on stdout and no
    output folder."""
    root, cases = bad_inputs
    outs = furuta_many([argv for argv, _, _ in cases.values()])
    for (name, (argv, reasons, bag)), out in zip(cases.items(), outs):
        line = assert_one_line_error(out, *reasons)
        print(f"{name}: {line}")
        if bag is not None:
            assert not Path(str(bag) + ".gap").exists(), name
    assert not (root / "bad_params_out").exists()
    assert not (root / "validate_work").exists()


def test_validate_rejects_a_pair_of_unknown_effects(tmp_path):
    """``--effects`` takes pairs of known effects; a pair of unknown names is refused like
    a single unknown one (not a validation of no cases with exit code 0)."""
    out = furuta("gap", "validate", "--effects", "nonsense+other", "--seeds", "1", "--json",
                 "--work", tmp_path / "work", timeout=120)
    print(out.returncode, out.stdout[:300], out.stderr[-300:])
    assert_one_line_error(out, "--effects", "nonsense")


# ---------------------------------------------------------------- 4. report
def test_the_html_report_holds_its_figures(diagnosed):
    """The report of a diagnosis is one self-contained page with its five figures as
    inline PNGs: residuals, residual against velocity and angle, pendulum residual,
    spectra and autocorrelation; and it names the verdict."""
    _, _, r = diagnosed["coulomb_arm"]
    text = Path(r["report"]).read_text()
    images = re.findall(r"<img src='data:image/png;base64,([^']+)'", text)
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", text)
    print(len(images), "figures:", captions)
    assert text.count("<img") == len(images) == len(captions) == 5
    for data in images:
        assert base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"
    joined = " ".join(captions).lower()
    for word in ("velocity", "spectra", "autocorrelation"):
        assert word in joined, (word, captions)
    assert "<b>coulomb_arm</b>" in text
    assert "http://" not in text and "https://" not in text          # self-contained


# -------------------------------------------------------- 5. on the graph
@pytest.mark.graph
@pytest.mark.timeout(900)
def test_a_recorded_spring_is_found_and_the_closed_loop_rerun_matches(tmp_path):
    """A ``furuta run`` of the gap scenario on a plant with an arm spring is diagnosed as
    spring_arm; the closed-loop re-run on the augmented plant is more than halfway
    closer to the recording than the nominal one and catches at the recorded time; and
    ``furuta run --params`` accepts the augmented plant file."""
    from conftest import next_domain
    from furuta_bringup.plant_config import plant_values
    from furuta_common.processes import ros_environment
    env = ros_environment(next_domain())
    bag = tmp_path / "spring"
    out = furuta("run", "--scenario", "gap", "--seed", "1", "--set",
                 "furuta_sim.spring.stiffness=0.003", "--bag", bag, "--json", env=env,
                 timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    recorded = json.loads(out.stdout)

    # The broad family's null replays this bag's own scenario in process.
    from furuta_analysis.gap_input import recording_from_bag
    from furuta_bringup.gap_offline import null_of_bag
    rec, contents = recording_from_bag(bag)
    null, why = null_of_bag(contents, rec)
    assert null is not None, why
    replay = null(plant_values(overrides={"spring.stiffness": 0.003}))
    assert replay.t.size == rec.t.size
    assert np.median(np.diff(replay.t)) == pytest.approx(np.median(np.diff(rec.t)))
    from furuta_control.controller import BALANCE      # from 6 s on, as the scenario plays
    assert np.mean(replay.mode[replay.t > 6.0] == BALANCE) > 0.95
    assert np.mean(rec.mode[rec.t > 6.0] == BALANCE) > 0.95

    out = furuta("gap", bag, "--json", env=env, timeout=600)
    r = gap_json(out)
    print("spring:", summary(r))
    assert r["verdict"] == "spring_arm", summary(r)
    top = r["effects"][0]
    assert top["parameters"]["spring.stiffness"] == pytest.approx(0.003, abs=0.0005), top
    cl = r["closed_loop"]
    rows = {row["metric"]: row for row in cl["metrics"]}
    print("closed loop:", {k: (v["recorded"], v.get("nominal"), v.get("augmented"))
                           for k, v in rows.items()},
          "reduction", cl.get("reduction"))
    assert "skipped" not in cl, cl
    assert cl["reduction"] > 0.5, cl
    catch = rows["catch_time_s"]
    assert catch["recorded"] == pytest.approx(recorded["catch_time_s"])
    assert catch["augmented"] == pytest.approx(catch["recorded"], abs=0.05), catch
    assert len(re.findall("<img", Path(r["report"]).read_text())) == 6   # + the re-run

    augmented = r["augmented_params"]
    assert plant_values([augmented])["spring.stiffness"] == pytest.approx(
        top["parameters"]["spring.stiffness"], rel=1e-6)
    again = tmp_path / "again"
    out = furuta("run", "--scenario", "gap", "--seed", "1", "--params", augmented,
                 "--bag", again, "--json", env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    rerun = json.loads(out.stdout)
    print("furuta run --params augmented: catch", rerun["catch_time_s"], "recorded",
          recorded["catch_time_s"])
    assert rerun["catch_time_s"] is not None
    assert math.isfinite(rerun["phases"][-1]["phi_rms"])
