"""The towel mask: a per-cell towel probability the detector gives beside its boxes.

A towel's visible part is a poor thing to box: folded, draped over what it covers, cut by
the image's edge, often squarish (a rotated box of it is ambiguous by 90°, which ArIOU
scores as a miss). Trained as a rotated-box class (``detector.cloth_anchors``), the towel
reached AP50 0.29 on held-out synthetic frames and no box on the real towel frames
(docs/results.md). A mask asks only "is this pixel towel", which a fold, a drape and a
cut edge all answer plainly.

:class:`~mgbt.perception.model.TowelHead` reads the network's three conv-set outputs at
the finest stride (the coarser ones repeated) and gives one logit a cell. :mod:`mgbt.perception.train_towel`
trains it on a frozen network, so the weights' boxes are those of the file it was added
to, bit for bit. The detector turns the probability into towel detections
(:func:`towel_regions`: a rotated box of each connected part, its mean probability the
score): the towel class, never a target, evidence of cloth where
``towel.cloth.detected_share`` is set (default: reported only). This module is numpy and cv2 only: planning
on ONNX Runtime imports no torch.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cell_shares", "window_probability", "towel_regions"]


def cell_shares(mask: np.ndarray, lb, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """A training target: per cell of the letterboxed canvas, the share of its pixels that
    are towel, and the share that is image (not padding).

    Args:
        mask: (H, W) bool, towel pixels of the original image.
        lb: its :class:`~mgbt.perception.encode.Letterbox` (canvas a multiple of ``stride``).
        stride: the cell size in canvas pixels.

    Returns:
        ``(target, valid)``: (canvas_h/stride, canvas_w/stride) float32 each, in [0, 1].
    """
    import cv2

    gh, gw = lb.canvas_h // stride, lb.canvas_w // stride
    can = np.zeros((lb.canvas_h, lb.canvas_w), np.float32)
    valid = np.zeros_like(can)
    m = mask.astype(np.float32)
    if m.shape != (lb.new_h, lb.new_w):
        m = cv2.resize(m, (lb.new_w, lb.new_h), interpolation=cv2.INTER_AREA)
    can[lb.oy : lb.oy + lb.new_h, lb.ox : lb.ox + lb.new_w] = m
    valid[lb.oy : lb.oy + lb.new_h, lb.ox : lb.ox + lb.new_w] = 1.0
    return (
        can.reshape(gh, stride, gw, stride).mean(axis=(1, 3)),
        valid.reshape(gh, stride, gw, stride).mean(axis=(1, 3)),
    )


def window_probability(
    logits: np.ndarray, window: tuple[int, int, int, int], lb, stride: int, image_hw: tuple[int, int]
) -> np.ndarray:
    """The towel probability of one network window, in the original image's pixels.

    Args:
        logits: (gh, gw) float32 towel logits of the window's cells (padding cells beyond
            the window are cut off).
        window: ``(x0, y0, x1, y1)`` of the window in ``lb``'s canvas, on the cell grid.
        lb: the canvas's letterbox.
        stride: the cell size.
        image_hw: ``(H, W)`` of the original image.

    Returns:
        (H, W) float32 in [0, 1]: 0 where the window did not look.
    """
    import cv2

    x0, y0, x1, y1 = window
    cells = logits[: (y1 - y0) // stride, : (x1 - x0) // stride].astype(np.float32)
    prob = 1.0 / (1.0 + np.exp(-np.clip(cells, -30.0, 30.0)))
    can = np.zeros((lb.canvas_h, lb.canvas_w), np.float32)
    can[y0:y1, x0:x1] = cv2.resize(prob, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
    img = can[lb.oy : lb.oy + lb.new_h, lb.ox : lb.ox + lb.new_w]
    h, w = image_hw
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR)


def towel_regions(
    prob: np.ndarray, threshold: float, min_area_px: float, max_side: int = 160
) -> tuple[np.ndarray, np.ndarray]:
    """The towels a probability map shows: one rotated box a connected part (8-connected)
    of the pixels at or over ``threshold`` that holds ``min_area_px`` pixels.

    The parts are found on the map area-resampled to at most ``max_side`` pixels a side
    (the mask has one value a network cell, 8-16 image pixels: finer finds nothing more, and
    a 640x480 map took 23 ms where this takes 1-2).

    Args:
        prob: (H, W) float32 towel probability.
        threshold: probability a towel pixel reaches.
        min_area_px: smaller parts (in the map's own pixels) are left out.
        max_side: the longest side the parts are found at.

    Returns:
        ``(boxes, scores)``: (N, 5) float64 rotated boxes in the map's pixels (the part's
        minimum-area rectangle, docs/conventions.md#rotated-boxes) and (N,) float64 mean
        probabilities over the part, best first.
    """
    import cv2

    from mgbt.geometry.rbox import min_area_box_of_hull

    h, w = prob.shape
    f = max(1.0, max(h, w) / float(max_side))
    sw, sh = max(1, int(round(w / f))), max(1, int(round(h / f)))
    small = prob.astype(np.float32) if (sw, sh) == (w, h) else cv2.resize(prob.astype(np.float32), (sw, sh), interpolation=cv2.INTER_AREA)
    sx, sy = w / sw, h / sh
    n, lab, stats, _ = cv2.connectedComponentsWithStats((small >= threshold).astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros((0, 5)), np.zeros(0)
    means = np.bincount(lab.ravel(), weights=small.ravel(), minlength=n) / np.maximum(stats[:, cv2.CC_STAT_AREA], 1)
    corners = np.array([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)])
    boxes, scores = [], []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] * sx * sy < min_area_px:
            continue
        x0, y0, bw, bh = (int(v) for v in stats[k, :4])
        part = (lab[y0 : y0 + bh, x0 : x0 + bw] == k).astype(np.uint8)
        contours, _ = cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64) + (x0, y0)
        # pixel centres -> the part's outer edge (half a pixel out), then -> the map's pixels
        edge = (pts[:, None, :] + corners[None]).reshape(-1, 2)
        edge = (edge + 0.5) * (sx, sy) - 0.5
        # a part is at least one pixel: its edge's hull has four corners or more (cv2's hull, not
        # qhull: scipy's import alone is 1.7 s of a cold plan)
        hull = cv2.convexHull(edge.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        boxes.append(min_area_box_of_hull(hull))
        scores.append(float(means[k]))
    if not boxes:
        return np.zeros((0, 5)), np.zeros(0)
    order = np.argsort(scores, kind="stable")[::-1]
    return np.asarray(boxes, np.float64).reshape(-1, 5)[order], np.asarray(scores, np.float64)[order]
