"""The quick loop's rule (test/quick_loop.py): what it keeps, what it leaves to the full suite."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

import quick_loop
from quick_loop import junit_durations, over_budget

ROOT = Path(__file__).resolve().parents[1]
TIMES = {"test/test_a.py::test_long": 9.0, "test/test_a.py::test_short": 0.4,
         "test/test_a.py::test_matrix[quick]": 60.0, "test/test_a.py::test_sweep[quick-none]": 30.0}


@pytest.mark.parametrize("nodeid, marked, slow", [
    ("test/test_a.py::test_long", False, True),
    ("test/test_a.py::test_long", True, False),            # marked quick: a smoke run
    ("test/test_a.py::test_short", False, False),
    ("test/test_a.py::test_matrix[quick]", False, False),  # a long check's fast size
    ("test/test_a.py::test_sweep[quick-none]", False, False),
    ("test/test_a.py::test_new", False, False),            # not measured yet
])
def test_over_budget_keeps_smoke_runs_fast_sizes_and_new_tests(nodeid, marked, slow):
    assert over_budget(nodeid, marked, 2.0, TIMES) is slow


def test_junit_times_become_test_ids(tmp_path):
    xml = tmp_path / "r.xml"
    xml.write_text('<testsuites><testsuite name="pytest">'
                   '<testcase classname="test.test_model" name="test_energy[zoh]" time="1.234"/>'
                   '<testcase classname="test.test_bags" name="test_play" time="12.5"/>'
                   '</testsuite></testsuites>')
    assert junit_durations([xml]) == {"test/test_model.py::test_energy[zoh]": 1.23,
                                      "test/test_bags.py::test_play": 12.5}


def test_no_durations_file_leaves_every_test_in(tmp_path):
    budget, durations = quick_loop.load(tmp_path / "none.json")
    assert durations == {} and not over_budget("test/test_a.py::test_long", False, budget,
                                               durations)


def test_the_committed_file_has_a_budget_and_times():
    budget, durations = quick_loop.load()
    assert budget == 1.0
    assert len(durations) > 500 and all(v >= 0 for v in durations.values())
    assert all(k.startswith("test/test_") and ".py::" in k for k in durations)


def test_every_test_file_keeps_a_test_in_the_quick_loop_or_names_its_counterparts():
    """No part of the project is left without a check in the quick loop: a file whose tests
    are all slow names, in QUICK_COUNTERPARTS, files of the quick loop that check its parts."""
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                          "-p", "no:cacheprovider", "-m", "not slow"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    quick = {line.split("::")[0] for line in out.stdout.splitlines() if "::" in line}
    for path in sorted((ROOT / "test").glob("test_*.py")):
        name = f"test/{path.name}"
        if name in quick:
            continue
        named = re.search(r"^QUICK_COUNTERPARTS = \(([^)]*)\)", path.read_text(), re.M)
        assert named, f"{name}: no test in the quick loop and no QUICK_COUNTERPARTS"
        counterparts = re.findall(r'"([^"]+)"', named.group(1))
        assert counterparts and set(counterparts) <= quick, (name, counterparts)
