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
BLAS = {
    "dot", "matmul", "inner", "vdot", "vecdot", "matvec", "vecmat", "tensordot", "linalg",
    "convolve", "correlate", "cov", "corrcoef", "polyfit",
}  # fmt: skip
# numpy functions written over the inexact ufuncs.
WRAPPERS = {"sinc", "angle", "hanning", "hamming", "blackman", "kaiser", "i0"}

libm.compile_all()  # the ufuncs themselves (use_python_math is tested in a process of its own)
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
        # Positive bases, and negative and zero ones with whole exponents.
        whole = rng.integers(-4, 5, 2_000).astype(np.float64)
        x = np.concatenate([np.abs(x), rng.uniform(-3.0, 0.0, 2_000), np.zeros(2_000)])
        y = np.concatenate([rng.uniform(-3.0, 3.0, x.size - 4_000), whole, whole])
    with np.errstate(all="ignore"):
        got = fast(y, x) if fast is libm.arctan2 else fast(x, y)
    pairs = zip(y, x, strict=True) if fast is libm.arctan2 else zip(x, y, strict=True)
    want = np.array([_math_or_nan(slow, float(a), float(b)) for a, b in pairs])
    finite = np.isfinite(want)
    assert finite.mean() > 0.85
    assert _same_bits(got[finite], want[finite])


def test_they_behave_as_numpys_ufuncs() -> None:
    a = np.linspace(-1.0, 1.0, 12).reshape(3, 4)
    out = np.empty_like(a)
    libm.cos(a, out=out)
    assert _same_bits(out, np.array([math.cos(v) for v in a.ravel()]).reshape(3, 4))
    assert libm.arctan2(a, np.ones(4)).shape == (3, 4)
    assert isinstance(libm.sin(0.25), np.floating)
    with np.errstate(invalid="ignore"):
        assert np.isnan(libm.arccos(np.array([1.5, -2.0]))).all()


def test_python_math_gives_the_compiled_bits_and_never_compiles() -> None:
    """After use_python_math (what ``fairwalk serve`` calls), calls of any size are Python's
    math: the same values (and signs, NaN's own apart) as the compiled ufuncs, in every
    shape, and numba is never imported."""
    script = (
        "import sys, numpy as np\n"
        "from rdw_core import libm\n"
        "libm.use_python_math()\n"
        "rng = np.random.default_rng(4)\n"
        "x = np.concatenate([rng.uniform(-4, 4, 4000), rng.uniform(-1e4, 1e4, 1000),\n"
        "    [0.0, -0.0, 1.0, -1.0, 1.0 + 2e-16, 1e300, -1e300, np.inf, -np.inf, np.nan,\n"
        "     5e-324, np.pi]])\n"
        "names = ['sin', 'cos', 'arccos', 'tanh']\n"
        "out = np.empty(x.size)\n"
        "with np.errstate(all='ignore'):\n"
        "    slow = {n: getattr(libm, n)(x) for n in names}\n"
        "    slow['arctan2'] = libm.arctan2(x, x[::-1])\n"
        "    grid = libm.arctan2(x[:7, None], np.ones(3))\n"
        "    libm.cos(x, out=out)\n"
        "    scalar = libm.cos(0.5)\n"
        "assert 'numba' not in sys.modules, 'use_python_math compiled'\n"
        "libm.compile_all()\n"
        "assert isinstance(libm.sin, np.ufunc)\n"
        "with np.errstate(all='ignore'):\n"
        "    for n in names:\n"
        "        want = getattr(libm, n)(x)\n"
        "        got = slow[n]\n"
        "        assert got.shape == want.shape and got.dtype == np.float64\n"
        "        assert np.array_equal(got, want, equal_nan=True), n\n"
        "        num = ~np.isnan(want)\n"
        "        assert (np.signbit(got[num]) == np.signbit(want[num])).all(), n\n"
        "    assert np.array_equal(slow['arctan2'], libm.arctan2(x, x[::-1]), equal_nan=True)\n"
        "    assert np.array_equal(grid, libm.arctan2(x[:7, None], np.ones(3)))\n"
        "    assert np.array_equal(out, libm.cos(x), equal_nan=True)\n"
        "assert grid.shape == (7, 3) and isinstance(scalar, np.floating)\n"
        "assert scalar == libm.cos(0.5)\n"
        "print('ok')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def _literal(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) or (
        isinstance(node, ast.UnaryOp) and isinstance(node.operand, ast.Constant)
    )


