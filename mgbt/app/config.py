"""``mgbt config show`` and ``mgbt config check``: the resolved config, and whether a config
file (with the tree and the weights it names) is usable.

Loading and validating are :mod:`mgbt.config`'s (and the tree loader's): their errors are one
line with the key path. ``check`` adds what a loaded config cannot know by itself: that the
files it names are there.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import typer

from mgbt.errors import MgbtError

__all__ = ["check", "show"]


def show(*, config: Path | None = None, overrides: Sequence[str] = ()) -> None:
    """``mgbt config show``: the resolved config (file + overrides) as YAML on stdout."""
    # looked up in mgbt.config at call time (the tests replace dump_config there)
    from mgbt.config import dump_config, load_config

    cfg = load_config(config, list(overrides))
    typer.echo(dump_config(cfg), nl=False)


def check(config: Path) -> None:
    """``mgbt config check``: validate a config file, the tree file and the weights it names;
    an :class:`~mgbt.errors.MgbtError` with the key path on the first problem, else ``<file>: ok``."""
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.loader import load_tree

    cfg = load_config(config)
    tree = resolve_tree_path(cfg, config)
    if not tree.is_file():
        raise MgbtError(f"{config}: planner.tree: {cfg.planner.tree}: no such tree file (looked beside the config and in the package's trees/)")
    load_tree(tree)  # its own one-line errors name the tree file
    weights = cfg.detector.weights
    if weights is not None and not Path(weights).is_file():
        raise MgbtError(f"{config}: detector.weights: {weights}: no such file")
    typer.echo(f"{config}: ok")
