"""Atomic file writes: a reader (or a crash) sees a file's old content or its new one, never a mix.

Every result, checkpoint, tuned-gains and leaderboard file of the project is written through these functions:
the data goes to a temporary file in the destination's directory, is flushed and fsync'ed, and only then replaces
the destination (``os.replace``, atomic on POSIX); the directory is fsync'ed so the rename survives a power loss.
A write killed before its rename leaves its temporary file (``.<name>.<random>.tmp``); the next write of that name
removes those older than :data:`STALE_AFTER`. :func:`check_writable_dir` tells, before any work, whether an output
directory can be written at all.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

__all__ = ["STALE_AFTER", "check_writable_dir", "write_atomic", "write_atomic_many"]

STALE_AFTER = 60.0
"""Seconds after its last change when a temporary file of a write that never finished counts as left over."""

Data = str | bytes | Callable[[IO[str]], object]
"""What to write: text, bytes, or a function that writes text to an open file (e.g. ``lambda f: json.dump(x, f)``)."""


def _file_mode() -> int:
    """The mode ``open()`` would give a new file (``mkstemp`` makes 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def check_writable_dir(path: str | Path) -> None:
    """Raise OSError unless files can be written into the directory ``path``: it is a directory this process may
    write, or it does not exist yet and its nearest existing ancestor is one (the writes create it). Asks the
    system (``os.access``), then opens an anonymous temporary file there, which vanishes at once: a file system that
    refuses new files (``/proc``, read-only) says so even to root. The error's text names the problem (``... is a
    file, not a directory``, ``... is not writable``)."""
    path = Path(path)
    existing = next(p for p in [path, *path.parents] if p.exists() or p.is_symlink())
    if not existing.is_dir():
        what = "" if existing == path else f"{path} cannot be created: "
        raise NotADirectoryError(f"{what}{existing} is a file, not a directory")
    where = "" if existing == path else f" ({existing}, where it would be created)"
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(f"{path} is not writable{where}")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise PermissionError(f"{path} is not writable{where}: {err.strerror or err}") from None


def _remove_stale(path: Path) -> None:
    """Remove the temporary files of earlier writes of ``path`` that never finished (killed before the rename):
    the names ``mkstemp`` gives them, unchanged for :data:`STALE_AFTER` s (a write in progress changes its file)."""
    name = re.compile(re.escape(f".{path.name}.") + r"[a-z0-9_]{8}\.tmp")
    now = time.time()
    with os.scandir(path.parent) as entries:
        for entry in entries:
            try:
                if name.fullmatch(entry.name) and now - entry.stat(follow_symlinks=False).st_mtime > STALE_AFTER:
                    os.unlink(entry.path)
            except OSError:  # gone already, or not ours to remove
                pass


def _stage(path: Path, data: Data) -> Path:
    """A complete, fsync'ed temporary copy of the new ``path`` in its directory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _file_mode())
        binary = isinstance(data, bytes)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as f:
            if callable(data):
                data(f)
            else:
                f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def _sync_dir(directory: Path) -> None:
    if hasattr(os, "O_DIRECTORY"):
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_atomic_many(items: Sequence[tuple[str | Path, Data]]) -> list[Path]:
    """Write several files so that none changes unless all were written completely: every file is staged first,
    and only then do they replace the old ones. On a failure while staging, no file has changed and no temporary
    file is left. Returns the paths."""
    staged: list[tuple[Path, Path]] = []
    try:
        for path, data in items:
            path = Path(path)
            staged.append((_stage(path, data), path))
        for tmp, path in staged:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    for directory in {path.parent for _, path in staged}:
        _sync_dir(directory)
    return [path for _, path in staged]


def write_atomic(path: str | Path, data: Data) -> Path:
    """Write one file atomically (see the module docstring). Returns the path."""
    return write_atomic_many([(path, data)])[0]
