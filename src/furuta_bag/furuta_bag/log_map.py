"""The import map of ``furuta bag import``: which columns of a rig's log hold what.

:class:`ImportMap` and its keys (:data:`MAP_KEYS`, :data:`COLUMN_KEYS`,
:data:`MOTOR_KEYS`, :data:`EXCLUSIVE`) and conventions (:data:`TIME_UNITS`,
:data:`TIME_ORIGINS`, :data:`PENDULUM_ZEROS`); :class:`LogImportError`, which
every part of the import raises; each setting's command-line option
(:func:`option_name`) and value checks; :func:`build_map` from option values,
:func:`merge_maps` of a map file and the command line, :func:`read_map_file`
and what ``--save-map`` writes (:func:`map_settings`, :func:`map_yaml`); the
motor and the command's gain (:func:`motor_of`, :func:`command_gain`,
:func:`back_emf_viscous`). No numpy, no rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import yaml

from furuta_sim.motor import COMMAND_UNITS, Motor, MotorError, command_scale


class LogImportError(ValueError):
    """A log that cannot be imported as asked; the message is one line."""


#: Seconds per unit of a time column.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
PENDULUM_ZEROS = ("upright", "hanging")
#: ``log``: stamps are the time column's values; ``zero``: the log's first row is t = 0.
TIME_ORIGINS = ("log", "zero")
#: Map keys whose value is a column.
COLUMN_KEYS = ("time", "arm", "pendulum", "command", "command_time", "arm_velocity",
               "pendulum_velocity")
#: Pairs of key groups of which one wins: the command line setting one side of a
#: pair drops the map's other side.
EXCLUSIVE = ((("time", "time_unit"), ("rate",)),
             (("command_scale",), ("command_unit",)))
MOTOR_KEYS = ("torque_constant", "back_emf_constant", "resistance", "gear_ratio")


# ------------------------------------------------------------------- the map
@dataclass(frozen=True)
class ImportMap:
    """Which columns of a log hold what, in which units and conventions.

    A column is a header name or a 0-based column number (a name of digits
    only is a number); in a .mat file a variable (``a.b`` for a struct's
    field), ``NAME:K`` for column K of matrix NAME, or a number for a column
    of ``matrix``.

    Parameters
    ----------
    arm, pendulum, command : str
        Columns of the arm angle, the pendulum angle and the motor command.
    time : str, optional
        Column of the sample time, in ``time_unit``; without it, ``rate``.
    time_unit : str
        ``s``, ``ms`` or ``us``.
    rate : float, optional
        Sample rate, Hz, when the log has no time column (row k at k / rate s).
    time_origin : str
        ``log`` (stamps are the logged times) or ``zero`` (the first row at 0 s).
    command_time : str, optional
        Column of the time each command was received, in ``time_unit`` on the
        clock of ``time``: a log that merges the state and command streams
        (PlotJuggler's CSV export) has the command on rows of its own, with
        only a receive time. A command then drives the states stamped from its
        time on, until the next. Without it, a command drives the state of its
        own row and the rows after it.
    arm_velocity, pendulum_velocity : str, optional
        Velocity columns, in the angle unit per second; without them, central
        differences of the angles on the sample grid.
    angle_unit : str
        ``rad``, ``deg`` or ``counts:N`` (N encoder counts per turn).
    pendulum_zero : str
        Where the log's pendulum angle is 0: ``upright`` or ``hanging``.
    pendulum_sign, arm_sign : int
        1, or -1 when the log counts the angle the other way than this project
        (u > 0 accelerates the arm forwards; see README, "The plant model").
    command_scale : float, optional
        K: u = K x the command column (default 1), u per command unit.
    command_unit : str
        ``u``, ``Nm``, ``A`` or ``V``: K from the motor's constants instead.
    torque_constant, back_emf_constant, resistance, gear_ratio : float, optional
        The motor (:class:`furuta_sim.motor.Motor`): N m/A, V s/rad, ohm, motor
        turns per arm turn.
    matrix : str, optional
        .mat files: the matrix variable that numbered columns are taken from.
    """

    arm: str
    pendulum: str
    command: str
    time: Optional[str] = None
    time_unit: str = "s"
    rate: Optional[float] = None
    time_origin: str = "log"
    command_time: Optional[str] = None
    arm_velocity: Optional[str] = None
    pendulum_velocity: Optional[str] = None
    angle_unit: str = "rad"
    pendulum_zero: str = "upright"
    pendulum_sign: int = 1
    arm_sign: int = 1
    command_scale: Optional[float] = None
    command_unit: str = "u"
    torque_constant: Optional[float] = None
    back_emf_constant: Optional[float] = None
    resistance: Optional[float] = None
    gear_ratio: Optional[float] = None
    matrix: Optional[str] = None


MAP_KEYS = tuple(f.name for f in fields(ImportMap))


def option_name(key: str) -> str:
    """The command-line option of a map key (``arm_velocity`` -> ``--arm-velocity``)."""
    return "--" + key.replace("_", "-")


def _column(value: Any, label: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise LogImportError(f"{label}: {value!r} is not a column name or number")
    text = str(value).strip()
    if not text or (isinstance(value, int) and value < 0):
        raise LogImportError(f"{label}: {value!r} is not a column name or number")
    return text


def _number(value: Any, label: str, *, positive: bool = True) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number) or (positive and number <= 0) \
            or number == 0:
        kind = "positive" if positive else "non-zero"
        raise LogImportError(f"{label}: {value!r} is not a {kind} number")
    return number


def _choice(value: Any, choices: Sequence[str], label: str) -> str:
    if str(value) not in choices:
        raise LogImportError(f"{label}: {value!r} is not one of {', '.join(choices)}")
    return str(value)


def _sign(value: Any, label: str) -> int:
    if str(value).strip() in ("1", "+1", "1.0"):
        return 1
    if str(value).strip() in ("-1", "-1.0"):
        return -1
    raise LogImportError(f"{label}: {value!r} is not 1 or -1")


def angle_scale(unit: str, label: str = "--angle-unit") -> float:
    """Radians per unit of ``unit``: ``rad``, ``deg`` or ``counts:N`` (N counts per turn)."""
    if unit == "rad":
        return 1.0
    if unit == "deg":
        return math.pi / 180.0
    if unit.startswith("counts:"):
        per_turn = _number(unit.split(":", 1)[1], f"{label} {unit} (counts per turn)")
        return 2.0 * math.pi / per_turn
    raise LogImportError(f"{label}: {unit!r} is not rad, deg or counts:N")


def build_map(values: Mapping[str, Any], labels: Optional[Mapping[str, str]] = None
              ) -> ImportMap:
    """An :class:`ImportMap` from option values (None: not given), every value checked.

    ``labels`` names each key in error messages (default: its option,
    ``--arm``); a map file's keys are named ``MAP.yaml: arm``.
    """
    labels = labels or {}

    def label(key: str) -> str:
        return labels.get(key, option_name(key))

    given = {k: v for k, v in values.items() if v is not None}
    unknown = sorted(set(given) - set(MAP_KEYS))
    if unknown:
        raise LogImportError(f"{label(unknown[0])}: unknown setting (known: "
                             f"{', '.join(MAP_KEYS)})")
    for key in ("arm", "pendulum", "command"):
        if key not in given:
            raise LogImportError(f"{option_name(key)} COL is needed (on the command line or "
                                 "in the --map file)")
    if "time" in given and "rate" in given:
        raise LogImportError(f"{label('time')} and {label('rate')}: give the time column or "
                             "the sample rate, not both")
    if "command_time" in given and "time" not in given:
        raise LogImportError(f"{label('command_time')} needs {label('time')}: commands are "
                             "matched to states by time")
    if "time" not in given and "rate" not in given:
        raise LogImportError("the log's time is needed: --time COL (its time column) or "
                             "--rate HZ (a fixed sample rate)")
    out: dict[str, Any] = {}
    for key, value in given.items():
        if key in COLUMN_KEYS:
            out[key] = _column(value, label(key))
        elif key == "matrix":
            out[key] = _column(value, label(key))
        elif key == "time_unit":
            out[key] = _choice(value, tuple(TIME_UNITS), label(key))
        elif key == "time_origin":
            out[key] = _choice(value, TIME_ORIGINS, label(key))
        elif key == "pendulum_zero":
            out[key] = _choice(value, PENDULUM_ZEROS, label(key))
        elif key == "command_unit":
            out[key] = _choice(value, COMMAND_UNITS, label(key))
        elif key in ("pendulum_sign", "arm_sign"):
            out[key] = _sign(value, label(key))
        elif key == "angle_unit":
            angle_scale(str(value), label(key))
            out[key] = str(value)
        elif key == "command_scale":
            out[key] = _number(value, label(key), positive=False)
        else:                                     # rate and the motor's constants
            out[key] = _number(value, label(key))
    if out.get("command_unit", "u") != "u" and "command_scale" in out:
        raise LogImportError(f"{label('command_scale')} and {label('command_unit')} "
                             f"{out['command_unit']}: give the scale K or the unit with the "
                             "motor's constants, not both")
    return ImportMap(**out)


def merge_maps(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``override``'s settings (the command line) over ``base``'s (a map file).

    None values are not settings. Where ``override`` sets one side of an
    :data:`EXCLUSIVE` pair (``--rate`` against a map's ``time``), ``base``'s
    other side is dropped instead of conflicting.
    """
    out = {k: v for k, v in base.items() if v is not None}
    given = {k: v for k, v in override.items() if v is not None}
    for one, other in EXCLUSIVE:
        for mine, theirs in ((one, other), (other, one)):
            if any(k in given for k in mine) and not any(k in given for k in theirs):
                for key in theirs:
                    out.pop(key, None)
    out.update(given)
    return out


def read_map_file(path: Path | str) -> tuple[dict[str, Any], dict[str, str]]:
    """The settings of a map file written by ``--save-map`` (or by hand), and their labels.

    Raises
    ------
    LogImportError
        The file cannot be read, is not a YAML mapping or has an unknown key.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise LogImportError(f"--map {path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise LogImportError(f"--map {path}: not YAML ({' '.join(str(exc).split())})") \
            from None
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise LogImportError(f"--map {path}: not a mapping of settings (arm: COL, ...)")
    unknown = [k for k in doc if k not in MAP_KEYS]
    if unknown:
        raise LogImportError(f"--map {path}: unknown key {unknown[0]!r} (known: "
                             f"{', '.join(MAP_KEYS)})")
    return dict(doc), {k: f"--map {path}: {k}" for k in doc}


def map_settings(m: ImportMap) -> dict[str, Any]:
    """The settings of ``m`` that matter, in order (what ``--save-map`` writes)."""
    out: dict[str, Any] = {}
    for key in MAP_KEYS:
        value = getattr(m, key)
        if value is None:
            continue
        if key in ("time_unit",) and m.time is None:
            continue
        if key in MOTOR_KEYS and m.command_unit == "u":
            continue
        out[key] = value
    if m.command_unit == "u":
        out["command_scale"] = command_gain(m)
    return out


def map_yaml(m: ImportMap) -> str:
    """``m`` as the YAML text that ``--map`` reads back."""
    return ("# furuta bag import: which columns of the log hold what "
            "(furuta bag import FILE --map THIS)\n"
            + yaml.safe_dump(map_settings(m), sort_keys=False, default_flow_style=False))


def motor_of(m: ImportMap) -> Motor:
    """The motor of ``m``'s constants (gear ratio 1 unless given)."""
    return Motor(torque_constant=m.torque_constant, back_emf_constant=m.back_emf_constant,
                 resistance=m.resistance, gear_ratio=m.gear_ratio or 1.0)


def command_gain(m: ImportMap) -> float:
    """K: u = K x the command column, u per command unit.

    Raises
    ------
    LogImportError
        The command unit needs a motor constant that is missing.
    """
    if m.command_unit == "u":
        return 1.0 if m.command_scale is None else float(m.command_scale)
    try:
        return command_scale(m.command_unit, motor_of(m))
    except MotorError as exc:
        text = str(exc)
        for key in MOTOR_KEYS:
            text = text.replace(f"motor's {key}", option_name(key))
        raise LogImportError(f"--command-unit {m.command_unit}: {text}") from None


def back_emf_viscous(m: ImportMap) -> Optional[float]:
    """The arm viscous friction of a voltage-driven motor's back-EMF, u per rad/s, if known."""
    if m.command_unit != "V" or m.back_emf_constant is None:
        return None
    try:
        return motor_of(m).back_emf_viscous()
    except MotorError:
        return None
