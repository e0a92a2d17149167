"""Which tests the quick loop (``scripts/test -m "not slow"``) leaves to the full suite.

A test is ``slow`` when it says so (``@pytest.mark.slow``: its long size),
or when its last measured time here, in ``test/durations.json``, is over
the budget there (1 s here: a process start-up, a graph run, a diagnosis).
A test marked ``quick`` stays in the quick loop whatever it costs: the fast
size of a long check (its id holds ``[quick``, so it is kept without a
mark) and the one smoke run of a graph path. A test not measured yet is in
the quick loop. The full suite (``scripts/test``, CI) runs every test.

Refresh the measurements after a change in what tests cost::

    scripts/test --junitxml=/tmp/suite.xml
    .venv/bin/python test/quick_loop.py /tmp/suite.xml

(a module's shared fixture counts against the first test that uses it:
measure whole files, as the full suite does).
"""
from __future__ import annotations

import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable

DURATIONS = Path(__file__).with_name("durations.json")


def load(path: Path = DURATIONS) -> tuple[float, dict[str, float]]:
    """(budget in s, {test id: seconds}) from ``path``; no file: no test is over."""
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return float("inf"), {}
    return float(doc["budget_s"]), {k: float(v) for k, v in doc["durations"].items()}


def over_budget(nodeid: str, marked_quick: bool, budget_s: float,
                durations: dict[str, float]) -> bool:
    """Whether the quick loop leaves ``nodeid`` to the full suite."""
    if marked_quick or "[quick" in nodeid:
        return False
    return durations.get(nodeid, 0.0) > budget_s


def junit_durations(files: Iterable[Path]) -> dict[str, float]:
    """{test id: seconds} from pytest's JUnit XML (setup, call and teardown together)."""
    out: dict[str, float] = {}
    for file in files:
        for case in ET.parse(file).getroot().iter("testcase"):
            module = case.get("classname", "").replace(".", "/")
            out[f"{module}.py::{case.get('name')}"] = round(float(case.get("time", 0.0)), 2)
    return out


def main(argv: list[str]) -> int:
    if not argv:
        print("usage: quick_loop.py JUNIT.xml [...]: merge their times into "
              f"{DURATIONS.name}", file=sys.stderr)
        return 1
    budget, durations = load()
    durations.update(junit_durations(Path(a) for a in argv))
    doc = {"budget_s": 1.0 if budget == float("inf") else budget,
           "about": "seconds per test on the 2-core development machine (test/quick_loop.py)",
           "durations": dict(sorted(durations.items()))}
    DURATIONS.write_text(json.dumps(doc, indent=1) + "\n")
    slow = sum(v > doc["budget_s"] for v in durations.values())
    print(f"{DURATIONS}: {len(durations)} tests, {slow} over {doc['budget_s']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
