"""Letterboxing to the training scale (detector.scale_range_px_per_m): the table's pixels per
metre from K and the plane, the long side that brings it into range, and detections that come
back in the frame's own pixels whatever size the network saw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgbt.geometry.iou import ariou
from mgbt.perception.encode import metric_size, table_px_per_m

ROOT = Path(__file__).resolve().parents[2]


def test_table_px_per_m_from_the_optical_axis() -> None:
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    # straight down, table 0.7 m away: normal toward the camera (-z), 0 = n.x + d at z = 0.7
    assert table_px_per_m(K, np.array([0.0, 0.0, -1.0]), 0.7) == pytest.approx(600 / 0.7)
    t = np.radians(30.0)
    n = np.array([0.0, np.sin(t), -np.cos(t)])
    assert table_px_per_m(K, n, 0.7) == pytest.approx(600 / (0.7 / np.cos(t)))  # the axis meets it farther away
    assert table_px_per_m(K, np.array([0.0, 1.0, 0.0]), 0.7) is None  # the axis runs along the table
    assert table_px_per_m(K, np.array([0.0, 0.0, -1.0]), -0.7) is None  # table behind the camera


def test_metric_size_keeps_frames_in_range_and_rescales_the_rest() -> None:
    rng = (330.0, 520.0)
    # the training camera: 640 wide, fx 600 at 0.7 m -> 857 px/m, x 0.5 = 429 at the network
    assert metric_size(480, 640, 320, 857.0, rng) == 320
    # a wide lens far away (fx 380 at 1 m): 190 px/m at 320 -> upsampled to reach 330
    assert metric_size(480, 640, 320, 380.0, rng) == round(320 * 330 / 190)
    # a fine sensor near (fx 900, 1280 wide, 0.55 m): 409 at 320 -> in range, kept
    assert metric_size(720, 1280, 320, 900 / 0.55, rng) == 320
    # too fine: scaled down to the range's top
    assert metric_size(480, 640, 320, 1300.0, rng) == round(320 * 520 / 650)
    assert metric_size(480, 640, 320, 50.0, rng, max_size=640) == 640  # capped
    assert metric_size(480, 640, 320, 380.0, None) == 320  # off
    assert metric_size(480, 640, 320, None, rng) == 320  # no plane


def test_detections_come_back_in_frame_pixels_at_any_network_size() -> None:
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    det = YoloDetector.from_config(load_config(None))
    frame = load_frame(ROOT / "fixtures" / "rigid_apart_three.npz")
    assert det.network_size(frame) == 320  # the training camera: as before
    img = det.compose(frame)
    gt = frame.gt_rboxes
    for size in (288, 320, 352):  # within the training scale (+-10 %): the same three objects
        d = det.detect_images([img], [size])[0]
        assert len(d) == 3, size
        assert (ariou(d.rboxes, gt).max(axis=1) > 0.75).all(), size  # in the frame's pixels


def test_one_plane_a_frame_also_with_other_table_settings() -> None:
    """The detector's depth channel and scale use the planning scene's fit (cfg.table), so a
    frame is fitted once whatever the table settings."""
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame

    frame = load_frame(ROOT / "fixtures" / "covered_box_can.npz")
    for overrides in ([], ["table.ransac_iterations=150", "table.seed=3"]):
        cfg = load_config(None, overrides)
        planner = Planner(cfg, resolve_tree_path(cfg))
        plan = planner.run(frame).plan.to_dict()
        assert plan["action"] != "none"
        fits = [k for k in frame.derived if isinstance(k, tuple) and k[0] == "table_plane"]
        assert len(fits) == 1, (overrides, fits)


def test_the_scale_range_is_the_weights_own(tmp_path) -> None:
    """auto: the shipped weights' card records their training range; weights that record none
    (a run trained before mgbt train wrote it) keep image_size, whatever camera they learned."""
    import shutil

    from mgbt.config import load_config
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.weights import shipped_weights_path

    assert YoloDetector.from_config(load_config(None)).scale_range == (330.0, 520.0)
    mine = tmp_path / "mine.pt"
    shutil.copy(shipped_weights_path("gbd", "regress"), mine)  # no card beside it
    cfg = load_config(None, [f"detector.weights={mine}"])
    assert YoloDetector.from_config(cfg).scale_range is None
    cfg = load_config(None, [f"detector.weights={mine}", "detector.scale_range_px_per_m=[300,400]"])
    assert YoloDetector.from_config(cfg).scale_range == (300.0, 400.0)
