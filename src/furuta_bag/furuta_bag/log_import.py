"""A rig's log (CSV, MATLAB .mat v5 or v7.3) as a contract bag: ``furuta bag import`` (no rclpy).

The log has a row per sample: the time (or a fixed rate), the arm and
pendulum angles, optionally their velocities, and the motor command. An
:class:`ImportMap` says which columns hold them and in which conventions;
:func:`import_log` turns them into this project's (theta = 0 upright, wrapped
to (-pi, pi], rad, rad/s, u) and writes the contract's two topics:

* ``/furuta/joint_states`` for every sample, stamped on the log's sample
  grid (period h fitted to the time column, each stamp the grid instant
  nearest the logged time), received at its stamp;
* ``/furuta/command`` for every sample, ``data = [u, stamp of the state]``:
  the command row k is the command applied after state k (zero-order hold),
  received ``RECEIVE_FRACTION`` of a period after the state, so strictly
  before the next one at any rate. A command column that is mostly empty
  (a value logged when it changes, or once a second) is held until the
  next value; samples before the first command are dropped.

Checks: time that goes backwards is an error naming the row; missing
samples and jitter are counted warnings; rows with a non-finite time, angle
or velocity are skipped and counted; angles that cannot be radians (a
pendulum column beyond two turns, a step of more than ``STEP_LIMIT_RAD`` in
one sample) are an error suggesting degrees or encoder counts; a velocity
column that is not the angle's derivative (another unit, another sign) and
signs that contradict the model (:func:`check_signs`) are warnings.

Every failure is a :class:`LogImportError` with a one-line reason, and leaves
no bag behind.

The pieces live beside this module, and are imported here (``from
furuta_bag.log_import import X`` works for all of them): the map in
:mod:`.log_map`, reading the log in :mod:`.log_read`, the sample grid and the
checks in :mod:`.log_checks`. This module converts and writes the bag.
"""
from __future__ import annotations

import hashlib
import math
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from furuta_common import topics

from .log_checks import (JITTER_FRACTION, MOTION_RAD_S, RAD_LIMIT, SIGN_BASELINE_S,
                         SIGN_MIN_SAMPLES, SIGN_SIGMAS, SPEED_LIMIT, STEP_LIMIT_RAD,
                         VELOCITY_RATIO, Grid, SignCheck, _held_by_time, central_difference,
                         check_radians, check_signs, hold, sample_grid, time_warnings,
                         velocity_ratio, wrap)
from .log_map import (COLUMN_KEYS, EXCLUSIVE, MAP_KEYS, MOTOR_KEYS, PENDULUM_ZEROS,
                      TIME_ORIGINS, TIME_UNITS, ImportMap, LogImportError, angle_scale,
                      back_emf_viscous, build_map, command_gain, map_settings, map_yaml,
                      merge_maps, motor_of, option_name, read_map_file)
from .log_read import (DELIMITERS, MISSING, Lookup, Table, is_mat_file, read_csv, read_log,
                       read_mat, sniff_delimiter)

#: What this module offers: its own and the pieces' names (imported above).
__all__ = [
    # log_map
    "LogImportError", "ImportMap", "MAP_KEYS", "COLUMN_KEYS", "EXCLUSIVE", "MOTOR_KEYS",
    "PENDULUM_ZEROS", "TIME_ORIGINS", "TIME_UNITS", "option_name", "angle_scale",
    "build_map", "merge_maps", "read_map_file", "map_settings", "map_yaml", "motor_of",
    "command_gain", "back_emf_viscous",
    # log_read
    "Table", "Lookup", "DELIMITERS", "MISSING", "is_mat_file", "read_log", "read_csv",
    "sniff_delimiter", "read_mat",
    # log_checks
    "Grid", "SignCheck", "JITTER_FRACTION", "MOTION_RAD_S", "RAD_LIMIT", "SIGN_BASELINE_S",
    "SIGN_MIN_SAMPLES", "SIGN_SIGMAS", "SPEED_LIMIT", "STEP_LIMIT_RAD", "VELOCITY_RATIO",
    "sample_grid", "time_warnings", "hold", "wrap", "central_difference", "check_radians",
    "velocity_ratio", "check_signs",
    # this module
    "RECEIVE_FRACTION", "Imported", "convert", "file_sha256", "write_bag", "check_out",
    "import_log",
]

#: A command is received this fraction of a sample period after the state it follows.
RECEIVE_FRACTION = 0.25


