"""``furuta gap BAG`` and ``furuta gap validate``: the sim-to-real gap diagnosis."""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Optional

from furuta_control.controller import MODE_NAMES
from furuta_gap.cases import cases
from furuta_gap.diagnose import Options, diagnose
from furuta_gap.errors import GapError
from furuta_gap.sensing_choice import VELOCITY_KINDS
from furuta_sim.plant_params import PLANT_TABLE

from furuta_bag.bagfile import BagError
from furuta_analysis.gap_input import recording_from_bag
from furuta_bringup.gap_offline import null_of_bag
from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import CliError, emit, jsonable
from furuta_common.console import progress
from furuta_bringup.plant_config import plant_values
from furuta_bringup.scenario import ScenarioError
from furuta_cli.checks import writable_dir


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "gap", help=SUMMARIES["gap"],
        description="Diagnose where a recording departs from the nominal plant model, "
                    "which effect explains it and how far adding it closes the gap. "
                    "'furuta gap validate' checks the diagnosis on simulated runs whose "
                    "effect it is not told.")
    parser.add_argument("bag", metavar="BAG|validate",
                        help="a contract bag; the word 'validate' runs the validation "
                             "(a bag folder of that name: ./validate)")
    parser.add_argument("--params", action="append", default=[], metavar="FILE",
                        help="the nominal plant's parameter YAML (furuta_sim section; "
                             "repeatable, later wins; default: the built-in plant)")
    parser.add_argument("--out", metavar="DIR", help="where the report, the augmented plant "
                        "and the re-runs go (default: BAG.gap/)")
    parser.add_argument("--no-rerun", action="store_true",
                        help="skip the closed-loop re-run of the recorded scenario")
    parser.add_argument("--block", type=_block_seconds, default=None, metavar="S",
                        help=f"length of the blocks the recording is cut into, s; every "
                             f"third is held out for scoring (default {Options().block_s}; "
                             "at least a few samples; a recording too short for them is "
                             "refused with the largest length that works)")
    parser.add_argument("--velocity", choices=VELOCITY_KINDS, default=None,
                        help="what the recorded velocities are, instead of detecting it: "
                             "independent measurements (a tachometer), a filtered difference "
                             "of the angles made on the device, an estimator's lagged output, "
                             "or absent (the last three: the diagnosis uses the angles only)")
    parser.add_argument("--offline", action="store_true",
                        help="validate: run the cases in process on the independent truth "
                             "plant through the sensor pipelines (no graph, no bags)")
    parser.add_argument("--pipelines", metavar="P1,P2", default=None,
                        help="validate --offline: sensor pipelines (default all: "
                             "gaussian, encoder_filtered, encoder_lagged, angles_only)")
    parser.add_argument("--family", default=None,
                        choices=("cases", "nominal", "effects", "outside"),
                        help="validate --offline: which cases (default cases: each library "
                             "effect withheld from a right nominal; nominal: the nominal's "
                             "masses and inertias 15 %% off, alone and with an effect; "
                             "effects: end stops, cogging, motor lag; outside: effects the "
                             "library lacks, expected unexplained)")
    parser.add_argument("--scenario", default=None, metavar="NAME",
                        help="validate --offline: the experiment the truth plants run "
                             "(default gap; identify separates what gap confuses)")
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help="validate: seeds per case (default 3)")
    parser.add_argument("--no-pairs", action="store_true", help="validate: single effects only")
    parser.add_argument("--effects", metavar="E1,E2", help="validate: only these cases "
                        "(effect names, pairs joined by +, or none; in the offline families "
                        "also a case's label, as rigid_body:model.Mx0.85)")
    parser.add_argument("--work", metavar="DIR", help="validate: folder for the runs' bags "
                        "(kept; bags already there are reused)")
    parser.set_defaults(run=run)


