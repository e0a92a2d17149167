"""``furuta gap validate``: the diagnosis on runs whose effect it is not told.

For every case of :mod:`furuta_gap.cases` and every seed, the truth plant
runs the ``gap`` scenario on the node graph (``furuta run``'s engine, the
normal recorded-bag path), and the bag is diagnosed against the case's
nominal plant. Each case is also scored across runs: the model found on the
run of seed s is scored, whole, on the run of the next seed (same truth,
other noise): the effect found on one run must shrink the gap on another.

The offline validation (:func:`validate_offline`) runs one family of cases
(:data:`FAMILIES`): the library's effects withheld (``cases``), the
nominal's masses and inertias off (``nominal``, where a ``rigid_body``
verdict's corrected a, b, c, d are also held against the truth's), the
stops, cogging and motor lag (``effects``), or effects outside the library
(``outside``, expected ``unexplained``).
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Optional, Sequence

from furuta_gap.cases import Case, cases
from furuta_gap.cases_nominal import (NEW_EFFECTS, RIGID_BODY, case_label, effect_cases,
                                      is_rigid_body, nominal_cases, outside_cases,
                                      truth_inertial)
from furuta_gap.diagnose import diagnose, gap_reduction
from furuta_gap.errors import GapError
from furuta_gap.truth_plant import EXTRA_KEYS
from furuta_sim.plant_params import PLANT_TABLE

from furuta_analysis.gap_input import recording_from_bag
from .plant_config import plant_values
from .runner import RunOptions, run_graph
from .scenario import load_scenario

SCENARIO = "gap"


def _record(case: Case, seed: int, work: Path) -> Path:
    folder = work / case.effect
    folder.mkdir(parents=True, exist_ok=True)
    truth = folder / "truth_plant.yaml"
    if not truth.exists():
        from furuta_sim.plant_params import PLANT_TABLE
        truth.write_text(PLANT_TABLE.to_yaml(plant_values(overrides=dict(case.truth))))
    bag = folder / f"seed{seed}"
    if not bag.exists():
        run_graph(RunOptions(scenario=load_scenario(SCENARIO), run_dir=folder / f"seed{seed}.run",
                             param_files=[str(truth)], seed=seed, lockstep=True, bag_path=bag))
    return bag


def _diagnose_bag(job: tuple) -> tuple:
    """(row, augmented plant or None, recording) of one graph-recorded bag (a worker)."""
    case, seed, bag = job
    rec, _ = recording_from_bag(bag)
    d = diagnose(rec, plant_values(overrides=dict(case.nominal)))
    return _row(case, seed, d), d.augmented, rec


def validate(seeds: int, work: Path, *, pairs: bool = True,
             only: Optional[Sequence[str]] = None, workers: Optional[int] = None,
             progress: Callable[[str], None] = lambda _: None) -> dict:
    """Run every case for seeds 1..``seeds``; the contract's ``cases`` and ``top1_accuracy``.

    ``only`` names the cases to run (all if empty); a name that is not a case
    (with ``pairs=False``: not a single-effect case) raises :class:`GapError`
    before anything runs. The graph records one bag at a time; each bag is
    diagnosed in one of ``workers`` processes (default: up to 2, one per
    CPU) while the next is recorded.
    """
    available = cases(pairs=pairs)
    unknown = [e for e in dict.fromkeys(only or ()) if e not in {c.effect for c in available}]
    if unknown:
        raise GapError(f"no validation case {', '.join(unknown)} (known: "
                       f"{', '.join(sorted(c.effect for c in available))})")
    chosen = [c for c in available if not only or c.effect in only]
    workers = workers or min(2, os.cpu_count() or 1)
    # Spawned, not forked: the graph runs leave ROS threads in this process.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        pending = []
        for case in chosen:
            for seed in range(1, seeds + 1):
                progress(f"gap validate: {case.effect}, seed {seed}: recording")
                pending.append(pool.submit(_diagnose_bag, (case, seed, _record(case, seed, work))))
        done = [f.result() for f in pending]
    rows = []
    for i, case in enumerate(chosen):
        runs = done[i * seeds:(i + 1) * seeds]
        nominal = plant_values(overrides=dict(case.nominal))
        for row, model, _ in runs:
            progress(f"gap validate: {case.effect}, seed {row['seed']}: {row['verdict']}"
                     + (f" ({100 * row['heldout_reduction']:.0f} % of the held-out gap)"
                        if model is not None else ""))
            other = row["seed"] % seeds + 1
            if model is not None and other != row["seed"]:
                row["cross_run_seed"] = other
                row["cross_run_reduction"] = gap_reduction(runs[other - 1][2], nominal, model)
            rows.append(row)
    return summarise(rows)


#: Sample period of the offline validation runs, s (the ``gap`` scenario's).
OFFLINE_PERIOD_S = 0.01

#: The offline validation's case families: ``cases`` every library effect
#: withheld from a right nominal (:func:`furuta_gap.cases.cases`), ``nominal``
#: the nominal's masses and inertias off, alone and with an effect,
#: ``effects`` the stops, the cogging and the motor lag alone, ``outside``
#: effects the library has no candidate for (:mod:`furuta_gap.cases_nominal`).
FAMILIES = ("cases", "nominal", "effects", "outside")

#: How many standard deviations a fitted a, b, c or d may lie from the truth's.
INERTIAL_SD = 3.0


def family_cases(family: str = "cases", *, pairs: bool = True) -> list[Case]:
    """The cases of one of :data:`FAMILIES` (``pairs`` only matters to ``cases``)."""
    if family == "cases":
        return cases(pairs=pairs)
    if family == "nominal":
        return nominal_cases()
    if family == "outside":
        return outside_cases()
    if family == "effects":
        found = effect_cases()
        if not found:
            raise GapError(f"the effects family: none of {', '.join(NEW_EFFECTS)} is in "
                           "furuta_gap.cases.EFFECT_VALUES yet")
        return found
    raise GapError(f"no case family {family!r} (known: {', '.join(FAMILIES)})")


def _truth_split(truth: dict) -> tuple[dict, dict]:
    """A case's truth values: the plant table's, and the truth plant's own (not in the table)."""
    table = {s.name for s in PLANT_TABLE.specs}
    own = {k: v for k, v in truth.items() if k not in table and k in EXTRA_KEYS}
    return {k: v for k, v in truth.items() if k not in own}, own


