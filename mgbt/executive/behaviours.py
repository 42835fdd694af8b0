"""The leaves of the mixed-grasp tree: thin py_trees behaviours with typed ports.

Each leaf reads blackboard keys through its input ports, calls one function of
:mod:`mgbt.grasping` (or the detector), writes the result through its output ports and
says in ``feedback_message`` what it did. No geometry lives here. Ports that the tree
file does not wire are wired to the key of the same name under ``/mgbt`` (see
:mod:`mgbt.executive.blackboard` for the keys and :mod:`mgbt.executive.loader`).

Branches: a leaf that decides the action (:class:`TowelGrasp`, :class:`RigidCandidate`,
:class:`RotatedGrasp`, :class:`Push`, :class:`NoAction`) writes an
:class:`~mgbt.grasping.records.Outcome` whose ``branch`` is the ``name`` attribute of
the nearest enclosing node that has one in the tree file (the leaf itself included), so
the plan's ``branch`` comes from the tree file. A leaf whose branch gives up (a search
that found nothing, a scene without a table) appends ``(branch, reason)`` to
``failures``; :class:`NoAction` gives the latest of those as the reason of a ``none``
plan (or its own ``reason`` parameter).

Reasons are worded by :mod:`mgbt.grasping.reasons`, which
:func:`mgbt.grasping.reference.plan_reference` words its plans with too, so that on the
default tree the plan agrees with the reference policy word for word; the rigid searches'
order, skips and reasons are not copied here but come from :mod:`mgbt.grasping.rigid`'s
step API, which :func:`~mgbt.grasping.rigid.rigid_search` uses too.

Iteration: :class:`RigidCandidate` and :class:`RotatedGrasp` take the steps of
:func:`~mgbt.grasping.rigid.rigid_plan_steps` one candidate x sample per tick and
return RUNNING until one is feasible (SUCCESS) or all were tried (FAILURE), so that a
trace shows every attempt. :class:`TowelGrasp` is handed the regions that
:class:`ExcludeCovered` computed. Nothing here blocks.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, ClassVar

import py_trees
from py_trees.common import Status
from py_trees.ports import NoDataAvailable, PortsMixin

from mgbt.errors import TreeError
from mgbt.executive.params import Param, in_port as _in, out_port as _out
from mgbt.grasping import reasons
from mgbt.grasping.perceive import no_towel_reason, perceive
from mgbt.grasping.push import push_search
from mgbt.grasping.records import Attempt, Outcome
from mgbt.grasping.rigid import RigidStep, count_candidates, rigid_attempt, rigid_plan_steps, rigid_result
from mgbt.grasping.scene import build_planning_scene
from mgbt.grasping.towel import excluded_mask, exclusion_regions, towel_grasp

# ----------------------------------------------------------------------------- base


class MgbtLeaf(PortsMixin, py_trees.behaviour.Behaviour, register=False):
    """Base of every leaf: parameters, timing, recorded writes, branch lookup.

    Subclasses set ``INPUT_PORTS``, ``OUTPUT_PORTS``, ``PARAMS``, ``TIMING`` (which
    ``timing_ms`` entry their time counts toward) and implement :meth:`step`.
    """

    PARAMS: ClassVar[dict[str, Param]] = {}
    TIMING: ClassVar[str] = "plan"
    NODE_KIND: ClassVar[str] = "Action"  # Groot2's node category (Action | Condition)

    def __init__(self, name: str, behaviour_class_name: str | None = None, **params: Any) -> None:
        super().__init__(name=name, behaviour_class_name=behaviour_class_name)
        unknown = set(params) - set(self.PARAMS)
        if unknown:
            raise ValueError(f"unknown parameter {sorted(unknown)[0]!r}")
        self.params: dict[str, Any] = {}
        for pname, spec in self.PARAMS.items():
            if pname in params:
                self.params[pname] = spec.parse(params[pname])
            elif spec.required:
                raise ValueError(f"missing parameter {pname!r}")
            else:
                self.params[pname] = spec.default
        self.elapsed_ms = 0.0
        self.last_ms: float | None = None
        self.writes: list[tuple[str, str, Any]] = []
        self._branch: str | None = None

    # -- py_trees hooks ----------------------------------------------------------------
    def update(self) -> Status:
        self.writes = []
        t0 = time.perf_counter()
        try:
            status = self.step()
        except NoDataAvailable:
            raise TreeError(self._missing_input_message()) from None
        finally:
            ms = (time.perf_counter() - t0) * 1e3
            self.last_ms = ms
            self.elapsed_ms += ms
        return status

    def step(self) -> Status:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset_timing(self) -> None:
        self.elapsed_ms = 0.0
        self.last_ms = None

    # -- blackboard --------------------------------------------------------------------
    def read(self, port: str) -> Any:
        return self.get_input(port)

    def read_optional(self, port: str) -> Any:
        """The port's value, or None when nothing wrote it (optional inputs only)."""
        if not self.blackboard_client.exists(port):
            return None
        return self.get_input(port)

    def write(self, port: str, value: Any) -> None:
        self._set_output(port, value)
        self.writes.append((port, self._get_blackboard_key(port), value))

    def append(self, port: str, item: Any) -> None:
        """Append to the tuple at an output port (several leaves may share the key)."""
        old = self.blackboard_client.get(port) if self.blackboard_client.exists(port) else ()
        self.write(port, tuple(old) + (item,))

    def _missing_input_message(self) -> str:
        empty = [p for p, i in self.input_ports().items() if i.required and not self.blackboard_client.exists(p)]
        port = empty[0] if empty else "?"
        key = self._get_blackboard_key(port) if empty else "?"
        return (
            f"node {self._behaviour_class_name} {self.name!r}: input {port!r} ({key}) has no value yet; "
            "a node that writes it must run before this one"
        )

    # -- branches ----------------------------------------------------------------------
    @property
    def branch(self) -> str:
        """The branch this leaf decides for: the nearest node, itself included, that has an
        explicit ``name`` in the tree file (the root's name when there is none)."""
        if self._branch is None:
            node: Any = self
            found = None
            while node is not None:
                info = getattr(node, "mgbt", None)
                if info is not None and info.explicit_name:
                    found = node.name
                    break
                if node.parent is None:
                    found = node.name
                node = node.parent
            self._branch = found or self.name
        return self._branch

    def give_up(self, reason: str) -> Status:
        """Record why this branch gives up and fail."""
        self.append("failures", (self.branch, reason))
        self.feedback_message = reason
        return Status.FAILURE


