"""The sample row: its columns, their positions, and named views on window snapshots.

One row per control sample is filled by the control loop, written to ``samples.arrows`` by the
run-directory writer and, reduced to :data:`WINDOW_COLUMNS`, pushed into the learner's shared
window. Every module that reads a column by position takes the position from here
(:data:`COLUMN_INDEX` by name, or the constants ``COL_*`` and :data:`N_COLUMNS`).

Sample columns (:data:`SAMPLE_COLUMNS`): ``t`` (s, from the first release), ``v_pitch``,
``v_yaw`` (V, the voltages written), ``pitch``, ``yaw`` (rad, measured), ``pitch_ref``,
``yaw_ref`` (rad), ``tau_p``, ``tau_y`` (N m, disturbance torques applied), ``gains_version``
(identifier of the gain set in use), ``controller`` (:data:`CONTROLLER_PID` or
:data:`CONTROLLER_FALLBACK`), ``overrun`` (cycles missed just before this sample). In the loop
the row is float64 throughout; the writer stores the last three as integers and a name.

Window columns (:data:`WINDOW_COLUMNS`): the first seven, the columns of a data file
(docs/file-formats.md) plus the references. The views :func:`times`, :func:`voltages`,
:func:`angles` and :func:`references` return slices (no copies) of a window array of shape
``(n, len(WINDOW_COLUMNS))``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ANGLES",
    "COLUMN_INDEX",
    "COL_CONTROLLER",
    "COL_GAINS_VERSION",
    "COL_OVERRUN",
    "COL_PITCH",
    "COL_PITCH_REF",
    "COL_T",
    "COL_TAU_P",
    "COL_TAU_Y",
    "COL_V_PITCH",
    "COL_V_YAW",
    "COL_YAW",
    "COL_YAW_REF",
    "CONTROLLER_CODES",
    "CONTROLLER_FALLBACK",
    "CONTROLLER_PID",
    "FLOAT_COLUMNS",
    "N_COLUMNS",
    "REFERENCES",
    "SAMPLE_COLUMNS",
    "TIME",
    "VOLTAGES",
    "WINDOW_COLUMNS",
    "WINDOW_FROM_SAMPLE",
    "WINDOW_INDEX",
    "WINDOW_WIDTH",
    "angles",
    "references",
    "times",
    "voltages",
]

SAMPLE_COLUMNS = (
    "t",
    "v_pitch",
    "v_yaw",
    "pitch",
    "yaw",
    "pitch_ref",
    "yaw_ref",
    "tau_p",
    "tau_y",
    "gains_version",
    "controller",
    "overrun",
)
"""Columns of a sample row, in order."""

COLUMN_INDEX = {name: i for i, name in enumerate(SAMPLE_COLUMNS)}
"""Position of each column in a sample row."""

# The positions as constants, for code that fills or reads a row in its hot path (numba
# kernels among it, which take module-level integers as compile-time constants).
COL_T = COLUMN_INDEX["t"]
COL_V_PITCH = COLUMN_INDEX["v_pitch"]
COL_V_YAW = COLUMN_INDEX["v_yaw"]
COL_PITCH = COLUMN_INDEX["pitch"]
COL_YAW = COLUMN_INDEX["yaw"]
COL_PITCH_REF = COLUMN_INDEX["pitch_ref"]
COL_YAW_REF = COLUMN_INDEX["yaw_ref"]
COL_TAU_P = COLUMN_INDEX["tau_p"]
COL_TAU_Y = COLUMN_INDEX["tau_y"]
COL_GAINS_VERSION = COLUMN_INDEX["gains_version"]
COL_CONTROLLER = COLUMN_INDEX["controller"]
COL_OVERRUN = COLUMN_INDEX["overrun"]
N_COLUMNS = len(SAMPLE_COLUMNS)
"""Length of a sample row (12)."""

FLOAT_COLUMNS = SAMPLE_COLUMNS[: COLUMN_INDEX["gains_version"]]
"""The columns stored as float64 in the sample log (the rest are integers and a name)."""

CONTROLLER_PID = 0
"""``controller`` code of the evolved PID."""
CONTROLLER_FALLBACK = 1
"""``controller`` code of the fallback controller (LQR+I)."""
CONTROLLER_CODES = ("pid", "fallback")
"""Names of the ``controller`` codes, by code."""

WINDOW_COLUMNS = SAMPLE_COLUMNS[: COLUMN_INDEX["tau_p"]]
"""Columns of a window row, in order: ``t, v_pitch, v_yaw, pitch, yaw, pitch_ref, yaw_ref``."""

WINDOW_INDEX = {name: i for i, name in enumerate(WINDOW_COLUMNS)}
"""Position of each column in a window row."""

WINDOW_WIDTH = len(WINDOW_COLUMNS)
"""Number of columns of a window row (7)."""

WINDOW_FROM_SAMPLE = np.array([COLUMN_INDEX[c] for c in WINDOW_COLUMNS])
"""Positions in a sample row of the window columns: ``row[WINDOW_FROM_SAMPLE]`` is a window row."""

TIME = WINDOW_INDEX["t"]
"""Position of ``t`` in a window row."""
VOLTAGES = slice(WINDOW_INDEX["v_pitch"], WINDOW_INDEX["v_yaw"] + 1)
"""Positions of ``v_pitch, v_yaw`` in a window row."""
ANGLES = slice(WINDOW_INDEX["pitch"], WINDOW_INDEX["yaw"] + 1)
"""Positions of ``pitch, yaw`` in a window row."""
REFERENCES = slice(WINDOW_INDEX["pitch_ref"], WINDOW_INDEX["yaw_ref"] + 1)
"""Positions of ``pitch_ref, yaw_ref`` in a window row."""


def times(window: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the sample times of window rows, shape (n,) (s); a view."""
    return window[:, TIME]


def voltages(window: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the voltages ``[v_pitch, v_yaw]`` of window rows, shape (n, 2) (V); a view."""
    return window[:, VOLTAGES]


def angles(window: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the measured angles ``[pitch, yaw]`` of window rows, shape (n, 2) (rad); a view."""
    return window[:, ANGLES]


def references(window: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the references ``[pitch_ref, yaw_ref]`` of window rows, shape (n, 2) (rad); a view."""
    return window[:, REFERENCES]