@dataclass
class Imported:
    """A log in this project's conventions: one row per state written.

    ``stamps_ns`` are the sampling instants (ns); angles rad (theta wrapped,
    phi continuous), velocities rad/s, ``u`` the command applied after each
    state, u.
    """

    stamps_ns: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    u: np.ndarray
    h: float
    held: int
    command_values: int
    skipped: dict[str, int]
    missing_samples: int
    velocities: dict[str, str]
    command_scale: float
    signs: SignCheck
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def convert(table: Table, m: ImportMap) -> Imported:
    """The states and commands of ``table`` as ``m`` maps them (see the module docstring).

    Raises
    ------
    LogImportError
        Time that goes backwards, angles that cannot be in the unit given, no
        command, nothing left to write.
    """
    K = command_gain(m)
    scale = angle_scale(m.angle_unit)
    col = table.columns
    n = table.rows
    if m.time is not None:
        t_all = col[m.time] * TIME_UNITS[m.time_unit]
    else:
        t_all = np.arange(n) / float(m.rate)
    timed = np.flatnonzero(np.isfinite(t_all))          # rows on the grid
    if timed.size < 2:
        raise LogImportError(f"only {timed.size} row(s) with a finite time: too short")

    def row(i: int) -> str:
        return table.row(int(timed[i]))
    t0 = float(t_all[timed[0]])
    t = t_all[timed] - t0
    raw = {key: col[getattr(m, key)][timed] for key in
           ("arm", "pendulum", "arm_velocity", "pendulum_velocity") if getattr(m, key)}
    state = np.logical_and.reduce([np.isfinite(v) for v in raw.values()])
    # Commands are held over every timed row: a log that merges two streams
    # (PlotJuggler's CSV) has the command on rows of its own, between states.
    if m.command_time is not None:
        u_held, was_held = _held_by_time(col[m.command], col[m.command_time]
                                         * TIME_UNITS[m.time_unit] - t0, t, K)
    else:
        u_held, was_held = hold(col[m.command][timed] * K)
    if not np.isfinite(u_held).any():
        hint = ("" if m.command_time is not None or not np.isfinite(col[m.command]).any()
                else " on a row with a time (commands on rows of their own: name their "
                     "time column with --command-time)")
        raise LogImportError(f"the command column {m.command} has no value{hint}")
    first = int(np.flatnonzero(np.isfinite(u_held))[0])
    sel = np.flatnonzero(state)
    if sel.size < 2:
        raise LogImportError(f"only {sel.size} row(s) with finite angles: nothing to import")
    # The sample grid is the state stream's: a row with no state at all but a
    # command is the command's own (merged streams) and off the grid; a state
    # row with a value missing is on it (a sample lost, skipped and counted).
    stateless = np.logical_and.reduce([~np.isfinite(v) for v in raw.values()])
    command_only = stateless & np.isfinite(col[m.command][timed]) if m.command_time is None \
        else np.zeros(timed.size, dtype=bool)
    stream = np.flatnonzero(~command_only)

    def stream_row(i: int) -> str:
        return row(int(stream[i]))
    grid = sample_grid(t[stream], stream_row)
    warnings, missing = time_warnings(grid, t[stream], stream_row)
    origin_ns = 0 if m.time_origin == "zero" or m.time is None else int(round(t0 * 1e9))
    if origin_ns < 0:
        raise LogImportError(f"the log's time starts at {t0:.9g} s: a bag's stamps cannot be "
                             "negative (give --time-origin zero)")
    on_stream = np.searchsorted(stream, sel)          # each state row's place in the stream
    slots = grid.slots[on_stream]
    stamps_all = origin_ns + np.round((grid.start + grid.h * slots) * 1e9).astype(np.int64)
    # A grid fitted to jittery times may start a hair before 0: move it up by that.
    stamps_all -= min(int(stamps_all[0]), 0)
    ts = grid.start + grid.h * slots

    def state_row(i: int) -> str:
        return row(int(sel[i]))
    pend = raw["pendulum"][sel] * scale
    arm = raw["arm"][sel] * scale
    check_radians(pend, slots, "pendulum", m.angle_unit, state_row, turns=True, h=grid.h)
    check_radians(arm, slots, "arm", m.angle_unit, state_row, turns=False, h=grid.h)
    theta_cont = np.unwrap(m.pendulum_sign * pend) + (math.pi if m.pendulum_zero == "hanging"
                                                      else 0.0)
    phi = m.arm_sign * arm
    velocities, rates = {}, {}
    for joint, angle, sign in (("pendulum", theta_cont, m.pendulum_sign),
                               ("arm", phi, m.arm_sign)):
        key = f"{joint}_velocity"
        if getattr(m, key):
            rates[joint] = sign * raw[key][sel] * scale
            velocities[joint] = f"column {getattr(m, key)}"
            ratio = velocity_ratio(angle, rates[joint], ts, slots)
            if ratio is not None and not VELOCITY_RATIO[0] <= ratio <= VELOCITY_RATIO[1]:
                warnings.append(f"{option_name(key)} {getattr(m, key)}: the {joint} angle's "
                                f"derivative is {ratio:.3g} times this column (1 expected: "
                                "velocities are in the angle unit per second, counted the "
                                "same way as the angle)")
        else:
            rates[joint] = central_difference(angle, ts)
            velocities[joint] = "central difference"
    signs = check_signs(slots, grid.h, theta_cont, rates["pendulum"], phi, rates["arm"],
                        u_held[sel], pendulum_sign=m.pendulum_sign, arm_sign=m.arm_sign,
                        pendulum_zero=m.pendulum_zero)
    warnings.extend(signs.warnings)

    keep = sel >= first
    if not keep.any():
        raise LogImportError(f"no sample with finite angles after the first command "
                             f"({row(first)})")
    k = np.flatnonzero(keep)
    # Rows of the command's own (no state at all, a command), timed or not.
    own_rows = np.logical_and.reduce([~np.isfinite(col[getattr(m, key)]) for key in raw]) \
        & np.isfinite(col[m.command])
    skipped = {"non_finite": int(n - sel.size - own_rows.sum()),
               "before_first_command": int((~keep).sum())}
    held = int(was_held[sel][k].sum())
    command_values = (int(np.isfinite(col[m.command]).sum()) if m.command_time is not None
                      else int(np.isfinite(col[m.command][timed][first:]).sum()))
    notes = list(table.notes)
    if held:
        span = (slots[k[-1]] - slots[k[0]]) * grid.h
        if m.command_time is not None:
            notes.append(f"{command_values} command value(s) by their own time "
                         f"(--command-time {m.command_time}) over {span:.3g} s of samples: "
                         f"each drives the samples from its time on, {held} sample(s) held")
        else:
            notes.append(f"the command column has a value on {command_values} of the "
                         f"{k.size} samples written (about every "
                         f"{span / max(command_values, 1):.3g} s): each is held until the "
                         f"next, {held} sample(s) held")
    if skipped["before_first_command"]:
        notes.append(f"{skipped['before_first_command']} sample(s) before the first command "
                     f"({row(first)}) dropped")
    if skipped["non_finite"]:
        warnings.append(f"{skipped['non_finite']} row(s) with a missing or non-finite time, "
                        "angle or velocity skipped")
    computed = [j for j, how in velocities.items() if how == "central difference"]
    if computed:
        notes.append(f"{' and '.join(computed)} velocity by central differences of the angle "
                     "on the sample grid")
    theta = wrap(theta_cont[k])
    return Imported(stamps_ns=stamps_all[k], theta=theta, theta_dot=rates["pendulum"][k],
                    phi=phi[k], phi_dot=rates["arm"][k], u=u_held[sel[k]], h=grid.h,
                    held=held, command_values=command_values, skipped=skipped,
                    missing_samples=missing, velocities=velocities, command_scale=K,
                    signs=signs, warnings=warnings, notes=notes)


