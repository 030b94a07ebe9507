"""Sparse rows as counts, column steps and values (learn.sparse_rows), on SYNTHETIC arrays."""

import numpy as np
import pytest

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.sparse_rows import pack_rows, unpack_rows


def _naive_pack(rows):
    """Reference: each row's non-zero columns and values, one row at a time."""
    cols = [np.flatnonzero(r) for r in rows]
    return [c.tolist() for c in cols], [r[c].tolist() for r, c in zip(rows, cols, strict=True)]


@pytest.mark.parametrize('n_cols', [1, 7, 8, 9, 61])
def test_round_trip_is_exact_and_matches_a_per_row_reference(n_cols):
    rng = np.random.default_rng(n_cols)
    rows = np.where(rng.random((6, n_cols)) < 0.3, rng.random((6, n_cols)), 0.0)
    rows[2] = 0.0                                            # an empty row
    rows[0, 0] = 0.1                                         # not a float32
    counts, steps, values = pack_rows(rows)
    assert counts.dtype == np.int64 and steps.dtype == np.uint16
    assert values.dtype == np.float64                        # not float32-exact: kept as is
    back = unpack_rows(counts, steps, values, n_cols)
    np.testing.assert_array_equal(back.toarray(), rows)
    cols, vals = _naive_pack(rows)
    assert counts.tolist() == [len(c) for c in cols]
    assert back.indices.tolist() == sum(cols, []) and values.tolist() == sum(vals, [])


def test_float32_rows_are_stored_as_float32_and_wide_steps_as_uint32():
    rows = np.array([[0.0, 0.25, 0.1], [0.3, 0.0, 0.0]], dtype=np.float32)
    counts, steps, values = pack_rows(rows)
    assert values.dtype == np.float32
    np.testing.assert_array_equal(unpack_rows(counts, steps, values, 3).toarray(),
                                  rows.astype(np.float64))
    wide = np.zeros((2, 70_000))
    wide[0, [3, 69_999]] = 1.0
    wide[1, 68_000] = 2.0
    packed = pack_rows(wide)
    assert packed[1].dtype == np.uint32
    np.testing.assert_array_equal(unpack_rows(*packed, 70_000).toarray(), wide)


def test_packing_selected_columns_equals_packing_their_copy():
    rng = np.random.default_rng(3)
    rows = np.where(rng.random((5, 30)) < 0.4, rng.random((5, 30)), 0.0)
    rows[:, 4] = 2.0                                        # a constant non-zero column
    cols = np.array([0, 3, 5, 6, 17, 29])
    for got, want in zip(pack_rows(rows, cols), pack_rows(rows[:, cols]), strict=True):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match='increasing'):
        pack_rows(rows, cols[::-1])


def test_inconsistent_arrays_are_refused():
    counts, steps, values = pack_rows(np.array([[0.0, 1.0, 2.0], [3.0, 0.0, 0.0]]))
    with pytest.raises(ModelError, match='counts add up to 3 entries but 3 steps and 2'):
        unpack_rows(counts, steps, values[:2], 3)
    with pytest.raises(ModelError, match='counts must be non-negative integers'):
        unpack_rows(counts.astype(np.float64), steps, values, 3)
    with pytest.raises(ModelError, match='steps must be a 1-D unsigned array'):
        unpack_rows(counts, steps.astype(np.int64), values, 3)
    with pytest.raises(ModelError, match='values must be a 1-D float array'):
        unpack_rows(counts, steps, values.astype(np.int64), 3)
    with pytest.raises(ModelError, match='beyond the 2 columns'):
        unpack_rows(counts, steps, values, 2)
    repeated = steps.copy()
    repeated[1] = 0                                         # the same column twice in row 0
    with pytest.raises(ModelError, match='columns must increase within a row'):
        unpack_rows(counts, repeated, values, 3)
