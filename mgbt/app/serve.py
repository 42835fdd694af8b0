"""``mgbt serve``: plans over HTTP.

The server (its routes, the one planner loaded once, the clean stop on SIGINT / SIGTERM) is
:func:`mgbt.serve.run_server`; this module hands it the command line's options.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

__all__ = ["run"]


def run(
    *,
    host: str | None = None,
    port: int | None = None,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    tree: str | None = None,
    rerun: Path | None = None,
) -> int:
    """``mgbt serve`` with its command-line options; the exit code when the server stops."""
    from mgbt.serve import run_server

    return run_server(host=host, port=port, config=config, overrides=list(overrides), tree=tree, rerun=rerun)
