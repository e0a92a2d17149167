"""Recursive least squares with forgetting, and the seed's friction regression (no rclpy).

RLS (the seed's eq. 20-22) in a numerically robust form:

    eps_k  = y_k - phi_k' beta_{k-1}
    K_k    = P_{k-1} phi_k / (lambda + phi_k' P_{k-1} phi_k)
    beta_k = beta_{k-1} + K_k eps_k
    P_k    = (P_{k-1} - K_k phi_k' P_{k-1}) / lambda,  then symmetrised

Guard against covariance windup. Without excitation (the arm still, or its
velocity of one sign) P grows as lambda^-k in the directions the regressor
does not visit, and the next burst of data then throws the estimate far
off: the seed saw runaway and negative coefficients. Two guards, both
stated as parameters:

* a regressor dead zone: a sample is used only when the arm moves faster
  than ``min_speed`` (below it the sign of a noisy velocity is a coin toss
  and a stuck arm's friction is not on the Coulomb curve); no update means
  no forgetting, so an idle estimator keeps its P;
* a trace bound: after each update, if trace(P) exceeds ``max_trace`` it is
  scaled back to it, which bounds the gain in every direction while keeping
  P's shape (a constant-trace algorithm when it binds).

The friction regression (eq. 16-17): with the shared discrete model,
``x_k = Ad x_{k-1} + Bd (u_{k-1} - f)``, so one row r of the state gives the
measurement ``y = (Ad x_{k-1} + Bd u_{k-1} - x_k)_r / Bd_r`` of f, in u.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .models import FRICTION_MODELS, regressor


class EstimatorError(ValueError):
    """Bad estimator settings; the message names the setting."""


@dataclass(frozen=True)
class RLSSettings:
    """Settings of the recursive least squares.

    Parameters
    ----------
    forgetting : float
        lambda, in (0, 1].
    initial : sequence of float
        beta_0, one per coefficient of the model.
    initial_covariance : float
        P_0 = initial_covariance * I, > 0.
    max_trace : float
        Trace bound of P (the anti-windup guard), > 0.
    """

    forgetting: float = 0.9999
    initial: Sequence[float] = (0.0,)
    initial_covariance: float = 1.0
    max_trace: float = 10.0

    def __post_init__(self) -> None:
        if not 0.0 < self.forgetting <= 1.0:
            raise EstimatorError(f"forgetting factor lambda = {self.forgetting} must be in (0, 1]")
        if not (self.initial_covariance > 0.0 and math.isfinite(self.initial_covariance)):
            raise EstimatorError("initial covariance must be positive")
        if not self.max_trace > 0.0:
            raise EstimatorError("max_trace must be positive")


class RecursiveLeastSquares:
    """RLS with forgetting, symmetric covariance and a trace bound."""

    def __init__(self, settings: RLSSettings) -> None:
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        """Back to beta_0 and P_0."""
        n = len(self.settings.initial)
        self.beta = np.array(self.settings.initial, dtype=float)
        self.P = np.eye(n) * self.settings.initial_covariance
        self.updates = 0
        self.last_error = 0.0

    def update(self, phi: Sequence[float], y: float) -> float:
        """One RLS step with regressor ``phi`` and measurement ``y``; returns the prior error."""
        phi_v = np.asarray(phi, dtype=float)
        lam = self.settings.forgetting
        P_phi = self.P @ phi_v
        denominator = lam + float(phi_v @ P_phi)
        gain = P_phi / denominator
        error = float(y - phi_v @ self.beta)
        self.beta = self.beta + gain * error
        P = (self.P - np.outer(gain, P_phi)) / lam
        P = 0.5 * (P + P.T)
        trace = float(np.trace(P))
        if trace > self.settings.max_trace:
            P *= self.settings.max_trace / trace
        self.P = P
        self.updates += 1
        self.last_error = error
        return error


@dataclass(frozen=True)
class FrictionRegression:
    """The measurement of f from two samples and the command between them (eq. 17).

    Parameters
    ----------
    Ad, Bd : ndarray
        The shared discrete model at the sample period.
    row : int
        State row used: 0 theta, 1 theta_dot, 2 phi, 3 phi_dot.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    row: int = 3

    def __post_init__(self) -> None:
        if self.row not in (0, 1, 2, 3):
            raise EstimatorError(f"regression row {self.row} must be 0, 1, 2 or 3")
        if abs(float(self.Bd[self.row, 0])) < 1e-9:
            raise EstimatorError(f"regression row {self.row} has Bd = 0: the input does not "
                                 "enter that state in the discretisation (bilinear rows 0, 2)")

    def measurement(self, x_prev: Sequence[float], u_prev: float, x: Sequence[float]) -> float:
        """f in u units from (x_{k-1}, u_{k-1}, x_k)."""
        r = self.row
        predicted = float(self.Ad[r] @ np.asarray(x_prev, dtype=float)) \
            + float(self.Bd[r, 0]) * u_prev
        return (predicted - float(x[r])) / float(self.Bd[r, 0])


@dataclass(frozen=True)
class EstimatorSettings:
    """What the friction estimator runs on (see :class:`FrictionEstimator`)."""

    model: str
    rls: RLSSettings
    regression: FrictionRegression
    min_speed: float = 0.02        # rad/s
    max_theta: float = 0.3         # rad
    enabled: bool = True

    def __post_init__(self) -> None:
        if self.model not in FRICTION_MODELS:
            raise EstimatorError(f"unknown friction model {self.model!r}")
        if len(self.rls.initial) != len(FRICTION_MODELS[self.model]):
            raise EstimatorError(f"{self.model} needs {len(FRICTION_MODELS[self.model])} "
                                 f"initial values, got {len(self.rls.initial)}")


class FrictionEstimator:
    """The seed's adaptive friction estimate: RLS on the regression of eq. 16-17.

    A sample is used when estimation is on, the pendulum is within
    ``max_theta`` of upright at both ends (the linear model holds there) and
    the arm moves faster than ``min_speed`` (the regressor dead zone).
    """

    def __init__(self, settings: EstimatorSettings) -> None:
        self.settings = settings
        self.rls = RecursiveLeastSquares(settings.rls)

    def reset(self) -> None:
        """Restart from the initial values and covariance."""
        self.rls.reset()

    def configure(self, settings: EstimatorSettings) -> None:
        """New settings; the estimate restarts if the model or initial values changed."""
        restart = (settings.model != self.settings.model
                   or tuple(settings.rls.initial) != tuple(self.settings.rls.initial)
                   or settings.rls.initial_covariance != self.settings.rls.initial_covariance)
        self.settings = settings
        self.rls.settings = settings.rls
        if restart:
            self.rls.reset()

    @property
    def coefficients(self) -> np.ndarray:
        """The current beta, in the model's coefficient order."""
        return self.rls.beta

    def friction_at(self, velocity: float) -> float:
        """The friction the current estimate predicts at ``velocity`` rad/s, u."""
        return float(np.dot(regressor(self.settings.model, velocity), self.rls.beta))

    def update(self, x_prev: Sequence[float], u_prev: float,
               x: Sequence[float]) -> Optional[float]:
        """Use one interval if it qualifies; returns the measured f, or None if skipped."""
        s = self.settings
        if not s.enabled:
            return None
        if abs(x_prev[0]) > s.max_theta or abs(x[0]) > s.max_theta:
            return None
        velocity = 0.5 * (x_prev[3] + x[3])
        if abs(velocity) < s.min_speed:
            return None
        y = s.regression.measurement(x_prev, u_prev, x)
        self.rls.update(regressor(s.model, velocity), y)
        return y
