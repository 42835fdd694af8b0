"""Small constructed frames for the executive's tests (no simulator, no fixtures needed).

A camera looks straight down at a table 0.7 m away (640x480, f = 600 px, 1.2 mm a pixel
on the table). Boxes are drawn by their top faces; towels as height fields with ridges.
Every frame is deterministic and carries ``gt_rboxes`` / ``gt_classes`` so that
``--detector labels`` plans from it.

Layouts (what the default tree should do with them):

* ``apart``     two boxes far apart                      -> grasp_rigid, branch rigid
* ``crowded``   box 0 squeezed between two others, box 3 alone
                                                         -> failed attempts, then rigid
* ``rotate90``  three short boxes in a row                -> rigid_rotated
* ``push``      three toothpastes side by side            -> push
* ``boxed_in``  a 3 x 3 pack, the centre box first: every grasp collides and the
                closed fingers fit behind it on no side   -> none (no free push)
* ``towel``     a towel with one ridge, nothing detected  -> towel_only
* ``covered``   a towel over a box (covered_rectangle)    -> towel_covered
* ``empty``     a bare table                              -> none
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

H, W = 480, 640
F = 600.0
TABLE_Z = 0.7
K = np.array([[F, 0.0, (W - 1) / 2], [0.0, F, (H - 1) / 2], [0.0, 0.0, 1.0]])

# class ids (docs/conventions.md#classes)
TOOTHPASTE, BOX, CAN, COVERED_RECT, COVERED_CYL = range(5)

LAYOUTS = ("apart", "crowded", "rotate90", "push", "boxed_in", "towel", "covered", "empty")
EXPECTED = {
    "apart": ("grasp_rigid", "rigid"),
    "crowded": ("grasp_rigid", "rigid"),
    "rotate90": ("grasp_rigid", "rigid_rotated"),
    "push": ("push", "push"),
    "boxed_in": ("none", "none"),
    "towel": ("grasp_towel", "towel_only"),
    "covered": ("grasp_towel", "towel_covered"),
    "empty": ("none", "none"),
}


def _rays() -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return (u - K[0, 2]) / F, (v - K[1, 2]) / F


def _box(depth: np.ndarray, rgb: np.ndarray, cx: float, cy: float, length: float, width: float, height: float,
         yaw_deg: float, colour: tuple[int, int, int]) -> np.ndarray:
    """Draw a box's top face; return its rotated box (px) as the camera sees the top."""
    z = TABLE_Z - height
    rx, ry = _rays()
    x, y = rx * z, ry * z
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    a = (x - cx) * c + (y - cy) * s
    b = -(x - cx) * s + (y - cy) * c
    inside = (np.abs(a) <= length / 2) & (np.abs(b) <= width / 2) & (z < depth)
    depth[inside] = z
    rgb[inside] = colour
    return np.array([F * cx / z + K[0, 2], F * cy / z + K[1, 2], F * length / z, F * width / z, yaw_deg % 180.0])


def _towel(depth: np.ndarray, rgb: np.ndarray, cx: float, cy: float, size: float, ridge_yaw: float,
           ridge_offset: float = 0.0, bumps: tuple = ()) -> None:
    """A towel lying flat (8 mm of terry, its border a hem on the table) with one ridge
    (12 mm) and optional bumps over boxes. (Not a 15 mm slab with vertical sides: that reads
    as a flat box, and towels are seen, not assumed: mgbt.grasping.segments.)"""
    rx, ry = _rays()
    x, y = rx * TABLE_Z, ry * TABLE_Z
    inside = (np.abs(x - cx) <= size / 2) & (np.abs(y - cy) <= size / 2)
    c, s = math.cos(math.radians(ridge_yaw)), math.sin(math.radians(ridge_yaw))
    d = -(x - cx) * s + (y - cy) * c - ridge_offset
    along = (x - cx) * c + (y - cy) * s
    h = 0.008 + 0.012 * np.exp(-(d**2) / (2 * 0.008**2)) * (np.abs(along) < 0.1)
    for (bx, by, bl, bw, bh) in bumps:
        over = (np.abs(x - bx) <= bl / 2 + 0.01) & (np.abs(y - by) <= bw / 2 + 0.01)
        h = np.where(over, np.maximum(h, bh + 0.006), h)
    z = TABLE_Z - h
    sel = inside & (z < depth)
    depth[sel] = z[sel]
    shade = (235 - 900 * (h - 0.008)).clip(150, 240).astype(np.uint8)
    rgb[sel] = np.stack([shade[sel]] * 3, axis=1)


