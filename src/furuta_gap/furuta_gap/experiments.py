"""Which experiment would tell tied effects apart (no rclpy).

Each effect of the library leaves a force that depends on some of the
recording's variables and not on others. Two effects that fit a recording
equally well depended on those variables alike *in that recording*; an
experiment that moves the variable on which one depends and the other does
not separates them. The table says on what each effect's force depends; the
advice names the first variable in which the tied effects differ, and the
phase of the ``identify`` scenario (``scenarios/identify.yaml``, the program
of ``furuta_control/identify.py``) that moves it: one recording of that
scenario, diagnosed like any other bag, has every such phase.
"""
from __future__ import annotations

from typing import Optional, Sequence

#: What each effect's force depends on.
DEPENDS_ON: dict[str, frozenset[str]] = {
    "coulomb_arm": frozenset({"arm_direction"}),
    "viscous_arm": frozenset({"arm_speed"}),
    "friction_offset_arm": frozenset(),
    "stiction_arm": frozenset({"arm_direction", "arm_near_rest"}),
    "coulomb_pendulum": frozenset({"pendulum_direction"}),
    "viscous_pendulum": frozenset({"pendulum_speed"}),
    "input_deadzone": frozenset({"command_small", "command_sign"}),
    "input_gain": frozenset({"command_size", "command_sign"}),
    "input_delay": frozenset({"command_timing"}),
    "input_limit": frozenset({"command_large"}),
    "sensor_offset_pendulum": frozenset({"pendulum_angle"}),
    "spring_arm": frozenset({"arm_angle"}),
    # A stop pushes back only beyond its angle: the arm's extremes.
    "end_stop_arm": frozenset({"arm_angle", "arm_extremes"}),
    # Cogging repeats with the arm angle, N times a turn.
    "cogging_arm": frozenset({"arm_angle", "arm_angle_periodic"}),
    # A first-order lag delays and rounds the command: its timing and frequency.
    "motor_lag": frozenset({"command_timing", "command_frequency"}),
    # The inertias: the arm's answer to the command at each frequency (its
    # size against the input gain's), the pendulum's swing (its frequency) and
    # the torque the swinging pendulum puts on the held arm (the coupling c
    # against the gain: an arm inertia alone changes b, a gain b and c alike).
    "rigid_body": frozenset({"command_frequency", "pendulum_swing", "pendulum_reaction"}),
}

#: The experiment that moves each variable while holding the others, in the
#: order the advice tries them.
EXPERIMENTS: dict[str, str] = {
    "arm_angle": "balance at several arm references over the arm's range (e.g. -2, -1, 0, 1, "
                 "2 rad, 10 s each): a force that changes with the arm angle is a spring",
    "arm_extremes": "hold the arm at references reaching the ends of its range and in the "
                    "middle: a force only at the extremes is an end stop, one that grows "
                    "with the angle throughout is a spring",
    "arm_angle_periodic": "move the arm slowly over a large range: a force that repeats "
                          "several times a turn is cogging, a steady one friction",
    "arm_direction": "move the arm slowly at constant speed in both directions (a ramp of "
                     "the arm reference): a force that flips with the direction is friction",
    "arm_speed": "move the arm at several constant speeds (ramps of the arm reference at "
                 "0.2, 0.5, 1, 2 rad/s): a force that grows with speed is viscous",
    "arm_near_rest": "small command steps from rest at increasing size: a breakaway level "
                     "above the sliding friction is stiction",
    "pendulum_direction": "free swings of the pendulum from several heights with the arm "
                          "held: friction that flips with the swing's direction is Coulomb",
    "pendulum_speed": "free swings of the pendulum from several heights with the arm "
                      "held: a decay that is exponential is viscous, linear is Coulomb",
    "pendulum_angle": "balance at reference 0 and record the arm's drift: a pendulum angle "
                      "offset makes the arm accelerate steadily one way",
    "pendulum_reaction": "a free swing of the pendulum with the arm held stiffly: the "
                         "command that holds the arm against the swing measures the "
                         "coupling against the input gain (an arm inertia alone changes "
                         "neither); a longer or larger swing (identify.decay.duration_s, "
                         "identify.decay.swing) measures it better",
    "pendulum_swing": "a free swing of the pendulum with the arm held: its frequency is "
                      "sqrt(d/a) of the true inertias, whatever the command path does",
    "command_small": "command steps of both signs with the arm at rest, from 0.005 u upward "
                     "(the step scenario at small amplitudes): no motion below a threshold "
                     "in both directions is a dead zone",
    "command_sign": "command steps of the same size in both directions: an effect that is "
                    "the same both ways depends on the command, one that is not on the motion",
    "command_size": "command steps at several amplitudes (the step scenario at 0.05, 0.1, "
                    "0.2 u): an acceleration not proportional to the command is no gain",
    "command_large": "command steps up to the controller's limit: an acceleration that stops "
                     "growing above a level is saturation",
    "command_timing": "a command chirp or short pulses with the arm free: the lag between "
                      "command and acceleration is the delay",
    "command_frequency": "a command chirp over a decade or more: a response that falls off "
                         "and lags more with frequency than the model's inertia says is a "
                         "motor lag; one smaller by the same factor at every frequency is "
                         "the inertia or the gain",
}

