"""Helpers of the campaign tests."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest


def table_differences(a: pa.Table, b: pa.Table) -> list[str]:
    """Columns where two tables differ: in schema, nulls, or any float's bits (NaN equal to NaN)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return ['schema or row count']
    diff = []
    for name in a.column_names:
        x, y = a.column(name), b.column(name)
        if x.is_null().to_pylist() != y.is_null().to_pylist():
            diff.append(name)
        elif pa.types.is_floating(x.type):
            bits_x = np.asarray(x.fill_null(0.0).to_numpy(), dtype=np.float64).view(np.int64)
            bits_y = np.asarray(y.fill_null(0.0).to_numpy(), dtype=np.float64).view(np.int64)
            if not np.array_equal(bits_x, bits_y):
                diff.append(name)
        elif x.to_pylist() != y.to_pylist():
            diff.append(name)
    return diff


@pytest.fixture
def differences():
    return table_differences
