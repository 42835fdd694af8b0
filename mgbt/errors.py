"""Errors that the command line turns into one line on stderr and exit code 2."""

from __future__ import annotations


class MgbtError(Exception):
    """A problem with what the user gave us (a file, a key, a value), not a bug.

    The message is one line and names the file and the problem; the CLI prints it
    as ``mgbt: error: <message>`` and exits with :data:`EXIT_USAGE`.
    """


class FrameError(MgbtError):
    """A frame file that is missing, unreadable or breaks the mgbt.frame/v1 table."""


class ConfigError(MgbtError):
    """A config file or ``--set`` override that is not valid."""


class TreeError(MgbtError):
    """A behaviour-tree file that cannot be loaded."""


class WeightsError(MgbtError):
    """A detector weights file that is missing or corrupt."""


def printable(text: str) -> str:
    """``text`` with its control characters (a newline in a --set value, in a YAML key) shown
    escaped, as Python writes them: one line whatever the message holds."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def one_line(text: object, limit: int | None = None) -> str:
    """``text`` (a message, an exception) on one printable line, as every error here is:
    runs of whitespace, newlines included, become one space; other control characters are
    escaped (:func:`printable`); past ``limit`` characters it ends in ``...``."""
    s = printable(" ".join(str(text).split()))
    if limit is not None and len(s) > limit:
        s = s[: max(limit - 3, 0)] + "..."
    return s


EXIT_USAGE = 2
"""Exit code of every error the input caused (this family, a usage error, a refused file)."""

EXIT_BUG = 1
"""Exit code of an internal error: ``mgbt: internal error (a bug, please report): ...``."""
