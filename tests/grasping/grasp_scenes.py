"""Named constructed scenes of the grasping tests, rendered once and cached.

Each returns ``(camera, depth, detections, boxes)``; world frame z up, table z = 0.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from tests.grasping.grasp_tabletop import BoxSpec, Camera, detections_for, render, ridge_field, rbox_of_points
from mgbt.detections import Detections

TILTS = (0.0, 35.0)


def _scene(tilt, boxes, heightfield=None, extra=None):
    cam = Camera(tilt_deg=tilt)
    depth = render(cam, boxes, heightfield)
    det = detections_for(cam, boxes)
    if extra is not None:
        det = Detections(
            np.concatenate([det.rboxes, extra.rboxes]),
            np.concatenate([det.classes, extra.classes]),
            np.concatenate([det.scores, extra.scores]),
        )
    return cam, depth, det, boxes


@lru_cache(maxsize=None)
def isolated(tilt: float):
    return _scene(tilt, [BoxSpec(0.02, 0.01, 0.10, 0.04, 0.05, 30.0, cls=0, score=0.9)])


@lru_cache(maxsize=None)
def side_by_side_shifted(tilt: float):
    """A beside B (1 cm gap), B shifted half a length: A's centre sample collides, P_c - 0.3 h_r is free."""
    return _scene(
        tilt,
        [
            BoxSpec(0.0, 0.0, 0.10, 0.04, 0.05, 0.0, cls=0, score=0.9),
            BoxSpec(0.05, 0.05, 0.10, 0.04, 0.05, 0.0, cls=0, score=0.8),
        ],
    )


@lru_cache(maxsize=None)
def pair_and_free(tilt: float):
    """A and B aligned side by side (1 cm gap): every sample collides; C (lower score) is free."""
    return _scene(
        tilt,
        [
            BoxSpec(0.0, 0.0, 0.10, 0.04, 0.05, 0.0, cls=0, score=0.9),
            BoxSpec(0.0, 0.05, 0.10, 0.04, 0.05, 0.0, cls=0, score=0.8),
            BoxSpec(-0.02, -0.12, 0.08, 0.035, 0.04, 80.0, cls=1, score=0.7),
        ],
    )


@lru_cache(maxsize=None)
def too_wide(tilt: float):
    """1.5 w = 0.09 m and 1.2 h = 0.096 m both exceed the 0.085 m opening."""
    return _scene(tilt, [BoxSpec(0.0, 0.0, 0.08, 0.06, 0.04, 20.0, cls=1, score=0.9)])


@lru_cache(maxsize=None)
def can_6cm(tilt: float):
    """A 6 cm can lying on its side (its box: 12 x 6 x 6 cm): 1.5 w = 0.09 m is over the
    0.085 m opening, 6 + 2 x 1 cm clearance fits; rotated 1.2 h = 0.144 m is over either way."""
    return _scene(tilt, [BoxSpec(0.01, -0.01, 0.12, 0.06, 0.06, 40.0, cls=2, score=0.9)])


@lru_cache(maxsize=None)
def too_wide_to_clamp(tilt: float):
    """1.5 w = 0.117 m and 1.2 h = 0.0984 m are over the limit, and so are w + 2 x 5 mm and h + 2 x 5 mm."""
    return _scene(tilt, [BoxSpec(0.0, 0.0, 0.082, 0.078, 0.04, 20.0, cls=1, score=0.9)])


def _grid(rows, cols, gap_across, gap_along, length=0.06, width=0.03, height=0.04, yaw=0.0):
    boxes = []
    a = math.radians(yaw)
    ax, ay = math.cos(a), math.sin(a)
    k = 0
    for r in range(rows):
        for c in range(cols):
            along = (c - (cols - 1) / 2) * (length + gap_along)
            across = (r - (rows - 1) / 2) * (width + gap_across)
            x = along * ax - across * ay
            y = along * ay + across * ax
            boxes.append(BoxSpec(x, y, length, width, height, yaw, cls=0, score=0.9 - 0.01 * k))
            k += 1
    return boxes


@lru_cache(maxsize=None)
def ring(tilt: float):
    """Three boxes side by side (8 mm gaps): every plain grasp collides, the ends are free."""
    return _scene(tilt, _grid(3, 1, 0.008, 0.0, yaw=10.0))


@lru_cache(maxsize=None)
def tight_ring(tilt: float):
    """A 3 x 3 pack (8 mm gaps both ways): plain and rotated grasps all collide -> push."""
    return _scene(tilt, _grid(3, 3, 0.008, 0.008, yaw=10.0))


RIDGE = (0.02, -0.01, 25.0, 0.14, 0.018, 0.007)  # x, y, yaw, length, height, sigma


@lru_cache(maxsize=None)
def towel_one_ridge(tilt: float):
    return _scene(tilt, [], ridge_field(0.012, [RIDGE]))


@lru_cache(maxsize=None)
def towel_ridge_beside_tall_box(tilt: float):
    """The one ridge, and a tall detected box 80 mm across it: clear of the fingers and of the
    exclusion margin, under the hand's body (13 cm wide along the closing axis, 9 cm up)."""
    x, y, yaw = RIDGE[:3]
    a = math.radians(yaw)
    across = np.array([-math.sin(a), math.cos(a)])
    cx, cy = np.array([x, y]) + 0.080 * across
    tall = BoxSpec(float(cx), float(cy), 0.04, 0.03, 0.15, yaw, cls=1, score=0.95)
    return _scene(tilt, [tall], ridge_field(0.012, [RIDGE]))


