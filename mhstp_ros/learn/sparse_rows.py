"""Sparse rows as plain arrays: per-row counts, column steps and the non-zero values.

A model file may hold a fitted reducer as the training rows its map is a combination of
(:mod:`mhstp_ros.learn.reduction`): MH-STP rows are mostly zeros (a row touches a few
thousand of tens of thousands of cells, mostly in runs of neighbouring cells), so the rows
are written as

* ``counts``: (n_rows,) int64, the non-zero entries of each row;
* ``steps``: (nnz,) uint16 (uint32 when a step does not fit), the column of each non-zero
  entry as the step from the previous one of its row (the first of a row: its column).
  Neighbouring cells give steps of 1, which compress well, and decoding is one cumulative
  sum (cheaper on load than unpacking a bit mask);
* ``values``: (nnz,) the non-zero values in row-major order, float32 when every value is
  exactly a float32 (features are computed in float32), else float64: never rounded.

Both directions are exact.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from mhstp_ros.errors import ModelError

__all__ = ['pack_rows', 'unpack_rows']


def _values_dtype(values: np.ndarray) -> type:
    """float32 when it holds ``values`` exactly (and they are finite), else float64."""
    as32 = values.astype(np.float32)
    return np.float32 if np.array_equal(as32.astype(np.float64), values) else np.float64


def pack_rows(rows: np.ndarray, columns: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(counts, steps, values)`` of a dense (n_rows, n_cols) array (module docstring).

    ``columns``: increasing column indices; pack ``rows[:, columns]`` without copying it.
    """
    rows = np.asarray(rows)
    if rows.ndim != 2:
        raise ValueError(f'rows must be 2-D, got shape {rows.shape}')
    nonzero = rows != 0
    if columns is not None:
        columns = np.asarray(columns)
        if columns.size > 1 and not np.all(np.diff(columns) > 0):
            raise ValueError('columns must be increasing')
        keep = np.zeros(rows.shape[1], dtype=bool)
        keep[columns] = True
        nonzero &= keep                          # row-major order of rows[:, columns] kept
        values = rows[nonzero]
        nonzero = nonzero[:, columns]
    else:
        values = rows[nonzero]
    values = values.astype(np.float64, copy=False)
    counts = nonzero.sum(axis=1, dtype=np.int64)
    cols = np.nonzero(nonzero)[1].astype(np.int64)
    steps = np.diff(cols, prepend=0)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])[counts > 0]
    steps[first] = cols[first]
    wide = steps.size and int(steps.max()) > np.iinfo(np.uint16).max
    return (counts, steps.astype(np.uint32 if wide else np.uint16),
            values.astype(_values_dtype(values)))


def unpack_rows(counts: np.ndarray, steps: np.ndarray, values: np.ndarray, n_cols: int,
                what: str = 'sparse rows') -> scipy.sparse.csr_matrix:
    """The (n_rows, n_cols) float64 CSR matrix of :func:`pack_rows` output.

    Raises:
        ModelError: arrays of the wrong shape or dtype, counts that do not add up to the
            stored entries, or columns outside ``n_cols`` or not increasing within a row
            (``what`` names the arrays).
    """
    counts, steps, values = (np.asarray(a) for a in (counts, steps, values))
    n_cols = int(n_cols)
    if counts.ndim != 1 or counts.dtype.kind not in 'iu' or (counts < 0).any():
        raise ModelError(f'{what}: counts must be non-negative integers (n_rows,), got '
                         f'{counts.dtype} {counts.shape}')
    if steps.ndim != 1 or steps.dtype.kind != 'u':
        raise ModelError(f'{what}: steps must be a 1-D unsigned array, got {steps.dtype} '
                         f'{steps.shape}')
    if values.ndim != 1 or values.dtype.kind != 'f':
        raise ModelError(f'{what}: values must be a 1-D float array, got {values.dtype} '
                         f'{values.shape}')
    nnz = int(counts.sum())
    if not nnz == steps.size == values.size:
        raise ModelError(f'{what}: the counts add up to {nnz} entries but {steps.size} '
                         f'steps and {values.size} values are stored')
    indptr = np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])
    first = indptr[:-1][counts > 0]
    steps = steps.astype(np.int64)
    later = np.ones(nnz, dtype=bool)
    later[first] = False
    if nnz and (steps[later] < 1).any():
        raise ModelError(f'{what}: columns must increase within a row')
    total = np.cumsum(steps)
    # per-row cumulative sums: subtract what the rows before contributed
    indices = total - np.repeat(total[first] - steps[first], counts[counts > 0])
    if nnz and int(indices.max()) >= n_cols:
        raise ModelError(f'{what}: a column index is beyond the {n_cols} columns')
    return scipy.sparse.csr_matrix((values.astype(np.float64), indices, indptr),
                                   shape=(counts.size, n_cols))
