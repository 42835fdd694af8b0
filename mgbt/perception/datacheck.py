"""The checks of ``mgbt data check DIR``: every problem of a data set, one line each, and what it holds.

The data set is read by the one reader (:mod:`mgbt.perception.data`) exactly as ``mgbt
train`` reads it (the config's classes and ``detector.input``), but every problem is
collected instead of stopping at the first: data.yaml, label lines, images, depth (missing,
of another size, unreadable, implausible units), K, frames, the table plane of each
composed input. Then: samples per split, where each input comes from, class counts, image
sizes and depth statistics. The command exits 2 when there is any problem, 0 otherwise.

Beyond what training needs, a ``depth/`` file that is unreadable or of another size than its
image is a problem even where images/ hold Green-Blue-Depth (training would not read it).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mgbt.errors import MgbtError

__all__ = ["DataReport", "check_dataset", "format_report"]

_SOURCES = {
    "gbd": "stored Green-Blue-Depth (images/)",
    "frame": "composed from frames",
    "depth": "composed from depth/ + K",
    "colour": "colour images",
}


@dataclass
class DataReport:
    """What :func:`check_dataset` found (JSON-able with :func:`dataclasses.asdict`)."""

    root: str
    label_format: str | None = None
    images_hold: str | None = None
    input_mode: str = "gbd"
    label_files: dict[str, int] = field(default_factory=dict)
    samples: dict[str, int] = field(default_factory=dict)
    sources: dict[str, int] = field(default_factory=dict)
    classes: dict[str, dict[str, int]] = field(default_factory=dict)
    boxes: int = 0
    image_sizes: dict[str, int] = field(default_factory=dict)
    depth: dict | None = None
    notes: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _problem(report: DataReport, msg: str) -> None:
    line = " ".join(str(msg).split())
    if line not in report.problems:
        report.problems.append(line)


def _depth_metres(sample) -> np.ndarray | None:
    """A sample's depth in metres (NaN: no reading) from depth/ or its frame; None: neither."""
    from mgbt.frame import load_frame

    from .data import read_depth

    if sample.depth is not None:
        raw = read_depth(sample.depth)
        if raw.dtype.kind in "ui":
            if sample.depth_scale is None:
                raise MgbtError(
                    f"{sample.depth}: depth_scale: missing; integer depth needs depth_scale in data.yaml "
                    "(metres per unit, e.g. 0.001 for millimetres)"
                )
            d = raw.astype(np.float64) * sample.depth_scale
        elif raw.dtype.kind == "f":
            d = raw.astype(np.float64)
        else:
            raise MgbtError(f"{sample.depth}: depth dtype {raw.dtype} not supported; use uint16 with depth_scale or float metres")
        with np.errstate(invalid="ignore"):
            d[~(np.isfinite(d) & (d > 0))] = np.nan
        return d.astype(np.float32)
    if sample.frame is not None:
        return np.asarray(load_frame(sample.frame).depth)
    return None


