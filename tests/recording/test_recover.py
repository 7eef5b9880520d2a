"""Recovery as a command (``gear-dynamics recover``) and at a recorder's start."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gear_dynamics_ros.recording.reader import ReadReport, is_finalised, read_messages, recover, recover_unfinished
from gear_dynamics_ros.recording.writer import LATCHED_COPIES, McapRecorder, _McapFile
from tests.support import FLOAT_ARRAY, ROOT, fill, float_array, new_recorder, serialize

from .test_writer import KILL_CHILD

T0 = 1_700_000_000_000_000_000


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", *args], check=False, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def mcap_summary(path):
    """Statistics and message count as mcap's own reader sees them (raises for a file it cannot open)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        stats = reader.get_summary().statistics
        return stats, sum(1 for _ in reader.iter_messages()), [(m.name, dict(m.metadata))
                                                              for m in reader.iter_metadata()]


def killed_recording(directory: Path, env: dict[str, str], flushes: int = 40, prefix: str = "gear_dynamics") -> Path:
    """A file of a recorder SIGKILLed while writing (KILL_CHILD: a flush every 25 messages)."""
    child = KILL_CHILD.replace("McapRecorder(sys.argv[1],", f"McapRecorder(sys.argv[1], prefix={prefix!r},")
    proc = subprocess.Popen([sys.executable, "-c", child, str(directory)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(flushes):
            assert proc.stdout.readline(), proc.stderr.read()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    (path,) = directory.glob(f"{prefix}_*.mcap")
    return path


def test_recover_command_finalises_a_killed_file_in_place(tmp_path, env):
    path = killed_recording(tmp_path / "rec", env)
    readable = sum(1 for _ in read_messages(path))
    assert readable >= 1000
    from mcap.exceptions import McapError

    with pytest.raises(McapError):  # mcap's own reader cannot open it at all
        mcap_summary(path)
    done = cli("recover", str(path))
    assert done.returncode == 0, done.stderr
    (line,) = done.stdout.splitlines()
    assert line.startswith(f"recovered {path}: kept {readable} messages on 1 channel, ")
    assert "bytes dropped from a torn tail" in line
    stats, count, _ = mcap_summary(path)
    assert stats.message_count == count == readable
    assert not list(path.parent.glob("*.recovering"))
    # again: finalised now, so nothing is rewritten
    before = path.read_bytes()
    done = cli("recover", str(path))
    assert done.returncode == 0 and "finalised and intact, left as it was" in done.stdout
    assert path.read_bytes() == before


def test_recover_command_with_out_keeps_the_input_and_counts_the_torn_tail(tmp_path):
    rec = new_recorder(tmp_path, chunk_size=3000)
    fill(rec, 300, size=32)
    rec.close()
    data = Path(rec.files[0]).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    report = ReadReport(str(cut))
    kept = sum(1 for _ in read_messages(cut, report=report))
    torn = report.file_bytes - report.readable_bytes
    assert torn > 0
    out = tmp_path / "fixed.mcap"
    done = cli("recover", str(cut), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith(f"recovered {cut} -> {out}: kept {kept} messages on 2 channels, ")
    assert f"; {torn} bytes dropped from a torn tail" in done.stdout
    assert cut.read_bytes() == data[: len(data) // 2]  # the input as it was
    stats, count, _ = mcap_summary(out)
    assert stats.message_count == count == kept
    # an existing --out is not overwritten
    done = cli("recover", str(cut), "--out", str(out))
    assert done.returncode == 2 and "exists" in done.stderr


def test_recover_command_errors_are_one_line_with_status_2(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    rec = new_recorder(tmp_path / "open")  # open: it holds its file's lock
    fill(rec, 10)
    rec.flush()
    cases = [
        (["recover", str(tmp_path / "missing.mcap")], "no such file"),
        (["recover", str(text)], "not an MCAP file"),
        (["recover", str(empty)], "empty file"),
        (["recover", str(tmp_path)], "is a directory"),
        (["recover", rec.files[0]], "is open in a running recorder"),
        (["recover", rec.files[0], "--out", str(tmp_path / "nowhere" / "x.mcap")], "does not exist"),
    ]
    for args, reason in cases:
        done = cli(*args)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        (line,) = done.stderr.splitlines()
        assert line.startswith("gear-dynamics recover: error: ") and reason in line, line
        assert done.stdout == ""
    # the open file was not touched, and a copy of it can still be taken
    done = cli("recover", rec.files[0], "--out", str(tmp_path / "snapshot.mcap"))
    assert done.returncode == 0 and "still being written: a snapshot" in done.stdout, done.stderr
    assert mcap_summary(tmp_path / "snapshot.mcap")[1] == 11
    fill(rec, 5)
    rec.close()
    assert mcap_summary(rec.files[0])[1] == 11 + 6


def test_a_recovered_file_carries_the_metadata_a_finished_one_does(tmp_path, monkeypatch):
    """finish() and recover() end a file through one path: a record finish() gains, recover writes too."""
    monkeypatch.setattr(_McapFile, "closing_metadata",
                        lambda self: [("closing.test", {"messages": str(self.message_count)})])
    from std_msgs.msg import String

    from tests.support import latched_qos

    rec = McapRecorder(tmp_path / "rec", split_size_bytes=8000, chunk_size=2000, compression="none")
    rec.add_topic("/samples", FLOAT_ARRAY)
    rec.add_topic("/desc", "std_msgs/msg/String", latched_qos())
    rec.write("/desc", serialize(String(data="d")), T0, T0)
    for i in range(100):
        rec.write("/samples", serialize(float_array(i, 16)), T0 + i, T0 + i)
    rec.close()
    finished = rec.files[1]
    _, count, metadata = mcap_summary(finished)
    assert sorted(metadata) == [("closing.test", {"messages": str(count)}), (LATCHED_COPIES, {"/desc": "1"})]
    from mcap.reader import make_reader

    with open(finished, "rb") as f:
        (closing,) = [i for i in make_reader(f).get_summary().metadata_indexes if i.name == "closing.test"]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(Path(finished).read_bytes()[: closing.offset])  # as a recorder killed before finish() leaves it
    report = recover(cut)
    assert report.rewritten and report.messages == count and report.latched_copies == 1
    _, recovered_count, recovered = mcap_summary(cut)
    assert recovered_count == count
    assert sorted(recovered) == sorted(metadata)  # the same records, the closing one once
    assert next(m.topic for m in read_messages(cut)) == "/desc"


def test_recover_unfinished_takes_only_killed_files_of_the_prefix(tmp_path, env):
    directory = tmp_path / "rec"
    killed = killed_recording(directory, env)
    other = killed_recording(tmp_path / "elsewhere", env, prefix="other")
    other = other.rename(directory / other.name)  # unfinished, but not the recorder's prefix
    done = new_recorder(directory)
    fill(done, 10)
    done.close()
    finished = Path(done.files[0])
    running = new_recorder(directory)  # open, and holding its lock
    fill(running, 10)
    running.flush()
    old = time.time() - 60
    for p in (killed, other, finished, Path(running.files[0])):
        os.utime(p, (old, old))  # none changed lately: only the lock tells the running one apart
    mtimes = {p: p.stat().st_mtime_ns for p in (other, finished, Path(running.files[0]))}
    readable = sum(1 for _ in read_messages(killed))

    results = recover_unfinished(directory, "gear_dynamics")
    assert [r.path for r in results] == [str(killed)]
    assert results[0].messages == readable and is_finalised(killed)
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes  # the others untouched
    assert not is_finalised(running.files[0]) and not is_finalised(other)
    fill(running, 5)
    running.close()
    assert mcap_summary(running.files[0])[1] == 11 + 6
    # a file that changed a moment ago is left for later (its recorder may not have locked it yet)
    fresh = killed_recording(tmp_path / "fresh", env)
    assert recover_unfinished(fresh.parent, "gear_dynamics", min_age_s=30.0) == []


@pytest.fixture
def make_recorder(make_inprocess):
    from gear_dynamics_ros.nodes.recorder_node import RecorderNode

    return lambda **overrides: make_inprocess(RecorderNode, **overrides)


@pytest.mark.ros
def test_recorder_node_recovers_unfinished_files_at_start(make_recorder, tmp_path, env, capfd):
    directory = tmp_path / "rec"
    killed = killed_recording(directory, env)
    running = new_recorder(directory)  # another recorder, still writing
    fill(running, 10)
    running.flush()
    old = time.time() - 60
    for p in (killed, Path(running.files[0])):
        os.utime(p, (old, old))
    readable = sum(1 for _ in read_messages(killed))
    capfd.readouterr()

    node = make_recorder(record_dir=str(directory))
    logged = capfd.readouterr().err
    (line,) = [x for x in logged.splitlines() if "recovered" in x]
    assert f"recording: recovered {killed}: kept {readable} messages on 1 channel" in line
    assert mcap_summary(killed)[1] == readable  # before: mcap's reader could not open it
    assert not is_finalised(running.files[0])  # held by its recorder: left alone
    node.stop_recording()
    fill(running, 5)
    running.close()
    assert mcap_summary(running.files[0])[1] == 11 + 6
    own = [p for p in directory.glob("*.mcap") if p not in (killed, Path(running.files[0]))]
    assert len(own) == 1 and is_finalised(own[0])  # the node's own file, finished at its stop


def test_a_file_of_another_writer_keeps_its_attachments_metadata_and_encodings(tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer

    source = tmp_path / "foreign.mcap"
    with open(source, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="another writer")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        cid = w.register_channel("/chatter", "cdr", sid, {"k": "v"})
        jid = w.register_channel("/json", "json", 0)
        w.add_attachment(5, 6, "calibration.yaml", "text/yaml", b"gain: 2\n")
        w.add_metadata("site", {"rig": "test bench"})
        for i in range(20):
            w.add_message(cid, T0 + i, serialize_string(f"hello {i}"), T0 + i - 1, sequence=i)
            w.add_message(jid, T0 + i, b'{"i": %d}' % i, T0 + i)
        w.finish()
    data = source.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 100])  # footer and part of the summary gone
    out = tmp_path / "out.mcap"
    report = recover(cut, out)
    assert report.messages == 40 and report.channels == 2 and report.out_path == str(out)
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().library == "another writer (recovered by gear_dynamics_ros)"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 40 and summary.statistics.attachment_count == 1
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["/chatter"].metadata == {"k": "v"} and channels["/json"].message_encoding == "json"
        assert [(a.name, a.media_type, a.data) for a in reader.iter_attachments()] == [
            ("calibration.yaml", "text/yaml", b"gain: 2\n")]
        # its own records, and the rosbag2 record every file the package finishes carries
        assert [(m.name, dict(m.metadata)) for m in reader.iter_metadata() if m.name != "rosbag2"] == [
            ("site", {"rig": "test bench"})]
        assert [m.name for m in reader.iter_metadata()].count("rosbag2") == 1
        got = [(c.topic, m.sequence, m.log_time, m.publish_time) for _, c, m in reader.iter_messages()]
    assert got[:2] == [("/chatter", 0, T0, T0 - 1), ("/json", 0, T0, T0)]
    assert [m.message.data for m in read_messages(out, topics=["/chatter"])] == [f"hello {i}" for i in range(20)]


def serialize_string(text: str) -> bytes:
    from std_msgs.msg import String

    return serialize(String(data=text))
