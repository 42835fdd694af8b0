"""Tests for mgbt.geometry.iou against an independent reference (shapely polygons)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from mgbt.geometry import iou as iou_mod
from mgbt.geometry.iou import (
    angle_factor,
    ariou,
    ariou_pairs,
    intersection_area_pairs,
    polygon_area,
    rotated_iou,
    rotated_iou_pairs,
    rotated_nms,
)
from mgbt.geometry.rbox import corners, normalize

FAST = settings(derandomize=True, max_examples=60, deadline=None)
TOL = 1e-9


# ---------------------------------------------------------------- reference


def ref_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU by shapely (GEOS) polygon overlay; zero-area boxes give 0."""
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    pa = shapely.polygons(corners(a))
    pb = shapely.polygons(corners(b))
    inter = shapely.area(shapely.intersection(pa[:, None], pb[None, :]))
    aa = a[:, 2] * a[:, 3]
    ab = b[:, 2] * b[:, 3]
    union = aa[:, None] + ab[None, :] - inter
    ok = (aa[:, None] > 0) & (ab[None, :] > 0)
    return np.where(ok, inter / np.where(ok, union, 1.0), 0.0)


def _rand_boxes(rng: np.random.Generator, n: int, extent: float = 100.0, min_size: float = 0.5) -> np.ndarray:
    return np.c_[
        rng.uniform(0, extent, n),
        rng.uniform(0, extent, n),
        rng.uniform(min_size, 60, n),
        rng.uniform(min_size, 60, n),
        rng.uniform(-360, 360, n),
    ]


def _in_frame(base: np.ndarray, du: float, dv: float, dangle: float, length: float, width: float) -> np.ndarray:
    """A box placed in ``base``'s frame: centre offset (du, dv) along base's (u, v) axes."""
    t = np.radians(base[4])
    u = np.array([np.cos(t), np.sin(t)])
    v = np.array([-np.sin(t), np.cos(t)])
    c = base[:2] + du * u + dv * v
    return np.array([c[0], c[1], length, width, base[4] + dangle])


def hard_pairs(base: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray, float | None]]:
    """(name, a, b, exact IoU or None) for one base box ``(cx, cy, L, W, angle)``, L > W."""
    L, W = base[2], base[3]
    A = L * W
    p: list[tuple[str, np.ndarray, np.ndarray, float | None]] = []
    p.append(("identical", base, base.copy(), 1.0))
    p.append(("relabelled", base, np.array([*base[:2], W, L, base[4] + 90.0]), 1.0))
    p.append(("180 deg", base, np.array([*base[:4], base[4] + 180.0]), 1.0))
    p.append(("nested centred", base, _in_frame(base, 0, 0, 0, L / 2, W / 2), 0.25))
    p.append(("nested rotated", base, _in_frame(base, 0, 0, 37.0, W / 3, W / 4), (W / 3 * W / 4) / A))
    p.append(("nested sharing an edge", base, _in_frame(base, L / 4, 0, 0, L / 2, W), 0.5))
    p.append(("nested sharing a corner", base, _in_frame(base, L / 4, W / 4, 0, L / 2, W / 2), 0.25))
    p.append(("edge-adjacent (outside)", base, _in_frame(base, L, 0, 0, L, W), 0.0))
    p.append(("edge-adjacent along width", base, _in_frame(base, 0, W, 0, L, W), 0.0))
    p.append(("collinear edge, partial overlap", base, _in_frame(base, L / 2, 0, 0, L, W), (A / 2) / (1.5 * A)))
    p.append(("collinear edge, shifted across", base, _in_frame(base, L / 3, W / 2, 0, L, W), ((2 * L / 3) * (W / 2)) / (2 * A - (2 * L / 3) * (W / 2))))
    p.append(("collinear edge, outside half", base, _in_frame(base, L / 2, W, 0, L, W), 0.0))
    p.append(("corner-touching", base, _in_frame(base, L, W, 0, L, W), 0.0))
    p.append(("corner touches edge", base, _in_frame(base, 0, W / 2 + np.hypot(1, 1) * 2, 45.0, 4, 4), 0.0))
    p.append(("disjoint", base, _in_frame(base, 3 * L, 0, 10, L, W), 0.0))
    p.append(("90 deg cross", base, _in_frame(base, 0, 0, 90.0, L, W), W * W / (2 * A - W * W)))
    p.append(("zero width", base, _in_frame(base, 0, 0, 20.0, L, 0.0), 0.0))
    p.append(("zero length", base, _in_frame(base, 0, 0, 20.0, 0.0, W), 0.0))
    p.append(("point", base, _in_frame(base, 0, 0, 0, 0.0, 0.0), 0.0))
    p.append(("zero width on the edge", base, _in_frame(base, 0, W / 2, 0, L, 0.0), 0.0))
    p.append(("bigger contains", base, _in_frame(base, 0, 0, 0, 2 * L, 2 * W), 0.25))
    p.append(("same centre 45 deg", base, _in_frame(base, 0, 0, 45.0, L, W), None))
    p.append(("tiny overlap", base, _in_frame(base, L - 1e-6, 0, 0, L, W), None))
    p.append(("thin sliver box", base, _in_frame(base, 0, 0, 0.001, L, W), None))
    return p


