"""A scenario in process, on the independent truth plant (no rclpy).

Validation recordings for the gap diagnosis that do not come from the
project's simulator: :class:`furuta_gap.truth_plant.TruthPlant` with a
sensor pipeline of :mod:`furuta_gap.sensor_pipelines`, in closed loop with
the project's own controller. The controller is built as the controller
node builds it from its defaults, so its model is the NOMINAL plant (the
control table's ``model.*`` defaults), not the truth.

Per sample, in the graph's order: the pipeline measures the plant, the
controller answers with the scenario's arm reference at that time, the
plant integrates one period with the command held. The scenario (``gap`` by
default; ``identify`` too) may change any controller parameter at its event
times (the reference, the mode): they are applied before the sample at that
time, checked by the controller's table as the node checks a live change.
A ``command`` instead drives the plant open loop, without the controller.
"""
from __future__ import annotations

from typing import Callable, Mapping, Optional, Union

import numpy as np

from furuta_control.control_params import (CONTROL_TABLE, DESIGN_INPUTS, Design,
                                           config_from_values)
from furuta_analysis.analyze import scenario_of
from furuta_analysis.gap_input import recorded_node_values
from furuta_bag.bagfile import BagContents
from furuta_control.controller import OFF, Controller
from furuta_gap.data import Recording
from furuta_gap.diagnose import NullRecorder
from furuta_gap.sensor_pipelines import PipelineConfig, make_pipeline, pipeline_like
from furuta_gap.truth_plant import TruthPlant

from .plant_config import plant_values
from .scenario import Scenario, load_scenario

SCENARIO = "gap"
_CONTROLLER = CONTROL_TABLE.node
_REFERENCE = "reference.phi"


def scenario_reference(name: str = SCENARIO) -> Callable[[float], float]:
    """The arm reference (rad) of a scenario's events, as a function of time (s).

    Only controller ``reference.phi`` changes can be run in process; a
    scenario with any other event is refused (ValueError) rather than run
    differently from the graph.
    """
    scenario = load_scenario(name)
    steps = []
    for event in sorted(scenario.events, key=lambda e: e.at_s):
        other = {node: set(ch) - ({_REFERENCE} if node == _CONTROLLER else set())
                 for node, ch in event.changes.items()}
        if event.calls or any(other.values()):
            raise ValueError(f"scenario {name}: the event at {event.at_s} s does more than "
                             f"set {_CONTROLLER} {_REFERENCE}; it cannot be run offline")
        if _REFERENCE in event.changes.get(_CONTROLLER, {}):
            steps.append((float(event.at_s), float(event.changes[_CONTROLLER][_REFERENCE])))
    initial = float(CONTROL_TABLE.resolve({})[_REFERENCE])

    def reference(t: float) -> float:
        r = initial
        for at, value in steps:
            if t >= at - 1e-9:
                r = value
        return r

    return reference


def scenario_changes(name: Union[str, Scenario] = SCENARIO) -> list[tuple[float, dict]]:
    """The controller parameter changes of a scenario's events: (time s, {name: value}).

    ``name`` is a built-in name, a file or a loaded scenario (a bag's own).
    In time order, the changes of one time merged. Only controller changes
    can be run in process; a scenario that changes another node or calls a
    service is refused (ValueError) rather than run differently from the
    graph.
    """
    scenario = _as_scenario(name)
    name = scenario.name
    for event in scenario.events:
        other = [node for node in event.changes if node != _CONTROLLER]
        if event.calls or other:
            raise ValueError(f"scenario {name}: the event at {event.at_s} s does more than "
                             f"change {_CONTROLLER} parameters; it cannot be run offline")
    return [(at, scenario.changes_at(at).get(_CONTROLLER, {}))
            for at in scenario.event_times()]


def _as_scenario(name: Union[str, Scenario]) -> Scenario:
    """A loaded scenario as it is; a built-in name or a file loaded."""
    return name if isinstance(name, Scenario) else load_scenario(name)


