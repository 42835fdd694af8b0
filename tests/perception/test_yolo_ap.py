"""AP / mAP on hand-made detections (VOC all-points, by ArIOU and by rotated IoU)."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.perception.detections import Detections
from mgbt.perception.evaluate import angle_difference, average_precision, evaluate_detections

NAMES = ["toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"]
COVERED = [False, False, False, True, True]


def _gt():
    return [
        (np.array([[50.0, 50, 60, 20, 30], [150, 80, 40, 30, 100]]), np.array([0, 1])),
        (np.array([[60.0, 120, 80, 20, 170], [200, 200, 30, 30, 0], [100, 40, 50, 25, 45]]), np.array([0, 3, 2])),
    ]


def test_average_precision_values():
    assert average_precision(np.array([True, True, True]), 3) == pytest.approx(1.0)
    assert average_precision(np.array([True, True]), 3) == pytest.approx(2 / 3)  # one miss
    # a false positive ranked first: P = 0, 1/2, 2/3 at R = 0, 1/2, 1 -> AP = 2/3
    assert average_precision(np.array([False, True, True]), 2) == pytest.approx(2 / 3)
    # a false positive ranked last changes nothing
    assert average_precision(np.array([True, True, False]), 2) == pytest.approx(1.0)
    assert average_precision(np.array([], bool), 4) == 0.0


def test_perfect_detections_score_one():
    gts = _gt()
    dets = [Detections(b, c, np.linspace(0.9, 0.5, len(c))) for b, c in gts]
    r = evaluate_detections(dets, gts, NAMES, COVERED, 0.3)
    assert r["map50_ariou"] == pytest.approx(1.0)
    assert r["map50_iou"] == pytest.approx(1.0)
    assert r["ap50_ariou_per_class"]["covered_cylinder"] is None  # no ground truth: not averaged
    assert r["map50_ariou_covered"] == pytest.approx(1.0)
    assert r["angle_error_deg_median"] == pytest.approx(0.0)
    assert r["center_error_px_median"] == pytest.approx(0.0)
    assert r["precision_ariou"] == pytest.approx(1.0) and r["recall_ariou"] == pytest.approx(1.0)
    assert r["frames"] == 2 and r["gt_boxes"] == 5


def test_one_miss_and_a_wrong_class():
    gts = _gt()
    b0, c0 = gts[0]
    b1, c1 = gts[1]
    # frame 0: the box (class 1) is missed; frame 1: the can is reported as a box
    dets = [Detections(b0[:1], c0[:1], [0.9]), Detections(b1, np.array([0, 3, 1]), [0.8, 0.7, 0.6])]
    r = evaluate_detections(dets, gts, NAMES, COVERED, 0.3)
    per = r["ap50_ariou_per_class"]
    assert per["toothpaste"] == pytest.approx(1.0)
    assert per["box"] == pytest.approx(0.0)  # its only box missed, one false positive
    assert per["can"] == pytest.approx(0.0)
    assert per["covered_rectangle"] == pytest.approx(1.0)
    assert r["map50_ariou"] == pytest.approx(0.5)


def test_ariou_and_iou_differ_on_angle():
    # a square turned 90 degrees covers the same pixels: IoU 1, ArIOU 0 (|cos 90| = 0)
    gts = [(np.array([[100.0, 100, 40, 40, 0]]), np.array([1]))]
    dets = [Detections(np.array([[100.0, 100, 40, 40, 90]]), [1], [0.9])]
    r = evaluate_detections(dets, gts, NAMES, COVERED)
    assert r["map50_iou"] == pytest.approx(1.0)
    assert r["map50_ariou"] == pytest.approx(0.0)
    # 180-periodic: a box at 179 deg vs 1 deg is 2 deg off
    assert angle_difference(179.0, 1.0) == pytest.approx(2.0)
    gts = [(np.array([[100.0, 100, 80, 20, 179]]), np.array([0]))]
    dets = [Detections(np.array([[101.0, 100, 80, 20, 1]]), [0], [0.9])]
    r = evaluate_detections(dets, gts, NAMES, COVERED)
    assert r["map50_ariou"] == pytest.approx(1.0)
    assert r["angle_error_deg_median"] == pytest.approx(2.0)
    assert r["center_error_px_median"] == pytest.approx(1.0)


def test_duplicates_are_false_positives():
    gts = [(np.array([[100.0, 100, 80, 20, 10]]), np.array([0]))]
    dets = [Detections(np.array([[100.0, 100, 80, 20, 10], [100.5, 100, 80, 20, 10]]), [0, 0], [0.9, 0.8])]
    r = evaluate_detections(dets, gts, NAMES, COVERED, 0.3)
    assert r["map50_ariou"] == pytest.approx(1.0)  # the duplicate ranks below the match
    assert r["precision_ariou"] == pytest.approx(0.5)


def _noisy_frames(n: int, seed: int):
    """``n`` frames of random boxes and detections of them: jittered, some missed, some false."""
    rng = np.random.default_rng(seed)
    dets, gts = [], []
    for _ in range(n):
        k = int(rng.integers(1, 5))
        gb = np.column_stack([rng.uniform(50, 500, (k, 2)), rng.uniform(30, 60, k), rng.uniform(10, 25, k), rng.uniform(0, 180, k)])
        gc = rng.integers(0, 3, k)
        keep = rng.random(k) > 0.2
        db = gb[keep] + np.column_stack([rng.normal(0, 4, (keep.sum(), 2)), np.zeros((keep.sum(), 3))])
        dc = gc[keep].copy()
        false = rng.random() < 0.5
        if false:
            db = np.vstack([db, [[rng.uniform(50, 500), rng.uniform(50, 500), 40, 15, 10]]])
            dc = np.append(dc, rng.integers(0, 3))
        dets.append(Detections(db.reshape(-1, 5), dc.astype(np.int64), rng.uniform(0.05, 1.0, len(dc))))
        gts.append((gb, gc))
    return dets, gts


def test_the_bootstrap_standard_error_is_the_spread_over_redrawn_frames():
    """map50_ariou_se: the standard deviation of mAP over draws of as many frames with
    replacement, computed from one matching; the same as scoring each redrawn list of frames
    from scratch. Identical frames have none; one frame: None."""
    from mgbt.perception.evaluate import bootstrap_map_se

    dets, gts = _noisy_frames(24, 1)
    r = evaluate_detections(dets, gts, NAMES, COVERED, 0.3)
    assert r["map50_ariou_se"] is not None and 0.0 < r["map50_ariou_se"] < 0.2
    # from scratch, the same 20 draws as bootstrap_map_se(..., resamples=20, seed=0)
    rng = np.random.default_rng(0)
    draws = [rng.integers(len(dets), size=len(dets)) for _ in range(20)]
    brute = [evaluate_detections([dets[i] for i in d], [gts[i] for i in d], NAMES)["map50_ariou"] for d in draws]
    from mgbt.geometry.iou import ariou
    from mgbt.perception.evaluate import _match_class

    matches = [_match_class(dets, gts, c, ariou, 0.5) for c in range(len(NAMES))]
    gt_per_frame = np.array([[np.sum(g[1] == c) for c in range(len(NAMES))] for g in gts], float)
    se = bootstrap_map_se([(m[1], m[3]) for m in matches], gt_per_frame, resamples=20, seed=0)
    assert se == pytest.approx(float(np.std(brute, ddof=1)), abs=1e-9)
    # more frames, less spread (about 1 / sqrt(n))
    many = evaluate_detections(*_noisy_frames(400, 2), NAMES, COVERED, 0.3)["map50_ariou_se"]
    assert many < 0.5 * r["map50_ariou_se"]
    same = evaluate_detections([dets[0]] * 10, [gts[0]] * 10, NAMES, COVERED, 0.3)
    assert same["map50_ariou_se"] == pytest.approx(0.0, abs=1e-12)
    assert evaluate_detections(dets[:1], gts[:1], NAMES)["map50_ariou_se"] is None
