"""``furuta topic``: ``ros2 topic list``, ``echo`` and ``hz`` where ros2cli is missing.

Arguments and output follow ros2cli's Jazzy verbs: ``echo`` prints each
message as YAML and ``---``, ``hz`` prints ``average rate: ...`` about once a
second. With ``--json`` either prints one object at its end, so ``echo``
then needs ``--once``, ``--times`` or ``--timeout``, and ``hz`` runs for
``--duration`` (default 5 s).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Optional

from furuta_cli.output import CliError, emit
from furuta_cli.verbs import SUMMARIES

_SUB = {"list": "the graph's topics", "echo": "print a topic's messages",
        "hz": "a topic's publishing rate"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("topic", help=SUMMARIES["topic"],
                            description="ros2 topic's list, echo and hz (ROS_DOMAIN_ID as set).")
    verbs = parser.add_subparsers(dest="sub_verb", required=True, metavar="VERB")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--spin-time", type=float, default=0.5, metavar="S",
                        help="time to discover the graph first, at least (s; default 0.5: "
                             "then until what is seen stops changing)")
    common.add_argument("-s", "--use-sim-time", action="store_true",
                        help="stamp with /clock's time (hz: intervals on it too)")
    p = verbs.add_parser("list", help=_SUB["list"], parents=[common])
    p.add_argument("-t", "--show-types", action="store_true", help="each topic's types too")
    p.add_argument("-c", "--count-topics", action="store_true", help="only their number")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="publishers and subscribers of each")
    p.add_argument("--include-hidden-topics", action="store_true")
    p.set_defaults(run=_list)
    p = verbs.add_parser("echo", help=_SUB["echo"], parents=[common])
    p.add_argument("topic", metavar="TOPIC")
    p.add_argument("type", metavar="TYPE", nargs="?",
                   help="message type (pkg/msg/Name; default: the graph's)")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--times", type=int, metavar="N", help="print N messages and exit")
    p.add_argument("--timeout", type=float, metavar="S", help="exit after S seconds")
    p.add_argument("--field", metavar="A.B", help="only this field of each message")
    p.add_argument("--csv", action="store_true", help="one comma-separated line per message")
    p.add_argument("--no-arr", action="store_true", help="arrays as their type and length")
    p.add_argument("--no-str", action="store_true", help="strings as their length")
    p.add_argument("-f", "--full-length", action="store_true", help="arrays and strings whole")
    p.add_argument("-l", "--truncate-length", type=int, default=128, metavar="N",
                   help="longest array or string shown (default 128)")
    p.add_argument("--qos-reliability", choices=("reliable", "best_effort"),
                   help="default: what every publisher offers, else best effort")
    p.add_argument("--qos-durability", choices=("volatile", "transient_local"),
                   help="default: what every publisher offers, else volatile")
    p.add_argument("--qos-depth", type=int, default=10, metavar="N")
    p.set_defaults(run=_echo)
    p = verbs.add_parser("hz", help=_SUB["hz"], parents=[common])
    p.add_argument("topic", metavar="TOPIC")
    p.add_argument("-w", "--window", type=int, default=10000, metavar="N",
                   help="intervals the statistics are over (default 10000)")
    p.add_argument("--wall-time", action="store_true", help="intervals on the wall clock "
                   "(the default; with -s, on /clock's)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="exit after S seconds (with --json: default 5)")
    p.set_defaults(run=_hz)


def _client(args: argparse.Namespace):
    from furuta_common.graph import GraphClient
    client = GraphClient(f"_furuta_topic_{os.getpid()}", use_sim_time=args.use_sim_time)
    client.settle(args.spin_time, max_s=max(args.spin_time, 5.0))
    return client


def _hidden(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("/"))


def _list(args: argparse.Namespace) -> int:
    client = _client(args)
    try:
        found = [(name, types) for name, types in client.node.get_topic_names_and_types()
                 if args.include_hidden_topics or not _hidden(name)]
        rows = [{"name": name, "types": list(types),
                 "publishers": client.node.count_publishers(name),
                 "subscribers": client.node.count_subscribers(name)} for name, types in found]
    finally:
        client.close()

    def human(r: dict) -> str:
        if args.count_topics:
            return str(len(r["topics"]))
        if args.verbose:
            lines = []
            for title, key, word in (("Published topics:", "publishers", "publisher"),
                                     ("Subscribed topics:", "subscribers", "subscriber")):
                lines.append(title)
                lines += [f" * {t['name']} [{', '.join(t['types'])}] {t[key]} {word}"
                          + ("s" if t[key] > 1 else "") for t in r["topics"] if t[key]]
                lines.append("")
            return "\n".join(lines)
        return "\n".join(t["name"] + (f" [{', '.join(t['types'])}]" if args.show_types else "")
                         for t in r["topics"])
    emit({"topics": rows}, args.json, human)
    return 0


def _type_of(client, topic: str, given: Optional[str]) -> type:
    from furuta_common.graph import GraphError
    from furuta_common.topic_tools import TopicToolError, message_class
    try:
        if given:
            return message_class(given)

        def types_of():
            return dict(client.node.get_topic_names_and_types()).get(topic)
        try:          # a topic just advertised may take a moment more to be seen
            client.wait_for(lambda: bool(types_of()), 3.0, topic)
        except GraphError:
            pass
        types = types_of()
        if not types:
            known = [n for n, _ in client.node.get_topic_names_and_types()]
            raise CliError(f"topic {topic} is not on the graph and no TYPE was given "
                           f"(topics: {', '.join(known) or 'none'})")
        return message_class(types[0])
    except TopicToolError as exc:
        raise CliError(str(exc)) from None


def _qos(client, topic: str, args: argparse.Namespace):
    """ros2cli's rule: what every publisher offers, else the laxer policy that reaches all."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    infos = client.node.get_publishers_info_by_topic(topic)
    reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                                   for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    if args.qos_reliability:
        reliable = args.qos_reliability == "reliable"
    if args.qos_durability:
        latched = args.qos_durability == "transient_local"
    return QoSProfile(depth=args.qos_depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def _echo(args: argparse.Namespace) -> int:
    import yaml
    from furuta_common.topic_tools import TopicToolError, csv_line, field_of, message_to_dict
    limit = 1 if args.once else args.times
    if limit is not None and limit < 1:
        raise CliError(f"--times {limit}: must be at least 1")
    if args.json and limit is None and args.timeout is None:
        raise CliError("--json prints one object at the end: give --once, --times N or "
                       "--timeout S")
    client = _client(args)
    received: list = []
    try:
        cls = _type_of(client, args.topic, args.type)
        truncate = None if args.full_length else args.truncate_length

        def on_message(msg) -> None:
            data = message_to_dict(msg, truncate=truncate, arrays=not args.no_arr,
                                   strings=not args.no_str)
            try:
                value = field_of(data, args.field) if args.field else data
            except TopicToolError as exc:
                raise CliError(str(exc)) from None
            received.append(value)
            if args.json:
                return
            if args.csv:
                print(csv_line(value))
            elif isinstance(value, dict):
                print(yaml.safe_dump(value, sort_keys=False, default_flow_style=False), end="")
                print("---")
            else:
                print(value if not isinstance(value, list) else yaml.safe_dump(
                    value, default_flow_style=False), end="\n" if not isinstance(value, list)
                    else "")
                print("---")
            sys.stdout.flush()
        client.node.create_subscription(cls, args.topic, on_message, _qos(client, args.topic, args))
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        while (limit is None or len(received) < limit) and (
                deadline is None or time.monotonic() < deadline):
            client.executor.spin_once(timeout_sec=0.05)
    finally:
        client.close()
    if args.json:
        emit({"topic": args.topic, "type": _type_name(cls), "messages": received[:limit]},
             True, str)
    return 0


def _type_name(cls: type) -> str:
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _hz(args: argparse.Namespace) -> int:
    from furuta_common.topic_tools import RateWindow, TopicToolError, rate_text
    duration = args.duration if args.duration is not None else (5.0 if args.json else None)
    try:
        window = RateWindow(args.window)
    except TopicToolError as exc:
        raise CliError(str(exc)) from None
    client = _client(args)
    try:
        cls = _type_of(client, args.topic, None)
        clock = client.node.get_clock()

        def now_s() -> float:
            if args.use_sim_time and not args.wall_time:
                return clock.now().nanoseconds * 1e-9
            return time.monotonic()
        from rclpy.qos import qos_profile_sensor_data
        client.node.create_subscription(cls, args.topic, lambda _m: window.add(now_s()),
                                        qos_profile_sensor_data)
        start = time.monotonic()
        printed = start
        while duration is None or time.monotonic() - start < duration:
            client.executor.spin_once(timeout_sec=0.05)
            if not args.json and time.monotonic() - printed >= 1.0:
                printed = time.monotonic()
                stats = window.stats()
                if stats:
                    print(rate_text(stats), flush=True)
    finally:
        client.close()
    if args.json:
        stats = window.stats()
        emit({"topic": args.topic, "messages": window.count, **(stats or {"rate_hz": None})},
             True, str)
    return 0
