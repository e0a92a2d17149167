"""The gap diagnosis as a self-contained HTML page with plots (no rclpy)."""
from __future__ import annotations

import html
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.signal import welch  # noqa: E402

from furuta_gap.data import Recording  # noqa: E402
from furuta_gap.diagnose import Diagnosis  # noqa: E402

from .run_report import html_page, png  # noqa: E402

_SCATTER_POINTS = 4000


def _binned(x: np.ndarray, y: np.ndarray, bins: int = 30):
    edges = np.linspace(np.quantile(x, 0.01), np.quantile(x, 0.99), bins + 1)
    labels = np.digitize(x, edges) - 1
    centres, means = [], []
    for b in range(bins):
        sel = labels == b
        if sel.sum() >= 5:
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            means.append(float(y[sel].mean()))
    return np.array(centres), np.array(means)


def figures(d: Diagnosis, rec: Recording) -> list[tuple[str, str]]:
    """(caption, base64 PNG) of the diagnosis."""
    out = []
    ctx, r = d.ctx, d.residual
    t = rec.t[ctx.k]
    after = r - d.change if d.change is not None else None
    label = d.result["verdict"]

    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("pendulum", "arm"))):
        ax.plot(t, r[:, i], lw=0.5, label="nominal model")
        if after is not None:
            ax.plot(t, after[:, i], lw=0.5, label=f"with {label}")
        if d.test is not None:
            ax.fill_between(t, 0, 1, where=d.test, transform=ax.get_xaxis_transform(),
                            color="k", alpha=0.06, lw=0)
        ax.set_ylabel(f"{name} residual [{_unit(d)}]")
    axes[0].legend(loc="upper right")
    axes[1].set_xlabel("t [s] (held-out blocks shaded)")
    out.append(("One-step residual per equation, before and after the effect "
                "(force model)", png(fig)))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    pick = np.linspace(0, len(t) - 1, min(len(t), _SCATTER_POINTS)).astype(int)
    v = ctx.velocity[:, 1]
    axes[0].scatter(v[pick], r[pick, 1], s=2, alpha=0.3, label="samples")
    c, m = _binned(v, r[:, 1])
    axes[0].plot(c, m, "k-", lw=1.5, label="binned mean")
    if d.change is not None:
        c2, m2 = _binned(v, d.change[:, 1])
        axes[0].plot(c2, m2, "r--", lw=1.5, label=f"{label} (fitted)")
    axes[0].set_xlabel("arm velocity [rad/s]")
    axes[0].set_ylabel(f"arm residual [{_unit(d)}]")
    axes[0].legend()
    c, m = _binned(ctx.phi_mid, r[:, 1])
    axes[1].plot(c, m, "k-", lw=1.5, label="arm residual, binned")
    if d.change is not None:
        c2, m2 = _binned(ctx.phi_mid, d.change[:, 1])
        axes[1].plot(c2, m2, "r--", lw=1.5, label=f"{label} (fitted)")
    axes[1].set_xlabel("arm angle [rad]")
    axes[1].set_ylabel(f"mean arm residual [{_unit(d)}]")
    axes[1].legend()
    out.append(("Arm residual against arm velocity (friction shows here) and arm angle "
                "(a spring shows here)", png(fig)))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    c, m = _binned(ctx.theta, r[:, 0])
    axes[0].plot(c, m, "k-", label="pendulum residual, binned")
    if d.change is not None:
        c2, m2 = _binned(ctx.theta, d.change[:, 0])
        axes[0].plot(c2, m2, "r--", label=f"{label} (fitted)")
    axes[0].set_xlabel("theta [rad]")
    axes[0].set_ylabel(f"mean pendulum residual [{_unit(d)}]")
    axes[0].legend()
    c, m = _binned(ctx.velocity[:, 0], r[:, 0])
    axes[1].plot(c, m, "k-")
    axes[1].set_xlabel("pendulum velocity [rad/s]")
    axes[1].set_ylabel(f"mean pendulum residual [{_unit(d)}]")
    out.append(("Pendulum residual against angle (a sensor offset shows as cos theta) and "
                "velocity (joint friction)", png(fig)))

    fs = 1.0 / ctx.intervals.h
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, (ax, name) in enumerate(zip(axes, ("pendulum", "arm"))):
        f, p = welch(r[:, i] * d.weight[:, i], fs=fs, nperseg=min(512, len(t)))
        ax.semilogy(f, p, label="nominal")
        if after is not None:
            f, p = welch(after[:, i] * d.weight[:, i], fs=fs, nperseg=min(512, len(t)))
            ax.semilogy(f, p, label=f"with {label}")
        ax.set_title(f"{name} equation")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("PSD [noise units/Hz]")
        ax.legend()
    out.append(("Residual spectra in noise units (white noise is flat)", png(fig)))

    s = d.result["structure"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    lag_s = s["lag_step_s"]
    for name in ("pendulum", "arm"):
        rho = np.array(s[name]["autocorrelation"])
        axes[0].plot(np.arange(rho.size) * lag_s * 1e3, rho, label=name)
        xc = np.array(s[name]["command_cross_correlation"])
        lags = (np.arange(xc.size) - (xc.size - 1) // 2) * lag_s * 1e3
        axes[1].plot(lags, xc, label=name)
    for ax in axes:
        ax.axhspan(-s["white_bound"], s["white_bound"], color="k", alpha=0.1)
        ax.set_xlabel("lag [ms]")
        ax.legend()
    axes[0].set_ylabel("residual autocorrelation")
    axes[1].set_ylabel("correlation with the command")
    out.append(("Residual structure: autocorrelation and cross-correlation with the command "
                "(a delay peaks at its lag); grey: the white-noise band", png(fig)))

    cl = d.result.get("closed_loop") or {}
    if cl.get("bags"):
        from .analyze import signals_from_bag
        from furuta_bag.bagfile import read_bag
        fig, ax = plt.subplots(figsize=(10, 4))
        ax.plot(rec.t, rec.x[:, 2], lw=0.8, label="recorded")
        for name, path in cl["bags"].items():
            try:
                sig, _ = signals_from_bag(read_bag(path))
            except Exception:          # a missing re-run bag only loses its curve
                continue
            ax.plot(sig.t, sig.phi, lw=0.8, label=f"re-run, {name} plant")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("phi [rad]")
        ax.legend()
        out.append(("Closed loop: the recorded arm angle and the scenario re-run on the "
                    "nominal and on the augmented plant", png(fig)))
    return out


def _unit(d: Diagnosis) -> str:
    """The residual's unit: generalised force (u) or, from the angles only, rad."""
    return "u" if d.ctx.residual == "velocity" else "rad"


def write_report(d: Diagnosis, rec: Recording, path: Path) -> Path:
    """Write the diagnosis report to ``path``."""
    r = d.result
    rows = "".join(
        f"<tr><td style='text-align:left'>{html.escape(e['name'])}</td>"
        + (f"<td>{100 * e['heldout_reduction']:.1f} %</td>" if e["heldout_reduction"] is not None
           else "<td>- (no significant gap)</td>")
        + f"<td>{e['significance_sigma']:.1f}</td>"
        f"<td style='text-align:left'>{html.escape(', '.join(f'{k} = {v:.5g}' for k, v in e['parameters'].items()))}</td>"
        f"<td>{html.escape(e['scored_by'])}</td></tr>" for e in r["effects"])
    shares = ", ".join(f"{c['name']} {100 * c['share']:.0f} %" for c in r["channels"])
    intro = (f"<p>Bag: {html.escape(str(r.get('bag', '')))}. Verdict: "
             f"<b>{html.escape(r['verdict'])}</b>. Share of the gap by equation: {shares}. "
             f"Held-out gap: {r['gap']['excess_per_sample']:.2f} noise variances per sample "
             f"({r['gap']['significance_sigma']:.0f} sigma).</p>"
             "<table><tr><th>effect</th><th>held-out gap reduction</th><th>sigma</th>"
             f"<th>parameters</th><th>scored by</th></tr>{rows}</table>")
    path.write_text(html_page("Furuta sim-to-real gap", intro, figures(d, rec)))
    return path
