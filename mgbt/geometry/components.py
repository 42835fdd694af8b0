"""Connected components of a 2-D mask, 8-connected, in numpy alone.

:func:`label8` gives exactly what ``scipy.ndimage.label(mask, structure=np.ones((3, 3)))``
gives — the same labels, numbered in the raster order of each component's first pixel
(a test checks it on thousands of masks) — without importing ``scipy.ndimage``, which
costs about 0.15 s at start (it pulls in numpy.f2py, numpy.ma, numpy.testing, ...). Lifting
a detection labels a small footprint grid, so ``mgbt plan`` on a rigid scene never needs
scipy.ndimage; grids larger than :data:`SCIPY_ABOVE` cells (only absurd inputs) go to scipy,
which is faster there.

How: the runs of True cells of each row, the runs of adjacent rows that touch (columns
within one of each other), union-find over the runs with hooking onto the smaller root and
pointer jumping (vectorised), so each component's root is its first run in raster order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["label8", "SCIPY_ABOVE"]

#: Grids with more cells than this are labelled by scipy.ndimage (same result, faster there).
SCIPY_ABOVE = 1 << 18


def label8(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """``(labels, n)``: ``(H, W) int32`` labels 1..n of the 8-connected components of
    ``mask`` (0 outside it), numbered in raster order of their first pixel."""
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"label8: expected a 2-D mask, got shape {mask.shape}")
    if mask.size > SCIPY_ABOVE:
        from scipy import ndimage

        labels, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
        return labels.astype(np.int32, copy=False), int(n)
    H, W = mask.shape
    out = np.zeros((H, W), np.int32)
    if mask.size == 0:
        return out, 0
    padded = np.zeros((H, W + 2), np.int8)
    padded[:, 1:-1] = mask
    d = np.diff(padded, axis=1)
    row, start = np.nonzero(d == 1)  # runs [start, end) of each row, in raster order
    _, end = np.nonzero(d == -1)
    n = len(row)
    if n == 0:
        return out, 0
    # Run b of row r + 1 touches run a of row r when start_b <= end_a and end_b >= start_a;
    # with keys row * (W + 2) + column both sorted, those b are one index range per a.
    stride = W + 2
    lower = np.searchsorted(row * stride + end, (row + 1) * stride + start, side="left")
    upper = np.searchsorted(row * stride + start, (row + 1) * stride + end, side="right")
    counts = np.maximum(upper - lower, 0)
    total = int(counts.sum())
    parent = np.arange(n)
    if total:
        a = np.repeat(np.arange(n), counts)
        b = np.repeat(lower, counts) + (np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts))
        while True:
            pa, pb = parent[a], parent[b]
            differ = pa != pb
            if not differ.any():
                break
            np.minimum.at(parent, np.maximum(pa[differ], pb[differ]), np.minimum(pa[differ], pb[differ]))
            while True:  # every run straight to its root
                nxt = parent[parent]
                if np.array_equal(nxt, parent):
                    break
                parent = nxt
    roots, lab = np.unique(parent, return_inverse=True)
    lengths = end - start
    first = np.cumsum(lengths) - lengths
    pos = np.repeat(row * W + start - first, lengths) + np.arange(int(lengths.sum()))
    out.ravel()[pos] = np.repeat((lab.ravel() + 1).astype(np.int32), lengths)
    return out, int(len(roots))
