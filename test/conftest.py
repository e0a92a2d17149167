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


def _shared_fixtures(item) -> set[str]:
    """The fixtures ``item`` shares with other tests of its module (module scope or wider,
    defined in that module): what its first user pays for."""
    module = item.nodeid.split("::")[0]
    info = getattr(item, "_fixtureinfo", None)
    out = set()
    for name, defs in (info.name2fixturedefs.items() if info else ()):
        if defs[-1].scope != "function" and defs[-1].baseid == module:
            out.add(f"{module}::{name}")
    return out


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark ``slow`` what the quick loop leaves to the full suite (test/quick_loop.py): run
    before ``-m`` deselects, so ``-m "not slow"`` sees it. A test over the budget takes
    along every test that shares a module fixture with it (the fixture's cost would
    otherwise fall on the next one)."""
    from quick_loop import load, over_budget
    budget, durations = load()
    kept = {item.nodeid: item.get_closest_marker("quick") is not None for item in items}
    over = {item.nodeid for item in items if item.get_closest_marker("slow") is None
            and over_budget(item.nodeid, kept[item.nodeid], budget, durations)}
    costly = {f for item in items if item.nodeid in over for f in _shared_fixtures(item)}
    for item in items:
        if item.get_closest_marker("slow") is not None or kept[item.nodeid] \
                or "[quick" in item.nodeid:
            continue
        if item.nodeid in over or _shared_fixtures(item) & costly:
            item.add_marker(pytest.mark.slow)
