"""``--rerun FILE.rrd``: a plan's 3D view for the Rerun viewer (``rerun FILE.rrd``).

Entities (camera frame, metres; one recording per command, one ``frame`` step per planned frame
-- under ``mgbt serve``, one ``request`` step per answered ``POST /plan`` -- and one ``tick``
step per candidate x sample the tree tried):

``world/{frame}/cloud``        the valid points, grey; above-table points orange
``world/{frame}/table``        the table plane as a flat box (0.6 m square) under the points
``world/{frame}/objects``      every lifted detection's 3D box, coloured by class, labelled
``world/{frame}/excluded``     the towel branch's removed regions (covered orange, rigid magenta)
``world/{frame}/attempts/{k}`` the finger boxes V(L), V(R) of attempt k: blue free, red colliding
``world/{frame}/grasp``        the chosen grasp's finger boxes (green) and its closing segment
``world/{frame}/push``         the push, start to end, as an arrow

``rerun-sdk`` is imported only when ``--rerun`` is given.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mgbt.errors import MgbtError
from mgbt.palette import BLUE, CLASS_COLOURS, GREEN, MAGENTA, ORANGE, RED  # Rerun takes RGB: the table as it is

__all__ = ["PlanRecording"]



def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """(4,) x, y, z, w of a rotation matrix (3, 3) (the plan's own conversion)."""
    from mgbt.geometry.gripper_frame import quaternion_xyzw

    return np.asarray(quaternion_xyzw(np.asarray(R, float)), dtype=np.float64)


def _boxes(rr: Any, boxes: Any, colors: Any, labels: Any = None, **extra: Any) -> Any:
    """``rr.Boxes3D`` of a list of :class:`~mgbt.geometry.box3d.Box3D`-like boxes (``center``,
    ``rotation``, ``extents``)."""
    return rr.Boxes3D(
        centers=[b.center for b in boxes],
        half_sizes=[0.5 * np.asarray(b.extents) for b in boxes],
        quaternions=[_quat_xyzw(b.rotation) for b in boxes],
        colors=colors,
        labels=labels,
        **extra,
    )


class PlanRecording:
    """A Rerun recording written to ``path`` (checked writable first).

    ``timeline`` names the sequence timeline of one step per run: ``frame`` for ``mgbt plan`` and
    ``mgbt episode``, ``request`` for ``mgbt serve``. Logging is from one thread at a time (Rerun's
    time cursor is per thread): the command's, or the server's one planning thread.
    """

    def __init__(self, path: Path, application: str = "mgbt", timeline: str = "frame") -> None:
        from mgbt.atomic import check_out_dir

        path = Path(path)
        if path.suffix != ".rrd":
            raise MgbtError(f"{path}: --rerun: the file must end in .rrd")
        check_out_dir(path.parent if str(path.parent) else Path("."), "--rerun")
        try:
            import rerun as rr
        except ImportError:
            raise MgbtError("--rerun: rerun-sdk is not installed (pip install 'mgbt[viz3d]')") from None
        self.rr = rr
        self.path = path
        self.rec = rr.RecordingStream(application, recording_id=path.stem)
        self.rec.save(str(path))
        self.timeline = timeline
        self.frames = 0

    def log_run(self, name: str, run: Any, cfg: Any, step: int | None = None, clear: bool = False) -> None:
        """Log one frame's run (a :class:`~mgbt.executive.runner.RunResult`) as one step of the
        timeline: ``step`` (default: the runs logged so far). ``clear`` first clears what earlier
        steps logged under this frame's name (a server planning many frames of one name: a grasp
        of the last request must not show under this one's push)."""
        rr, rec = self.rr, self.rec
        f = self.frames if step is None else int(step)
        self.frames += 1
        base = f"world/{_entity(name)}"
        rec.set_time(self.timeline, sequence=f)
        rec.set_time("tick", sequence=0)
        if clear:
            rec.log(base, rr.Clear(recursive=True))
        scene = run.scene
        outcome = run.outcome
        if scene is not None and getattr(scene, "valid", False):
            pts = np.asarray(scene.points, dtype=np.float32)
            col = np.full((len(pts), 3), 150, np.uint8)
            col[np.asarray(scene.above, bool)] = ORANGE
            rec.log(f"{base}/cloud", rr.Points3D(pts, colors=col, radii=0.0015))
            R = np.asarray(scene.basis, float).T  # columns u, v, n (basis rows)
            rec.log(
                f"{base}/table",
                rr.Boxes3D(centers=[scene.origin], half_sizes=[[0.3, 0.3, 0.0005]], quaternions=[_quat_xyzw(R)],
                           colors=[(120, 120, 120, 60)], fill_mode="solid"),
            )
        objs = [o for o in outcome.objects if o.liftable and o.box is not None]
        if objs:
            names = cfg.class_names
            labels = [f"{o.index}:{names[o.class_id] if 0 <= o.class_id < len(names) else o.class_id}" for o in objs]
            colors = [CLASS_COLOURS[o.class_id % len(CLASS_COLOURS)] for o in objs]
            rec.log(f"{base}/objects", _boxes(rr, [o.box for o in objs], colors, labels))
        towel = outcome.towel
        if towel is not None and towel.excluded:
            regs = list(towel.excluded)
            colors = [ORANGE if r.kind == "covered" else MAGENTA for r in regs]
            rec.log(f"{base}/excluded", _boxes(rr, [r.box for r in regs], colors))
        k = 0
        for att in outcome.attempts:
            if not att.finger_boxes:
                continue
            k += 1
            rec.set_time("tick", sequence=k)
            counts = (att.n_left, att.n_right)
            ct = att.threshold if att.threshold is not None else cfg.rigid.collision_threshold
            colors = [RED if (not att.within_limit or c > ct) else BLUE for c in counts]
            labels = [f"{att.target}.{att.sample} N={c}" for c in counts]
            rec.log(f"{base}/attempts/{k}", _boxes(rr, list(att.finger_boxes), colors, labels))
        rec.set_time("tick", sequence=k + 1)
        grasp = outcome.grasp
        if grasp is not None:
            from mgbt.grasping.gripper import finger_boxes

            depth = float(cfg.towel.press_depth_m) if outcome.action == "grasp_towel" else float(cfg.gripper.finger_depth_m)
            boxes = finger_boxes(grasp.position, grasp.closing_axis, grasp.approach_axis, grasp.opening, depth, cfg.gripper)
            rec.log(f"{base}/grasp", _boxes(rr, boxes, [GREEN] * len(boxes)))
            half = 0.5 * grasp.opening * np.asarray(grasp.closing_axis, float)
            p = np.asarray(grasp.position, float)
            rec.log(f"{base}/grasp/closing", rr.LineStrips3D([[p - half, p + half]], colors=[GREEN]))
        push = outcome.push
        if push is not None:
            s, e = np.asarray(push.start, float), np.asarray(push.end, float)
            rec.log(f"{base}/push", rr.Arrows3D(origins=[s], vectors=[e - s], colors=[GREEN]))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def _entity(name: str) -> str:
    """A frame's name as entity path parts (``/`` separates them; other odd characters become ``_``)."""
    parts = ["".join(c if (c.isalnum() or c in "._-@") else "_" for c in part) for part in str(name).split("/")]
    return "/".join(p for p in parts if p) or "frame"
