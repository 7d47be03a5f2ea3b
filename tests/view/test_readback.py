"""The read-back layer decodes Rerun's list columns through their offsets and child arrays
(no ``pyarrow.compute``): slices of a column must come back as the rows they hold, and a row
with other than one instance must be refused, as ``value_lengths()``/``flatten()`` did."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from freefloat.validation.view.rerun.readback import _one_per_row


def _points(n: int, width: int) -> tuple[np.ndarray, pa.ListArray]:
    """n rows of one float32 fixed-size list each, as Rerun stores Translation3D."""
    values = np.arange(n * width, dtype=np.float32)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(values), width)
    return values.reshape(n, width), pa.ListArray.from_arrays(
        pa.array(np.arange(n + 1, dtype=np.int32)), inner)


@pytest.mark.parametrize(("start", "length"), [(0, 10), (2, 5), (7, 3), (9, 1)])
def test_a_sliced_column_gives_its_own_rows(start, length):
    rows, col = _points(10, 3)
    got = _one_per_row(col.slice(start, length), 3)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, rows[start:start + length])


def test_a_sliced_child_is_honoured_too():
    # the list's child itself a slice (offset 1 into the fixed-size lists)
    rows, col = _points(10, 3)
    inner = col.values.slice(1, 9)
    col2 = pa.ListArray.from_arrays(pa.array(np.arange(10, dtype=np.int32)), inner)
    np.testing.assert_array_equal(_one_per_row(col2.slice(3, 4), 3), rows[4:8])


def test_scalars_come_back_flat():
    col = pa.ListArray.from_arrays(pa.array(np.arange(6, dtype=np.int32)),
                                   pa.array(np.arange(5.0)))
    got = _one_per_row(col.slice(1, 3), 1)
    assert got.shape == (3,)
    np.testing.assert_array_equal(got, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("offsets", [[0, 1, 3], [0, 0, 1]])
def test_a_row_without_exactly_one_instance_is_refused(offsets):
    col = pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()),
                                   pa.array(np.arange(float(offsets[-1]))))
    with pytest.raises(ValueError, match="one instance per row"):
        _one_per_row(col, 1)
