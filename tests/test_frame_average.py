"""mgbt.frame.average: frames of a still camera averaged (mgbt plan --average N)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mgbt.errors import FrameError
from mgbt.frame import average_depth, average_frames, load_frame, save_frame, validate_arrays

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "rigid_crowded_pair.npz"


def test_average_depth_is_the_mean_of_the_readings_and_keeps_rare_ones_holes():
    nan = np.nan
    d = np.array(
        [
            [[1.0, 2.0, nan, nan]],
            [[3.0, nan, nan, 4.0]],
            [[2.0, 2.0, nan, nan]],
            [[2.0, 2.0, 5.0, nan]],
        ],
        np.float32,
    )  # (4, 1, 4): pixel 0 read 4 times, 1 three times, 2 and 3 once each
    out = average_depth(d)
    assert out.dtype == np.float32 and out.shape == (1, 4)
    assert out[0, 0] == pytest.approx(2.0) and out[0, 1] == pytest.approx(2.0)
    assert np.isnan(out[0, 2]) and np.isnan(out[0, 3])  # read in 1 of 4 < half
    # min_share 0: one reading is enough
    assert average_depth(d, min_share=0.0)[0].tolist() == pytest.approx([2.0, 2.0, 5.0, 4.0])
    assert np.array_equal(average_depth(d[:1]), d[0], equal_nan=True)
    # a Z16 frame's 0 (times its scale) is no reading, as is inf or a negative value
    z = np.array([[[0.0, 1.0]], [[2.0, 1.0]], [[np.inf, -1.0]]], np.float32)
    assert average_depth(list(z), min_share=0.0).tolist() == [[2.0, 1.0]]
    with pytest.raises(ValueError, match="expected"):
        average_depth(d[0])


def test_averaged_looks_of_a_stereo_camera_have_less_depth_noise():
    """Four looks of one scene by a far stereo camera (noise drawn anew each look): the mean's
    error against the exact depth is about half a single look's, and it keeps the scene."""
    from mgbt.config import load_config
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.sim.dataset import make_frame, make_looks

    opts = camera_synth_options(load_config(None), "wide_640_far", 777, scale=0.5)
    looks = make_looks(0, opts, 4)
    assert len(looks) == 4
    assert np.array_equal(looks[0].render.depth, make_frame(0, opts).render.depth, equal_nan=True)  # the first look is the frame
    frames = [validate_arrays(sf.frame_arrays(), source=f"look{k}") for k, sf in enumerate(looks)]
    exact = looks[0].render.depth_clean
    assert all(np.array_equal(sf.render.depth_clean, exact) for sf in looks)  # one still scene
    assert not np.array_equal(frames[0].depth, frames[1].depth, equal_nan=True)  # noise of its own
    avg = average_frames(frames)
    assert avg.name == "look0"
    assert np.array_equal(avg.rgb, frames[0].rgb)  # the looks share the first one's colour

    def error(depth):
        ok = np.isfinite(depth) & np.isfinite(exact)
        return float(np.sqrt(np.mean((depth[ok] - exact[ok]) ** 2)))

    single = float(np.median([error(f.depth) for f in frames]))
    assert error(avg.depth) < 0.7 * single
    assert np.array_equal(avg.gt_rboxes, frames[0].gt_rboxes)


def test_average_frames_refuses_frames_of_another_camera():
    f = load_frame(FIXTURE)
    assert average_frames([f]) is f
    K2 = f.K.copy()
    K2[0, 0] += 5.0
    other_k = validate_arrays({**f.arrays(), "K": K2}, "other_k.npz")
    with pytest.raises(FrameError, match=r"^other_k.npz: K differs from .*rigid_crowded_pair.npz"):
        average_frames([f, other_k])
    small = validate_arrays({"depth": f.depth[:200, :300], "K": f.K}, "small.npz")
    with pytest.raises(FrameError, match=r"^small.npz: depth is 300x200 but"):
        average_frames([f, small])
    if f.T_base_camera is not None:
        T = f.T_base_camera.copy()
        T[0, 3] += 0.05
        moved = validate_arrays({**f.arrays(), "T_base_camera": T}, "moved.npz")
        with pytest.raises(FrameError, match="the camera moved"):
            average_frames([f, moved])
    with pytest.raises(FrameError, match="no frames"):
        average_frames([])
    # colour: the mean of the frames that have it
    grey = validate_arrays({**{k: v for k, v in f.arrays().items() if k != "rgb"}}, "grey.npz")
    assert np.array_equal(average_frames([grey, f]).rgb, f.rgb)
    assert average_frames([grey, grey]).rgb is None


def _plan(args, cwd):
    return subprocess.run([sys.executable, "-m", "mgbt", "plan", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def test_plan_average_plans_the_mean_of_consecutive_frames(tmp_path):
    f = load_frame(FIXTURE)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    save_frame(a, **f.arrays())
    save_frame(b, **f.arrays())
    one = _plan([FIXTURE], tmp_path)
    two = _plan(["--average", "2", a, b], tmp_path)
    assert one.returncode == 0 and two.returncode == 0, two.stderr
    p1, p2 = json.loads(one.stdout), json.loads(two.stdout)  # one plan: pretty JSON, not lines
    assert p2["frame"] == "a.npz"
    drop = ("frame", "timing_ms")
    assert {k: v for k, v in p1.items() if k not in drop} == {k: v for k, v in p2.items() if k not in drop}
    # the count must divide
    bad = _plan(["--average", "2", a, b, a], tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines()[-1] == (
        "mgbt: error: --average 2: 3 frame files is not a multiple of 2 (each plan is the mean of 2 consecutive files)"
    )
    # frames of two cameras: one line naming the file
    g = validate_arrays({"depth": f.depth[:, :600], "K": f.K}, "narrow")
    c = tmp_path / "narrow.npz"
    save_frame(c, **g.arrays())
    mixed = _plan(["--average", "2", a, c], tmp_path)
    assert mixed.returncode == 2 and "Traceback" not in mixed.stderr
    assert "narrow.npz: depth is 600x480 but" in mixed.stderr and "a.npz is 640x480" in mixed.stderr