def _record_truth(case: Case, pipeline, seed: int, scenario: str):
    from .gap_offline import record_offline
    table, own = _truth_split(dict(case.truth))
    return record_offline(plant_values(overrides=table), pipeline=pipeline, seed=seed,
                          h=OFFLINE_PERIOD_S, truth_only=own, scenario=scenario)


def _offline_job(job: tuple) -> dict:
    """One offline recording of the truth plant and its diagnosis (a worker process)."""
    from furuta_gap.sensor_pipelines import NOISE_KEYS, pipeline_configs
    from .gap_offline import null_recorder
    case, pipeline, seed, nominal_scale, scenario = job
    config = pipeline_configs(seed)[pipeline]
    rec = _record_truth(case, config, seed, scenario)
    nominal = plant_values(overrides=dict(case.nominal))
    for key in NOISE_KEYS:
        nominal[key] = nominal[key] * nominal_scale
    d = diagnose(rec, nominal, null=null_recorder(scenario=scenario, h=OFFLINE_PERIOD_S))
    row = _row(case, seed, d)
    row.update(pipeline=pipeline, nominal_noise_scale=nominal_scale, scenario=scenario,
               sensors={"counts": [config.counts_theta, config.counts_phi],
                        "filter_tau_s": config.filter_tau_s, "lag_samples": config.lag_samples},
               velocity=d.result["data"]["velocity"]["residual"])
    other = seed + 1
    if d.augmented is not None:
        rec2 = _record_truth(case, pipeline_configs(other)[pipeline], other, scenario)
        row["cross_run_seed"] = other
        row["cross_run_reduction"] = gap_reduction(rec2, nominal, d.augmented)
    return row


