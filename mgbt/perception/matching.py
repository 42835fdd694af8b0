"""Greedy VOC matching of detections to ground truth, one class at a time: what mAP
(:mod:`mgbt.perception.evaluate`) and the per-class score thresholds
(:mod:`mgbt.perception.thresholds`) both count true positives by.
"""

from __future__ import annotations

import numpy as np

__all__ = ["match_class"]


def match_class(dets, gts, c: int, overlap_fn, thr: float) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Greedy VOC matching of one class. Returns (scores, tp flags, frame of each) in score
    order and #gt, as ``(scores, tp, n_gt, frames)``."""
    items = []  # (score, frame, det index)
    for f, d in enumerate(dets):
        for k in np.nonzero(d.classes == c)[0]:
            items.append((-float(d.scores[k]), f, int(k)))
    items.sort()
    n_gt = int(sum(int(np.sum(g[1] == c)) for g in gts))
    used = {f: np.zeros(int(np.sum(g[1] == c)), bool) for f, g in enumerate(gts)}
    ov_cache: dict[int, np.ndarray] = {}
    tp = np.zeros(len(items), bool)
    for n, (_, f, k) in enumerate(items):
        gmask = gts[f][1] == c
        if not gmask.any():
            continue
        if f not in ov_cache:
            dk = np.nonzero(dets[f].classes == c)[0]
            ov = overlap_fn(dets[f].rboxes[dk], gts[f][0][gmask])
            ov_cache[f] = (dk, ov)
        dk, ov = ov_cache[f]
        row = ov[int(np.nonzero(dk == k)[0][0])]
        j = int(np.argmax(row))
        if row[j] >= thr and not used[f][j]:
            used[f][j] = True
            tp[n] = True
    return np.array([-s for s, _, _ in items]), tp, n_gt, np.array([f for _, f, _ in items], np.int64)
