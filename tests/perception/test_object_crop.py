"""The object crop (detector.crop_to_objects): the network runs only on the window of the
canvas that holds what stands above the table, and gives the boxes it gives on the whole canvas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgbt.geometry.iou import ariou
from mgbt.perception.encode import letterbox_params
from mgbt.perception.inputs import ObjectCrop, encode_height, object_region

ROOT = Path(__file__).resolve().parents[2]
RANGE_M = 0.15  # the default depth channel's range


def _table(H: int = 480, W: int = 640) -> tuple[np.ndarray, np.ndarray]:
    """An empty table as the detector's depth channel (height 0) and its no-reading mask."""
    return np.zeros((H, W), np.uint8), np.zeros((H, W), bool)


def _stand(height8: np.ndarray, rows: slice, cols: slice, height_m: float) -> None:
    height8[rows, cols] = encode_height(np.array(height_m), RANGE_M)


def test_the_region_holds_what_stands_above_the_table_grown_by_the_margin() -> None:
    h8, holes = _table()
    _stand(h8, slice(100, 140), slice(200, 260), 0.05)  # a 5 cm box
    px_per_m = 500.0  # margin 0.05 m -> 25 px
    x0, y0, x1, y1 = object_region(h8, holes, px_per_m, RANGE_M)
    # the box and 25 px around it, give or take the grid the regions are found on (f = 3 px)
    assert 200 - 25 - 3 <= x0 <= 200 - 25 and 100 - 25 - 3 <= y0 <= 100 - 25
    assert 260 + 25 <= x1 <= 260 + 25 + 3 and 140 + 25 <= y1 <= 140 + 25 + 3
    # a second object far away widens it to hold both
    _stand(h8, slice(400, 430), slice(500, 520), 0.03)
    x0b, y0b, x1b, y1b = object_region(h8, holes, px_per_m, RANGE_M)
    assert (x0b, y0b) == (x0, y0) and x1b >= 520 + 25 and y1b >= 430 + 25


def test_noise_and_what_lies_flat_do_not_count() -> None:
    rng = np.random.default_rng(0)
    h8, holes = _table()
    _stand(h8, slice(100, 140), slice(200, 260), 0.05)
    ref = object_region(h8, holes, 500.0, RANGE_M)
    # speckle: single tall pixels and pixel pairs anywhere (flying pixels), smaller than 1 cm^2
    ys, xs = rng.integers(0, 480, 300), rng.integers(0, 640, 300)
    h8[ys, xs] = 255
    h8[ys, np.minimum(xs + 1, 639)] = 255
    # a towel lying flat, 4 mm thick, over a large area
    _stand(h8, slice(300, 460), slice(20, 300), 0.004)
    assert object_region(h8, holes, 500.0, RANGE_M) == ref
    # ... but the same area 2 cm high is an object (a wrinkle, a covered box)
    _stand(h8, slice(300, 460), slice(20, 300), 0.02)
    x0, y0, x1, y1 = object_region(h8, holes, 500.0, RANGE_M)
    assert x0 == 0 and y1 >= 460  # 20 px from the edge, less the margin: clipped to the image


def test_holes_inside_the_view_count_and_those_at_its_border_do_not() -> None:
    h8, holes = _table()
    _stand(h8, slice(100, 140), slice(200, 260), 0.05)
    ref = object_region(h8, holes, 500.0, RANGE_M)
    holes[:, :40] = True  # a stereo camera's invalid band at the left edge
    holes[400:415, 300:315] = True  # a 3 cm hole on the table: smaller than any object
    rng = np.random.default_rng(1)
    holes[rng.random(holes.shape) < 0.05] = True  # scattered dropouts, 5 % of the pixels
    assert object_region(h8, holes, 500.0, RANGE_M) == ref
    holes[350:400, 500:560] = True  # a dark object with no reading at all
    x0, y0, x1, y1 = object_region(h8, holes, 500.0, RANGE_M)
    assert x1 >= 560 + 25 - 3 and y1 >= 400 + 25 - 3 and (x0, y0) == ref[:2]  # give or take a block


def test_no_region_when_there_is_nothing_to_cut() -> None:
    h8, holes = _table()
    assert object_region(h8, holes, 500.0, RANGE_M) is None  # an empty table: the whole frame
    _stand(h8, slice(100, 140), slice(200, 260), 0.05)
    assert object_region(h8, holes, None, RANGE_M) is None  # no plane, no scale
    assert object_region(h8, holes, float("nan"), RANGE_M) is None
    _stand(h8, slice(20, 460), slice(20, 620), 0.05)  # objects everywhere
    assert object_region(h8, holes, 500.0, RANGE_M) is None
    assert object_region(h8, holes, 500.0, RANGE_M, ObjectCrop(max_share=1.0)) == (0, 0, 640, 480)


