"""Bags: recording (clean stop and SIGKILL), replay, analysis of foreign bags, errors.

What the README's "Bags" section promises, checked from the outside: the
recorder's bags are read by rosbags *and* by the mcap library's own reader
with the counts that were published; a SIGKILL loses at most the open
segment; ``furuta bag play`` reproduces the recorded order and spacing;
``furuta analyze`` works on any bag that meets CONTRACT.md (another
program's, another sample rate, joints in another order, no stamp echo in
the command); a missing, corrupt or wholly cut bag gives one line and exit
code 1; and a whole ``furuta run`` reports from its own bag.
"""
import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml

from bag_writer import write_contract_bag
from conftest import node_argv

pytestmark = pytest.mark.graph

JS = "/furuta/joint_states"
CMD = "/furuta/command"
RECORDER_STATUS = "/furuta/recorder/status"
PHASE_KEYS = ("name", "t_start_s", "t_end_s", "phi_rms", "phi_p2p", "phi_mean_error",
              "theta_rms")


# --------------------------------------------------------------------- helpers
def furuta(*args, env=None, timeout=300):
    """``python -m furuta_cli.cli ARGS`` as a user would run ``furuta``."""
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ) if env is None else env)


def furuta_many(commands, env=None):
    """Several ``furuta`` invocations at once (each one is a separate process)."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        return list(pool.map(lambda args: furuta(*args, env=env), commands))


def rosbags_messages(bag: Path) -> dict:
    """topic -> [(receive time ns, message)] read with rosbags; plus metadata counts."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict = {}
    with Reader(bag) as reader:
        meta_counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, stamp, data in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, store.deserialize_cdr(data,
                                                                                 conn.msgtype)))
    return out, meta_counts


