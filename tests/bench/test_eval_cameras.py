"""``mgbt eval --cameras``: every camera preset rendered, labelled and scored (tiny sizes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mgbt.bench.cameras import camera_synth_options, evaluate_cameras, format_cameras
from mgbt.config import load_config
from mgbt.errors import MgbtError
from mgbt.sim.cameras import CAMERA_PRESETS

ROOT = Path(__file__).resolve().parents[2]
TINY = 0.25  # every preset at a quarter of its resolution and focal length


def _mgbt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mgbt", *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_every_preset_renders_labels_and_scores() -> None:
    cfg = load_config(None, [])
    rep = evaluate_cameras(cfg, "all", scenes=2, seed=5, detector="labels", scale=TINY)
    rows = {r["camera"]: r for r in rep["cameras"]}
    assert list(rows) == list(CAMERA_PRESETS)
    for name, r in rows.items():
        assert r["frames"] == 2 and r["gt_boxes"] > 0 and r["sensor"] == "stereo", name
        assert r["map50_ariou"] == pytest.approx(1.0) and r["map50_iou"] == pytest.approx(1.0), name  # labels score themselves
    assert rows["d435_848"]["resolutions"] == ["212x120"] and rows["hd_1280"]["resolutions"] == ["320x180"]
    assert set(rep["latency_ms_by_resolution"]) >= {"160x120", "212x120", "320x180"}
    assert rows["hd_1280"]["map50_ariou_vs_d415_640"] == pytest.approx(0.0)
    table = format_cameras(rep, cfg)
    assert "| `wide_640_far` | 2 |" in table and "mAP50 ArIOU" in table


def test_the_shipped_detector_on_two_presets() -> None:
    cfg = load_config(None, [])
    rep = evaluate_cameras(cfg, "d415_640,hd_1280", scenes=2, seed=5, latency_frames=1, scale=TINY)
    assert [r["camera"] for r in rep["cameras"]] == ["d415_640", "hd_1280"] and rep["weights"]
    for r in rep["cameras"]:
        assert r["map50_ariou"] is None or 0.0 <= r["map50_ariou"] <= 1.0
        assert r["latency_ms_median"] > 0 and r["latency_frames"] == 1
    assert set(rep["latency_ms_by_resolution"]) == {"160x120", "320x180"}
    # AP as YOLOv5 and Ultralytics validate (train.eval_multi_label), which the table says
    assert rep["labels"] == "every" and "AP over every class a candidate reaches" in format_cameras(rep, cfg)
    best = evaluate_cameras(load_config(None, ["train.eval_multi_label=false"]), "d415_640", scenes=2, seed=5, scale=TINY)
    assert best["labels"] == "best" and "each candidate's best class" in format_cameras(best, cfg)


def test_data_sets_per_preset(tmp_path: Path) -> None:
    from mgbt.sim.dataset import generate_dataset

    cfg = load_config(None, [])
    for name in ("d435_848", "wide_640_far"):
        opts = camera_synth_options(cfg, name, seed=3, scale=TINY)
        generate_dataset(opts.__class__(**{**opts.__dict__, "out": str(tmp_path / name)}), 2)
    rep = evaluate_cameras(cfg, "d435_848,wide_640_far", detector="labels", data=tmp_path)
    assert [r["frames"] for r in rep["cameras"]] == [2, 2]
    assert all(r["map50_ariou"] == pytest.approx(1.0) for r in rep["cameras"])
    with pytest.raises(MgbtError, match=r"no data set .*hd_1280 \(make it with mgbt synth --camera hd_1280"):
        evaluate_cameras(cfg, "hd_1280", detector="labels", data=tmp_path)


def test_eval_cameras_command_and_its_errors(tmp_path: Path) -> None:
    r = _mgbt("eval", "--camera", "d415_640,random", "--scenes", "1", "--camera-scale", "0.25", "--detector", "labels", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert [c["camera"] for c in rep["cameras"]] == ["d415_640", "random"] and rep["seed"] == 777
    r = _mgbt("eval", "--cameras", "--camera", "kinect", "--scenes", "1", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "unknown camera preset 'kinect'; expected one of d415_640" in r.stderr
    r = _mgbt("eval", "--cameras", "--scenes", "0", "--detector", "labels", cwd=tmp_path)
    assert r.returncode == 2 and "--scenes: expected at least 1" in r.stderr


def test_settled_scenes_per_preset(tmp_path: Path) -> None:
    """--settle draws each scene as mgbt synth --settle does: the world settled in MuJoCo first."""
    pytest.importorskip("mujoco")
    import numpy as np

    from mgbt.sim.dataset import make_frame

    cfg = load_config(None, [])
    rep = evaluate_cameras(cfg, "d415_640", scenes=2, seed=5, detector="labels", scale=TINY, settle=True)
    assert rep["settled"] is True and rep["cameras"][0]["map50_ariou"] == pytest.approx(1.0)
    assert format_cameras(rep, cfg).splitlines()[-1].startswith("labels on settled 2 scenes of seed 5")
    # the frames scored are the settled ones: a covered scene's towel is a cloth mesh, not the drape
    opts = camera_synth_options(cfg, "d415_640", seed=5, scale=TINY, settle=True)
    flat = camera_synth_options(cfg, "d415_640", seed=5, scale=TINY)
    assert opts.settle and not flat.settle
    i = next(i for i in range(20) if make_frame(i, flat).scene.towels)
    assert not np.array_equal(make_frame(i, opts).render.depth_clean, make_frame(i, flat).render.depth_clean)
    r = _mgbt("eval", "--data", str(tmp_path), "--settle", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--settle: only with --cameras" in r.stderr
    r = _mgbt("eval", "--cameras", "--data", str(tmp_path), "--settle", cwd=tmp_path)
    assert r.returncode == 2 and "--settle draws the scenes" in r.stderr


def test_average_scores_the_mean_of_several_looks(tmp_path: Path) -> None:
    """--average N: each scene seen N times by the still camera, the mean scored (mgbt plan --average)."""
    cfg = load_config(None, [])
    rep = evaluate_cameras(cfg, "wide_640_far", scenes=2, seed=5, detector="labels", scale=TINY, average=3)
    assert rep["average"] == 3 and rep["cameras"][0]["map50_ariou"] == pytest.approx(1.0)
    assert "each the mean of 3 looks" in format_cameras(rep, cfg)
    assert evaluate_cameras(cfg, "wide_640_far", scenes=1, seed=5, detector="labels", scale=TINY)["average"] == 1
    with pytest.raises(MgbtError, match="--average: expected at least 1"):
        evaluate_cameras(cfg, "wide_640_far", scenes=1, detector="labels", scale=TINY, average=0)
    r = _mgbt("eval", "--data", str(tmp_path), "--average", "2", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--average: only with --cameras" in r.stderr
    r = _mgbt("eval", "--cameras", "--data", str(tmp_path), "--average", "2", cwd=tmp_path)
    assert r.returncode == 2 and "a data set under --data holds one frame" in r.stderr
