"""``mgbt bench``: plan held-out synthetic scenes, judge every plan, and measure the paper's claims.

For each scene (generated in memory by seed, or read from ``--data``) the normal pipeline
plans it (:class:`mgbt.executive.runner.Planner`), the judge (:mod:`mgbt.sim.judge`) decides
the outcome on the scene's ground truth, and then every ablation plans and is judged on
**the same scene in the same run**. Scenes are generated one at a time and dropped after
all variants have planned them, so memory stays flat for any N.

Held-out scenes: frame ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])``,
as ``mgbt synth`` draws its data sets; the detector is trained on other seeds, so the default
seed (9000) gives scenes no detector has seen.

The ablations (:data:`ABLATIONS`), each a change of config, tree or detector:

==================== ==================================================================
``axis_aligned``      detections replaced by their upright enclosing boxes (paper Fig. 2)
``no_exclusion``      ``towel.exclusion=false``: towel grasps ignore the covered shapes
``no_collision_test`` ``rigid.collision_test=false``: the first sample is always taken
``no_rotate90``       the tree without its ``rigid_rotated`` branch (first solution)
``no_push``           the tree without its ``push`` branch (second solution)
``fixed_opening``     ``rigid.fixed_opening_m`` = ``gripper.max_opening_m`` instead of 1.5 w_r
``learned_detector``  the learned rotated-box detector (``detector.kind=yolo``)
``rgb_input``         the learned detector on RGB instead of Green-Blue-Depth
``paper_angles``      the learned detector with the paper's fixed anchor angles (eq. 1)
==================== ==================================================================

A row that cannot run (no weights for the learned detector, a tree without the branch)
reports ``{"unavailable": "<reason>"}`` instead of figures.

Latency per frame, from the plan's ``timing_ms``: ``detect`` (the detector), ``plan``
(everything else: table fit, lifting, the tree and the geometry = ``total - detect``) and
``total`` (the whole run, as the runner measured it, at least the wall time of
``Planner.run``).
"""

from __future__ import annotations

import json
import math
import platform
import os
import tempfile
import time
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from mgbt.atomic import atomic_write, check_out_dir
from mgbt.errors import MgbtError

__all__ = [
    "ABLATIONS",
    "CLAIMS",
    "BenchOptions",
    "Variant",
    "make_variants",
    "generate_scenes",
    "read_scenes",
    "run_bench",
    "summarise",
    "render_markdown",
    "render_rich",
    "write_outputs",
]

SCHEMA = "mgbt.bench/v1"
JUDGES = ("geometry", "physics", "both")
ABLATIONS: tuple[str, ...] = (
    "axis_aligned",
    "no_exclusion",
    "no_collision_test",
    "no_rotate90",
    "no_push",
    "fixed_opening",
    "learned_detector",
    "rgb_input",
    "paper_angles",
)
KIND_ORDER = ("clear_rigid", "crowded_rigid", "covered", "towel_only", "empty")

#: What the paper claims each ablated part buys, and the figures that show it when the claim
#: holds: (claim, [(metric, the direction it moves in the ablated row), ...]); the first
#: metric is the headline one (``effect.shown``), the others are reported beside it.
CLAIMS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "axis_aligned": (
        "rotated boxes locate rotated objects; upright boxes cover neighbours and shrink the free region (Fig. 2)",
        [("success_rate", "down"), ("failures.too_narrow+collision+multi_object", "up"), ("exclusion.excluded_points_p50", "up")],
    ),
    "no_exclusion": (
        "excluding C(sob) and C'(rob) keeps towel grasps off covered objects (§IV-B)",
        [("failures.hit_covered", "up"), ("success_rate", "down")],
    ),
    "no_collision_test": (
        "the finger-box collision test avoids collisions (§III-C)",
        [("failures.collision+multi_object", "up"), ("success_rate", "down")],
    ),
    "no_rotate90": (
        "the rotate-90 fallback grasps what the plain search cannot (§IV-C)",
        [("success_rate", "down"), ("push_rate", "up")],
    ),
    "no_push": ("pushing resolves tables where no grasp is free (§IV-C)", [("success_rate", "down")]),
    "fixed_opening": (
        "an opening of 1.5 w_r avoids grasping several objects at once (§I, §IV-C)",
        [("failures.multi_object", "up"), ("failures.collision+multi_object", "up"), ("success_rate", "down")],
    ),
    "learned_detector": ("the learned detector comes close to ground-truth boxes", [("success_rate", "down")]),
    "rgb_input": (
        "Green-Blue-Depth input beats RGB, above all on white-on-white tables (§IV-A)",
        [("success_rate", "down"), ("hard_case.success_rate", "down")],
    ),
    "paper_angles": ("regressed angles vs the paper's fixed anchor angles (eq. 1)", [("success_rate", "down")]),
}
#: What the geometric judge's failure names become when the plans are executed in physics.
PHYSICS_METRICS = {
    "failures.hit_covered": "failures.dragged_object",
    "failures.too_narrow+collision+multi_object": "failures.collision+multi_object+miss",
}


