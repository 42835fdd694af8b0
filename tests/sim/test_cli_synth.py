"""``mgbt synth`` end to end (small images, one worker, so it stays quick)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--width", "320", "--height", "240", "--set", "sim.focal_px=300"]


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mgbt", *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_synth_writes_a_dataset_and_reports_the_rate(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    r = run("synth", "--n", "3", "--seed", "5", "--out", str(out), "--workers", "2", "--kinds", "covered,towel_only", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "frames/s" in r.stderr and "wrote 3 frames" in r.stderr
    doc = yaml.safe_load((out / "data.yaml").read_text())
    assert doc["mgbt"]["kinds"] == ["covered", "towel_only"] and doc["mgbt"]["width"] == 320
    assert len(list((out / "frames").rglob("0*.npz"))) == 3
    again = run("synth", "--n", "3", "--seed", "5", "--out", str(out), "--workers", "1", "--kinds", "covered,towel_only", *SMALL, cwd=tmp_path)
    assert again.returncode == 0 and "3 already there" in again.stderr


def test_preview_only_writes_just_the_picture(tmp_path: Path) -> None:
    png = tmp_path / "grid.png"
    r = run("synth", "--n", "2", "--preview", str(png), "--no-noise", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "data").exists()


def test_bad_options_exit_2_with_one_line(tmp_path: Path) -> None:
    r = run("synth", "--n", "1", "--kinds", "picnic", "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2 and "unknown scene kind 'picnic'" in r.stderr
    r = run("synth", "--n", "1", "--set", "sim.tilt_deg=[0,60]", "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2 and "sim.tilt_deg" in r.stderr


def test_synth_with_a_camera_preset(tmp_path: Path) -> None:
    out = tmp_path / "d435"
    r = run("synth", "--camera", "d435_848", "--n", "1", "--seed", "2", "--out", str(out), "--workers", "1", "--kinds", "crowded_rigid", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = yaml.safe_load((out / "data.yaml").read_text())
    m = doc["mgbt"]
    assert (m["width"], m["height"], m["camera"], m["sensor"]) == (848, 480, "d435_848", "stereo")
    assert m["K"][0][0] == 430.0
    import numpy as np

    from mgbt.frame import load_frame

    f = load_frame(next((out / "frames").rglob("0*.npz")))
    assert f.depth.shape == (480, 848) and f.scene["sensor"] == "stereo"
    assert np.isnan(f.depth).any()


def test_d415_640_with_the_defaults_tilt_and_sensor_writes_the_default_set(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    common = ["synth", "--n", "2", "--seed", "1", "--workers", "1", "--kinds", "crowded_rigid"]
    assert run(*common, "--out", str(a), cwd=tmp_path).returncode == 0
    r = run(*common, "--out", str(b), "--camera", "d415_640", "--tilt-max", "25", "--sensor", "structured", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != "data.yaml")
    assert len(files) == 2 * 6
    for rel in files:  # every frame, image and label file byte for byte
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_bad_camera_or_sensor_is_one_line(tmp_path: Path) -> None:
    for args, msg in (
        (["--camera", "kinect"], "--camera: unknown camera preset 'kinect'; expected one of d415_640, d435_848, hd_1280, wide_640_far, random"),
        (["--sensor", "tof"], "--sensor: unknown sensor 'tof'; expected one of structured, stereo, ideal"),
        (["--camera", "hd_1280", "--width", "320"], "--width/--height: a --camera preset fixes the image size"),
        (["--set", "sim.camera=kinect"], "sim.camera"),
    ):
        r = run("synth", "--n", "1", "--out", str(tmp_path / "x"), *args, cwd=tmp_path)
        assert r.returncode == 2 and msg in r.stderr and r.stderr.strip().count("\n") == 0, (args, r.stderr)
        assert not (tmp_path / "x").exists()
