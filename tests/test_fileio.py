"""Atomic writes: whole or nothing, never over an existing file unless asked, umask respected."""

from __future__ import annotations

import os
import stat
import time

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


# -- left-overs of killed writers (issue 13, R13) ---------------------------------------------

def _dead_pid() -> int:
    import subprocess
    import sys
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_the_next_write_removes_a_dead_writers_temp_and_nothing_else(tmp_path):
    from convert.fileio import remove_stale_temps
    target = tmp_path / "NAME_dancer1.bvh"
    dead = tmp_path / f".NAME_dancer1.bvh.{_dead_pid()}-0123abcd.tmp"
    live = tmp_path / f".NAME_dancer1.bvh.{os.getpid()}-0123abcd.tmp"
    other = tmp_path / f".NAME_dancer2.bvh.{_dead_pid()}-0123abcd.tmp"
    mine = tmp_path / ".NAME_dancer1.bvh.notes.tmp"
    for path in (dead, live, other, mine):
        path.write_bytes(b"x")
    with atomic_write(target) as f:
        f.write(b"data")
    assert not dead.exists()
    assert live.exists() and other.exists() and mine.exists()
    assert remove_stale_temps(target, now=os.stat(live).st_mtime + 7200) == [live]


def test_a_write_that_fails_leaves_no_temp_file(tmp_path):
    with pytest.raises(OSError):
        with atomic_write(tmp_path / "a.bvh") as f:
            f.write(b"part")
            raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_a_set_begun_by_a_dead_writer_is_its_leftovers_and_only_those(tmp_path, monkeypatch):
    import convert.fileio as fileio
    monkeypatch.setattr(fileio, "_records_folder", lambda: tmp_path / "records")
    paths = [tmp_path / "d1.bvh", tmp_path / "d2.bvh"]
    first = fileio.SetInProgress(paths)
    first.writing(paths[0])
    paths[0].write_bytes(b"half a set")
    record = next((tmp_path / "records").iterdir())
    # The writer is killed: its record now names a pid that is gone.
    record.rename(record.with_name(record.name.replace(f".{os.getpid()}.", f".{_dead_pid()}.")))
    again = fileio.SetInProgress(paths)
    assert again.is_leftover(paths[0]) and not again.is_leftover(paths[1])
    again.done()
    assert not fileio.SetInProgress(paths).leftovers
    # A live writer's set is never anyone's leftovers.
    live = fileio.SetInProgress(paths)
    live.writing(paths[0])
    assert not fileio.SetInProgress(paths).leftovers


def test_a_killed_writer_not_yet_reaped_counts_as_gone():
    import signal
    import subprocess
    import sys
    from convert.fileio import _pid_alive
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    assert _pid_alive(child.pid)
    child.send_signal(signal.SIGKILL)
    # A zombie until reaped: os.kill(pid, 0) still succeeds on it.
    deadline = time.monotonic() + 30
    while _pid_alive(child.pid):
        assert time.monotonic() < deadline, "the killed child still counts as alive"
    child.wait()
    assert not _pid_alive(child.pid)
