"""The simulated plant: the model, its effects and a fixed-step integrator.

Integration
-----------
One sample period h is split into ``substeps`` equal steps of classical
fourth-order Runge-Kutta (global error O(hs^4), hs = h / substeps). With the
default h = 10 ms and 10 substeps the state after 5 s of a free large swing
is within 1e-9 of a tight adaptive reference (6.5e-11 measured), the
observed order is 4.0, and the energy of the frictionless plant drifts by
less than 1e-11 relative over 20 s. A whirl far outside the controller's
range (the arm spun to 94 rad/s by u = 0.1 held for 5 s) is within 2e-6 rad
(``test/test_plant_integration.py`` measures all of these).

The sign discontinuity of dry friction is not smoothed. Each joint with a
Coulomb or stiction level is in one of three modes, held fixed during a
Runge-Kutta step so that every stage sees a smooth right-hand side:

* sliding forwards or backwards: the friction is the sliding curve with that
  sign (:meth:`JointFriction.sliding`);
* stuck: the joint's acceleration is zero and its friction is what holds it.

After each step, a sliding joint whose velocity changed sign marks an event:
the step is redone up to the zero crossing (located by linear interpolation
of the velocity), the velocity set to exactly zero, and the joint sticks if
the friction needed to hold it lies inside the breakaway band, else slides
the other way. A stuck joint is released, in the direction of the net
torque, as soon as the holding friction it needs leaves the band. This is
Karnopp's stick-slip model with event location, so stiction holds the arm
exactly still below breakaway and releases it above.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from .effects import PlantEffects
from .model import PendulumParameters, State, bias_torques, mass_matrix

#: Hanging at rest: theta = pi, every velocity zero.
HANGING_AT_REST: State = (math.pi, 0.0, 0.0, 0.0)

_MAX_EVENTS_PER_STEP = 8


class Plant:
    """The Furuta pendulum with effects, advanced one sample at a time.

    Parameters
    ----------
    params : PendulumParameters
        Physical parameters.
    effects : PlantEffects
        Friction, spring, actuator and sensor effects.
    h : float, keyword-only
        Sample period, s.
    substeps : int, keyword-only
        Runge-Kutta steps per sample.
    seed : int, keyword-only
        Seed of the measurement noise generator.
    initial_state : sequence of 4 float, keyword-only
        (theta, theta_dot, phi, phi_dot) at t = 0, rad and rad/s.
    """

    def __init__(self, params: PendulumParameters, effects: Optional[PlantEffects] = None, *,
                 h: float = 0.01, substeps: int = 10, seed: int = 0,
                 initial_state: Sequence[float] = HANGING_AT_REST) -> None:
        self.params = params
        self.effects = effects if effects is not None else PlantEffects()
        self.h = h
        self.substeps = substeps
        self._seed = seed
        self.reset(initial_state)

    # ------------------------------------------------------------------ state
    def reset(self, state: Sequence[float] = HANGING_AT_REST, seed: Optional[int] = None, *,
              pending: Sequence[float] = ()) -> None:
        """Put the plant at ``state`` at t = 0 and restart the noise generator.

        ``pending`` are commands already sent but not yet applied (an input
        delay's line, oldest first); missing ones are zero. Predictions from a
        recorded state (the gap analysis) pass the recorded commands here.
        """
        if len(state) != 4 or not all(math.isfinite(v) for v in state):
            raise ValueError(f"initial state must be 4 finite numbers, got {list(state)}")
        if seed is not None:
            self._seed = seed
        self.state: State = tuple(float(v) for v in state)  # type: ignore[assignment]
        self.time = 0.0
        self.samples = 0
        self.applied_input = 0.0
        self.rng = np.random.default_rng(self._seed)
        delay = self.effects.actuator.delay_samples
        line = [float(v) for v in pending][-delay:] if delay else []
        self._delay_line: deque[float] = deque([0.0] * (delay - len(line)) + line)
        self._modes = [self._initial_mode(0), self._initial_mode(1)]

    def configure(self, effects: PlantEffects, *, h: Optional[float] = None,
                  substeps: Optional[int] = None) -> None:
        """Change the effects (and h, substeps) in flight; the state is kept."""
        delay = effects.actuator.delay_samples
        line = list(self._delay_line)
        if delay < len(line):
            line = line[len(line) - delay:]
        else:
            line = [0.0] * (delay - len(line)) + line
        self._delay_line = deque(line)
        self.effects = effects
        if h is not None:
            self.h = h
        if substeps is not None:
            self.substeps = substeps
        self._modes = [self._initial_mode(j) if self._modes[j] == 0 else self._modes[j]
                       for j in (0, 1)]

    def measure(self) -> State:
        """The sensors' reading of the current state (noise drawn now)."""
        return self.effects.sensors.measure(self.state, self.rng)

    @property
    def stuck(self) -> tuple[bool, bool]:
        """Whether (pendulum, arm) joints are stuck by friction now."""
        return self._modes[0] == 0, self._modes[1] == 0

    # --------------------------------------------------------------- stepping
    def step(self, command: float) -> None:
        """Apply ``command`` (u) as a zero-order hold for one sample period h."""
        if not math.isfinite(command):
            raise ValueError(f"command {command} is not finite")
        if self.effects.actuator.delay_samples:
            self._delay_line.append(command)
            command = self._delay_line.popleft()
        u = self.effects.actuator.shape(command)
        self.applied_input = u
        dt = self.h / self.substeps
        x = self.state
        for _ in range(self.substeps):
            x = self._advance(x, dt, u)
        self.state = x
        self.samples += 1
        self.time += self.h

    def run(self, commands: Sequence[float]) -> np.ndarray:
        """Step through ``commands``; return the true states after each step, shape (n, 4)."""
        out = np.empty((len(commands), 4))
        for k, u in enumerate(commands):
            self.step(u)
            out[k] = self.state
        return out

    # ------------------------------------------------------------ integration
    def _frictions(self):
        return self.effects.pendulum_friction, self.effects.arm_friction

    def _initial_mode(self, joint: int) -> int:
        velocity = self.state[1] if joint == 0 else self.state[3]
        if velocity > 0.0:
            return 1
        if velocity < 0.0:
            return -1
        return 0 if self._frictions()[joint].is_dry else 1

    def _torques(self, x: State, u: float, modes) -> tuple[float, float, float, float, float]:
        """Joint torques (N m) for given modes, plus mass matrix entries."""
        theta, theta_dot, phi, phi_dot = x
        pend, arm = self._frictions()
        g = self.params.g
        tau_theta = 0.0 if modes[0] == 0 else -g * pend.sliding(theta_dot, modes[0])
        drive = u + self.effects.spring.torque(phi)
        tau_phi = g * drive if modes[1] == 0 else g * (drive - arm.sliding(phi_dot, modes[1]))
        m11, m12, m22 = mass_matrix(self.params, theta)
        b1, b2 = bias_torques(self.params, theta, theta_dot, phi_dot)
        return b1 + tau_theta, b2 + tau_phi, m11, m12, m22

    def _rhs(self, x: State, u: float, modes) -> State:
        r1, r2, m11, m12, m22 = self._torques(x, u, modes)
        if modes[0] != 0 and modes[1] != 0:
            det = m11 * m22 - m12 * m12
            thdd, phdd = (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
        elif modes[1] == 0 and modes[0] != 0:
            thdd, phdd = r1 / m11, 0.0
        elif modes[0] == 0 and modes[1] != 0:
            thdd, phdd = 0.0, r2 / m22
        else:
            thdd = phdd = 0.0
        return (x[1] if modes[0] else 0.0, thdd, x[3] if modes[1] else 0.0, phdd)

    def _holding_friction(self, x: State, u: float, joint: int, modes) -> float:
        """Friction (u) that keeps ``joint`` at zero acceleration, the other in its mode."""
        held = list(modes)
        held[joint] = 0
        r1, r2, m11, m12, m22 = self._torques(x, u, held)
        other = 1 - joint
        if held[other] != 0:
            other_acc = (r2 / m22) if other == 1 else (r1 / m11)
        else:
            other_acc = 0.0
        if joint == 1:      # arm: m12 thdd = r2 - g f
            return (r2 - m12 * other_acc) / self.params.g
        return (r1 - m12 * other_acc) / self.params.g  # pendulum: m12 phdd = r1 - g f

    def _decide(self, x: State, u: float, joint: int) -> int:
        """Mode of a joint at zero velocity: stuck (0) or sliding direction (+-1)."""
        friction = self._frictions()[joint]
        required = self._holding_friction(x, u, joint, self._modes)
        if friction.holds(required):
            return 0
        return 1 if required > friction.offset else -1

    def _advance(self, x: State, dt: float, u: float) -> State:
        frictions = self._frictions()
        for joint in (0, 1):
            if self._modes[joint] == 0:
                self._modes[joint] = self._decide(x, u, joint)
        events = 0
        while True:
            modes = tuple(self._modes)
            x1 = self._rk4(x, dt, u, modes)
            crossing = None
            for joint, vel_index in ((0, 1), (1, 3)):
                if modes[joint] != 0 and frictions[joint].is_dry and x1[vel_index] * modes[joint] < 0.0:
                    v0, v1 = x[vel_index], x1[vel_index]
                    alpha = v0 / (v0 - v1) if v0 != v1 else 0.0
                    alpha = min(max(alpha, 0.0), 1.0)
                    if crossing is None or alpha < crossing[1]:
                        crossing = (joint, alpha)
            if crossing is None:
                return x1
            joint, alpha = crossing
            vel_index = 1 if joint == 0 else 3
            if events >= _MAX_EVENTS_PER_STEP:
                x1 = list(x1)
                x1[vel_index] = 0.0
                x1 = tuple(x1)
                self._modes[joint] = self._decide(x1, u, joint)
                return x1
            xe = list(self._rk4(x, alpha * dt, u, modes)) if alpha > 0.0 else list(x)
            xe[vel_index] = 0.0
            x = tuple(xe)
            self._modes[joint] = self._decide(x, u, joint)
            dt *= 1.0 - alpha
            events += 1
            if dt <= 0.0:
                return x

    def _rk4(self, x: State, dt: float, u: float, modes) -> State:
        f = self._rhs
        k1 = f(x, u, modes)
        k2 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k1)), u, modes)
        k3 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k2)), u, modes)
        k4 = f(tuple(xi + dt * ki for xi, ki in zip(x, k3)), u, modes)
        return tuple(xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                     for xi, a, b, c, d in zip(x, k1, k2, k3, k4))  # type: ignore[return-value]


def with_effects(plant: Plant, **parts) -> PlantEffects:
    """The plant's effects with some parts replaced (``arm_friction=...``)."""
    return replace(plant.effects, **parts)
