"""The diagnosis: where the gap is, which effect explains it, how far it shrinks.

Protocol (the manual one, made mechanical):

1. The nominal simulator is started at every recorded state and advanced one
   sample with the recorded command; the miss, as a generalised force per
   joint in noise units, is the residual (:mod:`furuta_gap.model`).
2. Where: its excess over the sensor-noise floor, split by channel, regime
   and structure (:mod:`furuta_gap.where`).
3. Which: the data are cut into blocks of ``block_s``; every
   ``holdout_every``-th block is held out. Each candidate effect is fitted
   on the rest and scored on the held-out blocks: first by the fast force
   model, then the best ``verify`` by the simulator itself. An effect is
   accepted only if its held-out improvement is significant (at least
   ``min_sigma`` by :func:`significance`) and removes at least
   ``min_reduction`` of the held-out gap. Among accepted effects not
   significantly worse than the best (below 2 sigma),
   the one with the fewest parameters wins: a guard against fitting noise
   with freedom, so the nominal model's own data get ``none``.
4. Combinations: effects are added one at a time on top of the winner (or
   a pair of the leading singles replaces it) while each addition is
   significant and removes at least ``min_reduction`` of the gap that is
   left.
5. How far: the held-out gap before and after (one step, and the angles'
   open-loop prediction over ``horizon_s``).

The held-out gap is the weighted residual's sum of squares above its noise
floor (2 per interval: two channels of unit variance), and a reduction is
relative to it; a gap smaller than three standard deviations of the floor
counts as that size, so a reduction is never a ratio of two noise terms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Optional

import numpy as np

from .candidates import NONE
from .data import DELAY_HISTORY, Recording, usable_intervals
from .errors import GapError
from .fit import Fit
from .model import (Context, joint_forces, make_context, multi_step_error, noise_sigma,
                    one_step, window_starts)
from .search import EffectSearch, Scored, significance
from .stats import gap_share
from .where import channel_shares, excess, regimes, structure, velocity_curve

Progress = Callable[[str], None]

_MIN_PART = 100
#: The plant table's limit on h / substeps, s.
_MAX_SIMULATED_STEP_S = 0.005


@dataclass(frozen=True)
class Options:
    """Settings of the diagnosis (see the module docstring)."""

    block_s: float = 1.0
    holdout_every: int = 3
    verify: int = 3
    min_sigma: float = 5.0
    min_reduction: float = 0.2
    max_effects: int = 3
    pair_leaders: int = 5
    horizon_s: float = 0.2


@dataclass
class Diagnosis:
    """Everything the diagnosis found; ``result`` is the JSON-ready summary."""

    result: dict
    augmented: Optional[dict]          # plant values with the verdict's effects, or None
    ctx: Context = field(repr=False)
    residual: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)
    change: Optional[np.ndarray] = field(repr=False, default=None)
    residual_after: Optional[np.ndarray] = field(repr=False, default=None)
    test: Optional[np.ndarray] = field(repr=False, default=None)


def _quiet(_: str) -> None:
    pass


def diagnose(rec: Recording, nominal: Mapping, *, options: Options = Options(),
             mode_names: Mapping[int, str] = {}, progress: Progress = _quiet) -> Diagnosis:
    """Diagnose ``rec`` against the plant parameter values ``nominal``.

    Raises
    ------
    GapError
        When the recording is too short or has too few usable intervals.
    """
    iv = usable_intervals(rec, max(DELAY_HISTORY, int(nominal["actuator.delay_samples"])))
    nominal = at_period(nominal, iv.h)
    ctx = make_context(iv, nominal)
    progress(f"gap: one-step residual of the nominal model over {iv.n} intervals")
    residual = one_step(nominal, ctx)
    weight = 1.0 / noise_sigma(nominal, ctx)
    test = _held_out(rec.t[ctx.k], options)
    train = ~test
    if test.sum() < _MIN_PART or train.sum() < _MIN_PART:
        raise GapError(f"{iv.n} usable intervals are too few to hold out blocks of "
                       f"{options.block_s} s")
    ex = excess(residual, weight)
    search = EffectSearch(nominal, ctx, residual, weight, test, progress)
    z_nom = search.nominal_weighted
    s_nom_total = float(np.sum(z_nom ** 2))
    n_test = int(test.sum())
    floor_sd = math.sqrt(4.0 * n_test)
    gap = s_nom_total - 2.0 * n_test

    ranked = search.singles()
    verified = {s.fit.name: search.sim_score(s.fit) for s in ranked[:options.verify]
                if s.total < s_nom_total}
    chosen = search.choose_single(list(verified.values()), options.min_sigma,
                                  options.min_reduction)
    if chosen is not None:
        chosen = search.grow(chosen, [s.fit for s in ranked[:options.pair_leaders]],
                             max_effects=options.max_effects, verify=options.verify,
                             min_sigma=options.min_sigma, min_reduction=options.min_reduction)
    singles = {s.fit.name: s for s in ranked}

    verdict = chosen.fit.name if chosen else NONE
    effects = _effect_rows(chosen, singles, verified, z_nom, nominal)
    result = {
        "verdict": verdict,
        "channels": channel_shares(ex),
        "effects": effects,
        "gap": {"heldout_intervals": n_test, "heldout_excess": gap,
                "heldout_floor": 2.0 * n_test, "significance_sigma": gap / floor_sd,
                "excess_per_sample": gap / n_test},
        "regimes": regimes(ex, residual, ctx, mode_names),
        "structure": structure(residual, weight, ctx),
        "velocity_curve": velocity_curve(residual, ctx),
        "data": {**iv.counts, "sample_period_s": iv.h, **rec.facts,
                 "train_intervals": int(train.sum()), "block_s": options.block_s,
                 "holdout_every": options.holdout_every},
        "options": options.__dict__,
    }
    horizon = max(1, int(round(options.horizon_s / iv.h)))
    starts = window_starts(ctx, np.flatnonzero(test), horizon)
    diagnosis = Diagnosis(result, None, ctx, residual, weight, test=test)
    if starts.size:
        progress(f"gap: {horizon}-step predictions from {starts.size} held-out starts")
        result["multi_step"] = _multi_step(nominal, chosen, ctx, starts, horizon, iv.h)
    if chosen:
        diagnosis.augmented = chosen.fit.values
        diagnosis.change = joint_forces(chosen.fit.values, ctx) - joint_forces(nominal, ctx)
        result["one_step"] = {
            "heldout_reduction": EffectSearch.reduction(chosen, z_nom),
            "rms_before": _rms(residual[test]),
            "rms_after": _rms(chosen.weighted / weight[test])}
        result["velocity_curve"] = velocity_curve(residual, ctx, change=diagnosis.change)
    return diagnosis


def at_period(values: Mapping, h: float) -> dict:
    """The plant ``values`` at the recording's sample period ``h`` s.

    A delay in whole samples and the augmented plant file then mean the
    recording's samples; the substeps grow if the period needs more.
    """
    out = dict(values)
    out["sample_period_s"] = h
    out["substeps"] = max(int(values["substeps"]), math.ceil(h / _MAX_SIMULATED_STEP_S - 1e-9))
    return out


def _held_out(stamps: np.ndarray, options: Options) -> np.ndarray:
    block = np.floor((stamps - stamps[0]) / options.block_s).astype(int)
    return block % options.holdout_every == options.holdout_every - 1


def _rms(residual: np.ndarray) -> list[float]:
    return np.sqrt(np.mean(residual ** 2, axis=0)).tolist()


def _parameters(f: Fit, nominal: Mapping) -> dict:
    out = dict(f.parameters)
    if "actuator.delay_samples" in out:
        out["delay_s"] = out["actuator.delay_samples"] * float(nominal["sample_period_s"])
    return out


def _effect_rows(chosen: Optional[Scored], singles: Mapping[str, Scored],
                 verified: Mapping[str, Scored], z_nom: np.ndarray,
                 nominal: Mapping) -> list[dict]:
    """The contract's ``effects``: the verdict first, then every candidate by its score."""

    def row(s: Scored) -> dict:
        return {"name": s.fit.name,
                "parameters": _parameters(s.fit, nominal),
                "uncertainty": dict(s.fit.std),
                "nominal": {k: nominal[k] for k in s.fit.parameters},
                "heldout_reduction": EffectSearch.reduction(s, z_nom),
                "significance_sigma": significance(z_nom, s.weighted),
                "scored_by": s.by,
                "accepted": chosen is not None and s.fit.name == chosen.fit.name}

    best = {name: verified.get(name, s) for name, s in singles.items()}
    rows = sorted((row(s) for s in best.values()), key=lambda r: -r["heldout_reduction"])
    if chosen is not None:
        rows = [row(chosen)] + [r for r in rows if r["name"] != chosen.fit.name]
    return rows


