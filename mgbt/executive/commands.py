"""The bodies of ``mgbt plan``, ``mgbt tree show`` and ``mgbt trace show``.

Kept apart from :mod:`mgbt.cli` (which only declares the options) so that the command
line stays fast to import and these functions can be called from tests. Every user
error is an :class:`~mgbt.errors.MgbtError` (one line, exit code 2); stdout carries only
the requested output (plan JSON, a rendered tree, a replayed trace); everything else goes
through ``logging`` to stderr.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import FrameError, MgbtError

log = logging.getLogger("mgbt.plan")


@dataclass
class PlanOptions:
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


def _out_is_dir(out: Path, many: bool) -> bool:
    if out.exists():
        return out.is_dir()
    return many or out.suffix == "" or str(out).endswith(("/", "\\"))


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
    def advance(self) -> None:
        pass

    def close(self) -> None:
        pass


class _RichProgress:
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
    return _RichProgress(total) if show else _NoProgress()


# ----------------------------------------------------------------------------- tree show

FORMATS = ("unicode", "dot", "svg", "png")


def _labelled_shadow(tree: Any) -> Any:
    """A copy of the tree whose leaves read ``name (Type)`` where the two differ."""
    from mgbt.executive.trace import node_kind, shadow_tree

    nodes = []
    for node in tree.nodes:
        kind, memory = node_kind(node)
        name = node.name
        if node.mgbt.kind == "leaf" and node.mgbt.explicit_name and node.name != node.mgbt.tag:
            name = f"{node.name} ({node.mgbt.tag})"
        nodes.append(
            {"name": name, "kind": kind, "memory": memory, "depth": node.mgbt.path.count("/"), "status": "INVALID"}
        )
    root, _ = shadow_tree(nodes)
    return root


def show_tree(config: Path | None, overrides: Sequence[str], tree: str | None, fmt: str, out: Path | None) -> None:
    """``mgbt tree show``: the tree as text, graphviz dot, or an SVG / PNG picture."""
    import py_trees

    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.loader import load_tree
    from mgbt.plan import write_text_atomic

    if fmt not in FORMATS:
        raise MgbtError(f"--format {fmt}: unknown format (known: {', '.join(FORMATS)})")
    cfg = load_config(config, list(overrides))
    loaded = load_tree(resolve_tree_path(cfg, config, tree))
    shadow = _labelled_shadow(loaded)
    if fmt == "unicode":
        text = f"{loaded.path} ({loaded.main_id})\n" + py_trees.display.unicode_tree(shadow)
        _emit(text, out)
        return
    graph = py_trees.display.dot_tree(shadow)
    _plain_labels(graph)
    if fmt == "dot":
        _emit(graph.to_string(), out)
        return
    target = out if out is not None else Path(f"{loaded.path.stem}.{fmt}")
    if target.suffix.lower() != f".{fmt}":
        raise MgbtError(f"{target}: --format {fmt} writes a .{fmt} file")
    try:
        data = graph.create(prog="dot", format=fmt)
    except FileNotFoundError:
        raise MgbtError("graphviz's 'dot' is not installed (apt-get install graphviz)") from None
    except Exception as exc:  # pydot wraps dot's failures in generic exceptions
        raise MgbtError(f"graphviz could not render the tree ({' '.join(str(exc).split())[:200]})") from None
    write_text_atomic(target, data)
    log.info("wrote %s", target)


def _plain_labels(graph: Any) -> None:
    """Drop py_trees' memory glyph (most graphviz fonts lack it) and the ``*`` it appends
    to repeated names from the labels; the node shapes already tell the types apart."""
    import re

    for node in graph.get_nodes():
        label = node.get_label()
        if not label:
            continue
        quoted = label.startswith('"') and label.endswith('"')
        text = label[1:-1] if quoted else label
        text = re.sub(r"^[^\w(]+\s", "", text)
        text = re.sub(r"\*+($|\\n)", r"\1", text)
        node.set_label(f'"{text}"' if quoted else text)


def _emit(text: str, out: Path | None) -> None:
    from mgbt.plan import write_text_atomic

    if out is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
    else:
        write_text_atomic(out, text)
        log.info("wrote %s", out)


# ----------------------------------------------------------------------------- trace show


def show_trace(path: Path, tick: int | None, frame: str | None) -> None:
    """``mgbt trace show``: print the ticks of a ``--trace-out`` file as ``--trace`` did."""
    from mgbt.executive.trace import read_trace, replay

    try:
        text = replay(read_trace(path), tick=tick, frame=frame)
    except MgbtError as exc:
        msg = str(exc)
        raise MgbtError(msg if msg.startswith(f"{path}:") else f"{path}: {msg}") from None
    sys.stdout.write(text)