BASES = [
    np.array([50.0, 40.0, 30.0, 10.0, 0.0]),  # axis aligned: coincidences are exact
    np.array([50.0, 40.0, 30.0, 10.0, 90.0]),
    np.array([320.0, 240.0, 64.0, 16.0, 30.0]),  # rotated: coincidences up to rounding
    np.array([-7.0, 1234.5, 5.0, 2.5, 127.3]),
    np.array([0.0, 0.0, 1e-3, 5e-4, 12.0]),  # tiny
]


# ---------------------------------------------------------------- agreement with the reference


def test_random_matrix_matches_shapely() -> None:
    rng = np.random.default_rng(0)
    a = _rand_boxes(rng, 120)
    b = _rand_boxes(rng, 130)
    got = rotated_iou(a, b)
    ref = ref_iou(a, b)
    assert got.shape == (120, 130) and got.dtype == np.float64
    assert (ref > 0).mean() > 0.2  # the test exercises real overlaps
    np.testing.assert_allclose(got, ref, atol=TOL, rtol=0)


def test_random_dense_overlaps_match_shapely() -> None:
    rng = np.random.default_rng(1)
    a = _rand_boxes(rng, 80, extent=5.0, min_size=0.0)
    b = _rand_boxes(rng, 80, extent=5.0, min_size=0.0)
    a[:10, 4] = np.round(a[:10, 4] / 90) * 90  # some upright boxes
    b[:10, 4] = np.round(b[:10, 4] / 90) * 90
    np.testing.assert_allclose(rotated_iou(a, b), ref_iou(a, b), atol=TOL, rtol=0)


coord = st.floats(-50, 50, allow_nan=False)
# Sizes are 0 or >= 1e-3: shapely works in absolute coordinates, so a 1e-70 box at x = 1
# vanishes there (ours, computed relative to the boxes, stays exact).
size = st.one_of(st.floats(1e-3, 40, allow_nan=False), st.sampled_from([0.0, 1.0, 10.0]))
angle = st.one_of(st.floats(-360, 360, allow_nan=False), st.sampled_from([0.0, 30.0, 45.0, 90.0, 180.0, 270.0]))
box_st = st.tuples(coord, coord, size, size, angle).map(lambda t: np.array(t, dtype=np.float64))


@FAST
@given(box_st, box_st)
def test_hypothesis_pairs_match_shapely(a: np.ndarray, b: np.ndarray) -> None:
    got = rotated_iou(a[None], b[None])[0, 0]
    ref = ref_iou(a, b)[0, 0]
    assert abs(got - ref) <= TOL
    assert 0.0 <= got <= 1.0


@pytest.mark.parametrize("base", BASES, ids=lambda b: f"base{b[4]:g}deg_L{b[2]:g}")
def test_hard_pairs(base: np.ndarray) -> None:
    pairs = hard_pairs(base)
    a = np.array([p[1] for p in pairs])
    b = np.array([p[2] for p in pairs])
    got = rotated_iou_pairs(a, b)
    ref = np.array([ref_iou(x, y)[0, 0] for x, y in zip(a, b)])
    got_ba = rotated_iou_pairs(b, a)
    for (name, _, _, exact), g, r, g2 in zip(pairs, got, ref, got_ba):
        assert abs(g - r) <= TOL, f"{name}: {g} vs shapely {r}"
        assert abs(g - g2) <= TOL, f"{name}: not symmetric {g} vs {g2}"
        if exact is not None:
            assert abs(g - exact) <= TOL, f"{name}: {g} vs exact {exact}"
    # The matrix form agrees with the pairs form on the diagonal.
    np.testing.assert_allclose(np.diag(rotated_iou(a, b)), got, atol=1e-15, rtol=0)