def _multi_step(nominal: Mapping, chosen: Optional[Scored], ctx: Context, starts: np.ndarray,
                horizon: int, h: float) -> dict:
    before = multi_step_error(nominal, ctx, starts, horizon)
    out = {"horizon_s": horizon * h, "windows": int(starts.size),
           "rms_before": np.sqrt(np.mean(before ** 2, axis=(0, 1))).tolist()}
    if chosen is not None:
        after = multi_step_error(chosen.fit.values, ctx, starts, horizon)
        out["rms_after"] = np.sqrt(np.mean(after ** 2, axis=(0, 1))).tolist()
        mse_b, mse_a = float(np.mean(before ** 2)), float(np.mean(after ** 2))
        out["reduction"] = 1.0 - mse_a / mse_b if mse_b > 0 else 0.0
    return out




def gap_reduction(rec: Recording, nominal: Mapping, values: Mapping) -> float:
    """Share of the whole recording's gap (above the noise floor) that ``values`` removes.

    For scoring a model found on another run: every usable interval of
    ``rec`` is held out from that fit.
    """
    iv = usable_intervals(rec, max(DELAY_HISTORY, int(nominal["actuator.delay_samples"]),
                                   int(values["actuator.delay_samples"])))
    nominal, values = at_period(nominal, iv.h), at_period(values, iv.h)
    ctx = make_context(iv, nominal)
    weight = 1.0 / noise_sigma(nominal, ctx)
    before = float(np.sum((one_step(nominal, ctx) * weight) ** 2))
    after = float(np.sum((one_step(values, ctx) * weight) ** 2))
    return gap_share(before, after, iv.n)
