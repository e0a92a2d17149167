"""The gap analysis core (``furuta_gap``) on offline closed-loop runs, no ROS.

Truth plants from :mod:`furuta_gap.cases` run the ``gap`` scenario's
excitation (swing-up, then arm reference steps of +-1 rad every 3 s) with
the controller of ``furuta_control`` on the ``furuta_sim`` plant, and the
recordings are diagnosed against the case's nominal plant. ``-s`` prints the
confusion table and every reduction.

Every test on the validation sweep runs in three sizes: ``quick`` (the quick
loop, ``-m "not slow"``: none, two single effects and a pair on seed 1),
``suite`` (``slow``, in CI: none, four single effects and a pair on seeds 1-2,
for the cross-run checks) and ``full`` (``slow`` and ``validation``: every case on seeds
1..``GAP_CORE_SEEDS``, default 5; left out of the default run and CI, run
with ``scripts/test -m validation``). Each diagnosis (a case on a seed; the 5 ms
runs; the damaged recordings) is made once, in ``GAP_CORE_WORKERS``
processes (default 2), and kept per revision of the code
(:mod:`result_cache`), so the full sweep reuses the quick one's.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from furuta_control.controller import BALANCE
from furuta_gap.candidates import NONE, VOCABULARY
from furuta_gap.cases import EFFECT_VALUES, PAIRS, cases
from furuta_gap.data import DELAY_HISTORY, MIN_INTERVALS, Recording, usable_intervals
from furuta_gap.diagnose import Options, diagnose, gap_reduction
from furuta_gap.errors import GapError
from furuta_gap.model import joint_forces, make_context, noise_sigma, one_step
from furuta_gap.search import significance
from furuta_gap.stats import autocorrelation
from furuta_sim.plant_params import PLANT_TABLE
from gap_runs import run
from result_cache import cached

#: The module's diagnoses run up front (the ``diagnosed`` fixture) and count
#: against the first test's time.
pytestmark = pytest.mark.timeout(1800)

SEEDS = tuple(range(1, int(os.environ.get("GAP_CORE_SEEDS", "5")) + 1))
#: The full sweep is a validation matrix (112 diagnoses, 6 min here): offline,
#: ``scripts/test -m validation``.
FULL_MARKS = [pytest.mark.slow, pytest.mark.validation]
WORKERS = int(os.environ.get("GAP_CORE_WORKERS", "2"))
SINGLES = tuple(EFFECT_VALUES)                      # the single effects and none
PAIR_NAMES = tuple(f"{a}+{b}" for a, b in PAIRS)
CASES = {c.effect: c for c in cases()}
MIN_SIGMA = Options().min_sigma

#: Cases diagnosed at a 5 ms sample period, and with damaged recordings.
FAST_CASES = (NONE, "coulomb_arm", "input_delay")
DAMAGED_CASES = ("coulomb_arm", "input_delay", "viscous_arm+input_delay", NONE)
DAMAGE_SEED = 3
#: The suite sweep's cases (every damaged case and open-loop case among them), and the
#: quick loop's (none, a friction, a delay and their pair with a viscosity).
SUITE_EFFECTS = (NONE, "coulomb_arm", "input_delay", "viscous_arm", "spring_arm",
                 "viscous_arm+input_delay")
QUICK_EFFECTS = (NONE, "coulomb_arm", "input_delay", "viscous_arm+input_delay")


# ---------------------------------------------------------------- helpers
def nominal_of(effect: str) -> dict:
    """The case's nominal plant values, as ``furuta gap validate`` resolves them."""
    return PLANT_TABLE.resolve(dict(CASES[effect].nominal))