def validate_offline(seeds: Sequence[int], pipelines: Sequence[str], *,
                     only: Optional[Sequence[str]] = None, pairs: bool = True,
                     nominal_scales: Sequence[float] = (1.0,), workers: Optional[int] = None,
                     family: str = "cases", scenario: str = SCENARIO,
                     progress: Callable[[str], None] = lambda _: None) -> dict:
    """Every case of a family on the independent truth plant through every sensor pipeline.

    The truth plant (:mod:`furuta_gap.truth_plant`) is not the simulator
    the diagnosis fits; the pipelines (:mod:`furuta_gap.sensor_pipelines`)
    give Gaussian noise on every state, encoders with a filtered
    difference, encoders with a lagged estimator, or angles only. Each
    case's model is also scored on the run of the next seed. ``nominal_scales``
    multiply the nominal file's noise levels (the diagnosis must not care).
    ``family`` is one of :data:`FAMILIES`; ``only`` names cases by their
    expected verdict or, in the families of :mod:`furuta_gap.cases_nominal`,
    by their label (``rigid_body:model.Mx0.85``). ``scenario`` is the
    experiment every truth plant runs (``gap`` by default; ``identify`` is
    made to separate what ``gap`` confuses).
    """
    from furuta_gap.sensor_pipelines import KINDS
    unknown = [p for p in pipelines if p not in KINDS]
    if unknown:
        raise GapError(f"no sensor pipeline {', '.join(unknown)} (known: {', '.join(KINDS)})")
    available = family_cases(family, pairs=pairs)
    names = {c.effect for c in available} | {case_label(c) for c in available}
    missing = [e for e in dict.fromkeys(only or ()) if e not in names]
    if missing:
        raise GapError(f"no validation case {', '.join(missing)} in the {family} family "
                       f"(known: {', '.join(sorted(names))})")
    chosen = [c for c in available if not only or c.effect in only or case_label(c) in only]
    load_scenario(scenario)     # a scenario that does not load is refused before any run
    jobs = [(c, p, s, k, scenario) for c in chosen for p in pipelines for s in seeds
            for k in nominal_scales]
    workers = workers or min(2, os.cpu_count() or 1)
    rows = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for row in pool.map(_offline_job, jobs):
            progress(f"gap validate: {row['case']}, {row['pipeline']}, seed {row['seed']}: "
                     f"{row['verdict']}")
            rows.append(row)
    out = summarise_by_pipeline(rows, pipelines)
    out["family"] = family
    out["scenario"] = scenario
    return out


def summarise_by_pipeline(rows: list[dict], pipelines: Sequence[str]) -> dict:
    """:func:`summarise` of offline rows, with ``by_pipeline`` (pipeline -> top-1 accuracy)."""
    out = summarise(rows)
    out["by_pipeline"] = {p: summarise([r for r in rows if r["pipeline"] == p])["top1_accuracy"]
                          for p in pipelines}
    return out


def _same_verdict(verdict: str, expected: str) -> bool:
    """The verdict names the expected effects (a combination's order does not matter)."""
    return verdict == expected or sorted(verdict.split("+")) == sorted(expected.split("+"))


def _inertial_report(result: dict, verdict: str) -> Optional[dict]:
    """The diagnosis's a, b, c, d of the verdict's fit: its effect row's ``rigid_body``."""
    effects = result.get("effects") or []
    rows = [e for e in effects if isinstance(e, dict) and e.get("name") == verdict]
    rows += [e for e in effects[:1] if isinstance(e, dict) and e.get("accepted")]
    for row in rows:
        if isinstance(row.get(RIGID_BODY), dict):
            return row[RIGID_BODY]
    found = result.get(RIGID_BODY)
    return found if isinstance(found, dict) else None


