"""Where the network runs (mgbt/perception/runtime.py): the ONNX export is the .pt's network,
auto picks it only when it matches its .pt, and every way it can be wrong is one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from mgbt.errors import WeightsError
from mgbt.perception.runtime import OnnxNetwork, export_onnx, load_network, onnx_path_for
from mgbt.perception.weights import WEIGHTS_DIR, shipped_weights_path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = shipped_weights_path("gbd", "regress")


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    """The shipped default .pt and a fresh export of it, in a folder of their own."""
    d = tmp_path_factory.mktemp("w")
    pt = d / DEFAULT.name
    shutil.copy(DEFAULT, pt)
    export_onnx(pt)
    return pt


def test_the_shipped_export_is_of_the_shipped_weights() -> None:
    net, meta, src = load_network(DEFAULT, "onnx")
    assert Path(src) == onnx_path_for(DEFAULT) and net.runtime == "onnx"
    assert meta["classes"] == ["toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"]
    # float16 initializers: the export is about the size of the float16 .pt, not twice it
    assert onnx_path_for(DEFAULT).stat().st_size < 1.2 * DEFAULT.stat().st_size
    total = sum(p.stat().st_size for p in WEIGHTS_DIR.iterdir())
    assert total < 20 * 1024 * 1024


def test_onnx_and_torch_give_the_same_outputs_at_any_size(exported: Path) -> None:
    onnx_net, meta, _ = load_network(exported, "onnx")
    torch_net, _, _ = load_network(exported, "torch")
    assert onnx_net.num_parameters == torch_net.num_parameters > 100_000
    # one output a scale, then the towel mask's (the shipped default has one)
    n_out = len(meta["spec"]["strides"]) + int(bool(meta["spec"].get("towel_mask")))
    rng = np.random.default_rng(0)
    for shape in [(1, 3, 256, 320), (2, 3, 160, 224)]:  # batch and size are dynamic
        x = rng.random(shape, dtype=np.float32)
        a, b = onnx_net(x), torch_net(x)
        assert len(a) == len(b) == n_out
        for u, v in zip(a, b):
            assert u.shape == v.shape and u.shape[0] == shape[0]
            np.testing.assert_allclose(u, v, atol=2e-4, rtol=1e-4)


def test_detections_agree_between_runtimes() -> None:
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    frame = load_frame(ROOT / "fixtures" / "covered_box_can.npz")
    dets = {}
    for rt in ("onnx", "torch"):
        det = YoloDetector.from_config(load_config(None, [f"detector.runtime={rt}"]))
        assert det.runtime == rt and Path(det.source) == DEFAULT
        dets[rt] = det.detect(frame)
    a, b = dets["onnx"], dets["torch"]
    assert len(a.rboxes) >= 3
    np.testing.assert_array_equal(a.classes, b.classes)
    np.testing.assert_allclose(a.rboxes, b.rboxes, atol=1e-3)
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-4)


def test_auto_uses_an_export_only_while_it_matches_its_weights(exported: Path, tmp_path: Path) -> None:
    assert load_network(exported, "auto")[0].runtime == "onnx"
    # the .pt replaced by other weights: the old export is never run in its place
    pt = tmp_path / "w.pt"
    shutil.copy(shipped_weights_path("gbd", "paper"), pt)
    shutil.copy(onnx_path_for(exported), onnx_path_for(pt))
    net, meta, src = load_network(pt, "auto")
    assert net.runtime == "torch" and Path(src) == pt and meta["anchors"]["mode"] == "paper"
    with pytest.raises(WeightsError, match=r"w\.pt: detector\.runtime onnx: w\.onnx was exported from other weights"):
        load_network(pt, "onnx")
    # no export at all
    lone = tmp_path / "lone.pt"
    shutil.copy(DEFAULT, lone)
    assert load_network(lone, "auto")[0].runtime == "torch"
    with pytest.raises(WeightsError, match=r"lone\.pt: detector\.runtime onnx: no export lone\.onnx beside it"):
        load_network(lone, "onnx")


def test_a_bad_onnx_file_is_one_line(tmp_path: Path, exported: Path) -> None:
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00not a model" * 10)
    with pytest.raises(WeightsError, match=r"junk\.onnx: not a readable ONNX model") as e:
        load_network(junk, "auto")
    assert "\n" not in str(e.value)
    with pytest.raises(WeightsError, match=r"no such ONNX file"):
        OnnxNetwork.from_file(tmp_path / "none.onnx")
    with pytest.raises(WeightsError, match=r"cannot run on detector\.runtime torch"):
        load_network(onnx_path_for(exported), "torch")
    # a valid ONNX model that is not an mgbt export
    import onnx
    from onnx import TensorProto, helper

    g = helper.make_graph(
        [helper.make_node("Identity", ["x"], ["y"])],
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])],
    )
    foreign = tmp_path / "foreign.onnx"
    # an opset ONNX Runtime supports (onnx 1.24 stamps 29 by default, which it refuses to load)
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), str(foreign))
    with pytest.raises(WeightsError, match=r"foreign\.onnx: not an mgbt detector export"):
        load_network(foreign, "onnx")


def test_weights_export_cli(tmp_path: Path) -> None:
    import subprocess
    import sys

    pt = tmp_path / "mine.pt"
    shutil.copy(DEFAULT, pt)
    r = subprocess.run([sys.executable, "-m", "mgbt", "weights", "export", str(pt)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert onnx_path_for(pt).is_file() and "mine.onnx" in r.stdout
    assert load_network(pt, "auto")[0].runtime == "onnx"
    r = subprocess.run([sys.executable, "-m", "mgbt", "weights", "export", str(tmp_path / "none.pt")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "none.pt" in r.stderr


def test_openvino_runs_the_same_export(exported: Path, tmp_path: Path) -> None:
    pytest.importorskip("openvino")
    from mgbt.perception.runtime import OpenVinoNetwork

    ov_net, meta, src = load_network(exported, "openvino")
    torch_net, _, _ = load_network(exported, "torch")
    assert ov_net.runtime == "openvino" and Path(src) == onnx_path_for(exported)
    assert ov_net.num_parameters == torch_net.num_parameters and meta["classes"][0] == "toothpaste"
    x = np.random.default_rng(1).random((1, 3, 192, 256), dtype=np.float32)
    first = ov_net(x)
    for u, v in zip(first, torch_net(x)):
        np.testing.assert_allclose(u, v, atol=2e-4, rtol=1e-4)
    kept = first[0].copy()
    ov_net(np.zeros_like(x))  # the request reuses its output buffers: what it returned must not change
    np.testing.assert_array_equal(first[0], kept)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00not a model" * 10)
    with pytest.raises(WeightsError, match=r"junk\.onnx: not a readable ONNX model"):
        OpenVinoNetwork.from_file(junk)
    # the .pt's export replaced by another's: never run in its place
    pt = tmp_path / "w.pt"
    shutil.copy(shipped_weights_path("gbd", "paper"), pt)
    shutil.copy(onnx_path_for(exported), onnx_path_for(pt))
    with pytest.raises(WeightsError, match=r"detector\.runtime openvino: w\.onnx was exported from other weights"):
        load_network(pt, "openvino")
