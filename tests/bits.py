"""Comparing a compiled loop's arrays with its numpy reference's, to the bit."""

from __future__ import annotations

import numpy as np


def same_bits(a: np.ndarray, b: np.ndarray) -> None:
    """Equal, NaN where NaN, and numbers of the same sign, zeros too (array_equal takes
    -0.0 for 0.0). A NaN's own sign bit depends on which operand carried it."""
    np.testing.assert_array_equal(a, b, strict=True)
    if a.dtype.kind == "f":
        number = ~np.isnan(b)
        np.testing.assert_array_equal(np.signbit(a[number]), np.signbit(b[number]))
