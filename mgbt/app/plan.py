"""``mgbt plan``: plan one grasp (or push) per frame, file, folder or ROS bag.

:func:`run` takes the options as the command line gives them (:mod:`mgbt.cli` only declares
them) and :func:`run_plan` does the work, callable from tests. Every user error is an
:class:`~mgbt.errors.MgbtError` (one line, exit code 2); stdout carries only the plan JSON;
everything else goes through ``logging`` to stderr.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import FrameError, MgbtError

log = logging.getLogger("mgbt.plan")

__all__ = ["PlanOptions", "expand_frames", "run", "run_plan"]


@dataclass
class PlanOptions:
    """What one ``mgbt plan`` run plans and where its outputs go."""

    frames: list[Path]
    config: Path | None = None
    overrides: Sequence[str] = ()
    tree: str | None = None
    detector: str | None = None
    out: Path | None = None
    trace: bool = False
    trace_out: Path | None = None
    viz: Path | None = None
    rerun: Path | None = None  # a .rrd 3D log of every frame's run (mgbt/rerun_log.py)
    recording: Any = None  # mgbt.recordings.RecordingOptions for ROS bags (topics, --every, --at, --average)
    average: int = 1  # each plan from the mean of this many consecutive frames (mgbt.frame.average_frames)


def run(
    frames: Sequence[Path],
    *,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    tree: str | None = None,
    detector: str | None = None,
    out: Path | None = None,
    trace: bool = False,
    trace_out: Path | None = None,
    viz: Path | None = None,
    rerun: Path | None = None,
    depth_topic: str | None = None,
    color_topic: str | None = None,
    info_topic: str | None = None,
    every: int = 1,
    at: float | None = None,
    average: int = 1,
    mask: Path | None = None,
    workspace: str | None = None,
) -> int:
    """``mgbt plan`` with its command-line options; the exit code (0, or 2 when a frame was bad).

    Folders among ``frames`` become their frames (:func:`expand_frames`); the ROS bag options
    (topics, ``every``, ``at``) and ``average`` go to :class:`mgbt.recordings.RecordingOptions`;
    ``mask`` and ``workspace`` are the config's ``workspace.mask`` and ``workspace.polygon_px``
    for every frame (they win over ``overrides``: they come last).
    """
    from mgbt.recordings import RecordingOptions

    opts = PlanOptions(
        frames=expand_frames(frames),
        config=config,
        overrides=list(overrides) + workspace_overrides(mask, workspace),
        tree=tree,
        detector=detector,
        out=out,
        trace=trace,
        trace_out=trace_out,
        viz=viz,
        rerun=rerun,
        recording=RecordingOptions(depth_topic, color_topic, info_topic, every=every, at=at, average=average),
        average=average,
    )
    return run_plan(opts)


def expand_frames(items: Sequence[Path]) -> list[Path]:
    """Files as given; folders become their sorted ``*.npz``."""
    paths: list[Path] = []
    for item in items:
        if item.is_dir() and item.suffix != ".npz" and not (item / "metadata.yaml").is_file():  # "x.npz/" is a broken frame; a ROS 2 bag is a recording
            found = sorted(item.glob("*.npz"))
            if not found:
                raise MgbtError(f"{item}: folder holds no .npz frames")
            paths.extend(found)
        else:
            paths.append(item)
    return paths


def _out_is_dir(out: Path, many: bool) -> bool:
    """Whether ``--out`` names a folder: an existing one, or a new path without a suffix (or with
    a trailing slash), and always with several plans."""
    if out.exists():
        return out.is_dir()
    return many or out.suffix == "" or str(out).endswith(("/", "\\"))


def workspace_overrides(mask: Path | None, workspace: str | None) -> list[str]:
    """The config overrides of ``--mask`` and ``--workspace``.

    Raises:
        MgbtError: one line: a mask the mask reader refuses, a polygon that is none.
    """
    import json

    from mgbt.config import workspace_polygon_override

    out = []
    if mask is not None:
        from mgbt.frame.maskfile import read_mask_file

        try:  # the mask reader's own checks, here once before any frame, as frame pack --mask
            read_mask_file(mask)
        except ValueError as exc:
            raise MgbtError(f"--mask: {mask}: {exc}") from None
        out.append(f"workspace.mask={json.dumps(str(Path(mask).resolve()))}")
    if workspace is not None:
        try:
            out.append(workspace_polygon_override(workspace))
        except ValueError as exc:
            raise MgbtError(f"--workspace {workspace[:80]}: {exc}") from None
    return out


def run_plan(opts: PlanOptions) -> int:
    """Plan every frame; returns the exit code (0, or 2 when a frame was bad)."""
    from mgbt.atomic import check_out_dir
    from mgbt.config import load_config, resolve_tree_path, with_detector
    from mgbt.executive.runner import Planner
    from mgbt.executive.trace import Tracer
    from mgbt.plan import InputFiles, check_output_path, write_text_atomic
    from mgbt.recordings import is_recording

    cfg = load_config(opts.config, with_detector(opts.overrides, opts.detector))
    tree_path = resolve_tree_path(cfg, opts.config, opts.tree)
    paths = list(opts.frames)
    recordings = [p for p in paths if is_recording(p)]
    n_avg = int(opts.average)
    files = len(paths) - len(recordings)
    if n_avg < 1:
        raise MgbtError(f"--average: expected at least 1, got {n_avg}")
    if files % n_avg:
        raise MgbtError(f"--average {n_avg}: {files} frame files is not a multiple of {n_avg} "
                        f"(each plan is the mean of {n_avg} consecutive files)")
    plans = files // n_avg + len(recordings)  # a recording's count is not known yet
    many = plans > 1 or bool(recordings)  # a recording is many frames: JSON lines, or an --out folder
    inputs = InputFiles(paths)

    # where things go (checked before any work, never over an input)
    out_dir = None
    if opts.out is not None:
        if many and opts.out.exists() and not opts.out.is_dir():
            raise MgbtError(f"{opts.out}: --out with several frames needs a folder, and this is a file (one plan would overwrite the other)")
        if _out_is_dir(opts.out, many):
            out_dir = opts.out
            check_out_dir(out_dir, "--out", make=False)
        else:
            check_output_path(opts.out, inputs, "plan")
    viz_dir = None
    if opts.viz is not None:
        if many or (opts.viz.exists() and opts.viz.is_dir()):
            viz_dir = opts.viz
            if viz_dir.suffix.lower() == ".png" and not viz_dir.is_dir():
                raise MgbtError(f"{viz_dir}: with several frames --viz needs a folder, not a .png file")
            check_out_dir(viz_dir, "--viz", make=False)
        else:
            if opts.viz.suffix.lower() != ".png":
                raise MgbtError(f"{opts.viz}: --viz writes a PNG; give a .png file name")
            check_output_path(opts.viz, inputs, "picture")
    if opts.trace_out is not None:
        check_output_path(opts.trace_out, inputs, "trace")
    _check_outputs_distinct(opts, [p for p in paths if p not in recordings], inputs, out_dir, viz_dir)

    planner = Planner(cfg, tree_path)
    recording_3d = None
    if opts.rerun is not None:
        from mgbt.rerun_log import PlanRecording

        check_output_path(opts.rerun, inputs, "3D log")
        recording_3d = PlanRecording(opts.rerun)
    sink = _TraceSink(opts.trace_out) if opts.trace_out is not None else None
    tracer = Tracer(tree_name=planner.tree.name, echo=opts.trace, sink=sink) if (opts.trace or sink) else None

    bad = total = 0
    progress = _progress(many and out_dir is not None, None if recordings else plans)
    try:
        for stem, load, stamp in _frame_items(paths, recordings, opts.recording, n_avg):
            total += 1
            try:
                frame = load()
                if tracer is not None and tracer.echo and many:
                    logging.getLogger("mgbt.trace").info("== %s", frame.name)
                run = planner.run(frame, tracer=tracer)
            except FrameError as exc:  # a bad file, or e.g. --detector labels on a frame without ground truth
                if plans == 1 and not recordings:
                    raise
                log.error("mgbt: error: %s", exc)
                bad += 1
                progress.advance()
                continue
            plan = run.plan
            if stamp is not None:
                plan.body["stamp"] = stamp  # seconds from the recording's start
            if out_dir is not None:
                target = out_dir / f"{stem}.plan.json"
                check_output_path(target, inputs, "plan")
                write_text_atomic(target, plan.to_json())
            elif opts.out is not None:
                write_text_atomic(opts.out, plan.to_json())
            elif many:
                sys.stdout.write(plan.to_json(indent=None) + "\n")
                sys.stdout.flush()
            else:
                sys.stdout.write(plan.to_json())
                sys.stdout.flush()
            if opts.viz is not None:
                from mgbt.viz import draw_plan, write_png

                target = (viz_dir / f"{stem}.png") if viz_dir is not None else opts.viz
                check_output_path(target, inputs, "picture")
                write_png(target, draw_plan(frame, run, cfg))
            if recording_3d is not None:
                recording_3d.log_run(stem, run, cfg)
            progress.advance()
    finally:
        progress.close()
        if recording_3d is not None:
            recording_3d.close()
        if sink is not None:
            sink.finish()  # also after an error: the trace of what ran is what one wants then
    if out_dir is not None:
        log.info("wrote %d plans to %s", total - bad, out_dir)
    if bad:
        log.error("mgbt: error: %d of %d frames could not be planned", bad, total)
        return 2
    return 0


def _frame_items(paths: list[Path], recordings: list[Path], rec_opts: Any, average: int = 1) -> Any:
    """(output stem, loader, stamp) per plan: a frame file, or each picked frame of a recording
    (stem ``rec.bag@12.345s``); with ``average`` > 1, each run of that many consecutive frame
    files (stem: the first's), and a recording's runs of that many frames, averaged
    (:func:`mgbt.frame.average_frames`). A recording that cannot be read is raised at once when
    it is the only input, else a loader that raises its error (reported, the others go on)."""
    from dataclasses import replace

    from mgbt.frame import average_frames, load_frame
    from mgbt.recordings import RecordingOptions, read_recording

    rec_opts = replace(rec_opts or RecordingOptions(), average=average)
    run: list[Path] = []
    for path in paths:
        if path not in recordings:
            run.append(path)
            if len(run) == average:
                group, run = tuple(run), []
                yield Path(group[0]).stem, (lambda g=group: average_frames([load_frame(p) for p in g])), None
            continue
        try:
            for item in read_recording(path, rec_opts):
                yield item.source, item.load, item.stamp
        except FrameError as exc:
            if len(paths) == 1:
                raise

            def fail(e: FrameError = exc) -> Any:
                raise e

            yield Path(path).name, fail, None


def _check_outputs_distinct(
    opts: PlanOptions, paths: list[Path], inputs: Any, out_dir: Path | None, viz_dir: Path | None
) -> None:
    """No output over an input or another output, checked before any work: --out, --viz and
    --trace-out name different files, no per-frame file in an output folder is an input, and
    no two different frames write the same ``<stem>.plan.json`` / ``<stem>.png``."""
    from mgbt.plan import same_file

    singles = [(opts.out if out_dir is None else None, "--out"), (opts.viz if viz_dir is None else None, "--viz"),
               (opts.trace_out, "--trace-out")]
    singles = [(Path(p), flag) for p, flag in singles if p is not None]
    for i, (a, fa) in enumerate(singles):
        for b, fb in singles[i + 1 :]:
            if same_file(a, b):
                raise MgbtError(f"{a}: {fa} and {fb} name the same file; give each its own")
    if out_dir is None and viz_dir is None:
        return
    from mgbt.plan import check_output_path

    seen: dict[str, Path] = {}
    for p in paths:
        stem = Path(p).stem
        if out_dir is not None:  # before any work, not when the loop gets there
            check_output_path(out_dir / f"{stem}.plan.json", inputs, "plan")
        if viz_dir is not None:
            check_output_path(viz_dir / f"{stem}.png", inputs, "picture")
        first = seen.setdefault(stem, Path(p))
        if first != Path(p) and not same_file(first, Path(p)):
            where = out_dir if out_dir is not None else viz_dir
            raise MgbtError(
                f"{where}: {first} and {p} would write the same {stem}.* output file; give the frames distinct names"
            )


class _TraceSink:
    """JSON lines streamed to a temporary file beside the target, moved into place at the
    end (memory stays flat over many frames; readers never see half a file)."""

    def __init__(self, target: Path) -> None:
        import os
        import secrets

        self.target = Path(target)
        parent = self.target.parent if str(self.target.parent) else Path(".")
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.tmp = parent / f".{self.target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
            self.fh = open(self.tmp, "w", encoding="utf-8")
            self.written = False
        except OSError as exc:
            raise MgbtError(f"{self.target}: cannot write the trace ({exc.__class__.__name__})") from None

    def write(self, text: str) -> None:
        self.written = True
        self.fh.write(text)

    def flush(self) -> None:
        pass

    def finish(self) -> None:
        """Move the trace into place; a run that traced no tick at all (its only frame
        could not be read) leaves no file."""
        import os

        try:
            self.fh.flush()
            os.fsync(self.fh.fileno())
            self.fh.close()
            if self.written:
                os.replace(self.tmp, self.target)
        except OSError as exc:
            raise MgbtError(f"{self.target}: cannot write the trace ({exc.__class__.__name__})") from None
        finally:
            if self.tmp.exists():
                self.tmp.unlink()


class _NoProgress:
    """The progress of a run that shows none (one plan, or plans on stdout)."""

    def advance(self) -> None:
        pass

    def close(self) -> None:
        pass


class _RichProgress:
    """A bar on stderr (only on a terminal; gone when done) while plans go to an --out folder."""

    def __init__(self, total: int | None) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("planning"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=console,
            transient=True,
            disable=not console.is_terminal,
        )
        self.task = self.progress.add_task("plan", total=total)
        self.progress.start()

    def advance(self) -> None:
        self.progress.advance(self.task)

    def close(self) -> None:
        self.progress.stop()


def _progress(show: bool, total: int | None) -> Any:
    """A bar when ``show``, else nothing; ``total`` None: not known yet (a recording)."""
    return _RichProgress(total) if show else _NoProgress()
