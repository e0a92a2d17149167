"""``furuta bench``: the performance benchmarks, each against a baseline from the same run."""
from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit
from furuta_common.console import progress


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help=SUMMARIES["bench"])
    parser.add_argument("--periods", default="0.01,0.005", metavar="S1,S2",
                        help="sample periods to measure the real-time loop at (s)")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="measurement time per period (s)")
    parser.add_argument("--lockstep-s", type=float, default=20.0,
                        help="simulated time of the lockstep run (s)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from furuta_bringup.bench import (floor_latency, lockstep_factor, loop_latency, quantiles,
                                      sleep_loop_lateness)
    try:
        periods = [float(p) for p in args.periods.split(",") if p]
    except ValueError:
        raise CliError(f"--periods {args.periods!r}: expected seconds like 0.01,0.005") from None
    if not periods or any(not 0.0005 <= p <= 0.1 for p in periods) or args.seconds <= 0:
        raise CliError("--periods must be within [0.0005, 0.1] s and --seconds positive")
    latency = []
    with tempfile.TemporaryDirectory(prefix="furuta_bench_") as tmp:
        work = Path(tmp)
        for period in periods:
            progress(f"furuta bench: baseline sleep loop at {period * 1e3:g} ms")
            base = quantiles(sleep_loop_lateness(period, args.seconds))
            progress(f"furuta bench: the echo floor at {period * 1e3:g} ms")
            floor = floor_latency(period, args.seconds, work / "floor", dict(os.environ))
            progress(f"furuta bench: plant and controller in real time at {period * 1e3:g} ms")
            row = loop_latency(period, args.seconds, work, dict(os.environ))
            row.update({f"baseline_{k}": v for k, v in base.items()})
            row.update(floor)
            row["echo_median_ratio"] = row["echo_median_us"] / floor["floor_echo_median_us"]
            row["echo_p99_ratio"] = row["echo_p99_us"] / floor["floor_echo_p99_us"]
            latency.append(row)
        progress(f"furuta bench: lockstep run of {args.lockstep_s} s")
        lock = lockstep_factor(args.lockstep_s, work)
    emit({"latency": latency, **lock}, args.json, human)
    return 0


def human(r: dict) -> str:
    lines = [f"{'period':>8}{'samples':>9}{'late med':>10}{'p99':>9}{'max':>9}"
             f"{'base med':>10}{'p99':>9}{'echo med':>10}{'p99':>9}{'floor med':>11}{'p99':>9}"
             f"{'x floor':>9}{'p99':>7}{'misses':>8}   (us)"]
    for row in r["latency"]:
        lines.append(f"{row['period_s'] * 1e3:>6.1f}ms{row['samples']:>9}"
                     f"{row['median_us']:>10.0f}{row['p99_us']:>9.0f}{row['max_us']:>9.0f}"
                     f"{row['baseline_median_us']:>10.0f}{row['baseline_p99_us']:>9.0f}"
                     f"{row['echo_median_us']:>10.0f}{row['echo_p99_us']:>9.0f}"
                     f"{row['floor_echo_median_us']:>11.0f}{row['floor_echo_p99_us']:>9.0f}"
                     f"{row['echo_median_ratio']:>9.2f}{row['echo_p99_ratio']:>7.2f}"
                     f"{row['deadline_misses']:>8}")
    lines.append("the hop's parts, medians (us): " + "; ".join(
        f"{row['period_s'] * 1e3:g} ms: " + ", ".join(
            f"{name} {v:.0f}" for name, v in row["hop_parts_median_us"].items())
        for row in r["latency"]))
    lines.append(f"lockstep: {r['lockstep_realtime_factor']:.2f}x real time on the graph "
                 f"({r['lockstep_wall_s']:.1f} s wall); in process {r['in_process_realtime_factor']:.1f}x")
    return "\n".join(lines)