def _block_seconds(text: str) -> float:
    """``--block S``: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds")
    return value


#: Options that only one of the two jobs reads: given to the other, they are an error.
_BAG_ONLY = (("params", "--params"), ("out", "--out"), ("no_rerun", "--no-rerun"),
             ("block", "--block"), ("velocity", "--velocity"))
_VALIDATE_ONLY = (("seeds", "--seeds"), ("no_pairs", "--no-pairs"), ("effects", "--effects"),
                  ("work", "--work"), ("offline", "--offline"), ("pipelines", "--pipelines"),
                  ("family", "--family"), ("scenario", "--scenario"))


def _given(args: argparse.Namespace, options) -> list[str]:
    return [flag for dest, flag in options if getattr(args, dest) not in (None, False, [])]


def _chosen_effects(args: argparse.Namespace) -> Optional[list[str]]:
    """The validation cases --effects names (None: all); unknown names are an error."""
    if args.effects is None:
        return None
    only = [e.strip() for e in args.effects.split(",") if e.strip()]
    if not only:
        raise CliError("--effects: no effect named (give E1,E2 or leave the option out)")
    if args.family not in (None, "cases"):
        return only     # the family's own names and labels: checked by validate_offline
    names = {c.effect for c in cases(pairs=True)}
    unknown = [e for e in dict.fromkeys(only) if e not in names]
    if unknown:
        raise CliError(f"--effects: unknown {', '.join(unknown)} "
                       f"(known: {', '.join(sorted(names))})")
    if args.no_pairs:
        pairs = [e for e in only if e not in {c.effect for c in cases(pairs=False)}]
        if pairs:
            raise CliError(f"--effects {', '.join(pairs)}: a pair, and --no-pairs runs "
                           "single effects only")
    return only


def run(args: argparse.Namespace) -> int:
    only = _chosen_effects(args)
    if args.bag == "validate":
        wrong = _given(args, _BAG_ONLY)
        if wrong:
            raise CliError(f"{', '.join(wrong)}: not an option of 'furuta gap validate' "
                           "(its nominal plants are the cases'; its runs go to --work)")
        return _validate(args, only)
    wrong = _given(args, _VALIDATE_ONLY)
    if wrong:
        raise CliError(f"{', '.join(wrong)}: an option of 'furuta gap validate' only; the "
                       "diagnosis of a bag tries every effect of the library")
    nominal = plant_values(args.params)
    try:
        rec, bag = recording_from_bag(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from None
    except GapError as exc:
        raise CliError(f"{args.bag}: {exc}") from None
    # The output folder can be made and written: checked before the (long)
    # diagnosis, made only when there is something to put in it.
    out = writable_dir(args.out if args.out else str(Path(args.bag)) + ".gap",
                       "--out" if args.out else "the output folder", make=False)
    try:
        options = Options(**({} if args.block is None else {"block_s": args.block}),
                          velocity=args.velocity)
        null, no_null = null_of_bag(bag, rec)
        diagnosis = diagnose(rec, nominal, options=options, mode_names=MODE_NAMES,
                             progress=progress, null=null, null_unavailable=no_null)
    except BagError as exc:
        raise CliError(str(exc)) from None
    except GapError as exc:
        raise CliError(f"{args.bag}: {exc}") from None
    result = diagnosis.result
    out.mkdir(parents=True, exist_ok=True)
    result["bag"] = str(args.bag)
    result["nominal_params"] = [str(p) for p in args.params]
    if diagnosis.augmented is not None:
        plant_file = out / "augmented_plant.yaml"
        plant_file.write_text(_augmented_yaml(diagnosis, result))
        result["augmented_params"] = str(plant_file)
        if not args.no_rerun:
            # starts the graph: rclpy is imported only when asked
            from furuta_bringup.gap_rerun import closed_loop
            result["closed_loop"] = closed_loop(
                bag, {"nominal": nominal, "augmented": diagnosis.augmented}, out, progress)
    from furuta_analysis.gap_report import write_report
    report = out / "report.html"
    write_report(diagnosis, rec, report)
    result["report"] = str(report)
    (out / "gap.json").write_text(json.dumps(jsonable(result), indent=1))
    emit(result, args.json, human)
    return 0


def _augmented_yaml(diagnosis, result: dict) -> str:
    effect = result["effects"][0]
    share = effect["heldout_reduction"]
    lines = [f"# The nominal plant with the effect furuta gap found: {result['verdict']}",
             f"# in {result.get('bag')}; held-out gap reduction "
             + (f"{100 * share:.0f} %." if share is not None else "- (no significant gap)."),
             "# Fitted: " + ", ".join(f"{k} = {v:.6g}" for k, v in effect["parameters"].items()),
             "# Use it with: furuta run --params THIS_FILE ..."]
    return "\n".join(lines) + "\n" + PLANT_TABLE.to_yaml(diagnosis.augmented)


def _validate(args: argparse.Namespace, only: Optional[list[str]]) -> int:
    from furuta_bringup.gap_validate import SCENARIO, validate, validate_offline
    seeds = 3 if args.seeds is None else args.seeds
    if seeds < 1:
        raise CliError("--seeds must be at least 1")
    if args.pipelines is not None and not args.offline:
        raise CliError("--pipelines: an option of 'furuta gap validate --offline' (the graph "
                       "runs use the simulated plant's own sensors)")
    if args.family is not None and not args.offline:
        raise CliError("--family: an option of 'furuta gap validate --offline' (the graph "
                       "runs validate the library's cases)")
    if args.scenario is not None and not args.offline:
        raise CliError("--scenario: an option of 'furuta gap validate --offline' (the graph "
                       "runs record the gap scenario)")
    if args.offline:
        if args.work:
            raise CliError("--work: 'furuta gap validate --offline' records no bags")
        from furuta_gap.sensor_pipelines import KINDS
        pipelines = KINDS if args.pipelines is None else tuple(
            p.strip() for p in args.pipelines.split(",") if p.strip())
        try:
            result = validate_offline(range(1, seeds + 1), pipelines, only=only,
                                      pairs=not args.no_pairs, progress=progress,
                                      family=args.family or "cases",
                                      scenario=args.scenario or SCENARIO)
        except (GapError, ScenarioError) as exc:
            raise CliError(str(exc)) from None
        result["work"] = None
        emit(result, args.json, human_validate)
        return 0
    work = Path(args.work) if args.work else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + "-gap-validate")
    writable_dir(work, "--work" if args.work else "the work folder", make=False)
    try:
        result = validate(seeds, work, pairs=not args.no_pairs, only=only,
                          progress=progress)
    except (BagError, GapError, ScenarioError) as exc:
        raise CliError(str(exc)) from None
    result["work"] = str(work)
    emit(result, args.json, human_validate)
    return 0


def _pct(share: Optional[float]) -> str:
    return f"{100 * share:>8.0f}%" if share is not None else f"{'-':>9}"


def human(r: dict) -> str:
    """The diagnosis, as a control engineer reads it."""
    d = r["data"]
    g = r["gap"]
    sensors = d.get("velocity", {})
    lines = [f"{r['bag']}: {d['usable']} of {d['intervals']} sample intervals usable at "
             f"{d['sample_period_s'] * 1e3:.1f} ms ({d['missing_samples']} missing samples, "
             f"{d.get('duplicate_states', 0)} repeated, {d['unknown_command']} without a command)"]
    if sensors:
        lines.append("sensors: " + _sensor_line(sensors))
    if g["below_floor"]:
        lines.append(f"gap: below the noise floor ({g['excess_per_sample']:.2f} noise variances "
                     f"per held-out row, {g['significance_sigma']:.1f} sigma)")
    else:
        lines.append(f"gap: {g['excess_per_sample']:.2f} noise variances per held-out row "
                     f"above the floor ({g['significance_sigma']:.1f} sigma"
                     + ("" if g["significant"] else ": not significant") + ")")
    lines.append("where: " + ", ".join(f"{c['name']} {100 * c['share']:.0f} %"
                                       for c in r["channels"]))
    for family, bins in r["regimes"].items():
        top = sorted(bins, key=lambda b: -b["share"])[:3]
        lines.append(f"  by {family}: " + ", ".join(
            f"{b['bin']} {100 * b['share']:.0f} % ({b['excess_per_sample']:.1f}/sample)"
            for b in top))
    s = r["structure"]
    for ch in ("arm", "pendulum"):
        lines.append(f"  {ch} residual: {100 * s[ch]['outside_white_bound']:.0f} % of "
                     f"autocorrelations outside the white-noise band; command "
                     f"cross-correlation peaks at lag {s[ch]['command_peak_lag_s'] * 1e3:.0f} ms "
                     f"({s[ch]['command_peak_value']:+.2f})")
    lines.append(f"verdict: {r['verdict']}" + (
        f" (what it leaves: {g['left_per_sample']:.2f} noise variances per row above the floor, "
        f"{g['left_sigma']:.1f} sigma)" if "left_sigma" in g else ""))
    if "tie" in r:
        t = r["tie"]
        lines.append(("tied (no verdict among them): " if t["ambiguous"] else
                      "tied with the simpler verdict: ") + ", ".join(t["effects"]))
        lines.append(f"  to tell them apart: {t['experiment']}")
    b = r.get("broad_null", {})
    if "lead_sigma" in b:
        lines.append(f"{b['broad']} leads {b['simpler']} by {b['lead_sigma']:.1f} sigma; "
                     + (f"on the experiment run again on {b['simpler']} by "
                        f"{b['null_lead_sigma']:.1f}: {b['outcome']}" if "null_lead_sigma" in b
                        else b.get("skipped", "")))
    if "unexplained" in r:
        u = r["unexplained"]
        lines.append("unexplained: no effect of the library explains the gap; it lies in the "
                     f"{u['channel']} channel, " + ", ".join(
                         f"{k} {v['bin']} ({100 * v['share']:.0f} %)"
                         for k, v in u.items() if isinstance(v, dict)))
        if "because" in u:
            lines.append(f"  because {u['because']}")
    lines.append(f"{'effect':<44}{'held-out':>9}{'sigma':>9}  parameters")
    for e in r["effects"][:6]:
        unc = e.get("uncertainty", {})
        params = ", ".join(f"{k} {v:.4g}" + (f" +- {unc[k]:.2g}" if unc.get(k) else "")
                           for k, v in e["parameters"].items())
        why = e.get("not_taken_because") or (
            ["on its range's bound: " + ", ".join(e["at_bound"])] if e.get("at_bound") else [])
        lines.append(f"{e['name']:<44}{_pct(e['heldout_reduction'])}"
                     f"{e['significance_sigma']:>9.1f}  {params}"
                     + (f"  [not taken: {'; '.join(why)}]" if why else ""))
    lines += rigid_body_lines(r["effects"])
    if "one_step" in r:
        o = r["one_step"]
        unit = "u" if sensors.get("residual", "velocity") == "velocity" else "rad"
        lines.append(f"residual RMS (pendulum, arm) [{unit}]: {o['rms_before'][0]:.2e}, "
                     f"{o['rms_before'][1]:.2e} -> {o['rms_after'][0]:.2e}, "
                     f"{o['rms_after'][1]:.2e}")
    if "multi_step" in r:
        m = r["multi_step"]
        text = (f"{m['horizon_s']:.2f} s open-loop prediction RMS (theta, phi) [rad]: "
                f"{m['rms_before'][0]:.2e}, {m['rms_before'][1]:.2e}")
        if "rms_after" in m:
            text += (f" -> {m['rms_after'][0]:.2e}, {m['rms_after'][1]:.2e} "
                     f"({100 * m['reduction']:.0f} % less mean square error)")
        lines.append(text)
    cl = r.get("closed_loop")
    if cl:
        if "skipped" in cl:
            lines.append(f"closed loop: skipped ({cl['skipped']})")
        else:
            lines.append(f"closed loop (re-run of the scenario) vs the recording: "
                         f"{'metric':<34}{'recorded':>10}{'nominal':>10}{'augmented':>10}")
            for row in cl["metrics"]:
                vals = [row.get(k) for k in ("recorded", "nominal", "augmented")]
                lines.append(f"  {row['metric']:<66}" + "".join(
                    f"{v:>10.4f}" if isinstance(v, (int, float)) else f"{'-':>10}" for v in vals))
            if cl.get("reduction") is not None:
                lines.append(f"  summed relative error {cl['relative_error_nominal']:.3f} -> "
                             f"{cl['relative_error_augmented']:.3f} "
                             f"({100 * cl['reduction']:.0f} % closer)")
    if "augmented_params" in r:
        lines.append(f"augmented plant: {r['augmented_params']} (furuta run --params accepts it)")
    lines.append(f"report: {r['report']}")
    return "\n".join(lines)


def rigid_body_lines(effects: list) -> list[str]:
    """The nominal's inertias as the first ``rigid_body`` fit has them (the verdict's
    if it is one): a, b, c, d against the nominal, what the data determine and the
    corrected nominal."""
    rb_row = next((e for e in effects if "rigid_body" in e), None)
    if rb_row is None:
        return []
    rb = rb_row["rigid_body"]
    if "error" in rb:
        return [f"inertias ({rb_row['name']}): {rb['error']}"]
    lines = [f"inertias ({rb_row['name']}{'' if rb_row.get('accepted') else ', not the verdict'};"
             f" input gain held at {rb['gain']:.4g}):"]
    for n in "abcd":
        q = rb[n]
        sd = f" +- {100 * q['ratio_sd']:.1f} %" if q["ratio_sd"] is not None else ""
        lines.append(f"  {n} = {q['formula']:<16} {q['value']:.5g} {q['unit']:<7} "
                     f"(nominal {q['nominal']:.5g}: x{q['ratio']:.3f}{sd})")
    known = rb["determined"]
    if rb["scale_sd"] is None or rb["scale_sd"] >= 0.05:
        scale = ("not determined" if rb["scale_sd"] is None
                 else f"known to {100 * rb['scale_sd']:.0f} % only")
        lines.append(f"  determined: {', '.join(known) or 'none to 5 %'} (k the input gain); "
                     f"the common scale of a, b, c, d and k is {scale} (friction in u is "
                     "all that fixes it)")
    else:
        lines.append(f"  determined: {', '.join(known)} (the friction fixes the scale)")
    lines.append("  corrected nominal (l, r held): " + ", ".join(
        f"{k} {v:.5g}" for k, v in rb["corrected"].items()))
    lines.append("  " + _bias_line(rb))
    return lines


def _bias_line(rb: dict) -> str:
    """What the rerun on the fitted plant found of the fit's own bias, one line."""
    check = rb.get("bias_check") or {}
    if "bias" not in rb:
        return f"bias not measured: {check.get('skipped', 'no rerun')}"
    taken = rb.get("debiased", [])
    return ("fit's own bias, from a rerun on the fitted plant (" + check.get("sensors", "")
            + "), taken out where known to 5 %: " + ", ".join(
                f"{n} {100 * rb['bias'][n]:+.2f} %" + ("" if n in taken else " (kept, in its sd)")
                for n in "abcd"))


