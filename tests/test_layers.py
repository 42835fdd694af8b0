"""The package's layers point one way: geometry -> frame / detections -> perception, grasping ->
executive -> the commands. A module that imports upward (grasping reading perception for a
record, the frame reading the planner) ties layers that should not know each other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mgbt"

#: package part -> the mgbt packages it may import (besides itself).
ALLOWED = {
    "geometry": set(),
    "frame": {"geometry", "errors", "atomic"},
    "detections": set(),
    "grasping": {"geometry", "frame", "detections", "errors", "config"},
}


def _mgbt_imports(path: Path) -> set[str]:
    """The top-level mgbt packages a module imports (``mgbt.geometry.plane`` -> ``geometry``),
    also under TYPE_CHECKING and inside functions; relative imports stay in the package."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        for n in names:
            parts = n.split(".")
            if parts[0] == "mgbt" and len(parts) > 1:
                out.add(parts[1])
    return out


def _modules(part: str) -> list[Path]:
    p = PKG / part
    return sorted(p.rglob("*.py")) if p.is_dir() else [p.with_suffix(".py")]


@pytest.mark.parametrize("part", sorted(ALLOWED))
def test_layer_imports_only_below(part: str) -> None:
    for path in _modules(part):
        bad = _mgbt_imports(path) - ALLOWED[part] - {part}
        assert not bad, f"{path.relative_to(PKG.parent)} imports mgbt.{sorted(bad)[0]}, above its layer"


def test_sim_takes_heights_from_geometry_not_perception() -> None:
    for path in _modules("sim"):
        text = path.read_text(encoding="utf-8")
        assert "perception.inputs import height_map" not in text, path


def _module_graph() -> dict[str, set[str]]:
    """Module -> the mgbt modules it imports (at the top, under TYPE_CHECKING and inside
    functions; ``from mgbt.pkg import sub`` counts ``mgbt.pkg.sub`` when ``sub`` is a module;
    relative imports resolved)."""
    mods: dict[str, Path] = {}
    for p in PKG.rglob("*.py"):
        name = ".".join(p.relative_to(PKG.parent).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p

    def resolve(dotted: str) -> str | None:
        parts = dotted.split(".")
        for k in range(len(parts), 0, -1):
            if ".".join(parts[:k]) in mods:
                return ".".join(parts[:k])
        return None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.startswith("mgbt")]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    pkg = m.split(".") if p.name == "__init__.py" else m.split(".")[:-1]
                    base = ".".join(pkg[: len(pkg) - (node.level - 1)] + ([node.module] if node.module else []))
                elif node.module and node.module.startswith("mgbt"):
                    base = node.module
                else:
                    continue
                for a in node.names:
                    sub = resolve(f"{base}.{a.name}")
                    targets.append(sub if sub is not None and sub.endswith("." + a.name) else base)
            for t in targets:
                r = resolve(t)
                if r is not None and r != m:
                    graph[m].add(r)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycle() -> None:
    """A cycle, counting imports inside functions, is a missing module (the piece both need)
    or a piece in the wrong room."""
    assert _cycles(_module_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(g) == [["a", "b", "c"]]
