"""``furuta dashboard``: the operator page on a live graph, until Ctrl-C.

It starts a graph that runs until stopped (the simulated plant in real
time, or the driver), then the dashboard node, prints the page's address
and waits. ``--attach`` starts the dashboard alone, for a graph already
running (a rig brought up another way). Everything it started stops on
Ctrl-C, SIGTERM or SIGHUP, or when one of its processes dies.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from furuta_cli.output import CliError, emit
from furuta_cli.verbs import SUMMARIES

_URL = re.compile(r"dashboard at (http://\S+)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("dashboard", help=SUMMARIES["dashboard"],
                            description="The operator page: live plots, parameter panels, "
                                        "recording, experiments, past runs.")
    parser.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to serve on (default 127.0.0.1: this machine only; "
                             "another address lets other machines drive the graph)")
    parser.add_argument("--attach", action="store_true",
                        help="start the dashboard only, on a graph already running")
    parser.add_argument("--plant", choices=("sim", "driver"), default="sim")
    parser.add_argument("--device", metavar="PORT", help="driver: the rig's serial port "
                        "(default: the device emulator)")
    parser.add_argument("--params", action="append", default=[], metavar="FILE")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", default="runs", metavar="DIR",
                        help="where bags are recorded and runs listed (default runs/)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from furuta_bringup.errors import RunError
    from furuta_bringup.live import LiveGraph
    from furuta_common.processes import ProcessGroup
    from furuta_common.console import progress
    if not 0 <= args.port <= 65535:
        raise CliError(f"--port {args.port}: not a TCP port (0-65535)")
    runs = Path(args.runs)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = runs / ".dashboard" / stamp
    graph = None
    if not args.attach:
        try:
            graph = LiveGraph(run_dir, plant=args.plant, device=args.device,
                              param_files=args.params, sets=args.set, seed=args.seed)
        except RunError as exc:
            raise CliError(str(exc)) from None
    nodes = ",".join([("furuta_driver" if args.plant == "driver" else "furuta_sim"),
                      "furuta_controller", "furuta_friction"])
    group = ProcessGroup(env=dict(os.environ), log_dir=run_dir / "logs")
    try:
        if graph is not None:
            progress(f"furuta dashboard: starting the graph ({args.plant}, real time)")
            try:
                graph.start()
            except RunError as exc:
                raise CliError(str(exc)) from None
        proc = group.start("furuta_dashboard", [
            sys.executable, "-m", "furuta_dashboard.dashboard_node", "--ros-args",
            "-p", f"host:={args.host}", "-p", f"port:={args.port}",
            "-p", f"runs_dir:={runs}", "-p", f"nodes:={nodes}"])
        url = _wait_for_url(proc)
        emit({"url": url, "graph": "attached" if args.attach else args.plant,
              "runs": str(runs)}, args.json,
             lambda r: f"dashboard: {r['url']}  (Ctrl-C stops "
                       f"{'it' if args.attach else 'it and the graph'})")
        while True:
            dead = group.failed() + ([] if graph is None else graph.group.failed())
            if dead:
                tail = (dead[0].log_tail(1) or "").strip()
                raise CliError(f"{dead[0].name} exited with code {dead[0].popen.returncode}"
                               + (f": {tail}" if tail else ""))
            time.sleep(0.2)
    finally:
        group.stop(grace_s=30.0)
        if graph is not None:
            graph.stop()


def _wait_for_url(proc, timeout_s: float = 60.0) -> str:
    """The page's address, from the node's log line; CliError if it never comes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = proc.log_tail(50) or ""
        found = _URL.search(text)
        if found:
            return found.group(1)
        if not proc.running:
            last = text.strip().splitlines()[-1:] or ["no output"]
            raise CliError(f"the dashboard node exited: {last[0]}")
        time.sleep(0.1)
    raise CliError(f"the dashboard node did not serve its page in {timeout_s:g} s")
