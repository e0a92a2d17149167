"""The control loop's latency with the dashboard open, against without, in the same run.

The loop is ``furuta bench``'s (:func:`furuta_bringup.bench.loop_latency`: the
simulated plant in real time and the controller, the hop timed by the plant
itself). Without: the loop alone. With: the dashboard node on the same
domain and a page open on it in headless chromium (Playwright), its plots
drawing, for the whole measurement; node: the dashboard node with no page
(what serving costs, apart from the browser); bare: a process that takes the
same three topics with the same QoS and does nothing (what one more reader
costs at all). They alternate so that
a machine's drift falls on both; each figure is the median over the rounds
of that round's median or p99. Prints a table and the ratios; asserts
nothing.

    .venv/bin/python bench/dashboard_latency.py [--period 0.01] [--seconds 20] [--rounds 2]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from furuta_bringup.bench import loop_latency
from furuta_common.processes import ProcessGroup, ros_environment

KEYS = ("echo_median_us", "echo_p99_us", "median_us", "p99_us", "deadline_misses")


#: A watcher that does nothing with what it takes: the cost of one more reader at all.
_BARE = """
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from furuta_common import topics
from furuta_common.qos import MONITOR_QOS
rclpy.init()
node = Node("bare_watcher")
for kind, topic in ((JointState, topics.JOINT_STATES),
                    (Float64MultiArray, topics.CONTROLLER_STATUS),
                    (Float64MultiArray, topics.FRICTION_ESTIMATE)):
    node.create_subscription(kind, topic, lambda m: None, MONITOR_QOS)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def _with_bare(period: float, seconds: float, work: Path, env: dict) -> dict:
    group = ProcessGroup(env=env, log_dir=work / "bare-logs")
    group.start("bare_watcher", [sys.executable, "-c", _BARE])
    try:
        time.sleep(3.0)
        return loop_latency(period, seconds, work / "bare", env)
    finally:
        group.stop()


def _with_dashboard(period: float, seconds: float, work: Path, env: dict, *,
                    page_open: bool = True) -> dict:
    from playwright.sync_api import sync_playwright
    group = ProcessGroup(env=env, log_dir=work / "dashboard-logs")
    proc = group.start("furuta_dashboard", [
        sys.executable, "-m", "furuta_dashboard.dashboard_node", "--ros-args",
        "-p", "port:=0", "-p", f"runs_dir:={work / 'runs'}"])
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            found = re.search(r"dashboard at (http://\S+)", proc.log_tail(50) or "")
            url = found.group(1) if found else None
            time.sleep(0.1)
        if url is None:
            raise RuntimeError(f"the dashboard did not start: {proc.log_tail(5)}")
        if not page_open:
            return loop_latency(period, seconds, work / "with", env)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium") or
                                        "/usr/bin/chromium", args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(url)
            result = loop_latency(period, seconds, work / "with", env)
            drawn = page.evaluate("window.dashboard.data.state.t.length")
            browser.close()
        result["page_rows"] = drawn
        return result
    finally:
        group.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--period", type=float, default=0.01)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    env = ros_environment(150 + os.getpid() % 50)
    os.environ.update(env)
    rows: dict[str, list[dict]] = {"without": [], "bare": [], "node": [], "with": []}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for k in range(args.rounds):
            rows["without"].append(loop_latency(args.period, args.seconds, work / f"a{k}", env))
            rows["bare"].append(_with_bare(args.period, args.seconds, work / f"r{k}", env))
            rows["node"].append(_with_dashboard(args.period, args.seconds, work / f"n{k}", env,
                                                page_open=False))
            rows["with"].append(_with_dashboard(args.period, args.seconds, work / f"b{k}", env))
            print(f"round {k + 1}: echo median without {rows['without'][-1]['echo_median_us']:.0f}"
                  f" us, dashboard node only {rows['node'][-1]['echo_median_us']:.0f} us, with "
                  f"a page open {rows['with'][-1]['echo_median_us']:.0f} us", file=sys.stderr)
    summary = {cond: {key: statistics.median(r[key] for r in rs) for key in KEYS}
               for cond, rs in rows.items()}
    ratios = {cond: {key: summary[cond][key] / summary["without"][key]
                     for key in KEYS if summary["without"][key]}
              for cond in ("bare", "node", "with")}
    if args.json:
        print(json.dumps({"period_s": args.period, "seconds": args.seconds,
                          "rounds": rows, "median": summary, "ratio": ratios}))
        return 0
    print(f"period {args.period * 1e3:g} ms, {args.seconds:g} s per measurement, "
          f"{args.rounds} rounds (A B alternating); medians over the rounds")
    print(f"{'':10}" + "".join(f"{k:>17}" for k in KEYS))
    for cond in ("without", "bare", "node", "with"):
        print(f"{cond:10}" + "".join(f"{summary[cond][k]:17.1f}" for k in KEYS))
    for cond in ("bare", "node", "with"):
        cells = "".join(f"{ratios[cond].get(k, float('nan')):17.3f}" for k in KEYS)
        print(f"{cond + '/w.o.':10}" + cells)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
