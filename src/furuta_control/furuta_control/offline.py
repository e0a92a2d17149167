"""Closed loop without ROS: the same controller code on the plant model.

For tests, parameter sweeps and gap validation, where the graph's transport
adds nothing but time. The order of events per sample is the graph's: the
plant is measured, the controller answers, the plant integrates one period
with that command held.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from furuta_sim.plant import Plant

from .controller import BALANCE, Controller


@dataclass
class ClosedLoopRun:
    """Signals of a run, one row per sample (time s, angles rad, u in u units)."""

    t: np.ndarray
    measured: np.ndarray     # (n, 4) theta, theta_dot, phi, phi_dot as measured
    true: np.ndarray         # (n, 4) the plant's true state at the same instants
    u: np.ndarray
    mode: np.ndarray
    phi_offset: np.ndarray

    @property
    def catch_time(self) -> Optional[float]:
        """Time of the first sample in balance, s; None if never caught."""
        idx = np.flatnonzero(self.mode == BALANCE)
        return float(self.t[idx[0]]) if idx.size else None


def run_closed_loop(plant: Plant, controller: Controller, seconds: float, *,
                    reference: Callable[[float], float] = lambda t: 0.0,
                    stop: Optional[Callable[[float, np.ndarray], bool]] = None) -> ClosedLoopRun:
    """Run ``controller`` on ``plant`` for ``seconds`` (or until ``stop(t, x_true)``)."""
    n = int(round(seconds / plant.h))
    t = np.empty(n)
    measured = np.empty((n, 4))
    true = np.empty((n, 4))
    u = np.empty(n)
    mode = np.empty(n, dtype=int)
    offset = np.empty(n)
    k = 0
    for k in range(n):
        t[k] = plant.time
        true[k] = plant.state
        x = plant.measure()
        measured[k] = x
        out = controller.step(x, reference(plant.time))
        u[k], mode[k], offset[k] = out.u, out.mode, out.phi_offset
        plant.step(out.u)
        if stop is not None and stop(t[k], true[k]):
            k += 1
            break
    else:
        k = n
    return ClosedLoopRun(t[:k], measured[:k], true[:k], u[:k], mode[:k], offset[:k])
