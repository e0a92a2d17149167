"""Every node's parameter table, by node name (the source of params/*.yaml)."""
from __future__ import annotations

from typing import Mapping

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


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _range(spec) -> str:
    if spec.choices:
        return ", ".join(f"`{c}`" for c in spec.choices)
    return spec.range_text()


def _when(spec) -> str:
    if spec.read_only:
        return "at start"
    return "inactive only" if spec.fixed_while_active else "live"


def parameters_markdown(tables: Mapping[str, ParamTable] = TABLES) -> str:
    """docs/parameters.md: every node's table as Markdown (``furuta params --doc``)."""
    lines = ["# The nodes' parameters", "",
             "Generated from each node's parameter table by `furuta params --doc "
             "docs/parameters.md`; do not edit (a test fails when it is stale). "
             "*when*: `live` through the parameter services (`ros2 param set`), `at start` "
             "only (read-only), `inactive only` while the driver is not active.", ""]
    for node, table in tables.items():
        lines += [f"## {node}", "", "| name | default | unit | range | when | description |",
                  "|---|---|---|---|---|---|"]
        for spec in table:
            lines.append(f"| `{spec.name}` | `{_cell(spec.default)}` | {_cell(spec.unit)} | "
                         f"{_cell(_range(spec))} | {_when(spec)} | {_cell(spec.description)} |")
        lines.append("")
    return "\n".join(lines)
