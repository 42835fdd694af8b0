"""Ticking the tree: each layout reaches its branch, the tree agrees with the reference
policy, branches can be removed or reordered in the file, one attempt per tick, the tick
bound, determinism, no leakage between frames."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from tests.executive.bt_scenes import EXPECTED, LAYOUTS
from tests.executive.bt_helpers import DEFAULT_TREE

from mgbt.errors import MgbtError, TreeError
from mgbt.executive.runner import Planner
from mgbt.frame import load_frame
from mgbt.grasping.reference import plan_reference
from mgbt.grasping.scene import build_planning_scene
from mgbt.perception.detections import LabelsDetector
from mgbt.plan import without_timing


@pytest.fixture(scope="module")
def results(frames, planner):
    return {name: planner.run(load_frame(frames[name])) for name in LAYOUTS}


@pytest.mark.parametrize("layout", LAYOUTS)
def test_each_layout_reaches_its_branch(results, layout: str) -> None:
    action, branch = EXPECTED[layout]
    plan = results[layout].plan
    assert (plan.action, plan.branch) == (action, branch), plan.reason
    assert plan.reason


@pytest.mark.parametrize("layout", LAYOUTS)
def test_tree_agrees_with_the_reference_policy(results, frames, cfg, layout: str) -> None:
    frame = load_frame(frames[layout])
    ref = plan_reference(build_planning_scene(frame, cfg), LabelsDetector(len(cfg.classes)).detect(frame), cfg)
    assert results[layout].outcome.to_json(cfg.class_names) == ref.to_json(cfg.class_names)


def test_one_attempt_per_tick(results) -> None:
    crowded = results["crowded"]
    attempts = crowded.plan.body["attempts"]
    assert len(attempts) == 10 and sum(a["collision"] for a in attempts) == 9
    assert crowded.ticks == len(attempts)  # tick 1 also perceives; the last tick also emits
    push = results["push"]
    # every plain attempt, then the rotated ones; push decides in the tick of the last failure
    assert push.ticks == len(push.plan.body["attempts"]) - 1


def test_a_push_with_no_free_direction_ends_with_none_and_says_why(results) -> None:
    boxed = results["boxed_in"]
    reason = boxed.plan.reason
    assert (boxed.plan.action, boxed.plan.branch) == ("none", "none")
    assert reason.startswith("no free push for detection 0: -main start blocked (")
    for label in ("-main", "+main", "-minor", "+minor"):
        assert f"{label} start blocked (" in reason
    assert boxed.plan.body["push"] is None and len(boxed.plan.body["attempts"]) == 9 * 3 + 9
    pushed = results["push"].plan.body["push"]
    assert pushed["placement"] == "executable" and pushed["closing_axis"] == pushed["direction"]
    np.testing.assert_allclose(pushed["approach_axis"], [0.0, 0.0, 1.0], atol=1e-3)  # straight down


def _edited_tree(tmp_path: Path, edit) -> Path:
    tree = ET.parse(DEFAULT_TREE)
    edit(tree.getroot())
    out = tmp_path / "edited.xml"
    tree.write(out, encoding="unicode")
    return out


def _remove_branch(root: ET.Element, name: str) -> None:
    for parent in root.iter():
        for child in list(parent):
            if child.attrib.get("name") == name:
                parent.remove(child)
                return
    raise AssertionError(f"no branch {name}")


def test_removing_the_push_branch_in_the_file_gives_none(tmp_path: Path, frames, cfg) -> None:
    path = _edited_tree(tmp_path, lambda r: _remove_branch(r, "push"))
    run = Planner(cfg, path).run(load_frame(frames["push"]))
    assert run.plan.action == "none"
    assert run.plan.branch == "none"
    assert "rotated grasp" in run.plan.reason  # the last branch that gave up says why
    assert len(run.plan.body["attempts"]) == 12


def test_reordering_branches_in_the_file_changes_the_policy(tmp_path: Path, frames, cfg) -> None:
    def push_first(root: ET.Element) -> None:
        branches = next(e for e in root.iter("Fallback") if e.attrib.get("name") == "Branches")
        push = next(c for c in branches if c.attrib.get("name") == "push")
        branches.remove(push)
        branches.insert(0, push)

    run = Planner(cfg, _edited_tree(tmp_path, push_first)).run(load_frame(frames["apart"]))
    assert (run.plan.action, run.plan.branch) == ("push", "push")
    assert run.plan.body["attempts"] == []


def test_a_renamed_branch_is_the_plan_branch(tmp_path: Path, frames, cfg) -> None:
    def rename(root: ET.Element) -> None:
        next(e for e in root.iter() if e.attrib.get("name") == "rigid").set("name", "grab_rigid")

    run = Planner(cfg, _edited_tree(tmp_path, rename)).run(load_frame(frames["apart"]))
    assert run.plan.branch == "grab_rigid"


def test_tick_bound_stops_a_runaway_tree(tmp_path: Path, frames) -> None:
    from mgbt.config import load_config

    def run_forever(root: ET.Element) -> None:  # SuccessIsRunning around the whole policy
        bt = root.find("BehaviorTree")
        top = bt[0]
        bt.remove(top)
        wrapper = ET.SubElement(bt, "SuccessIsRunning")
        wrapper.append(top)

    cfg = load_config(None, ["detector.kind=labels", "planner.max_ticks=3"])
    # crowded holds 4 detections: 3 + (3 rigid samples + 1 rotated) x 4 = 19 ticks
    with pytest.raises(
        MgbtError,
        match=r"edited.xml: the tree is still RUNNING after 19 ticks \(planner.max_ticks=3 \+ 4 x 4 detections\)",
    ):
        Planner(cfg, _edited_tree(tmp_path, run_forever)).run(load_frame(frames["crowded"]))


def test_tick_bound_grows_with_the_detections(frames) -> None:
    """Many detections that all collide are searched to the end (then pushed), not cut off."""
    import dataclasses

    from mgbt.config import load_config
    from mgbt.executive.runner import tick_bound

    frame = load_frame(frames["push"])
    copies = 50  # 150 detections, every grasp collides
    frame = dataclasses.replace(
        frame, gt_rboxes=np.concatenate([frame.gt_rboxes] * copies), gt_classes=np.concatenate([frame.gt_classes] * copies)
    )
    cfg = load_config(None, ["detector.kind=labels", "rigid.rotated_samples=3", "planner.max_ticks=50"])
    run = Planner(cfg, DEFAULT_TREE).run(frame)
    assert run.plan.action == "push"
    assert run.ticks > 50 + 150  # far beyond planner.max_ticks alone
    assert run.ticks <= tick_bound(cfg, 150)


def test_a_leaf_before_its_inputs_fails_with_the_node_named(tmp_path: Path, frames, cfg) -> None:
    def lift_first(root: ET.Element) -> None:
        seq = next(e for e in root.iter("Sequence") if e.attrib.get("name") == "Perceive")
        lift = seq.find("Lift")
        seq.remove(lift)
        seq.insert(0, lift)

    path = _edited_tree(tmp_path, lift_first)
    with pytest.raises(TreeError, match=r"edited.xml: node Lift 'Lift': input 'scene' \(/mgbt/scene\) has no value yet"):
        Planner(cfg, path).run(load_frame(frames["apart"]))


def test_a_tree_without_emitplan_still_gives_a_plan(tmp_path: Path, frames, cfg) -> None:
    path = _edited_tree(tmp_path, lambda r: r.find("BehaviorTree/Sequence").remove(r.find("BehaviorTree/Sequence/EmitPlan")))
    run = Planner(cfg, path).run(load_frame(frames["apart"]))
    assert (run.plan.action, run.plan.branch) == ("grasp_rigid", "rigid")


def test_same_input_same_plan_and_trace_does_not_change_it(frames, cfg, planner) -> None:
    from mgbt.executive.trace import Tracer

    frame = load_frame(frames["crowded"])
    a = planner.run(frame).plan.to_json()
    b = Planner(cfg, DEFAULT_TREE).run(frame).plan.to_json()
    tracer = Tracer(tree_name="mixed_grasp.xml")
    c = planner.run(frame, tracer=tracer).plan.to_json()
    assert json.loads(a)["timing_ms"] != {}
    assert without_timing(a) == without_timing(b) == without_timing(c)
    strip = lambda t: re.sub(r'"timing_ms": \{[^}]*\}', "", t)  # noqa: E731
    assert strip(a) == strip(b) == strip(c)  # byte for byte, key order included
    assert len(tracer.records) == json.loads(c)["ticks"]


def test_planning_many_frames_with_one_tree_leaks_nothing(frames, cfg, planner) -> None:
    fresh = {n: Planner(cfg, DEFAULT_TREE).run(load_frame(frames[n])).plan for n in ("crowded", "empty")}
    again = {n: planner.run(load_frame(frames[n])).plan for n in ("crowded", "empty", "crowded")}
    for n in fresh:
        assert without_timing(fresh[n].to_json()) == without_timing(again[n].to_json())
    import py_trees

    assert not [k for k in py_trees.blackboard.Blackboard.storage if k.startswith("/mgbt/")]


def test_timings_add_up(results) -> None:
    t = results["apart"].plan.body["timing_ms"]
    assert set(t) >= {"detect", "scene", "lift", "plan", "total"}
    assert t["total"] >= t["detect"] + t["scene"] + t["lift"] - 1e-3
    assert abs(t["detect"] + t["scene"] + t["lift"] + t["plan"] - t["total"]) < 0.01


def test_towel_grasp_reuses_the_regions_of_exclude_covered(frames, planner, monkeypatch) -> None:
    """ExcludeCovered computes C(sob), C'(rob) and their points once; TowelGrasp is handed them."""
    from mgbt.grasping import exclusion as towel_mod

    counted = []
    inner = towel_mod._points_in_footprint

    def points_in_footprint(scene, fp):
        counted.append(1)
        return inner(scene, fp)

    def again(*a, **k):
        raise AssertionError("TowelGrasp computed the exclusion regions again")

    monkeypatch.setattr(towel_mod, "_points_in_footprint", points_in_footprint)
    monkeypatch.setattr(towel_mod, "exclusion_regions", again)  # the leaf holds its own reference
    run = planner.run(load_frame(frames["covered"]))
    assert (run.plan.action, run.plan.branch) == ("grasp_towel", "towel_covered")
    regions = run.plan.body["excluded"]["regions"]
    assert regions and len(counted) == len(regions)  # each region's points counted once


def test_planners_in_threads_take_turns_on_the_blackboard(cfg) -> None:
    """Two planners (two configs) planning in two threads at once give the plans each gives
    alone: py_trees' blackboard is one per process, and runs take turns on it."""
    import threading

    from mgbt.config import load_config

    root = Path(__file__).resolve().parents[2] / "fixtures"
    frames = [load_frame(p) for p in sorted(root.glob("*.npz"))]
    cfgs = [load_config(None, ["detector.kind=labels"]),
            load_config(None, ["detector.kind=labels", "rigid.collision_threshold=5"])]
    planners = [Planner(c, DEFAULT_TREE) for c in cfgs]
    alone = [[without_timing(p.run(f).plan.to_dict()) for f in frames] for p in planners]
    got: list[list] = [[], []]

    def work(k: int) -> None:
        for _ in range(3):
            got[k].extend(without_timing(planners[k].run(f).plan.to_dict()) for f in frames)

    threads = [threading.Thread(target=work, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert alone[0] != alone[1]  # the two configs plan differently
    for k in (0, 1):
        assert got[k] == alone[k] * 3
