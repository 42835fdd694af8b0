"""The ``mgbt`` command line (typer).

Heavy imports (torch, open3d, py_trees) happen inside the commands that need them, so
that ``mgbt --help`` stays fast. Every user error (a bad frame, config, tree, weights
file) is an :class:`~mgbt.errors.MgbtError`: one line on stderr, exit code 2.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import List, Optional

import typer

from mgbt.errors import EXIT_USAGE, MgbtError

app = typer.Typer(
    name="mgbt",
    help="Grasp planning for tables where rigid objects and towels lie mixed.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
config_app = typer.Typer(help="Show and check configurations.", no_args_is_help=True)
tree_app = typer.Typer(help="Show the behaviour tree.", no_args_is_help=True)
trace_app = typer.Typer(help="Replay tick traces.", no_args_is_help=True)
app.add_typer(config_app, name="config")
app.add_typer(tree_app, name="tree")
app.add_typer(trace_app, name="trace")

log = logging.getLogger("mgbt")

ConfigOpt = typer.Option(None, "--config", "-c", help="Config YAML (default: the packaged default.yaml).")
SetOpt = typer.Option(None, "--set", help="Override a config key: --set rigid.collision_threshold=80 (repeatable).")


def _fail(message: str) -> None:
    typer.echo(f"mgbt: error: {message}", err=True)
    raise typer.Exit(EXIT_USAGE)


def _not_built(what: str, issue: str) -> None:
    _fail(f"{what} is not built yet ({issue})")


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(message)s" if not verbose else "%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


@app.callback()
def _root(verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging on stderr.")) -> None:
    _setup_logging(verbose)


# ---------------------------------------------------------------------------- config
@config_app.command("show")
def config_show(config: Optional[Path] = ConfigOpt, set_: Optional[List[str]] = SetOpt) -> None:
    """Print the resolved config (file + overrides) as YAML."""
    from mgbt.config import dump_config, load_config

    cfg = load_config(config, set_ or [])
    typer.echo(dump_config(cfg), nl=False)


@config_app.command("check")
def config_check(config: Path = typer.Argument(..., help="Config YAML to validate.")) -> None:
    """Validate a config file; exit 2 with the key path on the first problem."""
    from mgbt.config import load_config

    load_config(config)
    typer.echo(f"{config}: ok")


# ---------------------------------------------------------------------------- plan
@app.command()
def plan(
    frames: List[Path] = typer.Argument(..., help="Frame files (mgbt.frame/v1 .npz) or folders of them."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    detector: Optional[str] = typer.Option(None, "--detector", help="yolo | labels (default: from the config)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write the plan JSON here (a folder for many frames)."),
    trace: bool = typer.Option(False, "--trace", help="Print the tree after every tick to stderr."),
    trace_out: Optional[Path] = typer.Option(None, "--trace-out", help="Write one JSON record per tick."),
    viz: Optional[Path] = typer.Option(None, "--viz", help="Draw the plan over the colour image (PNG)."),
) -> None:
    """Plan one grasp (or push) per frame and print the plan JSON (schema mgbt.plan/v1)."""
    from mgbt.config import load_config
    from mgbt.frame import load_frame

    overrides = list(set_ or [])
    if detector is not None:
        overrides.append(f"detector.kind={detector}")
    cfg = load_config(config, overrides)
    paths = _expand_frames(frames)
    loaded = [load_frame(p) for p in paths]
    del cfg, loaded, tree, out, trace, trace_out, viz
    _not_built("planning (the behaviour-tree executive)", "issue 5")


def _expand_frames(items: List[Path]) -> List[Path]:
    """Files as given; folders become their sorted ``*.npz``."""
    paths: List[Path] = []
    for item in items:
        if item.is_dir() and item.suffix != ".npz":  # "x.npz/" is a broken frame, not a folder
            found = sorted(item.glob("*.npz"))
            if not found:
                raise MgbtError(f"{item}: folder holds no .npz frames")
            paths.extend(found)
        else:
            paths.append(item)
    return paths


# ---------------------------------------------------------------------------- later issues
@app.command()
def synth(
    n: int = typer.Option(20, "--n", help="Number of frames."),
    seed: int = typer.Option(0, "--seed", help="Random seed (same seed, same frames)."),
    out: Path = typer.Option(Path("data/synth"), "--out", help="Output folder."),
) -> None:
    """Generate synthetic mixed scenes with ground truth (frames, YOLO-OBB and DOTA labels)."""
    del n, seed, out
    _not_built("synthetic scenes", "issue 3")


@app.command()
def train() -> None:
    """Train the rotated-box detector."""
    _not_built("detector training", "issue 6")


@app.command("eval")
def eval_() -> None:
    """Evaluate a detector on a data set (mAP by ArIOU and rotated IoU)."""
    _not_built("detector evaluation", "issue 6")


@app.command()
def bench() -> None:
    """Benchmark grasp outcomes on held-out synthetic scenes, with ablations."""
    _not_built("the benchmark", "issue 7")


@tree_app.command("show")
def tree_show() -> None:
    """Render the behaviour tree."""
    _not_built("tree rendering", "issue 5")


@trace_app.command("show")
def trace_show() -> None:
    """Replay a tick trace written by ``mgbt plan --trace-out``."""
    _not_built("trace replay", "issue 5")


def main() -> None:
    """Console entry point: user errors become one line and exit code 2.

    click (inside typer) already turns usage errors into exit code 2 and handles
    ``typer.Exit``; what reaches us here is our own :class:`MgbtError`.
    """
    try:
        app()
    except MgbtError as exc:
        typer.echo(f"mgbt: error: {exc}", err=True)
        sys.exit(EXIT_USAGE)
    except KeyboardInterrupt:
        typer.echo("mgbt: interrupted", err=True)
        sys.exit(130)
