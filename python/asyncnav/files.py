"""Files written whole: to a temporary sibling, then renamed over the target.

A process stopped mid-write (a killed experiment, a full disk, an exception in the writer)
leaves the previous file, or none, never half of a new one; the temporary file is removed on
failure. Temporary names are unique, so two processes writing the same target do not write
into each other's temporary file (the last rename wins).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO


def write_atomically(
    path: str | Path, write: Callable[[IO[bytes]], object], *, durable: bool = False
) -> Path:
    """Call ``write(f)`` on a binary file open on a temporary sibling of ``path``, then rename
    it over ``path`` (its folder is created). ``durable``: flush the file and the folder to
    the disk before returning, so the rename survives a power cut. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    try:
        with os.fdopen(fd, "wb") as f:
            # mkstemp makes the file private (0600); the target gets the mode a plain open
            # would give it: the old file's, else 0666 less the umask.
            os.chmod(tmp, _mode_for(path))
            write(f)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if durable:
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
    return path


def _mode_for(path: Path) -> int:
    """The permission bits a file written at ``path`` should have."""
    try:
        return path.stat().st_mode & 0o777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole (:func:`write_atomically`)."""
    return write_atomically(path, lambda f: f.write(text.encode("utf-8")))
