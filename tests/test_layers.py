"""The tree's layers, checked on the code's own syntax trees.

Pure layers (the core, the simulator, the room) import no event loop, web, storage,
clock or randomness library and touch no global numpy random state; nothing imports a
layer above its own; and no two modules import each other, even through others.
"""

from __future__ import annotations

import ast
import itertools
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("rdw_core", "rdw_sim", "server", "clients", "experiments", "fairwalk")
# Each layer may import only the layers listed before it (and itself).
LAYERS = [
    ("rdw_core",),
    ("rdw_sim",),
    ("server.errors", "server.room"),
    ("server.shell", "clients", "experiments"),
    ("fairwalk",),
]
IMPURE = {
    "asyncio", "concurrent", "datetime", "fastapi", "os", "random", "secrets", "socket",
    "sqlite3", "starlette", "subprocess", "threading", "time", "urllib", "uvicorn",
    "websockets",
}  # fmt: skip
PURE = {
    "rdw_core": IMPURE | {"orjson", "pydantic"},
    "rdw_sim": IMPURE | {"orjson", "pydantic"},
    "server.room": IMPURE,
}
SEEDED_RANDOM = {"Generator", "PCG64", "SeedSequence", "BitGenerator"}


def modules() -> Iterator[tuple[str, ast.Module]]:
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            yield ".".join(parts), ast.parse(path.read_text(), filename=str(path))


def imports(tree: ast.Module) -> Iterator[str]:
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def layer(name: str) -> int | None:
    for i, prefixes in enumerate(LAYERS):
        if any(_within(name, p) for p in prefixes):
            return i
    return None


def test_pure_layers_import_no_io_clock_or_randomness() -> None:
    offenders = []
    for name, tree in modules():
        banned = next((b for p, b in PURE.items() if _within(name, p)), set())
        offenders += [f"{name}: {m}" for m in imports(tree) if m.split(".")[0] in banned]
    assert offenders == []


def test_no_global_numpy_random_state() -> None:
    offenders = []
    for name, tree in modules():
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Attribute)
                and node.value.attr == "random"
                and isinstance(node.value.value, ast.Name)
                and node.value.value.id in ("np", "numpy")
                and node.attr not in SEEDED_RANDOM
            ):
                offenders.append(f"{name}:{node.lineno}: np.random.{node.attr}")
    assert offenders == []


def test_nothing_imports_a_layer_above_its_own() -> None:
    offenders = []
    for name, tree in modules():
        own = layer(name)
        if own is None and not list(imports(tree)):
            continue  # a namespace's face that imports nothing (server/__init__.py)
        assert own is not None, f"{name} is on no layer"
        for target in imports(tree):
            theirs = layer(target)
            if theirs is not None and theirs > own:
                offenders.append(f"{name} -> {target}")
    assert offenders == []


def test_no_import_cycles() -> None:
    known = dict(modules())
    graph: dict[str, set[str]] = {}
    for name, tree in known.items():
        targets = {t for t in imports(tree) if t in known and t != name}
        # A package's face (__init__) hands names on; its own imports are edges too.
        graph[name] = targets
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*path[path.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    # Package faces import their own submodules by design; a cycle through one is not a
    # loop between two concepts.
    real = [c for c in cycles if not any(_within(b, a) for a, b in itertools.pairwise(c))]
    assert real == []
