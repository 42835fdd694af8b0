"""Single leaves of the behaviour tree in isolation (mgbt.executive.behaviours).

Each leaf is wired to the blackboard by itself (no tree, no runner), its inputs written by
hand, the one grasping function it calls replaced by a stub where the test is about the
leaf's contract: which ports it reads, what it writes, how it words the plan's reason,
when it gives up and what it records in ``failures``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from mgbt.errors import TreeError
from mgbt.executive import behaviours as B
from mgbt.executive import blackboard as bb
from mgbt.grasping.records import Outcome, make_grasp


@pytest.fixture(autouse=True)
def _clean_blackboard():
    bb.clear_namespace()
    yield
    bb.clear_namespace()


def _wire(leaf: B.MgbtLeaf) -> B.MgbtLeaf:
    """Every port to the key of its own name under /mgbt, as the loader wires an unmapped port."""
    ports = {**leaf.input_ports(), **leaf.output_ports()}
    leaf.setup_ports(port_remappings={p: bb.key(p) for p in ports}, subtree_namespace=bb.NAMESPACE)
    return leaf


def _put(**values) -> None:
    bb.seed(values)


def _get(name: str):
    storage = py_trees.blackboard.Blackboard.storage
    return storage.get(bb.key(name))


def _tick(leaf: B.MgbtLeaf) -> Status:
    for _ in leaf.tick():
        pass
    return leaf.status


def _grasp():
    return make_grasp(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.eye(3) * [1, 1, -1], 0.05)


# ----------------------------------------------------------------------------- NoAction / EmitPlan


def test_no_action_gives_the_reason_of_the_branch_that_gave_up_last():
    leaf = _wire(B.NoAction("none"))
    _put(failures=(("rigid", "no grasp is free"), ("push", "no free push for detection 0")))
    assert _tick(leaf) == Status.SUCCESS
    out = _get("outcome")
    assert (out.action, out.branch, out.reason) == ("none", "none", "no free push for detection 0")


def test_no_action_with_nothing_failed_and_with_its_own_reason():
    leaf = _wire(B.NoAction("none"))
    _tick(leaf)
    assert _get("outcome").reason == "no branch of the tree applies to this frame"
    bb.clear_namespace()
    leaf = _wire(B.NoAction("none", reason="the operator said so"))
    _put(failures=(("rigid", "no grasp"),))
    _tick(leaf)
    assert _get("outcome").reason == "the operator said so"


def test_no_action_rejects_an_unknown_parameter():
    with pytest.raises(ValueError, match="unknown parameter 'why'"):
        B.NoAction("none", why="x")


def test_emit_plan_without_an_outcome_is_none_with_the_failures_reason():
    leaf = _wire(B.EmitPlan("emit"))
    _put(failures=(("towel_only", "nothing above the table"),))
    assert _tick(leaf) == Status.SUCCESS
    res = _get("result")
    assert (res.action, res.reason) == ("none", "nothing above the table")


def test_emit_plan_keeps_the_outcome_and_adds_the_searches():
    leaf = _wire(B.EmitPlan("emit"))
    towel = SimpleNamespace(reason="wrinkle 0")
    _put(outcome=Outcome("grasp_towel", "towel_only", "nothing detected; wrinkle 0", grasp=_grasp()), towel=towel)
    _tick(leaf)
    res = _get("result")
    assert res.action == "grasp_towel" and res.towel is towel and res.grasp is not None


# ----------------------------------------------------------------------------- BuildScene


def test_build_scene_without_a_table_gives_up_with_the_scenes_reason(monkeypatch):
    monkeypatch.setattr(B, "build_planning_scene", lambda frame, cfg: SimpleNamespace(valid=False, reason="no depth"))
    leaf = _wire(B.BuildScene("scene"))
    _put(frame=object(), config=object())
    assert _tick(leaf) == Status.FAILURE
    assert _get("failures") == (("scene", "no planning scene: no depth"),)
    assert _get("scene").valid is False


def test_a_leaf_run_before_its_input_was_written_names_the_port():
    leaf = _wire(B.BuildScene("scene"))
    _put(config=object())
    with pytest.raises(TreeError, match=r"input 'frame' \(/mgbt/frame\) has no value yet"):
        _tick(leaf)


# ----------------------------------------------------------------------------- TowelGrasp


def _towel_result(found: bool, reason: str = "wrinkle 1 clear of C(sob)"):
    return SimpleNamespace(grasp=_grasp() if found else None, reason=reason)


def test_towel_grasp_words_covered_shapes_and_passes_the_exclusion(monkeypatch):
    seen = {}

    def towel_grasp(scene, objects, cfg, exclude, regions, allowed=None):
        seen.update(exclude=exclude, regions=regions)
        return _towel_result(True)

    monkeypatch.setattr(B, "towel_grasp", towel_grasp)
    leaf = _wire(B.TowelGrasp("towel_covered"))
    objects = (SimpleNamespace(covered=True, active=True), SimpleNamespace(covered=True, active=True), SimpleNamespace(covered=False, active=True))
    _put(scene=object(), objects=objects, config=object(), exclusion=("r1",))
    assert _tick(leaf) == Status.SUCCESS
    assert seen == {"exclude": True, "regions": ("r1",)}
    out = _get("outcome")
    assert (out.action, out.branch) == ("grasp_towel", "towel_covered")
    assert out.reason == "2 covered shapes inside a towel; wrinkle 1 clear of C(sob)"


def test_towel_grasp_on_an_empty_table_gives_up_saying_only_that(monkeypatch):
    monkeypatch.setattr(B, "towel_grasp", lambda *a, **k: _towel_result(False, "nothing above the table"))
    leaf = _wire(B.TowelGrasp("towel_only"))
    _put(scene=object(), objects=(), config=object())
    assert _tick(leaf) == Status.FAILURE
    assert _get("failures") == (("towel_only", "nothing above the table"),)
    assert _get("outcome") is None


# ----------------------------------------------------------------------------- Push


def test_push_says_which_searches_failed_before_it(monkeypatch):
    push = SimpleNamespace(target=2)
    monkeypatch.setattr(B, "push_search", lambda scene, objects, cfg: SimpleNamespace(push=push, reason="push detection 2"))
    leaf = _wire(B.Push("push"))
    _put(scene=object(), objects=(), config=object(), rigid="ran", rotated="ran")
    assert _tick(leaf) == Status.SUCCESS
    out = _get("outcome")
    assert (out.action, out.target, out.push) == ("push", 2, push)
    assert out.reason == "every grasp and rotated grasp failed; push detection 2"
    bb.clear_namespace()
    leaf = _wire(B.Push("push"))
    _put(scene=object(), objects=(), config=object(), rigid="ran")
    _tick(leaf)
    assert _get("outcome").reason == "every grasp failed; push detection 2"


def test_push_with_no_free_direction_gives_up(monkeypatch):
    monkeypatch.setattr(B, "push_search", lambda *a: SimpleNamespace(push=None, reason="no free push for detection 0"))
    leaf = _wire(B.Push("push"))
    _put(scene=object(), objects=(), config=object())
    assert _tick(leaf) == Status.FAILURE
    assert _get("failures") == (("push", "no free push for detection 0"),)


# ----------------------------------------------------------------------------- the rigid searches


def _rigid_stubs(monkeypatch, feasible: list[bool]):
    """Two candidate x sample steps; attempt k is feasible when ``feasible[k]``."""
    steps = [SimpleNamespace(obj=SimpleNamespace(class_id=1), target=k, sample=0, held=()) for k in range(len(feasible))]
    calls = []

    def attempt(scene, obj, sample, rotated, cfg, held=()):
        k = len(calls)
        calls.append(rotated)
        return SimpleNamespace(
            feasible=feasible[k], grasp=_grasp() if feasible[k] else None, n_left=3, n_right=4, opening=0.05,
            clamped=False, reason=f"attempt {k} collides",
        )

    def result(attempts, rotated, n_cands, finished=True):
        return SimpleNamespace(reason=f"{len(attempts)} tried, finished={finished}")

    monkeypatch.setattr(B, "rigid_plan_steps", lambda objects, cfg, rotated: steps)
    monkeypatch.setattr(B, "count_candidates", lambda st: len(st))
    monkeypatch.setattr(B, "rigid_attempt", attempt)
    monkeypatch.setattr(B, "rigid_result", result)
    return calls


def _cfg():
    return SimpleNamespace(class_names=["toothpaste", "box", "can"])


def test_rigid_candidate_takes_one_attempt_a_tick_until_one_is_free(monkeypatch):
    calls = _rigid_stubs(monkeypatch, [False, True])
    leaf = _wire(B.RigidCandidate("rigid"))
    _put(scene=object(), objects=(), config=_cfg())
    leaf.tick_once()
    assert leaf.status == Status.RUNNING and _get("outcome") is None
    assert leaf.feedback_message == "box #0 sample 0: attempt 0 collides"
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS and calls == [False, False]
    out = _get("outcome")
    assert (out.action, out.branch, out.target, out.reason) == ("grasp_rigid", "rigid", 1, "2 tried, finished=True")


def test_rigid_candidate_gives_up_when_every_step_failed(monkeypatch):
    _rigid_stubs(monkeypatch, [False])
    leaf = _wire(B.RigidCandidate("rigid"))
    _put(scene=object(), objects=(), config=_cfg())
    leaf.tick_once()
    assert leaf.status == Status.FAILURE
    assert _get("failures") == (("rigid", "1 tried, finished=True"),)


def test_rotated_grasp_says_the_plain_search_failed_first(monkeypatch):
    calls = _rigid_stubs(monkeypatch, [True])
    leaf = _wire(B.RotatedGrasp("rigid_rotated"))
    _put(scene=object(), objects=(), config=_cfg(), rigid="the plain search")
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS and calls == [True]
    assert _get("outcome").reason == "every plain grasp failed; 1 tried, finished=True"
