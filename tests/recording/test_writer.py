"""McapRecorder: round trips, independent readers, splitting, I/O errors and crashes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from gear_dynamics_ros.recording.errors import RecordingError
from gear_dynamics_ros.recording.reader import ReadReport, read_messages, recover
from gear_dynamics_ros.recording.schemas import message_definition, qos_profiles_from_yaml, type_hash
from gear_dynamics_ros.recording.writer import McapRecorder
from tests.support import DIAGNOSTICS, FLOAT_ARRAY, ROOT, fill, float_array, mounted_tmpfs, new_recorder, serialize

T0 = 1_700_000_000_000_000_000  # ns


def check_same(got: list, written: list, size: int = 64) -> None:
    assert [(m.topic, m.log_time_ns, m.publish_time_ns) for m in got] == [w[:3] for w in written]
    for m, (topic, _, _, i) in zip(got, written):
        if topic == "/samples":
            assert m.type_name == FLOAT_ARRAY
            assert list(m.message.data) == [float(i + k) for k in range(size)]
            assert m.message.layout.dim[0].label == "samples"
        else:
            assert m.type_name == DIAGNOSTICS
            assert m.message.header.frame_id == f"frame {i}"
            assert m.message.status[0].message == "µ-test" and m.message.status[0].values[0].value == str(i)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip(tmp_path, compression):
    rec = new_recorder(tmp_path, compression=compression, chunk_size=8192)
    written = fill(rec, 200)
    rec.close()
    assert rec.healthy is False and rec.closed and rec.last_error is None
    assert len(rec.files) == 1 and rec.messages_written == len(written) == 220
    assert rec.bytes_written == os.path.getsize(rec.files[0])
    report = ReadReport(rec.files[0])
    got = list(read_messages(rec.files[0], report=report))
    check_same(got, written)
    assert report.complete and report.unreadable_bytes == 0 and report.chunks > 5
    only = list(read_messages(rec.files[0], topics=["diagnostics"]))
    assert [m.log_time_ns for m in only] == [w[1] for w in written if w[0] == "/diagnostics"]


def test_independent_readers_schema_and_metadata(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    rec = new_recorder(tmp_path, chunk_size=4096)
    written = fill(rec, 100)
    rec.close()
    path = rec.files[0]
    msgs = list(read_ros2_messages(path))
    assert [(m.channel.topic, m.log_time_ns, m.publish_time_ns) for m in msgs] == [w[:3] for w in written]
    assert list(msgs[0].ros_msg.data) == [float(k) for k in range(64)]
    assert msgs[1].ros_msg.status[0].values[0].value == "0"
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(written)
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == {"/samples": 100, "/diagnostics": 10}
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {FLOAT_ARRAY, DIAGNOSTICS}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        text = schemas[FLOAT_ARRAY].data.decode()
        assert text == message_definition(FLOAT_ARRAY)
        assert "=" * 80 + "\nMSG: std_msgs/MultiArrayLayout\n" in text
        assert "=" * 80 + "\nMSG: std_msgs/MultiArrayDimension\n" in text
        assert "MSG: builtin_interfaces/Time\n" in schemas[DIAGNOSTICS].data.decode()
        channels = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in channels.values())
        meta = channels["/samples"].metadata
        assert meta["topic_type_hash"] == type_hash(FLOAT_ARRAY)
        (qos,) = qos_profiles_from_yaml(meta["offered_qos_profiles"])
        assert qos.depth == 50
        assert "offered_qos_profiles" not in channels["/diagnostics"].metadata  # no QoS given
        assert channels["/diagnostics"].metadata["topic_type_hash"] == type_hash(DIAGNOSTICS)
        assert sum(1 for _ in reader.iter_messages()) == len(written)


def test_split_by_size_keeps_every_message_in_order(tmp_path):
    rec = new_recorder(tmp_path, split_size_bytes=20_000, chunk_size=4096, compression="none")
    written = fill(rec, 300)
    rec.close()
    assert len(rec.files) >= 4
    got = []
    for path in rec.files:
        report = ReadReport(path)
        got += list(read_messages(path, report=report))
        assert report.complete
        with open(path, "rb") as f:  # every file has every schema and channel
            from mcap.reader import make_reader

            summary = make_reader(f).get_summary()
            assert {c.topic for c in summary.channels.values()} == {"/samples", "/diagnostics"}
            assert {s.name for s in summary.schemas.values()} == {FLOAT_ARRAY, DIAGNOSTICS}
        assert os.path.getsize(path) < 20_000 + 4096 + 8192  # the limit, one chunk and the summary
    check_same(got, written)
    assert rec.bytes_written == sum(os.path.getsize(p) for p in rec.files)


def test_split_by_duration(tmp_path):
    rec = new_recorder(tmp_path, split_duration_s=0.5)
    written = fill(rec, 200)  # 2 s of log time
    rec.close()
    assert len(rec.files) == 4
    got = []
    for path in rec.files:
        part = list(read_messages(path))
        assert part[-1].log_time_ns - part[0].log_time_ns < 500_000_000
        got += part
    check_same(got, written)


def test_invalid_arguments_and_unknown_topics(tmp_path):
    with pytest.raises(ValueError, match="compression"):
        McapRecorder(tmp_path, compression="bz2")
    with pytest.raises(ValueError, match="split_size_bytes"):
        McapRecorder(tmp_path, split_size_bytes=-1)
    rec = McapRecorder(tmp_path)
    with pytest.raises(RecordingError, match="not installed"):
        rec.add_topic("/x", "nonexistent_msgs/msg/Thing")
    with pytest.raises(KeyError, match="add_topic"):
        rec.write("/never_added", b"", 0, 0)
    rec.add_topic("/a", FLOAT_ARRAY)
    rec.add_topic("/a", FLOAT_ARRAY)  # the same again: fine
    with pytest.raises(ValueError, match="cannot add it as"):
        rec.add_topic("/a", DIAGNOSTICS)
    rec.close()
    rec.close()
    assert rec.write("/a", serialize(float_array(1)), T0, T0) is False


def test_unwritable_directory(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    rec = new_recorder(blocker / "recordings")  # must not raise
    assert not rec.healthy and rec.files == []
    assert "a_file" in rec.last_error and ("Not a directory" in rec.last_error or "ENOTDIR" in rec.last_error)
    assert rec.write("/samples", serialize(float_array(0)), T0, T0) is False
    assert rec.messages_dropped == 1 and rec.messages_written == 0
    assert rec.retry() is False
    rec.close()
    if os.geteuid() != 0:  # permission bits do not stop root
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        rec = new_recorder(locked)
        assert not rec.healthy and "Permission denied" in rec.last_error
        rec.close()


def check_after_failure(rec: McapRecorder) -> int:
    """Every file but the failed one is finalised; all read; returns the messages read."""
    total = 0
    for k, path in enumerate(rec.files):
        report = ReadReport(path)
        n = sum(1 for _ in read_messages(path, report=report))
        total += n
        # the failed file was cut back to its last chunk: finished there, or at least nothing malformed
        ends = f"the file ends after {report.file_bytes} bytes without a footer"
        assert report.complete or report.problems == [ends], report.describe()
        if k < len(rec.files) - 1:
            assert report.complete, report.describe()
            from mcap_ros2.reader import read_ros2_messages

            assert sum(1 for _ in read_ros2_messages(path)) == n
    return total


@pytest.fixture
def tiny_tmpfs(tmp_path):
    with mounted_tmpfs(tmp_path / "tiny", "256k") as mountpoint:
        yield mountpoint


def test_full_disk_on_a_tiny_tmpfs(tiny_tmpfs):
    rec = new_recorder(tiny_tmpfs, split_size_bytes=60_000, chunk_size=8192, compression="none")
    i = 0
    while rec.healthy and i < 10_000:
        rec.write("/samples", serialize(float_array(i, 128)), T0 + i * 1000, T0 + i * 1000)
        i += 1
    assert not rec.healthy, "256 kB should have filled up"
    assert "No space left on device" in rec.last_error and "ENOSPC" in rec.last_error
    assert len(rec.files) >= 3  # some closed before the disk filled
    assert rec.messages_dropped >= 1
    assert check_after_failure(rec) == rec.messages_written
    assert rec.write("/samples", serialize(float_array(0)), T0, T0) is False
    # space again: retry() starts a new file
    for path in rec.files[:2]:
        os.unlink(path)
    assert rec.retry() is True and rec.healthy
    assert rec.write("/samples", serialize(float_array(7, 128)), T0 + 10**9, T0 + 10**9)
    rec.close()
    assert [m.message.data[0] for m in read_messages(rec.files[-1])] == [7.0]


RLIMIT_CHILD = r"""
import json, resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # EFBIG instead of being killed
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))   # per file
sys.path.insert(0, ".")
from tests.support import float_array, serialize
from gear_dynamics_ros.recording.writer import McapRecorder
rec = McapRecorder(sys.argv[1], chunk_size=16384, compression="none")
rec.add_topic("/samples", "std_msgs/msg/Float64MultiArray")
i = 0
while rec.healthy and i < 5000:
    rec.write("/samples", serialize(float_array(i, 128)), 1000 + i, 1000 + i)
    i += 1
