"""rdw_core stays pure: no event loop, web, serialisation library, clock or global RNG."""

from __future__ import annotations

import ast
from pathlib import Path

import rdw_core

FORBIDDEN = {
    "asyncio",
    "fastapi",
    "starlette",
    "pydantic",
    "orjson",
    "time",
    "random",
    "uvicorn",
    "websockets",
    "sqlite3",
    "socket",
    "datetime",
}


def test_no_forbidden_imports() -> None:
    root = Path(rdw_core.__file__).parent
    offenders = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                if name.split(".")[0] in FORBIDDEN:
                    offenders.append(f"{path.relative_to(root)}: {name}")
    assert offenders == []


def test_no_global_numpy_random_state() -> None:
    root = Path(rdw_core.__file__).parent
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert "np.random.seed" not in text and "np.random.rand(" not in text, path
