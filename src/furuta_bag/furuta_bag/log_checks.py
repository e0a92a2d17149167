"""The checks and signal helpers of ``furuta bag import``, on a log's samples.

The sample grid fitted to the log's times (:class:`Grid`, :func:`sample_grid`)
and its warnings (:func:`time_warnings`); a command held until the next
(:func:`hold`, and by its own receive time); angle wrapping (:func:`wrap`) and
central differences (:func:`central_difference`); the checks that angles are
radians (:func:`check_radians`), that a velocity column is the angle's
derivative (:func:`velocity_ratio`) and that the signs agree with the model
(:class:`SignCheck`, :func:`check_signs`), with their thresholds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from furuta_sim.model import wrap_angle

from .log_map import LogImportError

#: Largest |angle| believed in rad, pendulum and arm: a hundred turns (an encoder's
#: count goes on over whole turns: an arm spins freely in a step response, a pendulum
#: in a swing-up): beyond it, encoder counts. Degrees are found by their speed.
RAD_LIMIT = {"pendulum": 200.0 * math.pi, "arm": 200.0 * math.pi}
#: Largest speed believed between two consecutive samples, rad/s (a pendulum falling
#: from the top reaches about 2 omega, 11-25 rad/s on these rigs; a free arm 10-30).
SPEED_LIMIT = 100.0
#: Largest angle step between two consecutive samples believed, rad (whole pendulum
#: turns aside: a wrapped log jumps by 2 pi).
STEP_LIMIT_RAD = 1.0
#: A logged time further than this fraction of a period from its grid instant is jitter.
JITTER_FRACTION = 0.25
#: A sample moves if |theta_dot| or |phi_dot| exceeds this, rad/s (sign check).
MOTION_RAD_S = 0.2
#: Baseline of the sign check's second differences, s (keeps sensor noise out).
SIGN_BASELINE_S = 0.08
#: Fewest moving samples the sign check decides on.
SIGN_MIN_SAMPLES = 200
#: A fitted sign is taken as known beyond this many standard deviations.
SIGN_SIGMAS = 5.0
#: A velocity column is the angle's derivative if their ratio is within this range.
VELOCITY_RATIO = (0.7, 1.4)


@dataclass(frozen=True)
class Grid:
    """The sample grid of a log's times: sample i at ``start + h slots[i]`` s.

    ``start`` is relative to the first time (``t[0]``); ``deviation`` is each
    time's offset from its grid instant, s.
    """

    h: float
    start: float
    slots: np.ndarray
    deviation: np.ndarray


def sample_grid(t: np.ndarray, row: Callable[[int], str]) -> Grid:
    """Fit the sample grid to increasing times ``t`` (s, relative to ``t[0]``).

    Each time step is a whole number of periods, the step over the median
    spacing rounded (local, so jitter does not add up along the log); the
    period and the grid's start are then the least-squares line of the times
    on their slot numbers (a clock a little off its nominal rate keeps its own
    grid).

    Raises
    ------
    LogImportError
        Time that goes backwards or repeats (naming the row ``row(i)``), two
        samples within half a period, or fewer than two times.
    """
    if t.size < 2:
        raise LogImportError(f"only {t.size} sample(s) with a time: too short")
    dt = np.diff(t)
    back = np.flatnonzero(~(dt > 0))
    if back.size:
        i = int(back[0]) + 1
        how = "repeats" if dt[i - 1] == 0 else "goes backwards"
        raise LogImportError(f"time {how} at {row(i)}: {t[i]:.9g} s after {t[i - 1]:.9g} s "
                             f"(from the first sample)")
    h0 = float(np.median(dt))
    steps = np.round(dt / h0).astype(np.int64)
    same = np.flatnonzero(steps < 1)
    if same.size:
        i = int(same[0]) + 1
        raise LogImportError(f"time steps by only {dt[i - 1]:.6g} s at {row(i)}, less than "
                             f"half the sample period ({h0:.6g} s): one sample per row "
                             "expected")
    slots = np.concatenate([[0], np.cumsum(steps)])
    h, start = np.polyfit(slots, t, 1)
    return Grid(h=float(h), start=float(start), slots=slots,
                deviation=t - (start + h * slots))


def time_warnings(grid: Grid, t: np.ndarray, row: Callable[[int], str]) -> tuple[list[str],
                                                                                  int]:
    """Warnings about jumps and jitter of a log's times, and the samples missing."""
    out = []
    steps = np.diff(grid.slots)
    jumps = np.flatnonzero(steps > 1)
    missing = int(np.sum(steps[jumps] - 1)) if jumps.size else 0
    if jumps.size:
        longest = int(jumps[np.argmax(np.diff(t)[jumps])])
        out.append(f"time jumps {jumps.size} time(s): {missing} sample(s) missing on the "
                   f"{grid.h:.6g} s grid; the longest jump is {t[longest + 1] - t[longest]:.6g}"
                   f" s, at {row(longest + 1)}")
    off = np.flatnonzero(np.abs(grid.deviation) > JITTER_FRACTION * grid.h)
    if off.size:
        worst = int(off[np.argmax(np.abs(grid.deviation[off]))])
        out.append(f"{off.size} sample time(s) more than {JITTER_FRACTION:g} of a period off "
                   f"the {grid.h:.6g} s grid (the largest {grid.deviation[worst]:+.3g} s, at "
                   f"{row(worst)}); stamped on the grid")
    return out, missing


