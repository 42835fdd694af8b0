"""Atomic file writes: a reader never sees half a file.

Everything mgbt writes (frames, plans, traces' neighbours, data-set files, weights, model
cards, bench reports) goes through :func:`atomic_open`: a temporary file beside the target,
flushed and fsynced, then ``os.replace`` over it. An interrupted write leaves the old file,
or nothing, and no temporary file. A symbolic link is written through (its target replaced);
a device, FIFO or socket is refused (:func:`regular_target`), never replaced by a file.
"""

from __future__ import annotations

import errno
import os
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO, Iterator


def _temp_name(path: Path) -> Path:
    return path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def regular_target(path: str | os.PathLike) -> Path:
    """Where a write to ``path`` lands: a symbolic link's target (as any tool writes through a
    link), which must be a regular file or nothing yet.

    Raises:
        OSError: ``path`` is (or links to) a device, FIFO or socket: renaming a new file over
        it would replace the node itself (``/dev/null`` made a file), and writing into it
        would not be a whole file.
    """
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    if target.exists() and not target.is_file() and not target.is_dir():
        raise OSError(errno.EINVAL, "not a regular file (a device, FIFO or socket); give a file name")
    return target


def nearest_existing(path: str | os.PathLike) -> Path | None:
    """``path`` itself if it exists, else its nearest existing parent (where making the
    folders down to it would start); None when nothing of it exists."""
    p = Path(path)
    return next((q for q in [p, *p.parents] if q.exists()), None)


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable where the platform allows it."""
    try:
        dfd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


@contextmanager
def atomic_open(path: str | os.PathLike, make_parents: bool = False) -> Iterator[BinaryIO]:
    """Open ``path`` for binary writing, atomically: the file appears whole when the block ends.

    Raises:
        OSError: the temporary file cannot be made or written (callers name the file).
    """
    target = regular_target(path)
    directory = target.parent if str(target.parent) else Path(".")
    if make_parents:
        directory.mkdir(parents=True, exist_ok=True)
    # the temporary file's name is known before it exists, so that an interrupt at any point
    # (even between os.open returning and the name being kept) finds it and removes it
    tmp: Path | None = None
    try:
        for _ in range(100):
            tmp = _temp_name(target)
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # 0o666 less the umask, like any file
                break
            except FileExistsError:
                tmp = None  # someone else's: never removed
        else:
            raise FileExistsError(f"{target}: cannot create a temporary file beside it")
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        tmp = None
    except BaseException:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise
    _fsync_dir(directory)


def atomic_write(path: str | os.PathLike, data: str | bytes, make_parents: bool = False) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically."""
    with atomic_open(path, make_parents=make_parents) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)


def _probe(folder: Path, flag: str) -> None:
    """Create and remove a file in ``folder``: the only test that also holds for root and
    for read-only file systems (``os.access`` says yes to root everywhere)."""
    import tempfile

    from mgbt.errors import MgbtError

    try:
        fd, tmp = tempfile.mkstemp(prefix=".mgbt-probe-", dir=folder)
    except OSError as exc:
        raise MgbtError(f"{folder}: {flag}: not writable ({exc.strerror or type(exc).__name__})") from None
    os.close(fd)
    os.unlink(tmp)


def check_out_dir(out: str | os.PathLike, flag: str = "--out", make: bool = True) -> Path:
    """``out`` made (if needed) and writable, before any work starts; with ``make=False`` a
    folder not there yet is only checked to be makeable (its nearest existing parent a
    writable folder), so that a run refused later leaves nothing behind.

    Raises:
        MgbtError: ``"<out>: --out: <problem>"``: a file is there, it cannot be made, or
        nothing can be written in it.
    """
    from mgbt.errors import MgbtError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise MgbtError(f"{out}: {flag}: exists and is not a folder")
    if not make and not out.exists():
        anc = nearest_existing(out.absolute())
        if anc is not None and not anc.is_dir():
            raise MgbtError(f"{out}: {flag}: cannot be made ({anc} is a file)")
        if anc is not None and not os.access(anc, os.W_OK | os.X_OK):
            raise MgbtError(f"{out}: {flag}: cannot be made ({anc} is not writable)")
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MgbtError(f"{out}: {flag}: cannot be made ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise MgbtError(f"{out}: {flag}: not writable")
    _probe(out, flag)
    return out


def check_out_file(path: str | os.PathLike, flag: str = "--out") -> Path:
    """A file can be written at ``path`` (its folder made if needed), before any work starts.

    Raises:
        MgbtError: ``"<path>: --out: <problem>"``: a folder is there, or its folder cannot be
        made or written.
    """
    from mgbt.errors import MgbtError

    path = Path(path)
    if path.is_dir():
        raise MgbtError(f"{path}: {flag}: is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    check_out_dir(parent, flag)
    return path
