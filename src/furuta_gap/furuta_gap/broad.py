"""When a broad family (``rigid_body``) is evidence of a cause (no rclpy).

A family that moves every force fits part of any residual. Two things keep
it from naming what the noise or another effect's small misfit made:

* its held-out gain (over the nominal, or over the model it is added to)
  must exceed what it gains on noise alone. In closed loop the command
  carries the sensor noise that the one-step prediction starts from, and
  slightly other inertias predict those noisy starts better. Measured on
  nominal truth plants (``furuta gap validate --offline``, the ``none``
  case, four sensor pipelines, three seeds): 7.7-8.0 sigma with Gaussian
  noise on every state in the balancing ``gap`` scenario, at most 2.6 sigma
  with encoders, at most 1.4 sigma on the ``identify`` experiment;
* it must change an inertia materially: one of a, b, c, d, or (where the
  null shows the fit is more than the noise's, :func:`refusal`) the ratio of
  two of them, by at least ``min_change`` (3 %) and by three standard
  deviations. A ratio counts because the data often fix it far better than
  either part: a free decay fixes a/d (the pendulum's frequency) to a
  fraction of a percent while a and d alone are known to 2 % (Jp x1.15 on
  ``identify``: a 1.051 +- 0.023, only 2.2 sd, at a 41-sigma gain). The
  noise-driven fits above move a, c, d by about 2 %; a rig's masses and
  inertias are uncertain by 5-30 %, and a correction under 3 % names no
  cause a user would act on.
"""
from __future__ import annotations

import math
from itertools import combinations
from typing import Optional

#: A rigid_body fit whose a, b, c or d is known only this loosely (relative sd)
#: names nothing: the fit wandered along what the data do not see.
LOOSE_INERTIA = 0.5

#: How many standard deviations a material change must be.
CHANGE_SD = 3.0

#: The most a rigid_body fit may scale c and d, the masses times the held
#: lengths (c = M r l, d = l g (M + m/2)): masses are weighed, to a few
#: percent. Inertias (a, b) from CAD may be far off and are not bounded. An
#: arm torque in sin(theta) outside the library (a cable) is fitted on the
#: identify experiment as a, c, d x4.2 with b held: no weighing is that wrong.
MASS_FACTOR = 2.0


# The per-recording null (:func:`null_outcome`; ``null_sigma`` of :func:`refusal`).
#: What the null says of a broad family's lead over a simpler effect.
BROAD, SIMPLER, UNDECIDED = "broad", "simpler", "undecided"

#: A lead this far above the null's names the broad family, sigma.
NULL_MARGIN = 3.0

#: A lead this far or less above the null's is the noise's, sigma: the simpler
#: effect stays. Between the two the recording cannot tell them apart.
NULL_NOISE = 2.0


def undetermined(report: dict) -> str:
    """Which of a, b, c, d a ``rigid_body`` report leaves undetermined ('' if none)."""
    if "error" in report:
        return report["error"]
    loose = [f"{n} +-{100 * report[n]['ratio_sd']:.0f} %" if report[n]["ratio_sd"] is not None
             else f"{n} without a spread" for n in "abcd"
             if report[n]["ratio_sd"] is None or report[n]["ratio_sd"] > LOOSE_INERTIA]
    return ", ".join(loose)


def changes(report: dict) -> list[tuple[str, float, float]]:
    """Each of a, b, c, d and each ratio of two: (name, relative change, its sd).

    The ratios' spreads come from ``log_covariance`` (left out without it).
    """
    out = [(n, report[n]["ratio"] - 1.0, report[n]["ratio_sd"]) for n in "abcd"
           if report[n]["ratio_sd"] is not None]
    cov = report.get("log_covariance")
    if cov is None:
        return out
    for i, j in combinations(range(4), 2):
        ni, nj = "abcd"[i], "abcd"[j]
        var = cov[i][i] + cov[j][j] - 2.0 * cov[i][j]
        if var < 0.0:
            continue
        ratio = report[ni]["ratio"] / report[nj]["ratio"]
        out.append((f"{ni}/{nj}", ratio - 1.0, ratio * math.sqrt(var)))
    return out


