"""Training augmentation of a sample's image and boxes, keeping the boxes exact: flips, quarter
turns, a small zoom and shift are one affine map (:func:`augment_affine`) applied to the image
(``cv2.warpAffine``) and to the box corners (:func:`warp_boxes`); boxes mostly outside the
canvas are dropped (:func:`_visible`). The photometric part (noise, an offset and a tilt on the
depth channel, a gain/offset on the colour channels) changes no box and is
:class:`mgbt.perception.torch_dataset.ObbDataset`'s.
"""

from __future__ import annotations

import numpy as np

from mgbt.geometry.iou import intersection_area_pairs
from mgbt.geometry.rbox import corners, from_corners

__all__ = ["augment_affine", "warp_boxes"]


_QUARTER = [np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([[0.0, -1.0], [1.0, 0.0]])]


def augment_affine(
    hw: tuple[int, int],
    canvas: int,
    rng: np.random.Generator | None,
    flip: float = 0.5,
    rot90: bool = True,
    scale: float = 0.15,
    shift: float = 0.08,
    zoom: float | None = None,
) -> np.ndarray:
    """The 2x3 affine map from image pixels into the model canvas.

    Centres the image in the ``canvas x canvas`` square; with ``rng``, random flips, a
    quarter turn, a zoom ``1 +- scale`` (or ``zoom``, drawn by the caller) and a shift up to
    ``shift * canvas`` (plus, along a side where the image is larger than the canvas, up to
    the overhang). Pixel centres map to pixel centres (``cv2.warpAffine``'s convention).
    """
    h, w = hw
    L = np.eye(2)
    s, dx, dy = 1.0, 0.0, 0.0
    if rng is not None:
        if rng.random() < flip:
            L = np.array([[-1.0, 0.0], [0.0, 1.0]]) @ L
        if rng.random() < flip:
            L = np.array([[1.0, 0.0], [0.0, -1.0]]) @ L
        if rot90:
            k = int(rng.integers(4))
            R = np.linalg.matrix_power(_QUARTER[1], k)
            L = R @ L
        s = 1.0 + float(rng.uniform(-scale, scale))
        if zoom is not None:
            s = float(zoom)
        # an image larger than the canvas (held to a metric scale) is cropped: the shift
        # reaches every part of it over the epochs (the zoom's overhang is not counted, so
        # images that fit keep the shift they always had)
        room = np.maximum(0.0, (np.abs(L) @ np.array([w, h], float) - canvas) / 2.0)
        dx = float(rng.uniform(-shift, shift)) * canvas if room[0] == 0 else float(rng.uniform(-1.0, 1.0)) * (shift * canvas + room[0])
        dy = float(rng.uniform(-shift, shift)) * canvas if room[1] == 0 else float(rng.uniform(-1.0, 1.0)) * (shift * canvas + room[1])
    L = s * L
    c_in = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    c_out = np.array([(canvas - 1) / 2.0 + dx, (canvas - 1) / 2.0 + dy])
    t = c_out - L @ c_in
    return np.concatenate([L, t[:, None]], axis=1)


def warp_boxes(boxes: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Apply a 2x3 affine (similarity) to rotated boxes: corners mapped, box refitted."""
    if len(boxes) == 0:
        return np.zeros((0, 5))
    c = corners(boxes)  # (N, 4, 2)
    c2 = c @ M[:, :2].T + M[:, 2]
    return from_corners(c2)


def _visible(boxes: np.ndarray, canvas: int, min_visible: float) -> np.ndarray:
    if len(boxes) == 0:
        return np.zeros((0,), bool)
    frame = np.tile([[(canvas - 1) / 2.0, (canvas - 1) / 2.0, canvas, canvas, 0.0]], (len(boxes), 1))
    inter = intersection_area_pairs(boxes, frame)
    area = np.maximum(boxes[:, 2] * boxes[:, 3], 1e-9)
    inside = (boxes[:, 0] >= 0) & (boxes[:, 0] < canvas) & (boxes[:, 1] >= 0) & (boxes[:, 1] < canvas)
    return inside & (inter / area >= min_visible)