def make_frame(layout: str, path: Path, with_base: bool = False) -> Path:
    """Write the frame of ``layout`` to ``path`` (an .npz) and return the path."""
    from mgbt.frame import save_frame

    depth = np.full((H, W), TABLE_Z, np.float64)
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:] = (120, 100, 80)
    boxes: list[np.ndarray] = []
    classes: list[int] = []

    def add(cls: int, *args, colour=(205, 185, 140)) -> None:
        boxes.append(_box(depth, rgb, *args, colour=colour))
        classes.append(cls)

    if layout == "apart":
        add(TOOTHPASTE, -0.08, -0.02, 0.19, 0.045, 0.035, 20.0, colour=(230, 230, 240))
        add(BOX, 0.12, 0.06, 0.08, 0.05, 0.04, 100.0, colour=(190, 170, 120))
    elif layout == "crowded":
        # box 0 between two neighbours along its long sides; box 3 alone
        add(BOX, -0.06, 0.0, 0.10, 0.05, 0.04, 90.0, colour=(205, 185, 140))
        add(BOX, -0.06 - 0.053, 0.0, 0.10, 0.05, 0.04, 90.0, colour=(170, 160, 150))
        add(BOX, -0.06 + 0.053, 0.0, 0.10, 0.05, 0.04, 90.0, colour=(150, 150, 170))
        add(TOOTHPASTE, 0.15, 0.05, 0.19, 0.045, 0.035, 170.0, colour=(230, 230, 240))
    elif layout == "rotate90":
        # three short boxes in a row: every plain grasp has a neighbour under a finger,
        # the rotated grasp of the first (opening 1.2 x 60 mm = 72 mm) closes on free ends
        for i, dy in enumerate((0.0, -0.048, 0.048)):
            add(BOX, 0.0, dy, 0.06, 0.045, 0.04, 0.0, colour=(200 - 20 * i, 180, 140 + 20 * i))
    elif layout == "push":
        for i, dy in enumerate((-0.047, 0.0, 0.047)):
            add(TOOTHPASTE, 0.0, dy, 0.19, 0.045, 0.035, 0.0, colour=(235, 235 - 15 * i, 225))
    elif layout == "boxed_in":
        # 8 mm gaps: narrower than a finger (every grasp collides) and than the pusher
        # (the closed fingers, 20 mm, plus 10 mm clearance behind the object's face)
        cells = [(0, 0)] + [(i, j) for j in (-1, 0, 1) for i in (-1, 0, 1) if (i, j) != (0, 0)]
        for k, (i, j) in enumerate(cells):
            add(BOX, i * (0.06 + 0.008), j * (0.03 + 0.008), 0.06, 0.03, 0.04, 0.0, colour=(205 - 8 * k, 185, 140 + 8 * k))
    elif layout == "towel":
        _towel(depth, rgb, 0.0, 0.0, 0.3, 30.0)
    elif layout == "covered":
        _towel(depth, rgb, 0.0, 0.0, 0.32, 90.0, ridge_offset=-0.09, bumps=((-0.05, 0.0, 0.10, 0.05, 0.03),))
        z = TABLE_Z - 0.036
        boxes.append(np.array([F * -0.05 / z + K[0, 2], K[1, 2], F * 0.12 / z, F * 0.07 / z, 0.0]))
        classes.append(COVERED_RECT)
    elif layout == "empty":
        pass
    else:
        raise ValueError(f"unknown layout {layout!r}")
    extra = {}
    if with_base:
        T = np.eye(4)
        T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        T[:3, 3] = [0.5, 0.0, 0.9]
        extra["T_base_camera"] = T
    gt = np.asarray(boxes, dtype=np.float32).reshape(-1, 5)
    return save_frame(
        path,
        depth=depth.astype(np.float32),
        K=K,
        rgb=rgb,
        gt_rboxes=gt,
        gt_classes=np.asarray(classes, dtype=np.int64),
        **extra,
    )
