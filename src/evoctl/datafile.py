"""Data files: sampled voltages and angles as csv (with a header) or MATLAB .mat.

Columns (csv) or variables (mat), by name: ``t`` (s), ``v_pitch``, ``v_yaw`` (V, motor voltages),
``pitch``, ``yaw`` (rad), and optionally ``pitch_ref``, ``yaw_ref`` (rad). Other columns are
ignored. :func:`read_data` checks everything a consumer relies on and raises
:class:`~evoctl.errors.DataFileError` naming the file, the column and the row of the first problem:
a missing column, a value that is not a number, NaN or infinity, a time that does not increase, an
absurd magnitude (:data:`LIMITS`). :func:`write_data` writes atomically: a temporary file in the
target directory, renamed when complete, so a failed write leaves no partial file.

Csv files: comma-separated, one header line of column names (blanks around names and values are
allowed, a UTF-8 byte-order mark too), lines starting with ``#`` and blank lines are skipped. Rows
are counted from 1 at the first data row; messages give the file's line number as well. Mat files:
each variable a real numeric vector (1-D, n x 1 or 1 x n), all of one length; MATLAB v7.3 (HDF5)
files are not supported.

References
----------
docs/file-formats.md, "Data files".
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from evoctl._atomic import atomic_path
from evoctl.errors import ConfigError, DataFileError

FloatArray = npt.NDArray[np.float64]

COLUMNS = ("t", "v_pitch", "v_yaw", "pitch", "yaw", "pitch_ref", "yaw_ref")
"""Every column a data file may hold, in the order they are written."""
DATA_COLUMNS = ("t", "v_pitch", "v_yaw", "pitch", "yaw")
"""The columns of a complete record of a run (the default of ``read_data(required=...)``)."""
INPUT_COLUMNS = ("t", "v_pitch", "v_yaw")
"""The columns of a voltage sequence to replay."""
UNITS = {
    "t": "s",
    "v_pitch": "V",
    "v_yaw": "V",
    "pitch": "rad",
    "yaw": "rad",
    "pitch_ref": "rad",
    "yaw_ref": "rad",
}
"""Unit of each column."""
LIMITS = {
    "v_pitch": 1000.0,
    "v_yaw": 1000.0,
    "pitch": 1000.0,
    "yaw": 1000.0,
    "pitch_ref": 1000.0,
    "yaw_ref": 1000.0,
}
"""Largest believable magnitude of a column (V or rad); a value beyond it marks a broken file."""
SUFFIXES = (".csv", ".mat")
"""File name suffixes that select the format."""


@dataclass(frozen=True, eq=False)
class DataTable:
    """Sampled signals of one data file: read-only 1-D float64 arrays of one length.

    ``t`` is always present and strictly increasing; the other columns are None when the file
    does not have them. Construction validates like :func:`read_data` (a DataFileError names
    ``source``, the column and the row).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    v_pitch, v_yaw : ndarray, shape (n,), or None
        Motor voltages (V).
    pitch, yaw : ndarray, shape (n,), or None
        Angles (rad).
    pitch_ref, yaw_ref : ndarray, shape (n,), or None
        Reference angles (rad).
    source : str
        Where the data came from, for messages (a file name, or ``<memory>``).
    """

    t: FloatArray
    v_pitch: FloatArray | None = None
    v_yaw: FloatArray | None = None
    pitch: FloatArray | None = None
    yaw: FloatArray | None = None
    pitch_ref: FloatArray | None = None
    yaw_ref: FloatArray | None = None
    source: str = "<memory>"

    def __post_init__(self) -> None:
        arrays = {name: getattr(self, name) for name in COLUMNS if getattr(self, name) is not None}
        checked = _validate(arrays, self.source, _plain_row)
        for name, arr in checked.items():
            object.__setattr__(self, name, arr)

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the columns present, in :data:`COLUMNS` order."""
        return tuple(name for name in COLUMNS if getattr(self, name) is not None)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    def column(self, name: str) -> FloatArray:
        """Return column ``name``, raising DataFileError if the table lacks it."""
        if name not in COLUMNS:
            raise ConfigError(f"unknown data column {name!r}; allowed: {list(COLUMNS)}")
        arr: FloatArray | None = getattr(self, name)
        if arr is None:
            raise DataFileError(
                f"{self.source}: missing column {name!r}; the file has {list(self.columns)}"
            )
        return arr

    def as_dict(self) -> dict[str, FloatArray]:
        """Columns present, by name, in :data:`COLUMNS` order."""
        return {name: self.column(name) for name in self.columns}


