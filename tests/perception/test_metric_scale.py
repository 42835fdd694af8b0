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



def test_metric_size_middle_brings_frames_outside_to_the_middle_from_enough_pixels() -> None:
    rng = (330.0, 520.0)
    mid = (330.0 * 520.0) ** 0.5  # 414
    # in range: kept, whatever the target
    assert metric_size(480, 640, 320, 857.0, rng, target="middle") == 320
    # a fine sensor seen small at 320 (848 wide, fx 430 at 0.65 m: 662 px/m, 250 at 320):
    # to the middle, not the bottom end
    assert metric_size(480, 848, 320, 662.0, rng, target="middle") == round(320 * mid / (662 * 320 / 848))
    assert metric_size(480, 848, 320, 662.0, rng) == round(320 * 330 / (662 * 320 / 848))
    # an image that holds 450 px/m: to 0.8 of its own pixels (360), short of the middle
    assert metric_size(480, 640, 320, 450.0, rng, target="middle") == round(320 * 360 / 225)
    # a wide lens far away whose image holds only 362 px/m: 0.8 of that is below the range,
    # so the range's bottom end, as with nearest (never upsampled to the middle)
    assert metric_size(480, 640, 320, 362.0, rng, target="middle") == round(320 * 330 / 181)
    # ... and one below the range is upsampled to the range's bottom, as with nearest
    assert metric_size(480, 640, 320, 300.0, rng, target="middle") == round(320 * 330 / 150)
    # too fine: down to the middle
    assert metric_size(480, 640, 320, 1300.0, rng, target="middle") == round(320 * mid / 650)
    with pytest.raises(ValueError, match="nearest | middle"):
        metric_size(480, 640, 320, 1300.0, rng, target="centre")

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
        # in the frame's pixels (a box mapped back at the wrong scale or offset scores ~0;
        # these are the network's own errors, a few pixels: 0.71-0.93 with the shipped weights)
        assert (ariou(d.rboxes, gt).max(axis=1) > 0.6).all(), size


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
    """auto: the range the weights record (in their metadata, or else in their card); weights
    that record none (a run trained before mgbt train wrote it) keep image_size, whatever
    camera they learned."""
    import shutil

    from mgbt.config import load_config
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.weights import load_weights, save_weights, shipped_weights_path

    assert YoloDetector.from_config(load_config(None)).scale_range == (414.0, 520.0)
    copy = tmp_path / "copy.pt"
    shutil.copy(shipped_weights_path("gbd", "regress"), copy)  # no card beside it: the metadata says
    assert YoloDetector.from_config(load_config(None, [f"detector.weights={copy}"])).scale_range == (414.0, 520.0)
    sd, meta = load_weights(copy)
    meta.pop("scale_range_px_per_m")
    mine = tmp_path / "mine.pt"
    save_weights(mine, sd, meta)
    cfg = load_config(None, [f"detector.weights={mine}"])
    assert YoloDetector.from_config(cfg).scale_range is None
    cfg = load_config(None, [f"detector.weights={mine}", "detector.scale_range_px_per_m=[300,400]"])
    assert YoloDetector.from_config(cfg).scale_range == (300.0, 400.0)


def _preset_data(tmp_path: Path, name: str, n: int = 2) -> Path:
    from mgbt.config import load_config
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.sim.dataset import generate_dataset

    opts = camera_synth_options(load_config(None, []), name, seed=4, scale=0.5)
    generate_dataset(opts.__class__(**{**opts.__dict__, "out": str(tmp_path / name)}), n)
    return tmp_path / name