#: The phase of the ``identify`` program that moves each variable.
IDENTIFY_PHASES: dict[str, str] = {
    "arm_angle": "arm_steps",
    "arm_extremes": "arm_steps",
    "arm_angle_periodic": "arm_ramps",
    "arm_direction": "arm_ramps",
    "arm_speed": "arm_ramps",
    "arm_near_rest": "command_steps",
    "pendulum_direction": "decay",
    "pendulum_speed": "decay",
    "pendulum_angle": "decay",
    "pendulum_reaction": "decay",
    "pendulum_swing": "decay",
    "command_small": "command_steps",
    "command_sign": "command_steps",
    "command_size": "command_steps",
    "command_large": "chirp",
    "command_timing": "chirp",
    "command_frequency": "chirp",
}

#: The identify scenario, and how it is run.
IDENTIFY_SCENARIO = "identify"
IDENTIFY_RUN = "furuta run --scenario identify"
IDENTIFY_RUN_DRIVER = "furuta run --scenario identify --plant driver --device PORT"


def _separating_variable(names: Sequence[str]) -> Optional[str]:
    """The first variable on which some but not all of ``names`` depend (None: none)."""
    deps = [frozenset().union(*(DEPENDS_ON.get(n, frozenset()) for n in name.split("+")))
            for name in names]
    everything = frozenset().union(*deps)
    for variable in EXPERIMENTS:
        if variable in everything and not all(variable in d for d in deps):
            return variable
    return None


def identify_phase(names: Sequence[str]) -> Optional[str]:
    """The phase of the ``identify`` scenario that separates the tied effects ``names``.

    ``+`` joins the parts of a combination. None when the table knows no
    variable on which they differ (the whole scenario is the advice then).
    """
    variable = _separating_variable(names)
    return None if variable is None else IDENTIFY_PHASES[variable]


def separating_experiment(names: Sequence[str]) -> str:
    """An experiment that would separate the tied effects ``names`` (``+`` pairs allowed).

    It names the ``identify`` scenario, the commands that record it (on the
    simulated plant and through the driver on a rig), and its phase that
    separates them, then says what that phase does.
    """
    run = (f"record the {IDENTIFY_SCENARIO} scenario ({IDENTIFY_RUN}; on a rig through the "
           f"driver, {IDENTIFY_RUN_DRIVER}) and diagnose its bag with furuta gap")
    variable = _separating_variable(names)
    if variable is None:
        return (f"{run}: it moves the arm over its range at several speeds, steps and sweeps "
                "the command from small to large and lets the pendulum swing freely; or "
                "record longer, with the arm reference moving over the arm's range at several "
                "speeds and the command reaching both small and large values")
    return (f"{run}: its {IDENTIFY_PHASES[variable]} phase separates them; or, on its own: "
            f"{EXPERIMENTS[variable]}")
