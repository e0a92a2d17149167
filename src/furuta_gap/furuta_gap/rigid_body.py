"""The ``rigid_body`` family: the nominal's own inertias refitted (no rclpy).

The rigid-body model depends on the physical parameters only through

    a = Jp + M l^2,  b = J + (M + m) r^2,  c = M r l,  d = l g (M + m/2)

(kg m^2 and N m; :mod:`furuta_sim.model`), and the command through the
input scale ``k`` (``actuator.gain``: the arm torque is ``k g u`` N m).
With the lengths l and r held, (M, m, Jp, J) -> (a, b, c, d) is linear and
one to one, so freeing ``model.M``, ``model.m``, ``model.Jp`` and
``model.J`` fits a, b, c and d themselves and the fitted values are a plant
parameter file like any other effect's.

What a recording determines is less: scaling a, b, c, d and k together
changes only the friction's share of the torque (friction is in u units),
so without friction only the ratios a/k, b/k, c/k and d/k are determined.
:func:`inertial_report` says how well each ratio and their common scale are
determined, from the force model's Jacobian in the logarithms.

A fit in closed loop is biased where the sensors' errors reach the command
(a coarse encoder's are neither white nor independent of the motion), and
a spread from the Jacobian does not count that. :func:`debiased` takes out
the bias a rerun of the experiment on the fitted plant itself measures.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from furuta_sim.plant_params import pendulum_from_values

from .candidates import RIGID_BODY_KEYS
from .model import Context, joint_forces, with_values
from .stats import variance_inflation


#: The inertial parameters, their units and their formulas (for reports).
INERTIAL = {"a": ("kg m^2", "Jp + M l^2"), "b": ("kg m^2", "J + (M + m) r^2"),
            "c": ("kg m^2", "M r l"), "d": ("N m", "l g (M + m/2)")}

#: Relative standard deviation under which a combination counts as determined.
DETERMINED_SD = 0.05

_GAIN = "actuator.gain"
_LIMIT = "actuator.limit"
_STEP = 1e-4        # relative finite-difference step in the logarithms


class InertialError(ValueError):
    """a, b, c, d that no positive masses and inertias give at the held lengths."""


def inertial(values: Mapping) -> dict:
    """(a, b, c, d) of a set of plant values: kg m^2, kg m^2, kg m^2, N m."""
    p = pendulum_from_values(values)
    return {"a": p.a, "b": p.b, "c": p.c, "d": p.d}


def with_inertial(values: Mapping, a: float, b: float, c: float, d: float) -> dict:
    """``values`` with M, m, Jp and J set so the plant has these a, b, c, d (l, r, g held).

    Raises
    ------
    InertialError
        When they need a mass or an inertia that is not positive.
    """
    p = pendulum_from_values(values)
    mass = c / (p.r * p.l)
    rod = 2.0 * (d / (p.l * p.g) - mass)
    jp = a - mass * p.l ** 2
    j = b - (mass + rod) * p.r ** 2
    physical = {"model.M": mass, "model.m": rod, "model.Jp": jp, "model.J": j}
    bad = [k for k, v in physical.items() if not (v > 0.0 and math.isfinite(v))]
    if bad:
        raise InertialError(f"a={a:.6g}, b={b:.6g}, c={c:.6g}, d={d:.6g} need "
                            + ", ".join(f"{k} = {physical[k]:.3g}" for k in bad)
                            + f" at l = {p.l:g} m, r = {p.r:g} m")
    return with_values(values, physical)


def _scaled(values: Mapping, logs: np.ndarray) -> dict:
    """``values`` with a, b, c, d and the gain multiplied by exp(logs) (5 entries).

    The saturation level moves with the gain: where the applied input is
    clipped is a fact of the nominal file, not of the data, and must not
    pass for a measurement of the input's scale.
    """
    abcd = inertial(values)
    factors = np.exp(logs)
    out = with_inertial(values, *(abcd[n] * f for n, f in zip("abcd", factors[:4])))
    out[_GAIN] = float(values[_GAIN]) * float(factors[4])
    out[_LIMIT] = float(values[_LIMIT]) * float(factors[4])
    return out


def inertial_report(values: Mapping, nominal: Mapping, ctx: Context, target: np.ndarray,
                    nominal_force: np.ndarray, weight: np.ndarray, *,
                    free: Sequence[str] = ()) -> dict:
    """a, b, c, d of a fit with standard deviations, and what the data determine.

    Parameters
    ----------
    values : mapping
        The fitted plant (its ``rigid_body`` keys and any other effect's).
    nominal : mapping
        The nominal plant.
    ctx : Context
        The intervals the fit used.
    target, weight : ndarray, shape (m, 2)
        The residual the fit explained (u or rad) and 1 / its noise sigma.
    nominal_force : ndarray, shape (m, 2)
        The force model of the nominal on ``ctx`` (:func:`joint_forces`).
    free : sequence of str, keyword-only
        Other keys fitted with the family (a friction level): free in the
        covariance too, so what they can stand in for is not counted as known.

    Returns
    -------
    dict
        ``a``..``d``: ``value``, ``sd``, ``nominal``, ``ratio`` (value /
        nominal) and ``ratio_sd``; ``gain`` the input gain held; ``scale_sd``
        the relative sd of the common scale of a, b, c, d and the gain (None
        when the data do not determine it at all); ``determined``: the
        combinations known to ``DETERMINED_SD``; ``log_covariance``: the 4 x 4
        covariance of log a..log d (the gain held; None when singular), from
        which any ratio's spread follows; ``corrected``: the plant values of
        the corrected nominal (M, m, Jp, J at the held l, r).
    """
    free = list(free)
    steps = np.array([_STEP * max(abs(float(values[k])), 1e-3) for k in free])

    def weighted(logs: np.ndarray, others: np.ndarray) -> np.ndarray:
        trial = _scaled(values, logs)
        trial.update({k: float(values[k]) + d for k, d in zip(free, others)})
        change = joint_forces(trial, ctx) - nominal_force
        return ((target - change) * weight).ravel()

    zero = np.zeros(len(free))
    base = weighted(np.zeros(5), zero)

    def slope(logs: np.ndarray) -> np.ndarray:
        # Forward, or backward where the forward step leaves the positive masses
        # (a fit at a bound: a rod mass of zero).
        try:
            return (weighted(_STEP * logs, zero) - base) / _STEP
        except InertialError:
            return (base - weighted(-_STEP * logs, zero)) / _STEP

    jac = np.column_stack(
        [slope(e) for e in np.eye(5)]
        + [(weighted(np.zeros(5), h * e) - base) / h for h, e in zip(steps, np.eye(len(free)))])
    others = jac[:, 5:]
    dof = max(base.size - 4 - len(free), 1)
    res = base.reshape(-1, 2)
    inflation = max(variance_inflation(res[:, 0]), variance_inflation(res[:, 1]))
    s2 = float(base @ base) / dof * inflation
    held = _covariance(np.column_stack([jac[:, :4], others]), s2)
    # Ratios to the gain and their common scale: x_i = rho_i + lam, gain = lam.
    both = _covariance(np.column_stack([jac[:, :4], jac[:, :5].sum(axis=1), others]), s2)
    abcd, nom = inertial(values), inertial(nominal)
    out: dict = {}
    for i, name in enumerate("abcd"):
        sd_log = math.sqrt(held[i, i]) if held is not None and held[i, i] >= 0 else None
        out[name] = {"value": abcd[name], "nominal": nom[name], "unit": INERTIAL[name][0],
                     "formula": INERTIAL[name][1], "ratio": abcd[name] / nom[name],
                     "sd": None if sd_log is None else abcd[name] * sd_log,
                     "ratio_sd": None if sd_log is None else abcd[name] / nom[name] * sd_log}
    scale_sd = (math.sqrt(both[4, 4]) if both is not None and both[4, 4] >= 0 else None)
    out["gain"] = float(values[_GAIN])
    out["scale_sd"] = scale_sd
    # The ratios' spread: with the scale free where the data fix it, else the
    # gain held (the scale direction then carries no information to share).
    ratios = both if both is not None else held
    determined = [f"{n}/k" for i, n in enumerate("abcd")
                  if ratios is not None and 0 <= ratios[i, i]
                  and math.sqrt(ratios[i, i]) < DETERMINED_SD]
    if scale_sd is not None and scale_sd < DETERMINED_SD:
        determined = list("abcd") + ["k"]
    out["determined"] = determined
    out["log_covariance"] = None if held is None else held[:4, :4].tolist()
    out["corrected"] = {k: values[k] for k in RIGID_BODY_KEYS}
    return out


def _covariance(jac: np.ndarray, s2: float):
    """(J^T J)^-1 s2, or None when J^T J is singular to working precision."""
    normal = jac.T @ jac
    if not np.all(np.isfinite(normal)) or np.linalg.cond(normal) > 1e13:
        return None
    return np.linalg.inv(normal) * s2


def debiased(report: Mapping, rerun: Mapping, values: Mapping, *,
             determined_sd: float = DETERMINED_SD) -> dict:
    """``report`` with the fit's own bias, measured on a rerun, taken out where it is known.

    Parameters
    ----------
    report : mapping
        :func:`inertial_report` of the fit.
    rerun : mapping
        :func:`inertial_report` of the same effects fitted the same way to
        a recording of the same experiment on the fitted plant ``values``
        itself: what that fit finds beyond ``values`` is the bias.
    values : mapping
        The fitted plant (its lengths are held).
    determined_sd : float, keyword-only
        Relative sd of the bias (both fits' spreads together) under which it
        is taken out.

    Returns
    -------
    dict
        ``report`` where each of a, b, c, d whose bias is known to
        ``determined_sd`` is divided by (rerun / fitted), its variance (and
        ``log_covariance``'s) the sum of the two fits' (the bias is measured
        with the rerun's noise); ``ratio`` and ``corrected`` to match. One
        whose bias is known worse keeps its value (a correction would be
        mostly the rerun's noise), and its variance gets the bias's square
        added. Keys
        ``bias``: per name the relative bias, rerun / fitted - 1;
        ``debiased``: the names corrected; ``raw``: per name the ``value``
        and ``sd`` before.

    Raises
    ------
    InertialError
        When the debiased a, b, c, d need a mass or an inertia that is not
        positive.
    """
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in report.items()}
    shift, raw, fixed, corrected_names = {}, {}, {}, []
    for name in "abcd":
        entry, again = report[name], rerun[name]
        shift[name] = math.log(again["value"] / entry["value"])
        raw[name] = {"value": entry["value"], "sd": entry["sd"]}
        value, sd_log = entry["value"], None
        if entry["sd"] is not None and again["sd"] is not None:
            both = math.hypot(entry["sd"] / entry["value"], again["sd"] / again["value"])
            if both < determined_sd:
                value, sd_log = value * math.exp(-shift[name]), both
                corrected_names.append(name)
            else:
                sd_log = math.hypot(entry["sd"] / entry["value"], shift[name])
        fixed[name] = value
        out[name].update(value=value, ratio=value / entry["nominal"],
                         sd=None if sd_log is None else value * sd_log,
                         ratio_sd=None if sd_log is None else value / entry["nominal"] * sd_log)
    corrected = with_inertial(values, *(fixed[n] for n in "abcd"))
    out["corrected"] = {k: corrected[k] for k in RIGID_BODY_KEYS}
    both = (report.get("log_covariance"), rerun.get("log_covariance"))
    out["log_covariance"] = (None if None in both else
                             (np.asarray(both[0]) + np.asarray(both[1])).tolist())
    out["bias"] = {n: math.expm1(shift[n]) for n in "abcd"}
    out["debiased"] = corrected_names
    out["raw"] = raw
    return out