def check_dataset(root: str | Path, cfg) -> DataReport:
    """Read the data set at ``root`` for ``cfg`` (classes, detector input) and list its problems."""
    from .data import (
        check_channel_order,
        check_depth_range,
        label_files,
        load_input,
        open_dataset,
        read_split,
        sample_frame,
    )
    from .inputs import frame_input

    mode = cfg.detector.input
    dr = cfg.detector.depth_range_m
    names = list(cfg.class_names)
    report = DataReport(root=str(root), input_mode=mode, classes={n: {} for n in names})
    try:
        ds = open_dataset(root)
    except MgbtError as exc:
        _problem(report, str(exc))
        return report
    report.label_format = ds.label_format
    report.images_hold = ds.input
    if ds.input == "gbd" and mode in ("gbd", "rgbd"):
        try:
            check_depth_range(ds, dr)
        except MgbtError as exc:
            _problem(report, str(exc))
    samples = []
    for split in ds.splits:
        key = split or "(no split)"
        files = label_files(ds, split)
        report.label_files[key] = len(files)
        problems: list[str] = []
        got = read_split(ds, split, names, mode, problems) if files else []
        for p in problems:
            _problem(report, p)
        report.samples[key] = len(got)
        samples += [(key, s) for s in got]
    if not any(report.label_files.values()):
        _problem(report, f"{ds.root}: no label files in any split")
    if "train" not in ds.splits and ds.splits != [""]:
        report.notes.append(f"no 'train' split (found: {', '.join(ds.splits)}): mgbt train needs one; mgbt eval can score it")
    elif not any(len(s.classes) for k, s in samples if k in ("train", "(no split)")) and samples:
        report.notes.append("the training split has no boxes: mgbt train refuses it")
    if "val" not in ds.splits:
        report.notes.append("no 'val' split: mgbt train keeps the last epoch (no held-out evaluation)")

    sizes: Counter = Counter()
    sources: Counter = Counter()
    valid, medians, lows, highs = [], [], [], []
    no_colour = 0
    order_checked = False
    for split, s in samples:
        sources[s.source] += 1
        sizes[f"{s.hw[0]}x{s.hw[1]}"] += 1
        for c in s.classes.tolist():
            report.classes[names[c]][split] = report.classes[names[c]].get(split, 0) + 1
        report.boxes += len(s.classes)
        depth = None
        try:
            if s.source in ("frame", "depth"):
                fr = sample_frame(s)
                img = frame_input(fr, mode, dr, fill_holes_px=cfg.detector.fill_holes_px)
                if img.shape[:2] != tuple(s.hw):
                    src = s.frame if s.source == "frame" else s.depth
                    raise MgbtError(
                        f"{src}: depth is {img.shape[0]}x{img.shape[1]} (HxW), the image and its labels are {s.hw[0]}x{s.hw[1]}"
                    )
                depth = np.asarray(fr.depth)
                no_colour += fr.rgb is None and mode != "rgb"
            else:
                load_input(s, mode, depth_range_m=dr, fill_holes_px=cfg.detector.fill_holes_px)
        except MgbtError as exc:
            _problem(report, str(exc))
            continue
        if depth is None:
            try:
                depth = _depth_metres(s)
            except MgbtError as exc:
                _problem(report, str(exc))
            if depth is not None and tuple(depth.shape) != tuple(s.hw):
                src = s.depth or s.frame
                _problem(report, f"{src}: depth is {depth.shape[0]}x{depth.shape[1]} (HxW), the image is {s.hw[0]}x{s.hw[1]}")
                depth = None
        if s.source == "gbd" and s.frame is not None and not order_checked:
            order_checked = True
            try:
                if check_channel_order(s, dr):
                    report.notes.append(f"{s.image}: images/ store BGR (the depth in the blue channel); mgbt train reads them as such")
            except MgbtError as exc:
                _problem(report, str(exc))
        if depth is not None:
            ok = np.isfinite(depth)
            valid.append(float(ok.mean()))
            if ok.any():
                v = depth[ok]
                medians.append(float(np.median(v)))
                lows.append(float(v.min()))
                highs.append(float(v.max()))
    report.sources = dict(sorted(sources.items()))
    report.image_sizes = dict(sorted(sizes.items(), key=lambda kv: -kv[1]))
    if no_colour:
        report.notes.append(
            f"{no_colour} composed inputs have no colour (no images/, rgb/ or frame rgb): their G and B channels are 0"
        )
    if valid:
        report.depth = {
            "images": len(valid),
            "valid_fraction_mean": round(float(np.mean(valid)), 4),
            "valid_fraction_min": round(float(np.min(valid)), 4),
            "median_m": round(float(np.median(medians)), 4) if medians else None,
            "median_m_range": [round(min(medians), 4), round(max(medians), 4)] if medians else None,
            "readings_m_range": [round(min(lows), 4), round(max(highs), 4)] if lows else None,
        }
    return report


def format_report(report: DataReport) -> str:
    """The report as text (problems not included: they go to stderr, one line each)."""
    lines = []
    hold = {"gbd": "images/ hold Green-Blue-Depth (mgbt.input: gbd)", "rgb": "images/ hold colour",
            "frames": "a folder of labelled frames"}.get(report.images_hold or "", "not readable")
    lines.append(f"data set: {report.root} ({report.label_format or '-'} labels; {hold}; input mode {report.input_mode})")
    if report.label_files:
        parts = [f"{k} {report.samples.get(k, 0)}" + (f"/{n}" if report.samples.get(k, 0) != n else "")
                 for k, n in report.label_files.items()]
        lines.append(f"samples: {', '.join(parts)} ({sum(report.samples.values())} read, {report.boxes} boxes)")
    if report.sources:
        lines.append("input: " + ", ".join(f"{n} {_SOURCES.get(k, k)}" for k, n in report.sources.items()))
    if report.label_files:
        cls = []
        splits = list(report.label_files)
        for name, per in report.classes.items():
            tot = sum(per.values())
            cls.append(f"{name} {tot}" + (f" ({', '.join(f'{k} {per.get(k, 0)}' for k in splits)})" if len(splits) > 1 else ""))
        lines.append("classes: " + ", ".join(cls))
    if report.image_sizes:
        lines.append("image sizes (HxW): " + ", ".join(f"{k} x{v}" for k, v in report.image_sizes.items()))
    d = report.depth
    if d:
        text = (f"depth: {d['images']} images, valid readings {100 * d['valid_fraction_mean']:.1f}% "
                f"(lowest {100 * d['valid_fraction_min']:.1f}%)")
        if d["median_m"] is not None:
            lo, hi = d["median_m_range"]
            rlo, rhi = d["readings_m_range"]
            text += f", median {d['median_m']:.3f} m (per image {lo:.3f}-{hi:.3f} m), readings {rlo:.3f}-{rhi:.3f} m"
        lines.append(text)
    elif report.label_files:
        lines.append("depth: none read")
    for n in report.notes:
        lines.append(f"note: {n}")
    lines.append(f"{len(report.problems)} problem(s)" if report.problems else "ok: no problems")
    return "\n".join(lines)
