"""``furuta run``: the node graph on a scenario, with its metrics."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from .metrics import catch_time, phase_metrics, step_metrics
from .output import emit
from .runner import RunOptions, RunSignals, run_graph
from .scenario import ScenarioError, load_scenario
from .output import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("run", help="run the node graph on a scenario")
    parser.add_argument("--scenario", required=True, metavar="NAME|FILE")
    parser.add_argument("--plant", choices=("sim", "driver"), default="sim")
    parser.add_argument("--params", action="append", default=[], metavar="FILE",
                        help="parameter YAML for any node (repeatable, later wins)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")
    parser.add_argument("--bag", metavar="DIR", help="where the run's folder goes")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the plant")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                       help="simulated time, as fast as the graph goes (default)")
    clock.add_argument("--realtime", dest="lockstep", action="store_false")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.plant == "driver":
        raise CliError("--plant driver needs the hardware driver (not built yet)")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    run_dir = Path(args.bag) if args.bag else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{scenario.name}")
    options = RunOptions(scenario=scenario, run_dir=run_dir, param_files=args.params,
                         sets=args.set, seed=args.seed, lockstep=args.lockstep)
    signals, facts = run_graph(options)
    result = {"bag": None, "run_dir": str(run_dir), "scenario": scenario.name,
              "seed": args.seed, "clock": "lockstep" if args.lockstep else "realtime",
              **facts, **summarise(signals, scenario)}
    emit(result, args.json, _human)
    return 0


def summarise(signals: RunSignals, scenario) -> dict:
    """catch_time_s, phases and (for a step scenario) the step figures."""
    phi_rel = signals.phi - signals.phi_offset
    result = {"catch_time_s": catch_time(signals.t, signals.mode),
              "phases": [phase_metrics(p.name, signals.t, phi_rel, signals.theta,
                                       signals.reference, p.start_s, p.end_s)
                         for p in scenario.phases]}
    step = scenario.extra.get("step")
    if step:
        result["step"] = step_metrics(signals.t, phi_rel, float(step["at_s"]),
                                      float(step["from"]), float(step["to"]))
    return result


def _human(r: dict) -> str:
    ct = r["catch_time_s"]
    lines = [f"run {r['scenario']} ({r['clock']}, seed {r['seed']}): {r['samples']} samples "
             f"in {r['wall_time_s']:.1f} s wall ({r['realtime_factor']:.1f}x real time)",
             f"caught at {ct:.2f} s" if ct is not None else "never caught",
             f"{'phase':<24}{'phi_rms':>10}{'phi_p2p':>10}{'phi_mean_err':>14}{'theta_rms':>11}"]
    for p in r["phases"]:
        if p["phi_rms"] is None:
            lines.append(f"{p['name']:<24}  (no samples)")
            continue
        lines.append(f"{p['name']:<24}{p['phi_rms']:>10.5f}{p['phi_p2p']:>10.5f}"
                     f"{p['phi_mean_error']:>14.5f}{p['theta_rms']:>11.5f}")
    if "step" in r:
        s = r["step"]
        lines.append(f"step: rise {s['rise_time_s']} s, overshoot {s['overshoot_pct']} %, "
                     f"settling {s['settling_time_s']} s")
    lines.append(f"files: {r['run_dir']}")
    return "\n".join(lines)
