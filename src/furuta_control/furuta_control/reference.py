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
        # The fastest velocity from which the profile can still stop on the target.
        wanted = math.copysign(min(self.speed, math.sqrt(2.0 * self.accel * abs(error))), error)
        dv = self.accel * h
        self.velocity += min(max(wanted - self.velocity, -dv), dv)
        self.position += self.velocity * h
        if (target - self.position) * error < 0.0 and abs(self.velocity) <= dv:
            self.position, self.velocity = target, 0.0   # arrived: no chatter about it
        return self.position, self.velocity
