"""Metrics of a run from its signals (no rclpy): catch time, phases, step response."""
from __future__ import annotations

from typing import Optional

import numpy as np

BALANCE_MODE = 1


def catch_time(t: np.ndarray, mode: np.ndarray) -> Optional[float]:
    """Time of the first sample in balance mode, s; None if never caught."""
    idx = np.flatnonzero(mode == BALANCE_MODE)
    return float(t[idx[0]]) if idx.size else None


def phase_metrics(name: str, t: np.ndarray, phi: np.ndarray, theta: np.ndarray,
                  reference: np.ndarray, start_s: float, end_s: float) -> dict:
    """Arm and pendulum figures over [start_s, end_s).

    ``phi`` is the arm angle relative to the catch position, rad.

    Returns
    -------
    dict
        ``phi_rms`` (RMS of phi about its mean: the limit cycle's size),
        ``phi_p2p`` (peak to peak), ``phi_mean_error`` (mean of phi - reference),
        ``phi_rms_error`` (RMS of phi - reference), ``theta_rms`` (RMS of theta),
        ``theta_max_abs``,
        all rad; ``samples``.
    """
    m = (t >= start_s) & (t < end_s)
    result = {"name": name, "t_start_s": start_s, "t_end_s": end_s, "samples": int(m.sum())}
    if not m.any():
        return {**result, "phi_rms": None, "phi_p2p": None, "phi_mean_error": None,
                "phi_rms_error": None, "theta_rms": None, "theta_max_abs": None}
    p, th, r = phi[m], theta[m], reference[m]
    error = p - r
    return {**result,
            "phi_rms": float(np.sqrt(np.mean((p - p.mean()) ** 2))),
            "phi_p2p": float(np.ptp(p)),
            "phi_mean_error": float(np.mean(error)),
            "phi_rms_error": float(np.sqrt(np.mean(error ** 2))),
            "theta_rms": float(np.sqrt(np.mean(th ** 2))),
            "theta_max_abs": float(np.max(np.abs(th)))}


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, y0: float, y1: float,
                 settle_band: float = 0.02) -> dict:
    """Rise time (10-90 %), overshoot (%) and settling time (within band) of a step, s."""
    m = t >= t_step
    tt, yy = t[m] - t_step, (y[m] - y0) / (y1 - y0)
    if tt.size == 0:
        return {"rise_time_s": None, "overshoot_pct": None, "settling_time_s": None}

    def first(cond):
        idx = np.flatnonzero(cond)
        return float(tt[idx[0]]) if idx.size else None

    t10, t90 = first(yy >= 0.1), first(yy >= 0.9)
    outside = np.flatnonzero(np.abs(yy - 1.0) > settle_band)
    settling = None if outside.size and outside[-1] == yy.size - 1 else (
        float(tt[outside[-1] + 1]) if outside.size else 0.0)
    return {"rise_time_s": None if t10 is None or t90 is None else t90 - t10,
            "overshoot_pct": float(max(0.0, yy.max() - 1.0) * 100.0),
            "settling_time_s": settling}


def settle_time(t: np.ndarray, value: np.ndarray, target: float, band: float,
                t_start: float) -> Optional[float]:
    """Time after ``t_start`` from which ``value`` stays within ``band`` (relative) of target."""
    m = t >= t_start
    tt, vv = t[m], value[m]
    if tt.size == 0 or target == 0:
        return None
    outside = np.flatnonzero(np.abs(vv - target) > band * abs(target))
    if outside.size == 0:
        return 0.0
    if outside[-1] == tt.size - 1:
        return None
    return float(tt[outside[-1] + 1] - t_start)


def value_at(t: np.ndarray, value: np.ndarray, when: float) -> Optional[float]:
    """The last value at or before ``when``; None if there is none."""
    idx = np.flatnonzero(t <= when + 1e-9)
    return float(value[idx[-1]]) if idx.size else None


def friction_curve(t: np.ndarray, mode: np.ndarray, target: np.ndarray, velocity: np.ndarray,
                   u: np.ndarray, *, velocity_mode: int = 3, settle_fraction: float = 0.5) -> list:
    """The measured friction against velocity from the plateaus of a velocity sweep.

    Each run of samples in velocity mode with one target is a plateau; its
    last ``1 - settle_fraction`` gives the mean velocity (rad/s) and the mean
    command (u), which at constant velocity is the friction.
    """
    points = []
    in_mode = mode == velocity_mode
    k = 0
    n = t.size
    while k < n:
        if not in_mode[k]:
            k += 1
            continue
        j = k
        while j < n and in_mode[j] and target[j] == target[k]:
            j += 1
        start = k + int((j - k) * settle_fraction)
        if j - start >= 5 and target[k] != 0.0:
            points.append({"target_velocity": float(target[k]),
                           "velocity": float(np.mean(velocity[start:j])),
                           "friction": float(np.mean(u[start:j])),
                           "friction_std": float(np.std(u[start:j])),
                           "samples": int(j - start)})
        k = j
    return points


def limit_cycle(t: np.ndarray, phi: np.ndarray) -> dict:
    """Frequency (Hz) and amplitude (rad) of the strongest oscillation of ``phi``.

    From the spectrum of the detrended, Hann-windowed signal (above 0.05 Hz):
    the peak's frequency, refined by parabolic interpolation, and its
    amplitude corrected for the window's coherent gain.
    """
    if t.size < 32:
        return {"limit_cycle_hz": None, "limit_cycle_amplitude": None}
    h = float(np.median(np.diff(t)))
    y = phi - np.polyval(np.polyfit(t - t[0], phi, 1), t - t[0])
    window = np.hanning(y.size)
    spectrum = np.abs(np.fft.rfft(y * window))
    freqs = np.fft.rfftfreq(y.size, h)
    valid = freqs > 0.05
    if not valid.any():
        return {"limit_cycle_hz": None, "limit_cycle_amplitude": None}
    k = int(np.flatnonzero(valid)[np.argmax(spectrum[valid])])
    shift = 0.0
    if 0 < k < spectrum.size - 1:
        a, b, c = spectrum[k - 1], spectrum[k], spectrum[k + 1]
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom else 0.0
    amplitude = 2.0 * spectrum[k] / window.sum()
    return {"limit_cycle_hz": float((k + shift) / (y.size * h)),
            "limit_cycle_amplitude": float(amplitude)}