def damage(rec: Recording, rng: np.random.Generator):
    """Drop 3 % of the samples, NaN 1 % of the states and 1 % of the commands.

    Returns the damaged recording (with a reader's fact attached) and the
    counts it must report, found by walking the kept samples.
    """
    n = rec.t.size
    dropped = rng.choice(np.arange(1, n - 1), size=round(0.03 * n), replace=False)
    keep = np.ones(n, bool)
    keep[dropped] = False
    kept = np.flatnonzero(keep)
    x, u = rec.x[kept].copy(), rec.u[kept].copy()
    bad_x = rng.choice(kept.size, size=round(0.01 * n), replace=False)
    x[bad_x, rng.integers(0, 4, bad_x.size)] = np.nan
    bad_u = rng.choice(kept.size, size=round(0.01 * n), replace=False)
    u[bad_u] = np.nan
    nan_x = np.zeros(kept.size, bool)
    nan_x[bad_x] = True
    nan_u = np.zeros(kept.size, bool)
    nan_u[bad_u] = True
    counts = dict(intervals=int(kept.size - 1), usable=0, irregular=0, missing_samples=0,
                  non_finite_state=0, unknown_command=0, short_command_history=0)
    # The command of every original sample slot, known or not (dropped ones are not).
    known_slot = np.zeros(n, bool)
    known_slot[kept] = ~nan_u
    for j in range(kept.size - 1):
        step = int(kept[j + 1] - kept[j])
        if step != 1:
            counts["irregular"] += 1
            counts["missing_samples"] += step - 1
        elif nan_x[j] or nan_x[j + 1]:
            counts["non_finite_state"] += 1
        elif nan_u[j]:
            counts["unknown_command"] += 1
        elif kept[j] < DELAY_HISTORY or not known_slot[kept[j] - DELAY_HISTORY:kept[j]].all():
            counts["short_command_history"] += 1      # a delayed command would be unknown
        else:
            counts["usable"] += 1
    damaged = Recording(rec.t[kept], x, u, rec.mode[kept], facts={"repeated_samples": 7})
    return damaged, counts


def _job(job: tuple) -> dict:
    """One recording and its diagnosis (runs in a worker process), kept per revision."""
    return cached(("test_gap_core", *job), lambda: _diagnose_job(job))


def _diagnose_job(job: tuple) -> dict:
    kind, effect, seed = job
    start = time.perf_counter()
    h = 0.005 if kind == "5ms" else 0.01
    rec, truth, r = run(dict(CASES[effect].truth), seed=seed, h=h)
    out = {"kind": kind, "effect": effect, "seed": seed, "truth": truth,
           "catch_time": r.catch_time,
           "balanced_after_6s": float(np.mean(r.mode[r.t > 6.0] == BALANCE))}
    if kind == "damaged":
        rec, out["expected_counts"] = damage(rec, np.random.default_rng(DAMAGE_SEED))
    d = diagnose(rec, nominal_of(effect))
    out.update(rec=rec, result=d.result, augmented=d.augmented,
               seconds=time.perf_counter() - start)
    return out


def _diagnose_all(jobs: list) -> dict:
    """{(kind, effect, seed): row} of ``jobs``, in WORKERS processes."""
    start = time.perf_counter()
    if WORKERS > 1:
        with ProcessPoolExecutor(WORKERS, mp_context=multiprocessing.get_context("fork")) as ex:
            rows = list(ex.map(_job, jobs))
    else:
        rows = [_job(j) for j in jobs]
    print(f"\n{len(rows)} diagnoses in {time.perf_counter() - start:.0f} s "
          f"({sum(r['seconds'] for r in rows):.0f} s of diagnosis, some read back from the "
          f"cache, in {WORKERS} workers)")
    return {(r["kind"], r["effect"], r["seed"]): r for r in rows}


# --------------------------------------------------------------- fixtures
#: The three sizes of the sweep: (effects, seeds). ``quick`` holds the cases
#: the damaged, open-loop and error tests need, on one seed; ``suite`` the same on two.
SIZES = {"quick": (QUICK_EFFECTS, SEEDS[:1]), "suite": (SUITE_EFFECTS, SEEDS[:2]),
         "full": ((*PAIR_NAMES, *SINGLES), SEEDS)}
_rows: dict = {}


def sweep_of(size: str) -> dict:
    """The validation sweep of one size: {(effect, seed): row}, diagnosed once per session."""
    effects, seeds = SIZES[size]
    jobs = [("sweep", e, s) for e in effects for s in seeds]
    missing = [j for j in jobs if j not in _rows]
    if missing:
        _rows.update(_diagnose_all(missing))
    return {(e, s): _rows[("sweep", e, s)] for _, e, s in jobs}


def sized(effects) -> list:
    """``(size, effect)`` parameters: the quick sweep's effects among ``effects`` in the quick
    and the suite (slow) sweep, then every one of them in the full (validation) sweep."""
    quick = [pytest.param(size, e, id=f"{size}-{e}", marks=marks)
             for size, marks in (("quick", ()), ("suite", pytest.mark.slow))
             for e in effects if e in SIZES[size][0]]
    return quick + [pytest.param("full", e, id=f"full-{e}", marks=FULL_MARKS)
                    for e in effects]


