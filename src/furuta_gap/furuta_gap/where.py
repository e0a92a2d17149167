"""Where the nominal model misses: channel, regime and structure of the residual.

Every figure is in noise units: a sample's weighted squared residual is
``(r / sigma)^2`` per channel, 1 on average when sensor noise is all there
is, so its *excess* over 1 is the part the model misses. A bin's ``share``
is its part of the total positive excess; ``excess_per_sample`` says how
concentrated the miss is there (1.0 = one noise variance per sample).
"""
from __future__ import annotations

import math
from typing import Mapping, Optional

import numpy as np

from .model import CHANNELS, Context
from .stats import autocorrelation, cross_correlation

#: Arm speed bands, rad/s (the first is "near zero": within the stuck threshold).
_SPEED_EDGES = (0.05, 0.2, 0.5, 1.0, 2.0)
#: Pendulum angle bins by |theta|, rad: upright (the catch region), near, far, hanging.
_THETA_EDGES = (0.3, math.pi / 2, 2.5)
_THETA_NAMES = ("upright", "above_horizontal", "below_horizontal", "hanging")
_ARM_BINS = 5
#: Longest lag of the correlation structure, s.
_STRUCTURE_S = 0.3


def excess(residual: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Per-sample, per-channel excess over the noise floor, (m, 2), noise units."""
    return (residual * weight) ** 2 - 1.0


def channel_shares(ex: np.ndarray) -> list[dict]:
    """The contract's ``channels``: each equation's share of the positive excess."""
    totals = np.maximum(ex.sum(axis=0), 0.0)
    whole = float(totals.sum())
    return [{"name": name, "share": (float(totals[i]) / whole) if whole > 0 else 0.0,
             "excess": float(ex[:, i].sum()),
             "excess_per_sample": float(ex[:, i].mean())}
            for i, name in enumerate(CHANNELS)]


def _bins(ex: np.ndarray, residual: np.ndarray, labels: np.ndarray, names: list) -> list[dict]:
    total = float(np.maximum(ex.sum(axis=1), 0.0).sum()) or 1.0
    out = []
    for code, name in enumerate(names):
        sel = labels == code
        count = int(sel.sum())
        if not count:
            continue
        e = ex[sel].sum(axis=1)
        out.append({"bin": name, "samples": count,
                    "share": max(float(e.sum()), 0.0) / total,
                    "excess_per_sample": float(e.mean()),
                    "mean_residual_arm": float(residual[sel, 1].mean()),
                    "mean_residual_pendulum": float(residual[sel, 0].mean())})
    return out


def regimes(ex: np.ndarray, residual: np.ndarray, ctx: Context,
            mode_names: Mapping[int, str]) -> dict:
    """The excess split by controller mode, arm speed, direction, arm and pendulum angle."""
    rec = ctx.intervals.recording
    mode = rec.mode[ctx.k]
    codes = sorted(set(int(m) for m in mode))
    mode_labels = np.searchsorted(codes, mode)
    speed = np.abs(ctx.velocity[:, 1])
    stuck = ctx.stuck[:, 1]
    speed_labels = np.where(stuck, 0, 1 + np.searchsorted(_SPEED_EDGES, speed))
    speed_names = (["near_zero", f"<{_SPEED_EDGES[0]}"]
                   + [f"{a}-{b}" for a, b in zip(_SPEED_EDGES, _SPEED_EDGES[1:])]
                   + [f">{_SPEED_EDGES[-1]}"])
    direction = np.where(stuck, 0, np.where(ctx.velocity[:, 1] > 0, 1, 2))
    quantiles = np.quantile(ctx.phi_mid, np.linspace(0, 1, _ARM_BINS + 1)[1:-1])
    arm_labels = np.searchsorted(quantiles, ctx.phi_mid)
    edges = [float(ctx.phi_mid.min()), *quantiles.tolist(), float(ctx.phi_mid.max())]
    arm_names = [f"{a:+.2f}..{b:+.2f} rad" for a, b in zip(edges, edges[1:])]
    theta_labels = np.searchsorted(_THETA_EDGES, np.abs(ctx.theta))
    return {
        "mode": _bins(ex, residual, mode_labels,
                      [mode_names.get(c, f"mode_{c}") for c in codes]),
        "arm_speed": _bins(ex, residual, speed_labels, speed_names),
        "arm_direction": _bins(ex, residual, direction, ["near_zero", "forward", "backward"]),
        "arm_angle": _bins(ex, residual, arm_labels, arm_names),
        "pendulum_angle": _bins(ex, residual, theta_labels, list(_THETA_NAMES)),
    }


def structure(residual: np.ndarray, weight: np.ndarray, ctx: Context) -> dict:
    """Whiteness of each channel's residual and its cross-correlation with the command.

    A white residual has autocorrelations within +-1.96 / sqrt(m); a delay or
    missing input dynamics shows as a peak of the cross-correlation at a lag.
    Correlations use the consecutive part of the data as if it were one
    series (skipped intervals are few; they blur, not move, the peaks).
    """
    h = ctx.intervals.h
    lags = max(1, int(round(_STRUCTURE_S / h)))
    m = residual.shape[0]
    bound = 1.96 / math.sqrt(m)
    u = ctx.u_history[ctx.k]
    out = {"lag_step_s": h, "white_bound": bound}
    for i, name in enumerate(CHANNELS):
        z = residual[:, i] * weight[:, i]
        rho = autocorrelation(z, lags)
        lag_axis, xc = cross_correlation(z, u, lags)
        peak = int(np.argmax(np.abs(xc)))
        out[name] = {
            "autocorrelation": rho.tolist(),
            "outside_white_bound": float(np.mean(np.abs(rho[1:]) > bound)),
            "ljung_box_q": float(m * (m + 2) * np.sum(rho[1:] ** 2 / (m - np.arange(1, lags + 1)))),
            "command_cross_correlation": xc.tolist(),
            "command_peak_lag_s": float(lag_axis[peak] * h),
            "command_peak_value": float(xc[peak]),
        }
    return out


def velocity_curve(residual: np.ndarray, ctx: Context, bins: int = 24,
                   change: Optional[np.ndarray] = None) -> list[dict]:
    """Mean arm residual against arm velocity (the friction curve the model misses), u."""
    v = ctx.velocity[:, 1]
    lim = float(np.quantile(np.abs(v), 0.98)) or 1.0
    edges = np.linspace(-lim, lim, bins + 1)
    labels = np.digitize(v, edges) - 1
    out = []
    for b in range(bins):
        sel = labels == b
        if sel.sum() < 5:
            continue
        row = {"velocity": float(0.5 * (edges[b] + edges[b + 1])), "samples": int(sel.sum()),
               "mean_residual_arm": float(residual[sel, 1].mean())}
        if change is not None:
            row["mean_effect_arm"] = float(change[sel, 1].mean())
        out.append(row)
    return out