def _sensor_line(sensors: dict) -> str:
    """What the sensors are and which residual the diagnosis built, one line."""
    parts = []
    for name in ("theta", "phi"):
        q = sensors.get(f"{name}_quantisation")
        if q:
            n = q.get("counts_per_turn")
            parts.append(f"{name} on a grid of {q['step_rad']:.3g} rad"
                         + (f" ({n} counts per turn)" if n else ""))
        else:
            parts.append(f"{name} continuous")
    for name in ("theta_dot", "phi_dot"):
        v = sensors.get(name, {})
        extra = ""
        if v.get("tau_s"):
            extra = f" (tau {v['tau_s'] * 1e3:.1f} ms)"
        elif v.get("lag_s"):
            extra = f" (lag {v['lag_s'] * 1e3:.1f} ms)"
        parts.append(f"{name} {v.get('kind', '?')}{extra}")
    floor = sensors.get("floor", {})
    sigma = floor.get("sensor_sigma", {})
    residual = sensors.get("residual", "velocity")
    text = ", ".join(parts) + f" ({sensors.get('source', 'detected')}); residual from the "
    text += "recorded velocities" if residual == "velocity" else "angles only"
    if sigma:
        text += (f"; floor measured: {floor.get('unit', '')} noise {sigma['theta']:.2g} (theta), "
                 f"{sigma['phi']:.2g} (phi)")
    return text


