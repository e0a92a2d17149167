"""``furuta param``: ``ros2 param`` through the nodes' standard services.

A pip install of ROS 2 has no ros2cli; this verb takes its arguments and
prints its output where it has them (``Double value is: 2.0``, ``Set
parameter successful``), with the project's rules on top: a refused ``set``
or ``load`` prints the node's reason and exits 1, and ``dump`` writes a
parameter file that ``--params-file`` and ``furuta param load`` read back
to the same values and types.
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

#: What each sub-verb does (``furuta param --help``).
_SUB = {"list": "the parameters of a node, or of every node",
        "get": "a parameter's value",
        "set": "set a parameter (exit 1 with the node's reason if refused)",
        "describe": "a parameter's type, description and constraints",
        "dump": "every parameter of a node as a parameter file (YAML) on stdout",
        "load": "set a node's parameters from a parameter file"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("param", help=SUMMARIES["param"],
                            description="ros2 param's verbs, through the nodes' standard "
                                        "parameter services (ROS_DOMAIN_ID as set).")
    verbs = parser.add_subparsers(dest="sub_verb", required=True, metavar="VERB")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="wait this long for the node to appear (s; default 5)")
    common.add_argument("--include-hidden-nodes", action="store_true",
                        help="consider hidden nodes as well")
    for name in _SUB:
        p = verbs.add_parser(name, help=_SUB[name], description=_SUB[name], parents=[common])
        p.add_argument("node", metavar="NODE", nargs="?" if name == "list" else None,
                       help="node name (a leading / may be left out)")
        p.set_defaults(run=globals()[f"_{name}"])
        if name == "list":
            p.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX",
                           help="only parameters with these prefixes")
            p.add_argument("--param-type", action="store_true", help="print each one's type")
            p.add_argument("--spin-time", type=float, default=0.5, metavar="S",
                           help="without NODE: time to discover the graph, at least (s; "
                                "default 0.5: then until what is seen stops changing)")
            p.add_argument("--filter", metavar="REGEX",
                           help="only names that match REGEX (from their start)")
        elif name == "get":
            p.add_argument("name", metavar="NAME")
            p.add_argument("--hide-type", action="store_true", help="print the value only")
        elif name == "set":
            p.add_argument("name", metavar="NAME")
            p.add_argument("value", metavar="VALUE",
                           help="read as a parameter file's value: 2.0, 3, true, [1.0, 2.0], text")
        elif name == "describe":
            p.add_argument("names", metavar="NAME", nargs="+")
        elif name == "load":
            p.add_argument("file", metavar="FILE", help="a ROS parameter file (the node's own "
                           "section, and /** unless --no-use-wildcard)")
            p.add_argument("--no-use-wildcard", action="store_true",
                           help="leave out the file's /** section")


def _full(node: str) -> str:
    return node if node.startswith("/") else "/" + node


def _client(args: argparse.Namespace):
    """A hidden graph client, and the node it is asked about, once that node is seen."""
    from furuta_common.graph import GraphClient
    client = GraphClient(f"_furuta_param_{os.getpid()}")     # hidden, as ros2cli's
    node = getattr(args, "node", None)
    if node is None:
        client.settle(args.spin_time, max_s=max(args.timeout, args.spin_time))
        return client, None
    node = _full(node)
    deadline = time.monotonic() + args.timeout
    while node not in client.node_names(hidden=args.include_hidden_nodes):
        if time.monotonic() > deadline:
            seen = client.node_names(hidden=args.include_hidden_nodes)
            client.close()
            raise CliError(f"node {node} not found in {args.timeout:g} s (nodes seen: "
                           f"{', '.join(seen) or 'none'}; is its graph on this ROS_DOMAIN_ID "
                           "and this discovery range?)")
        client.spin_for(0.05)
    return client, node


def _graph_call(client, what, *call_args):
    from furuta_common.graph import GraphError
    try:
        return what(*call_args)
    except GraphError as exc:
        raise CliError(str(exc)) from None


def _list(args: argparse.Namespace) -> int:
    from furuta_common.graph import GraphError
    from furuta_common.param_values import TYPE_NAMES
    client, node = _client(args)
    try:
        nodes = [node] if node else client.node_names(hidden=args.include_hidden_nodes)
        listed: dict[str, list] = {}
        for name in nodes:
            if node is None:
                # Every node: one that does not answer is said and passed over (ros2cli's way).
                try:
                    names = client.list_parameters(name, args.param_prefixes, timeout_s=2.0)
                except GraphError as exc:
                    print(f"furuta param list: warning: {exc}", file=sys.stderr)
                    continue
            else:
                names = _graph_call(client, client.list_parameters, name, args.param_prefixes)
            if args.filter:
                try:
                    pattern = re.compile(args.filter)
                except re.error as exc:
                    raise CliError(f"--filter {args.filter!r}: {exc}") from None
                names = [n for n in names if pattern.match(n)]
            types = {}
            if args.param_type and names:
                types = {d.name: TYPE_NAMES.get(d.type, str(d.type))
                         for d in _graph_call(client, client.describe_parameters, name, names)}
            listed[name] = [{"name": n, **({"type": types[n]} if n in types else {})}
                            for n in names]
    finally:
        client.close()

    def human(r: dict) -> str:
        lines = []
        for name, params in r["nodes"].items():
            if node is None:
                if not params:
                    continue
                lines.append(f"{name}:")
            lines += [f"  {p['name']}" + (f" (type: {p['type']})" if "type" in p else "")
                      for p in params]
        return "\n".join(lines)
    emit({"nodes": listed}, args.json, human)
    return 0


#: ros2cli's words for a value of each type in ``get``.
_GET_LABELS = {"boolean": "Boolean value is:", "integer": "Integer value is:",
               "double": "Double value is:", "string": "String value is:",
               "byte array": "Byte values are:", "boolean array": "Boolean values are:",
               "integer array": "Integer values are:", "double array": "Double values are:",
               "string array": "String values are:"}


def _get(args: argparse.Namespace) -> int:
    from furuta_common.param_values import TYPE_NAMES, to_python
    client, node = _client(args)
    try:
        values = _graph_call(client, client.parameter_values, node, [args.name])
    finally:
        client.close()
    if not values or values[0].type == 0:
        raise CliError(f"{node} has no parameter {args.name} "
                       f"(furuta param list {node} names them)")
    kind = TYPE_NAMES.get(values[0].type, str(values[0].type))
    result = {"node": node, "name": args.name, "type": kind, "value": to_python(values[0])}
    emit(result, args.json, lambda r: str(r["value"]) if args.hide_type
         else f"{_GET_LABELS.get(kind, kind + ' value is:')} {r['value']}")
    return 0


def _declared(client, node: str, names: list[str]) -> dict:
    """name -> descriptor of each of ``names`` the node declares."""
    from furuta_common.graph import GraphError
    try:
        return dict(zip(names, client.describe_parameters(node, names)))
    except GraphError:
        pass                # one of them is not declared: the others one by one
    out = {}
    for name in names:
        try:
            out[name] = client.describe_parameters(node, [name])[0]
        except GraphError:
            pass            # not declared: the node answers the set itself
    return out


def _parameters(values: dict, declared: dict) -> list:
    """rclpy Parameters of ``values``, each widened to its declared type (an int for a double)."""
    from rclpy.parameter import Parameter
    from furuta_common.param_values import from_python
    params = []
    for name, value in values.items():
        kind = declared[name].type if name in declared else None
        try:
            params.append(Parameter.from_parameter_msg(_msg(name, from_python(value, kind))))
        except ValueError as exc:
            raise CliError(f"{name}: {exc}") from None
    return params


def _msg(name: str, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    return ParameterMsg(name=name, value=value)


def _set(args: argparse.Namespace) -> int:
    from furuta_common.param_values import parse_text
    client, node = _client(args)
    try:
        declared = _declared(client, node, [args.name])
        params = _parameters({args.name: parse_text(args.value)}, declared)
        result = _graph_call(client, client.set_each, node, params)[0]
    finally:
        client.close()
    reason = str(result.reason)
    if not result.successful:
        raise CliError("setting parameter failed" + (f": {reason}" if reason else ""))
    emit({"node": node, "name": args.name, "value": params[0].value, "successful": True,
          "reason": reason}, args.json,
         lambda r: "Set parameter successful" + (f": {reason}" if reason else ""))
    return 0


def _describe(args: argparse.Namespace) -> int:
    from furuta_common.param_values import descriptor_row
    client, node = _client(args)
    try:
        declared = _declared(client, node, args.names)
    finally:
        client.close()
    missing = [n for n in args.names if n not in declared]
    if missing:
        raise CliError(f"{node} has no parameter {', '.join(missing)}")
    described = [descriptor_row(name, declared[name]) for name in args.names]

    def human(r: dict) -> str:
        lines = []
        for p in r["parameters"]:
            lines += [f"Parameter name: {p['name']}", f"  Type: {p['type']}"]
            if p["description"]:
                lines.append(f"  Description: {p['description']}")
            lines.append("  Constraints:")
            if p["read_only"]:
                lines.append("    Read only: true")
            if p["min"] is not None:
                lines += [f"    Min value: {p['min']}", f"    Max value: {p['max']}"]
                if p["step"]:
                    lines.append(f"    Step: {p['step']}")
            if p["additional_constraints"]:
                lines.append(f"    Additional constraints: {p['additional_constraints']}")
        return "\n".join(lines)
    emit({"node": node, "parameters": described}, args.json, human)
    return 0


def _dump(args: argparse.Namespace) -> int:
    from furuta_common.param_values import parameter_file, to_python
    client, node = _client(args)
    try:
        names = _graph_call(client, client.list_parameters, node)
        values = _graph_call(client, client.parameter_values, node, names)
    finally:
        client.close()
    flat = {n: to_python(v) for n, v in zip(names, values) if v.type != 0}
    if args.json:
        emit({"node": node, "parameters": flat}, True, str)
    else:
        sys.stdout.write(parameter_file(node, flat))
    return 0


def _load(args: argparse.Namespace) -> int:
    from furuta_common.params import ParamError, load_yaml_parameters
    from furuta_common.param_values import to_python
    path = Path(args.file)
    client, node = _client(args)
    try:
        try:
            values = load_yaml_parameters([path], node.lstrip("/"),
                                          wildcard=not args.no_use_wildcard)
        except ParamError as exc:
            raise CliError(str(exc)) from None
        if not values:
            raise CliError(f"{path} holds no parameters for {node}"
                           + ("" if args.no_use_wildcard else " (nor for /**)"))
        declared = _declared(client, node, list(values))
        # A read-only parameter the file gives its current value is no change: a dump
        # loaded back holds every read-only one, and the node refuses any set of them.
        fixed = [n for n in values if n in declared and declared[n].read_only]
        current = dict(zip(fixed, _graph_call(client, client.parameter_values, node, fixed)))
        unchanged = [n for n in fixed if to_python(current[n]) == values[n]]
        wanted = {n: v for n, v in values.items() if n not in unchanged}
        params = _parameters(wanted, declared)
        results = _graph_call(client, client.set_each, node, params) if params else []
    finally:
        client.close()
    rows = [{"name": p.name, "successful": bool(r.successful), "reason": str(r.reason)}
            for p, r in zip(params, results)]
    rows += [{"name": n, "successful": True, "reason": "read-only, unchanged"} for n in unchanged]
    refused = [r for r in rows if not r["successful"]]
    if not args.json:
        for r in rows:
            if r["successful"]:
                print(f"Set parameter {r['name']} successful"
                      + (f": {r['reason']}" if r["reason"] else ""))
    elif not refused:       # a failure is one line on stderr, nothing on stdout
        emit({"node": node, "file": str(path), "results": rows}, True, str)
    if refused:
        raise CliError(f"{len(refused)} of {len(rows)} refused: " + "; ".join(
            f"{r['name']}: {r['reason']}" for r in refused))
    return 0
