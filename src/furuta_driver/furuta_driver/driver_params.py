"""The hardware driver's parameter table, and its calibration from the values (no rclpy)."""
from __future__ import annotations

from typing import Any, Mapping, Optional

from furuta_common.params import ParamSpec, ParamTable
from furuta_common.realtime import priority_spec

from .calibration import PHI_DOT_SOURCES, THETA_DOT_SOURCES, THETA_SOURCES, Calibration
from .transport import TRANSPORTS

#: A made-up box for the defaults (the emulator's): +-10 V signals.
#: theta_top 0.1 rad/V (+-1 rad), theta_360 2 pi / 10 rad/V (0..10 V a
#: turn), pendulum velocities 2 and 1 rad/s per V, arm 10 rad/V, arm
#: velocity 2 rad/s per V.
DEFAULT_SCALE = [0.1, 0.6283185307179586, 2.0, 1.0, 10.0, 2.0]


def _cross_check(values: Mapping[str, Any]) -> Optional[str]:
    if values["command_limit"] > values["hardware_max_command"]:
        return (f"command_limit {values['command_limit']:g} u is above the hardware maximum "
                f"{values['hardware_max_command']:g} u")
    return None


# What maps u to the wire and the sensors to the state is fixed while active
# (fixed_while_active): output.scale (its size and sign reach the motor; a
# sign flip is positive feedback), calibration.scale and .offset (a flipped or
# shifted reading is a state the controller answers wrongly, at up to the
# hardware maximum), the three sources and top_range_rad (each switches which
# sensor, with its own calibration and range, feeds theta or a velocity: a
# jump in the state) and velocity_cutoff_hz (a new cut-off builds new filters:
# the differentiated velocities restart from 0). They change while configured
# and inactive (motor off), where calibration happens; the one change made while
# active is the driver's own ~/calibrate_upright result (calibration.offset).
DRIVER_TABLE = ParamTable(
    node="furuta_driver",
    specs=[
        ParamSpec("transport", "serial", "How the device is reached", "",
                  choices=tuple(TRANSPORTS), read_only=True),
        ParamSpec("device", "", "Device path (a serial port, or the emulator's pty)", "",
                  read_only=True),
        ParamSpec("baud", 921600, "Serial line speed", "bit/s", 1200, 12_000_000,
                  read_only=True),
        ParamSpec("sample_period_s", 0.01, "The rig's sample period; the device must agree "
                  "at the handshake", "s", 0.0005, 0.1, read_only=True),
        priority_spec(),
        ParamSpec("handshake_timeout_s", 1.0, "Wait for the device's HELLO_ACK", "s",
                  0.05, 30.0),
        ParamSpec("device_timeout_s", 0.1, "No sample for this long: the device is silent; "
                  "output zero, report, reconnect", "s", 0.005, 10.0),
        ParamSpec("reconnect_period_s", 0.5, "Wait between reconnection attempts", "s",
                  0.01, 60.0),
        ParamSpec("command_timeout_s", 0.025, "Watchdog: no command for this long gives "
                  "zero output", "s", 0.001, 1.0),
        ParamSpec("command_max_state_age_s", 0.02, "A command answering a state older than "
                  "this when it arrives is dropped (a stalled controller's backlog)", "s",
                  0.001, 1.0),
        ParamSpec("hardware_max_command", 1.0, "The rig's largest safe command", "u",
                  1e-3, 100.0, read_only=True),
        ParamSpec("command_limit", 1.0, "Commands are clipped to +-this; never above "
                  "hardware_max_command", "u", 0.0, 100.0),
        ParamSpec("arm_angle_limit", 50.0, "Beyond |phi| the output latches to zero until "
                  "the reset service", "rad", 0.1, 1000.0),
        ParamSpec("calibration.scale", list(DEFAULT_SCALE), "Per-channel scale of "
                  "theta_top, theta_360, theta_dot_a, theta_dot_b, phi, phi_dot: physical "
                  "= scale * (raw - offset)", "rad or rad/s per raw unit", -1e6, 1e6,
                  length=6, fixed_while_active=True),
        ParamSpec("calibration.offset", [0.0] * 6, "Per-channel raw offset (same order)",
                  "raw unit", -1e6, 1e6, length=6, fixed_while_active=True),
        ParamSpec("output.scale", 10.0, "Raw motor output per u", "raw unit per u",
                  -1e6, 1e6, fixed_while_active=True),
        ParamSpec("theta_source", "auto", "Which sensor gives theta (auto: the top "
                  "sensor within top_range of upright, else the 360 degree sensor)", "",
                  choices=THETA_SOURCES, fixed_while_active=True),
        ParamSpec("theta_dot_source", "a", "Which signal gives theta_dot (diff: filtered "
                  "differentiation of theta)", "", choices=THETA_DOT_SOURCES,
                  fixed_while_active=True),
        ParamSpec("phi_dot_source", "sensor", "Which signal gives phi_dot", "",
                  choices=PHI_DOT_SOURCES, fixed_while_active=True),
        ParamSpec("top_range_rad", 0.3, "Half-width of the top sensor's valid range", "rad",
                  0.01, 3.14, fixed_while_active=True),
        ParamSpec("velocity_cutoff_hz", 30.0, "Cut-off of the differentiation filter", "Hz",
                  0.1, 1000.0, fixed_while_active=True),
        ParamSpec("stamp_source", "device", "What stamps a state (device: the device's "
                  "sample time on the host's clock, free of transport jitter; arrival: when "
                  "it arrived)", "", choices=("device", "arrival")),
        ParamSpec("clock_drift_ppm", 200.0, "Device stamps: the largest drift between the "
                  "device's clock and the host's", "ppm", 0.0, 10000.0),
        ParamSpec("calibration_s", 2.0, "Samples averaged by the offset calibration "
                  "service (pendulum hanging still)", "s", 0.1, 60.0),
        ParamSpec("diagnostics_period_s", 1.0, "Period of the /diagnostics report", "s",
                  0.05, 60.0),
    ],
    cross_checks=(_cross_check,),
)


#: The rows that build the state estimator and the output mapping (fixed while active).
ESTIMATOR_INPUTS = frozenset(s.name for s in DRIVER_TABLE if s.fixed_while_active)


def calibration_from_values(values: Mapping[str, Any]) -> Calibration:
    """The :class:`Calibration` a full set of driver values describes."""
    return Calibration(scale=tuple(values["calibration.scale"]),
                       offset=tuple(values["calibration.offset"]),
                       output_scale=values["output.scale"],
                       theta_source=values["theta_source"],
                       theta_dot_source=values["theta_dot_source"],
                       phi_dot_source=values["phi_dot_source"],
                       top_range=values["top_range_rad"])
