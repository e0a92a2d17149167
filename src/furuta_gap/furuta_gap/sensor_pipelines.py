"""Sensor pipelines of a real rig: what is logged and what the controller sees (no rclpy).

A pipeline turns the state at the sensors, sample by sample, into two
states: the one written to the log and the one handed to the controller.
Every pipeline is causal (it uses the present and past samples only) and
keeps its own memory; make one per run.

``gaussian``
    Gaussian noise on all four states with the plant values' ``noise.*``
    standard deviations (the project's simulated sensors without
    quantisation); log and controller get the same.
``encoder_filtered``
    Both angles from incremental encoders of N counts per turn: the count
    is ``floor(angle / (2 pi / N))`` and the angle ``count 2 pi / N``. The
    velocities are the device's first-order low-pass (time constant tau) of
    the backward difference of the counts.
``encoder_lagged``
    Encoder angles; the velocities from a second-order tracking loop on the
    counts (an alpha-beta tracker with a critically damped double pole, the
    sampled form of the phase-locked loop an ODrive runs). Its velocity lags
    the true one by ``lag_samples`` samples (exactly, for a constant
    acceleration).
``angles_only``
    Encoder angles; the controller gets the ``encoder_filtered`` velocities,
    but the log holds NaN for both velocities (a rig logging angles only).

theta is reported wrapped to (-pi, pi]; phi is continuous. The state passed
to :meth:`Pipeline.measure` is the one at the sensors' shafts, i.e. with the
sensors' mounting offsets already in (``TruthPlant.sensed_state``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence, Tuple

import numpy as np

KINDS = ("gaussian", "encoder_filtered", "encoder_lagged", "angles_only")
#: The plant table's sensor noise sd per state (rad, rad/s), in state order.
NOISE_KEYS = ("noise.theta", "noise.theta_dot", "noise.phi", "noise.phi_dot")
_ENCODER_KINDS = KINDS[1:]

#: Encoder resolutions (counts per turn) a rig plausibly has, 1000-10000.
ENCODER_COUNTS = (1000, 1024, 2000, 2048, 2500, 4000, 4096, 5000, 8000, 8192, 10000)


@dataclass(frozen=True)
class PipelineConfig:
    """One sensor pipeline's settings.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    counts_theta, counts_phi : int
        Encoder counts per turn of the pendulum and arm encoders (encoder
        kinds; ignored by ``gaussian``).
    filter_tau_s : float
        Time constant of the velocity low-pass, s (``encoder_filtered``,
        ``angles_only``).
    lag_samples : float
        Velocity lag of the tracking loop, samples, >= 0.5
        (``encoder_lagged``; 0.5 is the plain backward difference).
    """

    kind: str
    counts_theta: int = 0
    counts_phi: int = 0
    filter_tau_s: float = 0.0
    lag_samples: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"pipeline kind {self.kind!r} is not one of {', '.join(KINDS)}")
        if self.kind in _ENCODER_KINDS:
            if not (int(self.counts_theta) >= 1 and int(self.counts_phi) >= 1):
                raise ValueError(f"{self.kind}: encoder counts must be positive, got "
                                 f"{self.counts_theta}, {self.counts_phi}")
        if self.kind in ("encoder_filtered", "angles_only"):
            if not (self.filter_tau_s >= 0.0 and math.isfinite(self.filter_tau_s)):
                raise ValueError(f"{self.kind}: filter_tau_s must be >= 0")
        if self.kind == "encoder_lagged":
            if not (self.lag_samples >= 0.5 and math.isfinite(self.lag_samples)):
                raise ValueError("encoder_lagged: lag_samples must be >= 0.5 (the backward "
                                 "difference's own half sample)")


class Pipeline:
    """Base of the pipelines: :meth:`measure` once per sample, in order.

    Parameters
    ----------
    config : PipelineConfig
        The settings.
    h : float
        Sample period, s.
    """

    def __init__(self, config: PipelineConfig, h: float) -> None:
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"sample period h = {h} must be positive")
        self.config = config
        self.h = float(h)

    def measure(self, state: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        """(logged state, controller state) for the sensors' state now.

        Parameters
        ----------
        state : sequence of 4 float
            (theta, theta_dot, phi, phi_dot) at the sensors, rad and rad/s.

        Returns
        -------
        logged, controller : ndarray, shape (4,)
            (theta wrapped to (-pi, pi], theta_dot, phi, phi_dot), rad and
            rad/s; ``logged`` may hold NaN velocities.
        """
        raise NotImplementedError


def wrap(angle: float) -> float:
    """``angle`` wrapped to (-pi, pi], rad."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class GaussianPipeline(Pipeline):
    """Gaussian noise on all four states (``noise.theta`` ... ``noise.phi_dot`` of the values)."""

    def __init__(self, config: PipelineConfig, h: float, values: Mapping,
                 rng: np.random.Generator) -> None:
        super().__init__(config, h)
        self.sigma = np.array([float(values[k]) for k in NOISE_KEYS])
        if not np.all(self.sigma >= 0.0):
            raise ValueError(f"noise standard deviations must be >= 0, got {self.sigma}")
        self.rng = rng

    def measure(self, state: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        y = np.asarray(state, dtype=float) + self.sigma * self.rng.standard_normal(4)
        y[0] = wrap(float(y[0]))
        return y, y.copy()


class _Encoder:
    """An incremental encoder of ``counts`` per turn: count = floor(angle / step)."""

    def __init__(self, counts: int) -> None:
        self.step = 2.0 * math.pi / int(counts)

    def count(self, angle: float) -> int:
        return math.floor(angle / self.step)


class _DifferenceLowPass:
    """Backward difference of counts, then a first-order low-pass (exact for a held input)."""

    def __init__(self, step: float, h: float, tau: float) -> None:
        self.scale = step / h
        self.alpha = 1.0 if tau <= 0.0 else -math.expm1(-h / tau)
        self.last = None
        self.y = 0.0

    def update(self, count: int) -> float:
        diff = 0.0 if self.last is None else (count - self.last) * self.scale
        self.last = count
        self.y += self.alpha * (diff - self.y)
        return self.y


class _Tracker:
    """Second-order tracking loop (alpha-beta, critically damped) on the counts.

    With the double closed-loop pole p, alpha = 1 - p^2 and beta = (1 - p)^2;
    the velocity estimate then lags a constant-acceleration input by
    ``alpha / beta - 1/2 = (1 + p) / (1 - p) - 1/2`` samples, so p follows
    from the lag. p = 0 (lag 1/2) is the backward difference.
    """

    def __init__(self, step: float, h: float, lag_samples: float) -> None:
        ratio = lag_samples + 0.5
        self.pole = (ratio - 1.0) / (ratio + 1.0)
        self.alpha = 1.0 - self.pole ** 2
        self.beta = (1.0 - self.pole) ** 2
        self.step = step
        self.h = h
        self.pos = None       # estimated position, counts
        self.vel = 0.0        # estimated velocity, counts per sample

    @property
    def bandwidth(self) -> float:
        """The loop's equivalent bandwidth -ln(p) / h, rad/s (inf for the backward difference)."""
        return math.inf if self.pole <= 0.0 else -math.log(self.pole) / self.h

    def update(self, count: int) -> float:
        if self.pos is None:
            self.pos = float(count)
        predicted = self.pos + self.vel
        residual = count - predicted
        self.pos = predicted + self.alpha * residual
        self.vel += self.beta * residual
        return self.vel * self.step / self.h


class EncoderPipeline(Pipeline):
    """The encoder kinds: quantised angles and a velocity estimator per channel."""

    def __init__(self, config: PipelineConfig, h: float) -> None:
        super().__init__(config, h)
        self.encoders = (_Encoder(config.counts_theta), _Encoder(config.counts_phi))
        if config.kind == "encoder_lagged":
            self.estimators = tuple(_Tracker(e.step, self.h, config.lag_samples)
                                    for e in self.encoders)
        else:
            self.estimators = tuple(_DifferenceLowPass(e.step, self.h, config.filter_tau_s)
                                    for e in self.encoders)
        self.log_velocities = config.kind != "angles_only"

    def measure(self, state: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
        th, _, ph, _ = (float(s) for s in state)
        enc_th, enc_ph = self.encoders
        c_th, c_ph = enc_th.count(th), enc_ph.count(ph)
        thd = self.estimators[0].update(c_th)
        phd = self.estimators[1].update(c_ph)
        controller = np.array([wrap(c_th * enc_th.step), thd, c_ph * enc_ph.step, phd])
        logged = controller.copy()
        if not self.log_velocities:
            logged[[1, 3]] = np.nan
        return logged, controller


def make_pipeline(config: PipelineConfig, *, h: float, values: Mapping,
                  rng: np.random.Generator) -> Pipeline:
    """A fresh pipeline for ``config``.

    Parameters
    ----------
    config : PipelineConfig
        Which pipeline, and its settings.
    h : float, keyword-only
        Sample period, s.
    values : Mapping, keyword-only
        Plant parameter values (``gaussian`` reads ``noise.*`` from them).
    rng : numpy.random.Generator, keyword-only
        Noise generator (``gaussian``).
    """
    if config.kind == "gaussian":
        return GaussianPipeline(config, h, values, rng)
    return EncoderPipeline(config, h)


def pipeline_configs(seed: int) -> dict[str, PipelineConfig]:
    """One config of every kind, with rig-like values drawn from ``seed`` (deterministic).

    The encoder kinds share one draw of the rig's encoders (counts per turn
    from :data:`ENCODER_COUNTS`), the low-pass time constant (1-10 ms) and
    the tracking loop's lag (0.5-2 samples).
    """
    rng = np.random.default_rng([int(seed), 0x5E4504])
    counts_theta = int(rng.choice(ENCODER_COUNTS))
    counts_phi = int(rng.choice(ENCODER_COUNTS))
    tau = float(rng.uniform(1e-3, 10e-3))
    lag = float(rng.uniform(0.5, 2.0))
    encoders = dict(counts_theta=counts_theta, counts_phi=counts_phi, filter_tau_s=tau,
                    lag_samples=lag)
    return {"gaussian": PipelineConfig("gaussian"),
            **{kind: PipelineConfig(kind, **encoders) for kind in _ENCODER_KINDS}}


def pipeline_like(sensors: Mapping, h: float) -> tuple[PipelineConfig, dict, str]:
    """The pipeline that makes data like a recording's, from its sensor report.

    Parameters
    ----------
    sensors : mapping
        The diagnosis's sensor report (``result["data"]["velocity"]``, from
        :func:`furuta_gap.sensing_choice.sensor_report`): the angles' grids
        and where the velocities come from.
    h : float
        Sample period, s.

    Returns
    -------
    config : PipelineConfig
        Encoders of the detected counts per turn where both angles are on a
        grid, with the velocities as detected: a filtered difference
        (``encoder_filtered`` at its tau), a lagged estimate
        (``encoder_lagged`` at its lag, at least the backward difference's
        half sample), absent (``angles_only``), otherwise the plain
        difference of the counts. Gaussian noise where an angle is
        continuous.
    noise : dict
        ``noise.*`` values for a Gaussian pipeline where the report measured
        them (an independent velocity's noise); empty otherwise.
    description : str
        One line saying what was chosen and why.
    """
    counts = [(sensors.get(f"{n}_quantisation") or {}).get("counts_per_turn")
              for n in ("theta", "phi")]
    velocity = [sensors.get(n) or {} for n in ("theta_dot", "phi_dot")]
    kinds = [v.get("kind") for v in velocity]
    if not all(isinstance(n, int) and n >= 1 for n in counts):
        noise = {key: float(v["noise_sigma"]) for key, v in
                 zip(("noise.theta_dot", "noise.phi_dot"), velocity)
                 if v.get("kind") == "independent" and v.get("noise_sigma") is not None}
        return (PipelineConfig("gaussian"), noise,
                "Gaussian noise (an angle is not on an encoder's grid)")
    grid = dict(counts_theta=int(counts[0]), counts_phi=int(counts[1]))
    where = f"encoders of {counts[0]} and {counts[1]} counts per turn"
    taus = [v.get("tau_s") for v in velocity if v.get("kind") == "filtered_difference"]
    lags = [v.get("lag_s") for v in velocity if v.get("kind") == "lagged_estimate"]
    if "filtered_difference" in kinds and all(t is not None for t in taus):
        tau = float(np.mean(taus))
        return (PipelineConfig("encoder_filtered", **grid, filter_tau_s=tau), {},
                f"{where}, velocities a difference filtered at tau {1e3 * tau:.3g} ms")
    if "lagged_estimate" in kinds and all(lag is not None for lag in lags):
        samples = max(0.5, float(np.mean(lags)) / h)
        return (PipelineConfig("encoder_lagged", **grid, lag_samples=samples), {},
                f"{where}, velocities a tracking loop {samples:.3g} samples behind")
    if all(k == "absent" for k in kinds):
        return (PipelineConfig("angles_only", **grid), {},
                f"{where}, no velocities logged")
    return (PipelineConfig("encoder_filtered", **grid), {},
            f"{where}, velocities the plain difference of the counts (logged ones: "
            f"{', '.join(str(k) for k in kinds)})")
