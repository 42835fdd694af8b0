"""``mgbt frame pack``: loose images into a frame file, and every bad input as one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mgbt.errors import MgbtError
from mgbt.frame import load_frame
from mgbt.pack import pack_frame, parse_intrinsics

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "rigid_crowded_pair.npz"


@pytest.fixture(scope="module")
def loose(tmp_path_factory):
    d = tmp_path_factory.mktemp("loose")
    f = load_frame(FIXTURE)
    mm = np.nan_to_num(f.depth * 1000.0).round().astype(np.uint16)
    cv2.imwrite(str(d / "depth.png"), mm)
    cv2.imwrite(str(d / "colour.png"), f.rgb[..., ::-1])
    np.save(d / "depth_m.npy", f.depth.astype(np.float32))
    return d, f, mm


def test_a_packed_frame_holds_the_images_and_plans_like_the_original(loose, tmp_path):
    d, f, mm = loose
    out = pack_frame(d / "depth.png", "600,600,319.5,239.5", tmp_path / "f.npz", rgb=d / "colour.png")
    g = load_frame(out)
    assert np.array_equal(g.rgb, f.rgb)
    valid = mm > 0
    assert np.allclose(g.depth[valid], mm[valid] / 1000.0, atol=1e-6) and np.isnan(g.depth[~valid]).all()
    assert np.allclose(g.K, f.K)
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    cfg = load_config(None, ["detector.kind=yolo"])
    planner = Planner(cfg, resolve_tree_path(cfg))
    a, b = planner.run(f).plan.to_dict(), planner.run(g).plan.to_dict()
    assert a["action"] == b["action"] == "grasp_rigid"
    assert np.allclose(a["grasp"]["position"], b["grasp"]["position"], atol=3e-3)  # depth rounded to 1 mm


def test_float_depth_in_metres_needs_no_scale(loose, tmp_path):
    d, f, _ = loose
    g = load_frame(pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "m.npz"))
    assert np.allclose(np.nan_to_num(g.depth), np.nan_to_num(f.depth)) and g.rgb is None


@pytest.mark.parametrize(
    "text, problem",
    [("600,600,319.5", "four"), ("a,b,c,d", "four numbers"), ("0,600,1,1", "positive"), ("nan,600,1,1", "finite")],
)
def test_bad_intrinsics(text, problem):
    with pytest.raises(MgbtError, match=problem):
        parse_intrinsics(text)


def test_bad_inputs_are_one_line_from_the_cli(loose, tmp_path):
    d, _, mm = loose
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10, 3), np.uint8))
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    cv2.imwrite(str(tmp_path / "rgb_as_depth.png"), np.zeros((480, 640, 3), np.uint8))
    K = "600,600,319.5,239.5"
    cases = [
        (["--depth", str(tmp_path / "missing.png")], "no such file"),
        (["--depth", str(tmp_path / "broken.png")], "not an image"),
        (["--depth", str(tmp_path / "rgb_as_depth.png")], "one channel"),
        (["--depth", str(d / "depth.png"), "--rgb", str(tmp_path / "small.png")], "align colour to depth"),
        (["--depth", str(d / "depth.png"), "--depth-scale", "-1"], "depth-scale"),
        (["--depth", str(tmp_path)], f"{tmp_path}: is a folder, not an image file"),
        # millimetres as float: the problem is the depth file's, and it is named
        (["--depth", str(tmp_path / "mm_float.npy")], f"{tmp_path / 'mm_float.npy'}: depth: median valid depth"),
    ]
    np.save(tmp_path / "mm_float.npy", (np.nan_to_num(np.load(d / "depth_m.npy")) * 1000.0).astype(np.float32))
    for args, problem in cases:
        r = subprocess.run(
            [sys.executable, "-m", "mgbt", "frame", "pack", *args, "--K", K, "-o", str(tmp_path / "out.npz")],
            capture_output=True, text=True, timeout=120,
        )
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and problem in lines[0], (args, r.stderr)
    assert not (tmp_path / "out.npz").exists()


def test_the_output_never_overwrites_an_input(loose):
    d, _, _ = loose
    before = (d / "depth.png").read_bytes()
    with pytest.raises(MgbtError, match="never overwritten"):
        pack_frame(d / "depth.png", "600,600,319.5,239.5", d / "depth.png")
    assert (d / "depth.png").read_bytes() == before


def test_the_output_folder_is_made_as_plans_are_but_only_for_a_frame_written(loose, tmp_path):
    d, _, _ = loose
    out = tmp_path / "new" / "deeper" / "f.npz"
    assert load_frame(pack_frame(d / "depth.png", "600,600,319.5,239.5", out)).depth.shape == (480, 640)
    # a refused run makes no folder
    with pytest.raises(MgbtError, match="four"):
        pack_frame(d / "depth.png", "600,600", tmp_path / "other" / "f.npz")
    assert not (tmp_path / "other").exists()
    # a folder given as -o, and a file where the folder would go, are one line before any reading
    with pytest.raises(MgbtError, match="is a folder"):
        pack_frame(tmp_path / "missing.png", "600,600,319.5,239.5", tmp_path)
    (tmp_path / "blocker").write_text("x")
    with pytest.raises(MgbtError, match="is a file"):
        pack_frame(tmp_path / "missing.png", "600,600,319.5,239.5", tmp_path / "blocker" / "f.npz")


def test_a_mask_becomes_the_frames_workspace_and_bounds_the_plan(loose, tmp_path):
    """--mask: stored as the frame's ``mask``; the planner then acts only inside it (the
    left half holds no object of this scene's pair, so masking to it leaves nothing)."""
    d, f, _ = loose
    m = np.zeros(f.depth.shape, np.uint8)
    m[:, : f.depth.shape[1] // 2] = 255
    cv2.imwrite(str(d / "left.png"), m)
    g = load_frame(pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "m.npz", mask=d / "left.png"))
    assert g.mask is not None and g.mask.dtype == bool and np.array_equal(g.mask, m > 0)
    whole = load_frame(pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "w.npz", mask=None))
    assert whole.mask is None
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    cfg = load_config(None, ["detector.kind=yolo"])
    planner = Planner(cfg, resolve_tree_path(cfg))
    full = planner.run(f).plan.to_dict()
    assert full["action"] == "grasp_rigid"
    half = f.depth.shape[1] // 2
    cx = full["target"]["rbox"][0]
    side = np.zeros_like(m)
    if cx < half:  # keep only the other half: the full plan's target is outside
        side[:, half:] = 1
    else:
        side[:, :half] = 1
    np.save(d / "other_side.npy", side)
    h = load_frame(pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "h.npz", mask=d / "other_side.npy"))
    masked = planner.run(h).plan.to_dict()
    if masked["action"] == "none":
        assert masked["reason"]
    else:  # a grasp or push of something inside the mask, never the target outside it
        u, v = masked["target"]["rbox"][:2]
        assert side[int(v), int(u)] and abs(u - cx) > 20


@pytest.mark.parametrize(
    "make, problem",
    [
        (lambda d: np.save(d / "bad.npy", np.zeros((10, 10), np.uint8) + 1), "but depth is 640x480"),
        (lambda d: np.save(d / "bad.npy", np.zeros((480, 640), np.uint8)), "holds no pixel"),
        (lambda d: (d / "bad.npy").write_bytes(b"not a npy"), "--mask"),
        (lambda d: np.save(d / "bad.npy", np.zeros((480, 640, 2, 2), np.uint8) + 1), "2-D"),
    ],
)
def test_a_bad_mask_is_one_line_naming_it(loose, tmp_path, make, problem):
    d, _, _ = loose
    make(tmp_path)
    with pytest.raises(MgbtError, match=problem) as e:
        pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "o.npz", mask=tmp_path / "bad.npy")
    assert str(tmp_path / "bad.npy") in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "o.npz").exists()
    with pytest.raises(MgbtError, match="no such file"):
        pack_frame(d / "depth_m.npy", "600,600,319.5,239.5", tmp_path / "o.npz", mask=tmp_path / "missing.png")