_FAILURES_OUT = {"failures": _out("why each branch that ran gave up: ((branch, reason), ...)")}


def _class_name(cfg: Any, class_id: int) -> str:
    names = cfg.class_names
    return names[class_id] if 0 <= class_id < len(names) else str(class_id)


# ----------------------------------------------------------------------------- perception


class BuildScene(MgbtLeaf):
    """Back-project the depth, fit the table plane, index the points above it.

    FAILURE (and a ``failures`` entry) when the frame has no usable points or no table.
    """

    INPUT_PORTS = {"frame": _in("the frame"), "config": _in("the config")}
    OUTPUT_PORTS = {"scene": _out("the planning scene"), **_FAILURES_OUT}
    TIMING = "scene"

    def step(self) -> Status:
        scene = build_planning_scene(self.read("frame"), self.read("config"))
        self.write("scene", scene)
        if not scene.valid:
            return self.give_up(reasons.no_scene(scene.reason))
        ws = scene.workspace
        where = ""
        if ws is not None and ws.source != "none":  # what bounds it, and what it leaves out
            where = f", {scene.n_above - ws.n_outside} in the workspace ({ws.source})"
        self.feedback_message = f"{scene.n_points} points, {scene.n_above} above the table{where}"
        return Status.SUCCESS


class Detect(MgbtLeaf):
    """Run the detector on the frame: rotated boxes, classes, scores."""

    INPUT_PORTS = {"frame": _in("the frame"), "detector": _in("the detector"), "config": _in("the config")}
    OUTPUT_PORTS = {"detections": _out("the detections")}
    TIMING = "detect"

    def step(self) -> Status:
        cfg = self.read("config")
        dets = self.read("detector").detect(self.read("frame"))
        self.write("detections", dets)
        if len(dets) == 0:
            self.feedback_message = "nothing detected"
        else:
            order = dets.by_score()
            shown = ", ".join(f"{_class_name(cfg, int(dets.classes[i]))} {dets.scores[i]:.2f}" for i in order[:4])
            more = "" if len(dets) <= 4 else f", +{len(dets) - 4}"
            self.feedback_message = f"{len(dets)} detections: {shown}{more}"
        return Status.SUCCESS


