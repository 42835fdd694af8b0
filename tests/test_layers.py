"""The package's layers point one way: geometry -> frame / detections -> perception, grasping ->
executive, sim -> bench -> the commands (mgbt.app, mgbt.cli). A module that imports upward
(grasping reading perception for a record, the frame reading the planner, perception drawing
scenes in the simulator) ties layers that should not know each other."""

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


def _mgbt_imports(path: Path, pkg: Path = PKG) -> set[str]:
    """The top-level mgbt packages a module imports (``mgbt.geometry.plane`` -> ``geometry``,
    ``from mgbt import palette`` -> ``palette``), also under TYPE_CHECKING and inside
    functions; a relative import counts where it lands (``from ..sim import x`` in
    ``mgbt/perception/a.py`` -> ``sim``)."""
    here = path.relative_to(pkg.parent).with_suffix("").parts  # ("mgbt", "perception", "a")
    if here[-1] == "__init__":
        here = here[:-1] + ("",)  # a package's relative imports start from the package itself
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[: len(here) - node.level]) + ([node.module] if node.module else [])
                module = ".".join(base)
            else:
                module = node.module or ""
            # from mgbt import x (or from .. import x at the top): x is the package imported
            names = [f"{module}.{a.name}" for a in node.names] if module == pkg.name else [module]
        for n in names:
            parts = n.split(".")
            if parts[0] == pkg.name and len(parts) > 1:
                out.add(parts[1])
    return out


def _modules(part: str, pkg: Path = PKG) -> list[Path]:
    p = pkg / part
    return sorted(p.rglob("*.py")) if p.is_dir() else [p.with_suffix(".py")]


@pytest.mark.parametrize("part", sorted(ALLOWED))
def test_layer_imports_only_below(part: str) -> None:
    for path in _modules(part):
        bad = _mgbt_imports(path) - ALLOWED[part] - {part}
        assert not bad, f"{path.relative_to(PKG.parent)} imports mgbt.{sorted(bad)[0]}, above its layer"


#: The domains: the packages below the commands.
DOMAINS = ("geometry", "frame", "perception", "grasping", "executive", "sim", "bench")

#: The layer rules of issue 36 (one layer for commands): package -> the mgbt packages it must
#: not import. No domain knows the commands that drive it; perception is measured, not
#: simulated (the per-camera scores that need both are the bench's); the simulator does not
#: plan or measure (the episode loop that ties it to the planner is a command); grasping is
#: geometry on a perceived scene; geometry stands on nothing of mgbt.
FORBIDDEN = {part: {"app", "cli"} for part in DOMAINS}
FORBIDDEN["perception"] |= {"sim", "bench", "executive"}
FORBIDDEN["sim"] |= {"bench", "executive"}
FORBIDDEN["grasping"] |= {"perception", "sim", "executive"}


def _top_level(pkg: Path = PKG) -> set[str]:
    """The mgbt package's own modules and packages (``cli``, ``geometry``, ...)."""
    mods = {p.stem for p in pkg.glob("*.py") if p.stem not in ("__init__", "__main__")}
    return mods | {d.name for d in pkg.iterdir() if (d / "__init__.py").is_file()}


def _forbidden(part: str, pkg: Path = PKG) -> set[str]:
    """What ``part`` must not import; geometry: every other mgbt package."""
    if part == "geometry":
        return _top_level(pkg) - {"geometry"}
    return FORBIDDEN[part]


def _violations(part: str, pkg: Path = PKG) -> list[str]:
    """One line per module of ``part`` that imports something its rule forbids."""
    out = []
    for path in _modules(part, pkg):
        for bad in sorted(_mgbt_imports(path, pkg) & _forbidden(part, pkg)):
            out.append(f"{path.relative_to(pkg.parent)} imports mgbt.{bad}")
    return out


@pytest.mark.parametrize("part", DOMAINS)
def test_layer_rules(part: str) -> None:
    bad = _violations(part)
    assert not bad, f"mgbt.{part} must not import mgbt.{', mgbt.'.join(sorted(_forbidden(part)))}: " + "; ".join(bad)


def test_the_layer_rules_see_imports_inside_functions_and_type_checking(tmp_path: Path) -> None:
    """Each rule flags an import hidden where it only runs late (inside a function, under
    TYPE_CHECKING, relative): such an import ties the layers all the same."""
    pkg = tmp_path / "mgbt"
    hidden = {
        "perception": "def f():\n    from mgbt.sim.cameras import camera_preset\n",
        "sim": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from mgbt.executive.runner import Planner\n",
        "grasping": "def f():\n    from ..perception import detector\n",
        "bench": "def f():\n    from mgbt import app\n",
        "geometry": "def f():\n    import mgbt.config\n",
    }
    for part in DOMAINS:
        (pkg / part).mkdir(parents=True)
        (pkg / part / "__init__.py").write_text("")
        (pkg / part / "clean.py").write_text("import numpy\n")
    (pkg / "config.py").write_text("")
    (pkg / "app").mkdir()
    (pkg / "app" / "__init__.py").write_text("")
    for part, text in hidden.items():
        (pkg / part / "upward.py").write_text(text)
    for part in DOMAINS:
        found = _violations(part, pkg)
        assert [ln.split(" imports ")[0] for ln in found] == ([f"mgbt/{part}/upward.py"] if part in hidden else []), (part, found)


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