# ----------------------------------------------------------------------------- variants


@dataclass
class Variant:
    """One configuration of the pipeline that the bench runs on every scene."""

    name: str
    overrides: list[str] = field(default_factory=list)  # extra --set key=value
    remove_branches: tuple[str, ...] = ()  # names of tree branches to cut out
    axis_aligned: bool = False  # replace the detections by upright boxes
    description: str = ""
    unavailable: str | None = None
    same_as: str | None = None  # this row is that variant (learned_detector when the main run is yolo)
    planner: Any = None
    cfg: Any = None


def _tree_without(tree_path: Path, branches: Sequence[str], out_dir: Path) -> Path:
    """A copy of the tree file with every node named one of ``branches`` removed.

    Raises:
        MgbtError: the tree has no node of that name.
    """
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    doc = ET.parse(tree_path, parser=parser)
    removed = []
    for parent in doc.getroot().iter():
        for child in list(parent):
            if child.get("name") in branches:
                parent.remove(child)
                removed.append(child.get("name"))
    missing = [b for b in branches if b not in removed]
    if missing:
        raise MgbtError(f"{tree_path}: the tree has no branch named {missing[0]!r}")
    out = out_dir / f"{tree_path.stem}.without_{'_'.join(branches)}{tree_path.suffix}"
    doc.write(out, encoding="UTF-8", xml_declaration=True)
    return out


