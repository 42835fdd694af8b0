"""``mgbt trace show``: replay a tick trace written by ``mgbt plan --trace-out``.

The text is the one ``mgbt plan --trace`` printed while planning
(:func:`mgbt.executive.trace.replay`); a problem with the file is one line naming it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mgbt.errors import MgbtError

__all__ = ["show_trace"]


def show_trace(path: Path, tick: int | None, frame: str | None) -> None:
    """``mgbt trace show``: print the ticks of a ``--trace-out`` file as ``--trace`` did."""
    from mgbt.executive.trace import read_trace, replay

    try:
        text = replay(read_trace(path), tick=tick, frame=frame)
    except MgbtError as exc:
        msg = str(exc)
        raise MgbtError(msg if msg.startswith(f"{path}:") else f"{path}: {msg}") from None
    sys.stdout.write(text)