#: Time constant of the controller's own low-pass on the velocities it is
#: given by an encoder pipeline, s (0: none). At 2 ms one encoder count over
#: one sample (1.5 rad/s at 2048 counts) makes the command chatter between
#: its limits, and 10 ms of it halves that; at the validation's 10 ms the
#: same filter's lag stops every catch, so the default is none.
CONTROLLER_VELOCITY_FILTER_S = 0.0


def record_offline(truth_values: Mapping, *, pipeline: PipelineConfig, seed: int,
                   h: float = 0.01, seconds: Optional[float] = None,
                   controller_filter_s: float = CONTROLLER_VELOCITY_FILTER_S,
                   truth_only: Optional[Mapping] = None,
                   scenario: Union[str, Scenario] = SCENARIO,
                   command: Optional[Callable[[float], float]] = None,
                   controller_values: Mapping = {}) -> Recording:
    """Run a scenario (or a command) on the truth plant; the recording as a rig would log it.

    Parameters
    ----------
    truth_values : Mapping
        Plant parameter values of the truth (``PLANT_TABLE`` keys); missing
        keys take the table's defaults. The run starts from its
        ``initial_state`` (by default hanging at rest, as the scenario
        does); ``sample_period_s``, ``substeps``, ``seed`` and
        ``sensor.counts_*`` are not used (``h``, ``seed`` and ``pipeline``
        say those).
    pipeline : PipelineConfig, keyword-only
        The sensor pipeline between the plant and both the log and the
        controller.
    seed : int, keyword-only
        Seed of the pipeline's noise and the plant's disturbance.
    h : float, keyword-only
        Sample period of plant, pipeline and controller, s.
    seconds : float, keyword-only
        Length of the run, s (default: the scenario's ``duration_s``; ``gap``
        lasts 20 s).
    controller_filter_s : float, keyword-only
        The controller's own first-order low-pass on an encoder pipeline's
        velocities, s (0: none; the Gaussian pipeline's are used as given).
    truth_only : Mapping, keyword-only
        Parameters of the truth plant that the plant table does not have
        (:data:`furuta_gap.truth_plant.EXTRA_KEYS`, e.g. ``backlash.*``):
        handed to the truth plant as they are, past the table's checks. A
        key of the table is refused here (ValueError): it belongs in
        ``truth_values``.
    scenario : str or Scenario, keyword-only
        The scenario whose controller changes are played (a built-in name, a
        file or a loaded one; :func:`scenario_changes`), e.g. ``identify``.
    command : callable, keyword-only
        ``command(t)``, the command (u) at time t (s): the plant is driven by
        it open loop, the controller and the scenario's events are not used
        (the recorded mode is ``OFF``); ``seconds`` still defaults to the
        scenario's length.
    controller_values : Mapping, keyword-only
        The controller's parameter values where not its defaults (a bag's
        recorded ones); ``sample_period_s`` is ``h`` whatever they say.

    Returns
    -------
    furuta_gap.data.Recording
        ``t`` (s), ``x`` the logged state (rad, rad/s; NaN velocities for
        ``angles_only``), ``u`` the command that answered each sample (u)
        and ``mode`` the controller's mode; ``facts`` name the source.
    """
    values = plant_values(overrides={k: truth_values[k] for k in truth_values})
    extra = dict(truth_only or {})
    shadowed = sorted(k for k in extra if k in values)
    if shadowed:
        raise ValueError(f"truth_only: {', '.join(shadowed)} are plant table parameters; "
                         "give them in truth_values")
    plant = TruthPlant({**values, **extra}, h=h, seed=seed,
                       initial_state=values["initial_state"])
    sensors = make_pipeline(pipeline, h=h, values=values,
                            rng=np.random.default_rng([int(seed), 0x6A9]))
    control = CONTROL_TABLE.resolve({**controller_values, "sample_period_s": h})
    controller = Controller(config_from_values(control))
    scenario = _as_scenario(scenario)
    timeline = scenario_changes(scenario)
    if seconds is None:
        seconds = scenario.duration_s
    n = int(round(seconds / h))
    t = np.arange(n) * h
    smooth = (h / (controller_filter_s + h)
              if pipeline.kind != "gaussian" and controller_filter_s > 0 else 1.0)
    rates = None
    x = np.empty((n, 4))
    u = np.empty(n)
    mode = np.empty(n, dtype=int)
    upcoming = 0
    for k in range(n):
        while upcoming < len(timeline) and t[k] >= timeline[upcoming][0] - 1e-9:
            control = _apply_changes(controller, control, timeline[upcoming][1])
            upcoming += 1
        logged, seen = sensors.measure(plant.sensed_state)
        x[k] = logged
        if command is not None:
            u[k], mode[k] = float(command(float(t[k]))), OFF
            plant.step(u[k])
            continue
        seen = np.array(seen, float)
        rates = seen[[1, 3]] if rates is None else rates + smooth * (seen[[1, 3]] - rates)
        seen[[1, 3]] = rates
        out = controller.step(tuple(float(v) for v in seen), control[_REFERENCE])
        u[k] = out.u
        mode[k] = out.mode
        plant.step(out.u)
    return Recording(t=t, x=x, u=u, mode=mode,
                     facts={"source": "offline truth plant", "pipeline": pipeline.kind})