def _held_by_time(command: np.ndarray, received_s: np.ndarray, state_t: np.ndarray,
                  gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Each state's command: the newest received at or before its time (NaN before any).

    ``command`` and ``received_s`` are the log's columns (every row), ``state_t``
    the timed rows' times, s, on the same clock. Returns u (``gain`` times the
    command) per timed row and a mask of those that took a command from an
    earlier row (held).
    """
    rows = np.flatnonzero(np.isfinite(command) & np.isfinite(received_s))
    order = rows[np.argsort(received_s[rows], kind="stable")]
    times, values = received_s[order], command[order] * gain
    index = np.searchsorted(times, state_t, side="right") - 1
    u = np.where(index >= 0, values[np.maximum(index, 0)], np.nan)
    newest = np.full(state_t.size, -1)
    newest[1:] = index[:-1]
    return u, (index >= 0) & (index == newest)


def hold(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each non-finite value replaced by the last finite one before it (NaN before the first).

    Returns the held values and a mask of the entries that were held.
    """
    finite = np.isfinite(values)
    last = np.where(finite, np.arange(values.size), -1)
    np.maximum.accumulate(last, out=last)
    held = np.where(last >= 0, values[np.maximum(last, 0)], np.nan)
    return held, ~finite & (last >= 0)


def wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi], rad (:func:`furuta_sim.model.wrap_angle`, elementwise)."""
    return np.array([wrap_angle(float(a)) for a in angles], dtype=float)


def central_difference(angle: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The derivative of a continuous (unwrapped) angle at times ``t``, rad/s.

    Central differences (second order on an uneven grid, one-sided at the
    ends), as :func:`numpy.gradient`.
    """
    if angle.size < 2:
        return np.zeros_like(angle)
    return np.gradient(angle, t)


