"""A banded linear map as a gather table, summed in an order that does not depend on the CPU.

Row i of ``A x`` is the sum of ``coefficients[k, i] * x[columns[k, i]]`` over the table's
width, k = 0, 1, ... one after another from 0: numpy's axis-0 reduce of a C-contiguous (width,
rows) array adds its rows in order (verified against an explicit loop, for rows > 1), and its
elementwise products are exactly rounded, so the result is that of the plain loop whatever
BLAS kernel the CPU has; native/plant/arm_core.c (``Band``, ``band_row``) computes it so too.
A term the row does not have carries the coefficient 0. Three numpy calls per product.
"""

from __future__ import annotations

import numpy as np


class GatherTable:
    """``columns`` (int, shape (width, rows)) and ``coefficients`` (float, the same shape),
    with the work array of :meth:`apply`."""

    __slots__ = ("columns", "coefficients", "_values")

    def __init__(self, columns: np.ndarray, coefficients: np.ndarray):
        if columns.shape != coefficients.shape or columns.ndim != 2 or columns.shape[1] < 2:
            raise ValueError(f"gather table of shapes {columns.shape} and {coefficients.shape}: "
                             f"must be one (width, rows) shape with rows >= 2")
        self.columns = np.ascontiguousarray(columns, dtype=np.intp)
        self.coefficients = np.ascontiguousarray(coefficients, dtype=float)
        self._values = np.zeros(columns.shape)

    @property
    def rows(self) -> int:
        return self.columns.shape[1]

    def apply(self, x: np.ndarray, out: np.ndarray) -> None:
        """out (shape (rows,)) = the table's rows at x."""
        values = self._values   # positional arguments: this runs in every step
        x.take(self.columns, None, values, "wrap")      # out=values; no index wraps: fast mode
        np.multiply(values, self.coefficients, values)
        np.add.reduce(values, 0, None, out)             # axis 0: the rows one after another

    def stacked(self, other: "GatherTable") -> "GatherTable":
        """This table's rows, then ``other``'s (the narrower padded with zero terms on column 0)."""
        width = max(self.columns.shape[0], other.columns.shape[0])

        def padded(array, fill):
            extra = np.full((width - array.shape[0], array.shape[1]), fill, dtype=array.dtype)
            return np.vstack([array, extra])
        return GatherTable(np.hstack([padded(self.columns, 0), padded(other.columns, 0)]),
                           np.hstack([padded(self.coefficients, 0.0), padded(other.coefficients, 0.0)]))