def largest_change(report: dict, *, ratios: bool = True) -> tuple[str, float]:
    """The largest change (:func:`changes`) of ``CHANGE_SD`` sd or more: (name, size); ('', 0).

    ``ratios`` False: of a, b, c, d alone.
    """
    shown = [(name, abs(change)) for name, change, sd in changes(report)
             if abs(change) >= CHANGE_SD * sd and (ratios or "/" not in name)]
    return max(shown, key=lambda item: item[1], default=("", 0.0))


def refusal(sigma: float, report: Optional[dict], *, min_sigma: float,
            min_change: float, null_sigma: Optional[float] = None) -> Optional[str]:
    """Why a broad family's fit is no evidence (None if it is).

    Parameters
    ----------
    sigma : float
        Its held-out gain, sigma (:func:`furuta_gap.search.significance`).
    report : dict or None
        Its ``rigid_body`` report (:func:`furuta_gap.rigid_body.inertial_report`).
    min_sigma : float, keyword-only
        The held-out gain a broad family needs, sigma.
    min_change : float, keyword-only
        The smallest relative change of a, b, c or d that names a cause.
    null_sigma : float, keyword-only
        Its gain on the null (the experiment run again on the nominal, in the
        same loop: the noise alone), sigma, if measured. The gain must then
        also be ``NULL_MARGIN`` above it, and a ratio of two of a, b, c, d
        counts as a change. Without it only a, b, c, d alone do: in balancing
        data the noise moves c against a and d (c/a +9 % at 5 ms on a nominal
        truth, ``test_gap_core``) while each alone stays within 3 sd.
    """
    if sigma < min_sigma:
        return (f"{sigma:.1f} sigma: a broad family needs {min_sigma:g} (it gains up to "
                "8 on noise alone in closed loop)")
    if null_sigma is not None and sigma < max(null_sigma, 0.0) + NULL_MARGIN:
        return (f"{sigma:.1f} sigma: on the experiment run again on the nominal it gains "
                f"{null_sigma:.1f} on the noise alone")
    if report is None:
        return None
    loose = undetermined(report)
    if loose:
        return f"its inertias are not determined by these data ({loose})"
    heavy = [f"{n} x{report[n]['ratio']:.3g}" for n in "cd"
             if not 1.0 / MASS_FACTOR <= report[n]["ratio"] <= MASS_FACTOR]
    if heavy:
        return (f"it needs the masses far off ({', '.join(heavy)}: c and d are the masses "
                f"times the held lengths; a weighed mass is not off by x{MASS_FACTOR:g})")
    name, change = largest_change(report, ratios=null_sigma is not None)
    if change < min_change:
        largest = f"{name} by {100 * change:.1f} %" if name else "none"
        return (f"changes no inertia materially (the largest change of 3 sd or more: "
                f"{largest}; a cause needs {100 * min_change:g} %)")
    return None


def null_outcome(lead: float, null_lead: float, *, tie_sigma: float) -> str:
    """What a broad family's lead over a simpler effect means, given its null.

    The constant ``broad_tie_sigma`` is the worst case of balancing data;
    what a broad family gains on noise depends on the loop and the
    experiment (at most 1.0 sigma over ``input_gain`` on ``identify`` with
    an input-gain truth, 7.1 on ``gap``). The null is measured on the
    recording's own experiment: the simpler effect's fitted plant re-run in
    the same closed loop, and both fitted to that run as to the recording.
    The difference of two such leads has an sd of about 1.4 sigma, so
    ``NULL_MARGIN`` is about two of those.

    Parameters
    ----------
    lead : float
        The broad family's lead over the simpler effect on the recording,
        sigma (:func:`furuta_gap.search.significance`).
    null_lead : float
        Its lead on the null recording, sigma.
    tie_sigma : float, keyword-only
        The ordinary tie: a lead under it is a tie whatever the null.

    Returns
    -------
    str
        :data:`BROAD`, :data:`SIMPLER` or :data:`UNDECIDED`.
    """
    excess = lead - max(null_lead, 0.0)
    if lead >= tie_sigma and excess >= NULL_MARGIN:
        return BROAD
    if excess <= NULL_NOISE:
        return SIMPLER
    return UNDECIDED
