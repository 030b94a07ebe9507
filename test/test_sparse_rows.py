"""Sparse rows as a bit mask and values (learn.sparse_rows), on SYNTHETIC arrays."""

import numpy as np
import pytest

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.sparse_rows import pack_rows, unpack_rows


@pytest.mark.parametrize('n_cols', [1, 7, 8, 9, 61])
def test_round_trip_is_exact(n_cols):
    rng = np.random.default_rng(n_cols)
    rows = np.where(rng.random((6, n_cols)) < 0.3, rng.random((6, n_cols)), 0.0)
    rows[2] = 0.0                                            # an empty row
    rows[0, 0] = 0.1                                         # not a float32
    mask, values = pack_rows(rows)
    assert mask.dtype == np.uint8 and mask.shape == (6, (n_cols + 7) // 8)
    assert values.dtype == np.float64                        # not float32-exact: kept as is
    back = unpack_rows(mask, values, n_cols).toarray()
    np.testing.assert_array_equal(back, rows)


def test_float32_rows_are_stored_as_float32():
    rows = np.array([[0.0, 0.25, 0.1], [0.3, 0.0, 0.0]], dtype=np.float32)
    mask, values = pack_rows(rows)
    assert values.dtype == np.float32
    np.testing.assert_array_equal(unpack_rows(mask, values, 3).toarray(),
                                  rows.astype(np.float64))


def test_inconsistent_arrays_are_refused():
    mask, values = pack_rows(np.array([[0.0, 1.0, 2.0]]))
    with pytest.raises(ModelError, match='2 entries are marked non-zero but 1 values'):
        unpack_rows(mask, values[:1], 3)
    with pytest.raises(ModelError, match='mask must be uint8 of shape'):
        unpack_rows(mask.astype(np.int64), values, 3)
    with pytest.raises(ModelError, match='mask must be uint8 of shape'):
        unpack_rows(mask, values, 20)
    with pytest.raises(ModelError, match='values must be a 1-D float array'):
        unpack_rows(mask, values.astype(np.int64), 3)


def test_packing_selected_columns_equals_packing_their_copy():
    rng = np.random.default_rng(3)
    rows = np.where(rng.random((5, 30)) < 0.4, rng.random((5, 30)), 0.0)
    rows[:, 4] = 2.0                                        # a constant non-zero column
    cols = np.array([0, 3, 5, 6, 17, 29])
    for got, want in zip(pack_rows(rows, cols), pack_rows(rows[:, cols]), strict=True):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match='increasing'):
        pack_rows(rows, cols[::-1])
