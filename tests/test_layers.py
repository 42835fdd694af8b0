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
