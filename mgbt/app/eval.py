"""``mgbt eval``: score a detector on a data set, per camera preset (``--cameras``), or time
it (``--speed``), and print the figures.

The measuring is perception's on a data set (:func:`mgbt.perception.evaluate.evaluate_dataset`,
:func:`~mgbt.perception.evaluate.speed_report`) and the bench's per camera preset
(:func:`mgbt.bench.cameras.evaluate_cameras`, which draws the scenes in the simulator); this
module picks among them from the options, checks the options that only some of them take,
keeps the metrics in the model card (``--card``) and prints the table or the JSON.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import typer

from mgbt.errors import MgbtError

__all__ = ["run"]


def run(
    *,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    data: Path | None = None,
    split: str | None = None,
    detector: str | None = None,
    weights: Path | None = None,
    max_frames: int | None = None,
    latency_frames: int | None = None,
    card: bool = False,
    choose_thresholds: str | None = None,
    speed: bool = False,
    cameras: bool = False,
    camera: str | None = None,
    scenes: int = 100,
    seed: int = 777,
    sensor: str | None = None,
    scale: float = 1.0,
    settle: bool = False,
    average: int = 1,
    json_out: bool = False,
) -> None:
    """``mgbt eval`` with its command-line options (see its ``--help``)."""
    import json

    from mgbt.config import load_config
    from mgbt.perception.evaluate import evaluate_dataset, speed_report

    cfg = load_config(config, list(overrides))
    per_camera = cameras or camera is not None
    if settle and not per_camera:
        raise MgbtError("--settle: only with --cameras (a data set is scored as it was drawn; mgbt synth --settle draws settled ones)")
    if choose_thresholds is not None and (per_camera or speed):
        raise MgbtError("--choose-thresholds: only with --data (the thresholds are chosen on a data set's frames)")
    if average > 1 and not per_camera:
        raise MgbtError("--average: only with --cameras (a data set holds one frame of each scene)")
    if per_camera:
        from mgbt.bench.cameras import evaluate_cameras, format_cameras

        rep = evaluate_cameras(
            cfg, camera or "all", scenes, seed, detector or "yolo", weights,
            latency_frames=20 if latency_frames is None else latency_frames, scale=scale, sensor=sensor, data=data,
            split=split or "all", progress=lambda name, i, n: typer.echo(f"{name}: {i} frames", err=True) if i == n else None,
            settle=settle, average=average,
        )
        typer.echo(json.dumps(rep, sort_keys=True) if json_out else format_cameras(rep, cfg))
        return
    if speed:
        rep = speed_report(cfg, weights)
        if json_out:
            typer.echo(json.dumps(rep, sort_keys=True))
        else:
            for k, v in rep.items():
                typer.echo(f"{k}: {round(v, 3) if isinstance(v, float) else v}")
        return
    if data is None:
        raise MgbtError("eval: --data is required (or --speed)")
    kind = detector or "yolo"
    if card:  # checked before the evaluation: the card goes beside the weights
        from mgbt.atomic import check_out_file
        from mgbt.perception.weights import CARD_NAME, shipped_weights_path

        if kind != "yolo":
            raise MgbtError("--card: only for --detector yolo")
        wp = Path(weights or cfg.detector.weights or shipped_weights_path(cfg.detector.input, cfg.detector.angle_mode))
        check_out_file(wp.parent / CARD_NAME, "--card")
    res = evaluate_dataset(
        cfg, data, split or "val", kind, weights, max_frames, 50 if latency_frames is None else latency_frames,
        choose_thresholds=choose_thresholds,
    )
    if card:
        from mgbt.perception.weights import read_model_card, write_model_card

        wp = Path(res["weights"])
        entry = read_model_card(wp) or {}
        entry["test_metrics"] = res
        write_model_card(wp, entry)
    if json_out:
        typer.echo(json.dumps(res, sort_keys=True))
        return
    _print_eval(res, cfg)


def _print_eval(res: dict, cfg: Any) -> None:
    """The scores of a data set as a rich table (AP50 per class, by ArIOU and by IoU) and a
    line of the other figures."""
    from rich.console import Console
    from rich.table import Table

    def f(v: Any, fmt: str = "{:.3f}") -> str:
        return "-" if v is None else fmt.format(v)

    t = Table(title=f"{res['detector']} on {res['data']} ({res['split']}, {res['frames']} frames, {res['gt_boxes']} boxes)")
    t.add_column("class")
    t.add_column("AP50 ArIOU", justify="right")
    t.add_column("AP50 IoU", justify="right")
    for name in cfg.class_names:
        t.add_row(name, f(res["ap50_ariou_per_class"].get(name)), f(res["ap50_iou_per_class"].get(name)))
    t.add_row("[bold]mAP", f(res["map50_ariou"]), f(res["map50_iou"]))
    con = Console()
    con.print(t)
    con.print(
        f"mAP50 (ArIOU) {f(res['map50_ariou'])} ± {f(res.get('map50_ariou_se'))} (bootstrap s.e. over the frames"
        + ("; every class a candidate reaches" if res.get("labels") == "every" else "")
        + "); "
        f"covered mAP50 (ArIOU) {f(res.get('map50_ariou_covered'))}; "
        + (f"towel mAP50 (ArIOU) {f(res['map50_ariou_cloth'])}; " if "map50_ariou_cloth" in res else "")
        + f"at score >= {res['operating_threshold'] if 'operating_class_thresholds' not in res else 'each class threshold'}: "
        f"precision {f(res['precision_ariou'])}, recall {f(res['recall_ariou'])}, "
        f"median angle error {f(res['angle_error_deg_median'], '{:.2f}')} deg, "
        f"median centre error {f(res['center_error_px_median'], '{:.2f}')} px; "
        f"latency {f(res['latency_ms_median'], '{:.1f}')} ms/frame (median of {res['latency_frames']})"
    )
    if res.get("chosen_class_thresholds"):
        from mgbt.perception.thresholds import format_thresholds

        typer.echo(format_thresholds(res["chosen_class_thresholds"]))
