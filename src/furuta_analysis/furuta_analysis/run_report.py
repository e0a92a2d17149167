"""A self-contained HTML report of a recorded run, with the seed's plots (no rclpy)."""
from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from furuta_common import topics  # noqa: E402

from .signals import RunSignals  # noqa: E402


def png(fig) -> str:
    """A figure as base64 PNG (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def _shade_phases(ax, phases) -> None:
    for i, p in enumerate(phases):
        ax.axvspan(p["t_start_s"], p["t_end_s"], color=f"C{i % 10}", alpha=0.08)


def figures(signals: RunSignals, result: dict) -> list[tuple[str, str]]:
    """(caption, base64 PNG) for every plot the run supports."""
    out = []
    t, phases = signals.t, result["phases"]
    phi_rel = signals.phi - signals.phi_offset
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    axes[0].plot(t, signals.theta, lw=0.7)
    axes[0].set_ylabel("theta [rad]")
    axes[1].plot(t, phi_rel, lw=0.7, label="phi - offset")
    axes[1].plot(t, signals.reference, lw=0.7, ls="--", label="reference")
    axes[1].set_ylabel("phi [rad]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(loc="upper right")
    for ax in axes:
        _shade_phases(ax, phases)
    out.append(("Measured pendulum and arm angles (phases shaded)", png(fig)))

    fig, ax = plt.subplots(figsize=(10, 3))
    ax.plot(t, signals.u, lw=0.6, label="u (sent)")
    layout = topics.CONTROLLER_STATUS_LAYOUT
    if signals.status.shape[1]:
        ax.plot(t, signals.status[:, layout.index("u_comp")], lw=0.6, label="compensation")
    ax.set_ylabel("u [seed units]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right")
    _shade_phases(ax, phases)
    out.append(("Control signal and friction compensation", png(fig)))

    if signals.estimate.shape[0]:
        est_layout = topics.FRICTION_ESTIMATE_LAYOUT
        te = signals.estimate[:, est_layout.index("stamp_s")]
        fig, ax = plt.subplots(figsize=(10, 3))
        for name in ("coulomb", "viscous", "offset"):
            values = signals.estimate[:, est_layout.index(name)]
            if np.isfinite(values).any():
                ax.plot(te, values, lw=0.8, label=name)
        true = result.get("friction_estimate", {}).get("true", {})
        for i, (name, value) in enumerate(true.items()):
            ax.axhline(value, color=f"C{i}", ls=":", lw=0.8)
        ax.set_ylabel("coefficient [u, u/(rad/s)]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right")
        out.append(("RLS friction estimate (dotted: the simulated plant's values)", png(fig)))

    names = {p["name"]: p for p in phases}
    if "balance_no_comp" in names and "balance_comp" in names:
        fig, ax = plt.subplots(figsize=(10, 3))
        for key in ("balance_no_comp", "balance_comp", "balance_comp_integral"):
            if key in names:
                p = names[key]
                m = (t >= p["t_start_s"]) & (t < p["t_end_s"])
                ax.plot(t[m] - p["t_start_s"], phi_rel[m], lw=0.7,
                        label=f"{key} (RMS {p['phi_rms']:.4f} rad)")
        ax.set_xlabel("t - phase start [s]")
        ax.set_ylabel("phi [rad]")
        ax.legend(loc="upper right")
        out.append(("The limit cycle before and after compensation", png(fig)))

    step = result.get("step")
    if step and "step" in names:
        p = names["step"]
        m = (t >= p["t_start_s"] - 1.0) & (t < p["t_end_s"])
        fig, axes = plt.subplots(2, 1, figsize=(10, 4), sharex=True)
        axes[0].plot(t[m], phi_rel[m], lw=0.8, label="phi - offset")
        axes[0].plot(t[m], signals.reference[m], lw=0.8, ls="--", label="reference (profiled)")
        axes[0].set_ylabel("phi [rad]")
        axes[0].legend(loc="lower right")
        axes[1].plot(t[m], signals.theta[m], lw=0.8)
        axes[1].set_ylabel("theta [rad]")
        axes[1].set_xlabel("t [s]")
        out.append((f"Step response: rise {_f(step['rise_time_s'])} s, overshoot "
                    f"{_f(step['overshoot_pct'])} %, settling {_f(step['settling_time_s'])} s "
                    "(the seed's fig. 5)", png(fig)))

    curve = result.get("friction_curve")
    if curve:
        fig, ax = plt.subplots(figsize=(6, 4))
        v = [p["velocity"] for p in curve]
        ax.plot(v, [p["friction"] for p in curve], "o", label="measured (mean command)")
        if "friction_true" in curve[0]:
            ax.plot(v, [p["friction_true"] for p in curve], "x", label="plant")
        ax.set_xlabel("arm velocity [rad/s]")
        ax.set_ylabel("friction [u]")
        ax.axhline(0, color="k", lw=0.5)
        ax.legend()
        out.append(("Friction against velocity (the seed's fig. 2)", png(fig)))
    return out


def write_report(path: Path, signals: RunSignals, result: dict) -> Path:
    """Write the HTML report of a run to ``path``."""
    rows = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in (
            p["name"], p["t_start_s"], p["t_end_s"], _f(p["phi_rms"]), _f(p["phi_p2p"]),
            _f(p["phi_mean_error"]), _f(p["theta_rms"]), _f(p.get("limit_cycle_hz"))))
        + "</tr>" for p in result["phases"])
    ct = result["catch_time_s"]
    intro = (f"<p>Bag: {html.escape(str(result.get('bag_path', result.get('bag', ''))))}; "
             f"{result['samples']} samples at {result['sample_period_s'] * 1e3:.1f} ms; "
             f"caught at {'%.2f s' % ct if ct is not None else 'never'}.</p>"
             "<table><tr><th>phase</th><th>start s</th><th>end s</th><th>phi RMS rad</th>"
             "<th>phi p2p rad</th><th>phi mean error rad</th><th>theta RMS rad</th>"
             f"<th>cycle Hz</th></tr>{rows}</table>")
    path.write_text(html_page(f"Furuta run: {result['scenario']}", intro,
                              figures(signals, result)))
    return path


def html_page(title: str, intro_html: str, figs: list[tuple[str, str]]) -> str:
    """A self-contained page: a title, some HTML, then (caption, base64 PNG) figures."""
    body = "".join(f"<figure><img src='data:image/png;base64,{png}'/>"
                   f"<figcaption>{html.escape(caption)}</figcaption></figure>"
                   for caption, png in figs)
    return f"""<!doctype html><html><head><meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}
figure{{margin:1em 0}}img{{max-width:100%}}</style></head><body>
<h1>{html.escape(title)}</h1>
{intro_html}{body}</body></html>"""


def _f(value) -> str:
    return "-" if value is None else f"{value:.5f}"
