"""Scoring plans on real camera frames against what a person expects of each.

A folder of frames (``NAME.npz``) comes with ``expect.json``: per frame name (without
``.npz``) an object with

* ``kind``: ``towel_only`` (a towel alone: the plan must be ``grasp_towel`` and its grasp
  point must lie on the towel, a pixel no brighter than ``towel_max_gray``), ``rigid`` (no
  towel: ``grasp_rigid`` or ``push`` on something standing at least 1 cm above the table,
  never ``grasp_towel``) or ``mixed`` (towels over objects: any action but ``none``, and a
  rigid target standing 1 cm high);
* ``group`` (optional): how steeply the camera looks down (``top-down``, ``oblique``, ...);
* ``towel_max_gray`` (``towel_only``): the towel's brightest grey level in that frame.

:func:`score_plan` judges one plan; ``benchmarks/real_frames.py`` plans a folder, prints the
table and writes a contact sheet of the overlays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DetectionScore",
    "Expectation",
    "RealScore",
    "load_expectations",
    "score_detections",
    "score_plan",
    "MIN_TARGET_HEIGHT_M",
]

#: A rigid target must stand at least this high above the table.
MIN_TARGET_HEIGHT_M = 0.01
KINDS = ("towel_only", "rigid", "mixed")


@dataclass(frozen=True)
class Expectation:
    name: str
    kind: str
    group: str = ""
    towel_max_gray: float | None = None


@dataclass(frozen=True)
class RealScore:
    """One frame's verdict: ``right`` (the action and where it acts), and why not."""

    name: str
    kind: str
    group: str
    action: str
    right: bool
    why: str


def load_expectations(folder: str | Path) -> dict[str, Expectation]:
    """``expect.json`` of a folder -> name -> :class:`Expectation` (ValueError on a bad file)."""
    path = Path(folder) / "expect.json"
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected an object of frame name -> expectation")
    out: dict[str, Expectation] = {}
    for name, e in data.items():
        if not isinstance(e, dict) or e.get("kind") not in KINDS:
            raise ValueError(f"{path}: {name}: kind must be one of {', '.join(KINDS)}")
        g = e.get("towel_max_gray")
        out[str(name)] = Expectation(str(name), str(e["kind"]), str(e.get("group", "")), None if g is None else float(g))
    return out


def _pixel(position: list[float], K: np.ndarray) -> tuple[int, int] | None:
    p = np.asarray(position, dtype=np.float64)
    if p[2] <= 0:
        return None
    uv = (np.asarray(K, dtype=np.float64) @ p)[:2] / p[2]
    return int(round(uv[0])), int(round(uv[1]))


def score_plan(plan: dict, exp: Expectation, rgb: np.ndarray | None, K: np.ndarray) -> RealScore:
    """Judge one plan (a ``mgbt.plan/v1`` dict) against its expectation."""
    action = str(plan.get("action"))

    def verdict(ok: bool, why: str) -> RealScore:
        return RealScore(exp.name, exp.kind, exp.group, action, ok, why)

    if exp.kind == "towel_only":
        if action != "grasp_towel":
            return verdict(False, f"expected grasp_towel, got {action}")
        if exp.towel_max_gray is None or rgb is None:
            return verdict(True, "towel grasp")
        px = _pixel(plan["grasp"]["position"], K)
        h, w = rgb.shape[:2]
        if px is None or not (0 <= px[0] < w and 0 <= px[1] < h):
            return verdict(False, "the grasp point is off the image")
        x, y = px
        patch = rgb[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2].reshape(-1, 3).astype(np.float64)
        gray = float(np.median(patch @ np.array([0.299, 0.587, 0.114])))
        ok = gray <= exp.towel_max_gray
        return verdict(ok, f"grasp pixel grey {gray:.0f} {'<=' if ok else '>'} {exp.towel_max_gray:.0f} (the towel)")
    if action == "grasp_towel" and exp.kind == "rigid":
        return verdict(False, "a towel grasp where no towel lies")
    if action == "none":
        return verdict(False, f"none: {plan.get('reason', '')}")
    if action in ("grasp_rigid", "push"):
        target = plan.get("target") or {}
        box = target.get("box3d") or {}
        height = float(box.get("extents", [0, 0, 0])[2]) if box else 0.0
        ok = height >= MIN_TARGET_HEIGHT_M
        return verdict(ok, f"{action} on {target.get('class')} standing {height * 1000:.0f} mm")
    return verdict(exp.kind == "mixed", action)