def mcap_messages(bag: Path) -> tuple[dict, list[str]]:
    """topic -> [(log time ns, decoded message)] read with the mcap library, every file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    files = sorted(p.name for p in bag.glob("*.mcap"))
    out: dict = {}
    for name in files:
        with open(bag / name, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                    log_time_order=False):
                out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out, files


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def listed_files(bag: Path) -> list[str]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return list(info["relative_file_paths"])


# Item 4's synthetic run: 200 Hz, hanging for 2 s, then upright for 10 s with
# an arm limit cycle phi = A sin(2 pi f t). 10 s at 0.8 Hz is 8 whole periods
# and puts f on an FFT bin (resolution 1 / 10 s = 0.1 Hz).
H = 0.005
T_SWITCH = 2.0
T_END = 12.0
A_PHI = 0.02
F_PHI = 0.8
A_THETA = 0.002
F_THETA = 1.7


def synthetic_signals(n_samples: int | None = None):
    n = int(round(T_END / H)) if n_samples is None else n_samples
    t = np.arange(n) * H
    phi = A_PHI * np.sin(2 * np.pi * F_PHI * t)
    theta = np.where(t < T_SWITCH - 1e-9, math.pi, A_THETA * np.sin(2 * np.pi * F_THETA * t))
    u = 0.05 * np.sin(2 * np.pi * 0.37 * t) + 1e-3 * np.arange(n) / n   # every value distinct
    return t, theta, phi, u


def assert_one_line_error(out, bag):
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 1, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert len(lines) == 1, out.stderr
    assert "error" in lines[0] and str(bag) in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------- 1. record
@pytest.mark.quick      # the quick loop's one recorder node on the graph
def test_recorded_bag_is_read_by_rosbags_and_mcap_with_the_published_counts(graph, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from furuta_common import msgs
    from furuta_common.qos import RECORD_QOS
    group, client = graph
    bag = tmp_path / "bag"
    # Short segments, so that the clean stop has several to merge.
    group.start("recorder", node_argv("furuta_recorder.recorder_node", [],
                                      [f"bag_path:={bag}", f"topics:={JS},{CMD}",
                                       "segment_s:=0.2"]))
    status = client.collect(Float64MultiArray, RECORDER_STATUS, RECORD_QOS)
    states = client.publisher(JointState, JS, RECORD_QOS)
    commands = client.publisher(Float64MultiArray, CMD, RECORD_QOS)
    client.wait_for(lambda: states.get_subscription_count() >= 1
                    and commands.get_subscription_count() >= 1, 30.0, "the recorder to subscribe")
    n = 120
    sent_x, sent_u = [], []
    for k in range(n):                                    # about 1.2 s: several segments
        stamp = 1_000_000_000 + k * 10_000_000
        x = (0.3 - 0.001 * k, 0.01 * k, -0.5 + 0.002 * k, 0.25 * math.sin(k))
        u = 0.001 * k - 0.05
        states.publish(msgs.joint_state(stamp, x))
        commands.publish(msgs.command(u, stamp * 1e-9))
        sent_x.append((stamp, x))
        sent_u.append((u, stamp * 1e-9))
        client.spin_for(0.01)
    client.wait_for(lambda: status and status[-1].data[0] >= 2 * n, 30.0,
                    "the recorder's status to report every message")
    assert list(status[-1].data) == [2 * n, n, 2]         # messages, states, topics seen
    codes = group.stop(names=["recorder"], grace_s=30.0)
    assert codes["recorder"] == 0

    # A clean stop leaves one merged file, listed, and no segment leftovers.
    assert sorted(p.name for p in bag.glob("*.mcap")) == listed_files(bag)
    assert len(listed_files(bag)) == 1
    assert not (bag / ".segments").exists()

    by_rosbags, meta_counts = rosbags_messages(bag)
    by_mcap, files = mcap_messages(bag)
    assert files == listed_files(bag)
    for readout in (by_rosbags, by_mcap):
        assert {topic: len(v) for topic, v in readout.items()} == {JS: n, CMD: n}
    assert meta_counts == {JS: n, CMD: n}
    # Same receive times from both readers, increasing.
    for topic in (JS, CMD):
        times = [s for s, _ in by_rosbags[topic]]
        assert times == [s for s, _ in by_mcap[topic]]
        assert all(b > a for a, b in zip(times, times[1:]))
    # The bytes published are the bytes stored: field values, both readers.
    for k in (0, 1, n // 2, n - 1):
        stamp, (theta, theta_dot, phi, phi_dot) = sent_x[k]
        for readout in (by_rosbags, by_mcap):
            msg = readout[JS][k][1]
            assert stamp_ns(msg) == stamp
            assert list(msg.name) == ["arm", "pendulum"]
            assert list(msg.position) == [phi, theta]
            assert list(msg.velocity) == [phi_dot, theta_dot]
            cmd = readout[CMD][k][1]
            assert list(cmd.data) == list(sent_u[k])
            assert cmd.layout.dim[0].label == "u, sample_stamp_s"


# ---------------------------------------------------------------- 2. SIGKILL
#: Between publishing a message and the recorder holding it in its open
#: segment: DDS delivery and the callback, on a loaded 2-core machine.
DELIVERY_MARGIN_S = 0.25


def test_sigkill_loses_at_most_the_last_second(graph, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from furuta_common import msgs
    from furuta_common.qos import RECORD_QOS
    group, client = graph
    bag = tmp_path / "bag"
    recorder = group.start("recorder", node_argv("furuta_recorder.recorder_node", [],
                                                 [f"bag_path:={bag}", f"topics:={JS},{CMD}"]))
    states = client.publisher(JointState, JS, RECORD_QOS)
    commands = client.publisher(Float64MultiArray, CMD, RECORD_QOS)
    client.wait_for(lambda: states.get_subscription_count() >= 1
                    and commands.get_subscription_count() >= 1, 30.0, "the recorder to subscribe")
    period, n = 0.01, 400                                   # 100 Hz for 4 s
    published = []                                          # wall time of each publish
    start = time.monotonic()
    for k in range(n):
        delay = start + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        stamp = k * 10_000_000
        states.publish(msgs.joint_state(stamp, (0.0, 0.0, 0.001 * k, 0.0)))
        commands.publish(msgs.command(0.001 * k, stamp * 1e-9))
        published.append(time.monotonic())
    assert recorder.running, recorder.log_tail()
    recorder.signal_group(signal.SIGKILL)
    killed_at = time.monotonic()
    recorder.popen.wait(10.0)
    assert recorder.popen.returncode == -signal.SIGKILL

    by_rosbags, meta_counts = rosbags_messages(bag)
    by_mcap, files = mcap_messages(bag)
    listed = listed_files(bag)
    assert listed and set(listed) <= set(files)
    for topic in (JS, CMD):
        assert meta_counts[topic] == len(by_rosbags[topic]) == len(by_mcap[topic])
    # What is held is a prefix of what was published: no gap, no repeat.
    kept = len(by_rosbags[JS])
    assert [stamp_ns(m) for _, m in by_rosbags[JS]] == [k * 10_000_000 for k in range(kept)]
    assert [stamp_ns(m) for _, m in by_mcap[JS]] == [k * 10_000_000 for k in range(kept)]
    assert [m.data[0] for _, m in by_rosbags[CMD]] == [0.001 * k
                                                        for k in range(len(by_rosbags[CMD]))]
    # Everything published up to 1 s (plus the delivery margin) before the kill.
    must_keep = sum(1 for p in published if p <= killed_at - 1.0 - DELIVERY_MARGIN_S)
    assert must_keep > 200
    print(f"SIGKILL: {n} published, {kept} states kept, {must_keep} required; last kept "
          f"published {killed_at - published[kept - 1]:.3f} s before the kill; files {files}")
    assert kept >= must_keep, (kept, must_keep)
    assert len(by_rosbags[CMD]) >= must_keep
    # Receive times increase, within each topic and through the files in order.
    for topic in (JS, CMD):
        times = [s for s, _ in by_rosbags[topic]]
        assert all(b > a for a, b in zip(times, times[1:]))
        assert times == [s for s, _ in by_mcap[topic]]
    all_times = [s for name in files for s in _log_times(bag / name)]
    assert all(b >= a for a, b in zip(all_times, all_times[1:]))


def _log_times(path: Path) -> list[int]:
    from mcap.reader import make_reader
    with open(path, "rb") as stream:
        return [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]


# ------------------------------------------------------------------ 3. replay
def test_bag_play_reproduces_order_and_spacing_over_rate(graph, ros_domain, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from furuta_common.processes import ros_environment
    from furuta_common.qos import RECORD_QOS
    group, client = graph
    # 50 states 40 ms apart with a 600 ms pause in the middle (so that the
    # span checks the pause too), commands in between (not asked for).
    gaps = [0.04] * 49
    gaps[24] = 0.6
    t = np.concatenate([[0.0], np.cumsum(gaps)])
    theta = 0.1 * np.cos(t)
    phi = np.linspace(-1.0, 1.0, t.size)
    bag = tmp_path / "bag"
    write_contract_bag(bag, t, theta, phi, u=np.arange(t.size) * 0.01)
    received, sent, other = [], [], []

    def on_state(msg, info):
        # The writer's timestamp that DDS carries with each sample: the
        # player's timing, without this (loaded) process's wake-up jitter.
        sent.append(info["source_timestamp"] * 1e-9)
        received.append(msg)
    client.node.create_subscription(JointState, JS, on_state, RECORD_QOS)
    client.node.create_subscription(Float64MultiArray, CMD, other.append, RECORD_QOS)
    started = time.monotonic()
    play = subprocess.Popen([sys.executable, "-m", "furuta_cli.cli", "bag", "play",
                             str(bag), "--rate", "2", "--topics", JS, "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_environment(ros_domain))
    seen = {}                                   # when the player's publisher showed up

    def ended() -> bool:
        if "publisher" not in seen and client.node.count_publishers(JS) >= 1:
            seen["publisher"] = time.monotonic() - started
        if "first" not in seen and received:
            seen["first"] = time.monotonic() - started
        return play.poll() is not None
    try:
        client.wait_for(ended, 120.0, "furuta bag play to end")
    finally:
        if play.poll() is None:
            play.kill()
    out, err = play.communicate()
    seen["exit"] = time.monotonic() - started
    client.spin_for(0.5)
    assert play.returncode == 0, err[-2000:]
    assert json.loads(out)["published"] == {JS: t.size}

    assert other == []                                    # --topics: only the states
    assert len(received) == t.size, (
        f"{len(received)} of {t.size} played messages received; s after the start: {seen}; "
        f"first stamp received {stamp_ns(received[0]) * 1e-9 if received else None}")
    assert [stamp_ns(m) for m in received] == [int(round(s * 1e9)) for s in t]
    assert [list(m.name) for m in received] == [["pendulum", "arm"]] * t.size
    np.testing.assert_array_equal([m.position[1] for m in received], phi)
    np.testing.assert_array_equal([m.position[0] for m in received], theta)

    recorded = np.diff(t) / 2.0                            # --rate 2
    played = np.diff(sent)
    span = sent[-1] - sent[0]
    print(f"replay: span {span:.4f} s (expected {recorded.sum():.4f}), median interval "
          f"{np.median(played) * 1e3:.2f} ms (expected {np.median(recorded) * 1e3:.2f}), "
          f"pause {played[24]:.4f} s (expected {recorded[24]:.4f}); {seen}")
    assert span == pytest.approx(recorded.sum(), rel=0.10), (span, recorded.sum())
    assert np.median(played) == pytest.approx(np.median(recorded), rel=0.10), (
        np.median(played), np.median(recorded))
    assert played[24] == pytest.approx(recorded[24], rel=0.10)   # the pause


# ---------------------------------------------------- 4. another program's bag
def test_analyze_a_foreign_bag_at_another_rate(tmp_path):
    t, theta, phi, u = synthetic_signals()
    bag = tmp_path / "foreign"
    write_contract_bag(bag, t, theta, phi, u)
    out = furuta("analyze", bag, "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout)
    print("foreign bag:", {k: r["phases"][0][k] for k in (
        "t_start_s", "phi_rms", "phi_p2p", "phi_mean_error", "theta_rms", "limit_cycle_hz",
        "limit_cycle_amplitude")}, "catch", r["catch_time_s"], "h", r["sample_period_s"])

    assert r["sample_period_s"] == pytest.approx(H, abs=1e-9)
    assert r["samples"] == t.size and r["missing_samples"] == 0
    # The first sample with |theta| < 0.3 is the first upright one.
    assert r["catch_time_s"] == pytest.approx(T_SWITCH, abs=H / 2)
    assert len(r["phases"]) == 1
    p = r["phases"][0]
    for key in PHASE_KEYS:
        assert key in p, key
    assert p["t_start_s"] == pytest.approx(T_SWITCH, abs=H / 2)
    assert p["t_end_s"] == pytest.approx(t[-1], abs=H)
    # 8 whole periods: the RMS about the mean is A / sqrt(2) up to rounding.
    assert p["phi_rms"] == pytest.approx(A_PHI / math.sqrt(2), rel=0.005)
    # Samples fall within 2 pi f h / 2 = 0.0126 rad of phase of the peaks: cos > 0.9999.
    assert p["phi_p2p"] == pytest.approx(2 * A_PHI, rel=0.005)
    assert abs(p["phi_mean_error"]) < 0.01 * A_PHI
    # theta: 17 periods in 10 s, RMS A/sqrt(2) to within a fraction of a percent.
    assert p["theta_rms"] == pytest.approx(A_THETA / math.sqrt(2), rel=0.02)
    # f sits on a bin: the peak is exact up to the parabolic refinement; the
    # window's coherent gain is corrected, the linear detrend of 8 periods
    # leaks a few per mille into the bin.
    assert p["limit_cycle_hz"] == pytest.approx(F_PHI, rel=0.01)
    assert p["limit_cycle_amplitude"] == pytest.approx(A_PHI, rel=0.05)
    assert r["topics"] == {JS: t.size, CMD: t.size}

    # The unstamped commands are matched to the states by receive time.
    mat = tmp_path / "foreign.mat"
    out = furuta("bag", "export", bag, "--mat", mat)
    assert out.returncode == 0, out.stderr[-2000:]
    from scipy.io import loadmat
    data = loadmat(mat)
    np.testing.assert_allclose(np.ravel(data["t"]), t, atol=1e-9)
    np.testing.assert_array_equal(np.ravel(data["u"]), u)
    np.testing.assert_array_equal(np.ravel(data["theta"]), theta)


def test_a_recording_whose_first_samples_precede_its_start_mark_is_analysed(tmp_path):
    """A live recording (the dashboard's Record, no scenario): the recorder marks its start
    once every stream is in, after the first samples, so they lie before t = 0. Such a bag
    was refused with a traceback; its phase now starts at the mark."""
    t, _, phi, u = synthetic_signals()
    theta = A_THETA * np.sin(2 * np.pi * F_THETA * t)         # balancing all along
    bag = tmp_path / "live"
    mark = float(t[0]) + 0.3
    write_contract_bag(bag, t, theta, phi, u, custom_data={"scenario_start_s": f"{mark:.9f}"})
    out = furuta("analyze", bag, "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout)
    assert r["scenario"] == "recorded" and r["scenario_start_s"] == pytest.approx(mark)
    (phase,) = r["phases"]
    assert phase["t_start_s"] == pytest.approx(0.0, abs=H)
    assert phase["t_end_s"] == pytest.approx(t[-1] - mark, abs=H)


# ----------------------------------------------------------------- 5. errors
@pytest.fixture(scope="module")
def broken_bags(tmp_path_factory):
    """name -> (bag path, the reason expected in the line or None)."""
    root = tmp_path_factory.mktemp("broken")
    cases = {"missing": (root / "does_not_exist", "no such bag")}
    garbage = root / "garbage"
    garbage.mkdir()
    (garbage / "metadata.yaml").write_text("rosbag2_bagfile_information: [\x00 {{ not a bag\n")
    (garbage / "garbage_0.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(4000))
    cases["garbage_metadata"] = (garbage, "unreadable bag")
    # Cut inside the MCAP header: nothing is readable (a later cut gives what it
    # holds up to the cut, with a warning: test_bag_cut.py).
    truncated = root / "truncated"
    write_contract_bag(truncated, *synthetic_signals())
    (mcap_file,) = list(truncated.glob("*.mcap"))
    with open(mcap_file, "r+b") as stream:
        stream.truncate(20)
    cases["truncated"] = (truncated, "unreadable bag")
    t, theta, phi, _ = synthetic_signals()
    no_command = root / "no_command"
    write_contract_bag(no_command, t, theta, phi, u=None)
    cases["no_command"] = (no_command, f"no messages on {CMD}")
    short = root / "short"
    write_contract_bag(short, *synthetic_signals(3))
    cases["short"] = (short, "too short")
    return root, cases


VERBS = {
    "analyze": lambda bag, root: ("analyze", bag, "--json"),
    "bag info": lambda bag, root: ("bag", "info", bag, "--json"),
    "report": lambda bag, root: ("report", bag, "--out", root / f"{Path(bag).name}.html"),
    "bag export": lambda bag, root: ("bag", "export", bag, "--mat",
                                     root / f"{Path(bag).name}.mat"),
}


def test_broken_bags_give_one_line_and_exit_code_1(broken_bags):
    root, cases = broken_bags
    jobs = [(case, verb) for case in cases for verb in VERBS]
    outs = furuta_many([VERBS[verb](cases[case][0], root) for case, verb in jobs])
    for (case, verb), out in zip(jobs, outs):
        bag, reason = cases[case]
        if verb == "bag info" and case in ("no_command", "short"):
            # Valid bags: info tells what is in them.
            assert out.returncode == 0, (case, out.stderr)
            info = json.loads(out.stdout)
            expected = {JS: 3, CMD: 3} if case == "short" else {JS: 2400}
            assert {k: v["count"] for k, v in info["topics"].items()} == expected
            continue
        line = assert_one_line_error(out, bag)
        assert reason in line, (case, verb, line)
        assert out.stdout == "", (case, verb, out.stdout[:500])
        if verb == "report":
            assert not (root / f"{Path(bag).name}.html").exists()
        if verb == "bag export":
            assert not (root / f"{Path(bag).name}.mat").exists()


# ------------------------------------------------------------- 6. a whole run
def test_furuta_run_reports_from_its_bag_and_the_bag_tools_agree(ros_domain, tmp_path):
    from furuta_common.processes import ros_environment
    env = ros_environment(ros_domain)
    bag = tmp_path / "step_bag"
    out = furuta("run", "--scenario", "step", "--json", "--bag", bag, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    run = json.loads(out.stdout)
    assert run["bag"] == str(bag)
    assert run["catch_time_s"] is not None
    assert [p["name"] for p in run["phases"]] == ["before_step", "step"]
    for phase in run["phases"]:
        for key in PHASE_KEYS:
            assert key in phase, key

    html, mat = tmp_path / "report.html", tmp_path / "run.mat"
    analyze, report, export, info = furuta_many([
        ("analyze", bag, "--json"), ("report", bag, "--out", html),
        ("bag", "export", bag, "--mat", mat), ("bag", "info", bag, "--json")], env=env)

    assert analyze.returncode == 0, analyze.stderr[-2000:]
    again = json.loads(analyze.stdout)
    assert again["catch_time_s"] == run["catch_time_s"]
    assert [{k: p[k] for k in PHASE_KEYS} for p in again["phases"]] == \
        [{k: p[k] for k in PHASE_KEYS} for p in run["phases"]]
    assert again["step"] == run["step"]
    assert again["samples"] == run["samples"] >= 2190

    assert export.returncode == 0, export.stderr[-2000:]
    from scipy.io import loadmat
    data = loadmat(mat)
    lengths = {k: np.ravel(data[k]).size for k in ("t", "theta", "phi", "u")}
    assert set(lengths.values()) == {run["samples"]}, lengths
    assert np.all(np.diff(np.ravel(data["t"])) > 0)
    assert np.isfinite(np.ravel(data["u"])).all()

    assert info.returncode == 0, info.stderr[-2000:]
    facts = json.loads(info.stdout)
    counts = {topic: v["count"] for topic, v in facts["topics"].items() if v["count"]}
    assert counts == run["topics"]                     # metadata counts = messages read
    assert counts[JS] >= run["samples"] and counts[CMD] >= run["samples"]
    assert facts["message_count"] == sum(counts.values())
    assert facts["files"] == listed_files(bag)

    # Last, so that a short report does not hide the checks above.
    assert report.returncode == 0, report.stderr[-2000:]
    text = html.read_text()
    assert "<img" in text and "base64," in text
    assert text.count("<img") >= 4, (text.count("<img"), _captions(text))


def _captions(text: str) -> list[str]:
    import re
    return re.findall(r"<figcaption>(.*?)</figcaption>", text)
