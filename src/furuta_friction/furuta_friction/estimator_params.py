"""The friction estimator's parameter table, and its settings built from it (no rclpy)."""
from __future__ import annotations

from typing import Any, Mapping

from furuta_common.params import ParamSpec, ParamTable
from furuta_sim.linear import METHODS, discrete_model
from furuta_sim.plant_params import pendulum_from_values, pendulum_rows

from .models import FRICTION_MODELS
from .rls import EstimatorSettings, FrictionRegression, RLSSettings

ESTIMATOR_TABLE = ParamTable(
    node="furuta_friction",
    specs=[
        ParamSpec("enabled", True, "Estimate (off: the estimate is held, nothing is learnt)"),
        ParamSpec("friction_model", "coulomb_viscous_offset", "Friction model of the "
                  "regression (eq. 14, 15, 18, 19); a change restarts from the initial values",
                  "", choices=tuple(FRICTION_MODELS)),
        ParamSpec("forgetting", 0.9999, "Forgetting factor lambda, 0 < lambda <= 1", "",
                  1e-6, 1.0),
        ParamSpec("initial.coulomb", 0.0, "Initial Coulomb level", "u", -1.0, 1.0),
        ParamSpec("initial.viscous", 0.0, "Initial viscous coefficient", "u/(rad/s)", -1.0, 1.0),
        ParamSpec("initial.offset", 0.0, "Initial offset", "u", -1.0, 1.0),
        ParamSpec("initial_covariance", 1.0, "P_0 = this times I (positive)", "", 1e-9, 1e9),
        ParamSpec("max_trace", 10.0, "Anti-windup: trace(P) is scaled back to this bound",
                  "", 1e-9, 1e9),
        ParamSpec("regression_row", 3, "State row of eq. 17 used as the measurement "
                  "(0 theta, 1 theta_dot, 2 phi, 3 phi_dot)", "", 0, 3),
        ParamSpec("min_speed", 0.02, "Regressor dead zone: samples with a slower arm are "
                  "not used", "rad/s", 0.0, 10.0),
        ParamSpec("max_theta", 0.3, "Samples are used only with the pendulum this close to "
                  "upright (the linear model's range)", "rad", 0.01, 1.5),
        ParamSpec("sample_period_s", 0.01, "Sample period h of the regression's model; "
                  "intervals whose stamps differ from it by over 10 % are skipped", "s",
                  0.0005, 0.1),
        ParamSpec("discretisation", "zoh", "Discretisation of the regression's model", "",
                  choices=METHODS),
        *pendulum_rows(read_only=False),
    ],
)


def initial_values(values: Mapping[str, Any]) -> list[float]:
    """beta_0 of the chosen model, from the initial.* parameters."""
    return [values[f"initial.{name}"] for name in FRICTION_MODELS[values["friction_model"]]]


def settings_from_values(values: Mapping[str, Any]) -> EstimatorSettings:
    """EstimatorSettings from a full set of estimator values (EstimatorError if unusable)."""
    disc = discrete_model(pendulum_from_values(values), values["sample_period_s"],
                          values["discretisation"])
    return EstimatorSettings(
        model=values["friction_model"],
        rls=RLSSettings(forgetting=values["forgetting"], initial=tuple(initial_values(values)),
                        initial_covariance=values["initial_covariance"],
                        max_trace=values["max_trace"]),
        regression=FrictionRegression(disc.Ad, disc.Bd, values["regression_row"]),
        min_speed=values["min_speed"], max_theta=values["max_theta"],
        enabled=values["enabled"])
