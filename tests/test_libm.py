"""rdw_core.libm: the C library's functions, bit for bit, and no CPU-dependent numpy call
left in the controller or the simulator (so a seed gives the same trial on every CPU)."""

from __future__ import annotations

import ast
import importlib
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rdw_core import libm

ROOT = Path(__file__).resolve().parents[1]

# numpy's float64 ufuncs whose loop depends on the CPU and whose result is rounded (not
# exact): rdw_core and rdw_sim call rdw_core.libm's instead.
INEXACT = {
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh",
    "arcsinh", "arccosh", "arctanh", "exp", "exp2", "expm1", "log", "log2", "log10",
    "log1p", "cbrt", "power", "float_power",
}  # fmt: skip
# numpy's CPU-dependent loops whose results are exact, so every loop gives the same bits.
EXACT = {
    "add", "subtract", "multiply", "divide", "negative", "equal", "not_equal", "less",
    "less_equal", "greater", "greater_equal", "maximum", "minimum", "fmax", "fmin",
    "argmax", "argmin",
}  # fmt: skip
# BLAS picks its kernel, and the order of its sums, by the CPU.
BLAS = {"dot", "matmul", "inner", "vdot", "tensordot", "linalg"}

ONE = [
    (libm.sin, math.sin), (libm.cos, math.cos), (libm.arccos, math.acos),
    (libm.tanh, math.tanh),
]  # fmt: skip
TWO = [(libm.arctan2, math.atan2), (libm.power, math.pow)]


def _arguments(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([
        rng.uniform(-4.0, 4.0, 20_000), rng.uniform(-1e4, 1e4, 5_000),
        rng.normal(0.0, 1e-6, 5_000), [0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, math.pi],
    ])  # fmt: skip


def _math_or_nan(fn: object, *args: float) -> float:
    try:
        return fn(*args)  # type: ignore[operator, no-any-return]
    except (ValueError, OverflowError):
        return math.nan


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b, equal_nan=True) and (np.signbit(a) == np.signbit(b)).all())


@pytest.mark.parametrize(("fast", "slow"), ONE, ids=lambda f: getattr(f, "__name__", ""))
def test_one_argument_functions_are_the_c_librarys(fast: np.ufunc, slow: object) -> None:
    x = _arguments(np.random.default_rng(0))
    if fast is libm.arccos:
        x = np.concatenate([np.random.default_rng(1).uniform(-1.0, 1.0, 20_000), x])
    with np.errstate(all="ignore"):
        got = fast(x)
    want = np.array([_math_or_nan(slow, float(v)) for v in x])
    finite = np.isfinite(want)
    assert _same_bits(got[finite], want[finite])
    assert np.isnan(got[~np.isfinite(want) & ~np.isinf(want)]).all()


@pytest.mark.parametrize(("fast", "slow"), TWO, ids=lambda f: getattr(f, "__name__", ""))
def test_two_argument_functions_are_the_c_librarys(fast: np.ufunc, slow: object) -> None:
    rng = np.random.default_rng(2)
    x = _arguments(rng)
    y = rng.permutation(x)
    if fast is libm.power:
        x, y = np.abs(x), rng.uniform(-3.0, 3.0, x.size)
    with np.errstate(all="ignore"):
        got = fast(y, x) if fast is libm.arctan2 else fast(x, y)
    pairs = zip(y, x, strict=True) if fast is libm.arctan2 else zip(x, y, strict=True)
    want = np.array([_math_or_nan(slow, float(a), float(b)) for a, b in pairs])
    finite = np.isfinite(want)
    assert finite.mean() > 0.9
    assert _same_bits(got[finite], want[finite])


def test_they_behave_as_numpys_ufuncs() -> None:
    a = np.linspace(-1.0, 1.0, 12).reshape(3, 4)
    out = np.empty_like(a)
    libm.cos(a, out=out)
    assert np.array_equal(out, np.cos(a))  # on this CPU numpy's loop is the C library's too
    assert libm.arctan2(a, np.ones(4)).shape == (3, 4)
    assert isinstance(libm.sin(0.25), np.floating)
    with np.errstate(invalid="ignore"):
        assert np.isnan(libm.arccos(np.array([1.5, -2.0]))).all()


