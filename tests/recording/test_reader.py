"""Reader: truncation at any byte, corrupt chunks, recovery, and clear errors for unusable files."""

from __future__ import annotations

import random

import pytest

from gear_dynamics_ros.recording.errors import RecordingError
from gear_dynamics_ros.recording.reader import McapRecording, ReadReport, read_messages, recover
from tests.support import fill, new_recorder


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A finalised file of many small zstd chunks, with its messages (topic, log time, first value)."""
    directory = tmp_path_factory.mktemp("rec")
    rec = new_recorder(directory, chunk_size=3000)
    fill(rec, 300, size=32)
    rec.close()
    path = rec.files[0]
    full = [(m.topic, m.log_time_ns, m.message) for m in read_messages(path)]
    return path, open(path, "rb").read(), full


def key(m) -> tuple:
    topic, log, msg = m
    return topic, log, (msg.data[0] if topic == "/samples" else msg.status[0].values[0].value)


def test_truncation_at_random_offsets_reads_a_prefix(recording, tmp_path):
    _, data, full = recording
    expected = [key(m) for m in full]
    rng = random.Random(1234)
    cuts = sorted(set(rng.sample(range(1, len(data)), 150) + list(range(1, 40)) + [len(data) - k for k in range(1, 40)]))
    cut_file = tmp_path / "cut.mcap"
    previous = 0
    for cut in cuts:
        cut_file.write_bytes(data[:cut])
        report = ReadReport(str(cut_file))
        got = [key((m.topic, m.log_time_ns, m.message)) for m in read_messages(cut_file, report=report)]
        assert got == expected[: len(got)], f"cut at {cut}: not a prefix"
        assert len(got) >= previous, f"cut at {cut}: fewer messages than a shorter cut"
        previous = len(got)
        assert report.file_bytes == cut and 0 <= report.readable_bytes <= cut
        assert report.unreadable_bytes == cut - report.readable_bytes
        assert not report.finalised and report.problems
    # the last complete chunk is the limit: a cut anywhere in the summary loses no message
    summary_cut = data.rindex(b"\x89MCAP0\r\n") - 200
    cut_file.write_bytes(data[:summary_cut])
    assert len(list(read_messages(cut_file))) == len(full)


def test_truncated_file_is_recovered_into_a_finalised_one(recording, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    _, data, full = recording
    cut_file, fixed = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    cut_file.write_bytes(data[: len(data) * 2 // 3])
    report = recover(cut_file, fixed)
    assert 0 < report.messages < len(full) and report.unreadable_bytes > 0
    with open(fixed, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == report.messages
        channels = {c.topic: c for c in summary.channels.values()}
        assert "topic_type_hash" in channels["/samples"].metadata and "offered_qos_profiles" in \
            channels["/samples"].metadata
    got = [(m.channel.topic, m.log_time_ns) for m in read_ros2_messages(str(fixed))]
    assert got == [(t, log) for t, log, _ in full[: len(got)]]
    again = ReadReport(str(fixed))
    assert len(list(read_messages(fixed, report=again))) == report.messages and again.complete
    before = fixed.read_bytes()
    in_place = recover(fixed)  # in place: finalised and sound, so left as it is
    assert not in_place.rewritten and in_place.messages == report.messages and fixed.read_bytes() == before
    assert "finalised and intact, left as it was" in in_place.summary()


@pytest.mark.parametrize("where", ["compressed data", "compression name"])
def test_a_corrupt_chunk_is_skipped_and_the_rest_read(recording, tmp_path, where):
    from mcap.reader import make_reader

    path, data, full = recording
    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes[5]
    # chunk record: opcode, length, start, end, uncompressed size, crc, compression (u32 + name), data (u64 + bytes)
    name_at = index.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4
    offset = name_at + 1 if where == "compression name" else name_at + len(index.compression) + 8 + 10
    broken = bytearray(data)
    broken[offset] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(broken))
    report = ReadReport(str(bad))
    got = [key((m.topic, m.log_time_ns, m.message)) for m in read_messages(bad, report=report)]
    with open(path, "rb") as f:
        in_chunk = {(m.log_time) for _, _, m in make_reader(f).iter_messages(
            starting_at=index.message_start_time, ending_before=index.message_end_time + 1)}
    expected = [key(m) for m in full if m[1] not in in_chunk]
    assert got == expected  # everything but that chunk, in order
    assert report.finalised and not report.complete
    assert report.skipped_bytes == index.chunk_length and report.unreadable_bytes == index.chunk_length
    assert "skipped" in report.problems[0]


def test_unusable_files_raise_clear_errors(tmp_path):
    with pytest.raises(RecordingError, match="no such file") as err:
        list(read_messages(tmp_path / "missing.mcap"))
    assert "missing.mcap" in str(err.value)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty file"):
        list(read_messages(empty))
    text = tmp_path / "notes.mcap"
    text.write_text("these are not the bytes you are looking for")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(read_messages(text))
    with pytest.raises(RecordingError, match="is a directory"):
        McapRecording(tmp_path)


def _foreign_file(path, schema_name: str, encoding: str = "cdr") -> None:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema(schema_name, "ros2msg", b"float64 value\n")
        cid = w.register_channel("/thing", encoding, sid)
        w.add_message(cid, 1, b"\x00\x01\x00\x00" + b"\x00" * 8, 1)
        w.finish()


def test_unknown_type_and_encoding(tmp_path):
    unknown = tmp_path / "unknown.mcap"
    _foreign_file(unknown, "nonexistent_msgs/msg/Thing")
    with pytest.raises(RecordingError, match=r"'/thing'.*nonexistent_msgs/msg/Thing.*not installed") as err:
        list(read_messages(unknown))
    assert str(unknown) in str(err.value)
    assert list(read_messages(unknown, topics=["/other"])) == []  # not asked for: no error
    json_channel = tmp_path / "json.mcap"
    _foreign_file(json_channel, "std_msgs/msg/Float64", encoding="json")
    with pytest.raises(RecordingError, match="message encoding 'json'"):
        list(read_messages(json_channel))


def test_file_of_another_writer_reads(tmp_path):
    from mcap_ros2.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data\n")
        for i in range(5):
            w.write_message("/chatter", schema, {"data": f"hello {i}"}, log_time=1000 + i, publish_time=999 + i)
        w.finish()
    got = list(read_messages(path))
    assert [(m.topic, m.type_name, m.log_time_ns, m.publish_time_ns, m.message.data) for m in got] == [
        ("/chatter", "std_msgs/msg/String", 1000 + i, 999 + i, f"hello {i}") for i in range(5)]


def test_reading_api_is_importable_from_the_package_as_documented():
    # README: "read_messages, recover of gear_dynamics_ros.recording"
    from gear_dynamics_ros import recording
    from gear_dynamics_ros.recording import reader

    assert recording.read_messages is reader.read_messages and recording.recover is reader.recover
