"""``furuta bag info|play|export|import``: look into, replay and export a recorded run, and
import a rig's log (CSV or .mat) as a bag (the work is in :mod:`.bag_import`)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from furuta_bag.bagfile import BagError, bag_info, read_bag, read_raw
from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit
from furuta_common.console import progress
from furuta_cli.checks import writable_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bag", help=SUMMARIES["bag"])
    verbs = parser.add_subparsers(dest="bag_verb", required=True,
                                  metavar="info|play|export|import")
    info = verbs.add_parser("info", help="topics, counts and duration")
    info.add_argument("bag", metavar="BAG")
    info.set_defaults(run=run_info)
    play = verbs.add_parser("play", help="publish the recorded messages with their timing")
    play.add_argument("bag", metavar="BAG")
    play.add_argument("--rate", type=float, default=1.0, help="speed factor (2: twice as fast)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    play.set_defaults(run=run_play)
    export = verbs.add_parser("export", help="write the signals to a MATLAB .mat file")
    export.add_argument("bag", metavar="BAG")
    export.add_argument("--mat", required=True, metavar="FILE")
    export.set_defaults(run=run_export)
    _add_import(verbs)


def run_info(args: argparse.Namespace) -> int:
    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from None

    def human(r: dict) -> str:
        lines = [f"{r['path']}: {r['message_count']} messages over {r['duration_s']:.2f} s "
                 f"in {len(r['files'])} file(s)"]
        for topic, t in sorted(r["topics"].items()):
            lines.append(f"  {topic:<32} {t['count']:>7}  {t['type']}")
        if r["custom_data"]:
            lines.append("  recorded with: " + ", ".join(r["custom_data"]))
        lines.extend(f"  warning: {w}" for w in r.get("warnings", []))
        return "\n".join(lines)
    emit(info, args.json, human)
    return 0


def run_play(args: argparse.Namespace) -> int:
    if not args.rate > 0:
        raise CliError(f"--rate {args.rate} must be positive")
    try:
        if args.topics is not None:
            # A filter that names a topic the bag lacks is a mistake, not "everything".
            recorded = sorted(bag_info(args.bag)["topics"])
            unknown = [t for t in dict.fromkeys(args.topics) if t not in recorded]
            if unknown:
                raise CliError(f"{args.bag}: --topics {', '.join(unknown)}: not in the bag "
                               f"(its topics: {', '.join(recorded) or 'none'})")
        rows, types = read_raw(args.bag, args.topics)
    except BagError as exc:
        raise CliError(str(exc)) from None
    if args.topics is not None:
        rows = [r for r in rows if r[0] in args.topics]
        types = {t: m for t, m in types.items() if t in args.topics}
    if not rows:
        raise CliError(f"{args.bag}: nothing to play on "
                       f"{', '.join(args.topics) if args.topics else 'any topic'}")
    from furuta_recorder.player import PlayError, play
    try:
        published = play(rows, types, rate=args.rate)
    except PlayError as exc:
        raise CliError(f"{args.bag}: {exc}") from None
    emit({"bag": args.bag, "published": published, "rate": args.rate}, args.json,
         lambda r: f"played {sum(r['published'].values())} messages from {r['bag']} "
                   f"at {r['rate']}x: " + ", ".join(f"{t} {n}" for t, n in r["published"].items()))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from scipy.io import savemat

    from furuta_analysis.analyze import signals_from_bag
    out = Path(args.mat)
    if out.suffix.lower() != ".mat":
        out = out.with_name(out.name + ".mat")     # what savemat and MATLAB's load do
    writable_file(out, "--mat")
    try:
        bag = read_bag(args.bag)
        signals, facts = signals_from_bag(bag)
    except BagError as exc:
        raise CliError(str(exc)) from None
    data = {"t": signals.t, "theta": signals.theta, "phi": signals.phi,
            "phi_dot": signals.phi_dot, "u": signals.u, "mode": signals.mode,
            "reference": signals.reference, "phi_offset": signals.phi_offset}
    if np.isfinite(signals.true).any():
        data["true_state"] = signals.true
    if signals.status.shape[1]:
        data["controller_status"] = signals.status
    if signals.estimate.shape[0]:
        data["friction_estimate"] = signals.estimate
    try:
        savemat(out, data, do_compression=True, appendmat=False)
    except OSError as exc:
        raise CliError(f"--mat {out}: cannot write: {exc.strerror or exc}") from None
    progress(f"furuta bag export: {len(data)} signals, {signals.t.size} samples")
    emit({"mat": str(out), "signals": sorted(data), "samples": int(signals.t.size)}, args.json,
         lambda r: f"wrote {r['mat']}: {', '.join(r['signals'])} ({r['samples']} samples)")
    return 0


_IMPORT_HELP = """\
A rig's log into a contract bag (MCAP): /furuta/joint_states for every
sample (theta = 0 upright, wrapped to (-pi, pi], rad, rad/s; stamped on the
log's sample grid) and /furuta/command = [u, stamp of the state] for every
sample, the command of row k being the one applied after state k, received a
quarter period after it. The bag's metadata records the source file, its
sha256 and the mapping.

FILE is a text log (delimiter comma, semicolon, tab or spaces, sniffed; '#'
lines are comments; a header line or none) or a MATLAB .mat file (v5, or
v7.3/HDF5). A COL is a header name or a 0-based column number (all digits:
a number). In a .mat file a COL is a variable (S.F: field F of struct S),
NAME:K for column K of the matrix NAME (a row per sample), or a number K for
column K of --matrix NAME (default: the file's only matrix).

A command column that is mostly empty (a value when it changes, or once a
second) is held until the next value; samples before the first command are
dropped. Velocities are in the angle unit per second; without velocity
columns they are central differences of the angles. The signs apply to the
angles and their velocities. Checks: time going backwards is an error, gaps
and jitter are warnings, rows with a missing angle are skipped, angles that
cannot be radians are an error, and the signs are checked against the
model's pendulum and arm equations (a warning naming the option to change).
--save-map writes the mapping as YAML for --map; options given on the
command line override the map's."""


def _add_import(verbs: argparse._SubParsersAction) -> None:
    """The ``import`` sub-verb's options: all default to None ("not given")."""
    imp = verbs.add_parser("import", help="a rig's CSV or .mat log into a contract bag",
                           description=_IMPORT_HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    imp.add_argument("file", metavar="FILE", help="the log: CSV/text or MATLAB .mat")
    imp.add_argument("--out", required=True, metavar="BAG",
                     help="the bag to write (must not exist; its folder must)")
    imp.add_argument("--map", metavar="MAP.yaml", help="the mapping, as --save-map writes it")
    imp.add_argument("--save-map", metavar="FILE", help="write the mapping used as YAML")
    col = "COL"
    imp.add_argument("--time", metavar=col, help="the time column (or --rate)")
    imp.add_argument("--time-unit", metavar="s|ms|us", help="unit of --time (default s)")
    imp.add_argument("--rate", metavar="HZ", help="the sample rate, for a log without a time "
                     "column (row k at k/HZ s)")
    imp.add_argument("--command-time", metavar=col,
                     help="the command's own time column (a log that merges the state and "
                          "command streams, as PlotJuggler's CSV: commands on rows of their "
                          "own); each command drives the states from its time on")
    imp.add_argument("--time-origin", metavar="log|zero",
                     help="stamps: the logged times (log, the default) or from 0 at the "
                          "log's first row (zero)")
    imp.add_argument("--arm", metavar=col, help="the arm angle's column")
    imp.add_argument("--pendulum", metavar=col, help="the pendulum angle's column")
    imp.add_argument("--command", metavar=col, help="the motor command's column")
    imp.add_argument("--arm-velocity", metavar=col, help="the arm velocity's column "
                     "(angle unit per s; default: central differences of the angle)")
    imp.add_argument("--pendulum-velocity", metavar=col, help="the pendulum velocity's column")
    imp.add_argument("--angle-unit", metavar="rad|deg|counts:N",
                     help="unit of the angles (default rad; counts:N for N encoder counts "
                          "per turn)")
    imp.add_argument("--pendulum-zero", metavar="upright|hanging",
                     help="where the log's pendulum angle is 0 (default upright)")
    imp.add_argument("--pendulum-sign", metavar="1|-1",
                     help="-1: the log counts the pendulum angle the other way")
    imp.add_argument("--arm-sign", metavar="1|-1",
                     help="-1: the log counts the arm angle the other way")
    imp.add_argument("--command-scale", metavar="K", help="u = K x the command column "
                     "(default 1)")
    imp.add_argument("--command-unit", metavar="u|Nm|A|V",
                     help="the command's unit: K from the motor's constants instead")
    imp.add_argument("--torque-constant", metavar="NM_PER_A", help="motor k_t, N m/A")
    imp.add_argument("--back-emf-constant", metavar="V_S_PER_RAD",
                     help="motor k_e, V s/rad (reports the back-EMF's viscous friction)")
    imp.add_argument("--resistance", metavar="OHM", help="motor armature resistance, ohm")
    imp.add_argument("--gear-ratio", metavar="N", help="motor turns per arm turn (default 1)")
    imp.add_argument("--matrix", metavar="NAME",
                     help=".mat: the matrix that numbered columns are taken from")
    imp.set_defaults(run=run_import)


def run_import(args: argparse.Namespace) -> int:
    from furuta_bag.log_import import (MAP_KEYS, LogImportError, build_map, check_out, import_log,
                             map_yaml, merge_maps, read_map_file)
    given = {key: getattr(args, key) for key in MAP_KEYS}
    try:
        check_out(Path(args.out))
        base, labels = read_map_file(args.map) if args.map else ({}, {})
        values = merge_maps(base, given)
        labels = {k: v for k, v in labels.items() if given.get(k) is None}
        mapping = build_map(values, labels)
        if args.save_map:
            writable_file(args.save_map, "--save-map")
        result = import_log(args.file, mapping, args.out)
    except LogImportError as exc:
        raise CliError(str(exc)) from None
    if args.save_map:
        try:
            Path(args.save_map).write_text(map_yaml(mapping))
        except OSError as exc:
            raise CliError(f"--save-map {args.save_map}: cannot write: "
                           f"{exc.strerror or exc} (the bag {args.out} is written)") from None
    result["map_file"] = args.save_map
    for line in result["warnings"]:
        progress(f"furuta bag import: warning: {line}")
    emit(result, args.json, _import_text)
    return 0


def _import_text(r: dict) -> str:
    s = r["sign_check"]
    lines = [f"wrote {r['bag']}: {r['states']} states and {r['commands']} commands, "
             f"{r['duration_s']:.3f} s at {1.0 / r['sample_period_s']:.6g} Hz "
             f"(h = {r['sample_period_s']:.6g} s), from {r['source']} ({r['format']})",
             f"  u = {r['command_scale']:.6g} x the command column; "
             f"{r['held_commands']} command(s) held",
             f"  skipped {r['skipped_rows']} row(s): "
             + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in r["skipped"].items()),
             "  velocities: " + ", ".join(f"{j} from {how}" for j, how in r["velocities"].items()),
             f"  signs: {s['verdict']} (alpha {s['alpha']:.4g} /s^2, beta {s['beta']:.4g}, "
             f"arm gain {s['arm_gain']:.4g} rad/s^2 per u, {s['samples']} moving samples)"]
    if r["back_emf_viscous"] is not None:
        lines.append(f"  the motor's back-EMF is an arm viscous friction of "
                     f"{r['back_emf_viscous']:.4g} u/(rad/s): put it in the nominal plant")
    lines += [f"  note: {n}" for n in r["notes"]]
    lines += [f"  warning: {w}" for w in r["warnings"]]
    if r.get("map_file"):
        lines.append(f"  mapping saved to {r['map_file']}")
    return "\n".join(lines)
