"""Data sets: deterministic, resumable, atomic; the one reader (mgbt.perception.data) takes ours
and users' YOLO-OBB / DOTA sets."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from mgbt.errors import MgbtError
from mgbt.frame import load_frame
from mgbt.perception.data import load_input, open_dataset, read_depth, read_split, sample_frame
from mgbt.perception.inputs import frame_input
from mgbt.sim.dataset import SynthOptions, generate_dataset
from mgbt.sim.labels import format_dota, format_yolo_obb
from mgbt.sim.scene import KINDS
from mgbt.sim.synth import DEFAULT_CLASS_NAMES
from tests.sim.simframes import SMALL


def _opts(out: Path, seed: int = 4, val_fraction: float = 0.3) -> SynthOptions:
    return SynthOptions(
        out=str(out),
        seed=seed,
        params=SMALL,
        kinds=KINDS,
        val_fraction=val_fraction,
        noise=True,
        class_names=DEFAULT_CLASS_NAMES,
        covered_visible_fraction=0.3,
        depth_range_m=0.15,
    )


def _frames(out: Path) -> list[Path]:
    return sorted(p for p in (out / "frames").rglob("*.npz") if not p.name.startswith("."))


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "a"
    generate_dataset(_opts(out), 6)
    return out


def test_layout_and_data_yaml(ds: Path) -> None:
    doc = yaml.safe_load((ds / "data.yaml").read_text())
    assert doc["train"] == "images/train" and doc["val"] == "images/val"
    assert doc["names"] == dict(enumerate(DEFAULT_CLASS_NAMES))
    assert doc["mgbt"]["depth_scale"] == 0.001 and doc["mgbt"]["input"] == "gbd"
    frames = _frames(ds)
    assert len(frames) == 6
    for p in frames:
        split, name = p.parent.name, p.stem
        for sub, ext in (("images", ".png"), ("rgb", ".png"), ("depth", ".png"), ("labels", ".txt"), ("labelTxt", ".txt")):
            assert (ds / sub / split / (name + ext)).exists(), (sub, name)
        d = cv2.imread(str(ds / "depth" / split / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        assert d.dtype == np.uint16 and d.shape == (240, 320)
    assert not list(ds.rglob("*.tmp"))


def test_same_seed_same_frames(ds: Path, tmp_path: Path) -> None:
    out = tmp_path / "b"
    generate_dataset(_opts(out), 6)
    for pa, pb in zip(_frames(ds), _frames(out)):
        assert pa.relative_to(ds) == pb.relative_to(out)
        a, b = np.load(pa), np.load(pb)
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            x, y = a[k], b[k]
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (pa.name, k)
    for sub in ("labels", "labelTxt", "images", "depth"):
        for fa in sorted((ds / sub).rglob("*.*")):
            assert fa.read_bytes() == (out / fa.relative_to(ds)).read_bytes(), fa


def test_rerun_skips_complete_frames_and_ignores_temp_files(ds: Path, tmp_path: Path) -> None:
    out = tmp_path / "c"
    generate_dataset(_opts(out), 3)
    frames = _frames(out)
    stamp = {p: p.stat().st_mtime_ns for p in frames}
    # an interrupted write leaves a temp file; a frame without its .npz is not complete
    stray = out / "images" / "train" / ".000001.png.999.dead.tmp"
    stray.write_bytes(b"half a png")
    victim = frames[0]
    victim.unlink()
    s = generate_dataset(_opts(out), 4)
    assert s.skipped == 2 and s.written == 2
    for p in frames[1:]:
        assert p.stat().st_mtime_ns == stamp[p]
    assert victim.exists() and len(_frames(out)) == 4
    samples = read_split(open_dataset(out), "all", DEFAULT_CLASS_NAMES)
    assert len(samples) == 4 and all(not s.image.name.startswith(".") for s in samples)


def test_read_our_dataset(ds: Path) -> None:
    """mgbt synth says images/ hold GBD (mgbt: {input: gbd}): they are read as stored; the
    depth channel composed from each frame as planning composes it differs only by the plane
    fit (the writer used the simulator's true table plane, planning fits it by RANSAC)."""
    d = open_dataset(ds)
    assert d.input == "gbd" and d.depth_folder == "depth" and d.depth_scale == 0.001
    samples = read_split(d, "all", DEFAULT_CLASS_NAMES)
    assert len(samples) == 6
    for s in samples:
        assert s.source == "gbd" and s.frame is not None and s.depth is not None
        f = load_frame(s.frame)
        gbd = load_input(s, "gbd")
        png = cv2.imread(str(s.image), cv2.IMREAD_UNCHANGED)[..., ::-1]
        assert np.array_equal(gbd, png)  # as stored
        assert np.array_equal(gbd[..., 1:], f.rgb[..., 1:])
        assert np.array_equal(load_input(s, "rgb"), f.rgb)  # rgb/
        planned = frame_input(f, "gbd", 0.15)
        assert np.abs(planned[..., 0].astype(int) - gbd[..., 0].astype(int)).mean() < 1.0  # levels of 255
        depth = read_depth(s.depth).astype(np.float64) * 0.001
        ok = np.isfinite(f.depth)
        assert np.array_equal(depth > 0, ok)
        assert np.allclose(depth[ok], f.depth[ok], atol=6e-4)
        assert np.array_equal(s.classes, f.gt_classes) and len(s.boxes) == len(f.gt_rboxes)
        inside = (f.gt_rboxes[:, 0] > 40) & (f.gt_rboxes[:, 0] < 280) & (f.gt_rboxes[:, 1] > 40) & (f.gt_rboxes[:, 1] < 200)
        from mgbt.geometry.iou import ariou_pairs

        if inside.any():
            assert np.all(ariou_pairs(s.boxes[inside], f.gt_rboxes[inside].astype(float)) > 0.98)


def _user_set(root: Path, fmt: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """A user's data set: JPEG images, 16-bit depth PNGs, labels, intrinsics in data.yaml."""
    rng = np.random.default_rng(1)
    names = ["can", "box"]
    truth = []
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        (root / "depth" / split).mkdir(parents=True)
        lab = root / ("labels" if fmt == "yolo" else "labelTxt") / split
        lab.mkdir(parents=True)
        for i in range(2):
            img = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
            cv2.imwrite(str(root / "images" / split / f"im{i}.jpg"), img)
            depth = np.full((120, 160), 700, np.uint16)
            depth[40:60, 50:90] = 650
            cv2.imwrite(str(root / "depth" / split / f"im{i}.png"), depth)
            boxes = np.array([[70.0, 50.0, 40.0, 20.0, 0.0], [120.0, 80.0, 30.0, 12.0, 35.0]])
            classes = np.array([0, 1])
            text = format_yolo_obb(boxes, classes, 160, 120) if fmt == "yolo" else format_dota(boxes, classes, names)
            (lab / f"im{i}.txt").write_text(text)
            truth.append((boxes, classes))
    doc = {"path": ".", "train": "images/train", "val": "images/val", "names": names, "depth": "depth",
           "depth_scale": 0.001, "intrinsics": {"fx": 150.0, "fy": 150.0, "cx": 79.5, "cy": 59.5}}
    (root / "data.yaml").write_text(yaml.safe_dump(doc))
    return truth


@pytest.mark.parametrize("fmt", ["yolo", "dota"])
def test_read_a_users_dataset(tmp_path: Path, fmt: str) -> None:
    truth = _user_set(tmp_path, fmt)
    names = DEFAULT_CLASS_NAMES
    d = open_dataset(tmp_path)
    assert d.input == "rgb" and d.label_format == ("yolo-obb" if fmt == "yolo" else "dota")
    split = read_split(d, "train", names)
    assert len(split) == 2
    s = split[0]
    assert s.source == "depth" and s.hw == (120, 160)
    f = sample_frame(s)
    assert f.rgb.shape == (120, 160, 3) and f.depth.dtype == np.float32
    assert f.depth[0, 0] == pytest.approx(0.7) and f.depth[45, 60] == pytest.approx(0.65)
    assert f.K[0, 0] == 150.0
    gbd = load_input(s, "gbd")
    assert gbd.shape == (120, 160, 3)
    assert gbd[45, 60, 0] > gbd[0, 0, 0]  # the raised block is brighter in the depth channel
    assert np.array_equal(gbd[..., 1:], f.rgb[..., 1:])
    boxes, classes = truth[0]
    assert np.array_equal(s.classes, [names.index("can"), names.index("box")])
    assert np.allclose(s.boxes[:, :4], boxes[:, :4], atol=0.5)


def test_bad_datasets_name_the_file(tmp_path: Path) -> None:
    names = DEFAULT_CLASS_NAMES
    with pytest.raises(MgbtError, match="no such data set folder"):
        open_dataset(tmp_path / "nope")
    _user_set(tmp_path, "yolo")
    y = tmp_path / "data.yaml"
    doc = yaml.safe_load(y.read_text())
    y.write_text(yaml.safe_dump({**doc, "names": ["mug", "box"]}))
    with pytest.raises(MgbtError, match=r"data.yaml: names: class 'mug' is not in the config's classes"):
        read_split(open_dataset(tmp_path), "train", names)
    y.write_text(yaml.safe_dump(doc))
    with pytest.raises(MgbtError, match="no split 'test'"):
        read_split(open_dataset(tmp_path), "test", names)
    (tmp_path / "labels" / "train" / "im0.txt").write_text("0 0.1 0.2\n")
    with pytest.raises(MgbtError, match="im0.txt:1: expected 'class"):
        read_split(open_dataset(tmp_path), "train", names)
    (tmp_path / "labels" / "train" / "im0.txt").write_text("")
    os.remove(tmp_path / "depth" / "train" / "im1.png")
    with pytest.raises(MgbtError, match=r"depth/train/im1.png: no such depth image"):
        read_split(open_dataset(tmp_path), "train", names)
    y.write_text(yaml.safe_dump({**doc, "intrinsics": {"fx": 1}}))
    with pytest.raises(MgbtError, match="data.yaml: intrinsics"):
        open_dataset(tmp_path)
    y.write_text("names: [a\n")
    with pytest.raises(MgbtError, match="not valid YAML"):
        open_dataset(tmp_path)
    y.write_text(yaml.safe_dump(doc) + "names: [a]\n")
    with pytest.raises(MgbtError, match=r"data.yaml: key 'names' given twice"):
        open_dataset(tmp_path)
