"""Every node's parameter table, by node name (the source of params/*.yaml)."""
from __future__ import annotations

from furuta_common.params import ParamTable
from furuta_control.control_params import CONTROL_TABLE
from furuta_driver.driver_params import DRIVER_TABLE
from furuta_friction.estimator_params import ESTIMATOR_TABLE
from furuta_sim.plant_params import PLANT_TABLE

from furuta_recorder.recorder_params import RECORDER_TABLE

TABLES: dict[str, ParamTable] = {t.node: t for t in (PLANT_TABLE, DRIVER_TABLE, CONTROL_TABLE,
                                                     ESTIMATOR_TABLE, RECORDER_TABLE)}


def defaults_yaml(table: ParamTable) -> str:
    """The generated defaults file of one node, with its documentation as comments."""
    header = (f"# Defaults of the {table.node} node, generated from its parameter table by\n"
              f"# `furuta params --write params`; do not edit, override in another file.\n"
              + table.comments())
    return table.to_yaml(header=header)
