"""The controller's parameter table, and the ControllerConfig built from it (no rclpy).

Preparing a config designs the LQR (Riccati iteration on the model's
discretisation at h), so every check of the issue happens before a change
is accepted: Q symmetric positive semi-definite, R > 0, (A, B)
stabilisable, the iteration converged, the closed loop stable.

The design is the one slow part (7 ms at the defaults, 0.1 s at h = 0.5 ms,
unbounded with a large ``lqr.max_iterations``). Only a change of its inputs
(:data:`DESIGN_INPUTS`) runs it, and on the node that happens in a worker
process bounded by ``lqr.design_timeout_s`` (:data:`DESIGN_STEP`); every
other change reuses the gains in force.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

import numpy as np

from furuta_common.params import ParamSpec, ParamTable
from furuta_common.loop_timing import timing_log_spec
from furuta_common.realtime import priority_spec
from furuta_sim.linear import METHODS, discrete_model
from furuta_sim.plant_params import pendulum_from_values, pendulum_rows

from .controller import Compensation, ControllerConfig
from .identify import IdentifyConfig
from .lqr import LQRDesign, dlqr_iterative, reference_gain
from .swingup import SwingUp

#: The seed's weighting (section 8.1): the arm angle weighted 15 times the
#: pendulum angle and the command (R = 1); velocities lightly.
SEED_Q = [1.0, 0.0, 0.0, 0.0,
          0.0, 0.1, 0.0, 0.0,
          0.0, 0.0, 15.0, 0.0,
          0.0, 0.0, 0.0, 0.1]
ARM_OUTPUT = np.array([[0.0, 0.0, 1.0, 0.0]])


def _cross_check(values: Mapping[str, Any]) -> Optional[str]:
    if values["fall.theta"] <= values["catch.theta"]:
        return "fall.theta must be larger than catch.theta (else it falls as it is caught)"
    return None


def _identify_check(values: Mapping[str, Any]) -> Optional[str]:
    """In identify mode, whether its program can run (checked only in that mode: the
    excitation's size depends on the model, which a rig that never runs it may set freely)."""
    if values["mode"] != "identify":
        return None
    return identify_config(values).problem(values["sample_period_s"])


#: The identify program's rows: (name under ``identify.``, default, description, unit,
#: min, max). The defaults suit the seed's plant (see :mod:`furuta_control.identify`).
_D = IdentifyConfig()
_IDENTIFY_ROWS = [
    ("amplitude", _D.amplitude, "identify: the largest command (the command is clipped to "
     "it and to command_limit); the command levels and the chirp are shares of it", "u",
     0.001, 10.0),
    ("arm_range", _D.arm_range, "identify: the arm reference's range about the arm's angle "
     "at the start", "rad", 0.05, 10.0),
    ("arm_margin", _D.arm_margin, "identify: an arm farther than arm_range plus this from "
     "its start gives u = 0 (latched: mode fault)", "rad", 0.01, 10.0),
    ("max_swing", _D.max_swing, "identify: a pendulum farther than this from hanging gives "
     "u = 0 (latched: mode fault)", "rad", 0.05, 3.0),
    ("settle_s", _D.settle_s, "identify: the arm held at its start first", "s", 0.0, 60.0),
    ("arm_steps", _D.arm_steps, "identify: levels per side of the arm reference staircase "
     "(arm_range / arm_steps apart)", "", 1, 20),
    ("step_hold_s", _D.step_hold_s, "identify: time each arm staircase level is held", "s",
     0.1, 60.0),
    ("ramp_speeds", list(_D.ramp_speeds), "identify: speeds of the arm reference ramps over "
     "+-arm_range, each both ways (the fastest also moves the staircase)", "rad/s", 0.01, 10.0),
    ("ramp_accel", _D.ramp_accel, "identify: acceleration of the arm reference where a ramp "
     "or move starts and stops", "rad/s^2", 0.01, 100.0),
    ("command_levels", list(_D.command_levels), "identify: the feed-forward command "
     "staircase's levels, increasing shares of amplitude (up and down, both signs)", "",
     0.0, 1.0),
    ("command_step_s", _D.command_step_s, "identify: time each command level is held", "s",
     0.1, 60.0),
    ("chirp.f0_hz", _D.chirp_f0_hz, "identify: the chirp's start frequency (log sweep)", "Hz",
     0.01, 100.0),
    ("chirp.f1_hz", _D.chirp_f1_hz, "identify: the chirp's end frequency (at most a quarter "
     "of the sample rate)", "Hz", 0.01, 500.0),
    ("chirp.duration_s", _D.chirp_s, "identify: the chirp's length", "s", 1.0, 600.0),
    ("chirp.share", _D.chirp_share, "identify: the chirp's amplitude as a share of amplitude",
     "", 0.0, 1.0),
    ("chirp.taper_s", _D.chirp_taper_s, "identify: the chirp's amplitude rises and falls "
     "linearly over this at its ends", "s", 0.0, 60.0),
    ("calm_s", _D.calm_s, "identify: time the arm spends taking the swing out of the "
     "pendulum before the excitation", "s", 0.0, 60.0),
    ("calm_gain", _D.calm_gain, "identify: arm reference per pendulum velocity while calming "
     "(positive takes energy out of a hanging pendulum)", "rad/(rad/s)", 0.0, 10.0),
    ("decay.swing", _D.decay_swing, "identify: the pendulum swing the excitation aims at "
     "(linear model; below max_swing)", "rad", 0.01, 3.0),
    ("decay.cycles", _D.decay_cycles, "identify: arm oscillations at the model's sqrt(d/a) "
     "that excite the swing", "", 1, 100),
    ("decay.duration_s", _D.decay_s, "identify: time the arm is held while the pendulum "
     "decays", "s", 0.0, 600.0),
    ("hold.kp", _D.hold_kp, "identify: the hold loop's arm angle gain (steps, ramps, "
     "chirp, calm)", "u/rad", 0.0, 100.0),
    ("hold.kd", _D.hold_kd, "identify: the hold loop's arm velocity gain", "u/(rad/s)",
     0.0, 100.0),
    ("weak.kp", _D.weak_kp, "identify: the weak loop's arm angle gain (command steps); "
     "amplitude / weak.kp is how far the largest step holds the arm out", "u/rad", 0.001,
     100.0),
    ("weak.kd", _D.weak_kd, "identify: the weak loop's arm velocity gain", "u/(rad/s)",
     0.0, 100.0),
    ("stiff.kp", _D.stiff_kp, "identify: the stiff loop's arm angle gain (excitation and "
     "decay)", "u/rad", 0.0, 100.0),
    ("stiff.kd", _D.stiff_kd, "identify: the stiff loop's arm velocity gain", "u/(rad/s)",
     0.0, 100.0),
]


CONTROL_TABLE = ParamTable(
    node="furuta_controller",
    specs=[
        ParamSpec("mode", "auto", "auto: swing-up and balance; velocity: a PI loop holds "
                  "the arm at velocity.target (friction measurement); off: u = 0; identify: "
                  "the identify experiment's program (identify.*) from the moment the mode is "
                  "entered, pendulum hanging", "",
                  choices=("auto", "velocity", "off", "identify")),
        ParamSpec("velocity.target", 0.0, "Arm velocity held in velocity mode", "rad/s",
                  -20.0, 20.0),
        ParamSpec("velocity.kp", 0.05, "Velocity loop proportional gain", "u/(rad/s)",
                  0.0, 10.0),
        ParamSpec("velocity.ki", 0.5, "Velocity loop integral gain", "u/rad", 0.0, 100.0),
        *(ParamSpec("identify." + name, default, text[0].upper() + text[1:], unit, low, high)
          for name, default, text, unit, low, high in _IDENTIFY_ROWS),
        ParamSpec("sample_period_s", 0.01, "Sample period h the gains are designed for "
                  "(changeable online, as in the seed)", "s", 0.0005, 0.1),
        ParamSpec("discretisation", "zoh", "Discretisation of the linear model: exact "
                  "zero-order hold or the seed's bilinear Phi with Gamma = B h", "",
                  choices=METHODS),
        priority_spec(),
        timing_log_spec("each state's arrival in the callback, the control step done and "
                        "the command out"),
        *pendulum_rows(read_only=False),
        ParamSpec("lqr.Q", list(SEED_Q), "State weight Q, 4x4 row-major over (theta, "
                  "theta_dot, phi, phi_dot); symmetric positive semi-definite", "",
                  -1e6, 1e6, length=16),
        ParamSpec("lqr.R", 1.0, "Input weight R", "", 1e-9, 1e9),
        ParamSpec("lqr.tolerance", 1e-10, "Riccati iteration: stop when the largest change "
                  "of P is below this times max(1, max|P|)", "", 1e-15, 1e-3),
        ParamSpec("lqr.max_iterations", 100000, "Riccati iteration cap", "", 10, 10_000_000),
        ParamSpec("lqr.design_timeout_s", 1.0, "A live change that needs a new design is "
                  "refused if the design takes longer (it runs beside the control loop, "
                  "which keeps the gains in force meanwhile)", "s", 0.01, 60.0),
        ParamSpec("reference.phi", 0.0, "Arm reference relative to the catch position "
                  "(also settable on /furuta/reference)", "rad", -100.0, 100.0),
        ParamSpec("reference.rate_limit", 2.0, "Largest speed of the tracked arm reference "
                  "(a step becomes a smooth move; keeps large steps from saturating u)", "rad/s",
                  0.01, 1000.0),
        ParamSpec("reference.accel_limit", 2.0, "Largest acceleration of the tracked arm "
                  "reference; at the catch it starts at the arm's velocity and brakes at this",
                  "rad/s^2", 0.01, 1e6),
        ParamSpec("integral.enabled", False, "Integral action on the arm error (eq. 11)"),
        ParamSpec("integral.Ti", 2.0, "Integral time T_i", "s", 0.05, 1000.0),
        ParamSpec("integral.limit", 0.5, "Anti-windup clamp of the integral state "
                  "(a reference correction)", "rad", 0.0, 10.0),
        ParamSpec("catch.theta", 0.3, "Catch ellipse semi-axis in theta", "rad", 0.01, 1.5),
        ParamSpec("catch.theta_dot", 2.0, "Catch ellipse semi-axis in theta_dot", "rad/s",
                  0.01, 20.0),
        ParamSpec("catch.phi_dot", 5.0, "Catch only with the arm slower than this "
                  "(the LQR saturates and drops a pendulum caught with the arm fast)",
                  "rad/s", 0.01, 100.0),
        ParamSpec("catch.max_command", 1.0, "Catch only when |L_theta theta + "
                  "L_theta_dot theta_dot| is within this: the LQR can follow the catch through",
                  "u", 0.01, 100.0),
        ParamSpec("fall.theta", 0.6, "Leave balance (back to swing-up) beyond this |theta|",
                  "rad", 0.02, 3.1),
        ParamSpec("reset_phi_at_catch", True, "Re-zero the arm angle when the pendulum is "
                  "caught (the seed's phi reset)"),
        ParamSpec("swingup.gain", 0.15, "Swing-up command magnitude (eq. 8)", "u", 0.0, 10.0),
        ParamSpec("swingup.omega", 0.0, "Pendulum natural frequency of eq. 8; 0 takes "
                  "sqrt(d/a) of the model", "rad/s", 0.0, 100.0),
        ParamSpec("swingup.energy_target", 0.0, "E/d the swing-up drives to; a small "
                  "margin passes the top with some speed when omega is off", "", -0.5, 0.5),
        ParamSpec("swingup.max_arm_speed", 8.0, "Above this arm speed the swing-up "
                  "withholds commands that would speed the arm up further", "rad/s", 0.1, 1000.0),
        ParamSpec("swingup.kick_speed", 0.05, "Start kick below this |theta_dot| near hanging",
                  "rad/s", 0.0, 10.0),
        ParamSpec("command_limit", 1.0, "Saturation of every command", "u", 0.0, 10.0),
        ParamSpec("deadzone.phi", 0.0, "Arm errors below this count as zero (the seed's "
                  "dead zone; 0 is off)", "rad", 0.0, 1.0),
        ParamSpec("deadzone.u", 0.0, "Balance commands below this are zeroed (0 is off)",
                  "u", 0.0, 1.0),
        ParamSpec("compensation.enabled", False, "Add the friction compensation to the "
                  "balance command"),
        ParamSpec("compensation.source", "fixed", "estimator: the newest estimate on "
                  "/furuta/friction/estimate; fixed: the coefficients below", "",
                  choices=("fixed", "estimator")),
        ParamSpec("compensation.stick_speed", 0.02, "Below this arm speed the compensation "
                  "acts in the direction the command asks the arm to move (0: sign of the "
                  "measured velocity always)", "rad/s", 0.0, 1.0),
        ParamSpec("compensation.coulomb", 0.0, "Fixed model: Coulomb level", "u", -1.0, 1.0),
        ParamSpec("compensation.viscous", 0.0, "Fixed model: viscous coefficient",
                  "u/(rad/s)", -1.0, 1.0),
        ParamSpec("compensation.offset", 0.0, "Fixed model: offset", "u", -1.0, 1.0),
        ParamSpec("safety.arm_limit", 50.0, "Arm angle (from the catch position) beyond "
                  "which u = 0, latched until the reset service", "rad", 0.1, 1000.0),
        ParamSpec("safety.state_timeout_periods", 10, "No state for this many sample "
                  "periods of the state stream (as measured from its stamps; wall time) gives "
                  "u = 0", "", 1, 10000),
        ParamSpec("safety.max_theta_dot", 30.0, "A state with |theta_dot| beyond this is "
                  "implausible (a pendulum falling from the top reaches about 11 rad/s): "
                  "u = 0 for that sample", "rad/s", 0.1, 1e4),
        ParamSpec("safety.max_phi_dot", 40.0, "A state with |phi_dot| beyond this is "
                  "implausible: u = 0 for that sample", "rad/s", 0.1, 1e4),
    ],
    cross_checks=(_cross_check, _identify_check),
)


def q_matrix(values: Mapping[str, Any]) -> np.ndarray:
    """Q as a 4x4 matrix."""
    return np.array(values["lqr.Q"], dtype=float).reshape(4, 4)


#: The parameters the LQR design depends on: only their change runs a design.
DESIGN_INPUTS = frozenset({"sample_period_s", "discretisation", "lqr.Q", "lqr.R",
                           "lqr.tolerance", "lqr.max_iterations"}
                          | {s.name for s in CONTROL_TABLE if s.name.startswith("model.")})


@dataclass(frozen=True)
class Design:
    """What a design gives the controller: the gains and how they were found.

    Attributes
    ----------
    L : tuple of 4 float
        State feedback gain, u = -L x (u per rad, per rad/s).
    l_r : float
        Reference gain of eq. 10 (u per rad).
    iterations : int
        Riccati steps taken.
    """

    L: tuple
    l_r: float
    iterations: int = 0


def design(values: Mapping[str, Any]) -> tuple[LQRDesign, float, float]:
    """(LQR design, l_r, swing-up omega) for a set of controller values.

    Raises
    ------
    LQRError
        With the reason, if the weights or model give no stabilising design.
    """
    p = pendulum_from_values(values)
    disc = discrete_model(p, values["sample_period_s"], values["discretisation"])
    lqr = dlqr_iterative(disc.Ad, disc.Bd, q_matrix(values), np.array([[values["lqr.R"]]]),
                         tolerance=values["lqr.tolerance"],
                         max_iterations=values["lqr.max_iterations"])
    l_r = reference_gain(disc.Ad, disc.Bd, lqr.L, ARM_OUTPUT)
    omega = values["swingup.omega"] or p.omega
    return lqr, l_r, omega


def design_gains(values: Mapping[str, Any]) -> Design:
    """The :class:`Design` for a set of controller values (the worker's function).

    Raises
    ------
    LQRError
        With the reason, if the weights or model give no stabilising design.
    """
    lqr, l_r, _ = design(values)
    return Design(L=tuple(float(v) for v in lqr.L[0]), l_r=float(l_r),
                  iterations=lqr.iterations)


def identify_config(values: Mapping[str, Any]) -> IdentifyConfig:
    """The identify program's settings in a full set of controller values (the
    excitation's frequency and size from the controller's model)."""
    p = pendulum_from_values(values)

    def v(name: str) -> Any:
        return values["identify." + name]

    return IdentifyConfig(
        amplitude=v("amplitude"), arm_range=v("arm_range"), settle_s=v("settle_s"),
        arm_steps=v("arm_steps"), step_hold_s=v("step_hold_s"),
        ramp_speeds=tuple(v("ramp_speeds")), ramp_accel=v("ramp_accel"),
        command_levels=tuple(v("command_levels")), command_step_s=v("command_step_s"),
        chirp_f0_hz=v("chirp.f0_hz"), chirp_f1_hz=v("chirp.f1_hz"),
        chirp_s=v("chirp.duration_s"), chirp_share=v("chirp.share"),
        chirp_taper_s=v("chirp.taper_s"), calm_s=v("calm_s"), calm_gain=v("calm_gain"),
        decay_swing=v("decay.swing"), decay_cycles=v("decay.cycles"),
        decay_s=v("decay.duration_s"), omega=p.omega, coupling=p.c / p.a,
        hold_kp=v("hold.kp"), hold_kd=v("hold.kd"), weak_kp=v("weak.kp"),
        weak_kd=v("weak.kd"), stiff_kp=v("stiff.kp"), stiff_kd=v("stiff.kd"),
        max_swing=v("max_swing"), arm_margin=v("arm_margin"))


def config_from_values(values: Mapping[str, Any],
                       gains: Optional[Design] = None) -> ControllerConfig:
    """The ControllerConfig of a full set of controller values.

    ``gains`` is the design to use; without it the LQR is designed here.
    """
    if gains is None:
        gains = design_gains(values)
    p = pendulum_from_values(values)
    return ControllerConfig(
        h=values["sample_period_s"],
        L=gains.L,  # type: ignore[arg-type]
        l_r=gains.l_r,
        swing=SwingUp(gain=values["swingup.gain"], omega=values["swingup.omega"] or p.omega,
                      kick_speed=values["swingup.kick_speed"],
                      energy_target=values["swingup.energy_target"],
                      max_arm_speed=values["swingup.max_arm_speed"]),
        catch_theta=values["catch.theta"], catch_theta_dot=values["catch.theta_dot"],
        catch_phi_dot=values["catch.phi_dot"], catch_max_command=values["catch.max_command"],
        fall_theta=values["fall.theta"], command_limit=values["command_limit"],
        integral_enabled=values["integral.enabled"], Ti=values["integral.Ti"],
        integral_limit=values["integral.limit"],
        deadzone_phi=values["deadzone.phi"], deadzone_u=values["deadzone.u"],
        compensation=Compensation(
            enabled=values["compensation.enabled"],
            model="coulomb_viscous_offset",
            coefficients=(values["compensation.coulomb"], values["compensation.viscous"],
                          values["compensation.offset"]),
            source=values["compensation.source"],
            stick_speed=values["compensation.stick_speed"]),
        arm_limit=values["safety.arm_limit"],
        max_theta_dot=values["safety.max_theta_dot"],
        max_phi_dot=values["safety.max_phi_dot"],
        reset_phi_at_catch=values["reset_phi_at_catch"],
        reference_rate=values["reference.rate_limit"],
        reference_accel=values["reference.accel_limit"],
        operating_mode=values["mode"], velocity_target=values["velocity.target"],
        velocity_kp=values["velocity.kp"], velocity_ki=values["velocity.ki"],
        identify=identify_config(values),
    )
