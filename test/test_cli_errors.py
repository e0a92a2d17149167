"""The ``furuta`` command's rule for bad input, and how it stops.

Bad input gets one line on stderr, ``furuta VERB: error: ...`` naming the
problem, exit code 1 and nothing on stdout: never a traceback, never
silently ignored. Output paths are checked before the work (a demo does not
run for a minute to fail at its report), a ``bag play --topics`` filter
must name topics of the bag, ``gap`` refuses unknown effect names and
options of the other job, and a scenario file is checked against the
nodes' parameter tables when it loads. SIGTERM and SIGHUP stop a verb as
Ctrl-C does (its clean-up runs, exit code 130, no process left), and
``--discovery`` keeps every ROS process of a command on this host unless
widened explicitly.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from bag_writer import write_contract_bag
from furuta_common.processes import ros_environment

ROOT = Path(__file__).resolve().parents[1]
JS = "/furuta/joint_states"
CMD = "/furuta/command"


# --------------------------------------------------------------------- helpers
def furuta(*args, env=None, timeout=180):
    """``python -m furuta_cli.cli ARGS`` as a user would run ``furuta``."""
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ) if env is None else env)


def one_line_error(out, *words: str) -> str:
    """Exit code 1, no stdout, no traceback, one stderr line with ``words``; the line."""
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    assert out.returncode == 1, (out.returncode, out.stderr[-2000:])
    assert out.stdout == "", out.stdout[-2000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr[-3000:]
    line = lines[0]
    assert line.startswith("furuta") and ": error: " in line, line
    for word in words:
        assert str(word) in line, (word, line)
    return line


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A small contract bag (2 s at 100 Hz, balancing) written by rosbags."""
    path = tmp_path_factory.mktemp("bags") / "small"
    t = np.arange(200) * 0.01
    write_contract_bag(path, t, 0.01 * np.sin(3 * t), 0.02 * np.sin(t), 0.01 * np.cos(t))
    return path


@pytest.fixture
def env(ros_domain):
    """An isolated ROS domain, should anything start a node."""
    return ros_environment(ros_domain)


# ---------------------------------------------------- 1. unwritable outputs
def test_params_write_to_an_impossible_folder(env):
    out = furuta("params", "--write", "/proc/nope", env=env)
    line = one_line_error(out, "furuta params: error:", "--write", "/proc/nope")
    assert "No such file or directory" in line


def test_params_write_to_a_file(tmp_path, env):
    target = tmp_path / "a_file"
    target.write_text("keep me\n")
    one_line_error(furuta("params", "--write", target, env=env), str(target), "not a folder")
    assert target.read_text() == "keep me\n"


def test_report_to_a_missing_folder(bag, env):
    out = furuta("report", bag, "--out", "/nonexistent/d/r.html", env=env)
    one_line_error(out, "furuta report: error:", "/nonexistent/d/r.html",
                   "No such file or directory")


def test_bag_export_to_a_missing_folder(bag, env):
    out = furuta("bag", "export", bag, "--mat", "/nonexistent/d/x.mat", env=env)
    one_line_error(out, "error:", "/nonexistent/d/x.mat", "No such file or directory")


