"""Readers (YOLO-OBB, DOTA) and augmentation that keeps the boxes on their objects."""

from __future__ import annotations

import numpy as np
import pytest

from tests.perception.yolo_tinydata import CLASSES, write_dataset

from mgbt.config import load_config
from mgbt.errors import MgbtError
from mgbt.frame import load_frame
from mgbt.geometry.iou import ariou_pairs
from mgbt.geometry.rbox import rbox_pixel_mask, scale, to_poly8
from mgbt.perception.data import ObbDataset, open_dataset, read_split


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("data") / "d", n_train=4, n_val=2, size=96, seed=9, n_objects=3)


def test_yolo_obb_reader_matches_the_frames(tiny):
    ds = open_dataset(tiny)
    assert ds.label_format == "yolo-obb" and ds.splits == ["train", "val"] and ds.names == CLASSES
    samples = read_split(ds, "all", load_config().class_names)
    assert len(samples) == 6
    for s in samples:
        fr = load_frame(s.frame)
        assert s.hw == (96, 96)
        assert np.array_equal(s.classes, fr.gt_classes)
        assert np.all(ariou_pairs(s.boxes, fr.gt_rboxes) > 0.999)


def test_dota_reader(tiny, tmp_path):
    import shutil

    root = tmp_path / "dota"
    shutil.copytree(tiny / "images", root / "images")
    shutil.copy(tiny / "data.yaml", root / "data.yaml")  # images/ hold GBD (mgbt: {input: gbd})
    s0 = read_split(open_dataset(tiny), "train", CLASSES)
    (root / "labelTxt" / "train").mkdir(parents=True)
    for s in s0:
        lines = ["imagesource:test", "gsd:null"]
        for b, c in zip(to_poly8(s.boxes), s.classes):
            lines.append(" ".join(f"{v:.2f}" for v in b) + f" {CLASSES[c]} 0")
        (root / "labelTxt" / "train" / f"{s.name.split('/')[1]}.txt").write_text("\n".join(lines) + "\n")
    ds = open_dataset(root)
    assert ds.label_format == "dota"
    s1 = read_split(ds, "train", CLASSES)
    for a, b in zip(s0, s1):
        assert np.array_equal(a.classes, b.classes)
        assert np.all(ariou_pairs(a.boxes, b.boxes) > 0.99)


def test_reader_errors_name_file_and_line(tiny, tmp_path):
    import shutil

    root = tmp_path / "bad"
    shutil.copytree(tiny, root)
    (root / "labels" / "train" / "00000.txt").write_text("0 0.1 0.2 0.3\n")
    with pytest.raises(MgbtError, match=r"00000.txt:1: expected 'class x1 y1"):
        read_split(open_dataset(root), "train", CLASSES)
    with pytest.raises(MgbtError, match="no split 'test'"):
        read_split(open_dataset(tiny), "test", CLASSES)
    with pytest.raises(MgbtError, match="not in the config's classes"):
        read_split(open_dataset(tiny), "train", ["toothpaste", "box"])


@pytest.mark.parametrize("seed", range(6))
def test_augmentation_keeps_boxes_on_their_objects(tiny, seed):
    cfg = load_config(None, ["train.depth_noise=0", "train.colour_jitter=0", "train.scale=0.2", "train.shift=0.1"])
    samples = read_split(open_dataset(tiny), "train", CLASSES)
    from mgbt.perception.anchors import build_anchors

    anchors = build_anchors(np.array([[20.0, 8], [30, 12], [40, 16], [50, 20]]), cfg.detector.anchor_angles_deg, [8, 16])
    ds = ObbDataset(samples, "gbd", 96, anchors, cfg.train, augment=True, seed=seed)
    ds.set_epoch(seed)
    angles = []
    for i in range(len(ds)):
        img, boxes, classes = ds.item_numpy(i)
        assert img.shape == (96, 96, 3)
        d = img[..., 0]
        for b, c in zip(boxes, classes):
            inner = rbox_pixel_mask(scale(b[None], 0.8)[0], d.shape)
            if inner.sum() < 10:
                continue
            # inside: the object's height; just around it: mostly the table (0), edges blurred
            assert (d[inner] > 0).mean() > 0.95
            level = np.median(d[inner])
            ring = rbox_pixel_mask(scale(b[None], 1.5)[0], d.shape) & ~rbox_pixel_mask(scale(b[None], 1.2)[0], d.shape)
            if ring.sum() > 20:
                assert (d[ring] >= 0.5 * level).mean() < 0.3
            angles.append(b[4])
        # targets build for every augmented sample
        _, pos, ign, tb, tc = ds[i]
        assert pos.shape[1] == 11 and ign.shape[1] == 9 and len(tb) == len(tc)
    assert angles


def test_unaugmented_items_are_the_letterbox(tiny):
    from mgbt.perception.anchors import build_anchors
    from mgbt.perception.data import load_input
    from mgbt.perception.encode import letterbox_image, letterbox_params

    cfg = load_config()
    samples = read_split(open_dataset(tiny), "val", CLASSES)
    anchors = build_anchors(np.array([[20.0, 8], [30, 12]]), cfg.detector.anchor_angles_deg, [8, 16])
    ds = ObbDataset(samples, "gbd", 64, anchors, cfg.train, augment=False)
    img, boxes, _ = ds.item_numpy(0)
    raw = load_input(samples[0], "gbd")
    lb = letterbox_params(96, 96, 64)
    ref = letterbox_image(raw, lb)
    assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1  # what inference sees
    assert np.allclose(boxes, lb.to_model(samples[0].boxes), atol=1e-6)
