"""A reduction cache on disk, shared by runs (and processes) that share a structure.

:func:`modaltsb.run` takes any mutable mapping as ``cache``: the reduced components (keyed
by component and ``[reduction]`` table) and the system modes (keyed by the structure's
tables) are looked up there before they are computed.  :class:`DiskCache` is such a
mapping backed by a folder: one pickle per entry, named by the SHA-256 of the key's
``repr`` (the keys are tuples of frozen dataclasses and strings, whose ``repr`` is
deterministic).  A file holds two pickles: a header with the key, then the value, so that
a lookup (``key in cache``, as the solvers and the sweep make before computing) and
iteration read the header only, not a value of hundreds of MB (system modes); files of
the earlier one-pickle layout (key, value) are still read.  Entries are written
atomically (a temporary file, then a rename), so an interrupted run leaves no half-written
entry.  ``modaltsb run --cache DIR`` uses it.

The folder is checked when the cache is made (a :class:`~modaltsb.errors.CaseError` naming
the path if it is a file, lies under a file, or cannot be written) and created only when
the first entry is stored, so a run refused before any work leaves nothing on disk.

Pickles execute code when loaded: point the cache only at a folder you trust.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from collections.abc import MutableMapping
from pathlib import Path

from modaltsb.errors import CaseError
from modaltsb.files import atomic_write

__all__ = ["DiskCache", "check_folder"]


class DiskCache(MutableMapping):
    """A mutable mapping stored as one pickle per key in ``folder``.

    Parameters
    ----------
    folder : str or Path
        A folder, created (with its parents) when the first entry is stored.

    Raises
    ------
    CaseError
        When ``folder`` is a file (or lies under one) or cannot be written; the message
        names the path.
    """

    def __init__(self, folder) -> None:
        self.folder = Path(folder)
        check_folder(self.folder)

    def _path(self, key) -> Path:
        digest = hashlib.sha256(repr(key).encode()).hexdigest()
        return self.folder / f"{digest}.pkl"

    def __getitem__(self, key):
        try:
            with open(self._path(key), "rb") as f:
                stored_key, value = _read_header(f)
                if repr(stored_key) != repr(key):    # a hash collision: treat as absent
                    raise KeyError(key)
                return pickle.load(f) if value is _AFTER else value
        except FileNotFoundError:
            raise KeyError(key) from None

    def __contains__(self, key) -> bool:
        """Whether ``key`` is stored, from the file's header (the value is not read)."""
        try:
            with open(self._path(key), "rb") as f:
                return repr(_read_header(f)[0]) == repr(key)
        except FileNotFoundError:
            return False

    def __setitem__(self, key, value) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        with atomic_write(self._path(key), binary=True, suffix=".tmp") as f:
            pickle.dump({"format": _FORMAT, "key": key}, f, protocol=pickle.HIGHEST_PROTOCOL)
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)

    def __delitem__(self, key) -> None:
        try:
            self._path(key).unlink()
        except FileNotFoundError:
            raise KeyError(key) from None

    def __iter__(self):
        for p in sorted(self.folder.glob("*.pkl")):
            with open(p, "rb") as f:
                yield _read_header(f)[0]

    def __len__(self) -> int:
        return sum(1 for _ in self.folder.glob("*.pkl"))


#: Header of an entry file: ``{"format": _FORMAT, "key": key}``, the value follows.
_FORMAT = "modaltsb-cache-2"
#: Marks a value that follows the header in the file.
_AFTER = object()


def _read_header(f):
    """(key, value) of an entry file open at its start: value :data:`_AFTER` when it
    follows the header (read it with one more ``pickle.load``), the value itself in the
    earlier one-pickle layout."""
    head = pickle.load(f)
    if isinstance(head, dict) and head.get("format") == _FORMAT:
        return head["key"], _AFTER
    stored_key, value = head
    return stored_key, value


def check_folder(folder) -> None:
    """Refuse a cache folder that could not hold entries, before any work starts.

    Parameters
    ----------
    folder : str or Path
        The folder (it may not exist yet: then its nearest existing parent is checked).

    Raises
    ------
    CaseError
        Naming the path: a file, under a file, or not writable.
    """
    p = Path(folder)
    where = f"cache folder {str(p)!r}"
    if p.exists() and not p.is_dir():
        raise CaseError(f"{where} is a file, not a folder: name a folder (created if missing)")
    existing = next(q for q in (p, *p.absolute().parents) if q.exists())
    if not existing.is_dir():
        raise CaseError(f"{where} lies under {str(existing)!r}, which is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        what = where if existing == p else f"{where}: its parent {str(existing)!r}"
        raise CaseError(f"{what} is not writable")
