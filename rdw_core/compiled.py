"""numba's two compilers, with their disk cache where a cache folder is writable.

numba refuses ``cache=True`` at decoration where no cache folder is writable at all (a
read-only install, no home); each process then compiles in memory instead, which costs
about a second at import and changes no result.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np


def njit(**options: Any) -> Callable[[Any], Any]:
    """``numba.njit`` with numpy's error model (division by zero gives inf, not raises)."""

    def compile_(fn: Any) -> Any:
        try:
            return numba.njit(cache=True, error_model="numpy", **options)(fn)
        except RuntimeError:
            return numba.njit(cache=False, error_model="numpy", **options)(fn)

    return compile_


def ufunc(signature: str) -> Callable[[Callable[..., float]], np.ufunc]:
    """``numba.vectorize`` for one signature, as a plain numpy ufunc."""

    def compile_(fn: Callable[..., float]) -> np.ufunc:
        made: Any
        try:
            made = numba.vectorize([signature], cache=True)(fn)  # type: ignore[no-untyped-call]
        except RuntimeError:
            made = numba.vectorize([signature], cache=False)(fn)  # type: ignore[no-untyped-call]
        # numba wraps it in a DUFunc, which adds about 3 us a call; its .ufunc is numpy's.
        return made.ufunc  # type: ignore[no-any-return]

    return compile_
