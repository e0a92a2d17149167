"""Plant parameter values from the user's files (no rclpy)."""
from __future__ import annotations

from typing import Any, Sequence

from furuta_common.params import ParamError, load_yaml_parameters
from furuta_sim.plant_params import PLANT_TABLE

from .errors import RunError


def plant_values(files: Sequence[str] = (), overrides: dict[str, Any] | None = None) -> dict:
    """The checked plant parameter values of ``files`` (later wins) and overrides."""
    try:
        values = load_yaml_parameters(files, PLANT_TABLE.node)
        values.update(overrides or {})
        return PLANT_TABLE.resolve(values)
    except ParamError as exc:
        raise RunError(str(exc)) from None
