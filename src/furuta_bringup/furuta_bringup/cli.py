"""The ``furuta`` command: one verb per job (CONTRACT.md)."""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from . import (verb_analyze, verb_bag, verb_bench, verb_demo, verb_gap, verb_model,
               verb_params, verb_report, verb_run)
from .output import CliError

_VERBS = (verb_model, verb_params, verb_run, verb_analyze, verb_gap, verb_bag, verb_report,
          verb_bench, verb_demo)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="furuta", description="Swing up, balance and diagnose a Furuta pendulum.")
    parser.add_argument("--json", action="store_true",
                        help="print exactly one JSON object on stdout")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb in _VERBS:
        verb.add_parser(sub)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # --json is accepted anywhere on the line, as users type it.
    as_json = "--json" in argv
    argv = [a for a in argv if a != "--json"]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.json = as_json
    try:
        return args.run(args)
    except CliError as exc:
        print(f"furuta {args.verb}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"furuta {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