class AxisAlignedDetector:
    """Wraps a detector: every rotated box becomes its upright enclosing box."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = f"{getattr(inner, 'name', type(inner).__name__)}+axis_aligned"

    def detect(self, frame: Any) -> Any:
        from mgbt.geometry.rbox import axis_aligned
        from mgbt.perception.detections import Detections

        d = self.inner.detect(frame)
        if len(d) == 0:
            return d
        return Detections(axis_aligned(d.rboxes), d.classes, d.scores)


#: What a learned-detector row's weights must have been trained with.
_WEIGHTS_NEED: dict[str, tuple[str, str]] = {"rgb_input": ("input", "rgb"), "paper_angles": ("angle mode", "paper")}


def _check_weights(name: str, detector: Any) -> None:
    """A row that measures an input or angle mode needs weights trained that way (a
    ``--set detector.weights=...`` file applies to every learned row)."""
    if name not in _WEIGHTS_NEED:
        return
    meta = getattr(detector, "meta", None) or {}
    what, want = _WEIGHTS_NEED[name]
    have = meta.get("input") if what == "input" else (meta.get("anchors") or {}).get("mode")
    if have != want:
        src = getattr(detector, "source", "") or "the weights"
        raise MgbtError(f"detector: {src}: trained with {what} {have!r}, this row needs {want!r}")


def make_variants(
    names: Sequence[str],
    base_cfg: Any,
    config_path: Path | None,
    overrides: Sequence[str],
    tree: str | None,
    tmp_dir: Path,
) -> list[Variant]:
    """The main variant (``main``) and the named ablations, each with its planner built.

    A variant that cannot be built gets ``unavailable`` set to the reason (one line).
    """
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner
    from mgbt.perception.factory import make_detector

    main_kind = base_cfg.detector.kind
    max_open = base_cfg.gripper.max_opening_m
    specs: dict[str, Variant] = {
        "main": Variant("main", description=f"the full pipeline, detector {main_kind}"),
        "axis_aligned": Variant("axis_aligned", axis_aligned=True, description="detections replaced by upright boxes"),
        "no_exclusion": Variant("no_exclusion", ["towel.exclusion=false"], description="towel.exclusion=false"),
        "no_collision_test": Variant(
            "no_collision_test", ["rigid.collision_test=false"], description="rigid.collision_test=false"
        ),
        "no_rotate90": Variant("no_rotate90", remove_branches=("rigid_rotated",), description="tree without rigid_rotated"),
        "no_push": Variant("no_push", remove_branches=("push",), description="tree without push"),
        "fixed_opening": Variant(
            "fixed_opening", [f"rigid.fixed_opening_m={max_open}"], description=f"rigid.fixed_opening_m={max_open}"
        ),
        "learned_detector": Variant("learned_detector", ["detector.kind=yolo"], description="detector.kind=yolo"),
        "rgb_input": Variant(
            "rgb_input", ["detector.kind=yolo", "detector.input=rgb"], description="yolo on RGB input"
        ),
        "paper_angles": Variant(
            "paper_angles", ["detector.kind=yolo", "detector.angle_mode=paper"], description="yolo, angle_mode=paper"
        ),
    }
    out = []
    for name in ["main", *names]:
        if name not in specs:
            raise MgbtError(f"--ablations: unknown ablation {name!r}; expected some of {', '.join(ABLATIONS)}")
        v = specs[name]
        if name == "learned_detector" and main_kind == "yolo":
            v.same_as = "main"
            v.description = "the main run (--detector yolo)"
            out.append(v)
            continue
        try:
            v.cfg = load_config(config_path, [*overrides, *v.overrides])
            tree_path = resolve_tree_path(v.cfg, config_path, tree)
            if v.remove_branches:
                tree_path = _tree_without(Path(tree_path), v.remove_branches, tmp_dir)
            try:
                detector = make_detector(v.cfg)
            except MgbtError as exc:
                raise MgbtError(f"detector: {exc}") from None
            except Exception as exc:  # a broken weights file must not stop the other rows
                raise MgbtError(f"detector: {type(exc).__name__}: {exc}") from None
            _check_weights(name, detector)
            if v.axis_aligned:
                detector = AxisAlignedDetector(detector)
            v.planner = Planner(v.cfg, tree_path, detector=detector)
        except MgbtError as exc:
            if name == "main":
                raise
            v.unavailable = " ".join(str(exc).split())
        out.append(v)
    return out


# ----------------------------------------------------------------------------- scenes


@dataclass
class Scene:
    """One benchmark scene: a frame with its ground truth."""

    name: str
    kind: str
    hard_case: bool
    frame: Any


def _class_names(cfg: Any) -> tuple[str, ...]:
    return tuple(cfg.class_names)


def synth_options(seed: int, cfg: Any, kinds: Sequence[str] | None = None, noise: bool = True) -> Any:
    """What ``mgbt synth`` would draw scenes of ``seed`` with (no files written)."""
    from mgbt.sim.dataset import SynthOptions, restricted_params
    from mgbt.sim.scene import KINDS, SceneParams

    params = SceneParams()
    if kinds:
        params = restricted_params(params, kinds)
    return SynthOptions(
        out="",
        seed=int(seed),
        params=params,
        kinds=tuple(kinds) if kinds else KINDS,
        val_fraction=0.0,
        noise=noise,
        class_names=_class_names(cfg),
        covered_visible_fraction=float(cfg.sim.covered_visible_fraction),
        depth_range_m=float(cfg.detector.depth_range_m),
        write_frames=False,
    )


def generate_scenes(n: int, seed: int, cfg: Any, kinds: Sequence[str] | None = None, noise: bool = True) -> Iterator[Scene]:
    """Scenes ``0 .. n-1`` of ``seed``, drawn and rendered in memory as ``mgbt synth`` would."""
    from mgbt.frame import validate_arrays
    from mgbt.sim.dataset import make_frame

    opts = synth_options(seed, cfg, kinds, noise)
    for i in range(int(n)):
        sf = make_frame(i, opts)
        name = f"seed{seed}_{i:06d}.npz"
        frame = validate_arrays(sf.frame_arrays(), source=name)
        yield Scene(name, str(sf.scene.kind), bool(sf.scene.hard_case), frame)


def read_scenes(data: Path, n: int | None = None, kinds: Sequence[str] | None = None) -> Iterator[Scene]:
    """Frames (``*.npz``, searched recursively, sorted) that carry a ``scene`` JSON."""
    from mgbt.frame import load_frame

    data = Path(data)
    if data.is_file():
        paths = [data]
    elif data.is_dir():
        paths = sorted(p for p in data.rglob("*.npz") if not p.name.startswith("."))
    else:
        raise MgbtError(f"{data}: no such file or folder")
    if not paths:
        raise MgbtError(f"{data}: holds no .npz frames")
    count = 0
    for p in paths:
        if n is not None and count >= n:
            return
        frame = load_frame(p)
        if frame.scene is None:
            raise MgbtError(f"{p}: scene: missing; the benchmark judges plans on a frame's ground truth")
        kind = str(frame.scene.get("kind", "unknown"))
        if kinds and kind not in kinds:
            continue
        count += 1
        yield Scene(p.name, kind, bool(frame.scene.get("hard_case", False)), frame)


# ----------------------------------------------------------------------------- running


@dataclass
class Record:
    """One variant's plan of one scene, judged."""

    scene: str
    kind: str
    hard_case: bool
    action: str
    branch: str
    success: bool
    failure: str | None
    failures: list[str]
    detail: dict
    timing_ms: dict
    excluded_points: int | None = None  # points the towel branch removed (None: it did not run)
    physics: dict | None = None  # the plan executed in MuJoCo (--judge physics | both)

    def to_dict(self) -> dict:
        return asdict(self)

    def judged(self, physics: bool) -> "Record":
        """This record with the physics verdict as its success and failure (a ``none``
        plan runs nothing: the geometric verdict stands)."""
        if not physics or self.physics is None:
            return self
        p = self.physics
        return replace(self, success=bool(p["success"]), failure=p["failure"], failures=list(p["failures"]))


