"""``furuta nominal RIG.yaml --out NOMINAL.yaml``: a nominal plant file from a rig's description.

The computation is ``furuta_sim.nominal`` (formulas in its docstring); this
verb reads the description, checks everything before writing, writes the
file in one step (a temporary file renamed over the target) and prints a, b,
c, d, omega and the command scale.
"""
from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from furuta_sim.nominal import NominalError, load_rig, nominal, nominal_yaml

from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit
from furuta_cli.checks import writable_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "nominal", help=SUMMARIES["nominal"],
        description="Read a rig's physical description (YAML: pendulum, arm, motor, friction, "
                    "encoders, sample period; SI unless a key names its unit) and write the "
                    "nominal furuta_sim parameter file for `furuta run --params` and "
                    "`furuta gap --params`. Formulas: furuta_sim/nominal.py; examples: "
                    "examples/rigs/.")
    parser.add_argument("rig", metavar="FILE", help="the rig's description (YAML)")
    parser.add_argument("--out", required=True, metavar="NOMINAL.yaml",
                        help="the parameter file to write (its folder must exist)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = writable_file(args.out, "--out")
    if Path(args.rig).exists() and out.exists() and os.path.samefile(args.rig, out):
        raise CliError(f"--out {args.out}: is the description itself")
    try:
        result = nominal(load_rig(args.rig))
    except NominalError as exc:
        raise CliError(f"{args.rig}: {exc}") from None
    _write(out, nominal_yaml(result, source=args.rig))
    report = {**result.report, "rig": args.rig, "out": str(out)}
    emit(report, args.json, _human)
    return 0


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise CliError(f"--out {path}: cannot write: {exc.strerror or exc}") from None


def _human(r: dict) -> str:
    unit = r["command_unit"]
    motor = r["inputs"]["motor"]
    lines = [f"{r['rig']}" + (f" ({r['name']})" if r.get("name") else "")
             + f": form {r['form']}, written to {r['out']}",
             f"a = {r['a']:.6g} kg m^2   b = {r['b']:.6g} kg m^2   c = {r['c']:.6g} kg m^2   "
             f"d = {r['d']:.6g} N m",
             f"omega = sqrt(d/a) = {r['omega']:.4f} rad/s   (arm free: "
             f"{r['omega_arm_free']:.4f} rad/s; g = {r['inputs']['g']} m/s^2)"]
    if unit == "u":
        lines.append("command in u (scale 1)")
    else:
        text = f"command in {unit}: u = {r['command_scale']:.6g} x"
        if "limit_u" in motor:
            text += f", limit {motor['limit_u']:.6g} u"
        if motor.get("back_emf_viscous"):
            text += f", back-EMF {motor['back_emf_viscous']:.6g} u/(rad/s) arm viscous"
        lines.append(text)
    lines.append("parameters:")
    width = max(len(k) for k in r["parameters"])
    for name, value in r["parameters"].items():
        lines.append(f"  {name:<{width}} = {value:.9g}" if isinstance(value, float)
                     else f"  {name:<{width}} = {value}")
    return "\n".join(lines)