def _number(value) -> Optional[float]:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _inertial_check(case: Case, result: dict, verdict: str) -> Optional[dict]:
    """For a rigid_body case given a rigid_body verdict: the fitted a, b, c, d against the truth.

    ``fitted`` holds the diagnosis's value and sd of each (None where the
    result has none), ``within_3sd`` whether |fitted - truth| <= 3 sd (None
    without a value and a finite sd) and ``all_within_3sd`` whether all
    four are (None unless each is known); for a debiased report also
    ``raw`` (the fit's value and sd) and ``bias`` per name. None when the
    case or the verdict has no rigid_body.
    """
    if not (is_rigid_body(case) and RIGID_BODY in verdict.split("+")):
        return None
    truth = truth_inertial(case.truth)
    report = _inertial_report(result, verdict) or {}
    fitted, within = {}, {}
    for name in "abcd":
        entry = report.get(name)
        entry = entry if isinstance(entry, dict) else {}
        value, sd = _number(entry.get("value")), _number(entry.get("sd"))
        fitted[name] = {"value": value, "sd": sd, "nominal": _number(entry.get("nominal"))}
        within[name] = (None if value is None or sd is None or sd < 0.0
                        else abs(value - truth[name]) <= INERTIAL_SD * sd)
    known = list(within.values())
    out = {"truth": truth, "fitted": fitted, "within_3sd": within,
           "all_within_3sd": all(known) if None not in known else None}
    raw = report.get("raw")
    if isinstance(raw, dict):       # debiased: the fit's own figures too
        out["raw"] = {n: {"value": _number((raw.get(n) or {}).get("value")),
                          "sd": _number((raw.get(n) or {}).get("sd"))} for n in "abcd"}
        out["bias"] = {n: _number((report.get("bias") or {}).get(n)) for n in "abcd"}
    return out


def _row(case: Case, seed: int, d) -> dict:
    """A validation case's row from its diagnosis."""
    verdict = d.result["verdict"]
    top = d.result["effects"][0]
    true_row = next((e for e in d.result["effects"] if _same_verdict(e["name"], case.effect)),
                    None)
    return {"effect": case.effect, "case": case_label(case), "seed": seed, "verdict": verdict,
            "correct": _same_verdict(verdict, case.effect),
            "heldout_reduction": (top["heldout_reduction"] or 0.0) if d.augmented else 0.0,
            "true_effect_reduction": true_row["heldout_reduction"] if true_row else None,
            "parameters": top["parameters"] if d.augmented else {},
            "truth": dict(case.truth),
            "inertial": _inertial_check(case, d.result, verdict),
            "gap_sigma": d.result["gap"]["significance_sigma"],
            "unexplained_because": d.result.get("unexplained", {}).get("because"),
            "below_floor": d.result["floor_check"]["below_floor"]}


def summarise(rows: list[dict]) -> dict:
    """Confusion matrix, per-effect accuracy and ``top1_accuracy`` of the case rows."""
    confusion: dict[str, dict[str, int]] = {}
    for r in rows:
        line = confusion.setdefault(r["effect"], {})
        line[r["verdict"]] = line.get(r["verdict"], 0) + 1
    per_effect = {e: line.get(e, 0) / sum(line.values()) for e, line in confusion.items()}
    correct = sum(r["correct"] for r in rows)
    checked = [r["inertial"]["all_within_3sd"] for r in rows if r.get("inertial")]
    return {"cases": rows, "top1_accuracy": correct / len(rows) if rows else None,
            "correct": correct, "total": len(rows), "confusion": confusion,
            "accuracy_by_effect": per_effect,
            "inertial_within_3sd": {"checked": len(checked),
                                    "within": sum(c is True for c in checked),
                                    "unknown": sum(c is None for c in checked)}}
