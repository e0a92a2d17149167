"""``furuta run``: the node graph on a scenario, with its metrics."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from typing import Optional

import numpy as np

from furuta_common import topics
from furuta_friction.models import FRICTION_MODELS
from furuta_sim.plant_params import effects_from_values

from .metrics import (catch_time, friction_curve, phase_metrics, settle_time, step_metrics,
                      value_at)
from .output import emit
from .runner import RunOptions, RunSignals, run_graph
from .scenario import ScenarioError, load_scenario
from .output import CliError

FRICTION_MODELS_LIST = list(FRICTION_MODELS)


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
    signals, facts, values = run_graph(options)
    result = {"bag": None, "run_dir": str(run_dir), "scenario": scenario.name,
              "seed": args.seed, "clock": "lockstep" if args.lockstep else "realtime",
              **facts, **summarise(signals, scenario, values.get("furuta_sim"))}
    emit(result, args.json, _human)
    return 0


def summarise(signals: RunSignals, scenario, plant_values: Optional[dict] = None) -> dict:
    """catch_time_s, phases, friction estimate, and the step or sweep figures.

    ``plant_values`` (the simulated plant's parameters) adds the figures
    against the truth: the true arm motion in each phase, the estimate's
    error, the friction curve's error.
    """
    phi_rel = signals.phi - signals.phi_offset
    truth = effects_from_values(plant_values).arm_friction if plant_values else None
    phases = []
    for p in scenario.phases:
        row = phase_metrics(p.name, signals.t, phi_rel, signals.theta, signals.reference,
                            p.start_s, p.end_s)
        if plant_values is not None and np.isfinite(signals.true).all():
            true = phase_metrics(p.name, signals.t, signals.true[:, 2] - signals.phi_offset,
                                 signals.true[:, 0], signals.reference, p.start_s, p.end_s)
            row.update({f"{k}_true": true[k] for k in ("phi_rms", "phi_p2p", "phi_mean_error",
                                                       "theta_rms")})
        phases.append(row)
    result = {"catch_time_s": catch_time(signals.t, signals.mode), "phases": phases}
    step = scenario.extra.get("step")
    if step:
        result["step"] = step_metrics(signals.t, phi_rel, float(step["at_s"]),
                                      float(step["from"]), float(step["to"]))
    if signals.estimate.shape[0]:
        result["friction_estimate"] = _estimate_summary(signals, scenario, truth)
    curve = friction_curve(signals.t, signals.mode, signals.reference, signals.phi_dot,
                           signals.u)
    if curve:
        if truth is not None:
            for point in curve:
                point["friction_true"] = truth.at(point["velocity"])
                point["relative_error"] = point["friction"] / point["friction_true"] - 1.0
        result["friction_curve"] = curve
    return result


def _estimate_summary(signals: RunSignals, scenario, truth) -> dict:
    layout = topics.FRICTION_ESTIMATE_LAYOUT
    est = signals.estimate
    col = {name: est[:, i] for i, name in enumerate(layout)}
    model = FRICTION_MODELS_LIST[int(col["model"][-1])]
    final = {n: float(col[n][-1]) for n in ("coulomb", "viscous", "offset")
             if np.isfinite(col[n][-1])}
    summary = {"model": model, "final": final, "updates": int(col["updates"][-1])}
    start = scenario.extra.get("excitation_s")
    if truth is not None:
        summary["true"] = {"coulomb": truth.coulomb, "viscous": truth.viscous,
                           "offset": truth.offset}
    if start is not None:
        start = float(start)
        t = col["stamp_s"]
        target = truth.coulomb if truth is not None else final.get("coulomb", 0.0)
        summary["excitation_s"] = start
        summary["coulomb_at_6_s"] = value_at(t, col["coulomb"], start + 6.0)
        summary["coulomb_at_15_s"] = value_at(t, col["coulomb"], start + 15.0)
        summary["coulomb_within_10pct_s"] = settle_time(t, col["coulomb"], target, 0.10, start)
        summary["coulomb_within_5pct_s"] = settle_time(t, col["coulomb"], target, 0.05, start)
        before = t < start
        if before.any():
            summary["no_excitation"] = {
                "coulomb_min": float(np.nanmin(col["coulomb"][before])),
                "coulomb_max": float(np.nanmax(col["coulomb"][before])),
                "var_coulomb_max": float(np.nanmax(col["var_coulomb"][before]))}
    return summary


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
    lines.append(f"files: {r['run_dir']}")
    return "\n".join(lines)
