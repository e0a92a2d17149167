"""Shared fixtures: an isolated ROS domain per graph test, and process cleanup.

Every test that starts nodes gets a ROS_DOMAIN_ID of its own and
localhost-only discovery; its processes are stopped (SIGINT, SIGTERM, then
SIGKILL of their groups) when the test ends, pass or fail, and they die with
the test process if it is killed.
"""
import itertools
import os
import signal
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# The signal tests check a process started the ordinary way. Under nohup, or as a
# background job of a script, the suite inherits SIGHUP or SIGINT ignored, Python then
# leaves SIGINT alone at start, and every process a test starts inherits the same: the
# verbs rightly keep an ignored SIGHUP ignored. Found when CI was started with nohup.
signal.signal(signal.SIGINT, signal.default_int_handler)
for _sig in (signal.SIGTERM, signal.SIGHUP):
    signal.signal(_sig, signal.SIG_DFL)
ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params"
_domains = itertools.count()


def next_domain() -> int:
    """A ROS domain unlikely to be used by anything else on this machine."""
    return 1 + (os.getpid() * 7 + next(_domains)) % 200


@pytest.fixture(autouse=True)
def _discovery_on_this_host(monkeypatch):
    """Every test starts with the project's default discovery range (a test that widens
    it in-process must not leave it widened for the graph tests after it)."""
    from furuta_common import processes
    monkeypatch.setattr(processes, "_discovery", "localhost")


@pytest.fixture
def ros_domain() -> int:
    return next_domain()


@pytest.fixture
def graph(ros_domain, tmp_path):
    """(ProcessGroup, GraphClient) on a fresh domain; everything stopped afterwards."""
    from furuta_common.graph import GraphClient
    from furuta_common.processes import ProcessGroup, ros_environment

    group = ProcessGroup(env=ros_environment(ros_domain), log_dir=tmp_path / "logs")
    client = GraphClient("test_probe", domain_id=ros_domain)
    try:
        yield group, client
    finally:
        try:
            client.close()
        finally:
            codes = group.stop()
            leftover = [p.name for p in group.processes if p.running]
            assert not leftover, f"processes left behind: {leftover} ({codes})"


def node_argv(module: str, params: list = (), ros_args: list = ()) -> list:
    """python -m module --ros-args --params-file ... for a node under test."""
    argv = [sys.executable, "-m", module, "--ros-args"]
    for p in params:
        argv += ["--params-file", str(p)]
    for r in ros_args:
        argv += ["-p", r]
    return argv
