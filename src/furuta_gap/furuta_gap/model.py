"""The nominal (or augmented) plant seen from a recording (no rclpy).

Two views of one plant description (a full set of ``furuta_sim`` plant
parameter values), both built on :mod:`furuta_sim`'s one model:

* :func:`one_step`: the simulator itself (``furuta_sim.plant.Plant``, its
  effects and stick-slip) started at each recorded state and advanced one
  sample with the recorded command. The difference from the next recorded
  state, mapped through the mass matrix, is the *residual*: the generalised
  force per joint (u units, torque g * r N m) the model misses.
* :func:`joint_forces`: the generalised force the model exerts on each joint
  during an interval, from the same effect objects evaluated over the whole
  recording at once. Differences of it between two plants predict how the
  residual changes when an effect is added; fitting them is fast, and the
  winner is then scored with :func:`one_step` again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from furuta_sim.effects import JointFriction
from furuta_sim.model import bias_torques, mass_matrix
from furuta_sim.plant_params import effects_from_values, pendulum_from_values, plant_from_values

from .data import Intervals

#: Longest Runge-Kutta step of the one-step predictions, s. One sample of
#: RK4 at 2.5 ms is within 1e-9 of the 1 ms the simulator uses by default.
_MAX_SUBSTEP_S = 0.0025

#: A joint counts as possibly stuck when its interval-mean measured velocity
#: is within this many noise standard deviations of zero.
_STUCK_SIGMAS = 3.0

#: Smallest per-sample residual standard deviation used as a weight, u
#: (a nominal model without sensor noise would otherwise weigh infinitely).
_MIN_SIGMA = 1e-6

PENDULUM, ARM = 0, 1
CHANNELS = ("pendulum", "arm")


@dataclass(frozen=True)
class Context:
    """Per-interval quantities shared by every plant evaluated on one recording."""

    intervals: Intervals
    theta: np.ndarray        # measured theta at the interval start, rad
    phi_mid: np.ndarray      # interval-mean measured phi, rad
    velocity: np.ndarray     # (m, 2) interval-mean measured (theta_dot, phi_dot), rad/s
    u_history: np.ndarray    # every sample's command (NaN unknown), u
    stuck: np.ndarray        # (m, 2) bool: velocity near zero for (pendulum, arm)

    @property
    def k(self) -> np.ndarray:
        return self.intervals.k

    def subset(self, rows: np.ndarray) -> "Context":
        """The same quantities for the intervals selected by ``rows`` (a mask or indices)."""
        iv = self.intervals
        return Context(Intervals(iv.recording, iv.k[rows], iv.h, iv.counts, iv.grid, iv.u_grid),
                       self.theta[rows],
                       self.phi_mid[rows], self.velocity[rows], self.u_history,
                       self.stuck[rows])

    def command(self, delay_samples: int) -> np.ndarray:
        """The command sent ``delay_samples`` before each interval, u (by time, not index)."""
        iv = self.intervals
        return iv.u_grid[iv.grid[self.k] - delay_samples]


def make_context(iv: Intervals, nominal: Mapping) -> Context:
    """The shared per-interval quantities of ``iv`` (noise levels from ``nominal``)."""
    x, k = iv.recording.x, iv.k
    velocity = 0.5 * (x[k][:, [1, 3]] + x[k + 1][:, [1, 3]])
    sigma_v = np.array([nominal["noise.theta_dot"], nominal["noise.phi_dot"]]) / math.sqrt(2.0)
    threshold = np.maximum(_STUCK_SIGMAS * sigma_v, 1e-4)
    return Context(iv, x[k, 0], 0.5 * (x[k, 2] + x[k + 1, 2]), velocity,
                   iv.recording.u, np.abs(velocity) < threshold)


def plant_values(values: Mapping, h: float) -> dict:
    """``values`` with the recording's sample period and enough substeps for it."""
    out = dict(values)
    out["sample_period_s"] = h
    out["substeps"] = max(1, math.ceil(h / _MAX_SUBSTEP_S - 1e-9))
    return out


def one_step(values: Mapping, ctx: Context) -> np.ndarray:
    """Residual of the simulator over the intervals of ``ctx``, shape (m, 2), u.

    Column 0 is the pendulum equation, column 1 the arm equation: the force
    that, added to the model over the interval, would make it land on the
    next recorded velocities.
    """
    iv = ctx.intervals
    rows = np.arange(iv.n)
    start = _Starts(values, ctx, rows)
    x = start.x
    predicted = np.empty((rows.size, 2))
    for j in range(rows.size):
        k = start.reset(j)
        start.plant.step(float(ctx.u_history[k]))
        state = start.plant.state
        predicted[j, 0] = state[1]
        predicted[j, 1] = state[3]
    plant = start.plant
    k = iv.k[rows]
    dv = x[k + 1][:, [1, 3]] - predicted
    p = plant.params
    m11, m12, m22 = mass_matrix(p, x[k, 0])
    scale = 1.0 / (p.g * iv.h)
    return np.column_stack([(m11 * dv[:, 0] + m12 * dv[:, 1]) * scale,
                            (m12 * dv[:, 0] + m22 * dv[:, 1]) * scale])


class _Starts:
    """The simulator of ``values``, put at the recorded (sensor-corrected) states of ``rows``.

    One place for what every prediction from a recording needs: the plant at
    the recording's period, the sensor offsets taken off the measured state,
    and an input delay's line filled with the commands sent before.
    """

    def __init__(self, values: Mapping, ctx: Context, rows: np.ndarray) -> None:
        iv = ctx.intervals
        self.plant = plant_from_values(plant_values(values, iv.h))
        sensors = self.plant.effects.sensors
        self.offsets = np.array([sensors.offset_theta, 0.0, sensors.offset_phi, 0.0])
        self.x = iv.recording.x - self.offsets
        self._k = iv.k[rows]
        delay = self.plant.effects.actuator.delay_samples
        self._pending = iv.history(rows, delay) if delay else None

    def reset(self, j: int) -> int:
        """Put the plant at the start of the j-th row; returns its sample index."""
        k = int(self._k[j])
        self.plant.reset(self.x[k], pending=self._pending[j] if self._pending is not None
                         else ())
        return k


