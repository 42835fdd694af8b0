"""Ground truth for synthetic frames, and the label files other detectors read.

**Boxes.** An object's ground-truth rotated box is the minimum-area rectangle of its
outline as the camera sees it: the eight corners of a box, or the cylinder of a can,
projected into the image (their convex hull is the object's silhouette), clipped to the
image when the object is cut by its border. (For a can this is the cylinder, not its
bounding box: under a tilted camera the box's corners stick out past what is seen.)
Convention of docs/conventions.md#rotated-boxes: ``(cx, cy, length, width, angle_deg)`` in pixels.

**Visibility.** ``visible_fraction`` = pixels of the object in the rendered instance map /
pixels its silhouette would cover if it were alone in the scene (the projected convex hull
of its mesh, counted with the same pixel-centre rule as the raycaster, inside the image).
An object under a towel showing at most ``covered_visible_fraction`` of itself (default 1.0:
any object a towel lies over, since grasping it would drag the cloth) is labelled
``covered_rectangle`` (boxes) or ``covered_cylinder`` (cans); otherwise its own class. Only
objects whose projected centre lies inside the image are labelled (``in_view``).

**Files.** Ultralytics YOLO-OBB: one line per box ``class x1 y1 x2 y2 x3 y3 x4 y4`` with the
corners normalised by the image width / height (clipped to [0, 1]). DOTA: one line per box
``x1 y1 x2 y2 x3 y3 x4 y4 classname difficult`` in pixels. Corner order is that of
:func:`mgbt.geometry.rbox.corners`. They are read by the one data-set reader,
:func:`mgbt.perception.data.parse_yolo_obb` / :func:`~mgbt.perception.data.parse_dota`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mgbt.geometry.rbox import corners, min_area_box
from mgbt.sim.outline import outline_hull
from mgbt.sim.scene import COVERED_CLASS, Camera, RigidObject, Scene

# ----------------------------------------------------------------------------- projection


def clip_polygon(poly: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon (k, 2) to the rectangle [x0, x1] x [y0, y1]."""
    pts = [tuple(p) for p in np.asarray(poly, float)]
    for axis, bound, keep_less in ((0, x0, False), (0, x1, True), (1, y0, False), (1, y1, True)):
        if not pts:
            break
        out = []
        n = len(pts)
        for i in range(n):
            a, b = pts[i], pts[(i + 1) % n]
            ina = a[axis] <= bound if keep_less else a[axis] >= bound
            inb = b[axis] <= bound if keep_less else b[axis] >= bound
            if ina:
                out.append(a)
            if ina != inb:
                t = (bound - a[axis]) / (b[axis] - a[axis])
                out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
        pts = out
    return np.array(pts, float).reshape(-1, 2)


def projected_outline(obj: RigidObject, camera: Camera) -> np.ndarray:
    """What the camera sees of an object's outline: convex hull (k, 2), pixels.

    Boxes: the eight corners projected. Cans: the cylinder itself (its two end circles,
    sampled finely: :meth:`~mgbt.sim.scene.RigidObject.outline_points`) projected, not its
    bounding box, whose corners stick out past the silhouette by up to a quarter of the
    diameter under a tilted camera. Any pose (toppled, leaning, rolled).
    """
    uv, _ = camera.project(obj.outline_points())
    return outline_hull(uv)


def object_rbox(obj: RigidObject, camera: Camera) -> np.ndarray | None:
    """Ground-truth rotated box (5,) of an object, clipped to the image; None when out of the image."""
    outline = clip_polygon(projected_outline(obj, camera), -0.5, -0.5, camera.width - 0.5, camera.height - 0.5)
    if len(outline) < 3:
        return None
    return min_area_box(outline)


def polygon_pixel_count(poly: np.ndarray, width: int, height: int) -> int:
    """Pixels whose centres (col, row) lie inside a convex polygon, within the image."""
    poly = np.asarray(poly, float)
    if len(poly) < 3:
        return 0
    c0 = max(int(np.ceil(poly[:, 0].min())), 0)
    c1 = min(int(np.floor(poly[:, 0].max())), width - 1)
    r0 = max(int(np.ceil(poly[:, 1].min())), 0)
    r1 = min(int(np.floor(poly[:, 1].max())), height - 1)
    if c1 < c0 or r1 < r0:
        return 0
    xs = np.arange(c0, c1 + 1, dtype=float)[None, :]
    ys = np.arange(r0, r1 + 1, dtype=float)[:, None]
    inside = np.ones((r1 - r0 + 1, c1 - c0 + 1), bool)
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    sign = 1.0 if area2 >= 0 else -1.0
    for i in range(len(poly)):
        ax, ay = poly[i]
        bx, by = poly[(i + 1) % len(poly)]
        inside &= sign * ((bx - ax) * (ys - ay) - (by - ay) * (xs - ax)) >= -1e-9
    return int(inside.sum())


def silhouette_pixels(obj: RigidObject, camera: Camera) -> int:
    """Pixels the object would cover if it were alone (projected mesh hull, pixel centres)."""
    from mgbt.sim.render import object_mesh

    v, _ = object_mesh(obj)
    uv, _ = camera.project(v.astype(np.float64))
    return polygon_pixel_count(outline_hull(uv), camera.width, camera.height)


# ----------------------------------------------------------------------------- annotation


