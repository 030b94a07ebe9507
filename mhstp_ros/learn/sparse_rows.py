"""Sparse rows as plain arrays: a bit mask of the non-zero entries and their values.

A model file may hold a fitted reducer as the training rows its map is a combination of
(:mod:`mhstp_ros.learn.reduction`): MH-STP rows are mostly zeros (a row touches a few
thousand of tens of thousands of cells), so the rows are written as

* ``mask``: (n_rows, ceil(n_cols / 8)) uint8, the non-zero pattern, ``numpy.packbits`` of
  each row (big bit order, the padding bits of the last byte zero);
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
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(mask, values)`` of a dense (n_rows, n_cols) array (see the module docstring).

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
    return np.packbits(nonzero, axis=1), values.astype(_values_dtype(values))


def unpack_rows(mask: np.ndarray, values: np.ndarray, n_cols: int,
                what: str = 'sparse rows') -> scipy.sparse.csr_matrix:
    """The (n_rows, n_cols) float64 CSR matrix of :func:`pack_rows` output.

    Raises:
        ModelError: a mask of the wrong shape or dtype, or a value count that differs from
            the number of set bits (``what`` names the arrays).
    """
    mask = np.asarray(mask)
    values = np.asarray(values)
    n_bytes = (int(n_cols) + 7) // 8
    if mask.dtype != np.uint8 or mask.ndim != 2 or mask.shape[1] != n_bytes:
        raise ModelError(f'{what}: mask must be uint8 of shape (n, {n_bytes}), got '
                         f'{mask.dtype} {mask.shape}')
    if values.ndim != 1 or values.dtype.kind != 'f':
        raise ModelError(f'{what}: values must be a 1-D float array, got {values.dtype} '
                         f'{values.shape}')
    n_rows, n_cols = mask.shape[0], int(n_cols)
    bits = np.unpackbits(mask, axis=1, count=n_cols)
    counts = bits.sum(axis=1, dtype=np.int64)
    if int(counts.sum()) != values.size:
        raise ModelError(f'{what}: {int(counts.sum())} entries are marked non-zero but '
                         f'{values.size} values are stored')
    # CSR straight from the row-major bit positions (no COO sort)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    indices = np.flatnonzero(bits) - np.repeat(np.arange(n_rows, dtype=np.int64) * n_cols,
                                               counts)
    return scipy.sparse.csr_matrix((values.astype(np.float64), indices, indptr),
                                   shape=(n_rows, n_cols))