def test_training_holds_frames_to_the_scale_range_as_the_detector_does(tmp_path) -> None:
    """train.scale_range_px_per_m: each training frame is resized to the long side the
    detector gives the same frame, and the augmentation's shift then reaches every box of a
    frame larger than the canvas."""
    from mgbt.config import load_config
    from mgbt.perception.anchors import build_anchors
    from mgbt.perception.data import ObbDataset, network_long_sides, open_dataset, read_split, sample_frame
    from mgbt.perception.detector import YoloDetector

    root = _preset_data(tmp_path, "wide_640_far")  # 320x240, fx 190 at ~1 m: about 95 network px/m
    rng = (330.0, 520.0)
    cfg = load_config(None, ["detector.scale_range_px_per_m=[330,520]", "train.depth_noise=0", "train.colour_jitter=0"])
    samples = read_split(open_dataset(root), "all", cfg.class_names, "gbd")
    sides = network_long_sides(samples, 320, rng)
    det = YoloDetector.from_config(cfg)
    assert sides == [det.network_size(sample_frame(s)) for s in samples]
    assert all(n > 320 for n in sides)  # upsampled: the same scale the detector holds it to
    assert network_long_sides(samples, 320, None) == [320, 320]

    anchors = build_anchors(np.array([[20.0, 8], [30, 12], [40, 16]]), cfg.detector.anchor_angles_deg, [8, 16, 32])
    ds = ObbDataset(samples, "gbd", 320, anchors, cfg.train, augment=True, seed=1, long_sides=sides)
    for i, s in enumerate(samples):
        img, boxes = ds._load_resized(i)
        assert max(img.shape[:2]) == sides[i]
        assert np.allclose(boxes[:, 2:4], s.boxes[:, 2:4] * sides[i] / max(s.hw))
    i = int(np.argmax([len(s.boxes) for s in samples]))
    seen = set()
    for epoch in range(60):
        ds.set_epoch(epoch)
        img, boxes, _ = ds.item_numpy(i)
        assert img.shape == (320, 320, 3)
        ref = ds._load_resized(i)[1]
        # which boxes of the frame this crop shows: the one of nearest aspect and size (a
        # similarity keeps both up to the zoom of at most 15 %)
        for b in boxes:
            aspect = np.abs(np.log(ref[:, 2] / ref[:, 3]) - np.log(b[2] / b[3]))
            seen.add(int(np.argmin(aspect + np.abs(np.log(ref[:, 2] * ref[:, 3] / (b[2] * b[3]))))))
    assert len(seen) == len(samples[i].boxes)



def test_metric_zoom_spreads_every_frame_over_the_scale_range(tmp_path) -> None:
    """train.metric_zoom: each frame's zoom brings its table to a network px/m drawn
    log-uniform over train.scale_range_px_per_m (both ends reached, none outside), and the
    boxes follow it; off, the zoom is 1 +- scale around where the frame was held."""
    from mgbt.config import load_config
    from mgbt.perception.anchors import build_anchors
    from mgbt.perception.data import ObbDataset, network_scales, open_dataset, read_split

    root = _preset_data(tmp_path, "d415_640")  # 320x240, fx 300 at 0.6-0.8 m: in range at 320
    rng = (330.0, 520.0)
    sets = ["train.scale_range_px_per_m=[330,520]", "train.depth_noise=0", "train.colour_jitter=0"]
    cfg_on = load_config(None, sets + ["train.metric_zoom=true"])
    cfg_off = load_config(None, sets)
    samples = read_split(open_dataset(root), "all", cfg_on.class_names, "gbd")
    scales = network_scales(samples, 320, rng)
    assert all(ppm is not None and rng[0] <= ppm <= rng[1] for _, ppm in scales)
    assert network_scales(samples, 320, None) == [(320, None)] * len(samples)
    anchors = build_anchors(np.array([[20.0, 8], [30, 12], [40, 16]]), cfg_on.detector.anchor_angles_deg, [8, 16, 32])
    i = int(np.argmax([len(s.boxes) for s in samples]))
    kw = dict(augment=True, seed=3, long_sides=[n for n, _ in scales], px_per_m=[p for _, p in scales])
    on = ObbDataset(samples, "gbd", 320, anchors, cfg_on.train, **kw)
    off = ObbDataset(samples, "gbd", 320, anchors, cfg_off.train, **kw)
    ppm0 = scales[i][1]
    reached, zooms_off = [], []
    for epoch in range(200):
        on.set_epoch(epoch)
        off.set_epoch(epoch)
        z = on._zoom(i)
        assert z is not None and off._zoom(i) is None
        reached.append(ppm0 * z)
        M = augment_affine_of(on, i)
        assert np.isclose(np.sqrt(abs(np.linalg.det(M[:, :2]))), z)  # the canvas is zoomed by it
        zooms_off.append(np.sqrt(abs(np.linalg.det(augment_affine_of(off, i)[:, :2]))))
    reached = np.array(reached)
    assert reached.min() >= rng[0] - 1e-6 and reached.max() <= rng[1] + 1e-6
    assert reached.min() < 345 and reached.max() > 500  # both ends, not only near the frame's own scale
    assert np.median(reached) == pytest.approx((rng[0] * rng[1]) ** 0.5, rel=0.06)  # log-uniform
    assert min(zooms_off) >= 0.85 - 1e-9 and max(zooms_off) <= 1.15 + 1e-9
    # no scale known (a stored GBD image without depth and K): the usual zoom
    blind = ObbDataset(samples, "gbd", 320, anchors, cfg_on.train, augment=True, seed=3)
    assert blind._zoom(i) is None


