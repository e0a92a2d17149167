"""From a bag to the gap analysis' inputs: its recording and its nodes' values (no rclpy)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from furuta_bag.bagfile import BagContents, BagError, read_bag
from furuta_common.params import ParamError, flatten
from furuta_gap.data import Recording
from furuta_gap.errors import GapError

from .analyze import signals_from_bag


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
