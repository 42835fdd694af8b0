"""Anchors (k-means dimension clusters x angle priors), encoding/decoding, matching by ArIOU."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mgbt.geometry.iou import ariou_pairs  # noqa: E402
from mgbt.perception.anchors import AnchorSet, build_anchors, kmeans_sizes, size_iou  # noqa: E402
from mgbt.perception.encode import (  # noqa: E402
    build_targets,
    decode_outputs,
    letterbox_params,
    wrap90,
)

ANGLES = [10.0 + 20.0 * i for i in range(9)]


def test_kmeans_finds_the_clusters():
    rng = np.random.default_rng(0)
    truth = np.array([[20.0, 10.0], [40.0, 30.0], [90.0, 22.0]])
    pts = np.concatenate([t * rng.uniform(0.93, 1.07, size=(200, 2)) for t in truth])
    c = kmeans_sizes(pts, 3, seed=1)
    assert c.shape == (3, 2)
    assert np.all(c[:, 0] >= c[:, 1])
    area = c[:, 0] * c[:, 1]
    assert np.all(np.diff(area) > 0)  # sorted by area
    best = size_iou(truth, c).max(axis=1)
    assert np.all(best > 0.9), best
    # deterministic for a seed
    assert np.array_equal(c, kmeans_sizes(pts, 3, seed=1))


def test_kmeans_orders_length_width_and_pads_few_sizes():
    c = kmeans_sizes(np.array([[10.0, 30.0], [10.0, 30.0]]), 3)
    assert c.shape == (3, 2)
    assert np.allclose(c[0], [30.0, 10.0])
    assert np.all(c[:, 0] >= c[:, 1])


def test_paper_mode_one_angle_per_anchor_spread_over_scales():
    sizes = kmeans_sizes(np.random.default_rng(0).uniform(10, 80, size=(300, 2)), 9)
    a = build_anchors(sizes, ANGLES, [8, 16, 32], "paper")
    assert a.per_scale == [3, 3, 3]
    flat, scale, _ = a.flat()
    assert sorted(flat[:, 2]) == ANGLES  # each of the 9 angles once
    for s in range(3):  # every scale holds angles 60 deg apart
        ang = sorted(a.array(s)[:, 2])
        assert np.allclose(np.diff(ang), 60.0)
    assert AnchorSet.from_json(a.to_json()) == a


def test_regress_mode_every_size_at_every_angle():
    sizes = np.array([[12, 6], [16, 8], [20, 10], [30, 12], [40, 20], [50, 22]], float)
    a = build_anchors(sizes, ANGLES, [16, 32], "regress", 15.0)
    assert a.per_scale == [27, 27]
    assert sorted(set(a.array(0)[:, 2])) == ANGLES
    assert set(map(tuple, a.array(1)[:, :2])) == {(30.0, 12.0), (40.0, 20.0), (50.0, 22.0)}


def _raw_from_targets(pos, anchors, canvas, num_classes, angle_output):
    """Network outputs that decode exactly to the targets (inverse of eq. 1)."""
    k = 4 + int(angle_output) + 1 + num_classes
    outs = [
        torch.full((1, len(anchors.anchors[s]), canvas // st, canvas // st, k), -20.0, dtype=torch.float64)
        for s, st in enumerate(anchors.strides)
    ]
    # a neighbour cell's row may share a slot with another box's own cell: own cells last, so
    # that every box keeps the prediction of its own cell
    own = np.all((pos[:, 4:6] >= 0) & (pos[:, 4:6] <= 1), axis=1)
    for row in np.concatenate([pos[~own], pos[own]]):
        s, a, gy, gx, fx, fy, tl, tw, dth = row[:9]
        o = outs[int(s)][0, int(a), int(gy), int(gx)]
        if anchors.cells == "neighbours":  # offset = 2 sigma - 0.5
            fx, fy = (fx + 0.5) / 2.0, (fy + 0.5) / 2.0
        fx, fy = np.clip([fx, fy], 1e-9, 1 - 1e-9)
        o[0] = math.log(fx / (1 - fx))
        o[1] = math.log(fy / (1 - fy))
        o[2], o[3] = float(tl), float(tw)
        if angle_output:
            o[4] = math.atanh(np.clip(dth / anchors.residual_deg, -1 + 1e-12, 1 - 1e-12))
        o[4 + int(angle_output)] = 20.0
    return outs


@pytest.mark.parametrize("mode, cells", [("regress", "centre"), ("paper", "centre"), ("regress", "neighbours"), ("paper", "neighbours")])
def test_encode_decode_round_trip(mode, cells):
    rng = np.random.default_rng(3)
    canvas = 320
    sizes = np.array([[20, 10], [30, 14], [36, 20], [50, 20], [60, 30], [70, 40], [90, 24], [110, 50], [150, 60]], float)
    anchors = build_anchors(sizes, ANGLES, [8, 16, 32], mode, 15.0, cells)
    gt = np.column_stack(
        [
            rng.uniform(20, 300, 12),
            rng.uniform(20, 300, 12),
            rng.uniform(30, 120, 12),
            rng.uniform(10, 28, 12),
            np.concatenate([[0.0, 179.5, 2.0, 90.0], rng.uniform(0, 180, 8)]),  # the 180 deg seam included
        ]
    )
    cls = np.arange(12) % 5
    pos, ign = build_targets(gt, cls, anchors, (canvas, canvas), 0.5)
    assert len(pos) >= len(gt)  # at least the best anchor of each box
    outs = _raw_from_targets(pos, anchors, canvas, 5, mode == "regress")
    boxes, obj, _ = decode_outputs(outs, anchors, mode == "regress")
    keep = torch.sigmoid(obj[0]) > 0.5
    dec = boxes[0, keep].numpy()
    from mgbt.geometry.rbox import normalize

    dec = normalize(dec)
    for g in gt:
        # the decoded boxes of this GT's positives
        d = dec[np.hypot(dec[:, 0] - g[0], dec[:, 1] - g[1]) < 1e-5]  # targets are float32
        assert len(d) >= 1
        assert np.allclose(d[:, :4], g[:4], atol=1e-5)
        if mode == "regress":  # exact angle, through the 180 deg wrap
            assert np.all(np.abs(wrap90(d[:, 4] - g[4])) < 1e-6)
        else:  # b_theta = p_theta: the angle of the matched anchor, whatever the box's
            assert set(np.round(d[:, 4], 6)) <= set(ANGLES)


def test_neighbour_cells_add_the_two_nearest_cells_and_decode_to_one_centre():
    """YOLOv5's assignment: the centre's cell and, along x and y, the neighbour nearer the
    centre; each row's offset, decoded in its own cell, is the same centre."""
    sizes = np.array([[40.0, 10.0]] * 3)
    centre = build_anchors(sizes, ANGLES, [8, 16, 32], "regress", 15.0)
    near = build_anchors(sizes, ANGLES, [8, 16, 32], "regress", 15.0, "neighbours")
    assert AnchorSet.from_json(near.to_json()) == near and "cells" not in centre.to_json()
    gt = np.array([[100.0 + 2.0, 100.0 + 7.0, 40.0, 10.0, 172.0]])  # stride 8: cell (12, 13), fx 0.75, fy 0.375
    p0, _ = build_targets(gt, [0], centre, (320, 320), 0.5)
    p1, _ = build_targets(gt, [0], near, (320, 320), 0.5)
    assert len(p1) == 3 * len(p0)
    s8 = p1[(p1[:, 0] == 0) & (p1[:, 1] == p0[0, 1])]
    cells = {(int(r[3]), int(r[2])) for r in s8}
    assert cells == {(12, 13), (13, 13), (12, 12)}  # (gx, gy): its own, the right one, the one above
    for r in s8:
        assert -0.5 <= r[4] < 1.5 and -0.5 <= r[5] < 1.5
        assert (r[3] + r[4]) * 8 == pytest.approx(102.0) and (r[2] + r[5]) * 8 == pytest.approx(107.0)
    # no neighbour outside the grid: a centre in the first cell's left half keeps one x cell
    edge, _ = build_targets(np.array([[2.0, 12.0, 40.0, 10.0, 172.0]]), [0], near, (320, 320), 0.5)
    assert int(edge[:, 3].min()) == 0


