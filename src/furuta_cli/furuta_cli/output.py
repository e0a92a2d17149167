"""How every verb reports: human text, or exactly one JSON object with --json."""
from __future__ import annotations

import json
import math
import sys
from typing import Any, Callable

import numpy as np

from furuta_common.errors import UserError


class CliError(UserError):
    """A failure the user can act on, found by a verb; printed as one line, exit code 1."""


def jsonable(value: Any) -> Any:
    """Numpy arrays and scalars to lists and floats; NaN and inf to null."""
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def emit(result: dict, as_json: bool, human: Callable[[dict], str]) -> None:
    """Print ``result`` as one JSON object, or as ``human(result)``."""
    if as_json:
        sys.stdout.write(json.dumps(jsonable(result)) + "\n")
    else:
        sys.stdout.write(human(result).rstrip() + "\n")
    sys.stdout.flush()


def matrix_text(name: str, matrix: np.ndarray, digits: int = 4) -> str:
    """A matrix as aligned rows under its name."""
    rows = np.atleast_2d(matrix)
    width = max(len(f"{v:.{digits}f}") for v in rows.ravel())
    lines = [f"{name} ="]
    for row in rows:
        lines.append("  [" + "  ".join(f"{v:{width}.{digits}f}" for v in row) + "]")
    return "\n".join(lines)
