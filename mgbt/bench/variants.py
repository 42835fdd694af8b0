"""The bench's variants as data: one table (:data:`VARIANTS`) of what each row changes.

A row is a change of the pipeline that the bench runs beside the main run on every scene:
config overrides (``--set`` key=value, ``{max_opening_m}`` filled from the config's
gripper), tree edits (branches cut out of the tree file), the detections made upright, and
what the row's learned weights must have been trained with. :func:`make_variants` turns rows
into planners; nothing else in the bench knows what a row means.

A row that changes nothing in the run it is compared with (``learned_detector`` when the
main run is ``--detector yolo``) is that run: it reports the main run's figures
(``same_as``). A row that cannot run (no weights for the learned detector, a tree without
the branch) reports ``{"unavailable": "<reason>"}`` instead of figures.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import MgbtError

__all__ = ["VariantSpec", "VARIANTS", "ABLATIONS", "Variant", "tree_without", "AxisAlignedDetector", "make_variants"]


@dataclass(frozen=True)
class VariantSpec:
    """One row of the table.

    Attributes:
        name: the row's name (``--ablations``).
        description: one line for the report (``{max_opening_m}``, ``{detector}`` filled in).
        overrides: ``--set`` key=value strings (``{max_opening_m}`` filled in).
        remove_branches: names of tree nodes cut out of the tree file.
        axis_aligned: the detections replaced by their upright enclosing boxes.
        weights_need: ``(what, value)`` the learned weights must have been trained with:
            ``("input", "rgb")`` or ``("angle mode", "paper")``.
    """

    name: str
    description: str
    overrides: tuple[str, ...] = ()
    remove_branches: tuple[str, ...] = ()
    axis_aligned: bool = False
    weights_need: tuple[str, str] | None = None


#: Every row: the main run first, then the ablations in report order.
VARIANTS: tuple[VariantSpec, ...] = (
    VariantSpec("main", "the full pipeline, detector {detector}"),
    VariantSpec("axis_aligned", "detections replaced by upright boxes", axis_aligned=True),
    VariantSpec("no_exclusion", "towel.exclusion=false", overrides=("towel.exclusion=false",)),
    VariantSpec("no_collision_test", "rigid.collision_test=false", overrides=("rigid.collision_test=false",)),
    VariantSpec("no_rotate90", "tree without rigid_rotated", remove_branches=("rigid_rotated",)),
    VariantSpec("no_push", "tree without push", remove_branches=("push",)),
    VariantSpec(
        "fixed_opening", "rigid.fixed_opening_m={max_opening_m}", overrides=("rigid.fixed_opening_m={max_opening_m}",)
    ),
    VariantSpec("learned_detector", "detector.kind=yolo", overrides=("detector.kind=yolo",)),
    VariantSpec(
        "rgb_input", "yolo on RGB input", overrides=("detector.kind=yolo", "detector.input=rgb"), weights_need=("input", "rgb")
    ),
    VariantSpec(
        "paper_angles",
        "yolo, angle_mode=paper (NMS 0.3, as configs/paper.yaml)",
        # its 20-degree anchor angles leave near-duplicates that NMS at 0.45 keeps (seed 778:
        # mAP50 0.945 at 0.3, 0.934 at 0.45): the row compares angle modes, each at its best NMS
        overrides=("detector.kind=yolo", "detector.angle_mode=paper", "detector.nms_threshold=0.3"),
        weights_need=("angle mode", "paper"),
    ),
)
_SPECS = {s.name: s for s in VARIANTS}
ABLATIONS: tuple[str, ...] = tuple(s.name for s in VARIANTS if s.name != "main")


@dataclass
class Variant:
    """One row, built: its config and planner (or why it is unavailable)."""

    name: str
    overrides: list[str] = field(default_factory=list)  # extra --set key=value
    remove_branches: tuple[str, ...] = ()  # names of tree branches to cut out
    axis_aligned: bool = False  # replace the detections by upright boxes
    description: str = ""
    unavailable: str | None = None
    same_as: str | None = None  # this row is that variant (learned_detector when the main run is yolo)
    planner: Any = None
    cfg: Any = None


def tree_without(tree_path: Path, branches: Sequence[str], out_dir: Path) -> Path:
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


def _check_weights(spec: VariantSpec, detector: Any) -> None:
    """A row that measures an input or angle mode needs weights trained that way (a
    ``--set detector.weights=...`` file applies to every learned row)."""
    if spec.weights_need is None:
        return
    meta = getattr(detector, "meta", None) or {}
    what, want = spec.weights_need
    have = meta.get("input") if what == "input" else (meta.get("anchors") or {}).get("mode")
    if have != want:
        src = getattr(detector, "source", "") or "the weights"
        raise MgbtError(f"detector: {src}: trained with {what} {have!r}, this row needs {want!r}")


def _variant(spec: VariantSpec, base_cfg: Any) -> Variant:
    """The row with its placeholders filled from the config."""
    values = {"max_opening_m": base_cfg.gripper.max_opening_m, "detector": base_cfg.detector.kind}
    return Variant(
        spec.name,
        [o.format(**values) for o in spec.overrides],
        spec.remove_branches,
        spec.axis_aligned,
        spec.description.format(**values),
    )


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

    out = []
    for name in ["main", *names]:
        if name not in _SPECS:
            raise MgbtError(f"--ablations: unknown ablation {name!r}; expected some of {', '.join(ABLATIONS)}")
        spec = _SPECS[name]
        v = _variant(spec, base_cfg)
        try:
            v.cfg = load_config(config_path, [*overrides, *v.overrides])
            if name != "main" and v.cfg == base_cfg and not v.remove_branches and not v.axis_aligned:
                # the row changes nothing here: it is the main run (no second planner)
                v.same_as = "main"
                v.description = f"the main run ({v.description} changes nothing here)"
                v.cfg = None
                out.append(v)
                continue
            tree_path = resolve_tree_path(v.cfg, config_path, tree)
            if v.remove_branches:
                tree_path = tree_without(Path(tree_path), v.remove_branches, tmp_dir)
            try:
                detector = make_detector(v.cfg)
            except MgbtError as exc:
                raise MgbtError(f"detector: {exc}") from None
            except Exception as exc:  # a broken weights file must not stop the other rows
                raise MgbtError(f"detector: {type(exc).__name__}: {exc}") from None
            _check_weights(spec, detector)
            if v.axis_aligned:
                detector = AxisAlignedDetector(detector)
            v.planner = Planner(v.cfg, tree_path, detector=detector)
        except MgbtError as exc:
            if name == "main":
                raise
            v.unavailable = " ".join(str(exc).split())
        out.append(v)
    return out