@lru_cache(maxsize=None)
def towel_two_ridges(tilt: float):
    small = (-0.06, 0.08, 100.0, 0.08, 0.010, 0.006)
    return _scene(tilt, [], ridge_field(0.012, [RIDGE, small]))


@lru_cache(maxsize=None)
def towel_flat(tilt: float):
    return _scene(tilt, [], ridge_field(0.012, []))


HIDDEN = BoxSpec(-0.05, 0.0, 0.10, 0.05, 0.04, 0.0, cls=3, score=0.95)


def _over_box_field(ridges, base=0.012, thickness=0.006):
    towel = ridge_field(base, ridges)
    b = HIDDEN

    def f(x, y):
        z = towel(x, y)
        # A draped plateau over the hidden box, falling off over 1.5 cm.
        dx = np.maximum(np.abs(x - b.x) - 0.5 * b.length, 0.0)
        dy = np.maximum(np.abs(y - b.y) - 0.5 * b.width, 0.0)
        d = np.hypot(dx, dy)
        drape = (b.height + thickness) * np.clip(1.0 - d / 0.015, 0.0, 1.0)
        return np.where(z > 0, np.maximum(z, drape), z)

    return f


@lru_cache(maxsize=None)
def towel_over_box(tilt: float, near_only: bool = False):
    """A towel over a hidden box (detected as covered_rectangle); a tall ridge runs 1.5 cm
    beside the box (within the margin), a smaller one far away (unless ``near_only``)."""
    near = (-0.05, 0.0 + 0.025 + 0.015, 0.0, 0.10, 0.02, 0.006)
    far = (0.09, 0.02, 70.0, 0.09, 0.012, 0.006)
    ridges = [near] if near_only else [near, far]
    cam = Camera(tilt_deg=tilt)
    f = _over_box_field(ridges)
    depth = render(cam, [], f, hf_zmax=0.08)
    b = HIDDEN
    r = rbox_of_points(cam, b.corners(0.0, b.height + 0.006))
    det = Detections(r[None], np.array([b.cls]), np.array([b.score]))
    return cam, depth, det, [b]


# ----------------------------------------------------------------------------- push placement


@lru_cache(maxsize=None)
def boxed_in(tilt: float):
    """The 3 x 3 pack of ``tight_ring`` (8 mm gaps) with the centre box first and best
    scored: every grasp collides, and the closed fingers fit behind it on no side -> none."""
    boxes = _grid(3, 3, 0.008, 0.008, yaw=10.0)
    centre = boxes.pop(4)
    centre.score = 0.95
    return _scene(tilt, [centre] + boxes)


PUSHED = BoxSpec(0.0, 0.01, 0.10, 0.04, 0.05, 30.0, cls=0, score=0.9)


@lru_cache(maxsize=None)
def neighbour_behind(tilt: float, gap: float):
    """``PUSHED`` (yaw 30 deg, so its canonical main axis n is the yaw's) and a lower-scored
    box ``gap`` beyond its +n end face: right where the paper's push (along -n) starts."""
    a = PUSHED.axis
    off = 0.5 * PUSHED.length + gap + 0.03
    nb = BoxSpec(PUSHED.x + off * a[0], PUSHED.y + off * a[1], 0.06, 0.04, 0.05, 30.0, cls=1, score=0.5)
    return _scene(tilt, [PUSHED, nb])


@lru_cache(maxsize=None)
def narrow_between(tilt: float):
    """A narrow box (16 mm wide: the closed fingers are 22 mm) between two boxes 2 mm from
    its long sides, all as long: along the main axis the pusher starts free but its sides
    sweep through the neighbours; across, it does not fit behind."""
    # along world y: the camera tilts about world x, so it sees no neighbour's side face
    # inside the narrow box's detection (which would widen its lifted box)
    boxes = [BoxSpec(0.0, 0.0, 0.10, 0.016, 0.03, 90.0, cls=0, score=0.9)]
    for sign in (-1.0, 1.0):
        boxes.append(BoxSpec(sign * (0.008 + 0.002 + 0.02), 0.0, 0.10, 0.04, 0.04, 90.0, cls=1, score=0.5))
    return _scene(tilt, boxes)


@lru_cache(maxsize=None)
def straddled_pair(tilt: float):
    """A and B side by side, touching, and a third detection laid across both (a false
    positive of a detector, lower score): only it has room for the fingers."""
    cam = Camera(tilt_deg=tilt)
    across = detections_for(cam, [BoxSpec(0.0, 0.015, 0.06, 0.062, 0.04, 0.0, cls=1, score=0.4)])
    return _scene(
        tilt,
        [
            BoxSpec(0.0, 0.0, 0.06, 0.03, 0.04, 0.0, cls=1, score=0.9),
            BoxSpec(0.0, 0.03, 0.06, 0.03, 0.04, 0.0, cls=1, score=0.8),
        ],
        extra=across,
    )