@dataclass
class ObjectTruth:
    """Ground truth of one rigid object in one frame."""

    in_view: bool
    pixels_visible: int
    pixels_alone: int
    visible_fraction: float
    under_towel: int | None
    covered: bool
    label_class: str | None  # the class it is labelled with, None when not labelled
    rbox: np.ndarray | None  # (5,) when labelled
    difficult: bool


def annotate(
    scene: Scene,
    instance_ids: np.ndarray,
    towel_covers: Sequence[Sequence[int]],
    covered_visible_fraction: float = 1.0,
) -> list[ObjectTruth]:
    """Per-object truth from the clean instance map (see the module docstring).

    Args:
        scene: the scene.
        instance_ids: (H, W) int32 rendered instance ids.
        towel_covers: per towel, the objects it lies over (``TowelSurface.covers``).
        covered_visible_fraction: at or below this visible share, an object under a towel is covered.
    """
    cam = scene.camera
    W, H = cam.width, cam.height
    ids = instance_ids[(instance_ids >= 0) & (instance_ids < 1000)]
    counts = np.bincount(ids.ravel(), minlength=len(scene.objects)) if ids.size else np.zeros(len(scene.objects), int)
    under: dict[int, int] = {}
    for j, cov in enumerate(towel_covers):
        for k in cov:
            under.setdefault(int(k), j)
    out = []
    for k, obj in enumerate(scene.objects):
        uv, z = cam.project(obj.center[None])
        in_view = bool(z[0] > 0 and 0 <= uv[0, 0] <= W - 1 and 0 <= uv[0, 1] <= H - 1)
        alone = silhouette_pixels(obj, cam)
        vis = int(counts[k]) if k < len(counts) else 0
        frac = float(min(vis / alone, 1.0)) if alone > 0 else 0.0
        ut = under.get(k)
        covered = ut is not None and frac <= covered_visible_fraction
        label = None
        box = None
        difficult = False
        if in_view and alone > 0:
            if covered:
                label = COVERED_CLASS[obj.shape]
            elif frac >= 0.05:
                label = obj.cls
                difficult = frac < 0.5  # mostly hidden by neighbours or cut by the border
            if label is not None:
                box = object_rbox(obj, cam)
                if box is None or box[3] < 1.0:
                    label, box = None, None
        out.append(
            ObjectTruth(
                in_view=in_view,
                pixels_visible=vis,
                pixels_alone=alone,
                visible_fraction=frac,
                under_towel=ut,
                covered=bool(covered),
                label_class=label,
                rbox=box,
                difficult=difficult,
            )
        )
    return out


#: fewer visible pixels than this and a towel is not labelled (a sliver under an object or
#: at the image's border says nothing a detector could learn)
TOWEL_LABEL_MIN_PIXELS = 64


def visible_rbox(instance_ids: np.ndarray, instance_id: int, min_pixels: int = TOWEL_LABEL_MIN_PIXELS) -> np.ndarray | None:
    """The minimum-area rotated box (5,) covering every pixel (whole squares, not only their
    centres) where the instance map shows ``instance_id``: a towel's visible part, whatever
    lies over it and wherever the image border cuts it; None below ``min_pixels`` pixels.

    Args:
        instance_ids: (H, W) int rendered instance ids.
        instance_id: the id to box (a towel's ``1000 + j``).
    """
    import cv2

    mask = (np.asarray(instance_ids) == instance_id).astype(np.uint8)
    if int(mask.sum()) < min_pixels:
        return None
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    centres = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)  # (col, row)
    # the outline's pixel centres, each grown to its square's four corners
    corners_ = (centres[:, None, :] + np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])[None]).reshape(-1, 2)
    return min_area_box(corners_)


# ----------------------------------------------------------------------------- label files


def _fmt(x: float, nd: int) -> str:
    s = f"{x:.{nd}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def format_yolo_obb(rboxes: np.ndarray, classes: np.ndarray, width: int, height: int) -> str:
    """YOLO-OBB label text: ``class x1 y1 ... x4 y4`` normalised, clipped to [0, 1]."""
    rboxes = np.asarray(rboxes, float).reshape(-1, 5)
    lines = []
    if len(rboxes):
        c = corners(rboxes)
        c[..., 0] /= width
        c[..., 1] /= height
        c = np.clip(c, 0.0, 1.0)
        for cls, q in zip(np.asarray(classes).ravel(), c):
            lines.append(" ".join([str(int(cls))] + [_fmt(v, 6) for v in q.ravel()]))
    return "".join(line + "\n" for line in lines)


def format_dota(
    rboxes: np.ndarray, classes: np.ndarray, names: Sequence[str], difficult: Sequence[bool] | None = None
) -> str:
    """DOTA label text: ``x1 y1 ... x4 y4 classname difficult`` in pixels."""
    rboxes = np.asarray(rboxes, float).reshape(-1, 5)
    lines = []
    if len(rboxes):
        c = corners(rboxes)
        diff = list(difficult) if difficult is not None else [False] * len(rboxes)
        for cls, q, dflag in zip(np.asarray(classes).ravel(), c, diff):
            lines.append(" ".join([_fmt(v, 2) for v in q.ravel()] + [names[int(cls)], "1" if dflag else "0"]))
    return "".join(line + "\n" for line in lines)
