"""Overlay pictures: boxes, fingers (blue free / red colliding), the chosen grasp or push,
excluded regions, a caption; written atomically as PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.executive import bt_scenes

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from mgbt.config import load_config
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame

    d = tmp_path_factory.mktemp("viz_frames")
    cfg = load_config(None, ["detector.kind=labels"])
    planner = Planner(cfg, REPO / "trees" / "mixed_grasp.xml")
    out = {}
    for name in ("crowded", "push", "covered", "empty"):
        frame = load_frame(bt_scenes.make_frame(name, d / f"{name}.npz"))
        out[name] = (frame, planner.run(frame))
    return cfg, out


def _count(img: np.ndarray, bgr: tuple[int, int, int], tol: int = 40) -> int:
    return int((np.abs(img.astype(int) - np.array(bgr)).max(axis=2) <= tol).sum())


def test_crowded_overlay_shows_colliding_fingers_and_the_chosen_grasp(runs) -> None:
    from mgbt import viz

    cfg, out = runs
    frame, run = out["crowded"]
    img = viz.draw_plan(frame, run, cfg)
    assert img.dtype == np.uint8 and img.shape[1] == frame.width and img.shape[0] > frame.height
    assert _count(img[: frame.height], viz.RED, 60) > 100
    assert _count(img[: frame.height], viz.GREEN, 40) > 50
    assert (img[frame.height :] == 28).mean() > 0.5  # the caption band


def test_push_arrow_covered_regions_and_empty(runs) -> None:
    from mgbt import viz

    cfg, out = runs
    push = viz.draw_plan(*out["push"][:2], cfg)
    assert _count(push, viz.GREEN, 40) > 50
    covered = viz.draw_plan(*out["covered"][:2], cfg)
    assert _count(covered, viz.ORANGE, 50) > 100
    empty = viz.draw_plan(*out["empty"][:2], cfg)
    assert empty.shape[0] > out["empty"][0].height


def test_depth_only_frame_and_png_file(runs, tmp_path: Path) -> None:
    import cv2
    from dataclasses import replace

    from mgbt import viz

    cfg, out = runs
    frame, run = out["crowded"]
    img = viz.draw_plan(replace(frame, rgb=None), run, cfg)
    target = tmp_path / "o.png"
    viz.write_png(target, img)
    back = cv2.imread(str(target))
    assert back is not None and back.shape == img.shape


def test_unknown_objects_and_the_workspace_are_drawn() -> None:
    """Nothing detected on three rigid objects: they are unknown objects (dashed grey,
    tagged, in the legend), the grasp names one, and the table's extent is outlined."""
    from dataclasses import replace

    from mgbt import viz
    from mgbt.config import load_config
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame

    cfg = load_config(None, ["detector.kind=labels"])
    planner = Planner(cfg, REPO / "trees" / "mixed_grasp.xml")
    f = load_frame(REPO / "fixtures" / "rigid_apart_three.npz")
    bare = replace(f, gt_rboxes=np.zeros((0, 5)), gt_classes=np.zeros(0, np.int64))
    run = planner.run(bare)
    assert run.plan.action == "grasp_rigid" and run.plan.reason.startswith("unknown object ")
    assert run.scene.workspace is not None and run.scene.workspace.hull_uv is not None
    img = viz.draw_plan(bare, run, cfg)[: f.height]
    plain = viz.draw_plan(f, planner.run(f), cfg)[: f.height]
    assert _count(img, viz.GREY, 12) > _count(plain, viz.GREY, 12) + 200
    assert _count(img, viz.CYAN, 30) > 200 and _count(plain, viz.CYAN, 30) > 200
