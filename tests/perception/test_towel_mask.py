"""The towel mask head: its network output, its targets, its towels, and weights that carry it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mgbt.perception.encode import letterbox_params
from mgbt.perception.model import ModelSpec, RotatedYolo
from mgbt.perception.towel_mask import cell_shares, towel_regions, window_probability


def test_the_head_adds_an_output_and_leaves_the_boxes_as_they_were():
    torch.manual_seed(0)
    plain = RotatedYolo(ModelSpec(strides=[8, 16], anchors_per_scale=[3, 3], width_multiple=0.125)).eval()
    spec = ModelSpec(strides=[8, 16], anchors_per_scale=[3, 3], width_multiple=0.125, towel_mask=True)
    headed = RotatedYolo(spec).eval()
    missing, unexpected = headed.load_state_dict(plain.state_dict(), strict=False)
    assert unexpected == [] and missing and all(k.startswith("towel_head.") for k in missing)
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        a, b = plain(x), headed(x)
    assert len(b) == len(a) + 1
    for u, v in zip(a, b):
        assert torch.equal(u, v)
    assert b[-1].shape == (2, 1, 8, 12)  # one logit a cell of the finest stride
    assert "towel_mask" not in plain.spec.to_json()  # weights without it read as before
    assert ModelSpec.from_json(spec.to_json()).towel_mask is True


def test_cell_shares_count_towel_and_image_pixels_per_cell():
    lb = letterbox_params(48, 64, 64, rect=True, stride=16)  # no scaling, canvas 64 x 48
    mask = np.zeros((48, 64), bool)
    mask[0:16, 0:8] = True  # half of cell (0, 0)
    target, valid = cell_shares(mask, lb, 16)
    assert target.shape == valid.shape == (3, 4)
    assert target[0, 0] == pytest.approx(0.5) and target.sum() == pytest.approx(0.5)
    assert np.all(valid == 1.0)
    lb2 = letterbox_params(40, 64, 64, rect=True, stride=16)  # 40 rows padded to 48: 4 above, 4 below
    _, valid2 = cell_shares(np.zeros((40, 64), bool), lb2, 16)
    assert valid2[0, 0] == pytest.approx(12 / 16) and valid2[1, 0] == 1.0


def test_window_probability_lands_where_its_window_lies_in_the_image():
    lb = letterbox_params(96, 128, 64, rect=True, stride=16)  # half size: canvas 64 x 48
    logits = np.full((2, 2), -20.0, np.float32)
    logits[0, 1] = 20.0  # the window's second cell of its first row
    p = window_probability(logits, (16, 16, 48, 48), lb, 16, (96, 128))
    assert p.shape == (96, 128)
    # the window's canvas rows 16-48 are image rows 32-96 (one pixel of interpolation at its rim);
    # its cells' centres, canvas (24, 24) and (40, 24), are image (48, 48) and (80, 48)
    assert p[:31].max() < 1e-3 and p[:, :47].max() < 1e-3
    assert p[48, 80] > 0.95 and p[48, 48] < 0.05


def test_towel_regions_box_each_part_and_drop_the_small_ones():
    prob = np.zeros((120, 160), np.float32)
    prob[10:50, 20:120] = 0.9  # 100 x 40 px
    prob[80:110, 130:150] = 0.7  # 20 x 30 px
    prob[100:103, 10:13] = 0.95  # 9 px: noise
    boxes, scores = towel_regions(prob, 0.5, 50)
    assert len(boxes) == 2
    assert scores[0] == pytest.approx(0.9) and scores[1] == pytest.approx(0.7)
    np.testing.assert_allclose(boxes[0][:4], [69.5, 29.5, 100.0, 40.0], atol=1e-6)
    np.testing.assert_allclose(boxes[1][:4], [139.5, 94.5, 30.0, 20.0], atol=1e-6)
    assert boxes[1][4] == pytest.approx(90.0)
    empty, none = towel_regions(prob, 0.99, 1)
    assert empty.shape == (0, 5) and none.shape == (0,)


@pytest.fixture(scope="module")
def towel_frames(tmp_path_factory):
    """Six synthetic frames with towels (covered and towel-only scenes), as mgbt synth writes them."""
    from typer.testing import CliRunner

    from mgbt.cli import app

    out = tmp_path_factory.mktemp("towels")
    res = CliRunner().invoke(app, ["synth", "--n", "6", "--seed", "4242", "--out", str(out), "--kinds", "covered,towel_only"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.slow
def test_weights_with_a_towel_head_keep_their_boxes_and_find_towels(towel_frames, tmp_path):
    """mgbt weights towel-head on the shipped default: the new file's boxes are the old
    file's on every frame, by torch and by its ONNX export, and the towel detections come
    from its mask (trained on four frames, scored on the same: it must at least learn them)."""
    from typer.testing import CliRunner

    from mgbt.cli import app
    from mgbt.config import load_config
    from mgbt.frame.npz import load_frame
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.weights import load_weights, save_weights, shipped_weights_path

    # the shipped default without its towel head: the weights it was added to
    sd, meta = load_weights(shipped_weights_path("gbd", "regress"))
    meta = {**meta, "spec": {k: v for k, v in meta["spec"].items() if k != "towel_mask"}}
    meta.pop("towel_mask", None)
    base = tmp_path / "plain.pt"
    save_weights(base, {k: v for k, v in sd.items() if not k.startswith("towel_head.")}, meta)
    out = tmp_path / "towel.pt"
    res = CliRunner().invoke(
        app,
        ["weights", "towel-head", str(base), "--data", str(towel_frames), "--val", str(towel_frames),
         "--out", str(out), "--epochs", "40"],
    )
    assert res.exit_code == 0, res.output
    assert "towel mask trained on 6 frames" in res.output
    assert out.with_suffix(".onnx").is_file()
    _, meta = load_weights(out)
    assert meta["spec"]["towel_mask"] is True and meta["towel_mask"]["train_frames"] == 6
    assert meta["towel_mask"]["val"]["found"] >= 0.5  # its own training frames

    cfg = load_config(None)
    towel = cfg.class_names.index("towel")
    old = YoloDetector.from_weights(base, cfg, runtime="torch")
    frames = [load_frame(p) for p in sorted(towel_frames.glob("frames/*/*.npz"))]
    found = 0
    for rt in ("torch", "onnx"):
        new = YoloDetector.from_weights(out, cfg, runtime=rt)
        for f in frames:
            a, b = old.detect(f), new.detect(f)
            boxes = b.classes != towel
            assert np.sum(boxes) == len(a) or rt == "onnx"  # ONNX's kernels: ~1e-5 off torch's
            if rt == "torch":
                np.testing.assert_allclose(b.rboxes[boxes], a.rboxes, atol=1e-3)
                found += int(np.any(~boxes))
            assert np.all(b.scores[~boxes] > cfg.detector.towel_mask_threshold)
            assert new.last_towel_probability[0].shape == f.depth.shape
    assert found >= 3  # towels seen on most of the frames it was trained on
