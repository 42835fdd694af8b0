"""Label files of the two text formats, YOLO-OBB (``labels/``) and DOTA (``labelTxt/``), parsed
into rotated boxes in image pixels (``(cx, cy, length, width, angle)``, canonical: see
:func:`mgbt.geometry.rbox.normalize`) and the config's class indices.

Every problem is one :class:`~mgbt.errors.MgbtError` line ``"<path>:<line>: <problem>"``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError
from mgbt.geometry.rbox import from_corners, normalize

__all__ = ["parse_yolo_obb", "parse_dota"]


def parse_yolo_obb(path: Path, hw: tuple[int, int], num_classes: int, cmap: dict[int, int] | None = None):
    """A YOLO-OBB label file: ``(boxes (N, 5) pixels, classes (N,) config indices)``.

    ``class x1 y1 x2 y2 x3 y3 x4 y4`` with corners divided by the image width and height
    (``hw``); ``cmap`` maps data.yaml's class indices to the config's.

    Raises:
        MgbtError: ``"<path>:<line>: <problem>"``.
    """
    h, w = hw
    boxes, classes = [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 9:
            raise MgbtError(f"{path}:{k}: expected 'class x1 y1 x2 y2 x3 y3 x4 y4', got {len(parts)} fields")
        try:
            cf = float(parts[0])
            xy = np.array([float(v) for v in parts[1:]], np.float64).reshape(4, 2)
        except (ValueError, OverflowError):
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not (math.isfinite(cf) and cf == int(cf)):
            raise MgbtError(f"{path}:{k}: class {parts[0]} is not a class index (0, 1, ...)")
        c = int(cf)
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        if xy.min() < -0.5 or xy.max() > 1.5:
            raise MgbtError(
                f"{path}:{k}: coordinates must be normalised to [0, 1] (divided by the image's width and height), "
                f"got {xy.min():g}..{xy.max():g}"
            )
        if cmap is not None:
            if c not in cmap:
                raise MgbtError(f"{path}:{k}: class {c} is not in data.yaml's names")
            c = cmap[c]
        if not 0 <= c < num_classes:
            raise MgbtError(f"{path}:{k}: class {c} is not in the config's {num_classes} classes")
        xy[:, 0] *= w
        xy[:, 1] *= h
        boxes.append(_box(path, k, xy))
        classes.append(c)
    return _pack(boxes, classes)


def parse_dota(path: Path, class_names: Sequence[str], cmap_names: Sequence[str] | None = None):
    """A DOTA label file: ``(boxes (N, 5) pixels, classes (N,) config indices, difficult (N,) bool)``.

    ``x1 y1 ... x4 y4 classname [difficult]``; ``imagesource:`` / ``gsd:`` header lines are
    skipped. Class names are the config's (``cmap_names``, data.yaml's names, only says which
    names the data set declares).

    Raises:
        MgbtError: ``"<path>:<line>: <problem>"``.
    """
    boxes, classes, difficult = [], [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts or parts[0].startswith(("imagesource", "gsd")):
            continue
        if len(parts) not in (9, 10):
            raise MgbtError(f"{path}:{k}: expected 'x1 y1 ... x4 y4 class [difficult]', got {len(parts)} fields")
        try:
            xy = np.array([float(v) for v in parts[:8]], np.float64).reshape(4, 2)
        except (ValueError, OverflowError):
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        name = parts[8]
        if name not in class_names:
            raise MgbtError(f"{path}:{k}: class {name!r} is not in the config's classes")
        if cmap_names is not None and name not in cmap_names:
            raise MgbtError(f"{path}:{k}: class {name!r} is not in data.yaml's names")
        boxes.append(_box(path, k, xy))
        classes.append(list(class_names).index(name))
        difficult.append(len(parts) == 10 and parts[9] not in ("0", "false", "False"))
    b, c = _pack(boxes, classes)
    return b, c, np.asarray(difficult, bool)


def _box(path: Path, k: int, xy: np.ndarray) -> np.ndarray:
    """The rotated box of one label's four corners; a point or a line is no box."""
    b = from_corners(xy)
    if not (np.isfinite(b).all() and b[3] > 1e-6):
        raise MgbtError(f"{path}:{k}: degenerate box (its four corners enclose no area)")
    return b


def _label_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise MgbtError(f"{path}: not a text file (UTF-8)") from None
    except OSError as exc:
        raise MgbtError(f"{path}: cannot read ({exc.strerror or type(exc).__name__})") from None


def _pack(boxes, classes):
    if not len(boxes):
        return np.zeros((0, 5)), np.zeros((0,), np.int64)
    return normalize(np.stack(boxes)), np.asarray(classes, np.int64)
