"""The body of ``mgbt synth``: data sets with a progress bar, fixtures, preview grids."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

from mgbt.atomic import check_out_dir, check_out_file
from mgbt.errors import MgbtError
from mgbt.sim.scene import KINDS, SceneParams

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config


def scene_params(cfg: "Config", tilt_max: float | None = None, camera: str | None = None) -> SceneParams:
    """:class:`SceneParams` from the config's ``sim`` section.

    ``camera`` (``--camera``; else ``sim.camera``) names a preset of :mod:`mgbt.sim.cameras`,
    which then replaces the camera keys (image size, focal length, height, tilt).
    """
    s = cfg.sim
    tilt = (float(s.tilt_deg[0]), float(s.tilt_deg[1]))
    if tilt_max is not None:
        tilt = (min(tilt[0], float(tilt_max)), float(tilt_max))
    base = SceneParams(
        width=int(s.image_width),
        height=int(s.image_height),
        focal_px=float(s.focal_px),
        focal_jitter=float(s.focal_jitter),
        camera_height_m=(float(s.camera_height_m[0]), float(s.camera_height_m[1])),
        tilt_deg=tilt,
        kind_weights=tuple((k, float(w)) for k, w in s.kind_weights.items()),
        hard_case_fraction=float(s.hard_case_fraction),
    )
    name = camera if camera is not None else s.camera
    if name is None:
        return base
    from mgbt.sim.cameras import preset_params

    return preset_params(name, base, tilt_max)


def sensor_of(cfg: "Config", camera: str | None = None, sensor: str | None = None) -> str:
    """The depth-sensor model: ``sensor`` (``--sensor``), else ``sim.sensor``, else the
    camera's own (a preset's, ``structured`` for the ``sim.*`` camera)."""
    from mgbt.sim.cameras import camera_preset, check_sensor

    if sensor is not None:
        return check_sensor(sensor)
    if cfg.sim.sensor is not None:
        return check_sensor(cfg.sim.sensor, "sim.sensor")
    name = camera if camera is not None else cfg.sim.camera
    return camera_preset(name).sensor if name is not None else "structured"


def _parse_kinds(kinds: str | None) -> tuple[str, ...] | None:
    if kinds is None:
        return None
    out = tuple(k.strip() for k in kinds.split(",") if k.strip())
    if not out:
        raise MgbtError("--kinds: give at least one scene kind")
    for k in out:
        if k not in KINDS:
            raise MgbtError(f"--kinds: unknown scene kind {k!r}; expected some of {', '.join(KINDS)}")
    return out


def default_fixture_dir() -> Path:
    """The source checkout's ``fixtures/`` (beside ``pyproject.toml``), else ``./fixtures``."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").exists() and (root / "fixtures").is_dir():
        return root / "fixtures"
    return Path("fixtures")


def default_workers() -> int:
    return 2 if (os.cpu_count() or 1) >= 2 else 1


