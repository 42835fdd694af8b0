"""Training end to end on tiny data: the loss falls, the detector then finds the boxes;
checkpoints resume to the same weights; evaluation scores the labels detector 1.0."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tests.perception.yolo_tinydata import TINY_NETWORK, write_dataset  # noqa: E402

from mgbt.config import load_config  # noqa: E402
from mgbt.errors import MgbtError  # noqa: E402
from mgbt.frame import load_frame  # noqa: E402
from mgbt.geometry.iou import ariou  # noqa: E402
from mgbt.perception.detector import YoloDetector  # noqa: E402
from mgbt.perception.evaluate import evaluate_dataset  # noqa: E402
from mgbt.perception.train import TrainOptions, run_training  # noqa: E402

TINY = TINY_NETWORK + [
    "train.lr=0.01",
    "train.final_lr_fraction=0.2",
    "train.bn_momentum=0.3",
]
NO_AUG = [
    "train.ema_decay=0",
    "train.flip=0",
    "train.rot90=false",
    "train.scale=0",
    "train.shift=0",
    "train.depth_noise=0",
    "train.colour_jitter=0",
]


@pytest.fixture(scope="module")
def overfit_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("overfit")
    data = write_dataset(root / "data", n_train=2, n_val=0, size=96, seed=4)
    res = run_training(TrainOptions(data=data, out=root / "run", overrides=TINY + NO_AUG, epochs=40, progress=False))
    return data, root / "run", res


def test_loss_falls_and_the_detector_finds_the_boxes(overfit_run):
    data, run, res = overfit_run
    hist = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(hist) == 40 and res.summary["steps"] == 40
    first, last = hist[0]["loss"], hist[-1]["loss"]
    assert last < 0.05 * first, (first, last)
    det = YoloDetector.from_weights(run / "best.pt", score_threshold=0.5)
    found = fp = 0
    frames = sorted((data / "frames" / "train").glob("*.npz"))
    for f in frames:
        fr = load_frame(f)
        d = det.detect(fr)
        ov = ariou(d.rboxes, fr.gt_rboxes) * (d.classes[:, None] == fr.gt_classes[None, :]) if len(d) else None
        if ov is None:
            continue
        found += int(np.sum(ov.max(axis=0) >= 0.5))
        fp += int(np.sum(ov.max(axis=1) < 0.5))
    assert found == 6, found  # every box of both images, right class, ArIOU >= 0.5
    assert fp <= 1, fp


def test_init_fine_tunes_from_weights_and_the_card_says_from_what(overfit_run, tmp_path):
    """--init: a new run starts from a weights file (its network, anchors and tensors), and
    its card names them; at a learning rate of ~0 the fine-tuned weights are the ones it
    started from, so the start is exactly those weights, not a random network."""
    from mgbt.perception.weights import file_sha256, load_weights, read_model_card

    data, run, _ = overfit_run
    src = run / "best.pt"
    ov = TINY + NO_AUG + ["train.lr=1e-12", "train.weight_decay=0"]
    res = run_training(TrainOptions(data=data, out=tmp_path / "ft", overrides=ov, epochs=1, progress=False, init=src))
    assert res.summary["steps"] == 1
    a, ma = load_weights(src)
    b, mb = load_weights(tmp_path / "ft" / "best.pt")
    assert mb["anchors"] == ma["anchors"] and mb["spec"] == ma["spec"]
    params = [k for k in a if not k.endswith(("running_mean", "running_var", "num_batches_tracked"))]  # BN stats move with any step
    assert len(params) > 10 and all(torch.allclose(a[k].float(), b[k].float(), atol=1e-6) for k in params)
    rec = read_model_card(tmp_path / "ft" / "best.pt")["training"]["init_from"]
    assert rec["weights"] == "best.pt" and rec["sha256"] == file_sha256(src) and rec["steps"] == ma["global_step"]
    assert mb["init"] == rec
    # from scratch, the same step gives other weights
    res = run_training(TrainOptions(data=data, out=tmp_path / "new", overrides=ov, epochs=1, progress=False))
    c, _ = load_weights(tmp_path / "new" / "best.pt")
    assert not all(torch.allclose(a[k].float(), c[k].float(), atol=1e-3) for k in params)


@pytest.mark.parametrize(
    "extra, says",
    [
        (["detector.angle_mode=paper", "detector.anchors_per_scale=3"], "angle mode is regress, the config's paper"),
        (["detector.input=rgb"], "input is gbd, the config's rgb"),
        (["detector.image_size=64"], "image size is 96, the config's 64"),
    ],
)
def test_init_weights_that_do_not_fit_the_config_are_one_line(overfit_run, tmp_path, extra, says):
    data, run, _ = overfit_run
    opts = TrainOptions(data=data, out=tmp_path / "ft", overrides=TINY + extra, epochs=1, progress=False, init=run / "best.pt")
    with pytest.raises(MgbtError, match=says) as e:
        run_training(opts)
    assert "\n" not in str(e.value) and str(run / "best.pt") in str(e.value)
    assert not (tmp_path / "ft" / "last.pt").exists()


def test_init_of_a_missing_file_is_one_line_through_the_cli(tmp_path):
    from typer.testing import CliRunner

    from mgbt.cli import app

    data = write_dataset(tmp_path / "data", n_train=2, n_val=0, size=64, seed=8, n_objects=2)
    r = CliRunner().invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "run"), "--init", str(tmp_path / "no.pt")])
    assert r.exit_code != 0 and "no such weights file" in str(r.exception)


def test_boxes_come_back_in_the_frames_pixels(overfit_run):
    """A frame twice the model's size is letterboxed down; boxes map back to its pixels."""
    import cv2

    from mgbt.frame import validate_arrays

    data, run, _ = overfit_run
    det = YoloDetector.from_weights(run / "best.pt", score_threshold=0.5, image_size=96)
    fr = load_frame(sorted((data / "frames" / "train").glob("*.npz"))[0])
    depth = cv2.resize(fr.depth, (192, 192), interpolation=cv2.INTER_NEAREST)
    rgb = cv2.resize(np.ascontiguousarray(fr.rgb), (192, 192), interpolation=cv2.INTER_NEAREST)
    K = fr.K.copy()
    K[:2] *= 2.0
    big = validate_arrays({"depth": depth, "K": K, "rgb": rgb}, "big")
    d = det.detect(big)
    gt = fr.gt_rboxes.astype(np.float64).copy()
    gt[:, :2] = (gt[:, :2] + 0.5) * 2.0 - 0.5
    gt[:, 2:4] *= 2.0
    ov = ariou(d.rboxes, gt) * (d.classes[:, None] == fr.gt_classes[None, :])
    assert len(d) and np.all(ov.max(axis=0) >= 0.5), ov


