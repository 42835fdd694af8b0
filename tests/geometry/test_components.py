"""label8 is scipy.ndimage.label with a 3x3 structure: the same labels, the same numbering."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mgbt.geometry import components
from mgbt.geometry.components import label8

S8 = np.ones((3, 3), bool)


def _same(mask: np.ndarray) -> None:
    want, n_want = ndimage.label(mask, structure=S8)
    got, n_got = label8(mask)
    assert n_got == n_want
    assert got.dtype == np.int32 and got.shape == mask.shape
    assert np.array_equal(got, want)


def test_random_masks_match_scipy() -> None:
    rng = np.random.default_rng(13)
    for t in range(2000):
        h, w = (int(v) for v in rng.integers(1, 48, 2))
        mask = rng.random((h, w)) < rng.uniform(0.02, 0.9)
        if t % 3 == 0 and mask.any():
            mask = ndimage.binary_dilation(mask)  # blobs, as footprints are
        _same(mask)


@pytest.mark.parametrize(
    "mask",
    [
        np.zeros((0, 0), bool), np.zeros((5, 0), bool), np.zeros((4, 4), bool), np.ones((1, 1), bool),
        np.ones((7, 9), bool), np.eye(12, dtype=bool), np.fliplr(np.eye(12, dtype=bool)),  # diagonals: 8-connected
        np.indices((20, 20)).sum(0) % 2 == 0,  # a checkerboard is one component
        np.tile([True, False], (9, 5)),  # stripes: one component each
    ],
)
def test_edge_cases_match_scipy(mask: np.ndarray) -> None:
    _same(mask)


def test_long_snakes_and_combs_match_scipy() -> None:
    comb = np.zeros((301, 301), bool)
    comb[::4, :] = True
    comb[:, 0] = True
    comb[2::8, -1] = True
    _same(comb)
    spiral = np.zeros((61, 61), bool)  # one long path: many union rounds
    y0, x0, y1, x1 = 0, 0, 60, 60
    while y0 <= y1 and x0 <= x1:
        spiral[y0, x0 : x1 + 1] = spiral[y0 : y1 + 1, x1] = True
        spiral[y1, x0 : x1 + 1] = True
        spiral[y0 + 2 : y1 + 1, x0] = True
        y0, x0, y1, x1 = y0 + 2, x0 + 2, y1 - 2, x1 - 2
        if y0 <= y1:
            spiral[y0, x0 - 1] = True
    _same(spiral)


def test_large_grids_go_to_scipy(monkeypatch) -> None:
    rng = np.random.default_rng(1)
    mask = rng.random((60, 60)) < 0.5
    monkeypatch.setattr(components, "SCIPY_ABOVE", 100)
    _same(mask)
    with pytest.raises(ValueError):
        label8(np.zeros(5, bool))
