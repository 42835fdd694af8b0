"""Issue 14, items 3-5: one data-set reader for training, evaluation and users' data.

* images/ that hold plain colour with depth/ + K: the training sample is the input planning
  composes for the same frame (``YoloDetector.compose``), byte for byte;
* images/ that hold Green-Blue-Depth (``mgbt: {input: gbd}``) are read as stored;
* a folder of ``mgbt.frame/v1`` frames with ``gt_rboxes`` / ``gt_classes`` is a data set;
* each bad data set is one line naming the file, exit 2, from ``mgbt train`` / ``mgbt eval``;
* ``mgbt data check`` on a good and a broken set.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from tests.perception.yolo_tinydata import CLASSES, make_scene

from mgbt.config import load_config
from mgbt.frame import load_frame, save_frame
from mgbt.perception.data import ObbDataset, load_input, open_dataset, read_split

from tests.hardening.hz_helpers import TINY_DETECTOR, assert_one_line, call_cli

SETS = sum((["--set", o] for o in TINY_DETECTOR), [])


def _yolo_lines(boxes: np.ndarray, classes: np.ndarray, h: int, w: int) -> str:
    from mgbt.sim.labels import format_yolo_obb

    return format_yolo_obb(boxes, classes, w, h)


def write_user_set(root: Path, n_train: int = 3, n_val: int = 1, size: int = 96, seed: int = 0,
                   depth_ext: str = ".png", declare: dict | None = None, red: str = "photo") -> Path:
    """A user's data set: colour PNG photos in images/, depth in depth/, K in data.yaml; and, beside
    it (``root/../<name>_frames``), the same frames as mgbt.frame/v1 files (what planning reads).

    ``red="noise"`` fills the photos' red channel with noise, so that a reader taking it for depth
    would be caught. ``depth_ext``: ``.png`` (uint16 mm, depth_scale 0.001), ``.npy`` or ``.tiff`` (float m).
    """
    rng = np.random.default_rng(seed)
    root = Path(root)
    frames = root.parent / f"{root.name}_frames"
    K = None
    for split, n in (("train", n_train), ("val", n_val)):
        for d in ("images", "depth", "labels"):
            (root / d / split).mkdir(parents=True, exist_ok=True)
        (frames / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            rgb, depth, K, boxes, cls = make_scene(rng, size, 3)
            if red == "noise":
                rgb = rgb.copy()
                rgb[..., 0] = rng.integers(0, 256, rgb.shape[:2], dtype=np.uint8)
            name = f"{i:05d}"
            cv2.imwrite(str(root / "images" / split / f"{name}.png"), rgb[..., ::-1])
            (root / "labels" / split / f"{name}.txt").write_text(_yolo_lines(boxes, cls, size, size))
            if depth_ext == ".png":
                d16 = np.round(depth * 1000.0).astype(np.uint16)
                cv2.imwrite(str(root / "depth" / split / f"{name}.png"), d16)
                save_frame(frames / split / f"{name}.npz", depth=d16, depth_scale=0.001, K=K, rgb=rgb,
                           gt_rboxes=boxes.astype(np.float32), gt_classes=cls)
            else:
                if depth_ext == ".npy":
                    np.save(root / "depth" / split / f"{name}.npy", depth.astype(np.float32))
                else:
                    cv2.imwrite(str(root / "depth" / split / f"{name}{depth_ext}"), depth.astype(np.float32))
                save_frame(frames / split / f"{name}.npz", depth=depth.astype(np.float32), K=K, rgb=rgb,
                           gt_rboxes=boxes.astype(np.float32), gt_classes=cls)
    doc = {"path": ".", "train": "images/train", "val": "images/val", "names": CLASSES, "depth": "depth",
           "intrinsics": {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2])}}
    if depth_ext == ".png":
        doc["depth_scale"] = 0.001
    if declare:
        doc.update(declare)
    (root / "data.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    return root


@pytest.fixture(scope="module")
def detector():
    from mgbt.perception.detector import YoloDetector

    return YoloDetector.from_config(load_config())


@pytest.fixture(scope="module")
def user_set(tmp_path_factory) -> Path:
    return write_user_set(tmp_path_factory.mktemp("user") / "data", red="noise")


def _anchors(cfg):
    from mgbt.perception.anchors import build_anchors

    return build_anchors(np.array([[20.0, 8], [30, 12], [40, 16], [50, 20]]), cfg.detector.anchor_angles_deg, [8, 16])


def _frame_of(root: Path, sample) -> Path:
    return root.parent / f"{root.name}_frames" / sample.name.split("/")[0] / f"{sample.name.split('/')[1]}.npz"


# ----------------------------------------------------------------------------- the input


def test_rgb_images_train_on_gbd_composed_as_planning_composes_it(user_set, detector) -> None:
    """The tensor the network trains on is what it sees planning the same frame, byte for byte."""
    cfg = load_config()
    ds = open_dataset(user_set)
    assert ds.input == "rgb" and ds.depth_folder == "depth" and ds.depth_scale == 0.001
    samples = read_split(ds, "all", cfg.class_names)
    assert len(samples) == 4 and {s.source for s in samples} == {"depth"}
    # the network's own image size = the frames' (96 px): no resize, the unaugmented sample is the input itself
    train = ObbDataset(samples, "gbd", 96, _anchors(cfg), cfg.train, augment=False, depth_range_m=0.15)
    for i, s in enumerate(samples):
        planned = detector.compose(load_frame(_frame_of(user_set, s)))  # what planning feeds the network
        assert np.array_equal(load_input(s, "gbd"), planned)
        img, boxes, classes = train.item_numpy(i)
        assert np.array_equal(img, planned)
        tensor = train[i][0]
        assert tensor.shape == (3, 96, 96) and np.array_equal(tensor.numpy(), planned.transpose(2, 0, 1))
        photo = cv2.imread(str(s.image))[..., ::-1]
        assert np.array_equal(img[..., 1:], photo[..., 1:])  # G, B: the photo's
        assert not np.array_equal(img[..., 0], photo[..., 0])  # R: height above the table, not the photo's red
        assert (img[..., 0] > 0).mean() < 0.5 and img[..., 0].max() > 100  # objects stand out of a flat table
    # the letterboxed training sample at another network size is planning's letterbox (the shared resize)
    from mgbt.perception.encode import letterbox_image, letterbox_params

    small = ObbDataset(samples, "gbd", 64, _anchors(cfg), cfg.train, augment=False)
    ref = letterbox_image(detector.compose(load_frame(_frame_of(user_set, samples[0]))), letterbox_params(96, 96, 64))
    assert np.abs(small.item_numpy(0)[0].astype(int) - ref.astype(int)).max() <= 1


@pytest.mark.parametrize("ext", [".npy", ".tiff"])
def test_float_depth_in_metres(tmp_path, detector, ext) -> None:
    root = write_user_set(tmp_path / "data", n_train=2, n_val=0, depth_ext=ext, seed=3)
    samples = read_split(open_dataset(root), "train", CLASSES)
    assert [s.depth.suffix for s in samples] == [ext, ext]
    for s in samples:
        assert np.array_equal(load_input(s, "gbd"), detector.compose(load_frame(_frame_of(root, s))))


def test_a_gbd_data_set_is_read_as_stored(tmp_path) -> None:
    """mgbt: {input: gbd}: images/ are the input, even with depth/ beside them."""
    root = write_user_set(tmp_path / "data", n_train=2, n_val=0, red="noise", declare={"mgbt": {"input": "gbd"}})
    cfg = load_config()
    ds = open_dataset(root)
    assert ds.input == "gbd"
    samples = read_split(ds, "train", cfg.class_names)
    assert {s.source for s in samples} == {"gbd"}
    train = ObbDataset(samples, "gbd", 96, _anchors(cfg), cfg.train, augment=False)
    for i, s in enumerate(samples):
        stored = cv2.imread(str(s.image))[..., ::-1]
        assert np.array_equal(load_input(s, "gbd"), stored)
        assert np.array_equal(train.item_numpy(i)[0], stored)


def test_synth_data_sets_say_they_hold_gbd(tmp_path) -> None:
    from mgbt.sim.dataset import SynthOptions, data_yaml
    from mgbt.sim.scene import KINDS, SceneParams

    opts = SynthOptions(out=str(tmp_path), seed=1, params=SceneParams(), kinds=KINDS, val_fraction=0.1, noise=True,
                        class_names=tuple(CLASSES), covered_visible_fraction=1.0, depth_range_m=0.15)
    assert data_yaml(tmp_path, opts)["mgbt"]["input"] == "gbd"


def test_a_folder_of_labelled_frames_is_a_data_set(user_set, detector, tmp_path) -> None:
    frames = user_set.parent / f"{user_set.name}_frames"
    ds = open_dataset(frames)
    assert ds.label_format == "frames" and ds.input == "frames" and ds.splits == ["train", "val"]
    samples = read_split(ds, "all", CLASSES)
    assert len(samples) == 4 and {s.source for s in samples} == {"frame"}
    for s in samples:
        f = load_frame(s.frame)
        assert np.array_equal(s.classes, f.gt_classes) and s.hw == (96, 96)
        assert np.allclose(s.boxes[:, :4], f.gt_rboxes[:, :4], atol=1e-3)
        assert np.array_equal(load_input(s, "gbd"), detector.compose(f))
        assert np.array_equal(load_input(s, "rgb"), f.rgb)
    flat = tmp_path / "flat"
    flat.mkdir()
    for p in (frames / "train").glob("*.npz"):
        shutil.copy(p, flat / p.name)
    ds = open_dataset(flat)
    assert ds.splits == [""] and len(read_split(ds, "", CLASSES)) == 3


def test_train_and_eval_on_a_folder_of_frames_and_on_rgb_with_depth(user_set, tmp_path) -> None:
    frames = user_set.parent / f"{user_set.name}_frames"
    for data in (frames, user_set):
        run = tmp_path / f"run_{data.name}"
        code, out, err = call_cli("train", "--data", data, "--out", run, "--epochs", "1", "--minutes", "0.05",
                                  "--json", *SETS)
        assert code == 0, err
        summary = json.loads(out)
        assert summary["steps"] >= 1
        card = json.loads((run / "model_card.json").read_text())["best.pt"]
        assert card["data"]["images_hold"] == ("frames" if data == frames else "rgb")
        assert card["data"]["input_sources"] == {"frame" if data == frames else "depth": 3}
        code, out, err = call_cli("eval", "--data", data, "--split", "all", "--detector", "labels", "--json")
        assert code == 0, err
        assert json.loads(out)["map50_ariou"] == pytest.approx(1.0)
    code, out, err = call_cli("eval", "--data", user_set, "--split", "val", "--latency-frames", "1", "--json")
    assert code == 0, err
    assert json.loads(out)["frames"] == 1


# ----------------------------------------------------------------------------- bad data sets


def _break(root: Path, how: str) -> str:
    """Damage a copy of the user set; returns what the one error line must say."""
    y = root / "data.yaml"
    doc = yaml.safe_load(y.read_text())
    if how == "depth_missing":
        (root / "depth" / "train" / "00001.png").unlink()
        return f"{root}/depth/train/00001.png: no such depth image"
    if how == "depth_size":
        cv2.imwrite(str(root / "depth" / "train" / "00002.png"), np.full((48, 64), 600, np.uint16))
        return f"{root}/depth/train/00002.png: depth is 48x64 (HxW), the image 00002.png is 96x96"
    if how == "names":
        y.write_text(yaml.safe_dump({**doc, "names": ["mug", "box"]}))
        return f"{y}: names: class 'mug' is not in the config's classes"
    if how == "no_K":
        y.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "intrinsics"}))
        return f"{y}: K: missing; composing the gbd input from depth/ needs the intrinsics"
    if how == "no_depth":  # ordinary photos and nothing else
        shutil.rmtree(root / "depth")
        y.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "depth"}))
        return f"{y}: images/ hold colour (data.yaml says no 'mgbt: {{input: gbd}}') and there is no depth/ folder"
    if how == "no_scale":
        y.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "depth_scale"}))
        return f"{root}/depth/train/00000.png: depth_scale: missing; integer depth needs depth_scale in data.yaml"
    if how == "bad_input":
        y.write_text(yaml.safe_dump({**doc, "mgbt": {"input": "grey"}}))
        return f"{y}: mgbt: input: 'grey' is not one of gbd, rgb"
    if how == "mm_as_metres":
        np.save(root / "depth" / "train" / "00000.npy", np.full((96, 96), 600.0, np.float32))
        (root / "depth" / "train" / "00000.png").unlink()
        return f"{root}/depth/train/00000.npy: depth: median valid depth 600 m is implausible"
    raise AssertionError(how)


@pytest.mark.parametrize(
    "how", ["depth_missing", "depth_size", "names", "no_K", "no_depth", "no_scale", "bad_input", "mm_as_metres"]
)
def test_each_bad_data_set_is_one_line_naming_the_file(user_set, tmp_path, how) -> None:
    root = tmp_path / "data"
    shutil.copytree(user_set, root)
    needle = _break(root, how)
    assert_one_line(*call_cli("train", "--data", root, "--out", tmp_path / "run", "--epochs", "1", *SETS), needle)
    if how not in ("no_scale", "mm_as_metres"):  # those are in train/; eval scores val
        assert_one_line(*call_cli("eval", "--data", root, "--split", "train", "--json"), needle)
    code, out, err = call_cli("data", "check", root)
    assert code == 2 and needle in err, err


def test_frames_without_labels_are_one_line(user_set, tmp_path) -> None:
    root = tmp_path / "frames"
    shutil.copytree(user_set.parent / f"{user_set.name}_frames", root)
    p = root / "train" / "00000.npz"
    f = load_frame(p)
    save_frame(p, depth=f.depth, K=f.K, rgb=f.rgb)
    assert_one_line(*call_cli("train", "--data", root, "--out", tmp_path / "run", "--epochs", "1", *SETS),
                    f"{p}: gt_rboxes: missing")


# ----------------------------------------------------------------------------- mgbt data check


def test_data_check_on_a_good_set(user_set) -> None:
    code, out, err = call_cli("data", "check", user_set)
    assert code == 0 and err == "", err
    assert "images/ hold colour" in out and "input: 4 composed from depth/ + K" in out
    assert "image sizes (HxW): 96x96 x4" in out
    assert "depth: 4 images, valid readings 100.0%" in out and "median 0.600 m" in out
    assert out.rstrip().endswith("ok: no problems")
    code, out, err = call_cli("data", "check", user_set, "--json")
    rep = json.loads(out)
    assert code == 0 and rep["ok"] and rep["problems"] == []
    n = {c: sum(v.values()) for c, v in rep["classes"].items()}
    assert sum(n.values()) == rep["boxes"] == 12
    assert rep["samples"] == {"train": 3, "val": 1} and rep["depth"]["images"] == 4


def test_data_check_lists_every_problem_of_a_broken_set(user_set, tmp_path) -> None:
    root = tmp_path / "data"
    shutil.copytree(user_set, root)
    needles = [_break(root, "depth_missing"), _break(root, "depth_size")]
    (root / "labels" / "val" / "00000.txt").write_text("0 0.1 0.1 0.2\n")
    needles.append(f"{root}/labels/val/00000.txt:1: expected 'class x1 y1 x2 y2 x3 y3 x4 y4', got 4 fields")
    code, out, err = call_cli("data", "check", root)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 3, err
    for line, needle in zip(lines, needles):
        assert line.startswith("mgbt: error: ") and needle in line, (line, needle)
    assert "samples: train 1/3, val 0/1" in out and "3 problem(s)" in out
    assert "classes: " in out and "depth: 1 images" in out
    assert "Traceback" not in err


def test_rgb_input_of_a_gbd_data_set_is_its_colour_images(tmp_path) -> None:
    """--set detector.input=rgb on a set whose images/ hold GBD (mgbt synth's): the network
    trains on rgb/, the frame's colour that planning feeds it -- never on the GBD images."""
    from mgbt.frame import load_frame
    from mgbt.sim.dataset import generate_dataset
    from mgbt.bench.cameras import camera_synth_options

    cfg = load_config()
    opts = camera_synth_options(cfg, "d415_640", seed=2, scale=0.25)
    generate_dataset(opts.__class__(**{**opts.__dict__, "out": str(tmp_path / "s")}), 2)
    ds = open_dataset(tmp_path / "s")
    assert ds.input == "gbd"
    for s in read_split(ds, "all", cfg.class_names, "rgb"):
        img = load_input(s, "rgb")
        assert np.array_equal(img, cv2.imread(str(s.rgb))[..., ::-1])
        if s.frame is not None:
            assert np.array_equal(img, load_frame(s.frame).rgb)
        assert not np.array_equal(img, load_input(read_split(ds, "all", cfg.class_names, "gbd")[0], "gbd"))
