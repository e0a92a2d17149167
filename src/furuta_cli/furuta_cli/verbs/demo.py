"""``furuta demo``: the main job on the built-in simulated plant.

Runs the ``seed`` scenario (swing-up, RLS estimation, the limit cycle
without and with adaptive compensation, then with integral action) in
lockstep, records the bag, writes the HTML report and prints the summary.
"""
from __future__ import annotations

import argparse
import time

from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit
from furuta_common.console import progress
from furuta_bringup.runner import RunOptions, run_graph
from furuta_bringup.scenario import ScenarioError, load_scenario
from furuta_cli.checks import writable_dir
from .report import make_report


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("demo", help=SUMMARIES["demo"])
    parser.add_argument("--out", metavar="DIR", default="runs",
                        help="where the bag and report go (default: runs/)")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Everything that can fail at once, before the minute-long run.
    try:
        scenario = load_scenario("seed")
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    out = writable_dir(args.out, "--out")
    bag = out / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    if bag.exists() or (bag.parent / (bag.name + ".run")).exists():
        raise CliError(f"{bag} exists already; a bag is never overwritten")
    progress(f"furuta demo: {scenario.description}")
    progress(f"furuta demo: recording to {bag}")
    facts, _ = run_graph(RunOptions(scenario=scenario, run_dir=bag.parent / (bag.name + ".run"),
                                       seed=args.seed, bag_path=bag))
    progress("furuta demo: analysing and writing the report")
    report, result = make_report(str(bag))
    phases = {p["name"]: p for p in result["phases"]}
    off, on = phases["balance_no_comp"], phases["balance_comp"]
    summary = {
        "bag": str(bag), "report": str(report), "catch_time_s": result["catch_time_s"],
        "phi_rms_no_comp": off["phi_rms"], "phi_rms_comp": on["phi_rms"],
        "compensation_ratio": off["phi_rms"] / on["phi_rms"],
        "phi_rms_no_comp_true": off.get("phi_rms_true"),
        "phi_rms_comp_true": on.get("phi_rms_true"),
        "compensation_ratio_true": (off["phi_rms_true"] / on["phi_rms_true"]
                                    if off.get("phi_rms_true") and on.get("phi_rms_true")
                                    else None),
        "phi_mean_error_integral": phases["balance_comp_integral"]["phi_mean_error"],
        "friction_estimate": result.get("friction_estimate", {}),
        "wall_time_s": facts["wall_time_s"], **result,
    }
    emit(summary, args.json, _human)
    return 0


def _human(s: dict) -> str:
    fe = s["friction_estimate"]
    final, true = fe.get("final", {}), fe.get("true", {})
    lines = ["", "Furuta demo: the seed's experiment on the simulated seed-like plant", "",
             f"  caught after the swing-up at   {s['catch_time_s']:.2f} s",
             f"  arm limit cycle, no compensation  RMS {s['phi_rms_no_comp']:.4f} rad "
             f"(true motion {s['phi_rms_no_comp_true']:.4f})",
             f"  with adaptive compensation        RMS {s['phi_rms_comp']:.4f} rad "
             f"(true motion {s['phi_rms_comp_true']:.4f})",
             f"  reduction                         {s['compensation_ratio']:.1f}x measured, "
             f"{s['compensation_ratio_true']:.1f}x true motion (the seed: about 3x)",
             f"  mean arm error with integral      {s['phi_mean_error_integral']:.1e} rad", "",
             "  friction estimate vs the plant:"]
    for name, value in final.items():
        ref = true.get(name)
        lines.append(f"    {name:<8} {value:+.4f}" + (f"   plant {ref:+.4f}" if ref is not None else ""))
    lines += ["", f"  bag:    {s['bag']}", f"  report: {s['report']}",
              f"  ({s['wall_time_s']:.0f} s of wall time for {s['samples'] * s['sample_period_s']:.0f} s "
              "simulated)"]
    return "\n".join(lines)