@pytest.fixture(scope="module")
def diagnosed() -> dict:
    """The 5 ms runs, the damaged recordings and their intact runs (the quick sweep's)."""
    sweep_of("quick")
    _rows.update(_diagnose_all([("5ms", e, 1) for e in FAST_CASES]
                               + [("damaged", e, 1) for e in DAMAGED_CASES]))
    return _rows


@pytest.fixture(scope="module", params=[
    pytest.param("quick", id="quick"), pytest.param("suite", id="suite", marks=pytest.mark.slow),
    pytest.param("full", id="full", marks=FULL_MARKS)])
def size(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def sweep(size) -> dict:
    """The validation sweep of ``size``: {(effect, seed): row}."""
    return sweep_of(size)


@pytest.fixture(scope="module")
def nominal_runs() -> list:
    """Five runs of the nominal plant (seeds 1..5) with the nominal simulator's residual."""
    nominal = nominal_of(NONE)
    out = []
    for seed in range(1, 6):
        rec, _, _ = run({}, seed=seed)
        ctx = make_context(usable_intervals(rec), nominal)
        out.append((ctx, one_step(nominal, ctx), noise_sigma(nominal, ctx)))
    return out


# ------------------------------------------------- 1. residual is noise
def test_nominal_residual_is_sensor_noise_at_the_predicted_level(nominal_runs):
    """On its own data the nominal simulator misses by sensor noise only, as predicted.

    Per channel, z = residual / noise_sigma pooled over five runs (n = 9995
    intervals) has mean z^2 = 1. The bound: each z is Gaussian, but
    consecutive residuals share the velocity noise of their common sample
    (z_k ~ (n_{k+1} - n_k) / sqrt 2, lag-1 correlation -1/2), so sum z^2 is
    not chi-square with n degrees of freedom (variance 2n) but has variance
    2n (1 + 2 (1/2)^2) = 3n: the mean's standard deviation is sqrt(3 / n),
    1.7 %, and the bound is 4 of them (6.9 %). The lag-1 correlation itself
    is checked (-1/2 within 4 / sqrt(n) per run), and so is each regime
    (upright, swinging) where the mass matrix and the predicted sigma differ.
    The residual's std agrees with the predicted sigma to half that bound
    (std ~ sqrt(mean z^2)).
    """
    z = np.concatenate([r / s for _, r, s in nominal_runs])
    sigma = np.concatenate([s for *_, s in nominal_runs])
    residual = np.concatenate([r for _, r, _ in nominal_runs])
    theta = np.concatenate([ctx.theta for ctx, _, _ in nominal_runs])
    n = z.shape[0]
    bound = 4.0 * math.sqrt(3.0 / n)
    chi = np.mean(z ** 2, axis=0)
    std_ratio = residual.std(axis=0) / np.sqrt(np.mean(sigma ** 2, axis=0))
    rho1 = np.array([[autocorrelation(r[:, i] / s[:, i], 1)[1] for i in range(2)]
                     for _, r, s in nominal_runs])
    print(f"\nnominal residual: n = {n}, mean z^2 = {chi.round(4)} (bound 1 +- {bound:.3f}), "
          f"std / predicted = {std_ratio.round(4)}, lag-1 autocorrelation per run "
          f"{rho1.round(3).tolist()}")
    assert np.all(np.abs(chi - 1.0) < bound), chi
    assert np.all(np.abs(std_ratio - 1.0) < bound / 2), std_ratio
    assert np.all(np.abs(np.mean(z, axis=0)) < 4.0 * math.sqrt(1.0 / n))
    assert np.all(np.abs(rho1 + 0.5) < 4.0 / math.sqrt(n / len(nominal_runs))), rho1
    for name, sel in (("upright", np.abs(theta) < 0.3), ("swinging", np.abs(theta) >= 0.3)):
        m = int(sel.sum())
        part = np.mean(z[sel] ** 2, axis=0)
        print(f"  {name}: {m} intervals, mean z^2 = {part.round(4)} (bound 1 +- "
              f"{4.0 * math.sqrt(3.0 / m):.3f}), predicted sigma "
              f"{np.sqrt(np.mean(sigma[sel] ** 2, axis=0)).round(6)} u")
        assert m > 500
        assert np.all(np.abs(part - 1.0) < 4.0 * math.sqrt(3.0 / m)), (name, part)


# ------------------------------------------- 2. force model vs simulator
@pytest.mark.parametrize("effect", [
    pytest.param(e, marks=pytest.mark.xfail(
        strict=True, reason="the force model is a first-order picture of stick-slip "
        "(search.py, refine): it removes 77 % of the stiction excess; the search refines "
        "with the simulator")) if e == "stiction_arm" else e
    for e in SINGLES if e != NONE])
def test_force_model_predicts_the_simulator_residual(effect):
    """``joint_forces(truth) - joint_forces(nominal)`` removes >= 90 % of the residual's excess.

    The excess is the weighted sum of squares of the nominal simulator's
    residual above the noise floor (1 per sample and channel). The truth
    plant's own simulator residual on the same data is at the floor (within
    4 sqrt(3 / n), see the test above), so what is left after the force
    model's change is the force model's error.
    """
    rec, truth, _ = run(dict(CASES[effect].truth), seed=1)
    row = {"rec": rec, "truth": truth}
    nominal = nominal_of(effect)
    ctx = make_context(usable_intervals(row["rec"]), nominal)
    w = 1.0 / noise_sigma(nominal, ctx)
    residual = one_step(nominal, ctx)
    change = joint_forces(row["truth"], ctx) - joint_forces(nominal, ctx)
    floor = 2.0 * ctx.intervals.n
    before = float(np.sum((residual * w) ** 2))
    after = float(np.sum(((residual - change) * w) ** 2))
    truth_chi = np.mean((one_step(row["truth"], ctx) * w) ** 2, axis=0)
    removed = (before - after) / (before - floor)
    print(f"\n{effect}: nominal excess {before / floor - 1:.2f} noise variances per sample; "
          f"force model removes {100 * removed:.2f} %; truth simulator mean z^2 "
          f"{truth_chi.round(4)}")
    assert np.all(np.abs(truth_chi - 1.0) < 4.0 * math.sqrt(3.0 / ctx.intervals.n))
    assert before > 1.2 * floor          # the effect is visible at all
    assert removed >= 0.9


# -------------------------------------------------- 3. significance
def _white(rng, m):
    return rng.standard_normal((m, 2))


def _differenced(rng, m):
    """Unit noise with the one-step residual's structure: (n_{k+1} - n_k) / sqrt 2."""
    e = rng.standard_normal((m + 1, 2))
    return (e[1:] - e[:-1]) / math.sqrt(2.0)


def _square(rng, m, period):
    s = np.sign(np.sin(2 * np.pi * np.arange(m) / period + rng.uniform(0, 2 * np.pi)))
    return np.column_stack([s, 0.1 * s])


def _shapes(rng: np.random.Generator, m: int) -> dict:
    """Effect shapes unrelated to the noise, random amplitude."""
    t = np.arange(m)
    walk = np.cumsum(rng.standard_normal((m, 2)), axis=0)
    spikes = (rng.uniform(size=(m, 2)) < 0.02) * rng.standard_normal((m, 2))
    return {"square": _square(rng, m, rng.uniform(50, 400)) * rng.uniform(0.01, 3),
            "ramp": np.column_stack([t / m, -t / m]) * rng.uniform(0.01, 3),
            "spikes": spikes * rng.uniform(0.1, 10),
            "random walk": walk / math.sqrt(m) * rng.uniform(0.01, 3),
            "white": rng.standard_normal((m, 2)) * rng.uniform(0.01, 1)}


def test_significance_is_standard_normal_under_the_null():
    """Noise the effect does not explain scores N(0, 1), whatever the effect's shape.

    Monte Carlo: 600 draws of 700 intervals x 2 channels for five shape
    families of random amplitude. On white unit noise the mean and std of
    600 draws have Monte Carlo standard deviations 0.041 and 0.029; the
    bounds are 4 of them. On noise with the residual's real structure
    (differenced, lag-1 correlation -1/2) the statistic may only be more
    conservative: mean 0 and std at most 1 (+4 Monte Carlo sd).
    """
    rng = np.random.default_rng(20240611)
    m, draws = 700, 600
    for noise in (_white, _differenced):
        stats: dict = {}
        for _ in range(draws):
            before = noise(rng, m)
            for name, c in _shapes(rng, m).items():
                stats.setdefault(name, []).append(significance(before, before - c))
        for name, values in stats.items():
            values = np.array(values)
            print(f"\n{noise.__name__} noise, {name}: mean {values.mean():+.3f}, "
                  f"std {values.std():.3f}")
            assert abs(values.mean()) < 4 / math.sqrt(draws)
            if noise is _white:
                assert abs(values.std() - 1.0) < 4 / math.sqrt(2 * draws)
            else:
                assert values.std() < 1.0 + 4 / math.sqrt(2 * draws)
    before = _white(rng, m)
    assert significance(before, before) == 0.0       # removing nothing is no evidence


@pytest.mark.parametrize("shape", ["white", "spikes", "square 50", "square 200", "square 700"])
def test_significance_is_large_for_a_real_effect(shape):
    """An effect the fit removes entirely scores at least ``min_sigma`` once it is clear.

    The residual is the effect c plus noise with the one-step residual's
    structure (differenced: lag-1 correlation -1/2, as the nominal runs
    show); the fit takes c away. Its matched-filter evidence is |c| (the
    statistic without the inflation divisor, ~ N(|c|, <= 1)). For every
    amplitude from 0.4 to 3 noise units rms (|c| from 15 to 112) the
    statistic must reach the acceptance threshold ``min_sigma`` = 5, and it
    must not fall when the same effect gets larger. "square P" is a sign
    wave of period P samples (the arm direction or position over held-out
    blocks; 700 is one sign change in the held-out part).
    """
    rng = np.random.default_rng(7)
    m = 700
    rows = []
    for amplitude in (0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0):
        if shape == "white":
            c = rng.standard_normal((m, 2))
        elif shape == "spikes":
            c = (rng.uniform(size=(m, 2)) < 0.02) * 1.0
        else:
            c = _square(np.random.default_rng(11), m, int(shape.split()[1]))
        c *= amplitude / np.sqrt(np.mean(c ** 2))
        noise = _differenced(np.random.default_rng(5), m)
        rows.append((amplitude, float(np.linalg.norm(c)), significance(noise + c, noise)))
    print(f"\n{shape}: (rms, |c|, sigma) "
          + ", ".join(f"({a}, {n:.0f}, {s:.1f})" for a, n, s in rows))
    weak = [(a, round(s, 1)) for a, _, s in rows if s < MIN_SIGMA]
    assert not weak, f"clear effects below {MIN_SIGMA} sigma: {weak}"
    falls = [(a, round(s, 1)) for (_, _, s0), (a, _, s) in zip(rows, rows[1:]) if s < s0 - 2.0]
    assert not falls, f"significance falls as the effect grows: {falls}"


# ------------------------------------------------ 4. offline accuracy
def test_offline_accuracy_per_effect(sweep, size):
    """Each single effect and ``none`` gets the right verdict in >= 90 % of its runs.

    Every case of the size (full: singles, none, pairs) over its seeds; the confusion table, the
    accuracy, the held-out reductions and significances are printed (``-s``).
    A right verdict removes at least 70 % of the held-out gap.
    """
    effects, seeds = SIZES[size]
    table: dict = {}
    for (effect, _), row in sweep.items():
        line = table.setdefault(effect, {})
        line[row["result"]["verdict"]] = line.get(row["result"]["verdict"], 0) + 1
    print(f"\nconfusion (seeds {seeds[0]}..{seeds[-1]}): truth -> verdict counts")
    low, wrong = [], []
    for effect in effects:
        rows = [sweep[(effect, s)] for s in seeds]
        right = [r for r in rows if r["result"]["verdict"] == effect]
        reductions = [round(r["result"]["effects"][0]["heldout_reduction"] or 0.0, 3)
                      for r in right]
        sigmas = [round(r["result"]["effects"][0]["significance_sigma"]) for r in right
                  if effect != NONE]
        accuracy = len(right) / len(rows)
        print(f"  {effect:36s} {accuracy:5.0%}  {table[effect]}  held-out reductions "
              f"{reductions}" + (f"  sigma {sigmas}" if sigmas else ""))
        low += [(effect, r["seed"], red) for r, red in zip(right, reductions)
                if effect != NONE and red < 0.7]
        if effect in SINGLES and accuracy < 0.9:
            wrong.append((effect, table[effect]))
    singles = [e for e in effects if e in SINGLES]
    pairs = [e for e in effects if e in PAIR_NAMES]
    singles_right = sum(table[e].get(e, 0) for e in singles)
    pairs_right = sum(table[e].get(e, 0) for e in pairs)
    print(f"  singles and none: {singles_right}/{len(singles) * len(seeds)}, "
          f"pairs: {pairs_right}/{len(pairs) * len(seeds)}")
    assert not wrong, f"accuracy below 90 %: {wrong}"
    assert not low, f"right verdicts removing < 70 % of the held-out gap: {low}"
    for row in sweep.values():
        assert all(name in VOCABULARY for name in row["result"]["verdict"].split("+"))


def test_nominal_runs_always_get_none(sweep, size):
    """The nominal plant's own runs: verdict ``none``, no augmented plant, on every seed."""
    for seed in SIZES[size][1]:
        row = sweep[(NONE, seed)]
        assert row["result"]["verdict"] == NONE, (seed, row["result"]["effects"][0])
        assert row["augmented"] is None
        assert not any(e["accepted"] for e in row["result"]["effects"])
        assert "one_step" not in row["result"]


# ------------------------------------------------ 5. fitted parameters
#: Relative tolerance per fitted key; the first four are the brief's.
TOLERANCE = {
    "arm_friction.coulomb": 0.05, "actuator.delay_samples": 0.0,
    "spring.stiffness": 0.10, "sensor.offset_theta": 0.20,
    "arm_friction.viscous": 0.10, "arm_friction.offset": 0.10,
    "arm_friction.stiction": 0.10, "arm_friction.stribeck_velocity": 0.30,
    "pendulum_friction.coulomb": 0.10, "pendulum_friction.viscous": 0.10,
    "actuator.deadzone": 0.10, "actuator.gain": 0.05,
}


@pytest.mark.parametrize("size, effect", sized([e for e in (*SINGLES, *PAIR_NAMES) if e != NONE]))
def test_fitted_parameters_are_close_to_the_truth(size, effect):
    """A right verdict's parameters are within TOLERANCE of the truth plant's.

    The uncertainty is not absurd: the truth is within 5 reported standard
    deviations wherever one is given (the delay's grid search gives none;
    the spring's neutral is not identifiable at zero stiffness offset and
    has no tolerance, only the 5-sigma check).
    """
    sweep, seeds = sweep_of(size), SIZES[size][1]
    failures = []
    for seed in seeds:
        row = sweep[(effect, seed)]
        if row["result"]["verdict"] != effect:
            continue
        top = row["result"]["effects"][0]
        for key, value in top["parameters"].items():
            if key == "delay_s":
                continue
            truth = row["truth"][key]
            std = top["uncertainty"].get(key)
            if key in TOLERANCE and abs(value - truth) > TOLERANCE[key] * abs(truth):
                failures.append(f"seed {seed}: {key} = {value:.6g}, truth {truth:.6g}")
            if std is not None and abs(value - truth) > 5 * std:
                failures.append(f"seed {seed}: {key} = {value:.6g} +- {std:.3g}, truth "
                                f"{truth:.6g} ({abs(value - truth) / std:.1f} sigma)")
        if "actuator.delay_samples" in top["parameters"]:
            assert top["parameters"]["delay_s"] == pytest.approx(
                top["parameters"]["actuator.delay_samples"] * 0.01)
    print(f"\n{effect}: " + ("; ".join(failures) or "all within tolerance"))
    assert not failures


# ------------------------------------------------ 6. cross-run
@pytest.mark.parametrize("size, effect", [    # two seeds at least: not the quick size
    p for p in sized([e for e in (*SINGLES, *PAIR_NAMES) if e != NONE]) if p.values[0] != "quick"])
def test_model_of_one_run_removes_the_gap_of_the_next(size, effect):
    """The augmented plant found on seed s removes >= 70 % of the gap of seed s + 1's run."""
    sweep, seeds = sweep_of(size), SIZES[size][1]
    if len(seeds) < 2:
        pytest.skip("needs two seeds")
    reductions = {}
    for seed in seeds[:-1]:
        model = sweep[(effect, seed)]["augmented"]
        if model is not None:
            reductions[seed] = gap_reduction(sweep[(effect, seed + 1)]["rec"],
                                             nominal_of(effect), model)
    print(f"\n{effect}: cross-run gap reductions (seed s model on seed s + 1) "
          f"{ {s: round(r, 3) for s, r in reductions.items()} }")
    assert reductions, "no model found on any seed"
    assert min(reductions.values()) >= 0.7


# ------------------------------------------ 7. missing samples and NaNs
@pytest.mark.parametrize("effect", DAMAGED_CASES)
def test_missing_samples_and_nans_are_counted_and_do_not_change_the_verdict(
        diagnosed, effect):
    """3 % of samples dropped, 1 % NaN states, 1 % NaN commands: counts right, verdict the same.

    The reader's facts (repeated samples it removed) are reported as given.
    A right verdict still removes >= 70 % of the held-out gap and its
    parameters are still within TOLERANCE.
    """
    row = diagnosed[("damaged", effect, 1)]
    intact = diagnosed[("sweep", effect, 1)]
    expected = row["expected_counts"]
    assert expected["missing_samples"] == round(0.03 * intact["rec"].t.size)
    assert usable_intervals(row["rec"]).counts == expected
    data = row["result"]["data"]
    if data["velocity"]["residual"] == "angles":
        # From the angles only: a NaN velocity does not cost an interval.
        expected = usable_intervals(row["rec"], velocities=False).counts
        assert expected["non_finite_state"] < row["expected_counts"]["non_finite_state"]
    assert {k: data[k] for k in expected} == expected
    assert data["repeated_samples"] == 7
    assert data["sample_period_s"] == pytest.approx(0.01)
    top = row["result"]["effects"][0]
    print(f"\n{effect} damaged: counts {expected}; verdict {row['result']['verdict']} "
          f"(intact {intact['result']['verdict']}), held-out reduction "
          f"{top['heldout_reduction'] or 0.0:.3f} (intact "
          f"{intact['result']['effects'][0]['heldout_reduction'] or 0.0:.3f}), "
          f"{top['parameters']}")
    assert row["result"]["verdict"] == intact["result"]["verdict"] == effect
    if effect != NONE:
        assert top["heldout_reduction"] >= 0.7
        for key, value in top["parameters"].items():
            if key in TOLERANCE:
                truth = row["truth"][key]
                assert abs(value - truth) <= TOLERANCE[key] * abs(truth), (key, value)


@pytest.mark.parametrize("effect", ["coulomb_arm", "input_delay"])
def test_truth_plant_replays_a_damaged_recording_at_noise_level(diagnosed, effect):
    """Skipped samples and unknown commands do not corrupt the intervals that are used.

    The truth plant's simulator residual over the usable intervals of the
    damaged recording is sensor noise (mean z^2 within 4 sqrt(3 / n) of 1
    per channel, the bound of the first test), as it is on the intact one:
    an interval is usable only if everything its prediction needs is known.
    """
    row = diagnosed[("damaged", effect, 1)]
    nominal = nominal_of(effect)
    chis = {}
    for name, rec in (("intact", diagnosed[("sweep", effect, 1)]["rec"]), ("damaged", row["rec"])):
        ctx = make_context(usable_intervals(rec), nominal)
        z = one_step(row["truth"], ctx) / noise_sigma(nominal, ctx)
        chis[name] = (np.mean(z ** 2, axis=0), ctx.intervals.n,
                      ctx.k[np.flatnonzero(np.sum(z ** 2, axis=1) > 100.0)])
    print(f"\n{effect}: truth simulator mean z^2 "
          + "; ".join(f"{k} {c.round(3)} over {n} intervals, {bad.size} above 100"
                      for k, (c, n, bad) in chis.items()))
    for name, (chi, n, bad) in chis.items():
        assert np.all(np.abs(chi - 1.0) < 4.0 * math.sqrt(3.0 / n)), (name, chi, bad[:10])


# -------------------------------------------------- 8. unusable data
def _message(call) -> str:
    with pytest.raises(GapError) as info:
        call()
    message = str(info.value)
    print(f"\nGapError: {message}")
    assert message and "\n" not in message and message.strip() == message
    return message


def test_too_short_or_commandless_recordings_raise_one_line_gap_errors(diagnosed):
    """Too few usable intervals (short; every command or state unknown) raise a one-line error."""
    rec = diagnosed[("sweep", NONE, 1)]["rec"]
    nominal = nominal_of(NONE)
    # MIN_INTERVALS + DELAY_HISTORY samples are one interval short: the first
    # DELAY_HISTORY intervals lack the commands before them.
    n = MIN_INTERVALS + DELAY_HISTORY
    short = Recording(rec.t[:n], rec.x[:n], rec.u[:n], rec.mode[:n])
    blind = Recording(rec.t, rec.x, np.full_like(rec.u, np.nan), rec.mode)
    dark = Recording(rec.t, np.full_like(rec.x, np.nan), rec.u, rec.mode)
    assert f"only {MIN_INTERVALS - 1} usable" in _message(lambda: diagnose(short, nominal))
    assert "only 0 usable" in _message(lambda: diagnose(blind, nominal))
    assert "only 0 usable" in _message(lambda: diagnose(dark, nominal))
    just = Recording(rec.t[:n + 1], rec.x[:n + 1], rec.u[:n + 1], rec.mode[:n + 1])
    assert usable_intervals(just).n == MIN_INTERVALS
    # Enough intervals, but no held-out block in 3.5 s with 2 s blocks.
    part = Recording(rec.t[:350], rec.x[:350], rec.u[:350], rec.mode[:350])
    assert "hold out" in _message(lambda: diagnose(part, nominal, options=Options(block_s=2.0)))
    # Stamps that do not increase are refused when the recording is made.
    _message(lambda: Recording(rec.t[::-1].copy(), rec.x, rec.u, rec.mode))


# ---------------------------------------------------- 9. 5 ms samples
@pytest.mark.parametrize("effect", FAST_CASES)
def test_five_millisecond_recordings_are_diagnosed(diagnosed, effect):
    """At h = 5 ms (controller designed for 5 ms) the verdict and parameters are right.

    The controller catches and balances through the reference steps at
    5 ms. The delay is 2 samples of 5 ms; ``delay_s`` must be in the
    recording's time, 10 ms.
    """
    row = diagnosed[("5ms", effect, 1)]
    result = row["result"]
    top = result["effects"][0]
    print(f"\n5 ms {effect}: caught at {row['catch_time']} s, balance after 6 s "
          f"{100 * row['balanced_after_6s']:.0f} %, verdict {result['verdict']}, held-out "
          f"reduction {top['heldout_reduction'] or 0.0:.3f}, parameters {top['parameters']}")
    assert row["catch_time"] is not None and row["catch_time"] < 6.0
    assert row["balanced_after_6s"] > 0.95
    assert result["data"]["sample_period_s"] == pytest.approx(0.005)
    assert result["verdict"] == effect
    if effect == "coulomb_arm":
        assert top["parameters"]["arm_friction.coulomb"] == pytest.approx(0.03, rel=0.05)
        assert top["heldout_reduction"] >= 0.7
    if effect == "input_delay":
        assert top["heldout_reduction"] >= 0.7
        assert top["parameters"]["actuator.delay_samples"] == 2
        assert top["parameters"]["delay_s"] == pytest.approx(0.010)


# ----------------------------------------- 10. multi-step prediction
@pytest.mark.parametrize("size, effect", sized(["coulomb_arm", "input_delay", "spring_arm",
                                                "viscous_arm"]))
def test_open_loop_prediction_improves_with_the_effect(size, effect):
    """The 0.2 s open-loop angle prediction's mean square error falls by > 50 % with the effect."""
    sweep, seeds = sweep_of(size), SIZES[size][1]
    reductions = {}
    for seed in seeds:
        result = sweep[(effect, seed)]["result"]
        assert result["verdict"] == effect
        ms = result["multi_step"]
        assert ms["windows"] > 10 and ms["horizon_s"] == pytest.approx(0.2)
        reductions[seed] = ms["reduction"]
    print(f"\n{effect}: multi-step reductions { {s: round(v, 3) for s, v in reductions.items()} }")
    assert min(reductions.values()) > 0.5


def test_open_loop_prediction_never_worsens_with_a_right_verdict(sweep):
    """For every right verdict the augmented plant predicts the angles better than the nominal."""
    lines: dict = {}
    for (effect, _), row in sorted(sweep.items()):
        result = row["result"]
        if result["verdict"] == effect and effect != NONE:
            lines.setdefault(effect, []).append(round(result["multi_step"]["reduction"], 3))
    print("\nmulti-step reductions of right verdicts:")
    for effect, values in lines.items():
        print(f"  {effect:36s} {values}")
    assert lines
    assert not {e: v for e, v in lines.items() if min(v) <= 0.0}