def check_radians(angle: np.ndarray, slots: np.ndarray, joint: str, unit: str,
                  row: Callable[[int], str], *, turns: bool, h: float = math.nan) -> None:
    """Refuse angles (rad) that cannot be a pendulum's or an arm's in ``unit``.

    With the unit rad an angle must stay within :data:`RAD_LIMIT`; and no
    angle may step by more than :data:`STEP_LIMIT_RAD`, nor faster than
    :data:`SPEED_LIMIT` (with the sample period ``h``, s), between consecutive
    samples (``turns``: whole turns aside, a wrapped log's jumps).

    Raises
    ------
    LogImportError
        Naming the column's largest value or step and suggesting another unit.
    """
    hint = ("is the log in degrees or encoder counts? give --angle-unit deg or counts:N"
            if unit == "rad" else "check --angle-unit")
    limit = RAD_LIMIT[joint]
    if unit == "rad" and angle.size and np.max(np.abs(angle)) > limit:
        i = int(np.argmax(np.abs(angle)))
        raise LogImportError(f"--angle-unit rad: the {joint} angle reaches {angle[i]:.6g} at "
                             f"{row(i)}, beyond {limit / (2 * math.pi):g} turns in rad: {hint}")
    consecutive = np.flatnonzero(np.diff(slots) == 1)
    step = np.diff(angle)[consecutive]
    if turns:
        step = step - 2.0 * math.pi * np.round(step / (2.0 * math.pi))
    if step.size and np.max(np.abs(step)) > STEP_LIMIT_RAD:
        k = int(np.argmax(np.abs(step)))
        i = int(consecutive[k]) + 1
        raise LogImportError(f"--angle-unit {unit}: the {joint} angle steps by "
                             f"{abs(step[k]):.4g} rad in one sample at {row(i)} (more than "
                             f"{STEP_LIMIT_RAD:g} rad): {hint}")
    if step.size and math.isfinite(h) and np.max(np.abs(step)) / h > SPEED_LIMIT:
        k = int(np.argmax(np.abs(step)))
        i = int(consecutive[k]) + 1
        raise LogImportError(f"--angle-unit {unit}: the {joint} angle moves at "
                             f"{abs(step[k]) / h:.4g} rad/s at {row(i)} (more than "
                             f"{SPEED_LIMIT:g} rad/s): {hint}")


def velocity_ratio(angle: np.ndarray, velocity: np.ndarray, t: np.ndarray,
                   slots: np.ndarray) -> Optional[float]:
    """How many times a velocity column the angle's central difference is (1 if consistent).

    On samples with both neighbours on the grid; None unless the angle moves
    faster than :data:`MOTION_RAD_S` on 50 of them. Regressing the difference
    on the column keeps the difference's noise from biasing it.
    """
    if angle.size < 3:
        return None
    inner = np.flatnonzero((slots[2:] - slots[:-2]) == 2) + 1
    d = (angle[inner + 1] - angle[inner - 1]) / (t[inner + 1] - t[inner - 1])
    v = velocity[inner]
    if np.sum(np.abs(d) > MOTION_RAD_S) < 50 or not np.dot(v, v) > 0:
        return None
    return float(np.dot(d, v) / np.dot(v, v))


# ------------------------------------------------------------- sign check
@dataclass(frozen=True)
class SignCheck:
    """The model's signs seen in a log (see :func:`check_signs`).

    ``alpha`` (1/s^2) and ``beta`` (1) of theta'' - phi'^2 sin cos = alpha
    sin(theta) + beta cos(theta) phi'', with standard deviations; ``r2`` and
    ``r2_flipped`` the shares of the pendulum's acceleration explained with the
    model's signs (alpha >= 0, beta <= 0) as imported and with the pendulum
    sign flipped; ``arm_gain`` (rad/s^2 per u) the command's coefficient in
    the arm's acceleration, > 0 in this project's conventions. ``verdict``:
    ``consistent``, ``inconclusive`` or the suspects joined by ``+``
    (``pendulum_sign``, ``arm_sign``, ``pendulum_or_arm_sign``,
    ``command_sign``, ``pendulum_zero``).
    """

    samples: int
    alpha: float = math.nan
    alpha_sigma: float = math.nan
    beta: float = math.nan
    beta_sigma: float = math.nan
    r2: float = math.nan
    r2_flipped: float = math.nan
    arm_gain: float = math.nan
    arm_gain_sigma: float = math.nan
    verdict: str = "inconclusive"
    warnings: tuple[str, ...] = ()


def _on_grid(values: np.ndarray, slots: np.ndarray) -> np.ndarray:
    out = np.full(int(slots[-1]) + 1, np.nan)
    out[slots] = values
    return out


def _second_difference(x: np.ndarray, m: int, h: float) -> np.ndarray:
    out = np.full_like(x, np.nan)
    if x.size > 2 * m:
        out[m:-m] = (x[2 * m:] - 2.0 * x[m:-m] + x[:-2 * m]) / (m * h) ** 2
    return out


