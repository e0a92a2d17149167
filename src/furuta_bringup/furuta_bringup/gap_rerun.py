"""Closed-loop check of a diagnosis: re-run the recorded scenario in the simulator.

The bag's own scenario, seed and node parameters are played again on the
node graph twice, once with the nominal plant and once with the augmented
one, and each run's metrics (catch time; per phase the arm's RMS, peak to
peak, limit-cycle frequency and amplitude) are compared with the recording.
Only this project's bags carry a scenario; for others the check is skipped
with the reason.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping, Optional

from furuta_sim.plant_params import PLANT_TABLE

from furuta_analysis.analyze import analyze_bag, scenario_of
from furuta_bag.bagfile import BagContents
from furuta_analysis.gap_input import recorded_node_values
from .runner import CONTROLLER_NODE, ESTIMATOR_NODE, RunOptions, run_graph
from .tables import TABLES

_PHASE_METRICS = ("phi_rms", "phi_p2p", "limit_cycle_hz", "limit_cycle_amplitude")


def closed_loop(bag: BagContents, plants: Mapping[str, Mapping], work: Path,
                progress: Callable[[str], None]) -> dict:
    """Re-run ``bag``'s scenario with each plant of ``plants`` (label -> values); compare."""
    scenario = scenario_of(bag)
    nodes = recorded_node_values(bag)
    if scenario is None or nodes is None:
        return {"skipped": "the bag holds no scenario and node parameters to re-run "
                           "(not recorded by furuta run)"}
    seed = int(bag.custom_data.get("seed", "0") or 0)
    recorded = analyze_bag(bag.path)
    runs = {}
    for label, values in plants.items():
        progress(f"gap: re-running {scenario.name} (seed {seed}) with the {label} plant")
        params = work / f"{label}_params.yaml"
        params.write_text("\n".join(
            [TABLES[n].to_yaml(TABLES[n].resolve(nodes.get(n, {})))
             for n in (CONTROLLER_NODE, ESTIMATOR_NODE)] + [PLANT_TABLE.to_yaml(values)]))
        bag_path = work / label
        run_graph(RunOptions(scenario=scenario, run_dir=work / f"{label}.run",
                             param_files=[str(params)], seed=seed, lockstep=True,
                             bag_path=bag_path))
        runs[label] = analyze_bag(bag_path)
    return compare(recorded, runs)


def compare(recorded: dict, runs: Mapping[str, dict]) -> dict:
    """Each metric as recorded and as re-run, with the re-runs' errors."""
    rows = [_row("catch_time_s", recorded["catch_time_s"],
                 {k: r["catch_time_s"] for k, r in runs.items()})]
    for i, phase in enumerate(recorded["phases"]):
        for m in _PHASE_METRICS:
            rows.append(_row(f"{phase['name']}.{m}", phase.get(m),
                             {k: r["phases"][i].get(m) for k, r in runs.items()
                              if i < len(r["phases"])}))
    out: dict = {"metrics": rows, "bags": {k: r["bag_path"] for k, r in runs.items()}}
    labels = list(runs)
    if len(labels) == 2:
        before, after = labels
        rel = [(r["relative_error"].get(before), r["relative_error"].get(after)) for r in rows]
        rel = [(b, a) for b, a in rel if b is not None and a is not None]
        total_b = sum(b for b, _ in rel)
        out["relative_error_" + before] = total_b
        out["relative_error_" + after] = sum(a for _, a in rel)
        out["reduction"] = 1.0 - out["relative_error_" + after] / total_b if total_b > 0 else None
    return out


def _row(name: str, recorded: Optional[float], values: Mapping[str, Optional[float]]) -> dict:
    rel = {}
    for k, v in values.items():
        if recorded is not None and v is not None:
            rel[k] = abs(v - recorded) / max(abs(recorded), 1e-9)
    return {"metric": name, "recorded": recorded, **{k: v for k, v in values.items()},
            "relative_error": rel}
