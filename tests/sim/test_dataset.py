"""Data sets: deterministic, resumable, atomic; the reader takes ours and users' YOLO-OBB / DOTA sets."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from mgbt.errors import MgbtError
from mgbt.frame import load_frame
from mgbt.sim.dataset import SynthOptions, generate_dataset, read_dataset
from mgbt.sim.labels import format_dota, format_yolo_obb
from mgbt.sim.scene import KINDS
from mgbt.sim.synth import DEFAULT_CLASS_NAMES
from simframes import SMALL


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
    samples = list(read_dataset(out, "train")) + list(read_dataset(out, "val"))
    assert len(samples) == 4 and all(not s.image_path.name.startswith(".") for s in samples)


def test_read_our_dataset(ds: Path) -> None:
    n = 0
    for split in ("train", "val"):
        for s in read_dataset(ds, split):
            n += 1
            f = load_frame(s.frame_path)
            assert s.image_gbd.shape == (240, 320, 3) and s.rgb.shape == (240, 320, 3)
            assert np.array_equal(s.rgb, f.rgb)
            assert np.allclose(s.K, f.K)
            ok = np.isfinite(f.depth)
            assert np.array_equal(np.isfinite(s.depth), ok)
            assert np.allclose(s.depth[ok], f.depth[ok], atol=6e-4)
            assert np.array_equal(s.classes, f.gt_classes) and len(s.rboxes) == len(f.gt_rboxes)
            inside = (s.rboxes[:, 0] > 40) & (s.rboxes[:, 0] < 280) & (s.rboxes[:, 1] > 40) & (s.rboxes[:, 1] < 200)
            assert np.allclose(s.rboxes[inside, :4], f.gt_rboxes[inside, :4], atol=0.5)
    assert n == 6


def _user_set(root: Path, fmt: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """A user's data set: JPEG images, 16-bit depth PNGs, labels, intrinsics in data.yaml."""
    rng = np.random.default_rng(1)
    names = ["mug", "box"]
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
    split = read_dataset(tmp_path, "train")
    assert len(split) == 2 and split.label_format == ("yolo-obb" if fmt == "yolo" else "dota")
    s = split[0]
    assert s.rgb.shape == (120, 160, 3) and s.depth.dtype == np.float32
    assert s.depth[0, 0] == pytest.approx(0.7) and s.depth[45, 60] == pytest.approx(0.65)
    assert s.K[0, 0] == 150.0 and s.image_gbd is not None and s.image_gbd.shape == (120, 160, 3)
    assert s.image_gbd[45, 60, 0] > s.image_gbd[0, 0, 0]  # the raised block is brighter in the depth channel
    boxes, classes = truth[0]
    assert np.array_equal(s.classes, classes)
    assert np.allclose(s.rboxes[:, :4], boxes[:, :4], atol=0.5)


def test_bad_datasets_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(MgbtError, match="data.yaml: no such file"):
        read_dataset(tmp_path)
    _user_set(tmp_path, "yolo")
    y = tmp_path / "data.yaml"
    doc = yaml.safe_load(y.read_text())
    y.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "names"}))
    with pytest.raises(MgbtError, match="names: missing"):
        read_dataset(tmp_path)
    y.write_text(yaml.safe_dump(doc))
    with pytest.raises(MgbtError, match="test: no such split"):
        read_dataset(tmp_path, "test")
    (tmp_path / "labels" / "train" / "im0.txt").write_text("0 0.1 0.2\n")
    with pytest.raises(MgbtError) as e:
        read_dataset(tmp_path, "train")[0]
    assert "im0.txt: line 1" in str(e.value)
    os.remove(tmp_path / "depth" / "train" / "im1.png")
    with pytest.raises(MgbtError, match="depth image missing"):
        read_dataset(tmp_path, "train")[1]
    y.write_text(yaml.safe_dump({**doc, "intrinsics": {"fx": 1}}))
    with pytest.raises(MgbtError, match="intrinsics"):
        read_dataset(tmp_path)
    y.write_text("names: [a\n")
    with pytest.raises(MgbtError, match="not valid YAML"):
        read_dataset(tmp_path)