def _triangle_mean(u: np.ndarray, m: int) -> np.ndarray:
    """The held command averaged as the second difference over +-m samples averages x''."""
    out = np.zeros_like(u)
    total = 0.0
    for i in range(-m, m):
        w = m - abs(i + 0.5)
        out += w * np.roll(u, -i)
        total += w
    out /= total
    out[:m] = out[-m:] = np.nan
    return out


def _least_squares(X: np.ndarray, y: np.ndarray, inflation: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    dof = max(y.size - X.shape[1], 1)
    sigma2 = float(np.sum((y - X @ coef) ** 2)) / dof
    cov = sigma2 * np.linalg.pinv(X.T @ X) * inflation
    return coef, np.sqrt(np.maximum(np.diag(cov), 0.0))


def _share_explained(X: np.ndarray, y: np.ndarray, signs: Sequence[float]) -> float:
    from scipy.optimize import nnls
    Xs = X * np.asarray(signs)[None, :]
    coef, rnorm = nnls(Xs, y)
    total = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - rnorm ** 2 / total if total > 0 else math.nan


def check_signs(slots: np.ndarray, h: float, theta: np.ndarray, theta_dot: np.ndarray,
                phi: np.ndarray, phi_dot: np.ndarray, u: np.ndarray, *,
                pendulum_sign: int = 1, arm_sign: int = 1,
                pendulum_zero: str = "upright") -> SignCheck:
    """Check the imported signs against the model's pendulum and arm equations.

    The model (README, "The plant model"; theta = 0 upright, c > 0) has
    ``theta'' - phi'^2 sin cos = (d/a) sin(theta) - (c/a) cos(theta) phi''``:
    fitted by least squares as ``alpha sin(theta) + beta cos(theta) phi''``,
    alpha must be positive and beta negative. The accelerations are centred
    second differences of the angles over +-m samples (m h about
    :data:`SIGN_BASELINE_S`) on the sample grid; only samples that move
    (:data:`MOTION_RAD_S`) count. A reversed pendulum or arm flips beta (the
    fit is as good either way, so the sign-constrained fits' ``r2`` and
    ``r2_flipped`` compare them); a pendulum zero off by pi flips alpha and
    beta. The arm equation tells the two apart: the command must accelerate
    the arm forwards (``arm_gain`` > 0, fitted with the coupling, velocity and
    friction terms beside it).

    Parameters
    ----------
    slots : ndarray of int
        Grid slot of each sample (increasing).
    h : float
        Sample period, s.
    theta, phi : ndarray
        Continuous (unwrapped) angles in this project's conventions, rad.
    theta_dot, phi_dot : ndarray
        Their velocities, rad/s.
    u : ndarray
        The command applied after each sample, u (NaN unknown).
    pendulum_sign, arm_sign, pendulum_zero
        The signs and zero imported with, named in the warnings.
    """
    m = max(1, int(round(SIGN_BASELINE_S / h)))
    if slots.size < 4 * m:
        return SignCheck(samples=0, warnings=("the sign check is inconclusive: the log is "
                                              "too short",))
    th, ph = _on_grid(theta, slots), _on_grid(phi, slots)
    thd, phd = _on_grid(theta_dot, slots), _on_grid(phi_dot, slots)
    thdd, phdd = _second_difference(th, m, h), _second_difference(ph, m, h)
    u_mean = _triangle_mean(_on_grid(u, slots), m)
    s, c = np.sin(th), np.cos(th)
    moving = (np.abs(thd) > MOTION_RAD_S) | (np.abs(phd) > MOTION_RAD_S)
    y = thdd - phd ** 2 * s * c
    X = np.column_stack([s, c * phdd])
    ok = moving & np.isfinite(y) & np.isfinite(X).all(axis=1)
    n = int(ok.sum())
    if n < SIGN_MIN_SAMPLES:
        return SignCheck(samples=n, warnings=(f"the sign check is inconclusive: {n} moving "
                                              f"samples (it needs {SIGN_MIN_SAMPLES})",))
    # Neighbouring residuals share the samples of their differences.
    inflation = float(2 * m)
    (alpha, beta), (sa, sb) = _least_squares(X[ok], y[ok], inflation)
    r2 = _share_explained(X[ok], y[ok], (1.0, -1.0))
    r2_flipped = _share_explained(X[ok], y[ok], (1.0, 1.0))
    Xa = np.column_stack([u_mean, phd, np.sign(phd), np.ones_like(phd), c * thdd,
                          thd ** 2 * s])
    oka = moving & np.isfinite(phdd) & np.isfinite(Xa).all(axis=1)
    gain = gain_sigma = math.nan
    if oka.sum() >= SIGN_MIN_SAMPLES and np.ptp(u_mean[oka]) > 0:
        coef, sigma = _least_squares(Xa[oka], phdd[oka], inflation)
        gain, gain_sigma = float(coef[0]), float(sigma[0])
    fit = (f"the pendulum's acceleration fits alpha sin(theta) + beta cos(theta) phi'' with "
           f"alpha = {alpha:.4g} +- {sa:.2g} /s^2 and beta = {beta:.4g} +- {sb:.2g} on {n} "
           f"moving samples (the model: alpha = d/a > 0, beta = -c/a < 0")
    zero_flip = alpha < -SIGN_SIGMAS * sa
    beta_known = abs(beta) > SIGN_SIGMAS * sb
    flipped = beta_known and ((beta > 0) != zero_flip)
    arm_known = math.isfinite(gain) and abs(gain) > SIGN_SIGMAS * gain_sigma
    arm_reversed = arm_known and gain < 0
    issues, warnings = [], []
    if zero_flip:
        other = "hanging" if pendulum_zero == "upright" else "upright"
        issues.append("pendulum_zero")
        warnings.append(f"--pendulum-zero {pendulum_zero} contradicts the model: {fit}); "
                        f"the log's pendulum zero looks to be {other}: try --pendulum-zero "
                        f"{other}")
    if flipped and arm_reversed:
        issues.append("arm_sign")
        warnings.append(f"--arm-sign {arm_sign} contradicts the model: {fit}), and u "
                        f"accelerates the arm backwards ({gain:.4g} +- {gain_sigma:.2g} rad/s^2 "
                        f"per u): try --arm-sign {-arm_sign}")
    elif flipped and arm_known:
        issues.append("pendulum_sign")
        warnings.append(f"--pendulum-sign {pendulum_sign} contradicts the model: {fit}; "
                        f"share explained {r2:.3f}, {r2_flipped:.3f} with the pendulum sign "
                        f"flipped): try --pendulum-sign {-pendulum_sign}")
    elif flipped:
        issues.append("pendulum_or_arm_sign")
        warnings.append(f"--pendulum-sign {pendulum_sign} or --arm-sign {arm_sign} contradicts "
                        f"the model: {fit}; share explained {r2:.3f}, {r2_flipped:.3f} flipped)"
                        ": one of them looks reversed")
    elif arm_reversed:
        issues.append("command_sign")
        warnings.append(f"u accelerates the arm backwards ({gain:.4g} +- {gain_sigma:.2g} "
                        "rad/s^2 per u; > 0 in this project): the command's sign looks "
                        "reversed (--command-scale with the other sign), or both --arm-sign "
                        "and --pendulum-sign are")
    if issues:
        verdict = "+".join(issues)
    elif beta_known and arm_known:
        verdict = "consistent"
    else:
        verdict = "inconclusive"
        warnings.append(f"the sign check is inconclusive: beta = {beta:.3g} +- {sb:.2g}, arm "
                        f"gain {gain:.3g} +- {gain_sigma:.2g} rad/s^2 per u on {n} moving "
                        "samples")
    return SignCheck(samples=n, alpha=float(alpha), alpha_sigma=float(sa), beta=float(beta),
                     beta_sigma=float(sb), r2=float(r2), r2_flipped=float(r2_flipped),
                     arm_gain=gain, arm_gain_sigma=gain_sigma, verdict=verdict,
                     warnings=tuple(warnings))