@dataclass(frozen=True)
class DetectionScore:
    """One frame's detections against issue 35's rules for real frames, which need no boxes
    drawn by a person: on a towel alone every box of an object class is false (``false_on_towel``),
    in a scene without a towel every covered-class box is (``covered_without_towel``) and so is
    every cloth-class box (``towel_without_towel``), and a towel frame must hold a towel-class
    box (``towel_found``; None on a frame without a towel or under a config without a cloth class)."""

    name: str
    kind: str
    boxes: tuple[tuple[str, float], ...]  # (class name, score) per detection, best first
    false_on_towel: int
    covered_without_towel: int
    towel_found: bool | None
    towel_without_towel: int = 0

    @property
    def false_positives(self) -> int:
        return self.false_on_towel + self.covered_without_towel + self.towel_without_towel

    @property
    def right(self) -> bool:
        return self.false_positives == 0 and self.towel_found is not False


def score_detections(classes: np.ndarray, scores: np.ndarray, exp: Expectation, cfg) -> DetectionScore:
    """Judge one frame's detections (``(N,)`` class ids in ``cfg.classes``' order and their
    scores) by the rules of :class:`DetectionScore`."""
    specs = [cfg.classes[int(c)] for c in classes]
    boxes = tuple((sp.name, round(float(s), 3)) for sp, s in zip(specs, scores))
    towel_frame = exp.kind in ("towel_only", "mixed")
    has_cloth_class = any(c.cloth for c in cfg.classes)
    return DetectionScore(
        name=exp.name,
        kind=exp.kind,
        boxes=boxes,
        false_on_towel=sum(1 for sp in specs if not sp.cloth) if exp.kind == "towel_only" else 0,
        covered_without_towel=sum(1 for sp in specs if sp.covered) if exp.kind == "rigid" else 0,
        towel_found=any(sp.cloth for sp in specs) if towel_frame and has_cloth_class else None,
        towel_without_towel=sum(1 for sp in specs if sp.cloth) if exp.kind == "rigid" else 0,
    )


def summary_rows(scores: list[RealScore]) -> list[tuple[str, int, int]]:
    """(group, right, of) per group, then ``all``."""
    groups = sorted({s.group for s in scores})
    rows = [(g, sum(s.right for s in scores if s.group == g), sum(1 for s in scores if s.group == g)) for g in groups]
    rows.append(("all", sum(s.right for s in scores), len(scores)))
    return rows


def contact_sheet(images: list[np.ndarray], columns: int = 4, width: int = 480) -> np.ndarray:
    """Overlays (H, W, 3) uint8 side by side, each scaled to ``width`` pixels wide."""
    import cv2

    tiles = []
    for im in images:
        h = int(round(im.shape[0] * width / im.shape[1]))
        tiles.append(cv2.resize(im, (width, h), interpolation=cv2.INTER_AREA))
    if not tiles:
        return np.zeros((1, width, 3), np.uint8)
    th = max(t.shape[0] for t in tiles)
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * th, columns * width, 3), np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * th : r * th + t.shape[0], c * width : (c + 1) * width] = t
    return sheet


def describe(score: RealScore) -> dict[str, Any]:
    return {"frame": score.name, "kind": score.kind, "group": score.group, "action": score.action, "right": score.right, "why": score.why}
