"""Plans on real camera frames (``MGBT_REAL_FRAMES``: a folder of frames and its expect.json,
mgbt.bench.real), each the right kind of action where a person expects it. Skipped where the
folder is absent (a user's clone): the frames are not the project's to ship."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

FOLDER = os.environ.get("MGBT_REAL_FRAMES")
pytestmark = pytest.mark.skipif(
    not FOLDER or not (Path(FOLDER) / "expect.json").is_file(), reason="MGBT_REAL_FRAMES not set (real frames are not shipped)"
)


@pytest.fixture(scope="module")
def planner():
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    cfg = load_config(None)
    return Planner(cfg, resolve_tree_path(cfg))


def _names():
    if not FOLDER or not (Path(FOLDER) / "expect.json").is_file():
        return []
    from mgbt.bench.real import load_expectations

    return sorted(load_expectations(FOLDER))


@pytest.mark.parametrize("name", _names())
def test_real_frame_plan_is_right(planner, name):
    from mgbt.bench.real import load_expectations, score_plan
    from mgbt.frame import load_frame

    exp = load_expectations(FOLDER)[name]
    frame = load_frame(Path(FOLDER) / f"{name}.npz")
    plan = planner.run(frame).plan.to_dict()
    verdict = score_plan(plan, exp, frame.rgb, frame.K)
    assert verdict.right, f"{name}: {verdict.why} ({plan['reason']})"


@pytest.mark.parametrize("name", [n for n in _names() if n.startswith("tex_")] or ["-"])
def test_the_default_detector_finds_the_towel_on_a_real_towel_frame(name):
    """The shipped default's towel mask (mgbt weights towel-head) gives a towel detection on
    every real frame of a towel alone, where the box classes never could."""
    if name == "-":
        pytest.skip("no towel frames")
    from mgbt.bench.real import load_expectations, score_detections
    from mgbt.config import load_config
    from mgbt.frame import load_frame
    from mgbt.perception.factory import make_detector

    cfg = load_config(None)
    exp = load_expectations(FOLDER)[name]
    if exp.kind != "towel_only":
        pytest.skip(f"{name}: not a towel frame")
    det = make_detector(cfg).detect(load_frame(Path(FOLDER) / f"{name}.npz"))
    assert score_detections(det.classes, det.scores, exp, cfg).towel_found, f"{name}: no towel detection"