def augment_affine_of(ds, i: int) -> np.ndarray:
    """The affine ``ds.item_numpy(i)`` warps sample ``i`` with (the same draws)."""
    from mgbt.perception.data import augment_affine

    img = ds._load_resized(i)[0]
    r = np.random.default_rng([ds.seed, ds.epoch, i])
    img = ds._photometric(img, r)
    c = ds.cfg
    return augment_affine(img.shape[:2], ds.size, r, c.flip, c.rot90, c.scale, c.shift, ds._zoom(i))


def test_the_sizing_of_training_frames_is_cached_between_runs(tmp_path, monkeypatch) -> None:
    """network_long_sides keeps each frame's table scale in MGBT_CACHE_DIR: a second run
    reads no frame and gives the same sizes; a frame written again is measured again; a
    broken cache file is measured over, and MGBT_CACHE_DIR=off keeps nothing."""
    import os

    from mgbt.config import load_config
    from mgbt.perception import data as D
    from mgbt.perception import scales  # where network_long_sides looks sample_frame up

    root = _preset_data(tmp_path, "wide_640_far")
    samples = D.read_split(D.open_dataset(root), "all", load_config().class_names, "gbd")
    cache_dir = tmp_path / "cache"
    monkeypatch.setenv("MGBT_CACHE_DIR", str(cache_dir))
    rng = (330.0, 520.0)
    first = D.network_long_sides(samples, 320, rng)
    assert (cache_dir / "table-scale.json").is_file() and all(n > 320 for n in first)
    read = []
    real = D.sample_frame
    monkeypatch.setattr(scales, "sample_frame", lambda s: read.append(s.name) or real(s))
    assert D.network_long_sides(samples, 320, rng) == first and read == []
    assert D.network_long_sides(samples, 320, (100.0, 120.0)) != first and read == []  # another range: no frame read
    f = samples[0].frame if samples[0].source != "depth" and samples[0].frame is not None else samples[0].depth
    os.utime(f, ns=(os.stat(f).st_atime_ns, os.stat(f).st_mtime_ns + 10**9))
    assert D.network_long_sides(samples, 320, rng) == first and read == [samples[0].name]
    (cache_dir / "table-scale.json").write_text("{not json")
    assert D.network_long_sides(samples, 320, rng) == first and len(read) == 1 + len(samples)
    monkeypatch.setenv("MGBT_CACHE_DIR", "off")
    off = tmp_path / "off"
    monkeypatch.setenv("XDG_CACHE_HOME", str(off))
    assert D.network_long_sides(samples, 320, rng) == first and not off.exists()


