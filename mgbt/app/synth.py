"""``mgbt synth``: synthetic data sets with a progress bar, the committed fixtures, preview grids.

:func:`run` takes the command line's options (the image size becomes config overrides),
:func:`run_synth` does the work on a loaded config. The scenes themselves are drawn by the
simulator (:mod:`mgbt.sim.dataset`, :mod:`mgbt.sim.fixtures`); this module decides where
they go and what the console shows.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from mgbt.atomic import check_out_dir, check_out_file
from mgbt.errors import MgbtError
from mgbt.sim.from_config import scene_params, sensor_of
from mgbt.sim.scene import KINDS
from mgbt.sim.world_records import WorldOptions

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["run", "run_synth", "default_fixture_dir", "default_workers"]


def run(
    *,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    n: int = 20,
    seed: int = 0,
    out: Path | None = None,
    val_fraction: float | None = None,
    kinds: str | None = None,
    preview: Path | None = None,
    preview_rows: int = 6,
    workers: int | None = None,
    fixtures: bool = False,
    no_noise: bool = False,
    no_frames: bool = False,
    width: int | None = None,
    height: int | None = None,
    tilt_max: float | None = None,
    camera: str | None = None,
    sensor: str | None = None,
    settle: bool = False,
    appearance: str | None = None,
    preview_real: Path | None = None,
    distractors: int = 0,
    beyond_table: bool = False,
    label_towels: bool = False,
) -> None:
    """``mgbt synth`` with its command-line options: ``--width`` / ``--height`` become
    ``sim.image_width`` / ``sim.image_height`` overrides (a ``--camera`` preset fixes the size,
    so not both), then :func:`run_synth` on the config."""
    from mgbt.config import load_config

    overrides = list(overrides)
    if camera is not None and (width is not None or height is not None):
        raise MgbtError("--width/--height: a --camera preset fixes the image size")
    if width is not None:
        overrides.append(f"sim.image_width={width}")
    if height is not None:
        overrides.append(f"sim.image_height={height}")
    cfg = load_config(config, overrides)
    run_synth(
        cfg,
        n=n,
        seed=seed,
        out=out,
        val_fraction=val_fraction,
        kinds=kinds,
        preview=preview,
        preview_rows=preview_rows,
        workers=workers,
        fixtures=fixtures,
        noise=not no_noise,
        write_frames=not no_frames,
        tilt_max=tilt_max,
        camera=camera,
        sensor=sensor,
        settle=settle,
        appearance=appearance,
        preview_real=preview_real,
        distractors=distractors,
        beyond_table=beyond_table,
        label_towels=label_towels,
    )


def _parse_kinds(kinds: str | None) -> tuple[str, ...] | None:
    """``--kinds a,b``: the scene kinds, checked against :data:`mgbt.sim.scene.KINDS`; None: all."""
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
    root = Path(__file__).resolve().parents[2]  # mgbt/app/synth.py -> the checkout
    if (root / "pyproject.toml").exists() and (root / "fixtures").is_dir():
        return root / "fixtures"
    return Path("fixtures")


def default_workers() -> int:
    """Two worker processes where there are two cores (drawing is CPU-bound; more did not pay)."""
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
    appearance: str | None = None,
    preview_real: Path | None = None,
    distractors: int = 0,
    beyond_table: bool = False,
    label_towels: bool = False,
) -> None:
    """What ``mgbt synth`` does (see its ``--help``)."""
    from rich.console import Console

    from mgbt.sim.dataset import SynthOptions, make_frame, restricted_params

    console = Console(stderr=True, soft_wrap=True)
    names = tuple(cfg.class_names)
    for needed in ("toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"):
        if needed not in names:
            raise MgbtError(f"config: classes: mgbt synth needs a class named {needed!r}")
    if label_towels and "towel" not in names:  # the towel class goes last: the five keep their ids
        names = names + ("towel",)
    if distractors < 0:
        raise MgbtError(f"--distractors: expected 0 or more, got {distractors}")
    world = WorldOptions(distractors=int(distractors), beyond_table=bool(beyond_table))
    depth_range = float(cfg.detector.depth_range_m)
    # where things go, checked before any frame is drawn
    if preview is not None:
        check_out_file(preview, "--preview")
    if preview_real is not None and preview is None:
        raise MgbtError("--preview-real: give --preview too (the comparison is written beside it)")

    if camera is not None:  # an unknown name is one line before anything is written
        from mgbt.sim.cameras import camera_preset

        camera_preset(camera)
    sensor_name = sensor_of(cfg, camera, sensor)
    from mgbt.sim.appearance import parse_appearance

    try:
        looks = parse_appearance(appearance)
    except ValueError as e:
        raise MgbtError(str(e)) from None
    if fixtures:
        if camera is not None or sensor is not None or settle or looks.on:
            raise MgbtError(
                "--fixtures: the fixtures have their own cameras and scenes; drop --camera / --sensor / --settle / --appearance"
            )
        if world.any or label_towels:
            raise MgbtError("--fixtures: the fixtures have their own scenes; drop --distractors / --beyond-table / --label-towels")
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
        appearance=looks,
        world=world,
        label_towels=bool(label_towels),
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
        if preview_real is not None:  # synthetic colour beside real cameras' (docs/simulator.md#appearance)
            from mgbt.sim.preview import real_frame_rgbs, write_comparison

            side = Path(preview).with_name(Path(preview).stem + "_vs_real.png")
            write_comparison(side, [(t, f.render.rgb) for t, f in zip(titles, frames)], real_frame_rgbs(preview_real))
            console.print(f"beside the real frames of {preview_real}: {side}")


def _write_dataset(console: Any, opts: Any, n: int, workers: int) -> None:
    """Draw ``n`` frames into ``opts.out`` with ``workers`` processes, a progress bar and a summary."""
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