def _judge_models(cfg: Any):
    """The referee: the gripper's physical limits from ``cfg.gripper``, and the judge's own
    fixed grasp family and margins (never the planner's ``rigid.*`` / ``towel.*`` tuning)."""
    from mgbt.sim.judge import GraspFamily, GripperModel, JudgeMargins

    return GripperModel.from_config(cfg), GraspFamily(), JudgeMargins()


def _physics_verdict(plan: dict, settled: Any, gripper: Any, geometric: Any) -> dict:
    """Execute ``plan`` in a world built from the scene's settled state."""
    from mgbt.sim.physics.execute import execute_plan
    from mgbt.sim.physics.world import World

    if plan.get("action") == "none":  # nothing to execute: whether none was right is the judge's call
        return {"success": bool(geometric.success), "failure": geometric.failure, "failures": list(geometric.failures),
                "detail": {"executed": False}, "wall_s": 0.0}
    out = execute_plan(World(settled.copy(), gripper), plan)
    d = out.to_dict()
    return {"success": d["success"], "failure": d["failure"], "failures": d["failures"], "detail": d["detail"],
            "target": d["target"], "wall_s": d["wall_s"]}


def _run_one(variant: Variant, scene: Scene, gt: Any, models: tuple, settled: Any = None, gripper: Any = None) -> Record:
    from mgbt.sim.judge import judge_plan

    t0 = time.perf_counter()
    try:
        result = variant.planner.run(scene.frame)
    except Exception as exc:  # a crash is a result of the bench, not the end of it
        wall = (time.perf_counter() - t0) * 1e3
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
        return Record(scene.name, scene.kind, scene.hard_case, "error", "", False, "error", ["error"], {"error": msg}, {"total": wall})
    wall = (time.perf_counter() - t0) * 1e3
    plan = result.plan.to_dict()
    t = dict(plan.get("timing_ms") or {})
    total = max(float(t.get("total", 0.0)), wall)
    detect = float(t.get("detect", 0.0))
    timing = {
        "detect": detect,
        "plan": max(total - detect, 0.0),
        "total": total,
        "scene": float(t.get("scene", 0.0)),
        "lift": float(t.get("lift", 0.0)),
        "tree": float(t.get("plan", 0.0)),
    }
    outcome = judge_plan(plan, gt, *models)
    physics = _physics_verdict(plan, settled, gripper, outcome) if settled is not None else None
    excluded = plan.get("excluded")
    n_excl = None
    if isinstance(excluded, dict) and excluded.get("regions"):  # the covered-towel branch excluded something
        n_excl = int(excluded.get("n_points", 0))
    return Record(
        scene.name,
        scene.kind,
        scene.hard_case,
        str(plan.get("action")),
        str(plan.get("branch", "")),
        bool(outcome.success),
        outcome.failure,
        list(outcome.failures),
        outcome.detail,
        timing,
        n_excl,
        physics,
    )


def _percentiles(values: Sequence[float]) -> dict:
    if not values:
        return {"p50": None, "p90": None}
    a = np.asarray(values, dtype=np.float64)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p90": round(float(np.percentile(a, 90)), 3)}


def failure_names(physics: bool) -> tuple[str, ...]:
    """Every failure a judge can name (physics: the simulator's, and the judge's rules for ``none``)."""
    from mgbt.sim.judge import FAILURE_NAMES, NONE_FAILURES

    if not physics:
        return FAILURE_NAMES
    from mgbt.sim.physics.execute import PUSH_OUTCOMES, RIGID_OUTCOMES, SIM_FAILURES, TOWEL_OUTCOMES

    return RIGID_OUTCOMES + TOWEL_OUTCOMES + PUSH_OUTCOMES + NONE_FAILURES + ("bad_plan",) + SIM_FAILURES


def summarise(records: Sequence[Record], names: Sequence[str] | None = None) -> dict:
    """The figures of one variant: success overall and per kind, failures by name, push rate, latency."""
    FAILURE_NAMES = failure_names(False) if names is None else tuple(names)

    n = len(records)
    ok = sum(r.success for r in records)
    per_kind: dict[str, dict] = {}
    kinds = [k for k in KIND_ORDER if any(r.kind == k for r in records)]
    kinds += sorted({r.kind for r in records} - set(kinds))
    for k in kinds:
        rs = [r for r in records if r.kind == k]
        per_kind[k] = {"scenes": len(rs), "success_rate": round(sum(r.success for r in rs) / len(rs), 4)}
    hard = [r for r in records if r.hard_case]
    failures = {name: 0 for name in FAILURE_NAMES}
    failures["error"] = 0
    failures.update(Counter(r.failure for r in records if r.failure))
    actions = Counter(r.action for r in records)
    excl = [r.excluded_points for r in records if r.excluded_points is not None]
    return {
        "scenes": n,
        "success_rate": round(ok / n, 4) if n else None,
        "successes": ok,
        "per_kind": per_kind,
        "hard_case": {"scenes": len(hard), "success_rate": round(sum(r.success for r in hard) / len(hard), 4) if hard else None},
        "failures": failures,
        "push_rate": round(actions.get("push", 0) / n, 4) if n else None,
        "actions": dict(sorted(actions.items())),
        "exclusion": {
            "scenes": len(excl),
            "excluded_points_p50": round(float(np.median(excl)), 1) if excl else None,
        },
        "latency_ms": {
            key: _percentiles([r.timing_ms[key] for r in records if key in r.timing_ms])
            for key in ("detect", "plan", "total", "scene", "lift", "tree")
        },
    }


