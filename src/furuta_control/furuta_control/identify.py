"""The ``identify`` experiment: an excitation program that separates the gap's effects (no rclpy).

With the pendulum hanging (no swing-up), the program says, for every time t
since the experiment started, what the controller does: which arm reference
(relative to the arm's angle when the experiment started) a PD loop on the
arm angle tracks, with which gains, and which feed-forward command is added
on top. Its phases, in order:

``settle``
    the arm held at 0 (rest data: offsets, the floor of the noise).
``arm_steps``
    the arm held by the hold loop at a staircase of references up to
    +-``arm_range`` and back, both ways (a force that depends on the arm angle:
    a spring, an end stop, cogging; at rest: an offset against stiction).
``arm_ramps``
    the arm reference ramped from end to end of +-``arm_range`` and back at
    each of ``ramp_speeds`` (Coulomb against viscous against offset: the first
    flips with the direction, the second grows with the speed, the third
    does neither; the angle range again for a spring).
``chirp``
    a feed-forward command sweeping from ``chirp_f0_hz`` to ``chirp_f1_hz``
    (log sweep), the hold loop keeping the mean position (the arm's inertia
    against the input gain, the delay and a lag: the response's phase and
    size against the frequency; the program's largest commands, for a
    saturation).
``command_steps``
    a staircase of feed-forward commands, small steps to large, up and down
    through both signs, on top of a weak arm loop that keeps the arm within
    range (a dead zone removes the small steps, a gain scales them all;
    stiction holds the arm through the small ones).
``calm``
    the hold loop with the arm reference following the pendulum's velocity,
    which takes energy out of the swing left by the earlier phases.
``excite``
    ``decay_cycles`` arm oscillations at the pendulum's natural frequency
    sqrt(d/a) of the controller's model, of the size that gives a pendulum
    swing of ``decay_swing`` in the linear model, tracked by the stiff loop.
``decay``
    the arm held still by the stiff loop while the pendulum's swing decays
    (the pendulum joint's friction: exponential decay is viscous, linear is
    Coulomb; the swing's frequency for the inertias).

The command is ``u = u_ff + kp (r - phi) + kd (r_dot - phi_dot)``, with phi
relative to the start, clipped to ``amplitude`` and the controller's command
limit. The arm reference stays within +-``arm_range`` in every phase. After
the last phase the program says ``done`` and the command is 0.

The defaults suit the seed's plant (:class:`furuta_sim.model.PendulumParameters`:
arm inertia with the pendulum hanging b - c^2/a = 0.0513 kg m^2, torque g u, so
about 191 rad/s^2 of arm acceleration per u): the hold loop is about 15 rad/s
(kp = J w^2, kd = 2 zeta w J with J = 0.00523 u s^2/rad, zeta 0.8), above the
pendulum's 5.6 rad/s; the weak loop about 8 rad/s (zeta 0.5), so that the
largest command step moves the arm by amplitude / weak_kp = 0.6 rad; the
stiff loop about 30 rad/s. The arm reference accelerates at 1 rad/s^2: a
move between staircase levels then lasts 1.4 s, off the pendulum's 1.13 s
period (at 2 rad/s^2 the moves rang the frictionless pendulum up to a 0.35
rad swing, at 1 rad/s^2 to 0.09). On that plant the whole program's command
stays within about 0.12 u and the pendulum's swing within about 0.7 rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

from furuta_common.scenario import Phase

#: What the controller does after the program's end.
DONE = "done"

#: The phases, in order.
PHASES = ("settle", "arm_steps", "arm_ramps", "chirp", "command_steps", "calm", "excite",
          "decay")

_HOLD, _WEAK, _STIFF = "hold", "weak", "stiff"


@dataclass(frozen=True)
class IdentifyConfig:
    """Every level and length of the program.

    Parameters
    ----------
    amplitude : float
        Largest command of the program, u; the command is clipped to it.
    arm_range : float
        The arm reference's range, +-rad about the start.
    settle_s : float
        Length of the ``settle`` phase, s.
    arm_steps : int
        Staircase levels per side in ``arm_steps`` (arm_range / arm_steps apart).
    step_hold_s : float
        Time each arm staircase level is held, s.
    ramp_speeds : sequence of float
        Speeds of the ``arm_ramps``, rad/s (the fastest also moves the staircase).
    ramp_accel : float
        Acceleration of the arm reference where a ramp or a move starts and stops, rad/s^2.
    command_levels : sequence of float
        The command staircase's levels as shares of ``amplitude``, increasing in (0, 1].
    command_step_s : float
        Time each command level is held, s.
    chirp_f0_hz, chirp_f1_hz : float
        Start and end frequency of the chirp, Hz.
    chirp_s : float
        Length of the chirp, s.
    chirp_share : float
        The chirp's amplitude as a share of ``amplitude``.
    chirp_taper_s : float
        The chirp's amplitude rises and falls linearly over this at its ends, s.
    calm_s : float
        Length of the ``calm`` phase, s.
    calm_gain : float
        Arm reference per pendulum velocity in ``calm``, rad per rad/s.
    decay_swing : float
        Pendulum swing the excitation aims at (linear model), rad.
    decay_cycles : int
        Arm oscillations of the excitation.
    decay_s : float
        Length of the ``decay`` phase, s.
    omega : float
        The pendulum's natural frequency with the arm held, sqrt(d/a) of the
        controller's model, rad/s.
    coupling : float
        c/a of the controller's model: the hanging pendulum's angular
        acceleration per arm acceleration (dimensionless).
    hold_kp, hold_kd, weak_kp, weak_kd, stiff_kp, stiff_kd : float
        The three PD loops on the arm angle, u/rad and u/(rad/s).
    max_swing : float
        The pendulum's largest swing from hanging, rad (the controller's safety limit).
    arm_margin : float
        How far beyond ``arm_range`` the arm may go, rad (the controller's safety limit).
    """

    amplitude: float = 0.2
    arm_range: float = 1.0
    settle_s: float = 1.0
    arm_steps: int = 2
    step_hold_s: float = 1.5
    ramp_speeds: tuple = (0.25, 0.5, 1.0)
    ramp_accel: float = 1.0
    command_levels: tuple = (0.05, 0.15, 0.3, 0.5, 0.75, 1.0)
    command_step_s: float = 1.0
    chirp_f0_hz: float = 0.5
    chirp_f1_hz: float = 8.0
    chirp_s: float = 20.0
    chirp_share: float = 0.5
    chirp_taper_s: float = 0.5
    calm_s: float = 4.0
    calm_gain: float = 0.1
    decay_swing: float = 0.7
    decay_cycles: int = 3
    decay_s: float = 15.0
    omega: float = 5.5765
    coupling: float = 0.37247
    hold_kp: float = 1.2
    hold_kd: float = 0.12
    weak_kp: float = 0.33
    weak_kd: float = 0.04
    stiff_kp: float = 4.7
    stiff_kd: float = 0.25
    max_swing: float = 1.2
    arm_margin: float = 0.5

    @property
    def excitation_amplitude(self) -> float:
        """A of the excitation's arm reference A (1 - cos omega t), rad.

        The linearised hanging pendulum, delta'' + omega^2 delta = (c/a) phi'',
        driven at resonance by phi'' = A omega^2 cos(omega t), swings up by
        pi (c/a) A per cycle.
        """
        return self.decay_swing / (math.pi * self.coupling * self.decay_cycles)

    def problem(self, h: Optional[float] = None) -> Optional[str]:
        """Why this program cannot run (None if it can); ``h`` the sample period, s."""
        if not self.ramp_speeds or min(self.ramp_speeds) <= 0.0:
            return "identify.ramp_speeds must be one or more positive speeds"
        levels = list(self.command_levels)
        if not levels or levels[0] <= 0.0 or levels[-1] > 1.0 or any(
                b <= a for a, b in zip(levels, levels[1:])):
            return "identify.command_levels must be increasing shares in (0, 1]"
        if not self.chirp_f1_hz > self.chirp_f0_hz:
            return "identify.chirp.f1_hz must be above identify.chirp.f0_hz"
        if h is not None and self.chirp_f1_hz > 0.25 / h:
            return (f"identify.chirp.f1_hz {self.chirp_f1_hz:g} Hz is above a quarter of the "
                    f"sample rate ({0.25 / h:g} Hz)")
        if 2.0 * self.chirp_taper_s > self.chirp_s:
            return "identify.chirp.taper_s must be at most half of identify.chirp.duration_s"
        if not self.decay_swing < self.max_swing:
            return "identify.decay.swing must be below identify.max_swing"
        if 2.0 * self.excitation_amplitude > self.arm_range:
            return (f"the excitation's arm motion (0 to {2 * self.excitation_amplitude:.3g} rad "
                    f"for a swing of {self.decay_swing:g} rad in {self.decay_cycles} cycles) "
                    "leaves identify.arm_range: more identify.decay.cycles")
        if self.amplitude * levels[-1] > self.weak_kp * self.arm_range:
            return (f"the largest command step ({self.amplitude * levels[-1]:.3g} u) would hold "
                    f"the arm {self.amplitude * levels[-1] / self.weak_kp:.3g} rad out on the "
                    f"weak loop, beyond identify.arm_range {self.arm_range:g} rad: a larger "
                    "identify.weak.kp or a smaller identify.amplitude")
        return None


@dataclass(frozen=True)
class Setpoint:
    """What the controller does at one time of the program.

    Attributes
    ----------
    phase : str
        The phase's name (:data:`PHASES`, or :data:`DONE` after the end).
    reference : float
        Arm reference relative to the start, rad.
    reference_velocity : float
        Its velocity, rad/s.
    feedforward : float
        Command added to the PD loop's, u.
    kp, kd : float
        The PD loop's gains, u/rad and u/(rad/s); both 0 after the end.
    calm_gain : float
        Arm reference added per pendulum velocity, rad per rad/s (``calm`` only).
    """

    phase: str
    reference: float = 0.0
    reference_velocity: float = 0.0
    feedforward: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    calm_gain: float = 0.0


@dataclass(frozen=True)
class _Segment:
    phase: str
    start: float
    length: float
    at: Callable[[float], Setpoint]      # time within the segment -> setpoint


def _move(p0: float, p1: float, speed: float, accel: float) -> tuple[float, Callable]:
    """A rest-to-rest move from p0 to p1 (rad) at most ``speed`` and ``accel``.

    Returns its length (s) and (time in the move) -> (position, velocity).
    """
    distance = abs(p1 - p0)
    sign = 1.0 if p1 >= p0 else -1.0
    if distance == 0.0:
        return 0.0, lambda tau: (p1, 0.0)
    if distance >= speed * speed / accel:
        t_acc = speed / accel
        t_cruise = (distance - speed * t_acc) / speed
        peak = speed
    else:
        t_acc = math.sqrt(distance / accel)
        t_cruise = 0.0
        peak = accel * t_acc
    length = 2.0 * t_acc + t_cruise

    def at(tau: float) -> tuple[float, float]:
        tau = min(max(tau, 0.0), length)
        if tau < t_acc:
            s, v = 0.5 * accel * tau * tau, accel * tau
        elif tau < t_acc + t_cruise:
            s, v = 0.5 * peak * t_acc + peak * (tau - t_acc), peak
        else:
            left = length - tau
            s, v = distance - 0.5 * accel * left * left, accel * left
        return p0 + sign * s, sign * v

    return length, at


class IdentifyProgram:
    """The program of an :class:`IdentifyConfig`: its phases and the setpoint at any time.

    Raises
    ------
    ValueError
        When the configuration cannot run (:meth:`IdentifyConfig.problem`).
    """

    def __init__(self, config: IdentifyConfig) -> None:
        why = config.problem()
        if why is not None:
            raise ValueError(why)
        self.config = config
        self._segments: list[_Segment] = []
        self._end = 0.0
        c = config
        self._hold("settle", c.settle_s, 0.0, _HOLD)
        self._arm_steps()
        self._arm_ramps()
        self._chirp()
        self._command_steps()
        self._calm()
        self._excite()
        self._hold("decay", c.decay_s, 0.0, _STIFF)
        phases: list[Phase] = []
        for s in self._segments:
            if phases and phases[-1].name == s.phase:
                phases[-1] = Phase(s.phase, phases[-1].start_s, s.start + s.length)
            elif s.length > 0.0:
                phases.append(Phase(s.phase, s.start, s.start + s.length))
        self.phases: tuple[Phase, ...] = tuple(phases)
        self._starts = [s.start for s in self._segments]

    @property
    def duration_s(self) -> float:
        """The program's length, s."""
        return self._end

    def _gains(self, loop: str) -> tuple[float, float]:
        c = self.config
        return {_HOLD: (c.hold_kp, c.hold_kd), _WEAK: (c.weak_kp, c.weak_kd),
                _STIFF: (c.stiff_kp, c.stiff_kd)}[loop]

    def _add(self, phase: str, length: float, at: Callable[[float], Setpoint]) -> None:
        if length > 0.0:
            self._segments.append(_Segment(phase, self._end, length, at))
            self._end += length

    def _hold(self, phase: str, length: float, position: float, loop: str,
              feedforward: float = 0.0) -> None:
        kp, kd = self._gains(loop)
        point = Setpoint(phase, position, 0.0, feedforward, kp, kd)
        self._add(phase, length, lambda tau: point)

    def _travel(self, phase: str, p0: float, p1: float, speed: float) -> None:
        kp, kd = self._gains(_HOLD)
        length, at = _move(p0, p1, speed, self.config.ramp_accel)

        def setpoint(tau: float) -> Setpoint:
            r, r_dot = at(tau)
            return Setpoint(phase, r, r_dot, 0.0, kp, kd)

        self._add(phase, length, setpoint)

    def _arm_steps(self) -> None:
        c = self.config
        n = int(c.arm_steps)
        up = [c.arm_range * k / n for k in range(1, n + 1)]
        levels = up + up[-2::-1] + [0.0]
        levels = levels + [-v for v in levels]
        position = 0.0
        for level in levels:
            self._travel("arm_steps", position, level, max(c.ramp_speeds))
            self._hold("arm_steps", c.step_hold_s, level, _HOLD)
            position = level

    def _arm_ramps(self) -> None:
        # To one end at the fastest speed, then at each speed over the whole
        # range and back (both directions from end to end), then home.
        c = self.config
        fastest, end = max(c.ramp_speeds), c.arm_range
        self._travel("arm_ramps", 0.0, -end, fastest)
        for speed in c.ramp_speeds:
            self._travel("arm_ramps", -end, end, speed)
            self._travel("arm_ramps", end, -end, speed)
        self._travel("arm_ramps", -end, 0.0, fastest)

    def _command_steps(self) -> None:
        c = self.config
        levels = [c.amplitude * v for v in c.command_levels]
        half = levels + levels[-2::-1] + [0.0]
        for level in half + [-v for v in half]:
            self._hold("command_steps", c.command_step_s, 0.0, _WEAK, feedforward=level)

    def _chirp(self) -> None:
        c = self.config
        kp, kd = self._gains(_HOLD)
        f0, f1, length = c.chirp_f0_hz, c.chirp_f1_hz, c.chirp_s
        rate = math.log(f1 / f0) / length
        size = c.chirp_share * c.amplitude
        taper = c.chirp_taper_s

        def setpoint(tau: float) -> Setpoint:
            phase = 2.0 * math.pi * f0 * math.expm1(rate * tau) / rate
            envelope = 1.0 if taper <= 0.0 else min(1.0, tau / taper, (length - tau) / taper)
            return Setpoint("chirp", 0.0, 0.0, size * max(envelope, 0.0) * math.sin(phase),
                            kp, kd)

        self._add("chirp", length, setpoint)

    def _calm(self) -> None:
        c = self.config
        kp, kd = self._gains(_HOLD)
        point = Setpoint("calm", 0.0, 0.0, 0.0, kp, kd, c.calm_gain)
        self._add("calm", c.calm_s, lambda tau: point)

    def _excite(self) -> None:
        c = self.config
        kp, kd = self._gains(_STIFF)
        w, a = c.omega, c.excitation_amplitude
        length = 2.0 * math.pi * int(c.decay_cycles) / w

        def setpoint(tau: float) -> Setpoint:
            return Setpoint("excite", a * (1.0 - math.cos(w * tau)), a * w * math.sin(w * tau),
                            0.0, kp, kd)

        self._add("excite", length, setpoint)

    def frequency_at(self, t: float) -> Optional[float]:
        """The chirp's instantaneous frequency at program time ``t`` (s), Hz; None outside it."""
        for p in self.phases:
            if p.name == "chirp" and p.start_s <= t < p.end_s:
                c = self.config
                return c.chirp_f0_hz * (c.chirp_f1_hz / c.chirp_f0_hz) ** (
                    (t - p.start_s) / c.chirp_s)
        return None

    def at(self, t: float) -> Setpoint:
        """The setpoint at ``t`` s since the program's start (``done`` after its end)."""
        if not (t >= 0.0) or t >= self._end:
            return Setpoint(DONE)
        lo, hi = 0, len(self._starts) - 1
        while lo < hi:                       # the last segment starting at or before t
            mid = (lo + hi + 1) // 2
            if self._starts[mid] <= t:
                lo = mid
            else:
                hi = mid - 1
        segment = self._segments[lo]
        return segment.at(t - segment.start)


@dataclass(frozen=True)
class Command:
    """The identify command of one sample and its parts (u; reference in rad)."""

    u: float
    feedforward: float
    feedback: float
    reference: float
    reference_velocity: float


def command(point: Setpoint, x: Sequence[float], origin: float, config: IdentifyConfig,
            command_limit: float) -> Command:
    """The command the program's ``point`` asks for at the measured state ``x``.

    Parameters
    ----------
    point : Setpoint
        The program's setpoint now.
    x : sequence of 4 float
        Measured (theta, theta_dot, phi, phi_dot), rad and rad/s; finite.
    origin : float
        The arm angle at the program's start, rad.
    config : IdentifyConfig
        For the amplitude and the arm range.
    command_limit : float
        The controller's command limit, u.

    Returns
    -------
    Command
        ``u`` clipped to min(amplitude, command_limit); the reference
        (``calm``: with the pendulum's velocity in) clipped to +-arm_range.
    """
    _, theta_dot, phi, phi_dot = x
    r = point.reference + point.calm_gain * theta_dot
    r = min(max(r, -config.arm_range), config.arm_range)
    feedback = point.kp * (r - (phi - origin)) + point.kd * (point.reference_velocity - phi_dot)
    raw = point.feedforward + feedback
    limit = min(config.amplitude, command_limit)
    u = min(max(raw, -limit), limit)
    return Command(u, point.feedforward, feedback, r, point.reference_velocity)


def swing(theta: float) -> float:
    """The pendulum's angle from hanging, |theta - pi| wrapped to [0, pi], rad."""
    return abs(math.pi - abs(math.remainder(theta, 2.0 * math.pi)))