def test_exact_axis_aligned_values() -> None:
    a = np.array([[0.0, 0.0, 4.0, 2.0, 0.0]])
    b = np.array([[1.0, 0.0, 4.0, 2.0, 0.0], [0.0, 0.0, 4.0, 2.0, 0.0], [4.0, 0.0, 4.0, 2.0, 0.0], [2.0, 1.0, 4.0, 2.0, 0.0]])
    got = rotated_iou(a, b)[0]
    np.testing.assert_array_equal(got, [6.0 / 10.0, 1.0, 0.0, 2.0 / 14.0])


def test_intersection_area_pairs() -> None:
    a = np.array([[0.0, 0.0, 4.0, 2.0, 0.0], [0.0, 0.0, 10.0, 10.0, 0.0]])
    b = np.array([[1.0, 0.0, 4.0, 2.0, 0.0], [0.0, 0.0, 10.0, 10.0, 45.0]])
    np.testing.assert_allclose(intersection_area_pairs(a, b), [6.0, 200.0 * (np.sqrt(2) - 1)], rtol=1e-12)


# ---------------------------------------------------------------- properties


@FAST
@given(box_st, box_st)
def test_symmetric_and_bounded(a: np.ndarray, b: np.ndarray) -> None:
    ab = rotated_iou(a[None], b[None])[0, 0]
    ba = rotated_iou(b[None], a[None])[0, 0]
    assert 0.0 <= ab <= 1.0
    assert abs(ab - ba) <= TOL  # thin boxes are ill-conditioned: ~1e-16 * L / W


@FAST
@given(box_st)
def test_identical_is_one_unless_degenerate(a: np.ndarray) -> None:
    v = rotated_iou(a[None], a[None])[0, 0]
    if a[2] * a[3] > 0:
        assert abs(v - 1.0) <= 1e-12
    else:
        assert v == 0.0


@FAST
@given(box_st, box_st)
def test_relabel_invariance(a: np.ndarray, b: np.ndarray) -> None:
    a2 = np.array([a[0], a[1], a[3], a[2], a[4] + 90.0])
    b2 = np.array([b[0], b[1], b[3], b[2], b[4] - 90.0])
    v = rotated_iou(a[None], b[None])[0, 0]
    assert abs(rotated_iou(a2[None], b2[None])[0, 0] - v) <= TOL
    if a[2] != a[3] and b[2] != b[3]:  # a square's long side (so its ArIOU angle) is ambiguous
        assert abs(ariou(a2[None], b2[None])[0, 0] - ariou(a[None], b[None])[0, 0]) <= TOL


@FAST
@given(box_st, box_st, st.floats(-1000, 1000), st.floats(-1000, 1000))
def test_translation_invariance(a: np.ndarray, b: np.ndarray, tx: float, ty: float) -> None:
    shift = np.array([tx, ty, 0.0, 0.0, 0.0])
    v = rotated_iou(a[None], b[None])[0, 0]
    assert abs(rotated_iou((a + shift)[None], (b + shift)[None])[0, 0] - v) <= TOL


def test_zero_area_never_nan() -> None:
    z = np.array([[5.0, 5.0, 0.0, 0.0, 0.0], [5.0, 5.0, 10.0, 0.0, 30.0], [5.0, 5.0, 0.0, 3.0, 0.0]])
    full = np.vstack([z, [[5.0, 5.0, 4.0, 4.0, 0.0]]])
    for f in (rotated_iou, ariou):
        m = f(full, full)
        assert not np.isnan(m).any()
        np.testing.assert_array_equal(m[:3], 0.0)
        np.testing.assert_array_equal(m[:, :3], 0.0)
    assert not np.isnan(rotated_iou_pairs(z, z)).any()


def test_shapes_and_validation() -> None:
    assert rotated_iou(np.zeros((0, 5)), np.ones((3, 5))).shape == (0, 3)
    assert rotated_iou(np.ones((3, 5)), np.zeros((0, 5))).shape == (3, 0)
    assert rotated_iou_pairs(np.zeros((0, 5)), np.zeros((0, 5))).shape == (0,)
    with pytest.raises(ValueError):
        rotated_iou(np.ones(5), np.ones((1, 5)))
    with pytest.raises(ValueError):
        rotated_iou([[0, 0, -1, 1, 0]], [[0, 0, 1, 1, 0]])
    with pytest.raises(ValueError):
        rotated_iou([[0, 0, np.nan, 1, 0]], [[0, 0, 1, 1, 0]])
    with pytest.raises(ValueError):
        rotated_iou_pairs(np.ones((2, 5)), np.ones((3, 5)))


