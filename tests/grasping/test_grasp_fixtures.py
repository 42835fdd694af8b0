"""End to end on the fixtures (ground-truth boxes as detections, score 1.0): each reaches
the branch it was made for. Uses ``fixtures/<name>.npz`` when present, else renders the
fixture's hand-laid scene in memory (``mgbt.sim.fixtures``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mgbt.grasping.reference import plan_reference
from mgbt.grasping.scene import build_planning_scene
from mgbt.detections import Detections

fixtures = pytest.importorskip("mgbt.sim.fixtures")

ROOT = Path(__file__).resolve().parents[2] / "fixtures"
SPECS = {f.name: f for f in fixtures.FIXTURES}


def _load(name):
    path = ROOT / f"{name}.npz"
    if path.exists():
        from mgbt.frame import load_frame

        fr = load_frame(path)
        expect = (fr.scene or {}).get("fixture", {})
        return fr.depth, fr.K, fr.gt_rboxes, fr.gt_classes, expect.get("expect_branch"), expect.get("expect_action")
    sf = fixtures.make_fixture(name)
    spec = SPECS[name]
    return sf.render.depth, sf.K, sf.gt_rboxes, sf.gt_classes, spec.branch, spec.action


@pytest.mark.parametrize("name", sorted(SPECS))
def test_fixture_reaches_its_branch(cfg, name):
    depth, K, rboxes, classes, branch, action = _load(name)
    n = 0 if rboxes is None else len(rboxes)
    det = Detections(rboxes, classes, np.ones(n)) if n else Detections()
    sc = build_planning_scene((depth, K), cfg)
    out = plan_reference(sc, det, cfg)
    assert (out.branch, out.action) == (branch or SPECS[name].branch, action or SPECS[name].action), (
        out.reason + " | " + json.dumps([a.to_json() for a in out.attempts])[:2000]
    )
    # the plan is deterministic
    again = plan_reference(build_planning_scene((depth, K), cfg), det, cfg)
    assert json.dumps(out.to_json(cfg.class_names)) == json.dumps(again.to_json(cfg.class_names))