class Lift(MgbtLeaf):
    """Lift every detection to its 3D points and 3D rotated box, judge it against the
    workspace and the towels seen, and add the objects no detection explains
    (:func:`~mgbt.grasping.perceive.perceive`)."""

    INPUT_PORTS = {"scene": _in("the planning scene"), "detections": _in("the detections"), "config": _in("the config")}
    OUTPUT_PORTS = {
        "objects": _out("the lifted objects, in detection order, then the unknown ones"),
        "segments": _out("the regions above the table, cloth marked (Segmentation)"),
    }
    TIMING = "lift"

    def step(self) -> Status:
        seen = perceive(self.read("scene"), self.read("detections"), self.read("config"))
        self.write("objects", seen.objects)
        self.write("segments", seen.segmentation)
        objects = seen.objects
        n_det = sum(1 for o in objects if o.role != "unknown")
        n_ok = sum(1 for o in objects if o.liftable and o.role != "unknown")
        n_ign = sum(1 for o in objects if not o.active)
        n_unk = len(objects) - n_det
        n_cloth = len(seen.segmentation.cloth)
        self.feedback_message = (
            f"{n_ok} of {n_det} detections lifted, {n_ign} ignored, {n_unk} unknown objects, "
            f"{n_cloth} towel region{'s' * (n_cloth != 1)}"
        )
        return Status.SUCCESS


# ----------------------------------------------------------------------------- conditions


class CoveredShapesPresent(MgbtLeaf):
    """SUCCESS when a covered shape (the paper's "specific objects") was detected."""

    NODE_KIND = "Condition"
    INPUT_PORTS = {"objects": _in("the lifted objects")}
    OUTPUT_PORTS: ClassVar[dict] = {}

    def step(self) -> Status:
        covered = [o.index for o in self.read("objects") if o.covered and o.active]
        if covered:
            self.feedback_message = f"covered shapes: detections {covered}"
            return Status.SUCCESS
        self.feedback_message = "no covered shapes"
        return Status.FAILURE


class NothingDetected(MgbtLeaf):
    """SUCCESS when the detector found nothing (only towels, or an empty table)."""

    NODE_KIND = "Condition"
    INPUT_PORTS = {"detections": _in("the detections")}
    OUTPUT_PORTS: ClassVar[dict] = {}

    def step(self) -> Status:
        n = len(self.read("detections"))
        self.feedback_message = "nothing detected" if n == 0 else f"{n} detections"
        return Status.SUCCESS if n == 0 else Status.FAILURE