def test_the_augmentation_keeps_its_shift_for_images_inside_the_canvas() -> None:
    from mgbt.perception.data import augment_affine

    for seed in range(20):
        M = augment_affine((240, 320), 320, np.random.default_rng(seed), shift=0.08)
        c = M[:, :2] @ np.array([159.5, 119.5]) + M[:, 2]
        assert np.all(np.abs(c - 159.5) <= 0.08 * 320 + 1e-9)
        big = augment_affine((480, 900), 320, np.random.default_rng(seed), shift=0.08)
        cb = big[:, :2] @ np.array([449.5, 239.5]) + big[:, 2]
        assert np.all(np.abs(cb - 159.5) <= 0.08 * 320 + (np.array([900, 900]) - 320) / 2 + 1e-9)


def test_the_crops_of_a_large_image_reach_its_every_part() -> None:
    """Held to a metric scale, a frame can be larger than the canvas: over the epochs the
    canvas centre falls all along its long side, not only near its middle."""
    from mgbt.perception.data import augment_affine

    along = []
    for seed in range(300):
        M = augment_affine((480, 900), 320, np.random.default_rng(seed), rot90=False, flip=0.0, shift=0.08)
        src = np.linalg.solve(M[:, :2], np.array([159.5, 159.5]) - M[:, 2])  # the image point at the canvas centre
        along.append(src[0])
    assert min(along) < 900 * 0.25 and max(along) > 900 * 0.75


def test_a_held_range_is_what_the_weights_record() -> None:
    from mgbt.config import load_config
    from mgbt.perception.train import training_scale_range

    cfg = load_config(None, ["train.scale_range_px_per_m=[300,500]"])
    assert training_scale_range([], cfg) == [300.0, 500.0]  # no frame read
    with pytest.raises(Exception, match="lo <= hi"):
        load_config(None, ["train.scale_range_px_per_m=[500,300]"])


def test_magnify_blur_shows_samples_as_a_magnified_far_window(tmp_path) -> None:
    """train.magnify_blur: a sample drawn for it is area-downsampled and upsampled back (the
    same size, less fine detail: what the detector's magnified far window looks like), its
    boxes unchanged; 0 leaves every sample exactly as before, the other draws untouched."""
    import cv2

    from mgbt.config import load_config
    from mgbt.perception.anchors import build_anchors
    from mgbt.perception.data import ObbDataset, open_dataset, read_split

    root = _preset_data(tmp_path, "d415_640")
    base = ["train.depth_noise=0", "train.colour_jitter=0"]
    cfg_on = load_config(None, base + ["train.magnify_blur=1.0", "train.magnify_blur_max=3"])
    cfg_off = load_config(None, base)
    samples = read_split(open_dataset(root), "all", cfg_on.class_names, "gbd")
    anchors = build_anchors(np.array([[20.0, 8], [30, 12], [40, 16]]), cfg_on.detector.anchor_angles_deg, [8, 16, 32])
    on = ObbDataset(samples, "gbd", 320, anchors, cfg_on.train, augment=True, seed=5)
    off = ObbDataset(samples, "gbd", 320, anchors, cfg_off.train, augment=True, seed=5)
    plain = ObbDataset(samples, "gbd", 320, anchors, cfg_off.train, augment=True, seed=5, cache=False)
    sharp = lambda im: float(np.abs(cv2.Laplacian(im[..., 1].astype(np.float32), cv2.CV_32F)).mean())
    for epoch in range(3):
        for ds in (on, off, plain):
            ds.set_epoch(epoch)
        a, ba, ca = on.item_numpy(0)
        b, bb, cb = off.item_numpy(0)
        assert a.shape == b.shape and np.array_equal(ba, bb) and np.array_equal(ca, cb)
        assert sharp(a) < sharp(b)  # the same view, its detail from fewer pixels
        assert np.array_equal(b, plain.item_numpy(0)[0])  # off: as before (and cache or not)
    img = off._load_resized(0)[0]
    assert np.array_equal(off._magnify_blur(img, 0), img)
