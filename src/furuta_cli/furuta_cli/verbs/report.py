"""``furuta report BAG``: a self-contained HTML report of a recorded run."""
from __future__ import annotations

import argparse
from pathlib import Path

from furuta_analysis.analyze import analyze_bag, signals_from_bag
from furuta_bag.bagfile import BagError, read_bag
from furuta_cli.checks import reason, writable_file
from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit
from furuta_analysis.run_report import write_report


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("report", help=SUMMARIES["report"])
    parser.add_argument("bag", metavar="BAG")
    parser.add_argument("--out", metavar="FILE", help="default: BAG.html beside the bag")
    parser.set_defaults(run=run)


def make_report(bag: str, out: str | None = None) -> tuple[Path, dict]:
    """Analyse ``bag`` and write its report; returns (report path, metrics)."""
    if out:
        path = writable_file(out, "--out")
    try:
        result = analyze_bag(bag)
        signals, _ = signals_from_bag(read_bag(bag))
    except BagError as exc:
        raise CliError(str(exc)) from None
    if not out:
        path = writable_file(str(bag).rstrip("/") + ".html", "report")
    try:
        return write_report(path, signals, result), result
    except OSError as exc:
        raise CliError(f"report {path}: cannot write: {reason(exc)}") from None


def run(args: argparse.Namespace) -> int:
    path, _ = make_report(args.bag, args.out)
    emit({"report": str(path)}, args.json, lambda r: f"wrote {r['report']}")
    return 0
