"""Files written atomically with the user's umask: results, sweep folders, caches.

A file is written under a temporary name in its own folder and renamed onto its name only
when complete, so that a reader never sees half a file and a killed write leaves at most
a hidden part file.  :func:`tempfile.mkstemp` creates such a file with mode 0o600, and the
mode survives the rename; every writer here gives it the mode a new file gets under the
user's umask instead, so that colleagues can read a shared folder as that umask allows.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["umask", "with_umask", "atomic_write"]


def umask() -> int:
    """The process's umask (read from ``/proc`` where possible, without changing it)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def with_umask(path: str | Path) -> None:
    """Give ``path`` the mode a new file gets under the user's umask (0o666 & ~umask).

    Parameters
    ----------
    path : str or Path
        An existing file.
    """
    os.chmod(path, 0o666 & ~umask())


@contextlib.contextmanager
def atomic_write(path: str | Path, binary: bool = False, suffix: str = ".part"):
    """Write ``path`` atomically with the user's umask.

    The body writes to the yielded file object; on success the temporary file
    ``.<name>.<random><suffix>`` beside ``path`` gets the user's umask and is renamed onto
    ``path``; on any error it is removed and the error propagates.

    Parameters
    ----------
    path : str or Path
        The file to write (its folder must exist).
    binary : bool
        Open the file in binary mode (text mode is UTF-8).
    suffix : str
        Suffix of the temporary name (a reader of the folder must not take it for an
        entry).

    Yields
    ------
    file object
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    try:
        with (os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8")) as f:
            yield f
        with_umask(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