def run_synth(
    cfg: "Config",
    *,
    n: int,
    seed: int,
    out: Path | None,
    val_fraction: float | None = None,
    kinds: str | None = None,
    preview: Path | None = None,
    preview_rows: int = 6,
    workers: int | None = None,
    fixtures: bool = False,
    noise: bool = True,
    write_frames: bool = True,
    tilt_max: float | None = None,
    camera: str | None = None,
    sensor: str | None = None,
    settle: bool = False,
) -> None:
    """What ``mgbt synth`` does (see its ``--help``)."""
    from rich.console import Console

    from mgbt.sim.dataset import SynthOptions, make_frame, restricted_params

    console = Console(stderr=True, soft_wrap=True)
    names = tuple(cfg.class_names)
    for needed in ("toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"):
        if needed not in names:
            raise MgbtError(f"config: classes: mgbt synth needs a class named {needed!r}")
    depth_range = float(cfg.detector.depth_range_m)
    # where things go, checked before any frame is drawn
    if preview is not None:
        check_out_file(preview, "--preview")

    if camera is not None:  # an unknown name is one line before anything is written
        from mgbt.sim.cameras import camera_preset

        camera_preset(camera)
    sensor_name = sensor_of(cfg, camera, sensor)
    if fixtures:
        if camera is not None or sensor is not None or settle:
            raise MgbtError("--fixtures: the fixtures have their own cameras and scenes; drop --camera / --sensor / --settle")
        from mgbt.sim.fixtures import FIXTURES, make_fixture, write_fixtures

        target = check_out_dir(out if out is not None else default_fixture_dir())
        t0 = time.perf_counter()
        paths = write_fixtures(target, class_names=names, covered_visible_fraction=cfg.sim.covered_visible_fraction)
        total = sum(p.stat().st_size for p in paths.values())
        for f in FIXTURES:
            p = paths[f.name]
            console.print(f"  {p}  {p.stat().st_size // 1024:5d} KiB  -> {f.branch}")
        console.print(
            f"wrote {len(paths)} fixtures ({total / 1e6:.2f} MB) and {target / 'README.md'} "
            f"in {time.perf_counter() - t0:.1f} s"
        )
        if preview is not None:
            from mgbt.sim.preview import write_preview

            frames = [make_fixture(f.name, names, cfg.sim.covered_visible_fraction) for f in FIXTURES[:preview_rows]]
            write_preview(preview, frames, names, depth_range, titles=[f.name for f in FIXTURES[:preview_rows]])
            console.print(f"preview: {preview}")
        return

    params = scene_params(cfg, tilt_max, camera)
    preset_name = camera if camera is not None else cfg.sim.camera
    kind_list = _parse_kinds(kinds)
    if kind_list is not None:
        params = restricted_params(params, kind_list)
    else:
        kind_list = tuple(k for k, w in params.kind_weights if w > 0)
    vf = cfg.sim.val_fraction if val_fraction is None else float(val_fraction)
    preview_only = preview is not None and out is None
    target = out if out is not None else Path("data/synth")
    opts = SynthOptions(
        out=str(target),
        seed=int(seed),
        params=params,
        kinds=kind_list,
        val_fraction=vf,
        noise=bool(noise and cfg.sim.depth_noise and sensor_name != "ideal"),
        class_names=names,
        covered_visible_fraction=float(cfg.sim.covered_visible_fraction),
        depth_range_m=depth_range,
        towel_cell_m=float(cfg.sim.towel_cell_m),
        write_frames=write_frames,
        sensor=sensor_name,
        camera=preset_name,
        settle=bool(settle),
    )

    if not preview_only:
        check_out_dir(target)
        _write_dataset(console, opts, n, workers if workers is not None else default_workers())

    if preview is not None:
        from mgbt.sim.preview import write_preview

        rows = min(preview_rows, n) if n > 0 else preview_rows
        frames = [make_frame(i, opts) for i in range(rows)]
        titles = [f"{i:06d} {f.scene.kind}{' hard' if f.scene.hard_case else ''}" for i, f in zip(range(rows), frames)]
        write_preview(preview, frames, names, depth_range, titles)
        console.print(f"preview of {rows} frames: {preview}")


def _write_dataset(console, opts, n: int, workers: int) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from mgbt.sim.dataset import generate_dataset

    out = Path(opts.out)
    columns = (
        TextColumn("[bold]synth[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    t0 = time.perf_counter()
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task("synth", total=n, rate="")
        done = {"n": 0}

        def on_frame(st: dict) -> None:
            if not st.get("skipped"):
                done["n"] += 1
            dt = time.perf_counter() - t0
            rate = f"{done['n'] / dt:.1f} fr/s" if dt > 0 and done["n"] else ""
            progress.update(task, advance=1, rate=rate)

        summary = generate_dataset(opts, n, workers=workers, on_frame=on_frame)
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(summary.kinds.items()))
    rate = f"[bold]{summary.rate:.2f} frames/s[/bold]" if summary.written else "nothing new to write"
    console.print(
        f"wrote {summary.written} frames to {out} ({summary.skipped} already there, skipped) in "
        f"{summary.seconds:.1f} s with {workers} worker{'s' if workers > 1 else ''}: {rate}"
    )
    if summary.written:
        bump = "n/a" if summary.median_bump is None else f"{summary.median_bump * 1000:.1f} mm"
        console.print(
            f"kinds: {kinds}; hard cases {summary.hard_cases}; {summary.labels} labelled objects; "
            f"covered objects in {100 * summary.covered_share:.0f}% of frames "
            f"({summary.covered_objects} objects, median bump {bump})"
        )
    console.print(f"data set: {out / 'data.yaml'}")
