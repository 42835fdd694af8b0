"""The repository's fixtures (``fixtures/*.npz``, one per branch of the policy): with
``--detector labels`` each reaches the branch it was made for, the plan validates against
the committed schema, and the tree agrees with the reference policy."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
from tests.executive.bt_helpers import FIXTURES

#: file-name prefix -> (branch, action) the fixture was made for (fixtures/README.md)
INTENDED = {
    "covered_": ("towel_covered", "grasp_towel"),
    "rigid_apart_": ("rigid", "grasp_rigid"),
    "rigid_crowded_": ("rigid", "grasp_rigid"),
    "rotate90_": ("rigid_rotated", "grasp_rigid"),
    "push_": ("push", "push"),
    "towel_only_": ("towel_only", "grasp_towel"),
    "empty_": ("none", "none"),
}

FOUND = sorted(FIXTURES.glob("*.npz"))
#: the fixtures are committed; none found is a broken checkout, which the test below reports
PARAMS = [pytest.param(p, id=p.name) for p in FOUND]


def _intended(path: Path, frame) -> tuple[str, str]:
    """The frame's own ``scene.fixture`` entry, checked against its file name."""
    by_name = next((want for prefix, want in INTENDED.items() if path.name.startswith(prefix)), None)
    entry = (frame.scene or {}).get("fixture") or {}
    if entry:
        want = (entry["expect_branch"], entry["expect_action"])
        assert by_name is None or by_name == want, f"{path.name}: scene.fixture says {want}, its name {by_name}"
        return want
    if by_name is None:
        pytest.fail(f"{path.name}: no intended branch (no scene.fixture entry, unknown name prefix)")
    return by_name


@pytest.mark.parametrize("path", PARAMS)
def test_fixture_reaches_its_branch_and_agrees_with_the_reference(path: Path, planner, cfg) -> None:
    from mgbt.frame import load_frame
    from mgbt.grasping.reference import plan_reference
    from mgbt.grasping.scene import build_planning_scene
    from mgbt.perception.detections import LabelsDetector
    from mgbt.plan import load_schema

    frame = load_frame(path)
    run = planner.run(frame)
    plan = json.loads(run.plan.to_json())
    jsonschema.validate(plan, load_schema())
    branch, action = _intended(path, frame)
    assert (plan["branch"], plan["action"]) == (branch, action), plan["reason"]
    if path.name.startswith("rigid_crowded_"):
        assert any(a["collision"] for a in plan["attempts"]), "the crowded fixture's first candidates must collide"
    if path.name.startswith("push_"):  # the default placement: the closed fingers behind the object, checked free
        push = plan["push"]
        assert push["placement"] == "executable" and push["closing_axis"] == push["direction"]
    ref = plan_reference(build_planning_scene(frame, cfg), LabelsDetector(len(cfg.classes)).detect(frame), cfg)
    assert run.outcome.to_json(cfg.class_names) == ref.to_json(cfg.class_names)


def test_every_intended_branch_has_a_fixture() -> None:
    assert FOUND, f"{FIXTURES}: no fixtures/*.npz (committed; regenerate with 'mgbt synth --fixtures')"
    missing = [p for p in INTENDED if not any(f.name.startswith(p) for f in FOUND)]
    assert not missing, f"no fixture for {missing}"
