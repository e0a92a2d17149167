"""The offline plant step against MuJoCo stepping an equivalent two-joint model, same run.

Both integrate the same Furuta pendulum with RK4 at the same step (h /
substeps) for the same sample period h, one sample per call, the command
held over it:

* ours: :class:`furuta_sim.plant.Plant` (the seed's parameters, no
  effects), ``step(u)``;
* MuJoCo: an arm on a vertical hinge and a pendulum on a hinge along the
  arm at its end; the pendulum a mass M at l with inertia Jp about its
  centre across its axis (thin along it), the arm J + m r^2 about the
  vertical, the motor torque g u. That gives the model's a, b and c
  exactly; its d = l g (M + m/2) needs a gravity of d / (M l) (twice g for
  the seed's numbers: the seed's rod mass enters d but not c, which one
  rigid body cannot do), so the gravity is set to that.

First the two are checked to be the same pendulum: from the same tilted
start under the same command sequence their states must agree to a small
fraction of the motion (printed; the run stops if they do not). Then each
is timed over the same number of samples, alternating, and the median of
the rounds printed, with the ratio. Asserts nothing else.

    .venv/bin/python bench/mujoco_step.py [--samples 20000] [--rounds 5] [--h 0.01] [--substeps 10]
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from furuta_sim.model import PendulumParameters
from furuta_sim.plant import Plant


def mjcf(p: PendulumParameters, dt: float) -> str:
    """The equivalent MuJoCo model (see the module docstring); joint qpos = (phi, theta)."""
    gravity = p.d / (p.M * p.l)
    arm_z = p.J + p.m * p.r ** 2
    return f"""
<mujoco model="furuta">
  <option timestep="{dt!r}" integrator="RK4" gravity="0 0 {-gravity!r}"/>
  <worldbody>
    <body name="arm">
      <joint name="phi" type="hinge" axis="0 0 1" damping="0" armature="0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{arm_z!r} {arm_z!r} {arm_z!r}"/>
      <body name="pendulum" pos="{p.r!r} 0 0">
        <joint name="theta" type="hinge" axis="1 0 0" damping="0" armature="0"/>
        <inertial pos="0 0 {p.l!r}" mass="{p.M!r}" diaginertia="{p.Jp!r} {p.Jp!r} 1e-12"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="phi" gear="{p.g!r}" ctrllimited="false"/>
  </actuator>
</mujoco>"""


class MujocoPlant:
    """MuJoCo's model stepped one sample (``substeps`` steps) per call, the command held."""

    def __init__(self, p: PendulumParameters, h: float, substeps: int) -> None:
        import mujoco
        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(mjcf(p, h / substeps))
        self.data = mujoco.MjData(self.model)
        self.substeps = substeps

    def reset(self, x) -> None:
        theta, theta_dot, phi, phi_dot = x
        self._mj.mj_resetData(self.model, self.data)
        # MuJoCo's theta turns the other way about the arm's axis than the model's
        self.data.qpos[:] = (phi, -theta)
        self.data.qvel[:] = (phi_dot, -theta_dot)

    def step(self, u: float) -> None:
        self.data.ctrl[0] = u
        for _ in range(self.substeps):
            self._mj.mj_step(self.model, self.data)

    @property
    def state(self):
        phi, theta = self.data.qpos
        phi_dot, theta_dot = self.data.qvel
        return (-theta, -theta_dot, phi, phi_dot)


def agreement(ours: Plant, theirs: MujocoPlant, commands: np.ndarray) -> float:
    """Largest state difference over the run, as a share of the largest motion."""
    start = (0.6, 0.0, 0.0, 0.0)
    ours.reset(start)
    theirs.reset(start)
    diff, span = 0.0, 0.0
    for u in commands:
        ours.step(float(u))
        theirs.step(float(u))
        a, b = np.array(ours.state), np.array(theirs.state)
        diff = max(diff, float(np.max(np.abs(a - b))))
        span = max(span, float(np.max(np.abs(a))))
    return diff / span


def seconds_per_sample(plant, commands: list[float]) -> float:
    """Wall seconds per ``step`` over ``commands`` (Python floats: no conversion timed)."""
    plant.reset((0.6, 0.0, 0.0, 0.0))
    start = time.perf_counter()
    for u in commands:
        plant.step(u)
    return (time.perf_counter() - start) / len(commands)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--h", type=float, default=0.01)
    parser.add_argument("--substeps", type=int, default=10)
    args = parser.parse_args(argv)
    import mujoco
    p = PendulumParameters()
    ours = Plant(p, h=args.h, substeps=args.substeps)
    theirs = MujocoPlant(p, args.h, args.substeps)
    rng = np.random.default_rng(0)
    k = np.arange(300)
    check = 0.3 * np.sin(2 * math.pi * 0.7 * args.h * k) + 0.05 * rng.standard_normal(k.size)
    share = agreement(ours, theirs, check)
    print(f"MuJoCo {mujoco.__version__}, RK4 at {args.h / args.substeps * 1e3:g} ms, "
          f"{args.substeps} steps per {args.h * 1e3:g} ms sample")
    print(f"same pendulum: largest state difference over {check.size} samples "
          f"{share:.2e} of the largest motion")
    if not share < 1e-3:
        print("the two models disagree: no timing")
        return 1
    commands = [float(u) for u in 0.2 * np.sin(np.arange(args.samples) * 0.01)]
    times = {"ours": [], "mujoco": []}
    for _ in range(args.rounds):
        times["ours"].append(seconds_per_sample(ours, commands))
        times["mujoco"].append(seconds_per_sample(theirs, commands))
    ours_us = statistics.median(times["ours"]) * 1e6
    theirs_us = statistics.median(times["mujoco"]) * 1e6
    print(f"per sample, median of {args.rounds} rounds of {args.samples}: ours {ours_us:.1f} us,"
          f" MuJoCo {theirs_us:.1f} us; ours / MuJoCo {ours_us / theirs_us:.2f}")
    print(f"real-time factor at h = {args.h * 1e3:g} ms: ours {args.h / (ours_us * 1e-6):.0f}x,"
          f" MuJoCo {args.h / (theirs_us * 1e-6):.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
