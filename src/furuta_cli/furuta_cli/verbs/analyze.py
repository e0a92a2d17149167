"""``furuta analyze BAG``: the metrics of a recorded run."""
from __future__ import annotations

import argparse

from furuta_analysis.analyze import analyze_bag
from furuta_bag.bagfile import BagError
from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("analyze", help=SUMMARIES["analyze"])
    parser.add_argument("bag", metavar="BAG")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        result = analyze_bag(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from None
    emit(result, args.json, human)
    return 0


def human(r: dict) -> str:
    """The summary table of a run's metrics."""
    ct = r["catch_time_s"]
    lines = [f"{r.get('bag_path', r.get('bag'))}: scenario {r['scenario']}, {r['samples']} samples "
             f"at {r['sample_period_s'] * 1e3:.1f} ms ({r['missing_samples']} missing, "
             f"{r['duplicate_states']} repeated)",
             f"caught at {ct:.2f} s" if ct is not None else "never caught",
             f"{'phase':<24}{'phi_rms':>10}{'phi_p2p':>10}{'phi_mean_err':>14}{'theta_rms':>11}"
             f"{'cycle Hz':>10}"]
    for p in r["phases"]:
        if p["phi_rms"] is None:
            lines.append(f"{p['name']:<24}  (no samples)")
            continue
        hz = p.get("limit_cycle_hz")
        lines.append(f"{p['name']:<24}{p['phi_rms']:>10.5f}{p['phi_p2p']:>10.5f}"
                     f"{p['phi_mean_error']:>14.5f}{p['theta_rms']:>11.5f}"
                     f"{(f'{hz:.2f}' if hz else '-'):>10}")
    fe = r.get("friction_estimate")
    if fe:
        lines.append(f"friction estimate ({fe['model']}, {fe['updates']} updates): "
                     + ", ".join(f"{k} {v:.4f}" for k, v in fe["final"].items())
                     + (("  (plant: " + ", ".join(f"{k} {v:.4f}" for k, v in fe["true"].items())
                         + ")") if "true" in fe else ""))
    for point in r.get("friction_curve", []):
        lines.append(f"  v {point['velocity']:+6.2f} rad/s: friction {point['friction']:+.4f} u"
                     + (f" (plant {point['friction_true']:+.4f}, "
                        f"{100 * point['relative_error']:+.1f} %)" if "friction_true" in point
                        else ""))
    if "step" in r:
        s = r["step"]
        lines.append(f"step: rise {s['rise_time_s']} s, overshoot {s['overshoot_pct']} %, "
                     f"settling {s['settling_time_s']} s")
    return "\n".join(lines)
