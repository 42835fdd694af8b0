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