def _apply_changes(controller: Controller, values: dict, changes: Mapping) -> dict:
    """The controller values after ``changes`` (checked as a live change); the
    controller reconfigured unless only the reference changed (it is read per sample)."""
    merged = CONTROL_TABLE.check(values, changes, live=True)
    if set(changes) - {_REFERENCE}:
        c = controller.config
        gains = None if set(changes) & DESIGN_INPUTS else Design(L=c.L, l_r=c.l_r)
        controller.configure(config_from_values(merged, gains))
    return merged


#: Seed of a null recording's noise (:func:`null_recorder`): fixed, so that a
#: diagnosis repeats, and unlike any the validation's truth runs use.
NULL_SEED = 7919


def null_recorder(*, scenario: Union[str, Scenario], h: float,
                  controller_values: Mapping = {}, seed: int = NULL_SEED
                  ) -> NullRecorder:
    """Recordings of one experiment on other plants: the broad family's null, the fit's rerun.

    For :func:`furuta_gap.diagnose.diagnose` (``null=``). Each call runs
    ``scenario`` with the controller at ``controller_values`` on a plant with
    the given values. By default with Gaussian noise at the plant values'
    ``noise.*`` on every state: on the nominal truth plants that noise made
    the largest noise-alone gains of the broad family (7.7-8.0 sigma on
    ``gap``, at most 2.6 with encoders), so the null errs towards the
    simpler effect. With ``sensors`` (a diagnosis's sensor report), through
    the pipeline that makes data like the recording's
    (:func:`furuta_gap.sensor_pipelines.pipeline_like`): the encoders'
    grids and the velocity filter, which bias a fit in closed loop.
    """
    gaussian = PipelineConfig("gaussian")

    def record(values: Mapping, *, sensors: Optional[Mapping] = None) -> Recording:
        pipeline, noise = gaussian, {}
        if sensors is not None:
            pipeline, noise, _ = pipeline_like(sensors, h)
        return record_offline({**values, **noise}, pipeline=pipeline, seed=seed, h=h,
                              scenario=scenario, controller_values=controller_values)

    return record


def null_of_bag(bag: BagContents, rec: Recording) -> tuple[Optional[NullRecorder], str]:
    """The broad family's null for a bag (:func:`null_recorder`).

    Its scenario played in process with its own controller values, at its
    sample period; (None, why) for a bag that holds no scenario (a rig's
    imported log) or one that cannot be run in process.
    """
    scenario = scenario_of(bag)
    if scenario is None:
        return None, "the bag holds no scenario to play again"
    try:
        scenario_changes(scenario)
    except ValueError as exc:
        return None, str(exc)
    controller = (recorded_node_values(bag) or {}).get(CONTROL_TABLE.node, {})
    return null_recorder(scenario=scenario, h=rec.sample_period,
                         controller_values=controller), ""
