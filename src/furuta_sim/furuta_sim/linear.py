"""Linearisation of the plant model and its discretisation (no rclpy).

The continuous model is the seed's eq. 3, but computed from the nonlinear
model in :mod:`furuta_sim.model` (its mass matrix and gravity stiffness at the
upright point), not typed in. Two discretisations are offered:

``zoh``
    exact zero-order hold, ``Ad = expm(A h)``, ``Bd = int_0^h expm(A s) ds B``
    (the seed's eq. 5);
``bilinear``
    the seed's Java approximation: ``Ad = (I + A h/2)(I - A h/2)^-1`` (eq. 4)
    and ``Bd = B h`` (eq. 6).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg import expm

from .model import PendulumParameters, mass_matrix

Method = Literal["zoh", "bilinear"]
METHODS: tuple[str, ...] = ("zoh", "bilinear")


class DiscretisationError(ValueError):
    """The sample period or method is not usable."""


@dataclass(frozen=True)
class LinearModel:
    """Continuous linear model x' = A x + B u about the upright point.

    Attributes
    ----------
    A : ndarray, shape (4, 4)
        State matrix, 1/s and 1/s^2 entries.
    B : ndarray, shape (4, 1)
        Input matrix, for u in the seed's normalised units.
    """

    A: np.ndarray
    B: np.ndarray


@dataclass(frozen=True)
class DiscreteModel:
    """Discrete linear model x[k+1] = Ad x[k] + Bd u[k] at sample period h (s)."""

    Ad: np.ndarray
    Bd: np.ndarray
    h: float
    method: str


def gravity_stiffness(p: PendulumParameters, theta: float) -> float:
    """d(gravity torque)/d(theta) = -V''(theta) = d cos(theta), N m/rad."""
    return p.d * np.cos(theta)


def linearise(p: PendulumParameters) -> LinearModel:
    """Linearise the nonlinear model at the upright equilibrium x = 0.

    At an equilibrium with zero velocity the velocity terms are quadratic and
    drop out, leaving ``M(0) q'' = K q + [0, g] u`` with ``K`` the gravity
    stiffness; hence ``A = [[0, I], [M^-1 K, 0]]`` in the seed's state order.
    """
    m11, m12, m22 = mass_matrix(p, 0.0)
    mass = np.array([[m11, m12], [m12, m22]])
    stiffness = np.array([[gravity_stiffness(p, 0.0), 0.0], [0.0, 0.0]])
    torque_per_u = np.array([0.0, p.g])
    acc_q = np.linalg.solve(mass, stiffness)     # (theta'', phi'') per (theta, phi)
    acc_u = np.linalg.solve(mass, torque_per_u)  # (theta'', phi'') per u
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[1, 0], A[1, 2] = acc_q[0]
    A[3, 0], A[3, 2] = acc_q[1]
    B = np.array([[0.0], [acc_u[0]], [0.0], [acc_u[1]]])
    return LinearModel(A=A, B=B)


def discretise(model: LinearModel, h: float, method: str = "zoh") -> DiscreteModel:
    """Discretise ``model`` at sample period ``h`` (s) with ``method``.

    Raises
    ------
    DiscretisationError
        If ``h`` is not a positive finite number or ``method`` is unknown.
    """
    if not (np.isfinite(h) and h > 0.0):
        raise DiscretisationError(f"sample period h = {h} s must be positive")
    A, B = model.A, model.B
    n, m = B.shape
    if method == "zoh":
        block = np.zeros((n + m, n + m))
        block[:n, :n] = A * h
        block[:n, n:] = B * h
        phi = expm(block)
        return DiscreteModel(Ad=phi[:n, :n], Bd=phi[:n, n:], h=h, method=method)
    if method == "bilinear":
        eye = np.eye(n)
        Ad = (eye + 0.5 * h * A) @ np.linalg.inv(eye - 0.5 * h * A)
        return DiscreteModel(Ad=Ad, Bd=B * h, h=h, method=method)
    raise DiscretisationError(f"unknown discretisation method {method!r}: use zoh or bilinear")


def discrete_model(p: PendulumParameters, h: float, method: str = "zoh") -> DiscreteModel:
    """Linearise ``p`` at the upright point and discretise at ``h`` (s)."""
    return discretise(linearise(p), h, method)