def test_sinc_is_numpys_formula_on_the_c_librarys_sin() -> None:
    z = np.concatenate([np.random.default_rng(3).uniform(-3.0, 3.0, 10_000), [0.0, -0.0, 1.0]])
    y = np.pi * z
    y = np.where(y, y, np.finfo(np.float64).eps)
    want = np.array([math.sin(v) for v in y]) / y
    assert _same_bits(libm.sinc(z), want)
    assert libm.sinc(0.0) == 1.0 and libm.sinc(np.zeros((2, 3))).shape == (2, 3)


def _calls(source: str, where: str) -> list[str]:
    """Where a module calls a CPU-dependent numpy function, as 'where:line name'."""
    banned = INEXACT | BLAS | WRAPPERS
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source, where)):
        name = None
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in ("np", "numpy")
            and node.attr in banned
        ):
            name = f"np.{node.attr}"
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("numpy"):
            whole = set((node.module or "").split(".")) & banned  # numpy.linalg, say
            hits = [a.name for a in node.names if whole or a.name in banned | {"*"}]
            name = f"from {node.module} import {', '.join(hits)}" if hits else None
        elif isinstance(node, ast.BinOp | ast.AugAssign) and isinstance(node.op, ast.MatMult):
            name = "@"
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            # A literal exponent of 2 is numpy's exact square, and a power of two
            # literals is Python's; any other power rounds by the CPU.
            if not _square(node.right) and not (_literal(node.left) and _literal(node.right)):
                name = "**"
        elif isinstance(node, ast.AugAssign) and isinstance(node.op, ast.Pow):
            name = None if _square(node.value) else "**="
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id == "pow" and not all(_literal(a) for a in node.args):
                name = "pow"
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr == "dot":
                name = ".dot"
            # einsum's optimize hands its sums to BLAS.
            optimize = [k.value for k in node.keywords if k.arg == "optimize"]
            off = [v for v in optimize if isinstance(v, ast.Constant) and v.value is False]
            if node.func.attr == "einsum" and optimize and not off:
                name = "einsum(optimize=...)"
        if name:
            line = getattr(node, "lineno", 0)
            found.append((line, f"{where}:{line} {name}"))
    return [hit for _, hit in sorted(found)]


def _square(node: ast.expr) -> bool:
    return isinstance(node, ast.Constant) and node.value in (2, 2.0)


def test_controller_and_simulator_call_no_cpu_dependent_numpy_function() -> None:
    files = sorted((ROOT / "rdw_core").rglob("*.py")) + sorted((ROOT / "rdw_sim").rglob("*.py"))
    files.remove(ROOT / "rdw_core" / "libm.py")  # compiled by numba: its ** is libm's pow
    assert len(files) > 10
    found = [hit for f in files for hit in _calls(f.read_text(), str(f.relative_to(ROOT)))]
    assert found == [], "use rdw_core.libm (or an ordered sum) instead:\n" + "\n".join(found)


def test_the_scan_would_see_each_kind_of_call() -> None:
    sample = (
        "import numpy as np\nimport numpy\nfrom numpy import sinh, sqrt\n"
        "from numpy.linalg import norm\nx = np.cos(1.0) + np.arctan2(1, 2)\ny = a @ b\n"
        "z = d ** 2.5\nw = np.linalg.norm(x)\nv = d ** 2\nu = 2.0**-53\nt = numpy.exp(v)\n"
        "s = np.sinc(v)\nr = pow(v, 1.5)\nq = a.dot(b)\nv **= 3\nv **= 2\na @= b\n"
        "p = np.einsum('ij,jk->ik', a, b, optimize=True)\no = np.einsum('ij,ij->i', a, a)\n"
    )
    hits = [h.split(" ", 1)[-1] for h in _calls(sample, "sample")]
    assert hits == [
        "from numpy import sinh", "from numpy.linalg import norm", "np.arctan2", "np.cos",
        "@", "**", "np.linalg", "np.exp", "np.sinc", "pow", ".dot", "**=", "@",
        "einsum(optimize=...)",
    ]  # fmt: skip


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
