"""The Furuta pendulum's rigid-body model, written once (no rclpy).

State order is the seed's: ``x = (theta, theta_dot, phi, phi_dot)``, with
``theta`` the pendulum angle (rad, 0 upright, pi hanging) and ``phi`` the arm
angle (rad). The input ``u`` is the seed's normalised motor command: the arm
torque is ``g * u`` (N m), as in eq. 3 where B carries g.

Choice of model (see README, "The plant model")
------------------------------------------------
The seed's eq. 1 is not self-consistent: its two equations use different
inertias (Jp + M l^2 and Jp + m l^2) and its energy (eq. 7) does not match
its linearisation (d = l g (M + m/2)). This module uses the one Lagrangian

    T = a/2 theta_dot^2 + c cos(theta) theta_dot phi_dot
        + 1/2 (b + a sin^2 theta) phi_dot^2
    V = d (cos(theta) + 1)

with the seed's a = Jp + M l^2, b = J + M r^2 + m r^2, c = M r l and
d = l g (M + m/2). Its Euler-Lagrange equations are

    a (theta'' - phi'^2 sin cos) + c cos(theta) phi'' - d sin(theta) = tau_theta
    c cos(theta) theta'' - c theta'^2 sin(theta)
        + 2 a theta' phi' sin cos + (b + a sin^2 theta) phi'' = tau_phi

which conserve T + V when the joint torques are zero and linearise at the
upright point exactly to the seed's eq. 3. V is measured from hanging at
rest, so the total energy is zero there and positive everywhere else.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Mapping, Tuple

import numpy as np

#: Standard gravity used by the seed's printed matrices (eq. 5 and 6 come out
#: to their digits with 9.81, not with the 9.8 of the text; NOTES.md).
G_SEED = 9.81

State = Tuple[float, float, float, float]


@dataclass(frozen=True)
class PendulumParameters:
    """Physical parameters of the pendulum (the seed's section 4).

    Parameters
    ----------
    l : float
        Pendulum length, m.
    r : float
        Arm length, m.
    M : float
        Mass of the weight at the pendulum's end, kg.
    J : float
        Arm moment of inertia, kg m^2.
    Jp : float
        Pendulum moment of inertia, kg m^2.
    m : float
        Pendulum rod mass, kg.
    g : float
        Gravity, m/s^2.
    """

    l: float = 0.413
    r: float = 0.235
    M: float = 0.01
    J: float = 0.05
    Jp: float = 0.0009
    m: float = 0.02
    g: float = G_SEED

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"pendulum parameter {f.name} = {value} must be positive")

    @property
    def a(self) -> float:
        """Pendulum inertia about its joint, a = Jp + M l^2, kg m^2."""
        return self.Jp + self.M * self.l ** 2

    @property
    def b(self) -> float:
        """Arm inertia, b = J + M r^2 + m r^2, kg m^2."""
        return self.J + (self.M + self.m) * self.r ** 2

    @property
    def c(self) -> float:
        """Coupling inertia, c = M r l, kg m^2."""
        return self.M * self.r * self.l

    @property
    def d(self) -> float:
        """Gravity torque scale, d = l g (M + m/2), N m."""
        return self.l * self.g * (self.M + self.m / 2.0)

    @property
    def omega(self) -> float:
        """Natural frequency of small pendulum oscillations with the arm held, rad/s."""
        return math.sqrt(self.d / self.a)

    def scaled(self, **factors: float) -> "PendulumParameters":
        """A copy with named parameters multiplied by factors (``l=1.2``)."""
        return replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})

    @classmethod
    def from_mapping(cls, values: Mapping[str, float], prefix: str = "") -> "PendulumParameters":
        """Build from a mapping holding ``prefix + name`` keys; missing keys keep defaults."""
        kwargs = {f.name: float(values[prefix + f.name])
                  for f in fields(cls) if prefix + f.name in values}
        return cls(**kwargs)


def _sin_cos(theta):
    """sin and cos of a float (math, fast for the simulator) or of an array (numpy)."""
    if isinstance(theta, float):
        return math.sin(theta), math.cos(theta)
    return np.sin(theta), np.cos(theta)


def mass_matrix(p: PendulumParameters, theta):
    """Entries (m11, m12, m22) of the symmetric mass matrix at ``theta``, kg m^2.

    ``theta`` may be a float or an array (then every entry but m11 is an array);
    the gap analysis evaluates the same equations over whole recordings.
    """
    s, c = _sin_cos(theta)
    return p.a, p.c * c, p.b + p.a * s * s


def bias_torques(p: PendulumParameters, theta, theta_dot, phi_dot):
    """Coriolis, centrifugal and gravity terms moved to the right-hand side, N m.

    The equations of motion are ``M(theta) q'' = bias + tau``. Floats or arrays.
    """
    s, c = _sin_cos(theta)
    bias_theta = p.a * s * c * phi_dot * phi_dot + p.d * s
    bias_phi = p.c * s * theta_dot * theta_dot - 2.0 * p.a * s * c * theta_dot * phi_dot
    return bias_theta, bias_phi


def accelerations(p: PendulumParameters, theta: float, theta_dot: float, phi_dot: float,
                  tau_theta: float, tau_phi: float) -> Tuple[float, float]:
    """Joint accelerations (theta'', phi'') in rad/s^2 under joint torques in N m."""
    m11, m12, m22 = mass_matrix(p, theta)
    r1, r2 = bias_torques(p, theta, theta_dot, phi_dot)
    r1 += tau_theta
    r2 += tau_phi
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def derivative(p: PendulumParameters, x: State, u: float) -> State:
    """dx/dt of the frictionless plant for the command ``u`` (arm torque g u)."""
    theta, theta_dot, _, phi_dot = x
    thdd, phdd = accelerations(p, theta, theta_dot, phi_dot, 0.0, p.g * u)
    return theta_dot, thdd, phi_dot, phdd


def total_energy(p: PendulumParameters, x: State) -> float:
    """Kinetic plus potential energy, J; zero hanging at rest."""
    theta, theta_dot, _, phi_dot = x
    m11, m12, m22 = mass_matrix(p, theta)
    kinetic = 0.5 * (m11 * theta_dot ** 2 + 2.0 * m12 * theta_dot * phi_dot + m22 * phi_dot ** 2)
    return kinetic + potential_energy(p, theta)


def potential_energy(p: PendulumParameters, theta: float) -> float:
    """Potential energy d (cos theta + 1), J; zero hanging, 2 d upright."""
    return p.d * (math.cos(theta) + 1.0)


def pendulum_energy(p: PendulumParameters, theta: float, theta_dot: float) -> float:
    """The swing-up's energy E = d (cos theta - 1) + a theta_dot^2 / 2, J.

    Zero at the upright equilibrium, -2 d hanging at rest: the pendulum's own
    energy with the arm still (the consistent form of the seed's eq. 7).
    """
    return p.d * (math.cos(theta) - 1.0) + 0.5 * p.a * theta_dot ** 2


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi], rad."""
    wrapped = math.fmod(angle + math.pi, 2.0 * math.pi)
    if wrapped <= 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi
