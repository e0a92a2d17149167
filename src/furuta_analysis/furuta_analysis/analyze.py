"""From a recorded bag to the run's signals and metrics (no rclpy).

Works on any bag that meets the contract (``/furuta/joint_states`` and
``/furuta/command``). What this project's bags carry besides is used when
present: the controller status (mode, reference, phi offset), the friction
estimate, the simulated plant's true state, and the scenario and parameter
values stored in the bag's metadata. Without a status the mode is inferred
from the pendulum angle (balance while |theta| < 0.3 rad after first getting
there), and a bag without a scenario gets one phase from the catch to the end.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from furuta_common import topics
from furuta_common.params import ParamError, flatten
from furuta_sim.plant_params import PLANT_TABLE

from furuta_bag.bagfile import BagContents, BagError, read_bag
from .signals import RunSignals
from furuta_common.scenario import ScenarioError, parse_scenario
from .summary import summarise

_INFERRED_CATCH_THETA = 0.3


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _joint_rows(messages) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique stamps and (theta, theta_dot, phi, phi_dot) rows of JointState messages."""
    rows = {}
    for _, msg in messages:
        x = topics.joint_values(msg.name, msg.position, msg.velocity)
        if x is not None:
            rows[round(_stamp(msg), 9)] = list(x)
    stamps = np.array(sorted(rows))
    return stamps, np.array([rows[s] for s in stamps]).reshape(-1, 4)


def signals_from_bag(bag: BagContents) -> tuple[RunSignals, dict]:
    """The signals of a bag, aligned on the state stamps; and facts about the data."""
    bag.require(topics.JOINT_STATES, topics.COMMAND)
    t, x = _joint_rows(bag.messages[topics.JOINT_STATES])
    if t.size < 10:
        raise BagError(f"{bag.path}: only {t.size} usable joint states; too short to analyse")
    n = t.size
    facts = {"samples": int(n), "duplicate_states": len(bag.messages[topics.JOINT_STATES]) - n}
    dt = np.diff(t)
    h = float(np.median(dt))
    facts["sample_period_s"] = h
    facts["missing_samples"] = int(np.sum(np.round(dt / h) - 1)) if h > 0 else 0

    commands: dict[float, float] = {}
    unstamped = []
    for recv, msg in bag.messages[topics.COMMAND]:
        if len(msg.data) >= 2 and math.isfinite(msg.data[1]):
            commands[round(float(msg.data[1]), 6)] = float(msg.data[0])
        elif len(msg.data) >= 1:
            unstamped.append((recv * 1e-9, float(msg.data[0])))
    u = np.array([commands.get(round(s, 6), np.nan) for s in t])
    if np.isnan(u).all() and unstamped:  # foreign controller: match by receive time
        recv_t = np.array([r for r, _ in unstamped])
        vals = np.array([v for _, v in unstamped])
        # The first command received after a state answers it, if it came
        # before the next state; a lost command stays unknown (NaN).
        idx = np.clip(np.searchsorted(recv_t, t, side="left"), 0, len(vals) - 1)
        deadline = np.append(t[1:], t[-1] + h)
        u = np.where((recv_t[idx] >= t) & (recv_t[idx] < deadline), vals[idx], np.nan)

    layout = topics.CONTROLLER_STATUS_LAYOUT
    status_rows = {}
    for _, msg in bag.messages.get(topics.CONTROLLER_STATUS, []):
        data = list(msg.data)
        if len(data) == len(layout) and math.isfinite(data[layout.index("sample_stamp_s")]):
            status_rows[round(data[layout.index("sample_stamp_s")], 6)] = data
    if status_rows:
        nan_row = [np.nan] * len(layout)
        status = np.array([status_rows.get(round(s, 6), nan_row) for s in t])
        mode = np.nan_to_num(status[:, layout.index("mode")], nan=-1).astype(int)
        reference = np.nan_to_num(status[:, layout.index("reference")])
        offset = _fill(status[:, layout.index("phi_offset")])
        u_status = status[:, layout.index("u")]
        u = np.where(np.isnan(u), u_status, u)
    else:
        status = np.zeros((n, 0))
        mode = _infer_mode(x[:, 0])
        reference = np.zeros(n)
        offset = np.zeros(n)
        facts["mode_inferred"] = True

    truth = bag.messages.get(topics.SIM_TRUE_STATE, [])
    if truth:
        tt, xt = _joint_rows(truth)
        by = {round(s, 6): row for s, row in zip(tt, xt)}
        true = np.array([by.get(round(s, 6), [np.nan] * 4) for s in t])
    else:
        true = np.full((n, 4), np.nan)

    est_width = len(topics.FRICTION_ESTIMATE_LAYOUT)
    est = [list(m.data) for _, m in bag.messages.get(topics.FRICTION_ESTIMATE, [])
           if len(m.data) == est_width]
    estimate = np.array(est) if est else np.zeros((0, est_width))
    start = bag.custom_data.get("scenario_start_s")
    if start:
        # A real-time run: stamps are wall time; the scenario's t = 0 is this.
        t = t - float(start)
        facts["scenario_start_s"] = float(start)
    return RunSignals(t=t, theta=x[:, 0], theta_dot=x[:, 1], phi=x[:, 2], phi_dot=x[:, 3],
                      mode=mode,
                      reference=reference, phi_offset=offset, u=u, status=status,
                      true=true, estimate=estimate), facts


def _fill(values: np.ndarray) -> np.ndarray:
    """Forward-fill NaNs (then zeros before the first value)."""
    out = values.copy()
    last = 0.0
    for i, v in enumerate(out):
        if math.isnan(v):
            out[i] = last
        else:
            last = v
    return out


def _infer_mode(theta: np.ndarray) -> np.ndarray:
    up = np.abs(theta) < _INFERRED_CATCH_THETA
    mode = np.zeros(theta.size, dtype=int)
    if up.any():
        first = int(np.flatnonzero(up)[0])
        mode[first:] = np.where(up[first:], 1, 0)
    return mode


def scenario_of(bag: BagContents):
    """The scenario stored in a bag's metadata, or a one-phase stand-in."""
    text = bag.custom_data.get("scenario")
    if text:
        try:
            return parse_scenario(yaml.safe_load(text), f"{bag.path} (stored scenario)",
                                  strict=False)
        except (ScenarioError, yaml.YAMLError):
            pass
    return None


def plant_values_of(bag: BagContents) -> Optional[dict]:
    """The simulated plant's parameter values stored in the bag, if it was simulated."""
    text = bag.custom_data.get("params")
    if not text or bag.custom_data.get("plant", "sim") != "sim":
        return None
    try:
        doc = yaml.safe_load(text) or {}
        section = doc.get(PLANT_TABLE.node, {}).get("ros__parameters", {})
        return PLANT_TABLE.resolve(flatten(section))
    except (ParamError, AttributeError, yaml.YAMLError):
        return None


def analyze_bag(path: Path | str) -> dict:
    """Every metric of ``furuta analyze`` for the bag at ``path``."""
    bag = read_bag(path)
    signals, facts = signals_from_bag(bag)
    scenario = scenario_of(bag)
    if scenario is None:
        catch = np.flatnonzero(signals.mode == 1)
        # A live recording's clock starts at its start mark, after its first samples:
        # the phase starts at that mark at the earliest (a scenario's phases start >= 0).
        begin = max(0.0, float(signals.t[catch[0]]) if catch.size else float(signals.t[0]))
        scenario = parse_scenario({"name": "recorded", "duration_s": float(signals.t[-1]) + 1.0,
                                   "phases": [{"name": "balance", "start_s": begin,
                                               "end_s": float(signals.t[-1]) + 1e-6}]})
    result = summarise(signals, scenario, plant_values_of(bag))
    return {"bag_path": str(path), "scenario": scenario.name, **facts,
            "topics": bag.counts, **result}