def _plain_row(i: int) -> str:
    return f"row {i + 1}"


def _validate(
    arrays: Mapping[str, object], source: str, row: Callable[[int], str]
) -> dict[str, FloatArray]:
    """Check the columns of one table; return them as read-only float64 copies."""
    if "t" not in arrays:
        raise DataFileError(f"{source}: missing column 't'; required: 't' (s)")
    out: dict[str, FloatArray] = {}
    n = -1
    for name in COLUMNS:
        if name not in arrays:
            continue
        try:
            arr = np.array(arrays[name], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DataFileError(f"{source}: column {name!r} is not numeric ({exc})") from None
        if arr.ndim != 1:
            raise DataFileError(f"{source}: column {name!r} must be 1-D, got shape {arr.shape}")
        if n < 0:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            raise DataFileError(
                f"{source}: column {name!r} has {arr.shape[0]} values, column 't' has {n}"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataFileError(
                f"{source}: column {name!r}, {row(i)}: value {float(arr[i])!r} "
                "is not a finite number"
            )
        limit = LIMITS.get(name)
        if limit is not None:
            over = np.abs(arr) > limit
            if over.any():
                i = int(np.argmax(over))
                raise DataFileError(
                    f"{source}: column {name!r}, {row(i)}: |{float(arr[i])!r}| {UNITS[name]} "
                    f"exceeds the plausible limit {limit:g} {UNITS[name]}"
                )
        arr.flags.writeable = False
        out[name] = arr
    if n < 1:
        raise DataFileError(f"{source}: no data rows")
    steps = np.diff(out["t"])
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0)) + 1
        t = out["t"]
        raise DataFileError(
            f"{source}: column 't', {row(i)}: time {float(t[i])!r} s does not increase "
            f"(previous {float(t[i - 1])!r} s)"
        )
    return out


def _check_required(required: Iterable[str]) -> tuple[str, ...]:
    names = tuple(required)
    unknown = [name for name in names if name not in COLUMNS]
    if unknown:
        raise ConfigError(f"unknown data column(s) {unknown}; allowed: {list(COLUMNS)}")
    return ("t", *(name for name in names if name != "t"))


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise DataFileError(
            f"{path}: unknown data file type {path.suffix!r}; allowed: {list(SUFFIXES)}"
        )
    return suffix


def read_data(path: str | os.PathLike[str], required: Iterable[str] = DATA_COLUMNS) -> DataTable:
    """Read and validate a data file (csv or mat, chosen by the suffix).

    Parameters
    ----------
    path : str or path-like
        A ``.csv`` or ``.mat`` file.
    required : iterable of str
        Columns that must be present (``t`` always is); the optional columns of :data:`COLUMNS`
        are read when present. Default :data:`DATA_COLUMNS`; a voltage sequence needs
        :data:`INPUT_COLUMNS`.

    Returns
    -------
    DataTable

    Raises
    ------
    DataFileError
        If the file cannot be read, a required column is missing, or a value is not a finite
        number, a time does not increase, or a magnitude exceeds :data:`LIMITS`; the message names
        the file, the column and the row.
    ConfigError
        If ``required`` names an unknown column.
    """
    need = _check_required(required)
    p = Path(path)
    suffix = _suffix(p)
    if not p.is_file():
        raise DataFileError(f"{p}: no such data file")
    if suffix == ".csv":
        arrays, row = _read_csv(p)
    else:
        arrays, row = _read_mat(p), _plain_row
    missing = [name for name in need if name not in arrays]
    if missing:
        raise DataFileError(
            f"{p}: missing column(s) {missing}; required: {list(need)}, "
            f"the file has {sorted(arrays)}"
        )
    checked = _validate(arrays, str(p), row)
    return DataTable(**checked, source=str(p))