def _metric(summary: dict, metric: str) -> float | None:
    """A figure of a summary by name: ``success_rate``, ``failures.a+b``, ``hard_case.success_rate``."""
    if metric.startswith("failures."):
        return float(sum(summary["failures"].get(k, 0) for k in metric[len("failures."):].split("+")))
    node: Any = summary
    for part in metric.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return None if node is None else float(node)


def _verdict(a: float | None, b: float | None, direction: str) -> str:
    if a is None or b is None:
        return "not measured"
    if a == b:
        return "no difference"
    return "shown" if (b < a if direction == "down" else b > a) else "opposite"


def _effect(name: str, main: dict, row: dict, physics: bool = False) -> dict:
    claim, metrics = CLAIMS[name]
    if physics:
        metrics = [(PHYSICS_METRICS.get(m, m), d) for m, d in metrics]
    checks = []
    for metric, direction in metrics:
        a, b = _metric(main, metric), _metric(row, metric)
        checks.append({"metric": metric, "main": a, "ablation": b, "expected": direction, "verdict": _verdict(a, b, direction)})
    head = checks[0]
    return {**head, "claim": claim, "shown": head["verdict"] == "shown", "checks": checks}


@dataclass
class BenchOptions:
    scenes: int = 200
    seed: int = 9000
    detector: str | None = None
    ablations: Sequence[str] = ABLATIONS
    kinds: Sequence[str] | None = None
    data: Path | None = None
    config: Path | None = None
    overrides: Sequence[str] = ()
    tree: str | None = None
    noise: bool = True
    judge: str = "geometry"  # geometry | physics | both
    warmup: bool = True  # plan the first scene once with every variant, untimed, before measuring
    out: Path | None = None  # where write_outputs will write: checked before any work starts


def run_bench(opts: BenchOptions, progress: Callable[[int, int, str], None] | None = None) -> dict:
    """Run the benchmark; returns the report dict (what ``--json`` prints).

    Args:
        opts: what to run.
        progress: called after every scene with ``(done, total, scene name)``.
    """
    from mgbt.config import load_config, with_detector
    from mgbt.sim.judge import GroundTruth, JudgeMargins, SceneFormatError

    if opts.out is not None:
        check_out_dir(opts.out)
    overrides = with_detector(opts.overrides, opts.detector)
    cfg = load_config(opts.config, overrides)
    if opts.judge not in JUDGES:
        raise MgbtError(f"--judge: {opts.judge!r}; expected one of {', '.join(JUDGES)}")
    physics = opts.judge in ("physics", "both")
    gripper = None
    if physics:
        from mgbt.sim.physics.world import GripperSpec, World, state_from_scene

        gripper = GripperSpec.from_config(cfg)
    models = _judge_models(cfg)
    records: dict[str, list[Record]] = {}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mgbt-bench-") as tmp:
        variants = make_variants(list(opts.ablations), cfg, opts.config, overrides, opts.tree, Path(tmp))
        live = [v for v in variants if v.unavailable is None and v.same_as is None]
        for v in live:
            records[v.name] = []
        if opts.data is not None:
            scenes: Iterable[Scene] = read_scenes(opts.data, opts.scenes, opts.kinds)
        else:
            scenes = generate_scenes(opts.scenes, opts.seed, cfg, opts.kinds, opts.noise)
        done = 0
        gen_ms: list[float] = []
        t_gen = time.perf_counter()
        for scene in scenes:
            gen_ms.append((time.perf_counter() - t_gen) * 1e3)
            if scene.frame.scene is None:
                raise MgbtError(f"{scene.frame.path}: scene: missing; the benchmark needs ground truth")
            settled = None
            if physics:  # the towels settle once per scene; every variant's plan runs from there
                world = World(state_from_scene(scene.frame.scene, source=scene.name), gripper)
                world.settle()
                settled = world.snapshot()
            try:
                gt = GroundTruth.from_scene(scene.frame.scene)
            except SceneFormatError as exc:  # names the key and the object
                raise MgbtError(f"{scene.frame.path}: scene: {exc}") from None
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise MgbtError(f"{scene.frame.path}: scene: cannot be read ({type(exc).__name__}: {exc})") from None
            if done == 0 and opts.warmup:  # first calls pay for imports and caches: not timed
                for v in live:
                    _run_one(v, scene, gt, models)
            for v in live:
                records[v.name].append(_run_one(v, scene, gt, models, settled, gripper))
            done += 1
            if progress is not None:
                progress(done, opts.scenes, scene.name)
            t_gen = time.perf_counter()
    primary = opts.judge == "physics"
    main, ablations = _summaries(variants, records, primary)
    report = {
        "schema": SCHEMA,
        "command": _command_line(opts),
        "source": str(opts.data) if opts.data is not None else f"generated, seed {opts.seed}",
        "seed": opts.seed if opts.data is None else None,
        "detector": cfg.detector.kind,
        "kinds": list(opts.kinds) if opts.kinds else None,
        **main,
        "ablations": ablations,
        "judge": {"margins": asdict(JudgeMargins()), "gripper": asdict(models[0]), "family": asdict(models[1])},
        "judged_by": opts.judge,
        "machine": _machine(),
        "seconds": round(time.perf_counter() - t_start, 1),
        "scene_generation_ms": _percentiles(gen_ms),
        "records": {name: [r.to_dict() for r in rs] for name, rs in records.items()},
    }
    if opts.judge == "both":
        pmain, pabl = _summaries(variants, records, True)
        report["physics"] = {**pmain, "ablations": pabl}
    if physics:
        report["agreement"] = agreement(records)
    return report


