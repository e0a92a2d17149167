"""The seed's friction models as linear regressions f = phi(v)' beta (no rclpy).

| model | regressor phi(v) | beta | seed |
|---|---|---|---|
| ``coulomb`` | [sign v] | [fc] | eq. 12, 14 |
| ``coulomb_viscous`` | [sign v, v] | [fc, fv] | eq. 13, 15 |
| ``coulomb_offset`` | [sign v, 1] | [fc, fo] | eq. 18 |
| ``coulomb_viscous_offset`` | [sign v, v, 1] | [fc, fv, fo] | eq. 19 |

f is in u units (the command's scale), v is the arm velocity in rad/s. The
same definitions serve the estimator's regression and the controller's
compensation, so the two can never disagree on what a coefficient means.
"""
from __future__ import annotations

import math
from typing import Sequence

#: Model name -> names of its coefficients, in regressor order.
FRICTION_MODELS: dict[str, tuple[str, ...]] = {
    "coulomb": ("coulomb",),
    "coulomb_viscous": ("coulomb", "viscous"),
    "coulomb_offset": ("coulomb", "offset"),
    "coulomb_viscous_offset": ("coulomb", "viscous", "offset"),
}

_TERMS = {
    "coulomb": lambda v: float(v > 0.0) - float(v < 0.0),
    "viscous": lambda v: v,
    "offset": lambda v: 1.0,
}


def regressor(model: str, velocity: float) -> list[float]:
    """phi(v) of ``model`` at arm velocity ``velocity`` (rad/s).

    Raises
    ------
    ValueError
        For an unknown model name.
    """
    try:
        names = FRICTION_MODELS[model]
    except KeyError:
        raise ValueError(f"unknown friction model {model!r}: use one of "
                         + ", ".join(FRICTION_MODELS)) from None
    return [float(_TERMS[name](velocity)) for name in names]


def evaluate(model: str, coefficients: Sequence[float], velocity: float) -> float:
    """The friction phi(v)' beta predicted by ``model`` at ``velocity``, u."""
    phi = regressor(model, velocity)
    if len(coefficients) != len(phi):
        raise ValueError(f"{model} has {len(phi)} coefficients, got {len(coefficients)}")
    value = sum(p * c for p, c in zip(phi, coefficients))
    return value if math.isfinite(value) else 0.0
