"""The loop's nodes first on the CPU (furuta_common.realtime): taken, refused, not inherited."""
import json
import os
import subprocess
import sys
import textwrap

import pytest

from furuta_common import realtime
from furuta_common.realtime import LOOP_PRIORITY, priority_spec, take_priority

FIFO_ALLOWED = hasattr(os, "sched_setscheduler")


def _in_a_process(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def test_zero_leaves_the_scheduler_alone():
    assert take_priority(0) is None
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_refusal_is_said_in_one_line_and_nothing_raised(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(realtime.os, "sched_setscheduler", refuse)
    reason = take_priority(40)
    assert reason is not None and "\n" not in reason
    assert "refused" in reason and "normal scheduler" in reason


@pytest.mark.skipif(not FIFO_ALLOWED, reason="no sched_setscheduler on this system")
def test_every_thread_takes_it_and_a_child_process_does_not():
    """In a process of its own (the test's stays normal): a thread started before gets the
    priority too; a thread started after and a child process get the normal scheduler
    (SCHED_RESET_ON_FORK: the controller's design worker must not run at the loop's)."""
    printed = _in_a_process("""
        import os, subprocess, sys, threading, time
        from furuta_common.realtime import take_priority
        early = threading.Event(); done = threading.Event(); seen = {}
        def worker(name):
            seen[name] = (os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0),
                          os.sched_getparam(0).sched_priority)
            done.wait(5)
        t1 = threading.Thread(target=lambda: (early.wait(5), worker("before")))
        t1.start()
        refused = take_priority(33)
        if refused:
            print("REFUSED", refused); sys.exit(0)
        early.set(); time.sleep(0.2)
        t2 = threading.Thread(target=worker, args=("after",)); t2.start(); time.sleep(0.2)
        done.set(); t1.join(); t2.join()
        child = subprocess.run([sys.executable, "-c",
                                "import os; print(os.sched_getscheduler(0))"],
                               capture_output=True, text=True).stdout.strip()
        main = (os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0),
                os.sched_getparam(0).sched_priority)
        import json
        print(json.dumps({"main": main, "before": seen["before"], "after": seen["after"],
                          "child": int(child)}))
    """)
    if printed.startswith("REFUSED"):
        pytest.skip(f"this machine refuses SCHED_FIFO: {printed}")
    got = json.loads(printed)
    assert got["main"] == [os.SCHED_FIFO, 33], got
    assert got["before"] == [os.SCHED_FIFO, 33], got          # a thread started before
    assert got["after"] == [os.SCHED_OTHER, 0], got           # a thread started after
    assert got["child"] == os.SCHED_OTHER, got                # a process it starts


def test_one_row_serves_every_loop_node():
    from furuta_control.control_params import CONTROL_TABLE
    from furuta_driver.driver_params import DRIVER_TABLE
    from furuta_sim.plant_params import PLANT_TABLE
    row = priority_spec()
    for table in (PLANT_TABLE, CONTROL_TABLE, DRIVER_TABLE):
        spec = {s.name: s for s in table.specs}["realtime_priority"]
        assert spec == row
    assert row.default == LOOP_PRIORITY and row.read_only
    with pytest.raises(Exception, match="realtime_priority"):
        PLANT_TABLE.resolve({"realtime_priority": 99})


@pytest.mark.graph
@pytest.mark.skipif(not FIFO_ALLOWED, reason="no sched_setscheduler on this system")
def test_a_real_time_plant_runs_first_and_a_lockstep_one_does_not(tmp_path):
    """The plant node as started by a run: in real time its process is under SCHED_FIFO at
    its realtime_priority, every thread; in lockstep (paced by the controller, flat out)
    it keeps the normal scheduler, or it would take the CPUs from everything else."""
    import time
    from conftest import next_domain
    from furuta_common.processes import ProcessGroup, ros_environment
    group = ProcessGroup(env=ros_environment(next_domain()), log_dir=tmp_path)
    try:
        procs = {mode: group.start(f"plant_{mode}", [
            sys.executable, "-m", "furuta_sim.plant_node", "--ros-args", "-r",
            f"__node:=plant_{mode}", "-p", f"clock_mode:={mode}"])
            for mode in ("realtime", "lockstep")}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not all(
                "plant up" in (p.log_tail(20) or "") for p in procs.values()):
            time.sleep(0.2)
        logs = {m: p.log_tail(20) for m, p in procs.items()}
        assert all("plant up" in log for log in logs.values()), logs
        if "refused" in logs["realtime"]:
            pytest.skip(f"this machine refuses SCHED_FIFO: {logs['realtime']}")

        reset_flag = getattr(os, "SCHED_RESET_ON_FORK", 0)

        def policies(pid):
            return {int(t): (os.sched_getscheduler(int(t)) & ~reset_flag,
                             os.sched_getparam(int(t)).sched_priority)
                    for t in os.listdir(f"/proc/{pid}/task")}
        realtime_threads = policies(procs["realtime"].popen.pid)
        lockstep_threads = policies(procs["lockstep"].popen.pid)
        assert set(realtime_threads.values()) == {(os.SCHED_FIFO, LOOP_PRIORITY)}, \
            realtime_threads
        assert set(lockstep_threads.values()) == {(os.SCHED_OTHER, 0)}, lockstep_threads
        assert f"SCHED_FIFO priority {LOOP_PRIORITY}" in logs["realtime"]
    finally:
        group.stop()