# ------------------------------------------------------------------ the bag
def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_bag(path: Path, data: Imported, custom_data: Mapping[str, str]) -> dict[str, int]:
    """Write ``data`` as a contract bag (MCAP, CDR, Jazzy types) at ``path``; message counts.

    States are received at their stamps, each command :data:`RECEIVE_FRACTION`
    of a period after its state. On any failure (or interruption) the
    folder is removed: no partial bag is left.

    Raises
    ------
    LogImportError
        ``path`` exists already (a bag is never overwritten) or cannot be written.
    """
    from .bagfile import TYPESTORE, BagError, SegmentedBagWriter
    path = Path(path)
    if path.exists():
        raise LogImportError(f"--out {path} exists already; a bag is never overwritten")
    T = TYPESTORE.types
    js_type, cmd_type = "sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray"
    JointState, Header, Time = (T[js_type], T["std_msgs/msg/Header"],
                                T["builtin_interfaces/msg/Time"])
    Array, Layout, Dim = (T[cmd_type], T["std_msgs/msg/MultiArrayLayout"],
                          T["std_msgs/msg/MultiArrayDimension"])
    layout = Layout(dim=[Dim(label="u, sample_stamp_s", size=2, stride=2)], data_offset=0)
    delay_ns = int(round(RECEIVE_FRACTION * data.h * 1e9))
    empty = np.array([], dtype=np.float64)
    try:
        writer = SegmentedBagWriter(path, {topics.JOINT_STATES: js_type,
                                           topics.COMMAND: cmd_type},
                                    custom_data=dict(custom_data), segment_s=math.inf)
    except (BagError, OSError) as exc:
        raise LogImportError(f"--out {path}: {exc}") from None
    try:
        for k in range(data.stamps_ns.size):
            ns = int(data.stamps_ns[k])
            sec, nanosec = divmod(ns, 1_000_000_000)
            state = JointState(
                header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""),
                name=list(topics.JOINT_NAMES),
                position=np.array([data.phi[k], data.theta[k]], dtype=np.float64),
                velocity=np.array([data.phi_dot[k], data.theta_dot[k]], dtype=np.float64),
                effort=empty)
            writer.write(topics.JOINT_STATES, ns, TYPESTORE.serialize_cdr(state, js_type))
            cmd = Array(layout=layout, data=np.array([data.u[k], sec + nanosec * 1e-9],
                                                     dtype=np.float64))
            writer.write(topics.COMMAND, ns + delay_ns, TYPESTORE.serialize_cdr(cmd, cmd_type))
        writer.close()
    except BaseException as exc:
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(exc, OSError):
            raise LogImportError(f"--out {path}: cannot write: {exc.strerror or exc}") \
                from None
        raise
    return dict(writer.counts)