def _summaries(variants: Sequence[Variant], records: dict[str, list[Record]], physics: bool) -> tuple[dict, dict]:
    """The main figures and each ablation's, by one judge."""
    names = failure_names(physics)
    main = summarise([r.judged(physics) for r in records["main"]], names)
    ablations: dict[str, dict] = {}
    for v in variants:
        if v.name == "main":
            continue
        if v.unavailable is not None:
            ablations[v.name] = {"unavailable": v.unavailable, "description": v.description}
            continue
        row = summarise([r.judged(physics) for r in records[v.same_as or v.name]], names)
        if v.same_as is not None:
            row["same_as"] = v.same_as
        row["description"] = v.description
        row["delta_success"] = (
            round(row["success_rate"] - main["success_rate"], 4) if main["success_rate"] is not None else None
        )
        row["effect"] = _effect(v.name, main, row, physics)
        ablations[v.name] = row
    return main, ablations


def agreement(records: dict[str, list[Record]]) -> dict:
    """How often the geometric judge and physics agree, per variant, and the main run's disagreements."""
    per: dict[str, dict] = {}
    for name, rs in records.items():
        judged = [r for r in rs if r.physics is not None]
        same = sum(r.success == bool(r.physics["success"]) for r in judged)
        per[name] = {"plans": len(judged), "agree": same, "rate": round(same / len(judged), 4) if judged else None}
    dis = [
        {"scene": r.scene, "kind": r.kind, "action": r.action, "geometry": r.failure or "success",
         "physics": r.physics["failure"] or "success"}
        for r in records.get("main", []) if r.physics is not None and r.success != bool(r.physics["success"])
    ]
    return {**per.get("main", {}), "per_variant": per, "disagreements": dis}


def _command_line(opts: BenchOptions) -> str:
    parts = ["mgbt bench", f"--scenes {opts.scenes}"]
    if opts.data is not None:
        parts.append(f"--data {opts.data}")
    else:
        parts.append(f"--seed {opts.seed}")
    if opts.detector:
        parts.append(f"--detector {opts.detector}")
    if opts.kinds:
        parts.append(f"--kinds {','.join(opts.kinds)}")
    if tuple(opts.ablations) != ABLATIONS:
        parts.append(f"--ablations {','.join(opts.ablations) or 'none'}")
    for o in opts.overrides:
        parts.append(f"--set {o}")
    if opts.judge != "geometry":
        parts.append(f"--judge {opts.judge}")
    return " ".join(parts)


def _machine() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }


# ----------------------------------------------------------------------------- output


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:g}"


def _check_text(c: dict) -> str:
    return f"{c['metric']}: {_num(c['main'])} → {_num(c['ablation'])} ({c['verdict']})"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100.0 * x:.1f}%"


def _top_failures(summary: dict, k: int = 4) -> str:
    items = [(n, c) for n, c in summary["failures"].items() if c]
    items.sort(key=lambda t: (-t[1], t[0]))
    return ", ".join(f"{n} {c}" for n, c in items[:k]) or "—"


def _kinds_of(report: dict) -> list[str]:
    return list(report["per_kind"].keys())


def render_markdown(report: dict) -> str:
    """The report as Markdown: the summary table, ablations, failures, latency; with
    ``--judge both`` the physics table after it, and how the judges agree."""
    text = _render_markdown(report)
    if "physics" in report:
        text += "\n## Executed in physics (MuJoCo), the same plans\n\n" + "\n".join(
            _render_markdown({**report, **report["physics"]}).splitlines()[4:6 + 1 + len(report["ablations"])]
        ) + "\n"
    if "agreement" in report:
        a = report["agreement"]
        text += f"\n## Geometric judge vs physics\n\nThe main run: {a['agree']} of {a['plans']} plans judged alike ({_pct(a['rate'])}).\n\n"
        if a["disagreements"]:
            text += "| scene | kind | action | geometry | physics |\n|---|---|---|---|---|\n"
            text += "".join(f"| {d['scene']} | {d['kind']} | {d['action']} | {d['geometry']} | {d['physics']} |\n" for d in a["disagreements"])
    return text


