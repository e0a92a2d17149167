"""The arm reference as a profile with bounded speed and acceleration (no rclpy).

A step of the requested reference becomes a trapezoidal move: the profile
accelerates at most ``accel`` toward the target, cruises at most ``speed``
and brakes so as to stop on the target. At the catch the profile starts at
the arm's own velocity, so the LQR does not try to stop a moving arm in one
sample (which saturates the command and drops the pendulum); the arm is
brought back to the reference smoothly instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ReferenceProfile:
    """Position r (rad) and velocity r_dot (rad/s) of the tracked arm reference."""

    speed: float = math.inf      # rad/s
    accel: float = math.inf      # rad/s^2
    position: float = 0.0
    velocity: float = 0.0

    def start(self, position: float = 0.0, velocity: float = 0.0) -> None:
        """Restart the profile at (position, velocity)."""
        self.position, self.velocity = position, velocity

    def advance(self, target: float, h: float) -> tuple[float, float]:
        """Move one period h (s) toward ``target`` (rad); return (r, r_dot)."""
        error = target - self.position
        if math.isinf(self.accel):
            step = min(max(error, -self.speed * h), self.speed * h)
            self.position += step
            self.velocity = step / h
            return self.position, self.velocity
        # The fastest velocity from which the discrete profile (position moved
        # by the new velocity times h) can still stop on the target: the
        # stopping distance is v^2 / (2a) + v h / 2, not the continuous v^2 / (2a).
        dv = self.accel * h
        braking = -0.5 * dv + math.sqrt(0.25 * dv * dv + 2.0 * self.accel * abs(error))
        wanted = math.copysign(min(self.speed, braking), error)
        previous = self.velocity
        self.velocity += min(max(wanted - previous, -dv), dv)
        moved = self.position + self.velocity * h
        if (target - moved) * error <= 0.0 and abs(self.velocity) <= dv:
            # Reaches the target within this step slowly enough to stop in
            # one: land on it (the target is rarely on the profile's lattice,
            # and rounding must not make it pass or chatter about it). The
            # velocity drops to zero now if the accel limit allows, else next step.
            self.position = target
            if abs(previous) <= dv:
                self.velocity = 0.0
            return target, self.velocity
        self.position = moved
        return self.position, self.velocity
