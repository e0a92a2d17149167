"""The simulated plant's parameter table, and the plant built from its values.

One table (no rclpy) serves the plant node's declarations and validation,
the YAML in ``params/``, and every offline run (tests, gap validation), so a
parameter file means the same plant everywhere.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

from furuta_common.params import ParamSpec, ParamTable
from furuta_common.loop_timing import timing_log_spec
from furuta_common.realtime import priority_spec

from .effects import (SEED_NOISE_SIGMA, Actuator, ArmSpring, Cogging, EndStops, JointFriction,
                      PlantEffects, Sensors)
from .model import PendulumParameters
from .plant import HANGING_AT_REST, Plant

_DEFAULT = PendulumParameters()


def pendulum_rows(*, read_only: bool, prefix: str = "model.") -> list[ParamSpec]:
    """Rows for the physical parameters (the seed's section 4), shared by every table."""
    d = _DEFAULT
    rows = [("l", d.l, "Pendulum length", "m", 1e-3, 10.0),
            ("r", d.r, "Arm length", "m", 1e-3, 10.0),
            ("M", d.M, "Mass of the pendulum's end weight", "kg", 1e-6, 100.0),
            ("J", d.J, "Arm moment of inertia", "kg m^2", 1e-8, 100.0),
            ("Jp", d.Jp, "Pendulum moment of inertia", "kg m^2", 1e-8, 100.0),
            ("m", d.m, "Pendulum rod mass", "kg", 1e-6, 100.0),
            ("g", d.g, "Gravity", "m/s^2", 0.1, 100.0)]
    return [ParamSpec(prefix + name, default, text, unit, low, high, read_only=read_only)
            for name, default, text, unit, low, high in rows]


def _friction_rows(joint: str, label: str) -> list[ParamSpec]:
    p = f"{joint}_friction."
    return [
        ParamSpec(p + "coulomb", 0.0, f"Coulomb friction level of the {label}", "u", 0.0, 1.0),
        ParamSpec(p + "viscous", 0.0, f"Viscous friction of the {label}", "u/(rad/s)", 0.0, 1.0),
        ParamSpec(p + "offset", 0.0, f"Direction-dependent friction offset of the {label}",
                  "u", -1.0, 1.0),
        ParamSpec(p + "stiction", 0.0, f"Breakaway (static) friction of the {label}; "
                  "acts when above the Coulomb level", "u", 0.0, 1.0),
        ParamSpec(p + "stribeck_velocity", 0.01, f"Stribeck velocity of the {label}",
                  "rad/s", 1e-5, 10.0),
    ]


def _cross_check(values: Mapping[str, Any]) -> Optional[str]:
    if values["sample_period_s"] / values["substeps"] > 0.005:
        return ("sample_period_s / substeps must be at most 5 ms for the stated "
                "integration accuracy")
    if not values["end_stop.lower"] < values["end_stop.upper"]:
        return (f"end_stop.lower ({values['end_stop.lower']:g} rad) must be below "
                f"end_stop.upper ({values['end_stop.upper']:g} rad)")
    return None


PLANT_TABLE = ParamTable(
    node="furuta_sim",
    specs=[
        ParamSpec("clock_mode", "realtime", "realtime: a wall timer at h; lockstep: advance "
                  "once the command for the sample arrived, publish /clock", "",
                  choices=("realtime", "lockstep"), read_only=True),
        ParamSpec("sample_period_s", 0.01, "Sample period h of the plant", "s", 0.0005, 0.1),
        ParamSpec("substeps", 10, "Runge-Kutta steps per sample period", "", 1, 1000),
        ParamSpec("lockstep_timeout_s", 1.0, "Lockstep: wall time to wait for a command "
                  "before advancing with the last one held", "s", 0.001, 60.0),
        ParamSpec("command_max_state_age_s", 0.02, "Real time: a command answering a state "
                  "older than this when it arrives is dropped (a stalled controller's "
                  "backlog)", "s", 0.0005, 10.0),
        ParamSpec("command_timeout_s", 0.025, "Real time: the command in force gives way to "
                  "u = 0 this long after it arrived (a dead or stalled controller)", "s",
                  0.001, 10.0),
        ParamSpec("start_held", False, "Start paused at t = 0 (real time: silent) until a "
                  "hold release arrives on /furuta/sim/hold_until", read_only=True),
        ParamSpec("seed", 0, "Seed of the sensor noise generator", "", 0, 2 ** 31 - 1,
                  read_only=True),
        priority_spec(),
        timing_log_spec("each sample's tick, step and publish times and each command's "
                        "arrival (real time only)"),
        ParamSpec("initial_state", list(HANGING_AT_REST), "Initial (theta, theta_dot, phi, "
                  "phi_dot), used at start and by the reset service", "rad, rad/s",
                  -100.0, 100.0, length=4),
        *pendulum_rows(read_only=True),
        *_friction_rows("arm", "arm"),
        *_friction_rows("pendulum", "pendulum joint"),
        ParamSpec("spring.stiffness", 0.0, "Position-dependent arm torque -k (phi - phi0) "
                  "(an encoder cable)", "u/rad", -1.0, 1.0),
        ParamSpec("spring.neutral", 0.0, "Arm angle phi0 where the spring is relaxed", "rad",
                  -100.0, 100.0),
        ParamSpec("end_stop.lower", -100.0, "Arm angle of the lower end stop; below it the "
                  "stop pushes the arm back", "rad", -100.0, 100.0),
        ParamSpec("end_stop.upper", 100.0, "Arm angle of the upper end stop; above it the "
                  "stop pushes the arm back", "rad", -100.0, 100.0),
        ParamSpec("end_stop.stiffness", 0.0, "Stiffness k of the end stops, pushing with "
                  "k times the depth beyond a stop (0: no stops)", "u/rad", 0.0, 1e4),
        ParamSpec("end_stop.damping", 0.0, "Damping c of the end stops, acting beyond a stop "
                  "(a stop only pushes, never pulls)", "u/(rad/s)", 0.0, 100.0),
        ParamSpec("cogging.amplitude", 0.0, "Amplitude A of the cogging torque "
                  "A sin(N phi + phase) on the arm (0: none)", "u", 0.0, 1.0),
        ParamSpec("cogging.periods", 12, "Cogging periods N per turn of the arm", "", 1, 1000),
        ParamSpec("cogging.phase", 0.0, "Phase of the cogging torque at phi = 0", "rad",
                  -100.0, 100.0),
        ParamSpec("actuator.gain", 1.0, "Gain between command and applied input", "", 0.1, 10.0),
        ParamSpec("actuator.deadzone", 0.0, "Half-width of the input dead zone", "u", 0.0, 1.0),
        ParamSpec("actuator.limit", 1.0, "Saturation of the applied input", "u", 1e-3, 100.0),
        ParamSpec("actuator.delay_samples", 0, "Input delay in whole samples", "", 0, 100),
        ParamSpec("actuator.lag_s", 0.0, "Time constant of a first-order lag of the applied "
                  "input, after delay, gain, dead zone and saturation (0: none)", "s",
                  0.0, 1.0),
        ParamSpec("noise.theta", SEED_NOISE_SIGMA[0], "Std of theta noise", "rad", 0.0, 1.0),
        ParamSpec("noise.theta_dot", SEED_NOISE_SIGMA[1], "Std of theta_dot noise", "rad/s",
                  0.0, 10.0),
        ParamSpec("noise.phi", SEED_NOISE_SIGMA[2], "Std of phi noise", "rad", 0.0, 1.0),
        ParamSpec("noise.phi_dot", SEED_NOISE_SIGMA[3], "Std of phi_dot noise", "rad/s",
                  0.0, 10.0),
        ParamSpec("sensor.offset_theta", 0.0, "Constant error of measured theta", "rad",
                  -1.0, 1.0),
        ParamSpec("sensor.offset_phi", 0.0, "Constant error of measured phi", "rad", -1.0, 1.0),
        ParamSpec("sensor.counts_theta", 0, "Encoder counts per revolution of theta "
                  "(0: analog, no quantisation)", "", 0, 2 ** 24),
        ParamSpec("sensor.counts_phi", 0, "Encoder counts per revolution of phi "
                  "(0: analog, no quantisation)", "", 0, 2 ** 24),
    ],
    cross_checks=(_cross_check,),
)


def _friction(values: Mapping[str, Any], joint: str) -> JointFriction:
    p = f"{joint}_friction."
    return JointFriction(coulomb=values[p + "coulomb"], viscous=values[p + "viscous"],
                         offset=values[p + "offset"], stiction=values[p + "stiction"],
                         stribeck_velocity=values[p + "stribeck_velocity"])


def effects_from_values(values: Mapping[str, Any]) -> PlantEffects:
    """The :class:`PlantEffects` described by a full set of plant parameter values."""
    limit = values["actuator.limit"]
    return PlantEffects(
        arm_friction=_friction(values, "arm"),
        pendulum_friction=_friction(values, "pendulum"),
        spring=ArmSpring(values["spring.stiffness"], values["spring.neutral"]),
        actuator=Actuator(gain=values["actuator.gain"], deadzone=values["actuator.deadzone"],
                          limit=limit if limit > 0 else math.inf,
                          delay_samples=values["actuator.delay_samples"],
                          lag_s=values["actuator.lag_s"]),
        sensors=Sensors(
            noise_sigma=(values["noise.theta"], values["noise.theta_dot"],
                         values["noise.phi"], values["noise.phi_dot"]),
            offset_theta=values["sensor.offset_theta"], offset_phi=values["sensor.offset_phi"],
            counts_theta=values["sensor.counts_theta"], counts_phi=values["sensor.counts_phi"]),
        end_stops=EndStops(lower=values["end_stop.lower"], upper=values["end_stop.upper"],
                           stiffness=values["end_stop.stiffness"],
                           damping=values["end_stop.damping"]),
        cogging=Cogging(amplitude=values["cogging.amplitude"],
                        periods=values["cogging.periods"], phase=values["cogging.phase"]),
    )


def pendulum_from_values(values: Mapping[str, Any]) -> PendulumParameters:
    """The physical parameters in a set of plant parameter values."""
    return PendulumParameters.from_mapping(values, prefix="model.")


def plant_from_values(values: Mapping[str, Any]) -> Plant:
    """A :class:`Plant` from a full set of plant parameter values (see PLANT_TABLE)."""
    return Plant(pendulum_from_values(values), effects_from_values(values),
                 h=values["sample_period_s"], substeps=values["substeps"], seed=values["seed"],
                 initial_state=values["initial_state"])
