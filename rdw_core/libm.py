"""The C library's sin, cos, arctan2, arccos, tanh and power as numpy ufuncs, the same bits
on every x86-64 CPU with AVX2 and FMA (and sinc from that sin).

numpy picks the loop of each of these by the CPU it runs on: its ``__cpu_targets_info__``
lists an AVX-512 (``X86_V4``) loop for every one, and on such a CPU they are SVML's
vectorised approximations, while elsewhere they call the C library (tanh has a third, AVX2
loop of numpy's own). The results differ in the last bit for some arguments, and a
simulated walk amplifies one such bit into another trial: the sweep committed from an
AVX-512 machine did not reproduce on an AVX2 one.

These ufuncs call the C library's function for every element, on every CPU. numba compiles
each one as a scalar call to libm; it would vectorise them only with Intel's SVML runtime
(``icc_rt``) installed, which the project does not install, and tests/test_libm.py holds
them equal to Python's ``math`` functions, bit for bit. They take and give what numpy's do
(arrays of any shape, broadcasting, ``out=``), in float64, and cost the same per call.

The C library chooses too, less: glibc has FMA variants of these functions, which every
CPU with AVX2 gets, AVX-512 ones included. A CPU without FMA, or another C library (another
base image), can still round some arguments otherwise; a test on one machine cannot see
that, since Python's ``math`` calls the same functions.

Exact ufuncs (arithmetic, sqrt, hypot, comparisons, minimum and maximum) need no such care;
tests/test_libm.py also checks that ``rdw_core`` and ``rdw_sim`` call none of numpy's
CPU-dependent ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt


def _sin(x: float) -> float:
    return math.sin(x)


def _cos(x: float) -> float:
    return math.cos(x)


def _arctan2(y: float, x: float) -> float:
    return math.atan2(y, x)


def _arccos(x: float) -> float:
    # Python's math.acos raises outside [-1, 1]; compiled, it returns NaN there, as numpy's
    # arccos does.
    return math.acos(x)


def _tanh(x: float) -> float:
    return math.tanh(x)


def _power(x: float, y: float) -> float:
    return float(x**y)  # numba compiles a float ** float to the C library's pow


_ONE, _TWO = "float64(float64)", "float64(float64, float64)"
_SOURCES: dict[str, tuple[str, Any]] = {
    "sin": (_ONE, _sin), "cos": (_ONE, _cos), "arctan2": (_TWO, _arctan2),
    "arccos": (_ONE, _arccos), "tanh": (_ONE, _tanh), "power": (_TWO, _power),
}  # fmt: skip


def _finite_only(fn: Callable[[float], float]) -> Callable[[float], float]:
    def call(x: float) -> float:
        # Python's sin(inf) raises; the C library's is inf - inf's NaN (and NaN stays NaN).
        return fn(x) if math.isfinite(x) else x - x

    return call


def _acos(x: float) -> float:
    if -1.0 <= x <= 1.0:
        return math.acos(x)
    return x if math.isnan(x) else math.nan  # as the C library: a NaN passes through


_ELEMENTWISE: dict[str, Callable[..., float]] = {
    "sin": _finite_only(math.sin), "cos": _finite_only(math.cos), "arctan2": math.atan2,
    "arccos": _acos, "tanh": math.tanh,
}  # fmt: skip
# power has no such form: Python's raises on overflow, where the C library's gives inf.

_python_math = False


def use_python_math() -> None:
    """From now on, in this process, the functions not yet compiled run Python's ``math``
    over the elements (the same C functions, so the same bits, at about 0.1 us an element)
    and never compile; ``power`` still compiles on first use.

    ``fairwalk serve`` calls this: its event loop computes the reset fallback's heading,
    and compiling there (numba's import and cache load, a second or more) would hold every
    room just when a decision is already late. Its decision workers compile as usual."""
    global _python_math
    _python_math = True


class _ByElement:
    """A function of :data:`_ELEMENTWISE` over arrays: what numpy's ufunc call gives
    (broadcasting, a NumPy scalar for scalars, ``out=``), element by element."""

    def __init__(self, name: str) -> None:
        self.__name__ = name
        self._fn = _ELEMENTWISE[name]

    def __call__(self, *args: Any, out: Any = None) -> Any:
        arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
        columns = (a.ravel().tolist() for a in arrays)
        flat = np.fromiter(map(self._fn, *columns), np.float64, arrays[0].size)
        result = flat.reshape(arrays[0].shape)
        if out is None:
            return result[()]  # a NumPy scalar for scalar arguments
        out[...] = result
        return out


_BY_ELEMENT = {name: _ByElement(name) for name in _ELEMENTWISE}


def __getattr__(name: str) -> Any:
    """``libm.sin`` and the others, compiled (or loaded from numba's cache) on first use:
    numba costs half a second to import, which processes that never call one (bots, the
    command line) should not pay. After :func:`use_python_math`, Python's ``math``."""
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if _python_math and name in _BY_ELEMENT:
        return _BY_ELEMENT[name]
    return _compiled(name)


def _compiled(name: str) -> np.ufunc:
    made: np.ufunc | None = globals().get(name)
    if made is None:
        from rdw_core.compiled import ufunc

        signature, fn = _SOURCES[name]
        made = globals()[name] = ufunc(signature)(fn)  # later lookups find it at once
    return made


def compile_all() -> None:
    """Compile (or load) every ufunc now: the decision workers' forkserver calls it, so
    that no worker's first decision waits for it."""
    for name in _SOURCES:
        _compiled(name)


def sinc(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """numpy's ``sinc``, ``sin(pi x) / (pi x)``, written as numpy writes it (so the same bits
    where numpy's sin is the C library's) with this module's sin."""
    y = np.pi * np.asarray(x, dtype=np.float64)
    y = np.where(y, y, np.finfo(np.float64).eps)
    return np.asarray(__getattr__("sin")(y) / y)
