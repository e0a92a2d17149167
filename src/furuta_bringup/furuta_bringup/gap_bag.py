"""From a bag (or a closed-loop re-run of it) to the gap analysis' inputs (no rclpy)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from furuta_common.params import ParamError, flatten
from furuta_gap.data import Recording
from furuta_gap.errors import GapError

from furuta_control.control_params import CONTROL_TABLE
from furuta_gap.diagnose import NullRecorder

from .bagfile import BagContents, BagError, read_bag
from .analysis import scenario_of, signals_from_bag


def recording_from_bag(path: Path | str) -> tuple[Recording, BagContents]:
    """The states, commands and modes of a contract bag, as a :class:`Recording`.

    Raises
    ------
    BagError
        The bag cannot be read, lacks a contract topic, or is too short.
    """
    bag = read_bag(path)
    signals, facts = signals_from_bag(bag)
    x = np.column_stack([signals.theta, signals.theta_dot, signals.phi, signals.phi_dot])
    try:
        rec = Recording(signals.t, x, signals.u.astype(float), signals.mode.astype(int),
                        facts={"duplicate_states": facts["duplicate_states"],
                               "mode_inferred": bool(facts.get("mode_inferred", False))})
    except GapError as exc:
        raise BagError(f"{path}: {exc}") from None
    if not np.isfinite(rec.u).any():
        raise BagError(f"{path}: no command on {', '.join(bag.counts)} matches a joint state")
    return rec, bag


def null_of_bag(bag: BagContents, rec: Recording) -> tuple[Optional[NullRecorder], str]:
    """The broad family's null for a bag (:func:`furuta_bringup.gap_offline.null_recorder`).

    Its scenario played in process with its own controller values, at its
    sample period; (None, why) for a bag that holds no scenario (a rig's
    imported log) or one that cannot be run in process.
    """
    from .gap_offline import null_recorder, scenario_changes
    scenario = scenario_of(bag)
    if scenario is None:
        return None, "the bag holds no scenario to play again"
    try:
        scenario_changes(scenario)
    except ValueError as exc:
        return None, str(exc)
    controller = (recorded_node_values(bag) or {}).get(CONTROL_TABLE.node, {})
    return null_recorder(scenario=scenario, h=rec.sample_period,
                         controller_values=controller), ""


def recorded_node_values(bag: BagContents) -> Optional[dict[str, dict]]:
    """Every node's parameter values stored in one of this project's bags (None if absent)."""
    text = bag.custom_data.get("params")
    if not text:
        return None
    try:
        doc = yaml.safe_load(text) or {}
        return {node: flatten(section.get("ros__parameters", {}))
                for node, section in doc.items() if isinstance(section, dict)}
    except (ParamError, AttributeError, yaml.YAMLError):
        return None
