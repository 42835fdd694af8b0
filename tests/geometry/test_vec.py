"""cross3 is np.cross of two 3-vectors, bit for bit (planning's hot paths use it)."""

from __future__ import annotations

import numpy as np

from mgbt.geometry.vec import cross3


def test_cross3_is_np_cross_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(2000):
        a, b = rng.normal(size=(2, 3)) * rng.choice([1e-9, 1.0, 1e6])
        assert np.array_equal(cross3(a, b), np.cross(a, b))
    assert np.array_equal(cross3(np.array([1.0, 0, 0]), np.array([0, 1.0, 0])), [0.0, 0.0, 1.0])