def test_the_window_is_on_the_network_grid_and_holds_the_region() -> None:
    lb = letterbox_params(480, 640, 320, rect=True, stride=32)  # r 0.5, canvas 320 x 256, oy 8
    cx0, cy0, cx1, cy1 = lb.window((200, 100, 260, 140), 32)
    assert all(v % 32 == 0 for v in (cx0, cy0, cx1, cy1))
    assert cx0 <= 200 * 0.5 and cx1 >= 260 * 0.5 and cy0 <= 100 * 0.5 + 8 and cy1 >= 140 * 0.5 + 8
    assert lb.window((0, 0, 640, 480), 32) == (0, 0, lb.canvas_w, lb.canvas_h)


@pytest.mark.parametrize("name", ["rigid_apart_three", "rigid_apart_tilt30", "covered_box_can", "push_packed"])
def test_detections_with_the_crop_are_those_of_the_whole_frame(name) -> None:
    """The shipped detector on a fixture, crop on and off: the same objects, the same boxes
    (within the few pixels the missing bare table changes at the window's edge), in the
    frame's own pixels, for a fraction of the network's pixels."""
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    frame = load_frame(ROOT / "fixtures" / f"{name}.npz")
    crop = YoloDetector.from_config(load_config(None))
    whole = YoloDetector.from_config(load_config(None, ["detector.crop_to_objects=false"]))
    assert crop.object_crop is not None and whole.object_crop is None
    a, b = crop.detect(frame), whole.detect(frame)
    # the towel mask's detections are of what each run saw: a towel beyond the windows is not
    box = crop.towel_class
    a, b = a.subset(a.classes != box), b.subset(b.classes != box)
    assert crop.last_network_share < 0.85 and whole.last_network_share == 1.0
    assert len(a) == len(b) >= len(frame.gt_rboxes)
    assert (ariou(a.rboxes, b.rboxes).max(axis=1) > 0.9).all()
    # every true box found as well as on the whole frame (the packed toothpastes are hard for
    # both: the session 12 weights also lay a fourth box between two of them, crop or not)
    fit_a, fit_b = ariou(frame.gt_rboxes, a.rboxes).max(axis=1), ariou(frame.gt_rboxes, b.rboxes).max(axis=1)
    assert fit_a.mean() > fit_b.mean() - 0.02 and fit_a.min() > 0.5


def test_a_region_given_by_hand_maps_back_to_the_frame() -> None:
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    det = YoloDetector.from_config(load_config(None, ["detector.crop_to_objects=false"]))
    frame = load_frame(ROOT / "fixtures" / "rigid_apart_three.npz")
    img = det.compose(frame)
    gt = frame.gt_rboxes
    x0 = int(max(0, np.floor(gt[:, 0].min() - 120)))
    x1 = int(min(640, np.ceil(gt[:, 0].max() + 120)))
    d = det.detect_images([img], [320], [(x0, 0, x1, 480)])[0]
    assert det.last_network_share < 1.0
    assert len(d) == 3 and (ariou(d.rboxes, gt).max(axis=1) > 0.6).all()
    with pytest.raises(ValueError, match="outside"):
        det.detect_images([img], [320], [(0, 0, 700, 480)])


def test_objects_apart_run_the_network_one_window_each() -> None:
    """detector.crop_split_share: objects in opposite corners of a wide view run the network
    on one window each instead of the rectangle spanning them (or, past max_share, the whole
    frame): a fraction of the pixels, the same boxes (one NMS over the windows)."""
    from mgbt.config import load_config
    from mgbt.frame import validate_arrays
    from mgbt.perception.detector import YoloDetector
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.sim.dataset import make_frame

    cfg = load_config(None)  # every window at the frame's scale (crop_window_scale off)
    split = YoloDetector.from_config(cfg)
    one = YoloDetector.from_config(load_config(None, ["detector.crop_split_share=0"]))
    opts = camera_synth_options(cfg, "wide_640_far", 4242)
    for i in (1, 3, 4):  # scenes of seed 4242 whose objects lie apart
        frame = validate_arrays(make_frame(i, opts).frame_arrays(), source=f"wide{i}")
        a, b = split.detect(frame), one.detect(frame)
        # the towel mask's parts are of what each saw (the table between windows is not seen apart)
        a, b = a.subset(a.classes != split.towel_class), b.subset(b.classes != one.towel_class)
        assert split.last_windows >= 2 and one.last_windows == 1
        assert split.last_network_share < 0.6 * one.last_network_share
        assert len(a) == len(b) >= len(frame.gt_rboxes)
        # the same boxes within what the missing table between the windows changes (0.84 at the least)
        assert (ariou(a.rboxes, b.rboxes).max(axis=1) > 0.8).all()
        assert set(a.classes.tolist()) == set(b.classes.tolist())
        assert (ariou(frame.gt_rboxes, a.rboxes).max(axis=1) > 0.7).all()


