"""The signals of a run, one row per sample (no rclpy)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RunSignals:
    """What the run's topics carried, as arrays (one row per sample)."""

    t: np.ndarray            # sample stamps, s
    theta: np.ndarray        # measured, rad
    theta_dot: np.ndarray    # measured, rad/s
    phi: np.ndarray          # measured, rad (absolute)
    phi_dot: np.ndarray      # measured, rad/s
    mode: np.ndarray
    reference: np.ndarray    # rad, relative to the catch position
    phi_offset: np.ndarray   # rad
    u: np.ndarray
    status: np.ndarray       # the controller status rows
    true: np.ndarray         # (n, 4) the simulated plant's true state (NaN if none)
    estimate: np.ndarray     # friction estimate rows (FRICTION_ESTIMATE_LAYOUT)