def test_bag_export_names_the_file_it_writes(bag, tmp_path, env):
    out = furuta("bag", "export", bag, "--mat", tmp_path / "signals", "--json", env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["mat"] == str(tmp_path / "signals.mat")
    assert (tmp_path / "signals.mat").is_file()


def test_demo_refuses_an_impossible_folder_before_it_runs(env):
    started = time.monotonic()
    out = furuta("demo", "--out", "/proc/nope", env=env, timeout=300)
    one_line_error(out, "furuta demo: error:", "/proc/nope")
    assert time.monotonic() - started < 30, "the demo ran before it checked --out"


def test_gap_refuses_an_impossible_output_folder_before_the_diagnosis(bag, env):
    out = furuta("gap", bag, "--out", "/proc/nope/gap", "--no-rerun", env=env)
    one_line_error(out, "furuta gap: error:", "/proc/nope/gap")
    assert not Path(str(bag) + ".gap").exists()


def test_an_unchecked_os_error_is_one_line(monkeypatch, capsys):
    """The last resort in cli.main: an OSError no verb checked is its file and reason."""
    from furuta_cli import cli
    from furuta_cli.verbs import model as verb_model

    def fails(args):
        raise FileNotFoundError(2, "No such file or directory", "/some/where.yaml")
    monkeypatch.setattr(verb_model, "run", fails)
    assert cli.main(["model"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [
        "furuta model: error: /some/where.yaml: No such file or directory"]


def test_usage_errors_are_one_line_with_exit_code_1(env):
    one_line_error(furuta("model", "--h", "x", env=env), "furuta model: error:", "--h")
    one_line_error(furuta("nosuchverb", env=env), "furuta: error:", "nosuchverb")


# ------------------------------------------------------ 2. bag play --topics
def test_bag_play_with_an_unknown_topic_is_refused(bag, env):
    out = furuta("bag", "play", bag, "--topics", "/nope", env=env, timeout=60)
    line = one_line_error(out, "error:", str(bag), "/nope", JS, CMD)
    assert "/furuta/command" in line.split("/nope", 1)[1]      # the bag's topics listed


def test_bag_play_names_only_the_unknown_topics(bag, env):
    out = furuta("bag", "play", bag, "--topics", JS, "/nope", "/other", env=env, timeout=60)
    line = one_line_error(out, "/nope", "/other")
    assert line.index("/nope") < line.index("its topics")


# ------------------------------------------------------------ 3. gap --effects
def test_gap_of_a_bag_refuses_unknown_effects(bag, tmp_path, env):
    out = furuta("gap", bag, "--effects", "nope", "--no-rerun", "--out", tmp_path / "g",
                 env=env, timeout=600)
    one_line_error(out, "furuta gap: error:", "--effects", "nope", "coulomb_arm", "spring_arm")
    assert not (tmp_path / "g").exists()


def test_gap_of_a_bag_refuses_the_options_of_validate(bag, tmp_path, env):
    out = furuta("gap", bag, "--effects", "coulomb_arm", "--seeds", "2", "--no-rerun",
                 "--out", tmp_path / "g", env=env, timeout=600)
    one_line_error(out, "--effects", "--seeds", "gap validate")


def test_gap_validate_refuses_unknown_effects_and_bag_options(tmp_path, env):
    work = tmp_path / "work"
    one_line_error(furuta("gap", "validate", "--effects", "nope", "--work", work, env=env),
                   "--effects", "nope", "known:", "input_delay")
    one_line_error(furuta("gap", "validate", "--effects", "coulomb_arm+spring_arm",
                          "--no-pairs", "--work", work, env=env),
                   "coulomb_arm+spring_arm", "--no-pairs")
    one_line_error(furuta("gap", "validate", "--effects", ",", "--work", work, env=env),
                   "--effects")
    one_line_error(furuta("gap", "validate", "--no-rerun", "--work", work, env=env),
                   "--no-rerun")
    assert not work.exists()


def test_gap_validate_scenario_and_family_labels(tmp_path, env):
    one_line_error(furuta("gap", "validate", "--scenario", "identify", "--work",
                          tmp_path / "work", env=env),
                   "--scenario", "--offline")
    one_line_error(furuta("gap", "validate", "--offline", "--scenario", "nosuch",
                          "--effects", "none", env=env),
                   "nosuch")
    # A family's own labels are names there, and checked against that family.
    one_line_error(furuta("gap", "validate", "--offline", "--family", "nominal",
                          "--effects", "rigid_body:model.Mx0.5", env=env),
                   "rigid_body:model.Mx0.5", "nominal family", "rigid_body:model.Mx0.85")
    assert not (tmp_path / "work").exists()


def test_validate_refuses_unknown_cases_as_a_library_call(tmp_path):
    from furuta_bringup.gap_validate import validate
    from furuta_gap.errors import GapError
    with pytest.raises(GapError, match="no validation case nope"):
        validate(1, tmp_path / "work", only=["nope"])
    with pytest.raises(GapError, match="coulomb_arm\\+spring_arm"):
        validate(1, tmp_path / "work", pairs=False, only=["coulomb_arm+spring_arm"])
    assert not (tmp_path / "work").exists()


# ------------------------------------------------------------- 4. scenarios
def test_every_built_in_scenario_loads():
    from furuta_bringup.scenario import load_scenario
    files = sorted((ROOT / "scenarios").glob("*.yaml"))
    assert len(files) >= 6
    for path in files:
        scenario = load_scenario(str(path))
        assert scenario.duration_s > 0
        assert load_scenario(path.stem).events == scenario.events


def scenario_file(tmp_path: Path, event: str, name: str = "bad") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\nduration_s: 1\nevents:\n  - {event}\n")
    return path


BAD_EVENTS = {
    "unknown node": ("{at_s: 0.5, set: {furuta_controler: {compensation.enabled: true}}}",
                     ["at 0.5 s", "'furuta_controler'", "did you mean 'furuta_controller'",
                      "furuta_sim"]),
    "unknown parameter": ("{at_s: 0.5, set: {furuta_controller: {compensation.enabld: true}}}",
                          ["at 0.5 s", "furuta_controller", "'compensation.enabld'",
                           "did you mean 'compensation.enabled'"]),
    "out of range": ("{at_s: 0.25, set: {furuta_controller: {compensation.coulomb: -5}}}",
                     ["at 0.25 s", "furuta_controller", "compensation.coulomb", "-5",
                      "out of range"]),
    "wrong type": ("{at_s: 0.5, set: {furuta_controller: {compensation.enabled: 3}}}",
                   ["furuta_controller", "compensation.enabled", "must be bool"]),
    "plant out of range": ("{at_s: 0, set: {furuta_sim: {arm_friction.coulomb: -1}}}",
                           ["at 0 s", "furuta_sim", "arm_friction.coulomb", "out of range"]),
    "unknown service node": ("{at_s: 0.5, call: [/furuta_frictoin/reset]}",
                             ["/furuta_frictoin/reset", "'furuta_frictoin'"]),
    "mistyped key": ("{at_s: 0.5, sett: {furuta_controller: {compensation.enabled: true}}}",
                     ["event 1", "sett"]),
}


@pytest.mark.parametrize("case", list(BAD_EVENTS))
def test_a_bad_scenario_event_is_refused_when_it_loads(tmp_path, case):
    from furuta_bringup.scenario import ScenarioError, load_scenario
    event, words = BAD_EVENTS[case]
    path = scenario_file(tmp_path, event)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path)), message
    for word in words:
        assert word in message, (word, message)


def test_furuta_run_refuses_a_misspelled_node_before_it_starts(tmp_path, env):
    path = scenario_file(tmp_path, BAD_EVENTS["unknown node"][0])
    out = furuta("run", "--scenario", path, "--bag", tmp_path / "bag", env=env, timeout=300)
    one_line_error(out, "furuta run: error:", str(path), "furuta_controler")
    assert not (tmp_path / "bag").exists() and not (tmp_path / "bag.run").exists()


def test_plant_changes_stay_valid_for_a_driver_run(tmp_path):
    """A scenario may set the simulated plant's physics (a driver run skips them)."""
    from furuta_bringup.scenario import load_scenario
    path = scenario_file(tmp_path, "{at_s: 0.5, set: {furuta_sim: {arm_friction.coulomb: 0.04},"
                                   " furuta_controller: {reference.phi: 0.1}}}")
    scenario = load_scenario(str(path))
    assert scenario.changes_at(0.5)["furuta_sim"] == {"arm_friction.coulomb": 0.04}


def test_a_stored_scenario_is_still_parsed_leniently():
    """Analysis reads the scenario stored in a bag: a parameter renamed since is no reason
    to lose its phases."""
    from furuta_bringup.scenario import ScenarioError, parse_scenario
    doc = {"name": "old", "duration_s": 10, "phases": [{"name": "p", "start_s": 1, "end_s": 9}],
           "events": [{"at_s": 1, "set": {"furuta_controller": {"renamed.since": 1.0}}}]}
    assert parse_scenario(doc, strict=False).phases[0].name == "p"
    with pytest.raises(ScenarioError, match="renamed.since"):
        parse_scenario(doc)                        # a scenario about to run is checked


# ---------------------------------------------------------- 5. --discovery
def test_an_unknown_discovery_range_is_refused(env):
    one_line_error(furuta("--discovery", "nope", "model", env=env), "--discovery", "nope",
                   "localhost")
    one_line_error(furuta("model", "--discovery", env=env), "--discovery")


def test_the_help_says_what_widening_discovery_exposes():
    out = furuta("--help")
    assert out.returncode == 0
    text = " ".join(out.stdout.split())
    assert "--discovery" in text and "other hosts" in text and "set their parameters" in text


def _seen_by_the_verb(monkeypatch, argv: list[str]) -> dict:
    """Run cli.main(argv) in process with ``model``'s run replaced by a spy of os.environ."""
    from furuta_cli import cli
    from furuta_cli.verbs import model as verb_model
    from furuta_common import processes
    seen = {}
    # The chosen range is process-wide: put it back for the tests that follow.
    monkeypatch.setattr(processes, "_discovery", processes.discovery_range())
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        if key in os.environ:
            monkeypatch.setenv(key, os.environ[key])
        else:
            monkeypatch.delenv(key, raising=False)

    def spy(args):
        seen.update({k: os.environ.get(k) for k in (
            "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")})
        seen["json"] = args.json
        return 0
    monkeypatch.setattr(verb_model, "run", spy)
    assert cli.main(argv) == 0
    return seen


def test_discovery_is_this_host_only_by_default(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.168.1.7;10.0.0.3")
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "0")
    seen = _seen_by_the_verb(monkeypatch, ["model", "--json"])
    assert seen == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": None,
                    "ROS_LOCALHOST_ONLY": None, "json": True}
    # and so for every process the command starts afterwards
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in os.environ


