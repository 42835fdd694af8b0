"""``mgbt synth --settle``: frames of a world let settle in MuJoCo, towels drawn as simulated cloth."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("mujoco")

from mgbt.app.synth import run_synth  # noqa: E402
from mgbt.bench.cameras import camera_synth_options  # noqa: E402
from mgbt.config import load_config  # noqa: E402
from mgbt.sim.dataset import make_frame  # noqa: E402


def _covered_index(opts, limit: int = 40) -> int:
    for i in range(limit):
        if make_frame(i, opts).scene.kind == "covered":
            return i
    raise AssertionError("no covered scene")


def test_settled_frames_draw_the_cloth_as_it_fell():
    cfg = load_config(None, [])
    opts = camera_synth_options(cfg, "d415_640", 31, scale=0.5)
    settled = replace(opts, settle=True)
    i = _covered_index(opts)
    a, b = make_frame(i, opts), make_frame(i, settled)
    assert all(t.mesh is None for t in a.scene.towels)
    assert b.scene.towels and all(t.mesh is not None for t in b.scene.towels)  # the simulated cloth
    # the same objects, come to rest where they were drawn (within a few cm), labelled again
    assert len(b.scene.objects) == len(a.scene.objects)
    moved = [np.linalg.norm(np.subtract(p.center[:2], q.center[:2])) for p, q in zip(a.scene.objects, b.scene.objects)]
    assert max(moved) < 0.05
    assert len(b.gt_rboxes) > 0 and b.render.depth.shape == a.render.depth.shape
    assert not np.array_equal(a.render.depth, b.render.depth)
    # a settled frame is as reproducible as any other
    c = make_frame(i, settled)
    assert np.array_equal(b.render.depth, c.render.depth, equal_nan=True) and np.array_equal(b.gt_rboxes, c.gt_rboxes)


def test_synth_settle_writes_and_records_it(tmp_path: Path):
    cfg = load_config(None, [])
    out = tmp_path / "set"
    run_synth(cfg, n=3, seed=5, out=out, kinds="covered", workers=1, settle=True, camera="d415_640")
    doc = yaml.safe_load((out / "data.yaml").read_text())
    assert doc["mgbt"]["settled"] is True and doc["mgbt"]["sensor"] == "stereo"
    assert len(list((out / "frames").rglob("*.npz"))) == 3
    plain = tmp_path / "plain"
    run_synth(cfg, n=1, seed=5, out=plain, workers=1)
    assert "settled" not in yaml.safe_load((plain / "data.yaml").read_text())["mgbt"]
