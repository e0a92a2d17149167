"""Energy (Lyapunov) swing-up, the seed's eq. 7-8 in the consistent model (no rclpy).

With theta = 0 upright, the pendulum's energy relative to the upright
equilibrium, divided by d, is

    E/d = cos(theta) - 1 + theta_dot^2 / (2 omega^2),   omega^2 = d / a

and along the model dE/dt = -c theta_dot cos(theta) phi'' + (terms in
phi_dot^2), with phi'' of the sign of u. The Lyapunov function V = E^2
decreases for

    u = gain * sign(cos(theta) theta_dot (E/d - E_target))   (eq. 8, E_target = 0)

which is the seed's sign in this project's conventions (u > 0 accelerates
the arm forwards); test_swingup.py checks it in simulation. Hanging exactly
at rest the law gives 0, so a start kick of ``gain`` is given while the
pendulum is within 0.1 rad of hanging with |theta_dot| below ``kick_speed``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

_NEAR_HANGING_COS = -math.cos(0.1)


@dataclass(frozen=True)
class SwingUp:
    """The swing-up law.

    Parameters
    ----------
    gain : float
        Magnitude of the bang-bang command, u.
    omega : float
        Natural frequency of the pendulum, rad/s.
    kick_speed : float
        Below this |theta_dot|, near hanging, the start kick acts, rad/s.
    max_arm_speed : float
        Above this |phi_dot| no command accelerates the arm further, rad/s.
    energy_target : float
        The E/d the law drives to (0: exactly the upright energy). A small
        positive margin makes the pendulum pass the top with some speed even
        when the model's omega is off, so it still enters the catch region.
    """

    gain: float
    omega: float
    kick_speed: float = 0.05
    energy_target: float = 0.0
    max_arm_speed: float = math.inf

    def energy(self, theta: float, theta_dot: float) -> float:
        """E/d: 0 upright at rest, -2 hanging at rest (dimensionless)."""
        return math.cos(theta) - 1.0 + theta_dot * theta_dot / (2.0 * self.omega * self.omega)

    def command(self, theta: float, theta_dot: float, phi_dot: float = 0.0) -> float:
        """The swing-up command for (theta rad, theta_dot rad/s), arm at phi_dot rad/s, u.

        Beyond ``max_arm_speed`` a command that would speed the arm up
        further is withheld (0): without arm friction bang-bang pumping
        otherwise spins the arm up without bound.
        """
        c = math.cos(theta)
        if c < _NEAR_HANGING_COS and abs(theta_dot) < self.kick_speed:
            u = self.gain
        else:
            s = c * theta_dot * (self.energy(theta, theta_dot) - self.energy_target)
            u = self.gain * ((s > 0.0) - (s < 0.0))
        if abs(phi_dot) > self.max_arm_speed and u * phi_dot > 0.0:
            return 0.0
        return u