def _render_markdown(report: dict) -> str:
    kinds = _kinds_of(report)
    lines = [
        "# mgbt bench",
        "",
        f"`{report['command']}` — {report['scenes']} scenes ({report['source']}), detector `{report['detector']}`, "
        f"{report['machine']['cpus']} CPUs, {report['seconds']} s.",
        "",
        "| variant | success | " + " | ".join(kinds) + " | hard case | push rate | failures | effect |",
        "|---|---|" + "---|" * len(kinds) + "---|---|---|---|",
    ]

    def row(name: str, s: dict) -> str:
        if "unavailable" in s:
            return f"| {name} | unavailable: {s['unavailable']} |" + " |" * (len(kinds) + 4)
        per = " | ".join(_pct(s["per_kind"].get(k, {}).get("success_rate")) for k in kinds)
        delta = "" if "delta_success" not in s else f" ({100 * s['delta_success']:+.1f})"
        eff = s.get("effect")
        eff_txt = "" if eff is None else _check_text(eff)
        return (
            f"| {name} | {_pct(s['success_rate'])}{delta} | {per} | {_pct(s['hard_case']['success_rate'])} | "
            f"{_pct(s['push_rate'])} | {_top_failures(s)} | {eff_txt} |"
        )

    lines.append(row("**main**", report))
    for name, s in report["ablations"].items():
        lines.append(row(name, s))
    lines += ["", "## Failures of the main run", "", "| failure | count |", "|---|---|"]
    lines += [f"| {n} | {c} |" for n, c in report["failures"].items()]
    lines += ["", "## Latency of the main run (ms per frame)", "", "| stage | p50 | p90 |", "|---|---|---|"]
    names = {"detect": "detect", "plan": "plan (all but the detector)", "total": "total", "scene": "  table + cloud", "lift": "  lift", "tree": "  tree + geometry"}
    for key, label in names.items():
        p = report["latency_ms"][key]
        lines.append(f"| {label} | {p['p50']} | {p['p90']} |")
    claims = [(n, s["effect"]) for n, s in report["ablations"].items() if "effect" in s]
    if claims:
        lines += ["", "## The paper's claims", ""]
        for n, e in claims:
            head = "the effect is shown" if e["shown"] else f"the effect is NOT shown ({e['verdict']})"
            rest = "; ".join(_check_text(c) for c in e["checks"][1:])
            lines.append(f"- **{n}** — {e['claim']}: {_check_text(e)}: {head}." + (f" Also: {rest}." if rest else ""))
    return "\n".join(lines) + "\n"


def render_rich(report: dict, console: Any) -> None:
    """Print the report as rich tables (with ``--judge both``, the physics table too)."""
    _render_rich(report, console, "geometric judge" if report.get("judged_by") != "physics" else "physics")
    if "physics" in report:
        _render_rich({**report, **report["physics"]}, console, "physics (MuJoCo)", summary_only=True)
    if "agreement" in report:
        a = report["agreement"]
        console.print(f"judges agree on {a['agree']} of {a['plans']} plans of the main run ({_pct(a['rate'])})", soft_wrap=True)
        for d in a["disagreements"][:30]:
            console.print(f"  {d['scene']} {d['kind']} {d['action']}: geometry {d['geometry']}, physics {d['physics']}", soft_wrap=True)


def _render_rich(report: dict, console: Any, judge: str, summary_only: bool = False) -> None:
    from rich.table import Table

    kinds = _kinds_of(report)
    t = Table(title=f"mgbt bench: {report['scenes']} scenes, {report['source']}, detector {report['detector']}, judged by {judge}")
    t.add_column("variant", style="bold", no_wrap=True)
    t.add_column("success", justify="right", no_wrap=True)
    for k in kinds:
        t.add_column(k.replace("_rigid", "").replace("_only", ""), justify="right")
    t.add_column("hard", justify="right")
    t.add_column("push", justify="right")
    t.add_column("failures")

    def add(name: str, s: dict) -> None:
        if "unavailable" in s:
            t.add_row(name, "—", *["—"] * len(kinds), "—", "—", "[dim]unavailable (below)[/dim]")
            return
        delta = "" if "delta_success" not in s else f" ({100 * s['delta_success']:+.1f})"
        t.add_row(
            name,
            _pct(s["success_rate"]) + delta,
            *[_pct(s["per_kind"].get(k, {}).get("success_rate")) for k in kinds],
            _pct(s["hard_case"]["success_rate"]),
            _pct(s["push_rate"]),
            _top_failures(s),
        )

    add("main", report)
    for name, s in report["ablations"].items():
        add(name, s)
    console.print(t)
    if summary_only:
        return
    for name, s in report["ablations"].items():
        if "unavailable" in s:
            console.print(f"[dim]{name}: unavailable: {s['unavailable']}[/dim]", soft_wrap=True)
        elif "effect" in s:
            e = s["effect"]
            console.print(f"{name}: " + "; ".join(_check_text(c) for c in e["checks"]), soft_wrap=True)
    f = Table(title="failures (main)")
    f.add_column("failure")
    f.add_column("count", justify="right")
    for n, c in report["failures"].items():
        f.add_row(n, str(c), style=None if c else "dim")
    lat = Table(title="latency, ms per frame (main)")
    lat.add_column("stage")
    lat.add_column("p50", justify="right")
    lat.add_column("p90", justify="right")
    for key in ("detect", "plan", "total", "scene", "lift", "tree"):
        p = report["latency_ms"][key]
        lat.add_row(key, str(p["p50"]), str(p["p90"]))
    console.print(f)
    console.print(lat)


