"""The ``balance`` scenario cut short, for the quick size of the real-time graph runs.

The built-in ``balance`` runs 40 s in real time; its first 15 s hold the same
checks (the release at t = 0, the catch before 8 s, a balance phase after
it), so the quick loop runs the cut copy and the full suite (``slow``) the
whole 40 s.
"""
from pathlib import Path

import yaml

from furuta_bringup.scenario import load_scenario

BALANCE = "balance"


def short_balance(folder: Path, seconds: float = 15.0) -> Path:
    """``balance`` ending at ``seconds`` (its phases cut there), s: a scenario file in
    ``folder``."""
    full = load_scenario(BALANCE)
    assert full.duration_s > seconds and not full.events, "a cut copy of a longer, quiet run"
    phases = [{"name": p.name, "start_s": p.start_s, "end_s": min(p.end_s, seconds)}
              for p in full.phases if p.start_s < seconds]
    doc = {"name": f"{full.name}_short", "description": f"{full.name}, its first {seconds:g} s",
           "duration_s": seconds, "params": list(full.params), "phases": phases, "events": []}
    path = folder / f"{full.name}_short.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path
