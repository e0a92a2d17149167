"""The ``balance`` scenario in two sizes, for the real-time graph runs.

The built-in ``balance`` runs 40 s in real time; its first 11 s hold the same
checks (the release at t = 0, the catch before 8 s, a balance phase after
it), so the quick loop runs the cut copy and the full suite (``slow``) the
whole 40 s.
"""
from pathlib import Path

import pytest
import yaml

from furuta_bringup.scenario import load_scenario

BALANCE = "balance"
QUICK_S = 11.0
#: ``@pytest.mark.parametrize("size", SIZES)``: quick in the quick loop, full marked slow.
SIZES = ["quick", pytest.param("full", marks=pytest.mark.slow)]


def balance_run(size: str, folder: Path) -> tuple[str, float]:
    """The ``--scenario`` argument of ``size`` and its duration, s: ``balance`` itself for
    full, for quick a copy of it cut at :data:`QUICK_S` (its phases cut there) in ``folder``."""
    full = load_scenario(BALANCE)
    if size == "full":
        return BALANCE, full.duration_s
    assert full.duration_s > QUICK_S and not full.events, "a cut copy of a longer, quiet run"
    phases = [{"name": p.name, "start_s": p.start_s, "end_s": min(p.end_s, QUICK_S)}
              for p in full.phases if p.start_s < QUICK_S]
    doc = {"name": f"{full.name}_short", "description": f"{full.name}, its first {QUICK_S:g} s",
           "duration_s": QUICK_S, "params": list(full.params), "phases": phases, "events": []}
    path = folder / f"{full.name}_short.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(path), QUICK_S