class TowelSeen(MgbtLeaf):
    """SUCCESS when a towel is seen in the workspace (a cloth region,
    :mod:`mgbt.grasping.segments`): towels are seen, not assumed."""

    NODE_KIND = "Condition"
    INPUT_PORTS = {
        "scene": _in("the planning scene"),
        "segments": _in("the regions above the table (Lift)"),
        "objects": _in("the lifted objects"),
    }
    OUTPUT_PORTS = {**_FAILURES_OUT}

    def step(self) -> Status:
        cloth = self.read("segments").cloth
        if cloth:
            self.feedback_message = f"towel seen: {len(cloth)} cloth region{'s' * (len(cloth) != 1)}"
            return Status.SUCCESS
        client = self.blackboard_client
        others_failed = bool(client.exists("failures") and client.get("failures"))
        why = no_towel_reason(self.read("scene"), self.read("objects"), others_failed)
        if why is None:  # the branches that tried an object said why; that stays the reason
            self.feedback_message = reasons.NO_TOWEL
            return Status.FAILURE
        return self.give_up(why)


# ----------------------------------------------------------------------------- actions


class ExcludeCovered(MgbtLeaf):
    """C(sob) and C'(rob) (paper §IV-B): the regions of the covered shapes and of the
    grown rigid boxes, with the points they remove. A :class:`TowelGrasp` after it grasps
    only outside them."""

    INPUT_PORTS = {"scene": _in("the planning scene"), "objects": _in("the lifted objects"), "config": _in("the config")}
    OUTPUT_PORTS = {"exclusion": _out("the excluded regions (ExcludedRegion, ...)")}

    def step(self) -> Status:
        scene, objects, cfg = self.read("scene"), self.read("objects"), self.read("config")
        if not cfg.towel.exclusion:
            self.write("exclusion", ())
            self.feedback_message = "exclusion is off (towel.exclusion: false)"
            return Status.SUCCESS
        _removed, regions = excluded_mask(scene, exclusion_regions(scene, objects, cfg))
        self.write("exclusion", tuple(regions))
        n_cov = sum(1 for r in regions if r.kind == "covered")
        self.feedback_message = (
            f"C(sob): {n_cov} regions, C'(rob): {len(regions) - n_cov} regions, "
            f"{int(_removed.sum())} points removed"
        )
        return Status.SUCCESS


class TowelGrasp(MgbtLeaf):
    """Grasp the towel on its best wrinkle (paper §III-C, §IV-B). With an ``exclusion``
    on the blackboard (an :class:`ExcludeCovered` ran before it) the excluded regions are
    removed first; without, the whole cloud above the table is searched."""

    INPUT_PORTS = {
        "scene": _in("the planning scene"),
        "objects": _in("the lifted objects"),
        "config": _in("the config"),
        "exclusion": _in("the excluded regions (when ExcludeCovered ran)", required=False),
        "segments": _in("the regions above the table: the grasp lies on cloth (when Lift wrote them)", required=False),
    }
    OUTPUT_PORTS = {"towel": _out("the towel search"), "outcome": _out("the chosen action"), **_FAILURES_OUT}

    def step(self) -> Status:
        scene, objects, cfg = self.read("scene"), self.read("objects"), self.read("config")
        exclusion = self.read_optional("exclusion")
        exclude = exclusion is not None
        segments = self.read_optional("segments")
        allowed = segments.cloth_mask if segments is not None else None
        towel = towel_grasp(scene, objects, cfg, exclude=exclude, regions=exclusion, allowed=allowed)
        self.write("towel", towel)
        n_covered = sum(1 for o in objects if o.covered and o.active)
        reason = reasons.towel_reason(towel.reason, n_covered, exclude, sum(1 for o in objects if o.active), towel.grasp is not None)
        if towel.grasp is None:
            return self.give_up(reason)
        self.write("outcome", Outcome(action="grasp_towel", branch=self.branch, reason=reason, grasp=towel.grasp))
        self.feedback_message = reason
        return Status.SUCCESS


