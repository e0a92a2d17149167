"""The validation cases: truth plants with an effect withheld from the nominal one.

Each case names the effect (or pair) the truth plant has and the nominal
model lacks, at a magnitude a real rig of the seed's size shows, with the
seed's sensor noise. Magnitudes, with their reasons:

* arm Coulomb 0.03 u: the seed's own estimate (eq. 18);
* arm viscous 0.005 u/(rad/s): the seed's fit gave 0.002 to 0.005;
* arm friction offset 0.003 u: the seed's direction dependence;
* arm stiction 0.045 u over a Coulomb level of 0.03 (the nominal keeps that
  Coulomb: breakaway friction is only ever seen on top of Coulomb friction),
  Stribeck velocity 0.05 rad/s;
* pendulum Coulomb 2e-4 u (2 mN m) and viscous 1e-4 u/(rad/s): a small
  ball bearing; the pendulum's own inertia is 40 times below the arm's, so
  its joint friction is a small force;
* input dead zone 0.01 u and gain 0.9: a motor amplifier's offset band and a
  10 % gain error;
* input delay 2 samples (20 ms at 100 Hz): a USB or serial round trip;
* input limit 0.12 u against the nominal's 1: an amplifier that saturates
  below the controller's command limit. The swing-up is bang-bang at
  0.15 u: with a limit below the balance commands' range too (0.1, 0.05)
  the data hold only two command levels, where a saturation, a gain and a
  dead zone remove the same force (``ambiguous``, rightly); at 0.12 the
  balance and the arm steps' commands vary across the limit;
* pendulum sensor offset 0.015 rad (0.9 degree): an upright calibration
  error, the seed's suspect for part of its limit cycle;
* arm spring 0.003 u/rad: an encoder cable that pulls back with 0.003 u for
  each radian the arm turns (the Qube's main unmodelled effect);
* arm end stops at -0.8 and 6.4 rad, stiffness 0.3 u/rad (2.9 N m/rad, a
  foam or rubber bumper), damping 0.01 u/(rad/s) (a damping ratio of 0.1).
  ``identify`` keeps the arm within 1 rad of its start, as a rig with stops
  needs: its staircase and ramps press the lower stop 0.2 rad deep in every
  run, and never come near the upper one. ``gap``'s swing-up carries the
  arm from hanging at 0 to 4.5 to 6.2 rad at 6 s (by seed and sensor
  pipeline, on the independent truth plant), and its +1 rad steps press
  the upper stop in 8 of 12 runs; the other 4 never reach it and hold no
  contact. A stop inside the swing-up's path does not give a fair case:
  at 5.0 rad every run presses it during the swing-up, but once, for half
  a second, and 7 of 12 diagnoses see no gap on the held-out third; at
  4.8 or 5.5 rad, or stiffer (1 u/rad at 5.2 rad, 3 u/rad at 5.4), it
  turns the swing-up aside and 1 to 4 of 12 runs are not caught at 6 s. A
  hard stop (the QUBE-Servo's 50 N m/rad, 5 u/rad) would turn the arm
  angle's noise (2.3 mrad) into a torque noise ten times the residual's
  floor while in contact, and its damper's jump c phi_dot on contact into
  one that the noise switches on and off: even the truth's own simulator
  would miss by far more than noise there;
* arm cogging 0.002 u (20 mN m, about 1 % of the swing-up's 1.5 N m), 12
  periods per turn (the nominal's: the diagnosis fits amplitude and phase
  at the nominal's period count), phase 0.5 rad. The residual's floor on
  the arm is about 1.2e-3 u per sample at the seed's velocity noise: a
  cogging of a few mN m (1e-3 u) adds 0.2 noise variances per sample, too
  little for a verdict on the held-out third of 20 s; 0.002 u adds 0.6;
* motor lag 7 ms at 10 ms samples: a DC motor's electrical time constant
  L/R with its amplifier's current loop, 0.7 of a sample (no whole-sample
  delay describes it).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from .candidates import NONE

#: Plant parameters of each single effect at its validation magnitude.
EFFECT_VALUES: dict[str, dict] = {
    "coulomb_arm": {"arm_friction.coulomb": 0.03},
    "viscous_arm": {"arm_friction.viscous": 0.005},
    "friction_offset_arm": {"arm_friction.offset": 0.003},
    "stiction_arm": {"arm_friction.stiction": 0.045, "arm_friction.stribeck_velocity": 0.05},
    "coulomb_pendulum": {"pendulum_friction.coulomb": 2e-4},
    "viscous_pendulum": {"pendulum_friction.viscous": 1e-4},
    "input_deadzone": {"actuator.deadzone": 0.01},
    "input_gain": {"actuator.gain": 0.9},
    "input_delay": {"actuator.delay_samples": 2},
    "input_limit": {"actuator.limit": 0.12},
    "sensor_offset_pendulum": {"sensor.offset_theta": 0.015},
    "spring_arm": {"spring.stiffness": 0.003},
    "end_stop_arm": {"end_stop.lower": -0.8, "end_stop.upper": 6.4,
                     "end_stop.stiffness": 0.3, "end_stop.damping": 0.01},
    "cogging_arm": {"cogging.amplitude": 0.002, "cogging.phase": 0.5},
    "motor_lag": {"actuator.lag_s": 0.007},
    NONE: {},
}

#: What the nominal model of a case keeps that the base plant lacks.
_NOMINAL_EXTRA: dict[str, dict] = {"stiction_arm": {"arm_friction.coulomb": 0.03}}

#: Pairs: one effect does not explain the gap.
PAIRS: tuple[tuple[str, str], ...] = (
    ("coulomb_arm", "spring_arm"),
    ("viscous_arm", "input_delay"),
    ("coulomb_arm", "sensor_offset_pendulum"),
)


@dataclass(frozen=True)
class Case:
    """A truth plant and the nominal model it is diagnosed against (parameter overrides)."""

    effect: str                     # the expected verdict
    nominal: Mapping = field(default_factory=dict)
    truth: Mapping = field(default_factory=dict)


def cases(*, pairs: bool = True) -> list[Case]:
    """Every single effect, ``none``, and (by default) the pairs."""
    out = []
    for name, values in EFFECT_VALUES.items():
        extra = _NOMINAL_EXTRA.get(name, {})
        out.append(Case(name, dict(extra), {**extra, **values}))
    if pairs:
        for a, b in PAIRS:
            out.append(Case(f"{a}+{b}", {}, {**EFFECT_VALUES[a], **EFFECT_VALUES[b]}))
    return out