def test_eval_of_the_overfit_model_and_of_labels(overfit_run):
    data, run, _ = overfit_run
    cfg = load_config(None, TINY)
    r = evaluate_dataset(cfg, data, "train", "yolo", run / "best.pt", latency_frames=2)
    assert r["frames"] == 2 and r["gt_boxes"] == 6
    assert r["map50_ariou"] >= 0.9
    assert r["angle_error_deg_median"] < 5.0
    assert r["latency_ms_median"] > 0 and r["has_frames"]
    lab = evaluate_dataset(cfg, data, "train", "labels", latency_frames=2)
    assert lab["map50_ariou"] == pytest.approx(1.0)
    assert lab["map50_iou"] == pytest.approx(1.0)
    assert all(v in (None, pytest.approx(1.0)) for v in lab["ap50_ariou_per_class"].values())
    assert lab["angle_error_deg_median"] == pytest.approx(0.0, abs=1e-3)
    assert lab["center_error_px_median"] == pytest.approx(0.0, abs=1e-3)


def test_eval_labels_is_one_through_the_cli(tmp_path):
    from typer.testing import CliRunner

    from mgbt.cli import app

    data = write_dataset(tmp_path / "data", n_train=2, n_val=3, size=96, seed=7, n_objects=4)
    r = CliRunner().invoke(app, ["eval", "--data", str(data), "--detector", "labels", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    for key in (
        "map50_ariou",
        "map50_iou",
        "ap50_ariou_per_class",
        "angle_error_deg_median",
        "center_error_px_median",
        "latency_ms_median",
        "frames",
    ):
        assert key in out
    assert out["map50_ariou"] == pytest.approx(1.0) and out["map50_iou"] == pytest.approx(1.0)
    assert out["frames"] == 3


def _state(path):
    ck = torch.load(path, map_location="cpu", weights_only=True)
    return ck["model"], ck["ema"], ck


def test_resume_mid_epoch_gives_the_same_weights(tmp_path, monkeypatch):
    import mgbt.perception.train as tr

    data = write_dataset(tmp_path / "data", n_train=6, n_val=2, size=64, seed=2, n_objects=2)
    ov = TINY + ["detector.image_size=64", "train.warmup_steps=2"]
    full = run_training(TrainOptions(data=data, out=tmp_path / "full", overrides=ov, epochs=3, progress=False))
    assert full.summary["steps"] == 9
    # the same run, interrupted (Ctrl-C) in the middle of epoch 2, then resumed
    real_lr = tr._lr_at

    def interrupt_at_step_4(step, progress, tc):
        if step == 4:
            raise KeyboardInterrupt
        return real_lr(step, progress, tc)

    monkeypatch.setattr(tr, "_lr_at", interrupt_at_step_4)
    with pytest.raises(KeyboardInterrupt):
        run_training(TrainOptions(data=data, out=tmp_path / "cut", overrides=ov, epochs=3, progress=False))
    monkeypatch.setattr(tr, "_lr_at", real_lr)
    ck = torch.load(tmp_path / "cut" / "last.pt", map_location="cpu", weights_only=True)
    assert (ck["epoch"], ck["step_in_epoch"], ck["global_step"]) == (1, 1, 4)
    with pytest.raises(Exception, match="already holds a run"):
        run_training(TrainOptions(data=data, out=tmp_path / "cut", overrides=ov, epochs=3, progress=False))
    rest = run_training(TrainOptions(data=data, out=tmp_path / "cut", resume=True, progress=False))
    assert rest.summary["steps"] == 9
    a_model, a_ema, a = _state(tmp_path / "full" / "last.pt")
    b_model, b_ema, b = _state(tmp_path / "cut" / "last.pt")
    for k in a_model:
        assert torch.allclose(a_model[k].float(), b_model[k].float(), atol=1e-5), k
        assert torch.allclose(a_ema[k].float(), b_ema[k].float(), atol=1e-5), k
    assert a["global_step"] == b["global_step"] == 9
    # a finished run resumed only exports (weights + model card), without the data
    import shutil

    shutil.rmtree(data)
    exp = tmp_path / "ship" / "yolo_gbd_regress.pt"
    again = run_training(TrainOptions(data=data, out=tmp_path / "cut", resume=True, export=exp, progress=False))
    assert again.summary["steps"] == 9
    card = json.loads((exp.parent / "model_card.json").read_text())[exp.name]
    assert card["data"]["train_frames"] == 6 and card["params"] > 0 and card["sha256"]
    assert card["training"]["steps"] == 9 and len(card["history"]) == 3
    assert len(card["training"]["commands"]) == 3  # the run, its resume, and this export
    det = YoloDetector.from_weights(exp)
    assert det.meta["dtype"] == "float16"
    # the export step also writes the ONNX export beside it, which auto then runs
    assert exp.with_suffix(".onnx").is_file() and det.runtime == "onnx"
    # the training frames' network scale, which the detector holds other cameras to
    lo, hi = det.meta["scale_range_px_per_m"]
    assert 0 < lo <= hi
    assert det.meta["scale_at"] == "axis" and det.scale_at == "axis"  # where it was measured (no --init: axis)
    cfg = load_config(None, TINY + [f"detector.weights={exp}"])
    assert YoloDetector.from_config(cfg).scale_range == (lo, hi)


def test_minutes_budget_stops_the_run(tmp_path):
    data = write_dataset(tmp_path / "data", n_train=4, n_val=0, size=64, seed=2, n_objects=2)
    ov = TINY + ["detector.image_size=64"]
    res = run_training(TrainOptions(data=data, out=tmp_path / "run", overrides=ov, epochs=50, minutes=0.02, progress=False))
    assert res.summary["budget_stop"] and 0 < res.summary["steps"] < 100
    assert res.summary["elapsed_min"] < 0.2
    ck = torch.load(tmp_path / "run" / "last.pt", map_location="cpu", weights_only=True)
    assert ck["global_step"] == res.summary["steps"]


def test_python_dash_m_mgbt_train(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mgbt", "train", "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "--minutes" in r.stdout and "--resume" in r.stdout and "--export" in r.stdout
    data = write_dataset(tmp_path / "data", n_train=2, n_val=1, size=64, seed=8, n_objects=2)
    cmd = [sys.executable, "-m", "mgbt", "train", "--data", str(data), "--out", str(tmp_path / "run"), "--epochs", "1", "--json"]
    for o in TINY + ["detector.image_size=64"]:
        cmd += ["--set", o]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["steps"] == 1 and summary["epochs_done"] == 1
    assert (tmp_path / "run" / "best.pt").exists()
    # a second run into the same folder without --resume: one line, exit code 2
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "already holds a run" in r.stderr


def test_train_cli_errors_are_one_line(tmp_path):
    from typer.testing import CliRunner

    from mgbt.cli import app

    r = CliRunner().invoke(app, ["train", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "run")])
    assert r.exit_code != 0
    assert isinstance(r.exception, Exception) and "no such data set folder" in str(r.exception)


def test_bgr_files_are_detected(tmp_path):
    """A writer that forgot RGB->BGR for cv2 is caught by comparing with the frame."""
    import cv2

    from mgbt.perception.data import check_channel_order, open_dataset, read_split

    data = write_dataset(tmp_path / "data", n_train=1, n_val=0, size=64, seed=1)
    s = read_split(open_dataset(data), "train", load_config().class_names)[0]
    assert check_channel_order(s, 0.15) is False
    img = cv2.imread(str(s.image))
    cv2.imwrite(str(s.image), img[..., ::-1])  # now the file's blue channel holds the depth
    assert check_channel_order(s, 0.15) is True


def test_paper_mode_trains(tmp_path):
    data = write_dataset(tmp_path / "data", n_train=2, n_val=2, size=64, seed=3)
    ov = TINY + ["detector.image_size=64", "detector.angle_mode=paper", "detector.anchors_per_scale=3",
                 "detector.strides=[8,16,32]"]
    res = run_training(TrainOptions(data=data, out=tmp_path / "run", overrides=ov, epochs=2, progress=False))
    assert res.summary["steps"] == 2
    det = YoloDetector.from_weights(tmp_path / "run" / "best.pt", score_threshold=0.0)
    assert det.anchors.mode == "paper" and sum(det.anchors.per_scale) == 9
    assert not det.meta["spec"]["angle_output"] and det.runtime == "torch"  # no export beside a fresh run
    d = det.detect(load_frame(sorted((data / "frames" / "train").glob("*.npz"))[0]))
    # b_theta = p_theta: every detected angle is one of the nine priors
    assert set(np.round(d.rboxes[:, 4], 4)) <= {10.0 + 20 * i for i in range(9)} | {100.0, 120.0, 140.0, 160.0, 0.0, 20.0, 40.0, 60.0, 80.0}


def test_speed_report_runs():
    from mgbt.perception.evaluate import speed_report

    cfg = load_config(None, TINY)
    r = speed_report(cfg, frames=10, train_steps=2)
    assert r["params"] > 0 and r["latency_ms_median"] > 0 and r["train_step_s_median"] > 0
    assert r["latency_ms_median_quietest_10"] <= r["latency_ms_p90"]
    assert r["steps_in_55_min"] > 0


def test_several_data_sets_train_together(tmp_path):
    """--data A --data B: the training frames of both, the held-out frames of each in turn,
    and both named in the card; two data sets whose GBD files differ in channel order refuse."""
    import cv2

    from mgbt.perception.distributed import Dist
    from mgbt.perception.train import _read_data

    a = write_dataset(tmp_path / "a", n_train=2, n_val=3, size=64, seed=1)
    b = write_dataset(tmp_path / "b", n_train=3, n_val=2, size=64, seed=2)
    cfg = load_config(None, ["train.val_max_frames=4"])
    data = _read_data([a, b], cfg, Dist())
    assert len(data.train_samples) == 5 and [d.root for d in data.sets] == [a, b]
    assert [str(s.image).split("/")[-4] for s in data.val_samples] == ["a", "b", "a", "b"]
    assert data.long_sides == [cfg.detector.image_size] * 5  # train.scale_range_px_per_m off

    res = run_training(TrainOptions(data=[a, b], out=tmp_path / "run", overrides=TINY + ["detector.image_size=64"], epochs=1, progress=False))
    card = json.loads((tmp_path / "run" / "model_card.json").read_text())["best.pt"]
    assert card["data"]["train_frames"] == 5 and [x["root"] for x in card["data"]["sets"]] == [str(a), str(b)]
    assert res.summary["steps"] >= 1

    for p in sorted((b / "images" / "train").glob("*.png")):
        cv2.imwrite(str(p), cv2.imread(str(p))[..., ::-1])  # b's files now hold BGR
    with pytest.raises(MgbtError, match="BGR.*train them apart"):
        _read_data([a, b], cfg, Dist())


# ----------------------------------------------------------------------------- precision, compile


def test_auto_precision_is_bf16_only_where_the_cpu_has_bf16_units(monkeypatch):
    from mgbt.perception.train import resolve_precision

    cpu = torch.device("cpu")
    assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False, raising=False)
    assert resolve_precision("auto", cpu) == "fp32"
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: True, raising=False)
    assert resolve_precision("auto", cpu) == "bf16"