class _RigidSearch(MgbtLeaf, register=False):
    """One candidate x sample per tick: the steps of
    :func:`~mgbt.grasping.rigid.rigid_plan_steps` (the order, the skips and the reasons
    of :func:`~mgbt.grasping.rigid.rigid_search`), one :func:`rigid_attempt` a tick."""

    ROTATED: ClassVar[bool] = False
    RESULT: ClassVar[str] = "rigid"

    def initialise(self) -> None:
        self._steps: list[RigidStep] | None = None
        self._next = 0
        self._attempts: list[Attempt] = []
        self._n_cands = 0

    def _fill(self) -> None:
        # read once per search: the inputs do not change while it runs
        self._cfg = self.read("config")
        self._scene = self.read("scene")
        self._steps = rigid_plan_steps(self.read("objects"), self._cfg, self.ROTATED)
        self._n_cands = count_candidates(self._steps)

    def step(self) -> Status:
        if self._steps is None:
            self._fill()
        assert self._steps is not None
        if self._next >= len(self._steps):
            return self._exhausted()
        st = self._steps[self._next]
        self._next += 1
        cfg = self._cfg
        att = rigid_attempt(self._scene, st.obj, st.sample, self.ROTATED, cfg, st.held)
        self._attempts.append(att)
        label = f"{_class_name(cfg, st.obj.class_id)} #{st.target} sample {st.sample}"
        if att.feasible:
            result = rigid_result(self._attempts, self.ROTATED, self._n_cands)
            self.write(self.RESULT, result)
            self.write(
                "outcome",
                Outcome(
                    action="grasp_rigid",
                    branch=self.branch,
                    reason=self.reason(result.reason),
                    grasp=att.grasp,
                    target=st.target,
                ),
            )
            clamped = " (clamped to the limit)" if att.clamped else ""
            self.feedback_message = (
                f"{label}: free (N(L)={att.n_left}, N(R)={att.n_right}), opening {att.opening:.3f} m{clamped}"
            )
            return Status.SUCCESS
        self.write(self.RESULT, rigid_result(self._attempts, self.ROTATED, self._n_cands, finished=False))
        self.feedback_message = f"{label}: {att.reason}"
        if self._next < len(self._steps):
            return Status.RUNNING
        return self._exhausted(last=f"{label}: {att.reason}")

    def reason(self, search_reason: str) -> str:
        """The grasp's reason, with what failed before this search."""
        if not self.ROTATED:
            return search_reason
        return reasons.rotated_reason(search_reason, self.read_optional("rigid") is not None)

    def _exhausted(self, last: str = "") -> Status:
        result = rigid_result(self._attempts, self.ROTATED, self._n_cands)
        self.write(self.RESULT, result)
        self.give_up(result.reason)
        if last:
            self.feedback_message = f"{last}; {result.reason}"
        return Status.FAILURE


class RigidCandidate(_RigidSearch):
    """Rigid candidates by score, three samples each along the main axis (paper §III-C).

    RUNNING while trying (one candidate x sample per tick), SUCCESS with a collision-free
    grasp within the opening limit, FAILURE when every candidate was tried.
    """

    INPUT_PORTS = {"scene": _in("the planning scene"), "objects": _in("the lifted objects"), "config": _in("the config")}
    OUTPUT_PORTS = {"rigid": _out("the rigid search so far"), "outcome": _out("the chosen action"), **_FAILURES_OUT}
    ROTATED = False
    RESULT = "rigid"


class RotatedGrasp(_RigidSearch):
    """The rotate-90 fallback (paper §IV-C, first solution): closing along the main axis,
    opening 1.2 h_r, opening-limit and collision tests; one attempt per tick."""

    INPUT_PORTS = {
        "scene": _in("the planning scene"),
        "objects": _in("the lifted objects"),
        "config": _in("the config"),
        "rigid": _in("the plain rigid search, when it ran before", required=False),
    }
    OUTPUT_PORTS = {"rotated": _out("the rotated search so far"), "outcome": _out("the chosen action"), **_FAILURES_OUT}
    ROTATED = True
    RESULT = "rotated"