state = {"error": rec.last_error, "written": rec.messages_written, "tried": i}
state["retry"] = rec.retry()
rec.write("/samples", serialize(float_array(-1, 128)), 10**9, 10**9)
rec.close()
state["files"] = rec.files
print(json.dumps(state))
"""


def test_file_size_limit_in_a_subprocess(tmp_path, env):
    """RLIMIT_FSIZE makes a write past 100 kB fail with EFBIG, as a full disk fails with ENOSPC."""
    out = tmp_path / "rec"
    done = subprocess.run([sys.executable, "-c", RLIMIT_CHILD, str(out)], check=False, cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    state = json.loads(done.stdout.strip().splitlines()[-1])
    assert "File too large" in state["error"] and "EFBIG" in state["error"]
    assert "was finished with" in state["error"]  # cut back to its last chunk, then the summary fitted
    first, second = state["files"]
    report = ReadReport(first)
    values = [m.message.data[0] for m in read_messages(first, report=report)]
    assert report.complete and len(values) == state["written"] < state["tried"]
    assert values == [float(i) for i in range(len(values))]
    assert state["retry"] is True
    assert [m.message.data[0] for m in read_messages(second)] == [-1.0]


KILL_CHILD = r"""
import sys
sys.path.insert(0, ".")
from tests.support import float_array, serialize
from gear_dynamics_ros.recording.writer import McapRecorder
rec = McapRecorder(sys.argv[1], chunk_size=1 << 30, chunk_duration_s=0)
rec.add_topic("/samples", "std_msgs/msg/Float64MultiArray")
i = 0
while True:
    rec.write("/samples", serialize(float_array(i, 256)), 1000 + i, 1000 + i)
    i += 1
    if i % 25 == 0:
        rec.flush()                      # on disk when flush() returns
        print("flushed", i, flush=True)
"""


def test_sigkill_while_writing_leaves_a_recoverable_file(tmp_path, env):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    out = tmp_path / "rec"
    proc = subprocess.Popen([sys.executable, "-c", KILL_CHILD, str(out)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    flushed = 0
    try:
        deadline = time.monotonic() + 60
        while flushed < 400 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            flushed = int(line.split()[1])
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        for line in proc.stdout.read().splitlines():  # flushes reported before the kill landed
            flushed = max(flushed, int(line.split()[1]))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    (path,) = list(out.glob("*.mcap"))
    report = ReadReport(str(path))
    values = [int(m.message.data[0]) for m in read_messages(path, report=report)]
    assert values == list(range(len(values))), "a prefix of what was written, in order"
    assert len(values) >= flushed
    assert not report.finalised
    assert report.unreadable_bytes == path.stat().st_size - report.readable_bytes
    fixed = tmp_path / "fixed.mcap"
    result = recover(path, fixed)
    assert result.messages == len(values)
    assert [int(m.ros_msg.data[0]) for m in read_ros2_messages(str(fixed))] == values
    with open(fixed, "rb") as f:
        assert make_reader(f, validate_crcs=True).get_summary().statistics.message_count == len(values)