def test_discovery_widened_explicitly_anywhere_on_the_line(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.168.1.7")
    seen = _seen_by_the_verb(monkeypatch, ["model", "--discovery=subnet"])
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert seen["ROS_STATIC_PEERS"] == "192.168.1.7"
    seen = _seen_by_the_verb(monkeypatch, ["--discovery", "off", "model", "--json"])
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "OFF" and seen["json"] is True


# ------------------------------------------------------------ 6. SIGTERM
def _stat(pid: int):
    """(ppid, session, start time) of ``pid``, or None if it is gone or a zombie."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[3]), int(fields[19])


def _pids() -> list[int]:
    return [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()]


def _tagged(tag: str) -> dict[int, int]:
    """pid -> start time of every live process whose environment holds ``tag``."""
    found = {}
    for pid in _pids():
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            continue
        st = _stat(pid)
        if st is not None and tag.encode() in environ.split(b"\0"):
            found[pid] = st[2]
    return found


def _descendants(root: int) -> dict[int, int]:
    """pid -> start time of every live descendant of ``root``."""
    table = {pid: st for pid in _pids() if (st := _stat(pid)) is not None}
    out, frontier = {}, {root}
    while frontier:
        children = {pid for pid, st in table.items() if st[0] in frontier and pid not in out}
        out.update({pid: table[pid][2] for pid in children})
        frontier = children
    return out


def _alive(procs: dict[int, int]) -> dict[int, int]:
    return {pid: start for pid, start in procs.items()
            if (st := _stat(pid)) is not None and st[2] == start}


VERBS_THAT_START_NODES = {
    # the first period's node graph starts after a baseline of --seconds
    "bench": (["bench", "--periods", "0.01", "--seconds", "8", "--lockstep-s", "5"],
              "plant and controller in real time", 2),
    "run": (["run", "--scenario", "balance", "--lockstep"], "graph up", 4),
}


@pytest.mark.graph
@pytest.mark.timeout(300)
@pytest.mark.parametrize("verb, sig", [("bench", signal.SIGTERM), ("run", signal.SIGTERM),
                                       ("bench", signal.SIGHUP)],
                         ids=["bench-SIGTERM", "run-SIGTERM", "bench-SIGHUP"])
def test_a_stop_signal_runs_the_cleanup_and_exits_130(verb, sig, env, tmp_path):
    """The first SIGTERM or SIGHUP is Ctrl-C: the verb's clean-up stops its nodes (a run's
    recorder closes its bag), a repeat during it is ignored, exit code 130, nothing left."""
    argv, started_line, nodes = VERBS_THAT_START_NODES[verb]
    if verb == "run":
        argv = argv + ["--bag", tmp_path / "bag"]
    tag = f"FURUTA_TEST_TAG={uuid.uuid4().hex}"
    env = dict(env, FURUTA_TEST_TAG=tag.split("=", 1)[1])
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "furuta_cli.cli", *map(str, argv)],
                                stdout=subprocess.PIPE, stderr=err, text=True, env=env,
                                cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        children: dict[int, int] = {}
        while time.monotonic() < deadline:
            assert proc.poll() is None, err_path.read_text()[-3000:]
            children = _descendants(proc.pid)
            if started_line in err_path.read_text() and len(children) >= nodes:
                break
            time.sleep(0.2)
        else:
            pytest.fail(f"{verb} did not start its nodes: {err_path.read_text()[-3000:]}")
        time.sleep(1.0)                         # the nodes are up and talking
        children.update(_descendants(proc.pid))
        assert set(children) <= set(_tagged(tag))     # they inherited its environment
        stopped = time.monotonic()
        proc.send_signal(sig)
        time.sleep(0.3)
        proc.send_signal(sig)                   # a repeat while the clean-up runs: ignored
        out, _ = proc.communicate(timeout=20)
        took = time.monotonic() - stopped
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    stderr = err_path.read_text()
    assert "Traceback" not in stderr, stderr[-3000:]
    assert proc.returncode == 130, (proc.returncode, stderr[-3000:])
    assert stderr.strip().splitlines()[-1] == f"furuta {verb}: interrupted", stderr[-2000:]
    assert out == ""
    print(f"{verb}: {len(children)} child processes, exited {took:.1f} s after the signal")
    time.sleep(0.5)
    assert not _alive(children), f"left behind: {_alive(children)}"
    assert not _tagged(tag), f"left behind: {_tagged(tag)}"
    session = proc.pid                           # its own session: nothing of it remains
    assert not [p for p in _pids() if (st := _stat(p)) is not None and st[1] == session]
    if verb == "run":                            # the recorder closed the bag it had
        info = furuta("bag", "info", tmp_path / "bag", "--json", env=env)
        assert info.returncode == 0, info.stderr[-2000:]
        assert json.loads(info.stdout)["topics"][JS]["count"] > 0