def test_matching_uses_ariou_and_the_angle_bound():
    sizes = np.array([[40.0, 10.0]] * 3)
    anchors = build_anchors(sizes, ANGLES, [8, 16, 32], "regress", 15.0)
    gt = np.array([[100.0, 100.0, 40.0, 10.0, 172.0]])
    pos, ign = build_targets(gt, [0], anchors, (320, 320), 0.5)
    flat, scale, local = anchors.flat()
    angles = [anchors.array(int(r[0]))[int(r[1]), 2] for r in pos]
    # nearest prior 170 is matched; every positive's prior is within the residual bound
    assert 170.0 in angles
    assert all(abs(wrap90(172.0 - a)) <= 15.0 for a in angles)
    # targets: residual through the wrap (172 - 10 = -18 is out of bound, 172 - 170 = 2 in)
    r = pos[[a == 170.0 for a in angles]][0]
    assert r[8] == pytest.approx(2.0)
    # an elongated box 90 degrees off has ArIOU 0 with the anchor
    shape = np.array([[0, 0, 40, 10, 80.0]])
    assert ariou_pairs(shape, np.array([[0, 0, 40, 10, 170.0]]))[0] == pytest.approx(0.0, abs=1e-12)


def test_letterbox_maps_back():
    lb = letterbox_params(480, 640, 320, rect=True, stride=32)
    assert (lb.canvas_w, lb.canvas_h, lb.ox, lb.oy) == (320, 256, 0, 8)
    lb2 = letterbox_params(480, 640, 320)
    assert (lb2.canvas_w, lb2.canvas_h, lb2.oy) == (320, 320, 40)
    b = np.array([[100.0, 200.0, 80.0, 20.0, 33.0]])
    assert np.allclose(lb.from_model(lb.to_model(b)), b)
    assert np.allclose(lb.to_model(b)[0, 2:], [40.0, 10.0, 33.0])


