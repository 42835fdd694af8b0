"""The plan record (schema ``mgbt.plan/v1``, docs/formats.md#plan) and its JSON.

A :class:`Plan` is what ``mgbt plan`` prints: the action the tree chose, which branch chose
it and why, the grasp or push in the camera frame (and in the robot base frame when the
frame has ``T_base_camera``), every rigid attempt, what the towel branch excluded, the
detections, the number of ticks and the timings.

JSON is deterministic: keys in a fixed order (:data:`KEY_ORDER`), floats rounded
(6 decimals, ``-0.0`` folded to ``0.0``; timings to 3 decimals), no NaN. The same input
and config give the same text byte for byte, apart from ``timing_ms``
(:func:`without_timing`).

Files are written atomically (:func:`write_text_atomic`: a temporary file in the same
folder, then ``os.replace``) and never over an input frame.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mgbt.atomic import atomic_write, nearest_existing, regular_target
from mgbt.errors import MgbtError
from mgbt.grasping.records import rounded as _round

SCHEMA = "mgbt.plan/v1"
ACTIONS = ("grasp_towel", "grasp_rigid", "push", "none")

#: Top-level keys, in the order they are written (docs/formats.md#plan); the schema requires all but tree and detector.
KEY_ORDER = (
    "schema",
    "frame",
    "action",
    "branch",
    "reason",
    "grasp",
    "grasp_base",
    "push",
    "push_base",
    "target",
    "attempts",
    "excluded",
    "detections",
    "ticks",
    "tree",
    "detector",
    "timing_ms",
)
TIMING_KEYS = ("detect", "scene", "lift", "plan", "total")

SCHEMA_PATH = Path(__file__).resolve().parent / "resources" / "schemas" / "plan.schema.json"


# ----------------------------------------------------------------------------- base frame


def _rigid(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(T, dtype=np.float64).reshape(4, 4)
    return T[:3, :3], T[:3, 3]


def grasp_to_base(grasp: dict, T_base_camera: np.ndarray) -> dict:
    """A ``grasp`` JSON object (camera frame) in the robot base frame.

    ``position`` -> R p + t; the axes -> R a; ``quaternion_xyzw`` of the gripper frame
    (x closing, z approach) in the base frame; ``yaw_deg`` = the closing axis' angle about
    the base z axis, from +x toward +y, in [0, 180); ``opening`` (and a towel pinch's ``press_m``, ``closing_speed_mps``) unchanged, its ``lift_axis`` -> R a.
    """
    from mgbt.geometry.gripper_frame import gripper_axes, quaternion_xyzw

    R, t = _rigid(T_base_camera)
    p = R @ np.asarray(grasp["position"], dtype=np.float64) + t
    x = R @ np.asarray(grasp["closing_axis"], dtype=np.float64)
    z = R @ np.asarray(grasp["approach_axis"], dtype=np.float64)
    yaw = math.degrees(math.atan2(x[1], x[0])) % 180.0
    if yaw >= 180.0 - 1e-9:
        yaw = 0.0
    rot = gripper_axes(x, z)
    out = {
        "position": _round(p),
        "closing_axis": _round(x),
        "approach_axis": _round(z),
        "yaw_deg": _round(yaw),
        "quaternion_xyzw": _round(quaternion_xyzw(rot)),
        "opening": grasp["opening"],
    }
    for k in ("press_m", "closing_speed_mps"):
        if k in grasp:
            out[k] = grasp[k]
    if grasp.get("lift_axis") is not None:
        out["lift_axis"] = _round(R @ np.asarray(grasp["lift_axis"], dtype=np.float64))
    return out


def push_to_base(push: dict, T_base_camera: np.ndarray) -> dict:
    """A ``push`` JSON object (camera frame) in the robot base frame: the points -> R p + t,
    the axes (``direction``, ``closing_axis``, ``approach_axis``) -> R a, the rest as is."""
    R, t = _rigid(T_base_camera)
    out = dict(push)
    for k in ("start", "end"):
        out[k] = _round(R @ np.asarray(push[k], dtype=np.float64) + t)
    for k in ("direction", "closing_axis", "approach_axis"):
        if k in push:  # a push record of before these axes has only the direction
            out[k] = _round(R @ np.asarray(push[k], dtype=np.float64))
    return out


# ----------------------------------------------------------------------------- the record


@dataclass(frozen=True)
class Plan:
    """One frame's plan. ``body`` holds the JSON-ready values of :data:`KEY_ORDER`."""

    body: dict[str, Any] = field(default_factory=dict)

    @property
    def action(self) -> str:
        return self.body["action"]

    @property
    def branch(self) -> str:
        return self.body["branch"]

    @property
    def reason(self) -> str:
        return self.body["reason"]

    def to_dict(self) -> dict[str, Any]:
        """The plan as an ordered dict (a copy)."""
        out = {k: self.body[k] for k in KEY_ORDER if k in self.body}
        out.update({k: v for k, v in self.body.items() if k not in out})
        return json.loads(json.dumps(out, allow_nan=False))

    def to_json(self, indent: int | None = 2) -> str:
        """The JSON text; ``indent=None`` gives one line (for JSON lines)."""
        data = {k: self.body[k] for k in KEY_ORDER if k in self.body}
        data.update({k: v for k, v in self.body.items() if k not in data})
        if indent is None:
            return json.dumps(data, ensure_ascii=False, allow_nan=False)
        return json.dumps(data, ensure_ascii=False, allow_nan=False, indent=indent) + "\n"


def build_plan(
    *,
    frame: Any,
    outcome: Any,
    detections: Any,
    class_names: list[str],
    ticks: int,
    timing_ms: dict[str, float],
    tree: str = "",
    detector: str = "",
) -> Plan:
    """Assemble the plan of a frame from the policy's :class:`~mgbt.grasping.records.Outcome`.

    Args:
        frame: the :class:`~mgbt.frame.Frame` (its name and ``T_base_camera`` are used).
        outcome: the Outcome (action, branch, reason, grasp, push, target, objects,
            rigid / rotated / towel results).
        detections: the :class:`~mgbt.detections.Detections`, or None.
        class_names: the config's class names (index -> name).
        ticks: how many ticks the tree took.
        timing_ms: ``{detect, scene, lift, plan, total}``.
    """
    o = outcome.to_json(class_names)
    if o["action"] not in ACTIONS:
        raise ValueError(f"build_plan: unknown action {o['action']!r}")
    T = getattr(frame, "T_base_camera", None)
    dets: list[dict] = []
    if detections is not None:
        for i in range(len(detections)):
            c = int(detections.classes[i])
            dets.append(
                {
                    "class": class_names[c] if 0 <= c < len(class_names) else c,
                    "score": _round(float(detections.scores[i])),
                    "rbox": _round(np.asarray(detections.rboxes[i], dtype=np.float64)),
                }
            )
    body: dict[str, Any] = {
        "schema": SCHEMA,
        "frame": frame.name,
        "action": o["action"],
        "branch": o["branch"],
        "reason": o["reason"],
        "grasp": o["grasp"],
        "grasp_base": grasp_to_base(o["grasp"], T) if (o["grasp"] is not None and T is not None) else None,
        "push": o["push"],
        "push_base": push_to_base(o["push"], T) if (o["push"] is not None and T is not None) else None,
        "target": o["target"],
        "attempts": o["attempts"],
        "excluded": o["excluded"],
        "detections": dets,
        "ticks": int(ticks),
        "tree": tree,
        "detector": detector,
        "timing_ms": {k: _round(float(timing_ms.get(k, 0.0)), 3) for k in TIMING_KEYS},
    }
    return Plan(body=body)


def without_timing(text_or_dict: str | dict) -> dict:
    """The plan as a dict without ``timing_ms`` (for determinism checks)."""
    d = json.loads(text_or_dict) if isinstance(text_or_dict, str) else dict(text_or_dict)
    d.pop("timing_ms", None)
    return d


def load_schema() -> dict:
    """The committed JSON Schema of ``mgbt.plan/v1``."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- writing


def same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


class InputFiles:
    """The input files of a run, for an O(1) "is this path one of them?" (by inode, also
    through links, and by resolved path). Checking each output against a list of 1,000
    inputs instead cost 34 ms a frame."""

    def __init__(self, paths: Iterable[Path]) -> None:
        self.ids: set[tuple[int, int]] = set()
        self.resolved: set[Path] = set()
        for p in paths:
            p = Path(p)
            try:
                st = p.stat()
                self.ids.add((st.st_dev, st.st_ino))
            except OSError:
                pass
            self.resolved.add(p.resolve())

    def __contains__(self, path: object) -> bool:
        p = Path(path)  # type: ignore[arg-type]
        try:
            st = p.stat()
            if (st.st_dev, st.st_ino) in self.ids:
                return True
        except OSError:
            pass
        return p.resolve() in self.resolved


def check_output_path(out: Path, inputs: Iterable[Path] | InputFiles, what: str = "output") -> None:
    """Refuse an output path that is one of the input files, a folder, a device, FIFO or
    socket (:func:`mgbt.atomic.regular_target`), or whose folder cannot be made or written:
    called before any work, so that no run plans and then fails to write.

    ``inputs``: the input paths, or an :class:`InputFiles` made of them once per run.
    """
    out = Path(out)
    if not isinstance(inputs, InputFiles):
        inputs = InputFiles(inputs)
    if out in inputs:
        raise MgbtError(f"{out}: refusing to write the {what} over an input file")
    if out.is_dir():
        raise MgbtError(f"{out}: is a folder; give a file name for the {what}")
    try:
        target = regular_target(out)
    except OSError as exc:
        raise MgbtError(f"{out}: {exc.strerror} for the {what}") from None
    parent = target.parent if str(target.parent) else Path(".")
    if parent.is_dir():
        if not os.access(parent, os.W_OK | os.X_OK):
            raise MgbtError(f"{out}: cannot write the {what} (its folder {parent} is not writable)")
        return
    blocked = nearest_existing(parent)
    if blocked is not None and not blocked.is_dir():
        raise MgbtError(f"{out}: cannot create the folder for the {what} ({blocked} is a file)")


def write_text_atomic(path: Path, text: str | bytes) -> None:
    """Write ``text`` to ``path`` atomically (:func:`mgbt.atomic.atomic_open`).

    A reader never sees half a file, and an interrupted write leaves the old file (or
    nothing) in place. Problems are one-line :class:`MgbtError` naming the file.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MgbtError(f"{path}: cannot create the folder ({exc.__class__.__name__})") from None
    try:
        atomic_write(path, text)
    except OSError as exc:
        raise MgbtError(f"{path}: cannot write ({exc.__class__.__name__}: {exc.strerror or exc})") from None