def noise_sigma(values: Mapping, ctx: Context) -> np.ndarray:
    """Standard deviation of the residual that sensor noise alone gives, (m, 2), u.

    Velocity noise enters twice (the start state and the next one); the angle
    noise's share through gravity is below 1e-3 of it at the seed's levels.
    """
    p = pendulum_from_values(values)
    s_thd, s_phd = values["noise.theta_dot"], values["noise.phi_dot"]
    m11, m12, m22 = mass_matrix(p, ctx.theta - values["sensor.offset_theta"])
    scale = math.sqrt(2.0) / (p.g * ctx.intervals.h)
    sp = np.hypot(m11 * s_thd, m12 * s_phd) * scale
    sa = np.hypot(m12 * s_thd, m22 * s_phd) * scale
    return np.maximum(np.column_stack([sp, sa]), _MIN_SIGMA)


def _joint_force(friction: JointFriction, velocity: np.ndarray, required: np.ndarray,
                 stuck: np.ndarray) -> np.ndarray:
    """Friction a joint exerts, u: sliding curve, or what holds it where it may be stuck."""
    force = friction.sliding(velocity, np.sign(velocity))
    if friction.is_dry:
        band = friction.static_level
        hold = np.clip(required, friction.offset - band, friction.offset + band)
        force = np.where(stuck, hold, force)
    return force


def joint_forces(values: Mapping, ctx: Context) -> np.ndarray:
    """Generalised force of the plant ``values`` on (pendulum, arm) per interval, (m, 2), u.

    Rigid-body bias (gravity, Coriolis) at the sensor-corrected angle, the
    applied command after the actuator, the spring and the joint frictions.
    A possibly-stuck joint gets the friction that holds it (the force it would
    need, clipped to its breakaway band), as the simulator's stick-slip does.
    """
    p = pendulum_from_values(values)
    effects = effects_from_values(values)
    g = p.g
    theta = ctx.theta - effects.sensors.offset_theta
    phi = ctx.phi_mid - effects.sensors.offset_phi
    theta_dot, phi_dot = ctx.velocity[:, 0], ctx.velocity[:, 1]
    b1, b2 = bias_torques(p, theta, theta_dot, phi_dot)
    m11, m12, m22 = mass_matrix(p, theta)
    applied = effects.actuator.shape(ctx.command(effects.actuator.delay_samples))
    drive = applied + effects.spring.torque(phi)
    pend, arm = effects.pendulum_friction, effects.arm_friction
    f_pend_sliding = pend.sliding(theta_dot, np.sign(theta_dot))
    # Holding forces, u: what keeps a joint still with the other one moving.
    r1 = b1 / g - f_pend_sliding
    arm_required = b2 / g + drive - m12 * r1 / m11
    f_arm = _joint_force(arm, phi_dot, arm_required, ctx.stuck[:, ARM])
    r2 = b2 / g + drive - f_arm
    pend_required = b1 / g - m12 * r2 / m22
    f_pend = _joint_force(pend, theta_dot, pend_required, ctx.stuck[:, PENDULUM])
    return np.column_stack([b1 / g - f_pend, b2 / g + drive - f_arm])


def with_values(values: Mapping, changes: Mapping) -> dict:
    """A copy of ``values`` with ``changes`` applied (integers kept integers)."""
    out = dict(values)
    for key, value in changes.items():
        out[key] = int(round(value)) if isinstance(values.get(key), int) and not isinstance(
            values.get(key), bool) else float(value)
    return out


__all__ = ["ARM", "CHANNELS", "Context", "PENDULUM", "joint_forces", "make_context",
           "noise_sigma", "one_step", "plant_values", "with_values"]


def window_starts(ctx: Context, rows: np.ndarray, horizon: int) -> np.ndarray:
    """Rows (of ``ctx``) that start ``horizon`` consecutive usable intervals, not overlapping."""
    k = ctx.k
    chosen = []
    rows = np.asarray(rows)
    allowed = np.zeros(k.size, bool)
    allowed[rows] = True
    row = 0
    while row + horizon <= k.size:
        end = row + horizon - 1
        if allowed[row] and allowed[end] and k[end] - k[row] == horizon - 1:
            chosen.append(row)
            row += horizon
        else:
            row += 1
    return np.array(chosen, dtype=int)


def multi_step_error(values: Mapping, ctx: Context, starts: np.ndarray,
                     horizon: int) -> np.ndarray:
    """Open-loop prediction error of the angles over ``horizon`` samples, (w, horizon, 2), rad.

    From each start the simulator runs on the recorded commands; its measured
    (theta, phi), offsets included, is compared with the recording's.
    """
    start = _Starts(values, ctx, starts)
    x_meas, offsets, u = ctx.intervals.recording.x, start.offsets, ctx.u_history
    out = np.empty((starts.size, horizon, 2))
    for w in range(starts.size):
        k0 = start.reset(w)
        for j in range(horizon):
            start.plant.step(float(u[k0 + j]))
            th, _, ph, _ = start.plant.state
            target = x_meas[k0 + j + 1]
            out[w, j, 0] = math.remainder(th + offsets[0] - target[0], 2.0 * math.pi)
            out[w, j, 1] = ph + offsets[2] - target[2]
    return out