def check_out(out: Path) -> None:
    """Refuse a bag path that exists or whose folder does not (a mistyped folder)."""
    if out.exists():
        raise LogImportError(f"--out {out} exists already; a bag is never overwritten")
    if not out.parent.is_dir():
        raise LogImportError(f"--out {out}: no folder {out.parent}")


def import_log(source: Path | str, m: ImportMap, out: Path | str) -> dict[str, Any]:
    """Import the log ``source`` as ``m`` maps it into the bag ``out``; what was done.

    The bag's metadata (custom_data) records the source file, its SHA-256,
    its format and the map (``import_map``, the YAML ``--map`` reads).

    Returns
    -------
    dict
        ``bag``, ``states``, ``commands``, ``held_commands``, ``skipped_rows``
        (with ``skipped`` by reason), ``sample_period_s``, ``duration_s``,
        ``missing_samples``, ``velocities``, ``command_scale``,
        ``back_emf_viscous``, ``sign_check``, ``format``, ``source``,
        ``sha256``, ``map``, ``warnings``, ``notes``.

    Raises
    ------
    LogImportError
        Any problem with the log, the map or the bag (nothing is written).
    """
    source, out = Path(source), Path(out)
    check_out(out)
    wanted = [getattr(m, k) for k in COLUMN_KEYS if getattr(m, k) is not None]
    table = read_log(source, wanted, m.matrix)
    data = convert(table, m)
    text = map_yaml(m)
    sha = file_sha256(source)
    counts = write_bag(out, data, {
        "imported_by": "furuta bag import",
        "source_file": str(source.resolve()),
        "source_sha256": sha,
        "source_format": table.kind,
        "import_map": text,
    })
    duration = float(data.stamps_ns[-1] - data.stamps_ns[0]) * 1e-9
    return {
        "bag": str(out),
        "states": counts[topics.JOINT_STATES],
        "commands": counts[topics.COMMAND],
        "held_commands": data.held,
        "command_values": data.command_values,
        "skipped_rows": sum(data.skipped.values()),
        "skipped": data.skipped,
        "sample_period_s": data.h,
        "duration_s": duration,
        "missing_samples": data.missing_samples,
        "velocities": data.velocities,
        "command_scale": data.command_scale,
        "back_emf_viscous": back_emf_viscous(m),
        "sign_check": {k: v for k, v in asdict(data.signs).items() if k != "warnings"},
        "format": table.kind,
        "source": str(source),
        "sha256": sha,
        "map": map_settings(m),
        "warnings": data.warnings,
        "notes": data.notes,
    }
