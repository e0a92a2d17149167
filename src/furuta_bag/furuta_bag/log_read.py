"""Reading a rig's log for ``furuta bag import``: CSV, MATLAB .mat v5 (and v4) or v7.3.

:class:`Table` (the columns a map names, as float arrays), :func:`is_mat_file`,
:func:`read_log` (either kind, by the file's header), the CSV reader
(:func:`read_csv`, :func:`sniff_delimiter`, :data:`DELIMITERS`, :data:`MISSING`)
and the MATLAB reader (:func:`read_mat`, scipy for v5, h5py for v7.3).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from .log_map import LogImportError

#: Words that mean "no value" in a CSV field (besides an empty field), lower case.
MISSING = ("nan", "na", "n/a", "null", "none", "-")


@dataclass(frozen=True)
class Table:
    """The columns of a log that a map names, as float arrays of one length.

    ``lines`` holds each row's line number in a CSV file (None for .mat).
    """

    kind: str
    columns: dict[str, np.ndarray]
    rows: int
    lines: Optional[np.ndarray] = None
    notes: tuple[str, ...] = ()

    def row(self, i: int) -> str:
        """How the error messages name row ``i`` (0-based)."""
        if self.lines is not None:
            return f"line {int(self.lines[i])}"
        return f"sample {i + 1} of {self.rows}"


_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def is_mat_file(path: Path) -> bool:
    """Whether ``path`` is a MATLAB file (by its header, or a .mat name)."""
    try:
        with path.open("rb") as stream:
            head = stream.read(520)
    except OSError as exc:
        raise LogImportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return (path.suffix.lower() == ".mat" or head.startswith(b"MATLAB")
            or head.startswith(_HDF5_MAGIC) or head[512:520] == _HDF5_MAGIC)


def read_log(path: Path | str, wanted: Sequence[str], matrix: Optional[str] = None) -> Table:
    """The ``wanted`` columns of the CSV or .mat log at ``path``.

    Raises
    ------
    LogImportError
        The file is missing or unreadable, or lacks a wanted column.
    """
    path = Path(path)
    if not path.is_file():
        raise LogImportError(f"{path}: no such file")
    wanted = list(dict.fromkeys(wanted))
    if is_mat_file(path):
        return read_mat(path, wanted, matrix)
    if matrix is not None:
        raise LogImportError(f"--matrix {matrix}: {path} is a text (CSV) log, not a .mat file")
    return read_csv(path, wanted)


# ----------------------------------------------------------------------- CSV
#: Candidate delimiters, in the order tried (None: runs of whitespace).
DELIMITERS: tuple[Optional[str], ...] = ("\t", ";", ",", None)


def _split(lines: Sequence[str], delimiter: Optional[str]) -> list[list[str]]:
    if delimiter is None:
        return [line.split() for line in lines]
    return [[f.strip() for f in row] for row in csv.reader(lines, delimiter=delimiter)]


def sniff_delimiter(lines: Sequence[str]) -> Optional[str]:
    """The first of :data:`DELIMITERS` that splits every line into two fields or more."""
    for delimiter in DELIMITERS:
        if all(len(row) >= 2 for row in _split(lines, delimiter)):
            return delimiter
    raise LogImportError("cannot tell the delimiter: no comma, semicolon, tab or space "
                         "splits every line into columns")


def _to_float(text: str, decimal_comma: bool) -> float:
    if not text or text.lower() in MISSING:
        return math.nan
    if decimal_comma:
        text = text.replace(",", ".")
    return float(text)


def _is_number(text: str) -> bool:
    try:
        _to_float(text, True)
    except ValueError:
        return False
    return True


def read_csv(path: Path, wanted: Sequence[str]) -> Table:
    """The ``wanted`` columns of a text log: any delimiter, '#' comments, a header or none.

    A column is a header name, or a 0-based column number when it is all
    digits. An empty field (or NaN, NA, null) is NaN; a field cut off at the
    end of a row is empty. With a semicolon, tab or space delimiter a decimal
    comma is read as a point.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogImportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if "\0" in text:
        raise LogImportError(f"{path}: not a text log (binary data); CSV or .mat expected")
    numbered = [(i, line) for i, line in enumerate(text.splitlines(), 1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise LogImportError(f"{path}: no data (only empty or '#' comment lines)")
    try:
        delimiter = sniff_delimiter([line for _, line in numbered[:50]])
    except LogImportError as exc:
        raise LogImportError(f"{path}: {exc}") from None
    rows = _split([line for _, line in numbered], delimiter)
    header = rows[0] if any(f and not _is_number(f) for f in rows[0]) else None
    data = rows[1:] if header is not None else rows
    lines = np.array([i for i, _ in numbered[1 if header is not None else 0:]], dtype=int)
    if not data:
        raise LogImportError(f"{path}: a header line and no data")
    index = {col: _csv_index(col, header, path) for col in wanted}
    decimal_comma = delimiter != ","
    columns: dict[str, np.ndarray] = {}
    for col, i in index.items():
        values = np.empty(len(data))
        for r, fields_ in enumerate(data):
            field_ = fields_[i] if i < len(fields_) else ""
            try:
                values[r] = _to_float(field_, decimal_comma)
            except ValueError:
                raise LogImportError(f"{path} line {lines[r]}, column {col}: {field_!r} is "
                                     "not a number") from None
        columns[col] = values
    name = {"\t": "tab", ";": "semicolon", ",": "comma", None: "whitespace"}[delimiter]
    return Table(kind=f"CSV ({name}-delimited)", columns=columns, rows=len(data), lines=lines)


def _csv_index(col: str, header: Optional[list[str]], path: Path) -> int:
    if col.isdigit():
        return int(col)
    if header is None:
        raise LogImportError(f"{path} has no header line: name its columns by number "
                             f"(0-based), not {col!r}")
    names = [h.strip().strip('"') for h in header]
    if names.count(col) > 1:
        raise LogImportError(f"{path}: column name {col!r} appears {names.count(col)} times; "
                             "name it by number (0-based)")
    if col not in names:
        raise LogImportError(f"{path}: no column {col!r} (columns: {', '.join(names)})")
    return names.index(col)


# ---------------------------------------------------------------------- .mat
#: MATLAB classes of numeric arrays (v7.3 stores the class as an attribute).
_MATLAB_NUMERIC = ("double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                   "int64", "uint64", "logical")


def read_mat(path: Path, wanted: Sequence[str], matrix: Optional[str]) -> Table:
    """The ``wanted`` signals of a MATLAB file: v5 (and v4) with scipy, v7.3 (HDF5) with h5py.

    A column is a variable (a vector; ``s.f`` for field f of struct s),
    ``NAME:K`` for column K (0-based) of the matrix NAME, or a number K for
    column K of ``matrix`` (default: the file's only matrix). A matrix has a
    row per sample; one with fewer rows than columns is taken as a row per
    signal.
    """
    from scipy.io.matlab import matfile_version
    try:
        version = matfile_version(str(path))
    except Exception:
        version = None
    with open(path, "rb") as stream:
        head = stream.read(520)
    hdf5 = head.startswith(_HDF5_MAGIC) or head[512:520] == _HDF5_MAGIC
    if version == (2, 0) or (version is None and hdf5):
        lookup, names, kind = _hdf5_variables(path)
    elif version is not None:
        lookup, names, kind = _v5_variables(path, version)
    else:
        raise LogImportError(f"{path}: not a MATLAB .mat file (nor a text log)")
    notes: list[str] = []
    columns = {col: _mat_signal(col, lookup, names, matrix, path, notes) for col in wanted}
    lengths = {col: v.size for col, v in columns.items()}
    if len(set(lengths.values())) > 1:
        raise LogImportError(f"{path}: the signals have different lengths ("
                             + ", ".join(f"{c} {n}" for c, n in lengths.items()) + ")")
    rows = next(iter(lengths.values()))
    return Table(kind=kind, columns=columns, rows=rows, notes=tuple(dict.fromkeys(notes)))


Lookup = Callable[[str], Any]


def _v5_variables(path: Path, version: tuple[int, int]) -> tuple[Lookup, list[str], str]:
    from scipy.io import loadmat
    try:
        variables = loadmat(str(path), simplify_cells=True)
    except Exception as exc:
        raise LogImportError(f"{path}: unreadable MATLAB file ({' '.join(str(exc).split())})") \
            from None
    variables = {k: v for k, v in variables.items() if not k.startswith("__")}

    def lookup(name: str) -> Any:
        value: Any = variables
        for part in name.split("."):
            if not isinstance(value, dict) or part not in value:
                raise KeyError(name)
            value = value[part]
        return value
    return lookup, sorted(variables), f"MATLAB v{4 if version[0] == 0 else 5}"


def _hdf5_variables(path: Path) -> tuple[Lookup, list[str], str]:
    import h5py
    try:
        with h5py.File(path, "r") as f:
            names = sorted(k for k in f.keys() if not k.startswith("#"))
    except OSError as exc:
        raise LogImportError(f"{path}: unreadable MATLAB v7.3 (HDF5) file "
                             f"({' '.join(str(exc).split())})") from None

    def lookup(name: str) -> Any:
        with h5py.File(path, "r") as f:
            node: Any = f
            for part in name.split("."):
                if not isinstance(node, h5py.Group) or part not in node:
                    raise KeyError(name)
                node = node[part]
            if not isinstance(node, h5py.Dataset):
                raise KeyError(name)
            kind = node.attrs.get("MATLAB_class")
            kind = kind.decode() if isinstance(kind, bytes) else kind
            if kind is not None and str(kind) not in _MATLAB_NUMERIC:
                raise LogImportError(f"{path}: {name} is a MATLAB {kind}, not numbers")
            if node.attrs.get("MATLAB_empty"):
                return np.zeros((0, 0))
            value = node[()]
            # MATLAB writes column-major arrays: HDF5 sees them transposed.
            return np.asarray(value).T if kind is not None else np.asarray(value)
    return lookup, names, "MATLAB v7.3 (HDF5)"


def _mat_signal(col: str, lookup: Lookup, names: list[str], matrix: Optional[str],
                path: Path, notes: list[str]) -> np.ndarray:
    """One signal of a .mat file as a float vector (see :func:`read_mat`)."""
    index: Optional[int] = None
    name = col
    if ":" in col and col.rsplit(":", 1)[1].isdigit():
        name, k = col.rsplit(":", 1)
        index = int(k)
    elif col.isdigit():
        index = int(col)
        name = matrix if matrix is not None else _only_matrix(lookup, names, path, col)
    try:
        value = lookup(name)
    except KeyError:
        raise LogImportError(f"{path}: no variable {name!r} (variables: "
                             f"{', '.join(names) or 'none'})") from None
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise LogImportError(f"{path}: {name} is not numbers") from None
    if array.ndim > 2 or array.size == 0 or array.ndim == 0:
        shape = " x ".join(map(str, array.shape)) or "a scalar"
        raise LogImportError(f"{path}: {name} is {shape}, not a signal")
    if array.ndim == 1:
        array = array[:, None]
    if array.shape[0] < array.shape[1] and (index is not None or array.shape[0] == 1):
        if array.shape[0] > 1:
            notes.append(f"{name} is {array.shape[0]} x {array.shape[1]}: taken as one "
                         "signal per row")
        array = array.T
    if index is None:
        if array.shape[1] != 1:
            raise LogImportError(f"{path}: {name} is a {array.shape[0]} x {array.shape[1]} "
                                 f"matrix: name one column, {name}:K (0-based)")
        return array[:, 0].copy()
    if index >= array.shape[1]:
        raise LogImportError(f"{path}: {name} has {array.shape[1]} columns; no column {index} "
                             "(0-based)")
    return array[:, index].copy()


def _only_matrix(lookup: Lookup, names: list[str], path: Path, col: str) -> str:
    matrices = []
    for name in names:
        try:
            shape = np.shape(lookup(name))
        except (KeyError, LogImportError):
            continue
        if len(shape) == 2 and min(shape) > 1:
            matrices.append(name)
    if len(matrices) != 1:
        raise LogImportError(f"{path}: column {col} of which matrix? give --matrix NAME or "
                             f"NAME:{col} (variables: {', '.join(names) or 'none'})")
    return matrices[0]