def test_chunking_and_blocks_do_not_change_results(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    a = _rand_boxes(rng, 60, extent=60.0)
    b = _rand_boxes(rng, 70, extent=60.0)
    full = rotated_iou(a, b)
    pairs = rotated_iou_pairs(a, b[:60])
    monkeypatch.setattr(iou_mod, "CHUNK_PAIRS", 7)
    monkeypatch.setattr(iou_mod, "_BLOCK_ELEMS", 50)
    np.testing.assert_array_equal(rotated_iou(a, b), full)
    np.testing.assert_array_equal(rotated_iou_pairs(a, b[:60]), pairs)


def test_general_clip_on_nonconvex_chains() -> None:
    """The many-crossings path is exact for any closed chain (stars against a half-plane)."""
    rng = np.random.default_rng(2)
    k, p = 10, 200
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)[:, None]
    r = np.where(np.arange(k) % 2 == 0, 1.0, 0.35)[:, None] * rng.uniform(0.5, 2.0, (1, p))
    x = r * np.cos(ang) + rng.uniform(-1, 1, p)
    y = r * np.sin(ang) + rng.uniform(-1, 1, p)
    cx, cy = iou_mod._clip(x, y, x - 0.2)
    area = polygon_area(np.stack([cx, cy], axis=-1).transpose(1, 0, 2))
    half = shapely.box(-100, -100, 0.2, 100)
    ref = shapely.area(shapely.intersection(shapely.polygons(np.stack([x, y], axis=-1).transpose(1, 0, 2)), half))
    np.testing.assert_allclose(area, ref, atol=1e-12)


def test_polygon_area() -> None:
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 3.0], [0.0, 3.0]])
    assert polygon_area(sq) == 6.0
    assert polygon_area(sq[::-1]) == -6.0
    np.testing.assert_allclose(polygon_area(corners(np.array([[1.0, 2.0, 5.0, 3.0, 33.0]]))), [15.0])


# ---------------------------------------------------------------- ArIOU


def test_ariou_angle_rules() -> None:
    a = np.array([[0.0, 0.0, 20.0, 10.0, 30.0]])
    at90 = np.array([[0.0, 0.0, 20.0, 10.0, 120.0]])
    at180 = np.array([[1.0, 0.0, 20.0, 10.0, 210.0]])  # not canonical: 180° apart
    assert rotated_iou(a, at90)[0, 0] > 0.3
    assert ariou(a, at90)[0, 0] == 0.0
    assert ariou(a, at180)[0, 0] == rotated_iou(a, at180)[0, 0]
    same = np.array([[2.0, 1.0, 20.0, 10.0, 30.0]])
    assert ariou(a, same)[0, 0] == rotated_iou(a, same)[0, 0]
    rot = np.array([[0.0, 0.0, 20.0, 10.0, 90.0]])  # 60° apart
    np.testing.assert_allclose(ariou(a, rot), rotated_iou(a, rot) * 0.5, rtol=1e-12)
    np.testing.assert_allclose(ariou_pairs(a, rot), rotated_iou_pairs(a, rot) * 0.5, rtol=1e-12)
    assert angle_factor(0.0, 90.0) == 0.0 and angle_factor(10.0, 190.0) == 1.0 and angle_factor(5.0, 5.0) == 1.0


def test_ariou_matrix_vs_pairs() -> None:
    rng = np.random.default_rng(9)
    a = _rand_boxes(rng, 40, extent=30.0)
    b = _rand_boxes(rng, 40, extent=30.0)
    m = ariou(a, b)
    np.testing.assert_allclose(np.diag(m), ariou_pairs(a, b), atol=1e-15)
    na, nb = normalize(a), normalize(b)
    np.testing.assert_allclose(m, ref_iou(a, b) * np.abs(np.cos(np.radians(na[:, None, 4] - nb[None, :, 4]))), atol=TOL)
    assert np.all((m >= 0) & (m <= 1))


# ---------------------------------------------------------------- NMS


