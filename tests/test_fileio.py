"""Atomic writes: whole or nothing, never over an existing file unless asked, umask respected."""

from __future__ import annotations

import os
import stat

import pytest

from convert.errors import OutputExists
from convert.fileio import atomic_write


def mode_of(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask():
    """Sets the process umask for a test and restores it."""
    previous = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(previous)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002])
def test_the_file_gets_the_mode_a_plain_open_gives(tmp_path, umask, mask):
    umask(mask)
    with atomic_write(tmp_path / "a.bvh") as f:
        f.write(b"data")
    with open(tmp_path / "plain", "w"):
        pass
    assert mode_of(tmp_path / "a.bvh") == mode_of(tmp_path / "plain") == 0o666 & ~mask
    assert (tmp_path / "a.bvh").read_bytes() == b"data"


def test_an_existing_file_is_kept_unless_overwrite(tmp_path):
    path = tmp_path / "a.bvh"
    path.write_bytes(b"old")
    with pytest.raises(OutputExists, match="a.bvh: already exists$"):
        with atomic_write(path) as f:
            f.write(b"new")
    assert path.read_bytes() == b"old"
    with atomic_write(path, overwrite=True) as f:
        f.write(b"new")
    assert path.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh"]


def test_a_file_created_meanwhile_is_not_clobbered(tmp_path):
    path = tmp_path / "a.bvh"
    with pytest.raises(OutputExists):
        with atomic_write(path) as f:
            f.write(b"mine")
            path.write_bytes(b"theirs")
    assert path.read_bytes() == b"theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh"]


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_failure_inside_leaves_neither_file_nor_temporary(tmp_path, error):
    with pytest.raises(type(error)):
        with atomic_write(tmp_path / "a.bvh") as f:
            f.write(b"half")
            raise error
    assert list(tmp_path.iterdir()) == []
