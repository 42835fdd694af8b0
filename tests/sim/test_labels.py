"""Ground truth boxes match what the camera sees; label files round-trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgbt.errors import MgbtError
from mgbt.geometry.iou import ariou
from mgbt.geometry.rbox import corners, min_area_box
from mgbt.perception.data import parse_dota, parse_yolo_obb
from mgbt.sim.labels import format_dota, format_yolo_obb
from mgbt.sim.synth import DEFAULT_CLASS_NAMES

NAMES = list(DEFAULT_CLASS_NAMES)


def _pixel_box_ariou(f) -> list[tuple[int, float]]:
    """ArIOU of gt_rboxes against the min-area rectangle of each visible object's pixels."""
    out = []
    ids = f.render.instance_ids
    for row, k in enumerate(f.gt_objects):
        t = f.truth[int(k)]
        if t.covered or t.visible_fraction < 0.9:
            continue
        ys, xs = np.nonzero(ids == k)
        box = min_area_box(np.stack([xs, ys], axis=1).astype(float))
        out.append((int(k), float(ariou(box[None], f.gt_rboxes[row][None].astype(float))[0, 0])))
    return out


def test_gt_boxes_match_the_instance_pixels(full_frames) -> None:
    scores = [s for f in full_frames for _, s in _pixel_box_ariou(f)]
    assert len(scores) >= 15
    assert min(scores) >= 0.85, sorted(scores)[:5]


def test_gt_boxes_match_on_a_tilted_camera() -> None:
    from mgbt.sim.fixtures import make_fixture

    f = make_fixture("rigid_apart_tilt30")
    scores = _pixel_box_ariou(f)
    assert len(scores) == 3 and min(s for _, s in scores) >= 0.85


def test_covered_objects_get_covered_classes(full_frames) -> None:
    n_cov = 0
    for f in full_frames:
        for row, k in enumerate(f.gt_objects):
            t, o = f.truth[int(k)], f.scene.objects[int(k)]
            name = NAMES[int(f.gt_classes[row])]
            if t.covered:
                n_cov += 1
                assert t.under_towel is not None
                assert name == ("covered_rectangle" if o.shape == "box" else "covered_cylinder")
            else:
                # default sim.covered_visible_fraction = 1.0: no towel lies over a rigid-labelled object
                assert t.under_towel is None
                assert name == o.cls
    assert n_cov >= 3


def _random_boxes(rng, n, W=640, H=480):
    b = np.stack(
        [
            rng.uniform(60, W - 60, n),
            rng.uniform(60, H - 60, n),
            rng.uniform(20, 100, n),
            rng.uniform(10, 20, n),
            rng.uniform(0, 180, n),
        ],
        axis=1,
    )
    return b


def _close(a: np.ndarray, b: np.ndarray, tol: float = 0.5) -> bool:
    ca, cb = corners(a), corners(b)
    # same rectangle: every corner of a lies within tol of some corner of b
    d = np.linalg.norm(ca[:, :, None, :] - cb[:, None, :, :], axis=-1).min(-1)
    return bool(d.max() <= tol)


def test_yolo_obb_and_dota_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    boxes = _random_boxes(rng, 25)
    classes = rng.integers(0, 5, 25)
    y = tmp_path / "a.txt"
    y.write_text(format_yolo_obb(boxes, classes, 640, 480))
    rb, rc = parse_yolo_obb(y, (480, 640), 5)
    assert np.array_equal(rc, classes) and _close(rb, boxes)
    d = tmp_path / "b.txt"
    d.write_text("imagesource:mgbt\ngsd:null\n" + format_dota(boxes, classes, NAMES, [i % 2 == 0 for i in range(25)]))
    db, dc, diff = parse_dota(d, NAMES)
    assert np.array_equal(dc, classes) and _close(db, boxes)
    assert diff.tolist() == [i % 2 == 0 for i in range(25)]
    # empty files are fine
    (tmp_path / "e.txt").write_text("")
    assert parse_yolo_obb(tmp_path / "e.txt", (480, 640), 5)[0].shape == (0, 5)


def test_frame_gt_round_trips_through_label_text(full_frames, tmp_path: Path) -> None:
    for i, f in enumerate(full_frames):
        p = tmp_path / f"{i}.txt"
        p.write_text(format_yolo_obb(f.gt_rboxes, f.gt_classes, 640, 480))
        rb, rc = parse_yolo_obb(p, (480, 640), 5)
        inside = np.all((corners(f.gt_rboxes) >= 0) & (corners(f.gt_rboxes) <= [639.5, 479.5]), axis=(1, 2))
        assert np.array_equal(rc, f.gt_classes)
        if inside.any():
            assert _close(rb[inside], f.gt_rboxes[inside].astype(float))


@pytest.mark.parametrize(
    "text, fmt, problem",
    [
        ("0 0.1 0.1 0.2 0.1 0.2 0.2\n", "yolo", "got 7 fields"),
        ("0 0.1 0.1 0.2 0.1 0.2 0.2 0.1 x\n", "yolo", "not numbers"),
        ("7 0.1 0.1 0.2 0.1 0.2 0.2 0.1 0.2\n", "yolo", "class 7 is not in the config's 5 classes"),
        ("1.5 0.1 0.1 0.2 0.1 0.2 0.2 0.1 0.2\n", "yolo", "not a class index"),
        ("0 10 10 20 10 20 20 10 20\n", "yolo", "normalised"),
        ("0 0.1 0.1 0.1 0.1 0.1 0.1 0.1 0.1\n", "yolo", "degenerate box"),
        ("10 10 20 10 20 20 10 20 teapot 0\n", "dota", "class 'teapot' is not in the config's classes"),
        ("10 10 20 10 20 20 10 20\n", "dota", "fields"),
    ],
)
def test_bad_label_lines_name_the_file_and_line(tmp_path: Path, text: str, fmt: str, problem: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text("\n" + text)
    with pytest.raises(MgbtError) as e:
        if fmt == "yolo":
            parse_yolo_obb(p, (480, 640), 5)
        else:
            parse_dota(p, NAMES)
    msg = str(e.value)
    assert msg.startswith(f"{p}:2: ") and problem in msg
