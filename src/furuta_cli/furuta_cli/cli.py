"""The ``furuta`` command: one verb per job (CONTRACT.md).

Every failure the user can act on is one line on stderr, ``furuta VERB:
error: ...``, with exit code 1 and nothing on stdout; an interruption
(Ctrl-C, SIGTERM, SIGHUP) runs the verb's clean-up and exits with 130.
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from typing import Callable, Optional, Sequence

from furuta_common.errors import UserError
from furuta_common.processes import DISCOVERY_RANGES, restrict_discovery

from .output import CliError
from .verbs import SUMMARIES

#: Signals that stop a verb as Ctrl-C does: a service manager's stop, a closed terminal.
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)

_DISCOVERY_HELP = (
    "where ROS discovery looks, for this command and every node process it starts "
    "(default: localhost: this host only, and static peers in ROS_STATIC_PEERS are "
    "dropped). Widening it (subnet, system_default: the RMW's default, a subnet) exposes "
    "the graph: other hosts on the network can then publish commands to the plant or the "
    "motor, call the nodes' services and set their parameters. off: no automatic "
    "discovery, only ROS_STATIC_PEERS (without them the nodes do not find each other)")


class _Parser(argparse.ArgumentParser):
    """argparse with the project's error rule: one line on stderr, exit code 1."""

    def error(self, message: str) -> None:   # type: ignore[override]
        self.exit(1, f"{self.prog}: error: {' '.join(message.split())} "
                     f"(see {self.prog} --help)\n")


def build_parser(verb: Optional[str] = None) -> argparse.ArgumentParser:
    """The command's parser, with ``verb``'s arguments in full (every verb's if None).

    The other verbs get their name and summary only, so a command imports just the
    libraries of the verb it runs (``furuta --help`` none of them).
    """
    parser = _Parser(
        prog="furuta", description="Swing up, balance and diagnose a Furuta pendulum.",
        epilog="--json and --discovery are accepted anywhere on the line.")
    parser.add_argument("--json", action="store_true",
                        help="print exactly one JSON object on stdout")
    parser.add_argument("--discovery", choices=DISCOVERY_RANGES, default="localhost",
                        help=_DISCOVERY_HELP)
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB",
                                parser_class=_Parser)
    for name, summary in SUMMARIES.items():
        if verb is None or name == verb:
            importlib.import_module(f"{__package__}.verbs.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=summary)
    return parser


def _verb_of(argv: Sequence[str]) -> str:
    """The verb ``argv`` names ("" before one: the top-level help or usage error)."""
    return argv[0] if argv and not argv[0].startswith("-") else ""


def _take_discovery(argv: list[str]) -> tuple[list[str], str]:
    """Remove ``--discovery RANGE`` / ``--discovery=RANGE`` from anywhere in ``argv``.

    Raises
    ------
    CliError
        For a missing or unknown range, or two different ones.
    """
    rest: list[str] = []
    values: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--discovery":
            if i + 1 >= len(argv) or argv[i + 1].startswith("-"):
                raise CliError(f"--discovery needs a range: one of {', '.join(DISCOVERY_RANGES)}")
            values.append(argv[i + 1])
            i += 2
            continue
        if arg.startswith("--discovery="):
            values.append(arg.split("=", 1)[1])
        else:
            rest.append(arg)
        i += 1
    for value in values:
        if value not in DISCOVERY_RANGES:
            raise CliError(f"--discovery {value!r} is not one of {', '.join(DISCOVERY_RANGES)}")
    if len(set(values)) > 1:
        raise CliError(f"--discovery given twice, as {' and '.join(dict.fromkeys(values))}")
    return rest, values[0] if values else "localhost"


def _install_stop_signals() -> Callable[..., None]:
    """SIGTERM and SIGHUP to KeyboardInterrupt (once); returns the undo (restore).

    The first interruption, by any of them or Ctrl-C, raises KeyboardInterrupt
    where the verb is, so its ``finally:`` clean-up runs as on Ctrl-C; while it
    runs, further SIGTERM and SIGHUP are ignored (a second Ctrl-C still
    interrupts, as it always does). Signals this process was started with
    ignored (``nohup``) stay ignored.
    """
    state = {"interrupted": False}

    def on_stop(signum, frame) -> None:
        if state["interrupted"]:
            return
        state["interrupted"] = True
        raise KeyboardInterrupt

    def on_int(signum, frame) -> None:
        state["interrupted"] = True
        raise KeyboardInterrupt

    previous = {}
    wanted = [(sig, on_stop) for sig in _STOP_SIGNALS] + [(signal.SIGINT, on_int)]
    for sig, handler in wanted:
        try:
            current = signal.getsignal(sig)
            if current == signal.SIG_IGN or (sig == signal.SIGINT
                                             and current is not signal.default_int_handler):
                continue
            previous[sig] = signal.signal(sig, handler)
        except (ValueError, OSError):      # not the main thread: leave them alone
            pass

    def undo(exiting: bool = False) -> None:
        # After an interruption a process on its way out with 130 ignores a late
        # repeat (SIG_IGN: Python's own finalisation resets its handlers to
        # the default, which would kill it with another code).
        for sig, handler in previous.items():
            if exiting and state["interrupted"] and sig in _STOP_SIGNALS:
                handler = signal.SIG_IGN
            try:
                signal.signal(sig, handler)
            except (ValueError, OSError):
                pass
    return undo


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _os_error(exc: OSError) -> str:
    """An OSError as "FILE: reason" (what a shell user expects)."""
    names = [str(n) for n in (exc.filename, exc.filename2) if n is not None]
    reason = exc.strerror or str(exc) or type(exc).__name__
    return _one_line(" -> ".join(names) + ": " + reason if names else reason)


def main(argv: Optional[Sequence[str]] = None) -> int:
    as_program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    # --json and --discovery are accepted anywhere on the line, as users type them.
    as_json = "--json" in argv
    argv = [a for a in argv if a != "--json"]
    try:
        argv, discovery = _take_discovery(argv)
    except CliError as exc:
        print(f"furuta: error: {exc}", file=sys.stderr)
        return 1
    parser = build_parser(_verb_of(argv))
    args = parser.parse_args(argv)
    args.json = as_json
    args.discovery = discovery
    sub_verb = getattr(args, "bag_verb", None) or getattr(args, "sub_verb", None)
    name = " ".join(["furuta", args.verb] + ([sub_verb] if sub_verb else []))
    undo = _install_stop_signals()
    try:
        # Before any rclpy context: DDS reads the environment when one starts,
        # and the node processes inherit it.
        restrict_discovery(discovery)
        return args.run(args)
    except UserError as exc:
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader closed stdout (furuta topic echo ... | head): it has what it wanted.
        # Later writes, Python's own flush at exit among them, go nowhere.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        # The last resort: a path a verb did not check beforehand.
        print(f"{name}: error: {_os_error(exc)}", file=sys.stderr)
        return 1
    finally:
        undo(exiting=as_program)


if __name__ == "__main__":
    raise SystemExit(main())
