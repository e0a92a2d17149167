"""The diagnosis: where the gap is, which effect explains it, how far it shrinks.

Protocol (the manual one, made mechanical):

1. What the sensors are: whether the recorded velocities are measurements
   of their own or made from the angles (or absent), and whether the angles
   sit on an encoder's grid (:mod:`furuta_gap.sensing`; ``velocity``
   overrides). That picks the residual (:mod:`furuta_gap.context`).
2. The nominal simulator is started at the recorded states and advanced
   one sample with the recorded command; the miss, as a generalised force
   per joint, is the residual (:mod:`furuta_gap.model`). Its noise floor is
   measured from the residual's finest time scale (:mod:`furuta_gap.floor`),
   not taken from the nominal file: the residual is then in noise units.
3. Where: its excess over the floor, split by channel, regime and structure
   (:mod:`furuta_gap.where`).
4. Whether: for any verdict but ``none`` the held-out gap (below) must be
   significant (``min_gap_sigma``), or an eligible effect's held-out
   improvement must be (a test of the gap in that effect's direction).
   The floor must be noise alone: a simulator-scored single that gains
   significantly and leaves more than ``floor_slack_sigma`` sd less than
   the floor shows that it is not (what an effect does at the finest time
   scale was measured as noise). Where that error is material, more than
   ``1 - min_explained`` of the gap corrected by it, no share of the gap
   can be trusted, so the verdict is ``unexplained``, with the singles that
   went below the floor (``floor_check``).
5. Which: the rows are cut into blocks of ``block_s`` (``furuta gap
   --block``); every ``holdout_every``-th block is held out, and both parts
   need ``_MIN_PART`` rows (a recording too short for its blocks is refused
   with the largest block that works, :func:`largest_block`). Each
   candidate effect is fitted on the rest and scored on the held-out
   blocks: first by the fast force model, then the best ``verify`` by the
   simulator itself. An effect is eligible only if its held-out improvement
   is significant (at least ``min_sigma`` by :func:`significance`), it
   removes at least ``min_reduction`` of the held-out gap, no parameter sits
   on its range's bound, and it does not worsen the open-loop prediction of
   the angles over ``horizon_s``. Eligible effects not significantly worse
   than the best (below ``tie_sigma``) are tied: of a tie between effects
   with as many parameters the verdict is ``ambiguous:a|b`` (best first)
   with the experiment that would separate them; an effect tied with a
   simpler one gives way to it (and is listed as tied).
6. Combinations: effects are added one at a time on top of the winner (or
   a pair of the leading singles replaces it) while each addition is
   significant, removes at least ``min_reduction`` of the gap that is left
   and (``angles`` residual) ``min_total_share`` of the nominal model's:
   there the simulator starts at a velocity estimated from the angles, so
   a dry friction's direction near rest is not quite the truth's, and where
   the gap is thousands of sigma that residue is significant too. A broad
   family such as ``rigid_body``, which moves every force, is a verdict or
   an addition only with a gain above what it makes of noise alone and a
   material change of an inertia (:mod:`furuta_gap.broad`).
7. A significant gap that no effect explains is ``unexplained``, with where
   it lies; so is one that the best model (single or combined) explains
   less than ``min_explained`` of: a partial match is not a name. Where
   the combination grown on a single is refused for its predictions, the
   single is a name only if it holds ``min_explained`` of what the library
   sees (its gain squared against the combination's gain over it squared:
   a slow experiment's residual is too coloured for the totals to tell).
8. How far: the held-out gap before and after (one step, and the angles'
   open-loop prediction over ``horizon_s``).

The held-out gap is the weighted residual's sum of squares above its floor
(2 per row: two channels of unit variance), and a reduction is relative to
it; a gap smaller than three standard deviations of the floor counts as that
size, so a reduction is never a ratio of two noise terms, and a gap that is
not significant gets no reduction at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Optional, Protocol

import numpy as np

from . import broad
from .candidates import AMBIGUOUS, NONE, RIGID_BODY, UNEXPLAINED
from .context import ANGLES, VELOCITY, Context, make_context, smoothing_span, stuck_threshold
from .data import DELAY_HISTORY, Recording, usable_intervals
from .errors import GapError
from .experiments import separating_experiment
from .fit import Fit, at_bound
from .floor import Floor, angle_noise_guess, measure_floor, pipeline_gain
from .model import joint_forces, multi_step_error, one_step, unit_residual, window_starts
from .rigid_body import debiased
from .search import Choice, EffectSearch, Scored, significance
from .sensor_pipelines import pipeline_like
from .sensing_choice import residual_for, sensor_report
from .stats import floor_sd, gap_share, variance_inflation
from .where import channel_shares, excess, regimes, structure, velocity_curve

Progress = Callable[[str], None]


class NullRecorder(Protocol):
    """Plant values -> a recording of the same experiment, in the same closed loop,
    on a plant with those values.

    The null of a broad family's lead (:func:`broad_lead`,
    :func:`furuta_gap.broad.null_outcome`), with the recorder's own sensors;
    and, with ``sensors`` (the diagnosis's sensor report), the rerun that
    measures a ``rigid_body`` fit's own bias (:func:`rerun_bias`), through
    sensors like the recording's.
    """

    def __call__(self, values: Mapping, *, sensors: Optional[Mapping] = None) -> Recording:
        ...


#: Fewest rows in the held-out part and in the training part.
_MIN_PART = 100
#: Fewest samples in a block: more than the longest input delay the search
#: considers (``DELAY_HISTORY``), so a held-out block is not mostly the
#: delayed echo of the training block before it.
MIN_BLOCK_SAMPLES = 10
#: An effect that makes the open-loop prediction's mean square this much
#: larger (and significantly so) is not accepted.
_WORSE_SHARE = 0.1
#: The plant table's limit on h / substeps, s.
_MAX_SIMULATED_STEP_S = 0.005


@dataclass(frozen=True)
class Options:
    """Settings of the diagnosis (see the module docstring).

    ``velocity`` says what the recorded velocities are instead of detecting
    it: ``independent`` (measured on their own), ``filtered_difference``,
    ``lagged_estimate`` or ``absent`` (the last three use the angles only).
    ``segment_s`` is the longest segment of the angles residual, s.
    """

    block_s: float = 1.0
    holdout_every: int = 3
    verify: int = 3
    min_sigma: float = 5.0
    min_gap_sigma: float = 5.0
    min_reduction: float = 0.2
    min_total_share: float = 0.05
    min_explained: float = 0.8
    tie_sigma: float = 2.0
    #: A broad family (rigid_body) must beat a simpler effect by this much: on a
    #: nominal truth plant in closed loop it gains 7.7 sigma on the noise alone.
    broad_tie_sigma: float = 10.0
    #: The held-out gain a broad family needs, and the smallest change of a,
    #: b, c or d it must make to be a cause (:mod:`furuta_gap.broad`).
    broad_min_sigma: float = 10.0
    min_inertial_change: float = 0.03
    #: A simulator-scored single that leaves this many sd less than the floor
    #: shows the floor is not noise alone (step 4 of the module docstring).
    floor_slack_sigma: float = 3.0
    max_effects: int = 3
    pair_leaders: int = 5
    horizon_s: float = 0.2
    segment_s: float = 0.2
    velocity: Optional[str] = None


@dataclass
class Diagnosis:
    """Everything the diagnosis found; ``result`` is the JSON-ready summary."""

    result: dict
    augmented: Optional[dict]          # the verdict's plant (rigid_body debiased) or None
    ctx: Context = field(repr=False)
    residual: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)
    floor: Optional[Floor] = field(repr=False, default=None)
    change: Optional[np.ndarray] = field(repr=False, default=None)
    residual_after: Optional[np.ndarray] = field(repr=False, default=None)
    test: Optional[np.ndarray] = field(repr=False, default=None)


def _quiet(_: str) -> None:
    pass


@dataclass(frozen=True)
class Prepared:
    """A recording ready for scoring: its rows, nominal residual and measured floor."""

    ctx: Context
    nominal: dict
    residual: np.ndarray
    weight: np.ndarray
    floor: Floor
    sensors: dict


def prepare(rec: Recording, nominal: Mapping, *, options: Options = Options(),
            extra_delay: int = 0, block_check: bool = True,
            rows_check: Optional[Callable[[Context], None]] = None) -> Prepared:
    """Sensors, rows, the nominal residual and its floor measured from the data.

    Raises
    ------
    GapError
        Too few usable intervals or rows, an unknown ``options.velocity``,
        or (``block_check``) a block length under ``MIN_BLOCK_SAMPLES`` samples.
    """
    sensors = sensor_report(rec, options.velocity)
    residual_kind = residual_for(sensors)
    history = max(DELAY_HISTORY, int(nominal["actuator.delay_samples"]), extra_delay)
    iv = usable_intervals(rec, history, velocities=residual_kind == VELOCITY)
    if block_check:
        check_block(options.block_s, iv.h)
    nominal = at_period(nominal, iv.h)
    steps = sensors.get("quantisation_step")
    span = 1
    if residual_kind == ANGLES:
        span = smoothing_span(iv.h, angle_noise_guess(rec, iv.h, steps))

    def context(stuck_below=None) -> Context:
        return make_context(iv, nominal, residual_kind, span=span, segment_s=options.segment_s,
                            cut_every_s=options.block_s, stuck_below=stuck_below)

    ctx = context()
    if rows_check is not None:
        rows_check(ctx)         # a refusal before the work
    accel = unit_residual(nominal, ctx)
    floor = measure_floor(accel, ctx, quantisation_step=steps)
    # The stuck threshold from the measured floor (the residual does not depend on it).
    ctx = context(stuck_threshold(residual_kind, iv.h, floor.sensor_sigma, span))
    residual = ctx.rows_from_accel(accel)
    floor = replace(floor, gain=pipeline_gain(floor, nominal, ctx, residual, span))
    weight = 1.0 / floor.sigma(ctx)
    sensors = {**sensors, "quantisation_step": [float(v) for v in steps],
               "residual": residual_kind, "floor": floor.as_dict(),
               "velocity_span_intervals": span if residual_kind == ANGLES else None}
    return Prepared(ctx, nominal, residual, weight, floor, sensors)


def remeasure_floor(prep: Prepared, values: Mapping) -> Floor:
    """The floor of ``prep`` or, per joint where lower, the one measured on ``values``' residual."""
    other = measure_floor(unit_residual(at_period(values, prep.ctx.intervals.h), prep.ctx),
                          prep.ctx, quantisation_step=prep.sensors.get("quantisation_step"))
    lower = prep.floor.lower(other)
    return prep.floor if np.array_equal(lower.sensor_sigma, prep.floor.sensor_sigma) else lower


def diagnose(rec: Recording, nominal: Mapping, *, options: Options = Options(),
             mode_names: Mapping[int, str] = {}, progress: Progress = _quiet,
             null: Optional[NullRecorder] = None, null_unavailable: str = "") -> Diagnosis:
    """Diagnose ``rec`` against the plant parameter values ``nominal``.

    ``null`` records the recording's experiment on another plant. A broad
    family's gain must then beat its gain on a recording of the nominal
    itself (the noise alone), and a ratio of two inertias counts as a change
    (:func:`furuta_gap.broad.refusal`). When it leads a simpler effect by
    more than the ordinary tie but less than ``broad_tie_sigma``, the
    simpler effect's fitted plant is recorded and the lead measured there
    too; the lead on the recording is judged against that one. Result key
    ``broad_null``: ``nominal_gain_sigma`` (family -> its gain on the
    nominal's run), and for the tie ``lead_sigma``, ``null_lead_sigma`` and
    ``outcome``. Without ``null`` the constants decide, and the tie's
    ``skipped`` says so, with ``null_unavailable`` (why there is no null,
    e.g. a log that holds no scenario) where given.

    Raises
    ------
    GapError
        When the recording is too short or has too few usable intervals, the
        block length is under ``MIN_BLOCK_SAMPLES`` samples, or the blocks
        leave too few held-out or training rows (the message names the
        largest block length that works).
    """
    def split_or_refuse(ctx: Context) -> None:
        iv = ctx.intervals
        stamps = rec.t[ctx.k]
        if _parts_ok(held_out(stamps, options.block_s, options.holdout_every)):
            return
        best = largest_block(stamps, iv.h, options.holdout_every)
        raise GapError(
            f"{iv.n} usable intervals ({iv.n * iv.h:.3g} s) are too few to hold out "
            f"blocks of {_seconds(options.block_s)} s: " + (
                f"the largest block that works is {_seconds(best)} s (--block {_seconds(best)})"
                if best is not None else
                f"no block of {MIN_BLOCK_SAMPLES} samples or more holds out {_MIN_PART} rows "
                f"and keeps {_MIN_PART} to fit on"))

    prep = prepare(rec, nominal, options=options, rows_check=split_or_refuse)
    ctx, nominal, residual, weight = prep.ctx, prep.nominal, prep.residual, prep.weight
    iv = ctx.intervals
    test = held_out(rec.t[ctx.k], options.block_s, options.holdout_every)
    train = ~test
    progress(f"gap: {ctx.m} rows of the {ctx.residual} residual over {iv.n} intervals")
    search = EffectSearch(nominal, ctx, residual, weight, test, progress)
    ranked = search.singles()
    verified = {s.fit.name: _verify(search, s) for s in ranked[:options.verify]
                if s.total < float(np.sum(search.nominal_weighted ** 2))}
    if verified:
        best = min(verified.values(), key=lambda s: s.total)
        progress(f"gap: the floor measured again on {best.fit.name}'s residual")
        floor = remeasure_floor(prep, best.fit.values)
        if floor is not prep.floor:
            weight = 1.0 / floor.sigma(ctx)
            prep = replace(prep, weight=weight, floor=floor,
                           sensors={**prep.sensors, "floor": floor.as_dict()})
            names = list(verified)
            both = search.reweight(weight, list(verified.values()) + ranked)
            verified = dict(zip(names, both[:len(names)]))
            ranked = both[len(names):]
    ex = excess(residual, weight)
    z_nom = search.nominal_weighted
    s_nom_total = float(np.sum(z_nom ** 2))
    n_test = int(test.sum())
    # The floor's sum of squares varies more when the noise is coloured (an
    # encoder moving slowly): count the squares' own autocorrelation in.
    inflation = float(np.mean([variance_inflation(z_nom[:, c] ** 2) for c in range(2)]))
    sd = floor_sd(n_test, ctx.square_variance) * math.sqrt(inflation)
    gap = s_nom_total - 2.0 * n_test
    gap_sigma = gap / sd
    significant = gap_sigma >= options.min_gap_sigma

    horizon = max(1, int(round(options.horizon_s / iv.h)))
    starts = window_starts(ctx, np.flatnonzero(test), horizon)
    predictions = _Predictions(nominal, ctx, starts, horizon)

    notes: dict[str, list[str]] = {}
    choice = None
    chosen = None
    broad_null = None
    eligible = []

    null_gain: dict[str, float] = {}

    def broad_check(s: Scored, sigma: float) -> Optional[str]:
        """Why ``s``, a fit with a broad family in it, is no evidence (None: it is, or has none)."""
        broad_ones = tuple(c for c in s.fit.candidates if c.broad)
        if not broad_ones:
            return None
        null_sigma = None
        if null is not None and sigma >= options.broad_min_sigma:
            name = "+".join(c.name for c in broad_ones)
            if name not in null_gain:
                progress(f"gap: recording the null of {name} (the experiment again on the "
                         "nominal)")
                null_gain[name] = broad_lead(null(nominal), nominal, broad_ones, (),
                                             options=options)
            null_sigma = null_gain[name]
        report = (search.inertial(s.fit) if any(c.name == RIGID_BODY for c in s.fit.candidates)
                  else None)
        return broad.refusal(sigma, report, min_sigma=options.broad_min_sigma,
                             min_change=options.min_inertial_change, null_sigma=null_sigma)

    for s in sorted(verified.values(), key=lambda s: s.total):
        why = _ineligible(s, z_nom, predictions, options, search, broad_check)
        if why:
            notes.setdefault(s.fit.name, []).append(why)
        else:
            eligible.append(s)
    # A candidate's held-out improvement is a test of the gap in its own
    # direction, far more sensitive than the excess of all the squares.
    significant = significant or bool(eligible)
    grown = None
    partial_why = ""
    if significant:
        choice = search.choose_single(eligible, options.tie_sigma, options.broad_tie_sigma)
        if choice is not None and not choice.ambiguous:
            choice, broad_null = null_tie(choice, eligible, nominal, options, null, progress,
                                          null_unavailable)
        if choice is not None and choice.ambiguous:
            chosen = choice.best
        elif choice is not None:
            chosen = grown = search.grow(
                choice.best, [s.fit for s in ranked[:options.pair_leaders]],
                max_effects=options.max_effects, verify=options.verify,
                min_sigma=options.min_sigma, min_reduction=options.min_reduction,
                min_total_share=options.min_total_share,
                every_addition=ctx.residual == ANGLES, broad_check=broad_check)
            if len(chosen.fit.candidates) > 1 and predictions.worse(chosen.fit.values):
                notes.setdefault(chosen.fit.name, []).append(
                    "worsens the open-loop prediction of the angles")
                chosen = choice.best
                refused_share = _share_of_seen(z_nom, chosen, grown)
                if refused_share < options.min_explained:
                    partial_why = (
                        f"explains {100 * refused_share:.0f} % of what the library sees (a "
                        f"verdict needs {100 * options.min_explained:.0f} %); the rest only "
                        f"{grown.fit.name} removes, and it worsens the open-loop prediction")
    # Singles only: the floor was measured again on the best single's residual,
    # and a combination takes away what that single left at the finest time
    # scale (viscous_arm+input_delay leaves 9.6 sd less than the floor of
    # input_delay's residual); a floor measured on the combination is lower.
    floor_check = check_floor(verified, z_nom, n_test, sd, gap_sigma, options)
    for name in floor_check["below_floor"]:
        notes.setdefault(name, []).append(
            f"leaves {-floor_check['left_sigma'][name]:.1f} sigma less than the floor: the "
            "floor is not noise alone")
    if floor_check["below_floor"]:
        significant, chosen = True, None
    singles = {s.fit.name: s for s in ranked}

    partial = None
    if chosen is not None and partial_why:
        partial, chosen = chosen, None
        notes.setdefault(partial.fit.name, []).append(partial_why)
    elif chosen is not None and EffectSearch.reduction(
            chosen, z_nom, ctx.square_variance) < options.min_explained:
        partial, chosen = chosen, None
        notes.setdefault(partial.fit.name, []).append(
            f"explains only {100 * EffectSearch.reduction(partial, z_nom, ctx.square_variance):.0f}"
            f" % of the held-out gap (a verdict needs {100 * options.min_explained:.0f} %)")
    if not significant:
        verdict = NONE
    elif choice is None or partial is not None or floor_check["below_floor"]:
        verdict = UNEXPLAINED
    elif choice.ambiguous:
        verdict = AMBIGUOUS + "|".join(s.fit.name for s in choice.tied)
    else:
        verdict = chosen.fit.name
    effects = _effect_rows(chosen if verdict not in (NONE, UNEXPLAINED) else None,
                           singles, verified, z_nom, nominal, significant, notes,
                           ctx.square_variance, search)
    result = {
        "verdict": verdict,
        "channels": channel_shares(ex),
        "effects": effects,
        "gap": {"heldout_intervals": n_test, "heldout_rows": n_test,
                "heldout_excess": gap, "heldout_floor": 2.0 * n_test,
                "significance_sigma": gap_sigma, "significant": bool(significant),
                "variance_inflation": inflation,
                "below_floor": bool(gap < 0.0), "excess_per_sample": gap / n_test},
        "floor_check": floor_check,
        "regimes": regimes(ex, residual, ctx, mode_names),
        "structure": structure(residual, weight, ctx),
        "velocity_curve": velocity_curve(residual, ctx),
        "data": {**iv.counts, "sample_period_s": iv.h, **rec.facts,
                 "rows": ctx.m, "train_rows": int(train.sum()),
                 "train_intervals": int(train.sum()), "block_s": options.block_s,
                 "holdout_every": options.holdout_every,
                 "velocity": prep.sensors},
        "options": options.__dict__,
    }
    if choice is not None and (choice.ambiguous or choice.tied[1:]):
        names = [s.fit.name for s in choice.tied]
        result["tie"] = {"effects": names, "ambiguous": choice.ambiguous,
                         "experiment": separating_experiment(names)}
    if broad_null is not None or null_gain:
        result["broad_null"] = {**(broad_null or {}),
                                **({"nominal_gain_sigma": null_gain} if null_gain else {})}
    if verdict == UNEXPLAINED:
        result["unexplained"] = {**_where_it_lies(result),
                                 "because": _why_unexplained(floor_check, partial, notes)}
    result["data"]["velocity"] = prep.sensors
    if chosen is not None and RIGID_BODY in verdict.split("+"):
        effects[0][RIGID_BODY] = _bias_checked(effects[0][RIGID_BODY], chosen.fit, nominal,
                                               prep.sensors, null, null_unavailable,
                                               options, progress)
    diagnosis = Diagnosis(result, None, ctx, residual, weight, prep.floor, test=test)
    if starts.size:
        progress(f"gap: {horizon}-step predictions from {starts.size} held-out starts")
        result["multi_step"] = predictions.summary(chosen.fit.values if chosen else None)
    if chosen is not None:
        # The verdict's plant, with its inertias debiased where a rerun measured the bias.
        checked = effects[0].get(RIGID_BODY) or {}
        diagnosis.augmented = {**chosen.fit.values,
                               **(checked["corrected"] if "bias" in checked else {})}
        diagnosis.change = joint_forces(diagnosis.augmented, ctx) - joint_forces(nominal, ctx)
        left = chosen.total - 2.0 * n_test
        result["gap"]["left_sigma"] = left / sd
        result["gap"]["left_per_sample"] = left / n_test
        result["one_step"] = {
            "heldout_reduction": EffectSearch.reduction(chosen, z_nom, ctx.square_variance),
            "rms_before": _rms(residual[test]),
            "rms_after": _rms(chosen.weighted / weight[test])}
        result["velocity_curve"] = velocity_curve(residual, ctx, change=diagnosis.change)
    return diagnosis


class _Predictions:
    """Open-loop predictions of the angles from held-out starts, the nominal's computed once."""

    def __init__(self, nominal: Mapping, ctx: Context, starts: np.ndarray, horizon: int) -> None:
        self.ctx, self.starts, self.horizon = ctx, starts, horizon
        self.before = (multi_step_error(nominal, ctx, starts, horizon) if starts.size
                       else np.zeros((0, horizon, 2)))
        # By identity, with the values kept alive so that no id is reused.
        self._cache: dict[int, tuple[Mapping, np.ndarray]] = {}

    def error(self, values: Mapping) -> np.ndarray:
        key = id(values)
        if key not in self._cache:
            self._cache[key] = (values, multi_step_error(values, self.ctx, self.starts,
                                                         self.horizon))
        return self._cache[key][1]

    def worse(self, values: Mapping) -> bool:
        """The plant ``values`` predicts the angles clearly worse than the nominal.

        Clearly: the mean square over the windows grows by more than
        ``_WORSE_SHARE`` and the windows' paired differences say so at two
        standard errors (the open-loop pendulum magnifies start errors, so a
        few windows decide a raw comparison).
        """
        if self.starts.size < 2:
            return False
        after = np.mean(self.error(values) ** 2, axis=(1, 2))
        before = np.mean(self.before ** 2, axis=(1, 2))
        diff = after - before
        se = float(np.std(diff, ddof=1)) / math.sqrt(diff.size)
        return (float(after.mean()) > (1.0 + _WORSE_SHARE) * float(before.mean())
                and float(diff.mean()) > 2.0 * se)

    def summary(self, values: Optional[Mapping]) -> dict:
        h = self.ctx.intervals.h
        before = self.before
        out = {"horizon_s": self.horizon * h, "windows": int(self.starts.size),
               "rms_before": np.sqrt(np.mean(before ** 2, axis=(0, 1))).tolist()}
        if values is not None:
            after = self.error(values)
            out["rms_after"] = np.sqrt(np.mean(after ** 2, axis=(0, 1))).tolist()
            mse_b, mse_a = float(np.mean(before ** 2)), float(np.mean(after ** 2))
            out["reduction"] = 1.0 - mse_a / mse_b if mse_b > 0 else 0.0
        return out


def _ineligible(s: Scored, z_nom: np.ndarray, predictions: _Predictions, options: Options,
                search: EffectSearch,
                broad_check: Callable[[Scored, float], Optional[str]]) -> Optional[str]:
    """Why ``s`` cannot be the verdict (None if it can)."""
    sigma = significance(z_nom, s.weighted)
    if sigma < options.min_sigma:
        return f"not significant ({sigma:.1f} sigma)"
    why = broad_check(s, sigma)
    if why:
        return why
    share = EffectSearch.reduction(s, z_nom, search.ctx_test.square_variance)
    if share < options.min_reduction:
        return f"removes only {100 * share:.0f} % of the held-out gap"
    bound = at_bound(s.fit)
    if bound:
        return "fitted onto its range's bound: " + ", ".join(bound)
    if predictions.worse(s.fit.values):
        return "worsens the open-loop prediction of the angles"
    return None


def _share_of_seen(z_nom: np.ndarray, single: Scored, grown: Scored) -> float:
    """The share of what the library sees that ``single`` removes, next to ``grown``.

    A matched-filter statistic squared is the sum of squares its direction
    removes, in noise units; this share holds where the gap's total is too
    coloured to measure (a slow experiment's residual): the single's gain
    squared over that plus the grown combination's gain over the single,
    squared.
    """
    first = max(significance(z_nom, single.weighted), 0.0) ** 2
    more = max(significance(single.weighted, grown.weighted), 0.0) ** 2
    return first / (first + more) if first + more > 0 else 1.0


def check_floor(verified: Mapping[str, Scored], z_nom: np.ndarray, n_test: int, sd: float,
                gap_sigma: float, options: Options) -> dict:
    """What each simulator-scored fit leaves above the floor, sd, and which go below it.

    Under the floor's own noise a fit leaves at least the floor less a few
    sd (the right verdicts of the validation left -0.6 sd at the lowest).
    A fit that leaves clearly less (``floor_slack_sigma``) by removing
    something (a significant gain, ``min_sigma``) shows that the floor holds
    signal. It is flagged where that error E matters: E more than ``1 -
    min_explained`` of the gap corrected by it (gap + E), enough to carry a
    share across the verdict's line. A floor 3.7 sd too high under a gap of
    5700 sigma (Coulomb friction with a mass off, encoders, on ``identify``)
    moves every share by 0.06 % and is not flagged. A floor that is merely
    too high for every model, the nominal too, is not flagged either:
    nothing was removed, and the gap is ``none``.

    Parameters
    ----------
    verified : mapping of str to Scored
        The simulator-scored singles, by name.
    z_nom : ndarray
        The nominal's held-out residual, noise units.
    n_test : int
        Held-out rows; the floor is ``2 n_test`` noise variances.
    sd : float
        Standard deviation of the held-out sum of squares under noise alone,
        noise variances.
    gap_sigma : float
        The held-out gap above the floor, in ``sd``.
    options : Options
        ``floor_slack_sigma``, ``min_sigma`` and ``min_explained``.

    Returns
    -------
    dict
        ``left_sigma`` (what each single leaves above the floor, sd),
        ``slack_sigma``, ``material_share`` and ``below_floor`` (the flagged
        singles, deepest first).
    """
    left = {name: (s.total - 2.0 * n_test) / sd for name, s in verified.items()}
    spare = 1.0 - options.min_explained
    below = [name for name, s in verified.items() if left[name] < -options.floor_slack_sigma
             and -left[name] > spare * (gap_sigma - left[name])
             and significance(z_nom, s.weighted) >= options.min_sigma]
    return {"left_sigma": left, "slack_sigma": options.floor_slack_sigma,
            "material_share": spare, "below_floor": sorted(below, key=left.get)}


def _why_unexplained(floor_check: dict, partial: Optional[Scored],
                     notes: Mapping[str, list]) -> str:
    """One line: why a significant gap gets no name."""
    if floor_check["below_floor"]:
        name = floor_check["below_floor"][0]
        return (f"the floor is not noise alone: {name} leaves "
                f"{-floor_check['left_sigma'][name]:.1f} sigma less than it, so the gap's "
                "size and any share of it are unknown")
    if partial is not None:
        return f"the best model, {partial.fit.name}, " + notes[partial.fit.name][-1]
    return "no effect of the library is eligible (see each effect's reason)"


def _where_it_lies(result: dict) -> dict:
    """The largest shares of the unexplained excess: channel and regimes."""
    out = {"channel": max(result["channels"], key=lambda c: c["share"])["name"]}
    for name, bins in result["regimes"].items():
        if bins:
            top = max(bins, key=lambda b: b["share"])
            out[name] = {"bin": top["bin"], "share": top["share"]}
    return out


def at_period(values: Mapping, h: float) -> dict:
    """The plant ``values`` at the recording's sample period ``h`` s.

    A delay in whole samples and the augmented plant file then mean the
    recording's samples; the substeps grow if the period needs more.
    """
    out = dict(values)
    out["sample_period_s"] = h
    out["substeps"] = max(int(values["substeps"]), math.ceil(h / _MAX_SIMULATED_STEP_S - 1e-9))
    return out


def held_out(stamps: np.ndarray, block_s: float, holdout_every: int,
             origin: Optional[float] = None) -> np.ndarray:
    """Which rows (by stamp, s) are held out: every ``holdout_every``-th block.

    Blocks start at ``origin`` (default: the first stamp), s.
    """
    start = float(stamps[0]) if origin is None else origin
    block = np.floor((stamps - start) / block_s).astype(int)
    return block % holdout_every == holdout_every - 1


def _parts_ok(test: np.ndarray) -> bool:
    """The held-out and the training part both have ``_MIN_PART`` intervals."""
    n_test = int(test.sum())
    return n_test >= _MIN_PART and test.size - n_test >= _MIN_PART


def _seconds(x: float) -> str:
    text = f"{x:.6g}"
    return text + ".0" if text.isdigit() else text


def _round_blocks(low: float, high: float) -> list[float]:
    """Block lengths of two significant digits (0.45, 1.2, 10) in [low, high], s, largest first."""
    if not high >= low > 0:
        return []
    exponents = range(math.floor(math.log10(low)) - 2, math.ceil(math.log10(high)) + 1)
    values = {float(f"{m}e{p}") for p in exponents for m in range(10, 100)}
    return sorted((v for v in values if low <= v <= high), reverse=True)


def min_block(h: float) -> float:
    """The shortest block length ``--block`` takes at sample period ``h``: the smallest round
    length of at least ``MIN_BLOCK_SAMPLES`` samples, s."""
    least = MIN_BLOCK_SAMPLES * h * (1 - 1e-9)
    return min(v for v in _round_blocks(least, 10 * least + 1) if v >= least)


def check_block(block_s: float, h: float) -> None:
    """Refuse a block length that is not positive or shorter than ``MIN_BLOCK_SAMPLES`` samples.

    Raises
    ------
    GapError
        With the shortest length that is accepted.
    """
    if not (math.isfinite(block_s) and block_s > 0):
        raise GapError(f"block length {block_s} s: not a positive number of seconds")
    if block_s < MIN_BLOCK_SAMPLES * h * (1 - 1e-9):
        least = min_block(h)
        raise GapError(f"blocks of {_seconds(block_s)} s are {block_s / h:.3g} samples at "
                       f"{_seconds(h * 1e3)} ms; a block needs at least {MIN_BLOCK_SAMPLES} "
                       f"samples ({_seconds(least)} s: --block {_seconds(least)})")


def largest_block(stamps: np.ndarray, h: float, holdout_every: int = 3) -> Optional[float]:
    """The largest round block length (two significant digits) the diagnosis accepts, s.

    By the diagnosis' own rule on the usable intervals' start ``stamps``: at
    least ``MIN_BLOCK_SAMPLES`` samples of period ``h``, and both the held-out
    blocks (every ``holdout_every``-th) and the rest hold ``_MIN_PART``
    intervals. None if no such length exists. A held-out block must start
    before the last stamp, which bounds the search.
    """
    span = float(stamps[-1] - stamps[0]) if stamps.size else 0.0
    for block_s in _round_blocks(min_block(h), span / max(holdout_every - 1, 1)):
        if _parts_ok(held_out(stamps, block_s, holdout_every)):
            return block_s
    return None


def null_tie(choice: Choice, eligible: list[Scored], nominal: Mapping, options: Options,
             null: Optional[NullRecorder], progress: Progress,
             null_unavailable: str = "") -> tuple[Choice, Optional[dict]]:
    """``choice`` judged again where only the broad tie made the simpler effect win.

    Returns the choice and what decided it (None where the broad tie did
    not): the lead, the null's lead and the outcome, or without ``null``
    that the constant ``broad_tie_sigma`` decided.
    """
    top = min(eligible, key=lambda s: s.total)
    if choice.best is top or not any(c.broad for c in top.fit.candidates):
        return choice, None
    simpler = choice.best
    lead = significance(simpler.weighted, top.weighted)
    if lead < options.tie_sigma:
        return choice, None
    report = {"broad": top.fit.name, "simpler": simpler.fit.name, "lead_sigma": lead}
    if null is None:
        return choice, {**report, "outcome": broad.SIMPLER, "skipped": (
            f"no re-run of the experiment: the constant broad_tie_sigma "
            f"({options.broad_tie_sigma:g} sigma) decided"
            + (f" ({null_unavailable})" if null_unavailable else ""))}
    progress(f"gap: {top.fit.name} leads {simpler.fit.name} by {lead:.1f} sigma; recording "
             f"the null (the experiment again on {simpler.fit.name}'s fitted plant)")
    null_lead = broad_lead(null(simpler.fit.values), nominal, top.fit.candidates,
                           simpler.fit.candidates, options=options)
    outcome = broad.null_outcome(lead, null_lead, tie_sigma=options.tie_sigma)
    report.update(null_lead_sigma=null_lead, outcome=outcome, margin_sigma=broad.NULL_MARGIN,
                  noise_sigma=broad.NULL_NOISE)
    if outcome == broad.BROAD:
        return EffectSearch.choose_single(eligible, options.tie_sigma), report
    if outcome == broad.UNDECIDED:
        return Choice(simpler, (simpler, top), True), report
    return choice, report


def broad_lead(rec: Recording, nominal: Mapping, broad_candidates, simpler_candidates, *,
               options: Options = Options()) -> float:
    """How far a broad fit leads a simpler one (or, with none, the nominal) on ``rec``, sigma.

    Both are fitted as :func:`diagnose` fits them (force model, simulator,
    refined), on the floor measured again on the better one.
    """
    prep = prepare(rec, nominal, options=options)
    test = held_out(rec.t[prep.ctx.k], options.block_s, options.holdout_every)
    search = EffectSearch(prep.nominal, prep.ctx, prep.residual, prep.weight, test, _quiet)
    fits = [_verify(search, search.force_score(search.fit(list(c))))
            for c in (broad_candidates, simpler_candidates) if c]
    floor = remeasure_floor(prep, min(fits, key=lambda s: s.total).fit.values)
    if floor is not prep.floor:
        fits = search.reweight(1.0 / floor.sigma(prep.ctx), fits)
    before = fits[1].weighted if len(fits) > 1 else search.nominal_weighted
    return significance(before, fits[0].weighted)


def rerun_bias(fit: Fit, nominal: Mapping, sensors: Mapping, null: NullRecorder, *,
               options: Options = Options()) -> dict:
    """The ``rigid_body`` report of ``fit``'s effects fitted again to a rerun.

    The rerun is the experiment recorded on ``fit``'s own plant through
    sensors like the recording's (``null(fit.values, sensors=sensors)``);
    the effects are fitted as :func:`diagnose` fits them (force model,
    simulator, refined, on the floor measured again on the fit), so what the
    report finds beyond ``fit.values`` is the fit's own bias
    (:func:`furuta_gap.rigid_body.debiased`).
    """
    rec = null(fit.values, sensors=sensors)
    prep = prepare(rec, nominal, options=options)
    test = held_out(rec.t[prep.ctx.k], options.block_s, options.holdout_every)
    search = EffectSearch(prep.nominal, prep.ctx, prep.residual, prep.weight, test, _quiet)
    again = _verify(search, search.force_score(search.fit(list(fit.candidates))))
    floor = remeasure_floor(prep, again.fit.values)
    if floor is not prep.floor:
        search.reweight(1.0 / floor.sigma(prep.ctx), [again])
    return search.inertial(again.fit)


def _bias_checked(report: dict, fit: Fit, nominal: Mapping, sensors: Mapping,
                  null: Optional[NullRecorder], null_unavailable: str, options: Options,
                  progress: Progress) -> dict:
    """The verdict's ``rigid_body`` report with its bias taken out, or why it was not."""
    if "error" in report:
        return report
    if null is None:
        return {**report, "bias_check": {"skipped": "no rerun of the experiment" + (
            f" ({null_unavailable})" if null_unavailable else "") + ": a, b, c, d as fitted"}}
    progress("gap: the experiment recorded again on the fitted plant, through sensors like "
             "the recording's, for the fit's own bias")
    try:
        out = debiased(report, rerun_bias(fit, nominal, sensors, null, options=options),
                       fit.values)
    except (ValueError, KeyError, TypeError) as exc:     # GapError, InertialError among them
        return {**report, "bias_check": {"skipped": f"the rerun measured no bias ({exc}): "
                                                    "a, b, c, d as fitted"}}
    out["bias_check"] = {"sensors": pipeline_like(sensors, float(nominal["sample_period_s"]))[2]}
    return out


def _verify(search: EffectSearch, s: Scored) -> Scored:
    """A leading single's simulator score; refined on the simulator where its force
    model is a first-order picture (changed inertias, stick-slip)."""
    scored = search.sim_score(s.fit)
    if any(c.refined for c in s.fit.candidates):
        scored = search.refine(scored)
    return scored


def _rms(residual: np.ndarray) -> list[float]:
    return np.sqrt(np.mean(residual ** 2, axis=0)).tolist()


def _parameters(f: Fit, nominal: Mapping) -> dict:
    out = dict(f.parameters)
    if "actuator.delay_samples" in out:
        out["delay_s"] = out["actuator.delay_samples"] * float(nominal["sample_period_s"])
    return out


def _effect_rows(chosen: Optional[Scored], singles: Mapping[str, Scored],
                 verified: Mapping[str, Scored], z_nom: np.ndarray, nominal: Mapping,
                 significant: bool, notes: Mapping[str, list],
                 square_variance: float, search: EffectSearch) -> list[dict]:
    """The contract's ``effects``: the verdict first, then every candidate by its score.

    Without a significant gap there is nothing to reduce: ``heldout_reduction``
    is None. A fit of the ``rigid_body`` family also gives its a, b, c, d, what
    the data determine and the corrected nominal (``rigid_body``).
    """
    def row(s: Scored) -> dict:
        out = _row(s)
        if any(c.name == RIGID_BODY for c in s.fit.candidates):
            out["rigid_body"] = search.inertial(s.fit)
        return out

    def _row(s: Scored) -> dict:
        return {"name": s.fit.name,
                "parameters": _parameters(s.fit, nominal),
                "uncertainty": dict(s.fit.std),
                "nominal": {k: nominal[k] for k in s.fit.parameters},
                "heldout_reduction": (EffectSearch.reduction(s, z_nom, square_variance)
                                      if significant else None),
                "significance_sigma": significance(z_nom, s.weighted),
                "at_bound": at_bound(s.fit),
                "not_taken_because": notes.get(s.fit.name, []),
                "scored_by": s.by,
                "accepted": chosen is not None and s.fit.name == chosen.fit.name}

    best = {name: verified.get(name, s) for name, s in singles.items()}
    rows = sorted((row(s) for s in best.values()),
                  key=lambda r: -(r["heldout_reduction"] or 0.0))
    if chosen is not None:
        rows = [row(chosen)] + [r for r in rows if r["name"] != chosen.fit.name]
    return rows


def gap_reduction(rec: Recording, nominal: Mapping, values: Mapping, *,
                  options: Options = Options()) -> float:
    """Share of the whole recording's gap (above the noise floor) that ``values`` removes.

    For scoring a model found on another run: every usable row of ``rec`` is
    held out from that fit; the floor is measured on ``rec`` as
    :func:`diagnose` measures it.
    """
    prep = prepare(rec, nominal, options=options,
                   extra_delay=int(values["actuator.delay_samples"]), block_check=False)
    values = at_period(values, prep.ctx.intervals.h)
    weight = 1.0 / remeasure_floor(prep, values).sigma(prep.ctx)
    before = float(np.sum((prep.residual * weight) ** 2))
    after = float(np.sum((one_step(values, prep.ctx) * weight) ** 2))
    return gap_share(before, after, prep.ctx.m, prep.ctx.square_variance)
