"""A reduction cache on disk, shared by runs (and processes) that share a structure.

:func:`modaltsb.run` takes any mutable mapping as ``cache``: the reduced components (keyed
by component and ``[reduction]`` table) and the system modes (keyed by the structure's
tables) are looked up there before they are computed.  :class:`DiskCache` is such a
mapping backed by a folder: one pickle per entry, named by the SHA-256 of the key's
``repr`` (the keys are tuples of frozen dataclasses and strings, whose ``repr`` is
deterministic).  Entries are written atomically (a temporary file, then a rename), so an
interrupted run leaves no half-written entry.  ``modaltsb run --cache DIR`` uses it.

Pickles execute code when loaded: point the cache only at a folder you trust.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["DiskCache"]


class DiskCache(MutableMapping):
    """A mutable mapping stored as one pickle per key in ``folder``.

    Parameters
    ----------
    folder : str or Path
        Created if missing.
    """

    def __init__(self, folder) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def _path(self, key) -> Path:
        digest = hashlib.sha256(repr(key).encode()).hexdigest()
        return self.folder / f"{digest}.pkl"

    def __getitem__(self, key):
        p = self._path(key)
        try:
            with open(p, "rb") as f:
                stored_key, value = pickle.load(f)
        except FileNotFoundError:
            raise KeyError(key) from None
        if repr(stored_key) != repr(key):        # a hash collision: treat as absent
            raise KeyError(key)
        return value

    def __setitem__(self, key, value) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.folder, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump((key, value), f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, self._path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def __delitem__(self, key) -> None:
        try:
            self._path(key).unlink()
        except FileNotFoundError:
            raise KeyError(key) from None

    def __iter__(self):
        for p in sorted(self.folder.glob("*.pkl")):
            with open(p, "rb") as f:
                yield pickle.load(f)[0]

    def __len__(self) -> int:
        return sum(1 for _ in self.folder.glob("*.pkl"))
