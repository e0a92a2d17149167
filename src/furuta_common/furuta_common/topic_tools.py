"""What ``ros2 topic`` shows of messages and rates, without rclpy.

:func:`message_class` imports a message type by its ROS name
(``sensor_msgs/msg/JointState``), :func:`message_to_dict` turns a message
into plain data in field order (what ``echo`` prints as YAML), and
:class:`RateWindow` keeps the arrival intervals that ``hz`` reports.
"""
from __future__ import annotations

import importlib
import math
from collections import deque
from typing import Any, Optional


class TopicToolError(ValueError):
    """A message type that cannot be imported, or a field that is not there."""


def message_class(type_name: str) -> type:
    """The Python class of ``type_name`` (``pkg/msg/Name`` or ``pkg/Name``).

    Raises
    ------
    TopicToolError
        If the name is malformed or the package or message is not installed.
    """
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != "msg":
        raise TopicToolError(f"message type {type_name!r}: expected pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.msg")
        cls = getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise TopicToolError(f"message type {type_name} is not installed here") from None
    if not hasattr(cls, "get_fields_and_field_types"):
        raise TopicToolError(f"{type_name} is not a message type")
    return cls


def message_to_dict(msg: Any, *, truncate: Optional[int] = 128, arrays: bool = True,
                    strings: bool = True) -> dict:
    """The fields of ``msg`` in their order, nested messages as mappings.

    Parameters
    ----------
    msg : a ROS message
    truncate : int or None, keyword-only
        Longest array or string kept; a longer one ends with ``"..."`` (None: all).
    arrays, strings : bool, keyword-only
        False: an array (a string) is replaced by its type and length, as
        ``--no-arr`` (``--no-str``) shows it.
    """
    out: dict = {}
    for name, kind in msg.get_fields_and_field_types().items():
        out[name] = _value(getattr(msg, name), kind, truncate, arrays, strings)
    return out


def _value(value: Any, kind: str, truncate: Optional[int], arrays: bool, strings: bool) -> Any:
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_dict(value, truncate=truncate, arrays=arrays, strings=strings)
    if isinstance(value, str):
        if not strings:
            return f"<string length: <{len(value)}>>"
        return value if truncate is None or len(value) <= truncate else value[:truncate] + "..."
    if hasattr(value, "__len__") and not isinstance(value, dict):
        if not arrays:
            return f"<sequence type: {kind}, length: {len(value)}>"
        items = [_value(v, kind, truncate, arrays, strings) for v in list(value)]
        items = [float(v) if type(v).__name__.startswith("float") else v for v in items]
        if truncate is not None and len(items) > truncate:
            items = items[:truncate] + ["..."]
        return items
    if type(value).__module__ == "numpy":
        return value.item()
    return value


def field_of(data: dict, path: str) -> Any:
    """The value at ``path`` (``a.b.c``) of :func:`message_to_dict`'s result.

    Raises
    ------
    TopicToolError
        If a part of the path is not a field.
    """
    value: Any = data
    for part in path.split("."):
        if not isinstance(value, dict) or part not in value:
            raise TopicToolError(f"--field {path}: no field {part!r} (fields: "
                                 f"{', '.join(value) if isinstance(value, dict) else 'none'})")
        value = value[part]
    return value


def csv_line(value: Any) -> str:
    """A message (or a field of one) flattened to one comma-separated line."""
    flat: list[str] = []

    def walk(v: Any) -> None:
        if isinstance(v, dict):
            for item in v.values():
                walk(item)
        elif isinstance(v, list):
            for item in v:
                walk(item)
        else:
            flat.append(str(v))
    walk(value)
    return ",".join(flat)


class RateWindow:
    """Arrival times of a topic's messages, and the rate statistics over the last ``window``.

    Parameters
    ----------
    window : int
        Intervals kept (``ros2 topic hz --window``).
    """

    def __init__(self, window: int = 10000) -> None:
        if window < 1:
            raise TopicToolError(f"window {window}: must be at least 1")
        self._intervals: deque[float] = deque(maxlen=window)
        self._last: Optional[float] = None
        self.count = 0

    def add(self, t_s: float) -> None:
        """One message arrived at ``t_s`` (s, on any monotonic clock)."""
        if self._last is not None:
            self._intervals.append(t_s - self._last)
        self._last = t_s
        self.count += 1

    def stats(self) -> Optional[dict]:
        """``rate_hz``, ``min_s``, ``max_s``, ``std_s``, ``window`` (None before two messages)."""
        if not self._intervals:
            return None
        n = len(self._intervals)
        mean = sum(self._intervals) / n
        var = sum((d - mean) ** 2 for d in self._intervals) / n
        return {"rate_hz": 1.0 / mean if mean > 0 else math.inf, "min_s": min(self._intervals),
                "max_s": max(self._intervals), "std_s": math.sqrt(var), "window": n}


def rate_text(stats: dict) -> str:
    """ros2cli's two lines of ``hz`` output for :meth:`RateWindow.stats`."""
    return (f"average rate: {stats['rate_hz']:.3f}\n\tmin: {stats['min_s']:.3f}s max: "
            f"{stats['max_s']:.3f}s std dev: {stats['std_s']:.5f}s window: {stats['window']}")
