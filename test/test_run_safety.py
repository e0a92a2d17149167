"""``furuta run`` as a safety reviewer probes it: a node dies, SIGTERM, the discovery range.

Each test runs ``furuta run`` as a subprocess on its own ROS domain and looks
at its node processes from /proc: their environment, the shared-memory
segments they map, whether any is left behind.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.graph


def start_run(tmp_path, env, *args):
    """``furuta run ... --bag tmp/bag`` in the background, stderr to a file."""
    err = open(tmp_path / "stderr.txt", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "furuta_cli.cli", "run", *args,
                             "--bag", str(tmp_path / "bag")], env=env, stdout=subprocess.PIPE,
                            stderr=err, stdin=subprocess.DEVNULL)
    return proc


def stderr_text(tmp_path):
    return (tmp_path / "stderr.txt").read_text(errors="replace")


def wait_for_line(proc, tmp_path, text, timeout_s=90.0):
    deadline = time.monotonic() + timeout_s
    while text not in stderr_text(tmp_path):
        assert proc.poll() is None, stderr_text(tmp_path)
        assert time.monotonic() < deadline, f"no {text!r} in: {stderr_text(tmp_path)}"
        time.sleep(0.05)


def children(pid):
    """{pid: cmdline} of the processes whose parent is ``pid``."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
            found[int(entry.name)] = cmdline
    return found


def environment(pid):
    raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(item.decode().split("=", 1) for item in raw if b"=" in item)


def shm_segments(pid):
    """The Fast DDS segments a process maps (its own, not the shared port files)."""
    maps = Path(f"/proc/{pid}/maps").read_text()
    return {line.split()[-1] for line in maps.splitlines()
            if "/dev/shm/fastrtps_" in line and "fastrtps_port" not in line}


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture
def run_env(ros_domain):
    from furuta_common.processes import ros_environment
    env = ros_environment(ros_domain)
    # What a user's shell might have: discovery across the subnet, a static peer.
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["ROS_STATIC_PEERS"] = "192.0.2.1"
    return env


def nodes_of(proc):
    kids = children(proc.pid)
    return {pid: cmd for pid, cmd in kids.items() if "--ros-args" in cmd}


@pytest.mark.quick      # the quick loop's one stop of a whole run by a signal
def test_sigterm_stops_the_run_as_ctrl_c_does(tmp_path, run_env):
    from furuta_bag.bagfile import read_bag
    proc = start_run(tmp_path, run_env, "--scenario", "seed")
    try:
        wait_for_line(proc, tmp_path, "graph up")
        time.sleep(2.0)
        nodes = nodes_of(proc)
        segments = set().union(*(shm_segments(pid) for pid in nodes))
        envs = [environment(pid) for pid in nodes]
        t_term = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(120.0)
        stopped_in = time.monotonic() - t_term
    finally:
        if proc.poll() is None:
            proc.kill()
    print(f"\nSIGTERM: furuta run exited {code} after {stopped_in:.2f} s; "
          f"{len(nodes)} nodes, {len(segments)} shared-memory segments")
    assert len(nodes) == 4                     # plant, controller, estimator, recorder
    assert all(e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" for e in envs)
    assert not any("ROS_STATIC_PEERS" in e for e in envs)
    assert code == 130 and "interrupted" in stderr_text(tmp_path)
    assert not [pid for pid in nodes if alive(pid)]
    assert segments and not [s for s in segments if Path(s).exists()], "left in /dev/shm"
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    assert len(meta["rosbag2_bagfile_information"]["relative_file_paths"]) == 1   # merged
    contents = read_bag(tmp_path / "bag")
    assert len(contents.messages["/furuta/joint_states"]) > 100


def test_a_node_that_dies_ends_the_run_naming_it(tmp_path, run_env):
    from furuta_bag.bagfile import read_bag
    proc = start_run(tmp_path, run_env, "--scenario", "balance", "--realtime")
    try:
        wait_for_line(proc, tmp_path, "graph up")
        time.sleep(1.5)
        controller = [pid for pid, cmd in nodes_of(proc).items()
                      if "furuta_control.controller_node" in cmd]
        assert len(controller) == 1
        t_kill = time.monotonic()
        os.kill(controller[0], signal.SIGKILL)
        code = proc.wait(60.0)
        noticed = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            proc.kill()
    last = stderr_text(tmp_path).strip().splitlines()[-1]
    print(f"\ncontroller killed: furuta run exited {code} {noticed:.2f} s later: {last}")
    assert code == 1
    assert "furuta_controller exited with code -9 during the run" in last
    contents = read_bag(tmp_path / "bag")             # merged and readable all the same
    assert len(contents.messages["/furuta/joint_states"]) > 50
