"""Weights files: round trip, weights_only refusal of pickles, one-line errors."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mgbt.errors import WeightsError  # noqa: E402
from mgbt.perception.anchors import build_anchors  # noqa: E402
from mgbt.perception.detector import YoloDetector  # noqa: E402
from mgbt.perception.model import ModelSpec, RotatedYolo  # noqa: E402
from mgbt.perception.weights import load_weights, save_weights  # noqa: E402

ANGLES = [10.0 + 20.0 * i for i in range(9)]
NAMES = ["toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"]


def _tiny(tmp_path, half=False):
    torch.manual_seed(0)
    anchors = build_anchors(np.array([[20, 8], [30, 12], [40, 16], [60, 20]], float), ANGLES, [16, 32], "regress")
    spec = ModelSpec(anchors_per_scale=anchors.per_scale, strides=[16, 32], width_multiple=0.125, depth_multiple=0.33)
    model = RotatedYolo(spec).eval()
    meta = {
        "spec": spec.to_json(),
        "anchors": anchors.to_json(),
        "classes": NAMES,
        "input": "gbd",
        "image_size": 64,
        "depth_range_m": 0.15,
    }
    path = tmp_path / "w.pt"
    save_weights(path, model.state_dict(), meta, half=half)
    return model, meta, path


def test_round_trip_same_outputs(tmp_path):
    model, meta, path = _tiny(tmp_path)
    sd, meta2 = load_weights(path)
    assert meta2["classes"] == NAMES and meta2["spec"] == meta["spec"]
    m2 = RotatedYolo(ModelSpec.from_json(meta2["spec"])).eval()
    m2.load_state_dict(sd)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        for a, b in zip(model(x), m2(x)):
            assert torch.equal(a, b)
    # the detector loads it and runs on an image of another size (letterboxed)
    det = YoloDetector.from_weights(path, score_threshold=0.0)
    out = det.detect_images([np.zeros((48, 80, 3), np.uint8)])[0]
    assert out.rboxes.shape[1] == 5 and len(out) <= det.max_detections
    assert np.all(out.rboxes[:, 2] >= out.rboxes[:, 3])
    assert np.all((out.rboxes[:, 4] >= 0) & (out.rboxes[:, 4] < 180))


def test_half_precision_export_is_close(tmp_path):
    model, _, path = _tiny(tmp_path, half=True)
    sd, meta = load_weights(path)
    assert meta["dtype"] == "float16"
    assert all(v.dtype != torch.float16 for v in sd.values())  # loaded back as float32
    for k, v in model.state_dict().items():
        if v.is_floating_point():
            assert torch.allclose(v, sd[k], rtol=2e-3, atol=1e-4)


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))  # would create the marker file when unpickled


def test_malicious_pickle_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    torch.save({"format": "mgbt.detector/v1", "state_dict": {}, "meta": "{}", "x": _Evil(marker)}, path)
    with pytest.raises(WeightsError) as e:
        load_weights(path)
    assert str(path) in str(e.value) and "refused" in str(e.value) and "\n" not in str(e.value)
    assert not marker.exists()
    # a bare pickle (no torch zip archive) is never unpickled at all
    raw = tmp_path / "raw.pt"
    raw.write_bytes(pickle.dumps(_Evil(marker)))
    with pytest.raises(WeightsError, match="not a torch weights file"):
        load_weights(raw)
    assert not marker.exists()


def test_missing_corrupt_and_foreign_files(tmp_path):
    _, meta, path = _tiny(tmp_path)
    with pytest.raises(WeightsError, match="no such weights file"):
        load_weights(tmp_path / "nope.pt")
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(path.read_bytes()[:3000])
    with pytest.raises(WeightsError) as e:
        load_weights(trunc)
    assert str(trunc) in str(e.value) and "\n" not in str(e.value)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(WeightsError, match="not an mgbt detector weights file"):
        load_weights(other)
    # tensors that do not fit the network in the metadata
    bad_meta = dict(meta)
    bad_meta["spec"] = dict(meta["spec"], width_multiple=0.25)
    sd, _ = load_weights(path)
    wrong = tmp_path / "wrong.pt"
    save_weights(wrong, sd, bad_meta)
    with pytest.raises(WeightsError, match="do not fit"):
        YoloDetector.from_weights(wrong)


def test_from_config_errors_name_the_path(tmp_path):
    from mgbt.config import load_config

    _, _, path = _tiny(tmp_path)
    cfg = load_config(None, [f"detector.weights={tmp_path / 'missing.pt'}"])
    with pytest.raises(WeightsError, match="missing.pt: no such weights file"):
        YoloDetector.from_config(cfg)
    cfg = load_config(None, [f"detector.weights={path}", "detector.input=rgbd"])
    with pytest.raises(WeightsError, match="trained on input 'gbd'"):
        YoloDetector.from_config(cfg)


def test_model_card_paths_are_relative_to_the_working_folder(tmp_path, monkeypatch):
    import json

    from mgbt.perception.weights import read_model_card, write_model_card

    monkeypatch.chdir(tmp_path)
    w = tmp_path / "w" / "m.pt"
    w.parent.mkdir()
    card = {"data": {"path": str(tmp_path / "data" / "train3k")}, "elsewhere": "/opt/x", "runs": [str(tmp_path / "r")]}
    write_model_card(w, card)
    got = read_model_card(w)
    assert got == {"data": {"path": "data/train3k"}, "elsewhere": "/opt/x", "runs": ["r"]}
    assert str(tmp_path) not in json.dumps(got)
