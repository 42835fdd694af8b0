"""Detector scores per camera preset (``mgbt eval --cameras``): mAP50, errors and latency of
each preset of :mod:`mgbt.sim.cameras` on held-out scenes drawn in memory, or on a data set
per preset.

A measurement that needs both the simulator (the scenes, the cameras, the depth sensors) and
perception (the detector, the metrics of :mod:`mgbt.perception.evaluate`), so it lives in
the measuring layer above the two: perception itself knows no simulator.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mgbt.errors import MgbtError

# _detectors, _labels and _timed are the ones evaluate_dataset uses: a preset is scored with
# the same detector thresholds, labelling rule and timing as a data set is
from mgbt.perception.evaluate import _detectors, _labels, _timed, evaluate_dataset, evaluate_detections

__all__ = ["camera_synth_options", "evaluate_cameras", "format_cameras"]


def camera_synth_options(
    cfg: Any, preset: Any, seed: int, scale: float = 1.0, sensor: str | None = None, settle: bool = False
) -> Any:
    """What ``mgbt synth --camera NAME --seed S`` draws (no files): a :class:`~mgbt.sim.dataset.SynthOptions`.

    ``scale`` shrinks the preset's resolution and focal length together (tests); ``sensor``
    replaces the preset's own (``sim.sensor`` does too); ``settle`` as ``mgbt synth --settle``.
    """
    from mgbt.sim.cameras import camera_preset, check_sensor, preset_params
    from mgbt.sim.from_config import scene_params
    from mgbt.sim.dataset import SynthOptions
    from mgbt.sim.scene import KINDS

    p = camera_preset(preset) if isinstance(preset, str) else preset
    # scene kinds and hard cases from the config, the camera from the preset
    base = scene_params(cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"camera": None})}))
    params = preset_params(p, base, scale=scale)
    sensor = check_sensor(sensor) if sensor is not None else (cfg.sim.sensor or p.sensor)
    return SynthOptions(
        out="",
        seed=int(seed),
        params=params,
        kinds=KINDS,
        val_fraction=0.0,
        noise=bool(cfg.sim.depth_noise and sensor != "ideal"),
        class_names=tuple(cfg.class_names),
        covered_visible_fraction=float(cfg.sim.covered_visible_fraction),
        depth_range_m=float(cfg.detector.depth_range_m),
        towel_cell_m=float(cfg.sim.towel_cell_m),
        write_frames=False,
        sensor=sensor,
        camera=p.name,
        settle=bool(settle),
    )


def evaluate_cameras(
    cfg: Any,
    cameras: str = "all",
    scenes: int = 100,
    seed: int = 777,
    detector: str = "yolo",
    weights: str | Path | None = None,
    latency_frames: int = 20,
    scale: float = 1.0,
    sensor: str | None = None,
    data: str | Path | None = None,
    split: str = "all",
    progress: Callable[[str, int, int], None] | None = None,
    settle: bool = False,
    average: int = 1,
) -> dict:
    """mAP50 per camera preset (``mgbt eval --cameras``).

    Per preset, scenes ``0 .. scenes - 1`` of ``seed`` are drawn and rendered in memory as
    ``mgbt synth --camera NAME --seed SEED`` would (the preset's stereo sensor unless
    ``sensor`` / ``sim.sensor`` says otherwise), and each frame goes through
    ``detect(frame)`` as planning runs it; or, with ``data``, the data set ``data/NAME`` of
    each preset (``mgbt synth --camera NAME --out data/NAME``) is scored as ``mgbt eval
    --data`` scores one. Latency: ``detect(frame)`` at the operating threshold on the first
    ``latency_frames`` frames of each preset, after two warm-up calls at each new image
    size; also grouped by resolution.

    Args:
        cfg: the config.
        cameras: ``all`` or comma-separated preset names (:func:`mgbt.sim.cameras.parse_cameras`).
        scenes: frames per preset.
        seed: the held-out seed (777: the shipped weights' test seed).
        detector: ``yolo`` or ``labels``.
        weights: weights file (default: the config's / shipped).
        latency_frames: frames timed per preset.
        scale: resolution and focal length factor (tests; 1 = the presets).
        sensor: depth-sensor model for every preset.
        data: read data sets ``data/NAME`` instead of rendering.
        split: their split.
        progress: called ``(preset name, done, total)``.
        settle: draw each scene settled in MuJoCo first (``mgbt synth --settle``: towels as
            simulated cloth, as ``mgbt episode`` sees them); not with ``data``.
        average: score the mean of this many looks of each scene by the still camera
            (:func:`mgbt.sim.dataset.make_looks`, :func:`mgbt.frame.average_frames`), as
            ``mgbt plan --average N`` plans; not with ``data``.

    Returns:
        ``{"cameras": [row per preset], "latency_ms_by_resolution": {"WxH": ms}, ...}``; a row
        is :func:`evaluate_detections`' dict plus ``camera``, ``what``, ``resolutions``,
        ``sensor``, ``latency_ms_median``, ``map50_ariou_vs_d415_640``.
    """
    from mgbt.sim.cameras import parse_cameras
    from mgbt.sim.dataset import looks_frame

    presets = parse_cameras(cameras)
    if settle and data is not None:
        raise MgbtError("--settle draws the scenes; a data set under --data was drawn already (mgbt synth --settle makes settled ones)")
    if average < 1:
        raise MgbtError(f"--average: expected at least 1, got {average}")
    if average > 1 and data is not None:
        raise MgbtError("--average renders several looks of each scene; a data set under --data holds one frame of each")
    if scenes < 1:
        raise MgbtError(f"--scenes: expected at least 1, got {scenes}")
    if data is not None:
        missing = [p.name for p in presets if not (Path(data) / p.name).is_dir()]
        if missing:
            d = Path(data) / missing[0]
            raise MgbtError(f"--data {data}: no data set {d} (make it with mgbt synth --camera {missing[0]} --out {d})")
    names = cfg.class_names
    covered = [c.covered for c in cfg.classes]
    cfg, det, eval_det = _detectors(cfg, detector, weights)
    rows = []
    by_res: dict[str, list[float]] = {}
    warmed: set[tuple[int, int]] = set()
    t_all = time.perf_counter()
    for p in presets:
        t0 = time.perf_counter()
        if data is not None:
            res = evaluate_dataset(cfg, Path(data) / p.name, split, detector, None, latency_frames=latency_frames)
            row = {k: v for k, v in res.items() if k not in ("detector", "weights", "num_threads")}
            rows.append({"camera": p.name, "what": p.what, **row, "seconds": time.perf_counter() - t0})
            continue
        opts = camera_synth_options(cfg, p, seed, scale, sensor, settle=settle)
        dets, gts, lat, sizes = [], [], [], set()
        for i in range(int(scenes)):
            # only the frame is kept: a 1280x720 render is ~20 MB with its geometry
            frame = looks_frame(i, opts, average, f"{p.name}/seed{seed}_{i:06d}")[1]
            wh = (int(frame.depth.shape[1]), int(frame.depth.shape[0]))
            sizes.add(wh)
            dets.append(eval_det.detect(frame))
            gts.append((frame.gt_rboxes, frame.gt_classes))
            if i < latency_frames:
                if wh not in warmed:  # first calls at a new size allocate
                    for _ in range(2):
                        det.detect(frame)
                    warmed.add(wh)
                ms = _timed(det, frame)
                lat.append(ms)
                by_res.setdefault(f"{wh[0]}x{wh[1]}", []).append(ms)
            if progress is not None:
                progress(p.name, i + 1, int(scenes))
        row = evaluate_detections(dets, gts, names, covered, cfg.detector.score_threshold)
        row.update(
            what=p.what,
            resolutions=[f"{w}x{h}" for w, h in sorted(sizes)],
            sensor=opts.sensor if opts.noise else "ideal",
            latency_ms_median=float(np.median(lat)) if lat else None,
            latency_frames=len(lat),
            seconds=time.perf_counter() - t0,
        )
        rows.append({"camera": p.name, **row})
    ref = next((r for r in rows if r["camera"] == "d415_640"), None)
    for r in rows:  # the bar: no preset more than 0.02 below the default camera
        v, v0 = r.get("map50_ariou"), None if ref is None else ref.get("map50_ariou")
        r["map50_ariou_vs_d415_640"] = None if v is None or v0 is None else float(v - v0)
    out: dict = {
        "cameras": rows,
        "latency_ms_by_resolution": {k: float(np.median(v)) for k, v in sorted(by_res.items())},
        "scenes": int(scenes),
        "seed": int(seed),
        "scale": float(scale),
        "detector": detector,
        "labels": _labels(eval_det),
        "data": None if data is None else str(data),
        "settled": bool(settle),
        "average": int(average),
        "seconds": time.perf_counter() - t_all,
    }
    if detector == "yolo":
        out["weights"] = det.source
        out["num_threads"] = int(cfg.detector.num_threads)
    return out


def format_cameras(rep: dict, cfg: Any) -> str:
    """The ``mgbt eval --cameras`` report as a Markdown table (what docs/results.md, *Per camera
    preset*, quotes)."""

    def f(v, fmt: str = "{:.3f}") -> str:
        return "–" if v is None else fmt.format(v)

    names = list(cfg.class_names)
    head = ["camera", "frames", "boxes", "mAP50 ArIOU (± s.e.)", "rigid", "covered", "mAP50 IoU", "vs d415_640"]
    head += [f"AP {n}" for n in names] + ["angle err", "latency"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rep["cameras"]:
        per = r.get("ap50_ariou_per_class", {})
        cells = [
            f"`{r['camera']}`",
            str(r["frames"]),
            str(r["gt_boxes"]),
            f"**{f(r.get('map50_ariou'))}**" + (f" ± {r['map50_ariou_se']:.3f}" if r.get("map50_ariou_se") is not None else ""),
            f(r.get("map50_ariou_rigid")),
            f(r.get("map50_ariou_covered")),
            f(r.get("map50_iou")),
            f(r.get("map50_ariou_vs_d415_640"), "{:+.3f}"),
        ]
        cells += [f(per.get(n)) for n in names]
        cells += [f(r.get("angle_error_deg_median"), "{:.1f}°"), f(r.get("latency_ms_median"), "{:.1f} ms")]
        lines.append("| " + " | ".join(cells) + " |")
    lat = ", ".join(f"{k} {v:.1f} ms" for k, v in rep.get("latency_ms_by_resolution", {}).items())
    src = f"data sets under {rep['data']}" if rep.get("data") else f"{rep['scenes']} scenes of seed {rep['seed']} per preset"
    if rep.get("settled"):
        src = "settled " + src
    if rep.get("average", 1) > 1:
        src += f", each the mean of {rep['average']} looks"
    if rep.get("scale", 1.0) != 1.0:
        src += f", scaled {rep['scale']:g}"
    tail = f"{rep['detector']}" + (f" ({rep['weights']})" if rep.get("weights") else "")
    lines.append("")
    how = {"every": "; AP over every class a candidate reaches", "best": "; AP over each candidate's best class"}.get(rep.get("labels", ""), "")
    lines.append(f"{tail} on {src}{how}; detector latency by resolution (median): {lat or '–'}; {rep['seconds']:.0f} s")
    return "\n".join(lines)
