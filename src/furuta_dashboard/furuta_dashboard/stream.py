"""Decimated rolling windows of the graph's signals, for the page (no rclpy).

The node's callbacks append at the sample rate; the server's push takes what
is new a few times a second and a page that connects takes the whole window.
A row is kept only if it is at least ``1 / max_rate_hz`` after the last one
kept, so the page gets at most that many rows a second of each stream, at
any sample rate of the graph.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from typing import Sequence

#: stream -> its channels (after the time, s).
STREAMS: dict[str, tuple[str, ...]] = {
    "state": ("theta", "theta_dot", "phi", "phi_dot"),
    "control": ("u", "u_lqr", "u_comp", "u_int", "u_swing"),
    "estimate": ("coulomb", "viscous", "offset"),
}


class Stream:
    """One stream's rows ``(t_s, *values)``, the last ``window_s`` of them, decimated.

    Parameters
    ----------
    channels : sequence of str
        The values of a row, after its time.
    window_s : float
        Span kept (s of the rows' own time).
    max_rate_hz : float
        Most rows kept per second.
    """

    def __init__(self, channels: Sequence[str], window_s: float, max_rate_hz: float) -> None:
        self.channels = tuple(channels)
        self._lock = threading.Lock()
        self._rows: deque[tuple[float, ...]] = deque()
        self._new: list[tuple[float, ...]] = []
        self.configure(window_s, max_rate_hz)
        self._last_kept = -math.inf
        self.received = 0

    def configure(self, window_s: float, max_rate_hz: float) -> None:
        """Change the span and the rate (live, from the node's parameters)."""
        if window_s <= 0 or max_rate_hz <= 0:
            raise ValueError("window_s and max_rate_hz must be positive")
        with self._lock:
            self.window_s = float(window_s)
            self.min_step_s = 1.0 / float(max_rate_hz)

    def add(self, t_s: float, values: Sequence[float]) -> bool:
        """Offer one row; True if it was kept. A row older than the last kept is dropped."""
        if len(values) != len(self.channels):
            raise ValueError(f"{len(values)} values for {len(self.channels)} channels")
        with self._lock:
            self.received += 1
            if t_s < self._last_kept + self.min_step_s:
                if t_s < self._last_kept - self.window_s:    # the clock went back (a reset)
                    self._rows.clear()
                    self._last_kept = -math.inf
                else:
                    return False
            row = (float(t_s), *(float(v) for v in values))
            self._rows.append(row)
            self._new.append(row)
            self._last_kept = t_s
            while self._rows and self._rows[0][0] < t_s - self.window_s:
                self._rows.popleft()
            return True

    def take_new(self) -> list[tuple[float, ...]]:
        """The rows kept since the last call."""
        with self._lock:
            new, self._new = self._new, []
            return new

    def snapshot(self) -> list[tuple[float, ...]]:
        """Every row in the window, oldest first."""
        with self._lock:
            return list(self._rows)

    def latest(self) -> tuple[float, ...] | None:
        """The newest row kept, or None."""
        with self._lock:
            return self._rows[-1] if self._rows else None


def columns(channels: Sequence[str], rows: Sequence[Sequence[float]]) -> dict[str, list]:
    """Rows as ``{"t": [...], channel: [...]}``; NaN and inf as None (JSON has neither)."""
    names = ("t", *channels)
    out: dict[str, list] = {name: [] for name in names}
    for row in rows:
        for name, value in zip(names, row):
            out[name].append(value if math.isfinite(value) else None)
    return out
