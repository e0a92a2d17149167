"""Where a real-time loop's time goes, kept by the node that closes the loop.

The plant publishes a sample and takes the command that
answers it: it alone sees the whole hop, state out to command in, on one
clock, with no observer of its own on the topics (a third process that
listens to both measures its own wake-ups too, and adds a reader to each
topic). :class:`LoopTiming` keeps, per sample, when the timer callback began,
when the step was done and when the state was out; and, per command, the
stamp it answers and when it arrived. It costs a few clock reads and array
stores per sample (into arrays allocated at the start),
and is saved as ``.npz`` when the node stops. :func:`hop_figures` turns a
saved file into the figures ``furuta bench`` prints.

Times are in seconds on the wall clock (``time.time()``, the clock a
real-time node's ROS clock and its stamps are on): the phases of two
processes on one machine can then be set against each other, so the hop
splits into the plant's publish, the way there, the controller's step and
publish, and the way back (:func:`hop_figures` of both files).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .params import ParamSpec

_SAMPLE_FIELDS = ("stamp", "tick_start", "stepped", "published")
_ANSWER_FIELDS = ("answers", "arrival")
#: A command answers the sample whose stamp is within this of its own (s).
_MATCH_S = 1e-6


def timing_log_spec(kept: str) -> ParamSpec:
    """The ``timing_log`` row of a timed node's table (one definition for all); ``kept``
    says what the node's file holds."""
    return ParamSpec("timing_log", "", f"An .npz file the node writes when it stops, with "
                     f"{kept} (furuta_common.loop_timing; furuta bench reads it); empty: "
                     "nothing kept", read_only=True)


class LoopTiming:
    """Per-sample and per-command times of one loop, up to ``capacity`` of each.

    Parameters
    ----------
    capacity : int
        Samples (and commands) kept; later ones are counted, not kept
        (``dropped``). 10 minutes at 1 kHz is 600 000.
    """

    def __init__(self, capacity: int = 600_000) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self._samples = np.full((capacity, len(_SAMPLE_FIELDS)), np.nan)
        self._answers = np.full((capacity, len(_ANSWER_FIELDS)), np.nan)
        self._n_samples = 0
        self._n_answers = 0
        self.dropped = 0
        self._tick_start = np.nan
        self._stepped = np.nan

    def tick_started(self) -> None:
        """The timer callback began (before the step)."""
        self._tick_start = time.time()

    def stepped(self) -> None:
        """The step is done (before the state is published)."""
        self._stepped = time.time()

    def published(self, stamp_s: float) -> None:
        """The state stamped ``stamp_s`` (s) is out."""
        k = self._n_samples
        if k >= self._samples.shape[0]:
            self.dropped += 1
            return
        self._samples[k] = (stamp_s, self._tick_start, self._stepped, time.time())
        self._n_samples = k + 1

    def answered(self, stamp_s: float, arrival_s: float) -> None:
        """A command answering the state stamped ``stamp_s`` arrived at ``arrival_s`` (s)."""
        k = self._n_answers
        if k >= self._answers.shape[0]:
            self.dropped += 1
            return
        self._answers[k] = (stamp_s, arrival_s)
        self._n_answers = k + 1

    def save(self, path: Union[str, Path]) -> Path:
        """Write what was kept to ``path`` (``.npz``); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        samples = self._samples[:self._n_samples]
        answers = self._answers[:self._n_answers]
        np.savez(path, **{f: samples[:, i] for i, f in enumerate(_SAMPLE_FIELDS)},
                 **{f: answers[:, i] for i, f in enumerate(_ANSWER_FIELDS)},
                 dropped=np.array(self.dropped))
        return path


def _nearest(stamps: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """For each key the index of the sorted ``stamps`` it stands for, -1 for none.

    Within 1 us: a stamp crosses the graph as sec/nanosec and comes back as a
    double, not bit-equal."""
    found = np.full(keys.size, -1)
    if stamps.size == 0 or keys.size == 0:
        return found
    right = np.clip(np.searchsorted(stamps, keys), 0, stamps.size - 1)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(stamps[left] - keys) <= np.abs(stamps[right] - keys), left, right)
    ok = np.abs(stamps[nearest] - keys) < _MATCH_S
    found[ok] = nearest[ok]
    return found


def hop_figures(path: Union[str, Path], *, since_s: Optional[float] = None,
                until_s: Optional[float] = None) -> dict:
    """The hop and the callback's phases from a saved :class:`LoopTiming` file.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` the node wrote.
    since_s, until_s : float, optional
        Only samples stamped within [since_s, until_s) (s, the wall clock).

    Returns
    -------
    dict
        Per sample kept: ``stamps`` (s), ``hop_s`` (its first answer's
        arrival minus its stamp; NaN where none came), ``step_s`` (callback
        start to step done), ``publish_s`` (step done to state out),
        ``tick_start``, ``published`` (s); ``unanswered`` (samples with no
        answer).
    """
    with np.load(path) as data:
        stamp = data["stamp"]
        keep = np.ones(stamp.size, bool)
        if since_s is not None:
            keep &= stamp >= since_s
        if until_s is not None:
            keep &= stamp < until_s
        rows = {f: data[f][keep] for f in _SAMPLE_FIELDS}
        answers, arrival = data["answers"], data["arrival"]
    stamp = rows["stamp"]
    first = np.full(stamp.size, np.inf)
    index = _nearest(stamp, answers)
    ok = index >= 0
    np.minimum.at(first, index[ok], arrival[ok])             # a sample's first answer
    hop = np.where(np.isfinite(first), first - stamp, np.nan)
    return {"stamps": stamp, "hop_s": hop, "step_s": rows["stepped"] - rows["tick_start"],
            "publish_s": rows["published"] - rows["stepped"], "tick_start": rows["tick_start"],
            "published": rows["published"], "unanswered": int(np.sum(np.isnan(hop)))}


#: The hop's parts, in order (see :func:`hop_parts`).
HOP_PARTS = ("plant_publish", "to_controller", "controller_step", "controller_publish",
             "to_plant")


def hop_parts(plant: dict, controller: dict) -> dict[str, np.ndarray]:
    """The hop of each sample split where it goes (s), from both nodes' :func:`hop_figures`.

    ``plant_publish``: stamp to the state out (the message built and sent);
    ``to_controller``: state out to the controller's callback (DDS, the
    executor's wake-up, the message taken); ``controller_step``: the control
    law; ``controller_publish``: the command built and sent; ``to_plant``:
    command out to its arrival in the plant's callback. Samples the
    controller did not answer are left out.
    """
    index = _nearest(plant["stamps"], controller["stamps"])
    ok = (index >= 0) & np.isfinite(controller["published"])
    p = index[ok]
    arrival = plant["stamps"][p] + plant["hop_s"][p]
    return {
        "plant_publish": plant["published"][p] - plant["stamps"][p],
        "to_controller": controller["tick_start"][ok] - plant["published"][p],
        "controller_step": controller["step_s"][ok],
        "controller_publish": controller["publish_s"][ok],
        "to_plant": arrival - controller["published"][ok],
    }