def _greedy_reference(boxes: np.ndarray, scores: np.ndarray, thr: float, metric: str) -> list[int]:
    m = ariou(boxes, boxes) if metric == "ariou" else ref_iou(boxes, boxes)
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    kept: list[int] = []
    for i in order:
        if all(m[k, i] <= thr for k in kept):
            kept.append(i)
    return kept


def test_nms_duplicates_collapse() -> None:
    b = np.array([[10.0, 10.0, 20.0, 8.0, 30.0]] * 5 + [[10.0, 10.0, 8.0, 20.0, 120.0]])
    s = np.array([0.5, 0.9, 0.7, 0.9, 0.1, 0.95])
    for metric in ("ariou", "iou"):
        kept = rotated_nms(b, s, 0.5, metric=metric)
        assert kept.dtype == np.int64
        np.testing.assert_array_equal(kept, [5])


def test_nms_disjoint_all_survive_in_score_order() -> None:
    b = np.array([[x * 50.0, 0.0, 20.0, 8.0, x * 17.0] for x in range(8)])
    s = np.array([0.1, 0.8, 0.3, 0.8, 0.9, 0.2, 0.5, 0.05])
    kept = rotated_nms(b, s, 0.1)
    np.testing.assert_array_equal(kept, [4, 1, 3, 6, 2, 5, 0, 7])  # ties (1, 3) by index
    assert rotated_nms(np.zeros((0, 5)), np.zeros(0), 0.5).shape == (0,)


def test_nms_metric_switch_matters() -> None:
    # Near-squares 60° apart about the same centre: IoU ~0.73, ArIOU = IoU * cos 60° ~0.36.
    b = np.array([[0.0, 0.0, 10.0, 9.5, 0.0], [0.0, 0.0, 10.0, 9.5, 60.0]])
    s = np.array([0.9, 0.8])
    assert rotated_iou(b[:1], b[1:])[0, 0] > 0.6
    np.testing.assert_array_equal(rotated_nms(b, s, 0.5, metric="iou"), [0])
    np.testing.assert_array_equal(rotated_nms(b, s, 0.5, metric="ariou"), [0, 1])
    with pytest.raises(ValueError):
        rotated_nms(b, s, 0.5, metric="giou")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        rotated_nms(b, np.array([0.9, np.nan]), 0.5)


@pytest.mark.parametrize("metric", ["ariou", "iou"])
def test_nms_matches_greedy_reference(metric: str, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(11)
    centres = rng.uniform(0, 200, (15, 2))
    base = np.c_[centres, rng.uniform(10, 40, 15), rng.uniform(5, 10, 15), rng.uniform(0, 180, 15)]
    boxes = np.repeat(base, 8, axis=0) + rng.normal(0, [2, 2, 2, 1, 15], (120, 5))
    boxes[:, 2:4] = np.abs(boxes[:, 2:4])
    scores = np.round(rng.uniform(0, 1, 120), 2)  # with ties
    monkeypatch.setattr(iou_mod, "_NMS_BLOCK", 16)  # exercise the blocked path
    for thr in (0.1, 0.3, 0.6):
        got = rotated_nms(boxes, scores, thr, metric=metric)
        assert got.tolist() == _greedy_reference(boxes, scores, thr, metric)


def test_nms_upper_overlaps_are_the_full_matrix_upper_half():
    """rotated_nms clips only the pairs (i < j) greedy NMS reads: the same values as the
    full ariou / rotated_iou matrix, bit for bit (clusters, duplicates, zero-size boxes)."""
    from mgbt.geometry.iou import _upper_overlaps

    rng = np.random.default_rng(11)
    for trial in range(60):
        n = int(rng.integers(1, 90))
        c = rng.uniform(0, 200, (int(rng.integers(1, 6)), 2))
        k = rng.integers(0, len(c), n)
        b = np.column_stack([c[k] + rng.normal(0, 6, (n, 2)), rng.uniform(10, 60, n), rng.uniform(5, 30, n),
                             rng.uniform(0, 180, n)])
        b[: min(3, n)] = b[0]  # duplicates
        if n > 4:
            b[4, 3] = 0.0  # a zero-width box overlaps nothing
        iu = np.triu_indices(n, 1)
        assert np.array_equal(_upper_overlaps(b, "ariou")[iu], ariou(b, b)[iu])
        assert np.array_equal(_upper_overlaps(b, "iou")[iu], rotated_iou(b, b)[iu])
        assert not np.tril(_upper_overlaps(b, "ariou")).any()
