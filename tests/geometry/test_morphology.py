"""mgbt.geometry.morphology equals scipy.ndimage (border 0) on random masks."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry import morphology

ndimage = pytest.importorskip("scipy.ndimage")
SQUARE = np.ones((3, 3), bool)
CROSS = ndimage.generate_binary_structure(2, 1)


@pytest.mark.parametrize("seed", range(40))
def test_equals_scipy(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 40, size=2)
    m = rng.random((h, w)) < rng.uniform(0.1, 0.9)
    assert np.array_equal(morphology.dilate(m), ndimage.binary_dilation(m, SQUARE))
    assert np.array_equal(morphology.dilate(m, cross=True), ndimage.binary_dilation(m, CROSS))
    assert np.array_equal(morphology.erode(m), ndimage.binary_erosion(m, SQUARE))
    assert np.array_equal(morphology.erode(m, cross=True), ndimage.binary_erosion(m, CROSS))
    assert np.array_equal(morphology.close(m), ndimage.binary_closing(m, SQUARE))
    assert np.array_equal(morphology.fill_holes(m), ndimage.binary_fill_holes(m))


def test_a_ring_is_filled():
    m = np.zeros((7, 7), bool)
    m[1:6, 1:6] = True
    m[2:5, 2:5] = False
    assert morphology.fill_holes(m)[1:6, 1:6].all() and not morphology.fill_holes(m)[0].any()