def test_a_bf16_forward_gives_float32_outputs_near_the_fp32_ones():
    from mgbt.perception.model import ModelSpec, RotatedYolo
    from mgbt.perception.train import forward_at

    torch.manual_seed(0)
    model = RotatedYolo(ModelSpec(anchors_per_scale=[3, 3], strides=[8, 16], width_multiple=0.125)).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        full = forward_at(model, x, "fp32", torch.device("cpu"))
        half = forward_at(model, x, "bf16", torch.device("cpu"))
    for a, b in zip(full, half):
        assert b.dtype == torch.float32 and b.shape == a.shape
        assert float((a - b).abs().max()) < 0.05 * float(a.abs().max()) + 0.05


@pytest.mark.parametrize("precision", ["bf16", "fp32"])
def test_each_precision_trains_and_the_card_says_which(tmp_path, precision):
    data = write_dataset(tmp_path / "data", n_train=2, n_val=0, size=64, seed=4)
    ov = TINY + NO_AUG + ["detector.image_size=64", f"train.precision={precision}", "train.probiou_weight=1.0"]
    res = run_training(TrainOptions(data=data, out=tmp_path / "run", overrides=ov, epochs=25, progress=False))
    hist = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert hist[-1]["loss"] < 0.1 * hist[0]["loss"], (hist[0], hist[-1])
    assert hist[-1]["probiou"] < hist[0]["probiou"]
    card = json.loads((tmp_path / "run" / "model_card.json").read_text())["best.pt"]
    assert card["training"]["precision"] == precision and card["training"]["compiled"] is False
    assert res.summary["precision"] == precision


def test_a_network_that_does_not_compile_trains_uncompiled(tmp_path, monkeypatch, caplog):
    """train.compile where torch.compile fails on the first step (no C++ compiler, say):
    a warning, then the same run uncompiled."""

    class Broken(torch.nn.Module):
        def forward(self, x):
            raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found")

    monkeypatch.setattr(torch, "compile", lambda model, **kw: Broken())
    data = write_dataset(tmp_path / "data", n_train=4, n_val=0, size=64, seed=2, n_objects=2)
    ov = TINY + ["detector.image_size=64", "train.compile=true"]
    with caplog.at_level("WARNING", logger="mgbt.perception.train"):
        res = run_training(TrainOptions(data=data, out=tmp_path / "run", overrides=ov, epochs=2, progress=False))
    assert res.summary["steps"] == 4 and res.summary["compiled"] is False
    assert any("did not compile" in r.getMessage() and "C++ compiler" in r.getMessage() for r in caplog.records)
