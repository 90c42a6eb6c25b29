"""The disk cache: a mapping that survives the process, reused by runs of one structure."""

import os
import pickle
import stat

import numpy as np
import pytest

import modaltsb
from modaltsb.cache import DiskCache
from modaltsb.cli import main

from cases import ONE_SPAN

TINY = {
    **ONE_SPAN, "analysis.duration": 0.02,
    "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 500.0,
    "reduction.system_damping": "diagonal",
}


def test_mapping_behaviour(tmp_path):
    c = DiskCache(tmp_path / "c")
    key = ("a", 1, (2.0, "b"))
    assert key not in c and len(c) == 0
    c[key] = np.arange(3)
    assert np.array_equal(DiskCache(tmp_path / "c")[key], np.arange(3))   # a new instance
    assert list(c) == [key] and len(c) == 1
    del c[key]
    with pytest.raises(KeyError):
        c[key]
    assert not list((tmp_path / "c").glob("*.tmp"))


def _refuse_to_load():
    raise RuntimeError("the value was unpickled")


class _LoadsBadly:
    """Pickles fine; unpickling it raises (so reading the value shows)."""

    def __reduce__(self):
        return (_refuse_to_load, ())


def test_lookups_and_iteration_read_the_key_only(tmp_path):
    c = DiskCache(tmp_path)
    key = ("system_modes", 3, ("span", 32.5))
    c[key] = _LoadsBadly()
    assert key in c and ("other",) not in c          # the value is not read
    assert list(c) == [key] and len(c) == 1
    with pytest.raises(RuntimeError, match="unpickled"):
        c[key]


def test_entries_of_the_one_pickle_layout_are_still_read(tmp_path):
    c = DiskCache(tmp_path)
    key = ("a", (1.0, "b"))
    with open(c._path(key), "wb") as f:             # the layout before the header
        pickle.dump((key, np.arange(4)), f)
    assert key in c and list(c) == [key]
    np.testing.assert_array_equal(c[key], np.arange(4))
    other = ("b",)
    with open(c._path(other), "wb") as f:            # a file under another key's name
        pickle.dump((key, 1), f)
    assert other not in c
    with pytest.raises(KeyError):
        c[other]


def test_failed_write_leaves_nothing(tmp_path):
    class Unpicklable:
        def __reduce__(self):
            raise pickle.PicklingError("no")

    c = DiskCache(tmp_path)
    with pytest.raises(pickle.PicklingError):
        c["k"] = Unpicklable()
    assert list(tmp_path.iterdir()) == []


def test_runs_reuse_components_and_system_modes(tmp_path):
    case = modaltsb.load_case(overrides=TINY)
    cache = DiskCache(tmp_path)
    first = modaltsb.run(case, cache)
    kinds = sorted(type(v).__name__ for v in cache.values())
    assert "ModalStructure" in kinds and len(kinds) >= 2
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    second = modaltsb.run(case, DiskCache(tmp_path))
    assert {p: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == stamps   # only read
    for name in ("wheel_force_z", "girder_disp_z", "carbody_acc_z"):
        np.testing.assert_array_equal(first[name].values, second[name].values)


def test_cli_cache_option(tmp_path, capsys):
    args = ["run", "-q", "--cache", str(tmp_path / "c"), "-o", str(tmp_path / "out.nc")]
    for k, v in TINY.items():
        args += ["--set", f"{k}={v!r}".replace("'", '"')]
    assert main(args) == 0
    assert len(list((tmp_path / "c").glob("*.pkl"))) >= 2


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_entries_are_written_with_the_users_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        c = DiskCache(tmp_path / "c")
        c["k"] = 1
        (entry,) = [p for p in (tmp_path / "c").iterdir()]
    finally:
        os.umask(old)
    assert stat.S_IMODE(entry.stat().st_mode) == mode