def human_validate(r: dict) -> str:
    """The validation's cases, confusion matrix and accuracy."""
    lines = [f"{'case':<40}{'pipeline':<17}{'seed':>5}  {'verdict':<40}{'held-out':>9}"
             f"{'other run':>10}"]
    for c in r["cases"]:
        cross = c.get("cross_run_reduction")
        inertial = c.get("inertial") or {}
        within = inertial.get("all_within_3sd")
        lines.append(f"{c.get('case', c['effect']):<40}{c.get('pipeline', 'graph'):<17}"
                     f"{c['seed']:>5}  {c['verdict']:<40}{_pct(c['heldout_reduction'])}"
                     + (f"{100 * cross:>9.0f}%" if cross is not None else f"{'-':>10}")
                     + ("" if c["correct"] else "   <- wrong")
                     + ("" if within is None else
                        "   a, b, c, d within 3 sd" if within else "   a, b, c, d off"))
    lines.append("confusion (truth: verdict count):")
    for truth, line in r["confusion"].items():
        lines.append(f"  {truth}: " + ", ".join(f"{v} {n}" for v, n in line.items()))
    if r.get("by_pipeline"):
        lines.append("by pipeline: " + ", ".join(f"{p} {a:.3f}"
                                                 for p, a in r["by_pipeline"].items()))
    w = r.get("inertial_within_3sd")
    if w and w["checked"]:
        lines.append(f"corrected a, b, c, d all within 3 sd of the truth in {w['within']} of "
                     f"{w['checked']} rigid_body verdicts ({w['unknown']} without an sd)")
    lines.append(f"top1_accuracy {r['top1_accuracy']:.3f} ({r['correct']} of {r['total']})"
                 + (f"; scenario {r['scenario']}" if r.get("scenario") else "")
                 + (f"; bags in {r['work']}" if r.get("work") else ""))
    return "\n".join(lines)
