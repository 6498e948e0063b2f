"""The package import graph obeys docs/architecture.md: no cycles, arrows one way.

The graph is read from the source with ``ast``: every ``import`` statement counts, at module
level, inside functions (lazy imports) and under ``if TYPE_CHECKING:`` alike, because a
typing-only import is still a dependency a reader and the type checker must follow.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("sim", "learning", "server", "web")
DRIVES_SIM = frozenset(
    {"learning.rollout", "learning.evaluate", "learning.episode", "learning.reproduce"}
)
"""The learning modules allowed to drive ``sim`` (docs/architecture.md): rollout and evaluation
(``learning.reproduce`` generates datasets and evaluates through ``learning.evaluate``)."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def our_modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            found[module_name(path)] = path
    return found


def imported_names(tree: ast.AST, module: str, is_package: bool) -> Iterable[str]:
    """Every module name an ``import`` in ``tree`` may load (relative imports resolved)."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            yield base
            for alias in node.names:  # ``from server import schemas`` loads server.schemas
                yield f"{base}.{alias.name}"


def import_graph() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(edges between our modules, every top-level third-party name each module imports)."""
    modules = our_modules()
    edges: dict[str, set[str]] = {m: set() for m in modules}
    external: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name in imported_names(tree, mod, path.name == "__init__.py"):
            if name in modules:
                if name != mod:
                    edges[mod].add(name)
            elif name.split(".")[0] not in PACKAGES:
                external[mod].add(name.split(".")[0])
    return edges, external


EDGES, EXTERNAL = import_graph()


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def pkg(module: str) -> str:
    return "study" if module.startswith("server.study") else module.split(".")[0]


def test_the_graph_is_read() -> None:
    # the walker sees module-level, lazy and TYPE_CHECKING imports alike
    assert "sim.world" in EDGES["learning.rollout"]  # under TYPE_CHECKING
    assert "sim.world" in EDGES["learning.evaluate"]  # inside a function
    assert "server.schemas" in EDGES["server.routes"]  # ``from server import schemas``
    assert "mujoco" in EXTERNAL["sim.world"]


def test_no_import_cycles() -> None:
    assert find_cycles(EDGES) == []


def test_find_cycles_reports_a_cycle() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycles(edges) == [["a", "b", "c"]]


@pytest.mark.parametrize(
    ("source", "forbidden"),
    [("web", {"server", "study"}), ("sim", {"learning", "server", "web", "study"})],
)
def test_arrows_run_one_way(source: str, forbidden: set[str]) -> None:
    wrong = sorted(
        f"{a} -> {b}"
        for a, targets in EDGES.items()
        if pkg(a) == source
        for b in targets
        if pkg(b) in forbidden
    )
    assert wrong == []


def test_learning_models_import_no_mujoco() -> None:
    """Only rollout/evaluation modules drive ``sim``; other learning modules may read demo files
    (``sim.dataset``, no MuJoCo) but never import MuJoCo, directly or through a sim module."""
    loads_mujoco: dict[str, bool] = {}

    def mujoco_behind(mod: str, seen: frozenset[str] = frozenset()) -> bool:
        if mod not in loads_mujoco:
            loads_mujoco[mod] = "mujoco" in EXTERNAL[mod] or any(
                mujoco_behind(m, seen | {mod})
                for m in EDGES[mod]
                if m not in seen and pkg(m) == "sim"
            )
        return loads_mujoco[mod]

    wrong = sorted(
        f"{a} -> {b}"
        for a, targets in EDGES.items()
        if pkg(a) == "learning" and a not in DRIVES_SIM
        for b in sorted(targets | EXTERNAL[a])
        if b == "mujoco" or (pkg(b) == "sim" and b in EDGES and mujoco_behind(b))
    )
    assert wrong == []


SEAMS = ("server.inputs", "server.frames", "server.app", "server.state", "learning.registry")
"""Modules where packages meet: their signatures are typed, never ``Any`` (mypy checks them)."""


@pytest.mark.parametrize("module", SEAMS)
def test_the_seams_name_no_any(module: str) -> None:
    path = our_modules()[module]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    uses = [
        node.lineno
        for node in ast.walk(tree)
        if (isinstance(node, ast.Name) and node.id == "Any")
        or (isinstance(node, ast.Attribute) and node.attr == "Any")
        or (isinstance(node, ast.alias) and node.name == "Any")
    ]
    assert uses == [], f"{module}: typing.Any at lines {uses}"