class Push(MgbtLeaf):
    """Push the best-scored object (paper §IV-C, second solution); FAILURE when nothing
    could be lifted or (``push.placement: executable``) no push direction is free, with
    :func:`~mgbt.grasping.push.push_search`'s reason."""

    INPUT_PORTS = {
        "scene": _in("the planning scene"),
        "objects": _in("the lifted objects"),
        "config": _in("the config"),
        "rigid": _in("the plain rigid search, when it ran before", required=False),
        "rotated": _in("the rotated search, when it ran before", required=False),
    }
    OUTPUT_PORTS = {"outcome": _out("the chosen action"), **_FAILURES_OUT}

    def step(self) -> Status:
        pushed = push_search(self.read("scene"), self.read("objects"), self.read("config"))
        push = pushed.push
        if push is None:
            return self.give_up(pushed.reason)
        reason = reasons.push_reason(
            pushed.reason, self.read_optional("rigid") is not None, self.read_optional("rotated") is not None
        )
        self.write("outcome", Outcome(action="push", branch=self.branch, reason=reason, push=push, target=push.target))
        self.feedback_message = reason
        return Status.SUCCESS


class NoAction(MgbtLeaf):
    """Decide ``none``. The reason: the ``reason`` parameter if given, else why the
    branch that gave up last gave up (``failures``)."""

    INPUT_PORTS = {"failures": _in("why the branches that ran gave up", required=False)}
    OUTPUT_PORTS = {"outcome": _out("the chosen action")}
    PARAMS = {"reason": Param(str, None, "the reason to give (default: why the branches gave up)")}

    def step(self) -> Status:
        reason = self.params["reason"] or none_reason(self.read_optional("failures") or ())
        self.write("outcome", Outcome(action="none", branch=self.branch, reason=reason))
        self.feedback_message = reason
        return Status.SUCCESS


def none_reason(failures: tuple) -> str:
    """The reason of a ``none`` plan: why the branch that gave up last gave up."""
    if not failures:
        return "no branch of the tree applies to this frame"
    return str(failures[-1][1])


class EmitPlan(MgbtLeaf):
    """Gather the outcome and everything the searches recorded into one record
    (``result``), from which the runner writes the plan."""

    INPUT_PORTS = {
        "outcome": _in("the chosen action", required=False),
        "objects": _in("the lifted objects", required=False),
        "rigid": _in("the rigid search", required=False),
        "rotated": _in("the rotated search", required=False),
        "towel": _in("the towel search", required=False),
        "failures": _in("why the branches that ran gave up", required=False),
    }
    OUTPUT_PORTS = {"result": _out("the complete Outcome of the frame")}

    def step(self) -> Status:
        outcome = self.read_optional("outcome")
        if outcome is None:
            outcome = Outcome(action="none", branch=self.branch, reason=none_reason(self.read_optional("failures") or ()))
        result = complete_outcome(
            outcome,
            objects=self.read_optional("objects"),
            rigid=self.read_optional("rigid"),
            rotated=self.read_optional("rotated"),
            towel=self.read_optional("towel"),
        )
        self.write("result", result)
        self.feedback_message = f"{result.action} ({result.branch}): {result.reason}"
        return Status.SUCCESS


def complete_outcome(outcome: Outcome, objects=None, rigid=None, rotated=None, towel=None) -> Outcome:
    """The outcome with the objects and every search that ran attached."""
    return replace(
        outcome,
        objects=tuple(objects or ()),
        rigid=rigid if rigid is not None else outcome.rigid,
        rotated=rotated if rotated is not None else outcome.rotated,
        towel=towel if towel is not None else outcome.towel,
    )


#: The leaves a tree file may use (py_trees' composites and decorators are added by the
#: loader from its own whitelist).
REGISTRY: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        BuildScene,
        Detect,
        Lift,
        CoveredShapesPresent,
        NothingDetected,
        TowelSeen,
        ExcludeCovered,
        TowelGrasp,
        RigidCandidate,
        RotatedGrasp,
        Push,
        NoAction,
        EmitPlan,
    )
}
