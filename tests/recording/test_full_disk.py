"""A disk that stays full: retries leave no empty files behind (a real tmpfs of 1 MB)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gear_dynamics_ros.recording.reader import read_messages
from gear_dynamics_ros.recording.writer import McapRecorder
from tests.support import float_array, mounted_tmpfs, new_recorder, serialize

T0 = 1_700_000_000_000_000_000


@pytest.fixture
def small_tmpfs(tmp_path):
    with mounted_tmpfs(tmp_path / "small", "1m") as mountpoint:
        yield mountpoint


def free_bytes(path: Path) -> int:
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def fill_disk_but(mountpoint: Path, left: int) -> None:
    (mountpoint / "filler").write_bytes(b"x" * (free_bytes(mountpoint) - left))


def burst(rec: McapRecorder, start: int, n: int = 40, size: int = 1024) -> None:
    for i in range(start, start + n):
        rec.write("/samples", serialize(float_array(i, size)), T0 + i * 1000, T0 + i * 1000)


def test_retries_on_a_full_disk_leave_no_empty_files(small_tmpfs):
    """The disk has room for a file's header and summary, not for a chunk: the failed file is removed,
    and while the disk stays full a retry starts no file."""
    fill_disk_but(small_tmpfs, 100_000)
    rec = new_recorder(small_tmpfs / "rec", chunk_size=256 * 1024, compression="none")
    burst(rec, 0)
    assert not rec.healthy and "ENOSPC" in rec.last_error
    assert "had no message on disk yet, was removed" in rec.last_error
    free = free_bytes(small_tmpfs)
    for k in range(5):
        assert rec.retry() is False
        burst(rec, 100 * (k + 1))
    assert "bytes free, a file needs at least" in rec.last_error and "no file started" in rec.last_error
    assert list((small_tmpfs / "rec").glob("*.mcap")) == [] and rec.files == []  # before: 6 empty files
    assert free_bytes(small_tmpfs) == free
    # room again: the retry starts a file, and it holds what comes
    (small_tmpfs / "filler").unlink()
    assert rec.retry() is True
    burst(rec, 1000, n=10)
    rec.close()
    (path,) = rec.files
    assert [m.message.data[0] for m in read_messages(path)] == [float(i) for i in range(1000, 1010)]


def test_a_file_that_fails_before_its_first_chunk_is_removed(small_tmpfs):
    """Chunks of one large message each: the space check of retry() passes, the write still fails, and
    each such file is removed again (five retries: no file left)."""
    fill_disk_but(small_tmpfs, 60_000)
    rec = new_recorder(small_tmpfs / "rec", chunk_size=4096, compression="none")
    for k in range(6):
        if k:
            assert rec.retry() is True  # 4 kB chunks fit, by the space check
        burst(rec, 10 * k, n=1, size=16_384)  # one message of 128 kB
        assert not rec.healthy and "was removed" in rec.last_error
    assert list((small_tmpfs / "rec").glob("*.mcap")) == [] and rec.files == []
    assert rec.messages_dropped == 6 and rec.messages_written == 0
    rec.close()