@pytest.mark.parametrize("mode, cells", [("regress", "centre"), ("paper", "centre"), ("regress", "neighbours")])
def test_candidate_decoding_matches_full_decoding(mode, cells):
    from mgbt.perception.encode import decode_candidates, postprocess

    torch.manual_seed(0)
    sizes = np.array([[20, 10], [30, 14], [36, 20], [50, 20], [60, 30], [70, 40], [90, 24], [110, 50], [150, 60]], float)
    anchors = build_anchors(sizes, ANGLES, [8, 16, 32], mode, 15.0, cells)
    k = 4 + int(mode == "regress") + 1 + 5
    outs = [torch.randn(2, len(anchors.anchors[s]), 160 // st, 160 // st, k) * 3 for s, st in enumerate(anchors.strides)]
    full = postprocess(*decode_outputs(outs, anchors, mode == "regress"), 0.9, 0.3)
    cand = postprocess(decode_candidates(outs, anchors, mode == "regress", 0.9), None, None, 0.9, 0.3)
    for (b1, c1, s1), (b2, c2, s2) in zip(full, cand):
        assert len(b1) > 0
        assert np.allclose(np.sort(s1), np.sort(s2))
        o1, o2 = np.lexsort((b1[:, 0], -s1)), np.lexsort((b2[:, 0], -s2))
        assert np.allclose(b1[o1], b2[o2], atol=1e-4) and np.array_equal(c1[o1], c2[o2])


def _logit(p):
    p = np.asarray(p, np.float64)
    return np.log(p / (1 - p))


def test_multi_label_keeps_every_class_a_candidate_reaches():
    from mgbt.perception.encode import postprocess

    # two candidates on one object (the second a little off), one far away
    boxes = np.array([[50, 50, 40, 20, 0], [51, 50, 40, 20, 2], [150, 80, 30, 30, 0]], np.float32)
    obj = _logit([0.95, 0.9, 0.9]).astype(np.float32)
    cls = _logit([[0.6, 0.5, 0.01], [0.55, 0.45, 0.01], [0.02, 0.02, 0.9]]).astype(np.float32)
    (b1, c1, s1), = postprocess([(boxes, obj, cls)], None, None, 0.3, 0.45)
    (b2, c2, s2), = postprocess([(boxes, obj, cls)], None, None, 0.3, 0.45, multi_label=True)
    # one label a candidate: the object once, as class 0 (its duplicate suppressed), the far one as class 2
    assert sorted(c1.tolist()) == [0, 2]
    # every label: the object also as class 1, at its own lower score; NMS still per class
    assert sorted(c2.tolist()) == [0, 1, 2]
    one = c2 == 1
    assert np.isclose(s2[one][0], 0.95 * 0.5, atol=1e-5) and np.allclose(b2[one][0, :2], [50, 50])
    assert np.all(np.diff(s2) <= 0)  # best score first
    # a threshold only the best class reaches: the same as one label
    (b3, c3, s3), = postprocess([(boxes, obj, cls)], None, None, 0.5, 0.45, multi_label=True)
    (b4, c4, s4), = postprocess([(boxes, obj, cls)], None, None, 0.5, 0.45)
    assert np.array_equal(c3, c4) and np.allclose(s3, s4) and np.allclose(b3, b4)