def _literal(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) or (
        isinstance(node, ast.UnaryOp) and isinstance(node.operand, ast.Constant)
    )


def _calls(path: Path) -> list[str]:
    """Where a module calls a CPU-dependent numpy function, as 'file:line name'."""
    found = []
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        name = None
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if node.value.id == "np" and node.attr in INEXACT | BLAS:
                name = f"np.{node.attr}"
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
            name = "@"
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            # A literal exponent of 2 is numpy's exact square, and a power of two
            # literals is Python's; any other power rounds by the CPU.
            square = isinstance(node.right, ast.Constant) and node.right.value in (2, 2.0)
            if not square and not (_literal(node.left) and _literal(node.right)):
                name = "**"
        if name:
            found.append(f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', '?')} {name}")
    return found


def test_controller_and_simulator_call_no_cpu_dependent_numpy_function() -> None:
    files = sorted((ROOT / "rdw_core").rglob("*.py")) + sorted((ROOT / "rdw_sim").rglob("*.py"))
    files.remove(ROOT / "rdw_core" / "libm.py")  # compiled by numba: its ** is libm's pow
    assert len(files) > 10
    found = [hit for f in files for hit in _calls(f)]
    assert found == [], "use rdw_core.libm (or an ordered sum) instead:\n" + "\n".join(found)


def test_the_scan_would_see_each_kind_of_call(tmp_path: Path) -> None:
    sample = ROOT / "tests" / "_libm_sample.py"
    try:
        sample.write_text(
            "import numpy as np\nx = np.cos(1.0) + np.arctan2(1, 2)\ny = a @ b\n"
            "z = d ** 2.5\nw = np.linalg.norm(x)\nv = d ** 2\nu = 2.0**-53\n"
        )
        hits = [h.split()[-1] for h in _calls(sample)]
    finally:
        sample.unlink()
    assert hits.count("np.cos") == 1 and "np.arctan2" in hits and "@" in hits
    assert "**" in hits and "np.linalg" in hits and len(hits) == 5


def test_the_lists_cover_every_cpu_dependent_loop_numpy_has() -> None:
    """A numpy that adds a CPU-dependent float64 loop fails here until it is sorted into
    INEXACT or EXACT."""
    umath = importlib.import_module("numpy._core._multiarray_umath")
    info = umath.__cpu_targets_info__  # numpy's own account of the loop each CPU gets
    dependent = {
        name
        for name, loops in info.items()
        for types, loop in loops.items()
        if "d" in types and set(types) <= {"d", "?"} and len(loop["available"].split()) > 1
    }
    assert dependent - INEXACT - EXACT == set()


def test_simulation_does_not_depend_on_numpys_cpu_dispatch() -> None:
    """One trial of every method with numpy's AVX2 and AVX-512 loops turned off gives the
    same numbers as with them (the AVX-512 ones cannot be turned on where the CPU lacks
    them; the scan above covers those)."""
    script = (
        "from rdw_sim import METHODS, simulate\n"
        "from rdw_sim.batch import SimConfig\n"
        "from experiments.configs import configurations\n"
        "from experiments.sweep import trial_seeds\n"
        "c = configurations('all')[1]\n"
        "config = SimConfig(distance=60.0)\n"
        "for m in METHODS:\n"
        "    print(m, simulate(c.spaces, m, trial_seeds(0, 1, 1), config=config))\n"
    )
    runs = []
    for disabled in ("", "X86_V3 X86_V4"):
        env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": disabled, "PYTHONPATH": str(ROOT)}
        done = subprocess.run(
            [sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True,
            text=True, timeout=170,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        runs.append(done.stdout)
    assert runs[0].count("\n") >= 8
    assert runs[0] == runs[1]
