"""median is np.median, bit for bit (lifting takes a dozen a frame)."""

from __future__ import annotations

import math

import numpy as np

from mgbt.geometry.stats import median


def test_median_is_np_median_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    for n in list(range(1, 40)) + [101, 1000, 1001]:
        for dtype in (np.float32, np.float64, np.int64, np.int32):
            a = (rng.normal(0.5, 0.2, n) * 1000).astype(dtype)
            a[rng.random(n) < 0.2] = a[0]  # ties
            got, want = median(a), float(np.median(a))
            assert got == want and type(got) is float, (n, dtype)
    x = np.array([1.0, np.nan, 2.0], np.float32)
    assert math.isnan(median(x)) and math.isnan(float(np.median(x)))
