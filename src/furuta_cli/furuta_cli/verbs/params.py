"""``furuta params``: the nodes' parameter tables, and the defaults files in params/."""
from __future__ import annotations

import argparse
from pathlib import Path

from furuta_bringup.tables import TABLES as RUN_TABLES, defaults_yaml, parameters_markdown
from furuta_bench.echo_params import ECHO_REPLY_TABLE, ECHO_SOURCE_TABLE
from furuta_dashboard.dashboard_params import DASHBOARD_TABLE
from furuta_cli.checks import writable_dir, writable_file
from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit

#: Every node's table: a run's nodes, the dashboard, the bench's echo floor.
TABLES = {**RUN_TABLES, DASHBOARD_TABLE.node: DASHBOARD_TABLE,
          ECHO_SOURCE_TABLE.node: ECHO_SOURCE_TABLE, ECHO_REPLY_TABLE.node: ECHO_REPLY_TABLE}


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("params", help=SUMMARIES["params"])
    parser.add_argument("--write", metavar="DIR", help="write <node>.yaml defaults into DIR")
    parser.add_argument("--check", metavar="DIR",
                        help="fail if DIR's <node>.yaml differ from the tables")
    parser.add_argument("--doc", metavar="FILE",
                        help="write every table as Markdown (docs/parameters.md)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Both folders checked before any file is written.
    if args.write:
        writable_dir(args.write, "--write")
    if args.check and not Path(args.check).is_dir():
        raise CliError(f"--check {args.check}: no such folder")
    if args.doc:
        writable_file(args.doc, "--doc")
        try:
            Path(args.doc).write_text(parameters_markdown(TABLES))
        except OSError as exc:
            raise CliError(f"--doc {args.doc}: cannot write: {exc.strerror or exc}") from None
    stale = []
    for node, table in TABLES.items():
        text = defaults_yaml(table)
        if args.write:
            path = Path(args.write) / f"{node}.yaml"
            try:
                path.write_text(text)
            except OSError as exc:
                raise CliError(f"--write {args.write}: cannot write {path}: "
                               f"{exc.strerror or exc}") from None
        if args.check:
            path = Path(args.check) / f"{node}.yaml"
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
    if stale:
        raise CliError("out of date with the parameter tables: " + ", ".join(stale))
    result = {node: [{"name": s.name, "default": s.default, "unit": s.unit,
                      "min": s.min_value, "max": s.max_value, "read_only": s.read_only,
                      "description": s.description} for s in table]
              for node, table in TABLES.items()}
    emit(result, args.json, _human)
    return 0


def _human(result: dict) -> str:
    lines = []
    for node, rows in result.items():
        lines.append(f"{node}:")
        for r in rows:
            rng = "" if r["min"] is None and r["max"] is None else f" [{r['min']}, {r['max']}]"
            ro = " (read-only)" if r["read_only"] else ""
            lines.append(f"  {r['name']} = {r['default']} {r['unit']}{rng}{ro}: "
                         f"{r['description']}")
    return "\n".join(lines)
