"""``furuta gap validate``: the diagnosis on graph-recorded runs whose effect it is not told.

One validation (the ``gap`` scenario on the node graph, recorded as bags)
feeds every test here, in three sizes: ``quick`` (the quick loop) runs
coulomb_arm on seeds 1-2; ``suite`` (``slow``, in CI) none, coulomb_arm and
the pair viscous_arm+input_delay on seeds 1-2 (it runs none and the pair:
coulomb_arm's runs are the quick size's, from the same session); ``full``
(``slow`` and ``validation``: left out of the default run and CI,
``scripts/test -m validation``) every effect the library withholds, none
and the three pairs on seeds 1-3, about 16 minutes on this 2-core machine.
Graph runs are not cached. The ``rigid_body`` family (the nominal's own
inertias) is validated offline: ``furuta gap validate --offline --family
nominal``.
"""
import json
import subprocess
import sys

import pytest

from furuta_gap.cases import EFFECT_VALUES, PAIRS

pytestmark = pytest.mark.graph
QUICK = {"effects": ("coulomb_arm",), "seeds": 2}
SUITE = {"effects": ("none", "coulomb_arm", "viscous_arm+input_delay"), "seeds": 2}
FULL = {"effects": tuple(EFFECT_VALUES) + tuple(f"{a}+{b}" for a, b in PAIRS), "seeds": 3}


#: The cases validated on the graph in this session, by (effect, seeds): a larger size
#: runs only what a smaller one has not (the suite reuses the quick size's coulomb_arm).
_validated: dict[tuple[str, int], list[dict]] = {}


def _run_validate(effects: tuple, seeds: int, everything: bool, work) -> dict:
    """``furuta gap validate`` on the graph for ``effects`` (``everything``: no --effects)."""
    from conftest import next_domain
    from furuta_common.processes import ros_environment
    env = dict(ros_environment(next_domain()))
    argv = [sys.executable, "-m", "furuta_cli.cli", "gap", "validate",
            "--seeds", str(seeds), "--work", str(work), "--json"]
    if not everything:
        argv += ["--effects", ",".join(effects)]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=2700, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


@pytest.fixture(scope="module", params=[
    pytest.param(QUICK, id="quick"),
    pytest.param(SUITE, id="suite", marks=pytest.mark.slow),
    pytest.param(FULL, id="full", marks=[pytest.mark.slow, pytest.mark.validation])])
def validation(request, tmp_path_factory):
    from furuta_bringup.gap_validate import summarise
    size = request.param
    missing = tuple(e for e in size["effects"] if (e, size["seeds"]) not in _validated)
    result = {}
    if missing:
        result = _run_validate(missing, size["seeds"], missing == FULL["effects"],
                               tmp_path_factory.mktemp("gap_validate"))
        for effect in missing:
            _validated[(effect, size["seeds"])] = [c for c in result["cases"]
                                                   if c["effect"] == effect]
    cases = [c for e in size["effects"] for c in _validated[(e, size["seeds"])]]
    print()
    for c in cases:
        print(f"{c['effect']:<38} seed {c['seed']}  {c['verdict']:<38} "
              f"held-out {c['heldout_reduction']:.3f}  other run "
              f"{c.get('cross_run_reduction', float('nan')):.3f}")
    summary = summarise(cases)
    print("top1_accuracy", summary["top1_accuracy"])
    # The command's own JSON (of the cases this size ran) for the contract's keys.
    return {**summary, "cases": cases, "size": size, "command_json": result}


def _singles(result):
    return [c for c in result["cases"] if "+" not in c["effect"]]


@pytest.mark.timeout(2700)
def test_every_case_asked_for_is_validated_on_every_seed(validation):
    """The contract's keys, and every case asked for (full: every withheld effect, none and
    the pairs) at every seed (full: 1-3)."""
    cases = validation["cases"]
    size = validation["size"]
    command = validation["command_json"]
    if command:
        assert set(command) >= {"cases", "top1_accuracy"}
        assert command["top1_accuracy"] == pytest.approx(
            sum(c["correct"] for c in command["cases"]) / len(command["cases"]))
    for c in cases:
        assert set(c) >= {"effect", "seed", "verdict", "heldout_reduction"}
    seen = {(c["effect"], c["seed"]) for c in cases}
    assert seen == {(e, s) for e in size["effects"] for s in range(1, size["seeds"] + 1)}
    assert validation["top1_accuracy"] == pytest.approx(
        sum(c["verdict"] == c["effect"] for c in cases) / len(cases))


@pytest.mark.timeout(2700)
def test_single_effects_get_the_right_verdict_in_at_least_90_percent(validation):
    """Singles and none: at least 90 % right verdicts; none on every nominal run."""
    singles = _singles(validation)
    right = sum(c["verdict"] == c["effect"] for c in singles)
    assert right / len(singles) >= 0.9, validation["confusion"]
    seeds = validation["size"]["seeds"]
    for effect, line in validation["confusion"].items():
        if "+" not in effect:
            assert line.get(effect, 0) >= seeds - 1, (effect, line)
    if "none" in validation["size"]["effects"]:
        nominal = [c for c in singles if c["effect"] == "none"]
        assert [c["verdict"] for c in nominal] == ["none"] * seeds


@pytest.mark.timeout(2700)
def test_adding_the_true_effect_closes_at_least_70_percent_of_the_held_out_gap(validation):
    """When the verdict is right, its model removes >= 70 % of the held-out gap."""
    for c in validation["cases"]:
        if c["verdict"] == c["effect"] and c["effect"] != "none":
            assert c["heldout_reduction"] >= 0.7, c


@pytest.mark.timeout(2700)
def test_the_model_found_on_one_run_shrinks_the_gap_on_another(validation):
    """Fitted on seed s, scored whole on seed s+1: >= 70 % of that run's gap removed."""
    scored = [c for c in validation["cases"]
              if c["verdict"] == c["effect"] and c["effect"] != "none"]
    assert scored
    for c in scored:
        assert c["cross_run_seed"] != c["seed"]
        assert c["cross_run_reduction"] >= 0.7, c


@pytest.mark.timeout(2700)
def test_pairs_are_found_as_pairs(validation):
    """Where one effect does not explain the gap, the pair is named in most runs."""
    pairs = [c for c in validation["cases"] if "+" in c["effect"]]
    if not pairs:
        pytest.skip("this size holds no pair")
    right = sum(c["verdict"] == c["effect"] for c in pairs)
    assert right >= 0.75 * len(pairs), [(c["effect"], c["verdict"]) for c in pairs]