def test_windows_apart_each_reach_the_network_at_the_scale_it_learned() -> None:
    """detector.crop_window_scale: on a tilted wide view the windows apart are letterboxed
    each at the table's px/m under its own centre, so every one reaches the network inside
    the weights' training range (the frame's one scale leaves the far side below it); boxes
    still land on the objects, in the frame's pixels."""
    from mgbt.config import load_config
    from mgbt.frame import validate_arrays
    from mgbt.perception.detector import YoloDetector
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.perception.inputs import frame_px_per_m, windows_apart
    from mgbt.sim.dataset import make_frame

    cfg = load_config(None, ["detector.crop_window_scale=true"])
    det = YoloDetector.from_config(cfg)
    flat = YoloDetector.from_config(load_config(None))
    assert det.object_crop.window_scale and not flat.object_crop.window_scale
    lo, hi = det.scale_range
    opts = camera_synth_options(cfg, "wide_640_far", 4242)
    spreads = []
    for i in (1, 3, 4):  # scenes of seed 4242 whose objects lie apart
        frame = validate_arrays(make_frame(i, opts).frame_arrays(), source=f"wide{i}")
        img = det.compose(frame)
        wins = windows_apart(det.region(frame, img), img.shape[:2], det.object_crop)
        assert wins is not None and len(wins) >= 2
        long_side = max(img.shape[:2])
        at = [frame_px_per_m(frame, det.table_fit, w) * det.window_size(frame, w) / long_side for w in wins]
        assert all(lo - 2 <= a <= hi + 2 for a in at), at  # network px/m of each window, within rounding
        frame_at = frame_px_per_m(frame, det.table_fit, wins[0]) * det.network_size(frame, img) / long_side
        spreads.append(frame_at)
        d = det.detect(frame)
        assert det.last_windows == len(wins)
        assert (ariou(frame.gt_rboxes, d.rboxes).max(axis=1) > 0.7).all()
    # the top (far) window of at least one view lay below the range at the frame's one scale
    assert min(spreads) < lo


def test_windows_apart_are_judged_in_image_pixels() -> None:
    from mgbt.perception.inputs import ObjectCrop, windows_apart

    crop = ObjectCrop()
    hw = (480, 640)
    assert windows_apart([(0, 0, 50, 50)], hw, crop) is None  # one: the frame's scale
    assert windows_apart([(0, 0, 50, 50), (40, 40, 90, 90)], hw, crop) is None  # they overlap: one
    assert windows_apart([(0, 0, 50, 50), (500, 400, 600, 470)], hw, crop) == [(0, 0, 50, 50), (500, 400, 600, 470)]
    # together nearly all of their bounding rectangle: one window
    assert windows_apart([(0, 0, 100, 50), (102, 0, 200, 50)], hw, crop) is None
    assert windows_apart([(0, 0, 100, 50), (102, 0, 200, 50)], hw, ObjectCrop(split_share=1.0)) is not None
    # most of the image: the whole frame
    assert windows_apart([(0, 0, 320, 480), (330, 0, 640, 480)], hw, ObjectCrop(split_share=1.0)) is None


def test_a_long_side_per_region_needs_as_many_regions() -> None:
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    det = YoloDetector.from_config(load_config(None))
    frame = load_frame(ROOT / "fixtures" / "rigid_apart_three.npz")
    img = det.compose(frame)
    d = det.detect_images([img], [[320, 480]], [[(0, 0, 320, 480), (320, 0, 640, 480)]])[0]
    assert len(d) >= 3 and det.last_windows == 2
    with pytest.raises(ValueError, match="2 long sides for 1 regions"):
        det.detect_images([img], [[320, 480]], [[(0, 0, 320, 480)]])
    with pytest.raises(ValueError, match="needs a list of regions"):
        det.detect_images([img], [[320]], [None])


def test_rectangles_that_overlap_merge() -> None:
    from mgbt.perception.inputs import bounding_rect, merge_overlapping

    assert merge_overlapping([(0, 0, 10, 10), (5, 5, 20, 20), (30, 0, 40, 10)]) == [(0, 0, 20, 20), (30, 0, 40, 10)]
    # a chain: the third overlaps only what the first two became
    assert merge_overlapping([(0, 0, 10, 10), (20, 0, 30, 10), (8, 0, 22, 5)]) == [(0, 0, 30, 10)]
    assert merge_overlapping([(0, 0, 10, 10), (10, 0, 20, 10)]) == [(0, 0, 10, 10), (10, 0, 20, 10)]  # touching is apart
    assert bounding_rect([(0, 5, 10, 10), (30, 0, 40, 8)]) == (0, 0, 40, 10) and bounding_rect([]) is None
