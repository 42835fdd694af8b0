"""``mgbt episode``: clear whole tables in closed loop in the simulator, and report how it went.

:func:`run` takes the command line's options and shows a progress bar; :func:`run_episodes`
plans with the executive (:class:`mgbt.executive.runner.Planner`) on the held-out scenes
the bench draws (:func:`mgbt.bench.synth_options`) and lets the simulator execute each plan
(:func:`mgbt.sim.physics.episode.run_episode`). The loop lives here, above the simulator,
because it ties the planner and the simulator together.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import typer

from mgbt.atomic import check_out_dir
from mgbt.errors import MgbtError

__all__ = ["EpisodeOptions", "run", "run_episodes", "render_episode_table"]


def run(
    *,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    scenes: int = 50,
    seed: int = 9100,
    detector: str | None = None,
    out: Path | None = None,
    viz: bool = False,
    json_: bool = False,
    kinds: str | None = None,
    tree: str | None = None,
    no_noise: bool = False,
    rerun: Path | None = None,
) -> None:
    """``mgbt episode`` with its command-line options: the episodes with a progress bar on
    stderr (a terminal only), then the table (or ``--json``) on stdout."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from mgbt.bench import parse_list
    from mgbt.sim.scene import KINDS

    opts = EpisodeOptions(
        scenes=scenes,
        seed=seed,
        detector=detector,
        config=config,
        overrides=list(overrides),
        tree=tree,
        kinds=parse_list(kinds, KINDS, "--kinds") if kinds else None,
        out=out,
        viz=viz,
        noise=not no_noise,
        rerun=rerun,
    )
    err = Console(stderr=True)
    columns = (TextColumn("episode"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), TextColumn("{task.description}"))
    with Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bar:
        task = bar.add_task("", total=scenes)

        def step(done: int, total: int, name: str) -> None:
            bar.update(task, completed=done, description=name)

        report = run_episodes(opts, progress=step)
    if json_:
        typer.echo(json.dumps(report, indent=2, allow_nan=False))
    else:
        console = Console()
        render_episode_table(report, console if console.is_terminal else Console(width=160))
    if out is not None:
        err.print(f"episodes: {Path(out) / 'episodes.json'}")


class EpisodeOptions:
    """What one ``mgbt episode`` run clears: which scenes, planned how, kept where."""

    def __init__(
        self,
        scenes: int = 50,
        seed: int = 9100,
        detector: str | None = None,
        config: Path | None = None,
        overrides: Sequence[str] = (),
        tree: str | None = None,
        kinds: Sequence[str] | None = None,
        out: Path | None = None,
        viz: bool = False,
        noise: bool = True,
        rerun: Path | None = None,
    ) -> None:
        self.scenes, self.seed, self.detector, self.config = int(scenes), int(seed), detector, config
        self.overrides, self.tree, self.kinds, self.out, self.viz, self.noise = list(overrides), tree, kinds, out, viz, noise
        self.rerun = rerun


def run_episodes(opts: EpisodeOptions, progress: Callable[[int, int, str], None] | None = None) -> dict:
    """Run ``opts.scenes`` episodes; the report dict (what ``--json`` prints)."""
    from mgbt.bench import synth_options
    from mgbt.config import load_config, resolve_tree_path, with_detector
    from mgbt.executive.runner import Planner
    from mgbt.sim.physics.episode import run_episode, summarise_episodes

    if opts.viz and opts.out is None:
        raise MgbtError("--viz: needs --out (the strips are written there)")
    if opts.out is not None:
        check_out_dir(opts.out)
    cfg = load_config(opts.config, with_detector(opts.overrides, opts.detector))
    # the tree as plan and bench find it: as given, beside the config, or in the package
    planner = Planner(cfg, resolve_tree_path(cfg, opts.config, opts.tree))
    synth = synth_options(opts.seed, cfg, opts.kinds, opts.noise)
    recording_3d = None
    if opts.rerun is not None:
        from mgbt.rerun_log import PlanRecording

        recording_3d = PlanRecording(opts.rerun)
    t0 = time.perf_counter()
    episodes = []
    try:
        for i in range(opts.scenes):
            ep = run_episode(i, synth, planner, cfg, out=opts.out, viz=opts.viz, rerun=recording_3d)
            episodes.append(ep)
            if progress is not None:
                progress(i + 1, opts.scenes, ep.name)
    finally:
        if recording_3d is not None:
            recording_3d.close()
    report = {
        "schema": "mgbt.episodes/v1",
        "command": f"mgbt episode --scenes {opts.scenes} --seed {opts.seed}" + (f" --detector {opts.detector}" if opts.detector else ""),
        "detector": cfg.detector.kind,
        "seed": opts.seed,
        **summarise_episodes(episodes),
        "seconds": round(time.perf_counter() - t0, 1),
        "per_episode": [
            {k: v for k, v in e.to_dict().items() if k != "attempts"} | {"actions": [a.action for a in e.attempts]}
            for e in episodes
        ],
    }
    if opts.out is not None:
        from mgbt.atomic import atomic_write

        atomic_write(Path(opts.out) / "episodes.json", json.dumps(report, indent=1, allow_nan=False) + "\n")
    return report


def render_episode_table(report: dict, console: Any) -> None:
    """The figures as a rich table."""
    from rich.table import Table

    def pct(x: float | None) -> str:
        return "—" if x is None else f"{100 * x:.1f}%"

    t = Table(title=f"mgbt episode: {report['episodes']} episodes, seed {report['seed']}, detector {report['detector']}")
    t.add_column("measure")
    t.add_column("value", justify="right")
    rows = [
        ("grasp success rate", f"{pct(report['grasp_success_rate'])} of {report['grasp_attempts']} grasps"),
        ("declutter rate", f"{pct(report['declutter_rate'])} ({report['objects_removed']}/{report['objects_present']} objects, "
         f"{report['towels_removed']}/{report['towels_present']} towels)"),
        ("towel drags", str(report["towel_drags"])),
        ("fell off the table", str(report["fell_off"])),
        ("pushes", f"{report['pushes']} ({pct(report['push_success_rate'])} moved their target)"),
        ("push then grasp", pct(report["push_then_grasp_rate"])),
        ("attempts", str(report["attempts"])),
        ("ends", ", ".join(f"{k} {v}" for k, v in report["ends"].items())),
        ("failures", ", ".join(f"{k} {v}" for k, v in report["failures"].items()) or "—"),
        ("s per attempt (p50 / p90)", f"{report['seconds_per_attempt']['p50']} / {report['seconds_per_attempt']['p90']}"),
        ("of it coming to rest (mean / p90)", f"{report['rest_seconds_per_attempt']['mean']} / {report['rest_seconds_per_attempt']['p90']}"),
        ("wall time", f"{report['seconds']} s"),
    ]
    for k, v in rows:
        t.add_row(k, v)
    console.print(t)
