"""``furuta gap validate``: the diagnosis on graph-recorded runs whose effect it is not told.

One validation (every effect the library withholds, ``none`` and three pairs;
seeds 1-3; the ``gap`` scenario on the node graph, recorded as bags) feeds
every test here. It takes about 8 minutes on this 2-core machine. The
``rigid_body`` family (the nominal's own inertias) is validated offline:
``furuta gap validate --offline --family nominal``.
"""
import json
import subprocess
import sys

import pytest

from furuta_gap.cases import EFFECT_VALUES, PAIRS

pytestmark = pytest.mark.graph
SEEDS = 3


@pytest.fixture(scope="module")
def validation(tmp_path_factory):
    from conftest import next_domain
    from furuta_common.processes import ros_environment
    work = tmp_path_factory.mktemp("gap_validate")
    env = dict(ros_environment(next_domain()))
    out = subprocess.run([sys.executable, "-m", "furuta_cli.cli", "gap", "validate",
                          "--seeds", str(SEEDS), "--work", str(work), "--json"],
                         capture_output=True, text=True, timeout=2700, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout)
    print()
    for c in result["cases"]:
        print(f"{c['effect']:<38} seed {c['seed']}  {c['verdict']:<38} "
              f"held-out {c['heldout_reduction']:.3f}  other run "
              f"{c.get('cross_run_reduction', float('nan')):.3f}")
    print("top1_accuracy", result["top1_accuracy"])
    return result


def _singles(result):
    return [c for c in result["cases"] if "+" not in c["effect"]]


@pytest.mark.timeout(2700)
def test_every_effect_of_the_vocabulary_is_validated_with_three_seeds(validation):
    """The contract's keys, and every withheld effect (and none, and the pairs) at seeds 1-3."""
    cases = validation["cases"]
    assert set(validation) >= {"cases", "top1_accuracy"}
    for c in cases:
        assert set(c) >= {"effect", "seed", "verdict", "heldout_reduction"}
    seen = {(c["effect"], c["seed"]) for c in cases}
    expected = {(e, s) for e in EFFECT_VALUES for s in range(1, SEEDS + 1)}
    expected |= {(f"{a}+{b}", s) for a, b in PAIRS for s in range(1, SEEDS + 1)}
    assert seen == expected
    assert validation["top1_accuracy"] == pytest.approx(
        sum(c["verdict"] == c["effect"] for c in cases) / len(cases))


@pytest.mark.timeout(2700)
def test_single_effects_get_the_right_verdict_in_at_least_90_percent(validation):
    """Singles and none: at least 90 % right verdicts; none on every nominal run."""
    singles = _singles(validation)
    right = sum(c["verdict"] == c["effect"] for c in singles)
    assert right / len(singles) >= 0.9, validation["confusion"]
    for effect, line in validation["confusion"].items():
        if "+" not in effect:
            assert line.get(effect, 0) >= SEEDS - 1, (effect, line)
    nominal = [c for c in singles if c["effect"] == "none"]
    assert [c["verdict"] for c in nominal] == ["none"] * SEEDS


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
    right = sum(c["verdict"] == c["effect"] for c in pairs)
    assert right >= 0.75 * len(pairs), [(c["effect"], c["verdict"]) for c in pairs]