def _read_csv(path: Path) -> tuple[dict[str, object], Callable[[int], str]]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header: list[str] | None = None
            header_line = 0
            columns: dict[str, list[float]] = {}
            index: dict[str, int] = {}
            lines: list[int] = []
            for cells in reader:
                if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
                    continue
                if header is None:
                    header = [c.strip() for c in cells]
                    header_line = reader.line_num
                    seen: set[str] = set()
                    for j, name in enumerate(header):
                        if name in seen:
                            raise DataFileError(
                                f"{path}: line {header_line}: column {name!r} appears twice"
                            )
                        seen.add(name)
                        if name in COLUMNS:
                            index[name] = j
                            columns[name] = []
                    if not index and len(header) == 1 and (";" in header[0] or "\t" in header[0]):
                        raise DataFileError(
                            f"{path}: line {header_line}: the header {header[0]!r} is not "
                            "comma-separated"
                        )
                    continue
                line = reader.line_num
                if len(cells) != len(header):
                    raise DataFileError(
                        f"{path}: row {len(lines) + 1} (line {line}) has {len(cells)} fields, "
                        f"the header has {len(header)}"
                    )
                for name, j in index.items():
                    text = cells[j].strip()
                    try:
                        value = float(text)
                    except ValueError:
                        raise DataFileError(
                            f"{path}: column {name!r}, row {len(lines) + 1} (line {line}): "
                            f"{text!r} is not a number"
                        ) from None
                    columns[name].append(value)
                lines.append(line)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataFileError(f"{path}: cannot read the csv file ({exc})") from None
    if header is None:
        raise DataFileError(f"{path}: empty file, expected a header line such as {list(COLUMNS)}")

    def row(i: int) -> str:
        return f"row {i + 1} (line {lines[i]})" if i < len(lines) else f"row {i + 1}"

    return dict(columns), row


def _read_mat(path: Path) -> dict[str, object]:
    import scipy.io  # here: a run imports this module (replayed plants) but reads no .mat file

    try:
        contents = scipy.io.loadmat(str(path), squeeze_me=False)
    except NotImplementedError:
        raise DataFileError(
            f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with -v7"
        ) from None
    except Exception as exc:  # loadmat fails on corrupt input with many exception types
        raise DataFileError(f"{path}: cannot read the mat file ({exc!r})") from None
    arrays: dict[str, object] = {}
    for name in COLUMNS:
        if name not in contents:
            continue
        value = np.asarray(contents[name])
        if value.dtype.kind not in "iuf":
            raise DataFileError(
                f"{path}: variable {name!r} must be real numbers, got MATLAB type {value.dtype}"
            )
        if value.ndim > 2 or (value.ndim == 2 and min(value.shape) > 1):
            raise DataFileError(f"{path}: variable {name!r} must be a vector, got {value.shape}")
        arrays[name] = value.ravel()
    return arrays


def write_data(path: str | os.PathLike[str], data: DataTable) -> None:
    """Write ``data`` as csv or mat (by the suffix of ``path``), atomically.

    Parameters
    ----------
    path : str or path-like
        Target ``.csv`` or ``.mat`` file; its directory must exist. An existing file is replaced.
    data : DataTable
        The columns present are written in :data:`COLUMNS` order; csv values in Python's shortest
        round-trip form (reading the file back gives the same floats), mat variables as n x 1
        column vectors.

    Raises
    ------
    DataFileError
        For an unknown suffix, a missing directory, or a failed write (no file is left behind).
    """
    p = Path(path)
    suffix = _suffix(p)
    if not isinstance(data, DataTable):
        raise ConfigError(f"data must be a DataTable, got {type(data).__name__}")
    directory = p.parent if str(p.parent) else Path(".")
    if not directory.is_dir():
        raise DataFileError(f"{p}: directory {str(directory)!r} does not exist")
    columns = data.as_dict()
    try:
        with atomic_path(p) as tmp:
            if suffix == ".csv":
                with open(tmp, "w", newline="", encoding="utf-8") as fh:
                    fh.write(",".join(columns) + "\n")
                    rows = zip(*(arr.tolist() for arr in columns.values()), strict=True)
                    fh.writelines(",".join(map(repr, r)) + "\n" for r in rows)
            else:
                import scipy.io

                scipy.io.savemat(
                    str(tmp), {k: v.reshape(-1, 1) for k, v in columns.items()}, do_compression=True
                )
    except OSError as exc:
        raise DataFileError(f"{p}: cannot write the data file ({exc})") from None


__all__ = [
    "COLUMNS",
    "DATA_COLUMNS",
    "INPUT_COLUMNS",
    "LIMITS",
    "SUFFIXES",
    "UNITS",
    "DataTable",
    "read_data",
    "write_data",
]
