"""``furuta model``: the linear model of eq. 3 and its discretisation."""
from __future__ import annotations

import argparse

from furuta_sim.linear import METHODS, DiscretisationError, discretise, linearise
from furuta_sim.plant_params import pendulum_from_values

from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit, matrix_text
from furuta_bringup.plant_config import plant_values


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("model", help=SUMMARIES["model"])
    parser.add_argument("--params", action="append", default=[], metavar="FILE",
                        help="plant parameter YAML (ros__parameters of furuta_sim)")
    parser.add_argument("--h", type=float, default=None, metavar="S",
                        help="sample period, s (default: the file's sample_period_s)")
    parser.add_argument("--method", choices=METHODS, default="zoh")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    values = plant_values(args.params)
    p = pendulum_from_values(values)
    h = values["sample_period_s"] if args.h is None else args.h
    lin = linearise(p)
    try:
        disc = discretise(lin, h, args.method)
    except DiscretisationError as exc:
        raise CliError(str(exc)) from None
    result = {
        "a": p.a, "b": p.b, "c": p.c, "d": p.d, "omega": p.omega, "g": p.g,
        "h": h, "method": args.method,
        "A": lin.A, "B": lin.B, "Ad": disc.Ad, "Bd": disc.Bd,
    }
    emit(result, args.json, _human)
    return 0


def _human(r: dict) -> str:
    lines = [
        "Furuta pendulum, linearised at the upright point (x = theta, theta_dot, phi, phi_dot)",
        f"a = {r['a']:.6g} kg m^2   b = {r['b']:.6g} kg m^2   c = {r['c']:.6g} kg m^2   "
        f"d = {r['d']:.6g} N m",
        f"omega = sqrt(d/a) = {r['omega']:.4f} rad/s   (g = {r['g']} m/s^2)",
        matrix_text("A", r["A"]), matrix_text("B", r["B"].T) + "  (transposed)",
        f"discretised with {r['method']} at h = {r['h']} s:",
        matrix_text("Ad", r["Ad"]), matrix_text("Bd", r["Bd"].T) + "  (transposed)",
    ]
    return "\n".join(lines)
