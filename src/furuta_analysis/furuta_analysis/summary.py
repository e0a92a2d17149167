"""Summaries of a run's signals: catch, phases, estimate, step, sweep (no rclpy)."""
from __future__ import annotations

from typing import Optional

import numpy as np

from furuta_common import topics
from furuta_friction.models import FRICTION_MODELS
from furuta_sim.plant_params import effects_from_values

from .metrics import (catch_time, friction_curve, limit_cycle, phase_metrics, settle_time,
                      step_metrics, value_at)
from .signals import RunSignals

FRICTION_MODELS_LIST = list(FRICTION_MODELS)

#: The share of a phase's samples that must have a true state for the
#: phase's true-state figures to be given.
TRUE_COVERAGE = 0.95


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
        window = (signals.t >= p.start_s) & (signals.t < p.end_s)
        row.update(limit_cycle(signals.t[window], phi_rel[window]))
        if plant_values is not None:
            row.update(_true_phase_metrics(signals, p, window))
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


def _true_phase_metrics(signals: RunSignals, phase, window: np.ndarray) -> dict:
    """The phase's arm and pendulum figures from the simulator's true state.

    The true state is matched to the measured samples by stamp; a recorder
    that joined the true-state topic a moment after the state topic (discovery
    is per topic) misses its first few. The figures come from the samples that
    have a truth, ``samples_true`` says how many, and they are left out when
    fewer than :data:`TRUE_COVERAGE` of the phase's samples have one.
    """
    has_truth = np.isfinite(signals.true).all(axis=1)
    covered = int((window & has_truth).sum())
    if not window.any() or covered < TRUE_COVERAGE * window.sum():
        return {"samples_true": covered}
    true = phase_metrics(phase.name, signals.t[has_truth],
                         signals.true[has_truth, 2] - signals.phi_offset[has_truth],
                         signals.true[has_truth, 0], signals.reference[has_truth],
                         phase.start_s, phase.end_s)
    return {"samples_true": covered,
            **{f"{k}_true": true[k] for k in ("phi_rms", "phi_p2p", "phi_mean_error",
                                              "theta_rms")}}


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
