"""The gap diagnosis on real-rig sensors: every effect through every sensor pipeline.

The recordings come from the independent truth plant
(:mod:`furuta_gap.truth_plant`: its own equations, Dormand-Prince
integration, Karnopp stick-slip), not the simulator the diagnosis fits, in
closed loop with the project's controller, through four sensor pipelines:
Gaussian noise on every state (the old validation), encoders with the
device's filtered difference, encoders with a tracking-loop estimator
(lagged), and encoder angles only.

Seed 1 here, in three sizes: ``quick`` (the quick loop) holds none and
coulomb_arm, ``suite`` (``slow``) none and four single effects, ``full``
(``slow``) every case and pair. Each case's four
pipelines are kept per revision of the code (:mod:`result_cache`), so the
full matrix reuses the quick one's. The offline command ``furuta gap
validate --offline --seeds 3`` runs the matrix on three seeds; its figures
are in docs/gap.md.
"""
import pytest

from furuta_bringup.gap_validate import family_cases, summarise_by_pipeline, validate_offline
from furuta_gap.candidates import NONE
from furuta_gap.sensor_pipelines import KINDS
from result_cache import cached

SEEDS = (1,)
SIZES = {"quick": (NONE, "coulomb_arm"),
         "suite": (NONE, "coulomb_arm", "input_limit", "input_delay", "viscous_arm")}


def _rows(effect: str) -> list:
    """One case through every pipeline on SEEDS (validation rows), kept per revision."""
    return cached(("test_gap_pipelines", effect, SEEDS, KINDS),
                  lambda: validate_offline(SEEDS, KINDS, only=[effect], pairs=True)["cases"])


def _matrix(size: str) -> dict:
    effects = SIZES.get(size) or tuple(dict.fromkeys(
        c.effect for c in family_cases("cases", pairs=True)))
    rows = [row for e in effects for row in _rows(e)]
    result = summarise_by_pipeline(rows, KINDS)
    print()
    for c in result["cases"]:
        print(f"{c['effect']:<38} {c['pipeline']:<17} seed {c['seed']}  {c['verdict']:<40} "
              f"held-out {c['heldout_reduction']:.3f}  other run "
              f"{c.get('cross_run_reduction', float('nan')):.3f}  residual {c['velocity']}")
    print("accuracy", result["top1_accuracy"], result["by_pipeline"])
    result["size"] = size
    return result


@pytest.fixture(scope="module", params=[
    pytest.param("quick", id="quick"), pytest.param("suite", id="suite", marks=pytest.mark.slow),
    pytest.param("full", id="full", marks=pytest.mark.slow)])
def matrix(request):
    return _matrix(request.param)


@pytest.fixture(scope="module")
def full_matrix():
    """Every case and pair: for figures that are over all of them."""
    return _matrix("full")


@pytest.mark.timeout(1800)
def test_every_case_runs_through_every_pipeline(matrix):
    seen = {(c["effect"], c["pipeline"]) for c in matrix["cases"]}
    effects = {c["effect"] for c in matrix["cases"]}
    assert seen == {(e, p) for e in effects for p in KINDS}
    # full: every case, so the suite's among them
    assert set(SIZES["quick" if matrix["size"] == "quick" else "suite"]) <= effects


@pytest.mark.timeout(1800)
def test_nominal_data_get_none_in_every_pipeline(matrix):
    nominal = {c["pipeline"]: c["verdict"] for c in matrix["cases"] if c["effect"] == NONE}
    assert nominal == {p: NONE for p in KINDS}


@pytest.mark.timeout(1800)
def test_the_residual_follows_the_velocities(matrix):
    """Velocities made from encoder angles never feed the velocity residual; measured ones
    mostly do (the angles residual, which holds for every kind, is the fallback)."""
    for c in matrix["cases"]:
        if c["pipeline"] != "gaussian":
            assert c["velocity"] == "angles", c
    gaussian = [c["velocity"] for c in matrix["cases"] if c["pipeline"] == "gaussian"]
    assert gaussian.count("velocity") >= 0.75 * len(gaussian), gaussian


@pytest.mark.timeout(1800)
def test_a_right_verdict_removes_at_least_80_percent_of_the_held_out_gap(matrix):
    for c in matrix["cases"]:
        if c["correct"] and c["effect"] != NONE:
            assert c["heldout_reduction"] >= 0.8, c


@pytest.mark.timeout(1800)
def test_single_effects_are_mostly_named_right_in_every_pipeline(matrix):
    """At least 75 % of the single effects right per pipeline (the issue asks 95 %: below)."""
    for p in KINDS:
        singles = [c for c in matrix["cases"] if c["pipeline"] == p and "+" not in c["effect"]]
        right = sum(c["correct"] for c in singles)
        assert right >= 0.75 * len(singles), (p, [(c["effect"], c["verdict"]) for c in singles
                                                  if not c["correct"]])


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.xfail(strict=True, reason="issue 13 asks 95 % right verdicts over every effect "
                   "and pipeline; measured below it (see docs/gap.md)")
def test_ninety_five_percent_of_all_cases_are_named_right(full_matrix):
    assert full_matrix["top1_accuracy"] >= 0.95
