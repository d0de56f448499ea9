"""The sample-row schema: positions, window columns and the named views."""

from __future__ import annotations

import numpy as np

from evoctl import datafile, schema
from evoctl.record import rundir
from evoctl.runtime import window


def test_views_pick_the_named_columns():
    rows = np.arange(5 * schema.WINDOW_WIDTH, dtype=float).reshape(5, schema.WINDOW_WIDTH)
    by_name = {c: rows[:, i] for i, c in enumerate(schema.WINDOW_COLUMNS)}
    np.testing.assert_array_equal(schema.times(rows), by_name["t"])
    np.testing.assert_array_equal(
        schema.voltages(rows), np.column_stack([by_name["v_pitch"], by_name["v_yaw"]])
    )
    np.testing.assert_array_equal(
        schema.angles(rows), np.column_stack([by_name["pitch"], by_name["yaw"]])
    )
    np.testing.assert_array_equal(
        schema.references(rows), np.column_stack([by_name["pitch_ref"], by_name["yaw_ref"]])
    )
    assert np.shares_memory(schema.angles(rows), rows)  # views, not copies


def test_window_rows_are_taken_from_sample_rows_by_name():
    row = np.arange(len(schema.SAMPLE_COLUMNS), dtype=float)
    w = row[schema.WINDOW_FROM_SAMPLE]
    for i, name in enumerate(schema.WINDOW_COLUMNS):
        assert w[i] == row[schema.COLUMN_INDEX[name]]
    # a window row holds the columns of a data file, in the data file's order
    assert schema.WINDOW_COLUMNS == datafile.COLUMNS


def test_one_definition_shared_by_the_writer_and_the_window():
    assert rundir.SAMPLE_COLUMNS is schema.SAMPLE_COLUMNS
    assert rundir.COLUMN_INDEX is schema.COLUMN_INDEX
    assert window.WINDOW_COLUMNS is schema.WINDOW_COLUMNS
    assert schema.CONTROLLER_CODES[schema.CONTROLLER_FALLBACK] == "fallback"
    assert set(schema.FLOAT_COLUMNS).isdisjoint({"gains_version", "controller", "overrun"})