def write_chart(report: dict, path: Path) -> str | None:
    """A PNG bar chart of success per variant and failures per variant; None, or why not."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed (pip install 'mgbt[plot]'); no chart written"
    rows = [("main", report)] + [(n, s) for n, s in report["ablations"].items() if "unavailable" not in s]
    names = [n for n, _ in rows]
    rates = [100.0 * (s["success_rate"] or 0.0) for _, s in rows]
    fail_names = sorted({k for _, s in rows for k, c in s["failures"].items() if c})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 0.45 * len(rows) + 2.0))
    y = np.arange(len(rows))
    ax1.barh(y, rates, color=["#2b6cb0"] + ["#a0aec0"] * (len(rows) - 1))
    ax1.set_yticks(y, names)
    ax1.invert_yaxis()
    ax1.set_xlim(0, 100)
    ax1.set_xlabel("success, %")
    for yi, r in zip(y, rates):
        ax1.text(min(r + 1, 90), yi, f"{r:.1f}", va="center", fontsize=8)
    left = np.zeros(len(rows))
    cmap = plt.get_cmap("tab20")
    for i, fn in enumerate(fail_names):
        vals = np.array([s["failures"].get(fn, 0) for _, s in rows], dtype=float)
        ax2.barh(y, vals, left=left, label=fn, color=cmap(i % 20))
        left += vals
    ax2.set_yticks(y, names)
    ax2.invert_yaxis()
    ax2.set_xlabel("failed scenes")
    if fail_names:
        ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"mgbt bench: {report['scenes']} scenes, {report['source']}, detector {report['detector']}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def _atomic_write(path: Path, text: str) -> None:
    atomic_write(path, text, make_parents=True)

def public_report(report: dict) -> dict:
    """The report without the per-scene records (what ``--json`` prints and bench.json holds)."""
    return {k: v for k, v in report.items() if k != "records"}


def write_outputs(report: dict, out: Path) -> dict[str, str]:
    """``bench.json``, ``bench.md``, ``bench.png`` and ``scenes.jsonl`` (every judged plan) in ``out``.

    Returns:
        what was written (name -> path) and, under ``note``, why the chart was not.

    Raises:
        MgbtError: ``out`` cannot be written (a full disk: one line naming the file).
    """
    out = check_out_dir(out)
    try:
        return _write_outputs(report, out)
    except OSError as exc:
        raise MgbtError(f"{exc.filename or out}: --out: cannot write ({exc.strerror or type(exc).__name__})") from None


def _write_outputs(report: dict, out: Path) -> dict[str, str]:
    written: dict[str, str] = {}
    _atomic_write(out / "bench.json", json.dumps(public_report(report), indent=2, allow_nan=False) + "\n")
    written["json"] = str(out / "bench.json")
    _atomic_write(out / "bench.md", render_markdown(report))
    written["markdown"] = str(out / "bench.md")
    lines = []
    for variant, rs in report.get("records", {}).items():
        for r in rs:
            lines.append(json.dumps({"variant": variant, **r}, allow_nan=False, default=_json_default))
    _atomic_write(out / "scenes.jsonl", "\n".join(lines) + ("\n" if lines else ""))
    written["scenes"] = str(out / "scenes.jsonl")
    note = write_chart(report, out / "bench.png")
    if note is None:
        written["chart"] = str(out / "bench.png")
    else:
        written["note"] = note
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)


def parse_list(text: str | None, allowed: Sequence[str], option: str) -> list[str] | None:
    """``"all"`` -> allowed, ``"none"`` -> [], ``"a,b"`` -> [a, b] (checked)."""
    if text is None:
        return None
    t = text.strip()
    if t == "all":
        return list(allowed)
    if t in ("none", ""):
        return []
    items = [s.strip() for s in t.split(",") if s.strip()]
    for s in items:
        if s not in allowed:
            raise MgbtError(f"{option}: unknown name {s!r}; expected all, none or some of {', '.join(allowed)}")
    return items
