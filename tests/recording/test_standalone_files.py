"""Every file a recorder starts stands alone: split files, files after a retry and after a restart of the
recording begin with the last message of each latched topic, so that any one of them analyses and replays."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gear_dynamics_ros.recording.reader import ReadReport, read_messages
from gear_dynamics_ros.recording.writer import LATCHED_COPIES, McapRecorder
from tests.support import FLOAT_ARRAY, MATCH_TIMEOUT_S, ROOT, float_array, latched_qos, serialize

from .test_writer import RLIMIT_CHILD

T0 = 1_700_000_000_000_000_000
STRING = "std_msgs/msg/String"
BATCH_NS = 10_000_000  # 100 batches per second of log time, as sim_node sends them


def summary_of(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    return summary.statistics, counts, metadata


def test_every_split_file_starts_with_the_last_latched_messages(tmp_path):
    from std_msgs.msg import String

    rec = McapRecorder(tmp_path, split_size_bytes=20_000, chunk_size=4096, compression="none")
    rec.add_topic("/samples", FLOAT_ARRAY)
    rec.add_topic("/desc", STRING, latched_qos())  # latched from its QoS
    rec.add_topic("/state", STRING, latched=True)  # latched by the caller's word
    written = []  # (topic, log, publish, value) as given to write()

    def put(topic: str, data: bytes, log: int, value) -> None:
        assert rec.write(topic, data, log, log - 500)
        written.append((topic, log, log - 500, value))

    put("/desc", serialize(String(data="desc 1")), T0, "desc 1")
    for i in range(300):
        log = T0 + (i + 1) * BATCH_NS
        if i == 120:
            put("/desc", serialize(String(data="desc 2")), log - 1, "desc 2")  # the state changes on the way
        if i == 30:
            put("/state", serialize(String(data="state")), log - 1, "state")
        put("/samples", serialize(float_array(i)), log, float(i))
    rec.close()
    assert len(rec.files) >= 5
    assert rec.messages_written == len(written)  # the copies are not messages received

    stream = []
    total_in_files = 0
    desc_seen = "desc 1"
    for k, path in enumerate(rec.files):
        report = ReadReport(path)
        got = list(read_messages(path, report=report))
        assert report.complete
        stats, counts, metadata = summary_of(path)
        assert stats.message_count == len(got) == sum(counts.values())  # Statistics count what is in the file
        total_in_files += stats.message_count
        if k == 0:
            assert got[0].topic == "/desc" and report.latched_copies == 0 and LATCHED_COPIES not in metadata
        else:
            # the copies come first, at the log time of the file's first own message, with their publish time
            first_own = next(m for m in got if m.topic == "/samples")
            copies = got[: len(metadata[LATCHED_COPIES])]
            assert {m.topic for m in copies} == set(metadata[LATCHED_COPIES]) <= {"/desc", "/state"}
            assert "/desc" in metadata[LATCHED_COPIES]
            assert all(m.log_time_ns == first_own.log_time_ns == stats.message_start_time for m in copies)
            desc_copy = next(m for m in copies if m.topic == "/desc")
            assert desc_copy.message.data == desc_seen  # the last description before this file
            original = next(w for w in written if w[0] == "/desc" and w[3] == desc_seen)
            assert desc_copy.publish_time_ns == original[2]
            assert report.latched_copies == len(copies)
        for m in got:
            if m.topic == "/desc":
                desc_seen = m.message.data
        # read one after another without the copies of the later files: each message once, in order
        stream += [(m.topic, m.log_time_ns, m.publish_time_ns,
                    m.message.data if m.topic != "/samples" else m.message.data[0])
                   for m in read_messages(path, latched_copies=(k == 0))]
    assert stream == written
    assert total_in_files == rec.messages_written + sum(
        len(summary_of(p)[2].get(LATCHED_COPIES, {})) for p in rec.files)
    # sequence numbers: a copy keeps the original's, so a reader of several files can tell it is the same message
    from mcap.reader import make_reader

    sequences = []
    for path in rec.files:
        with open(path, "rb") as f:
            sequences += [(c.topic, m.sequence) for _, c, m in make_reader(f).iter_messages(log_time_order=False)
                          if c.topic == "/desc"]
    assert {s for _, s in sequences} == {1, 2}


def test_a_file_after_a_retry_starts_with_the_latched_state(tmp_path, env):
    """RLIMIT_FSIZE fails the first file (EFBIG); the file the retry starts has the description."""
    child = RLIMIT_CHILD.replace(
        'rec.add_topic("/samples", "std_msgs/msg/Float64MultiArray")',
        'rec.add_topic("/samples", "std_msgs/msg/Float64MultiArray")\n'
        'from rclpy.qos import DurabilityPolicy, QoSProfile\n'
        'from std_msgs.msg import String\n'
        'rec.add_topic("/desc", "std_msgs/msg/String", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))\n'
        'rec.write("/desc", serialize(String(data="the description")), 999, 998)')
    assert child != RLIMIT_CHILD
    out = tmp_path / "rec"
    done = subprocess.run([sys.executable, "-c", child, str(out)], check=False, cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    state = json.loads(done.stdout.strip().splitlines()[-1])
    assert "EFBIG" in state["error"] and state["retry"] is True
    _, second = state["files"]
    got = [(m.topic, m.log_time_ns, m.publish_time_ns) for m in read_messages(second)]
    assert got == [("/desc", 10**9, 998), ("/samples", 10**9, 10**9)]
    assert [m.message.data for m in read_messages(second, topics=["/desc"])] == ["the description"]


def test_a_latched_message_dropped_while_failing_starts_the_next_file(tmp_path):
    from std_msgs.msg import String

    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the directory should be")
    rec = McapRecorder(blocker / "rec")
    rec.add_topic("/samples", FLOAT_ARRAY)
    rec.add_topic("/desc", STRING, latched_qos())
    assert not rec.healthy
    assert rec.write("/desc", serialize(String(data="while failing")), T0, T0 - 7) is False
    blocker.unlink()
    assert rec.retry()
    assert rec.write("/samples", serialize(float_array(3)), T0 + 5, T0 + 5)
    rec.close()
    assert rec.messages_written == 1 and rec.messages_dropped == 1
    got = list(read_messages(rec.files[0]))
    assert [(m.topic, m.log_time_ns, m.publish_time_ns) for m in got] == [("/desc", T0 + 5, T0 - 7),
                                                                          ("/samples", T0 + 5, T0 + 5)]
    assert got[0].message.data == "while failing"
    with pytest.raises(ValueError, match="not latched"):
        rec.hold_latched("/samples", b"", 0)


def _sim_stream(directory: Path, **split) -> McapRecorder:
    """sim_node's description (latched) and 60 batches of 512 samples (0.6 s of log time), recorded with split."""
    from gear_dynamics_ros.nodes.mcap_recording import DATA_QOS, LATCHED_QOS
    from tests.support import stream_messages

    desc, batches = stream_messages(60)
    rec = McapRecorder(directory, **split)
    rec.add_topic("/mesh_displacement", FLOAT_ARRAY, DATA_QOS)
    rec.add_topic("/mesh_displacement/description", STRING, LATCHED_QOS)
    rec.write("/mesh_displacement/description", desc, T0, T0)
    for i, batch in enumerate(batches):
        log = T0 + (i + 1) * BATCH_NS
        rec.write("/mesh_displacement", batch, log, log)
    rec.close()
    return rec


def analyze(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "analyze", *args], check=False, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_each_split_file_analyses_alone(tmp_path):
    rec = _sim_stream(tmp_path / "rec", split_duration_s=0.2)
    assert len(rec.files) == 4
    samples = []
    for k, path in enumerate(rec.files):
        done = analyze(path, "--out", str(tmp_path / f"analysis_{k}"))
        assert done.returncode == 0, done.stderr  # before: "no /mesh_displacement/description message"
        (segment,) = json.loads(done.stdout)["segments"]
        batches = sum(1 for m in read_messages(path, topics=["/mesh_displacement"]))
        assert segment["samples"] == 512 * batches and segment["xi"] == 0.1
        assert segment["start_s"] == 0.0  # the file's time starts at its own first message
        samples.append(segment["samples"])
    assert sum(samples) == 60 * 512
    # all files together: one segment of every sample, not one copy more
    done = analyze(*rec.files, "--out", str(tmp_path / "analysis_all"))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    (segment,) = summary["segments"]
    assert segment["samples"] == 60 * 512 and summary["inputs"] == 0


@pytest.mark.ros
def test_a_later_split_file_replays_alone_with_its_description(tmp_path, ros_env):
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    from tests.support import Probe, Replay, subscribe_latched

    rec = _sim_stream(tmp_path / "rec", split_duration_s=0.2)
    last = rec.files[-1]
    batches = sum(1 for _ in read_messages(last, topics=["/mesh_displacement"]))
    probe = Probe(ros_env["domain"])
    replay = None
    try:
        desc = subscribe_latched(probe, "/mesh_displacement/description")
        got: list[int] = []
        probe.subs["samples"] = probe.node.create_subscription(
            Float64MultiArray, "/mesh_displacement", lambda m: got.append(len(m.data)), QoSProfile(depth=1000))
        replay = Replay(ros_env["env"], ros_env["logs"], last, "--wait-for-subscribers", str(MATCH_TIMEOUT_S))
        probe.spin_until(lambda: (len(got) >= batches and desc) or replay.proc.poll() is not None,
                         MATCH_TIMEOUT_S + 30, "the replayed file")
        assert replay.wait() == 0, replay.stderr()
        probe.spin_until(lambda: desc, 5, "the latched description")
        assert len(got) == batches
        assert json.loads(desc[0])["sample_rate_hz"] == 51200.0
    finally:
        if replay is not None:
            replay.kill()
        probe.close()


@pytest.fixture
def make_recorder(make_inprocess):
    from gear_dynamics_ros.nodes.recorder_node import RecorderNode

    return lambda **overrides: make_inprocess(RecorderNode, **overrides)


@pytest.mark.ros
def test_record_off_and_on_again_starts_with_the_latched_state(make_recorder, tmp_path):
    """recorder_node: a description that came while recording was off starts the next file."""
    from rclpy.parameter import Parameter

    from tests.support import feed, stream_messages

    desc, batches = stream_messages(4)
    node = make_recorder(record_dir=str(tmp_path / "rec"))
    feed(node, "/mesh_displacement/description", desc, stamp_ns=T0)
    feed(node, "/mesh_displacement", batches[0], stamp_ns=T0 + 1)
    assert node.set_parameters([Parameter("record", value=False)])[0].successful
    feed(node, "/mesh_displacement/description", desc, stamp_ns=T0 + 2)  # not recorded, but remembered
    assert node.set_parameters([Parameter("record", value=True)])[0].successful
    feed(node, "/mesh_displacement", batches[1], stamp_ns=T0 + 3)
    node.stop_recording()
    first, second = sorted((tmp_path / "rec").glob("*.mcap"))
    assert summary_of(first)[1] == {"/mesh_displacement/description": 1, "/mesh_displacement": 1}
    _, counts, metadata = summary_of(second)
    assert counts == {"/mesh_displacement/description": 1, "/mesh_displacement": 1}
    assert set(metadata[LATCHED_COPIES]) == {"/mesh_displacement/description"}
    done = analyze(str(second), "--out", str(tmp_path / "analysis"))
    assert done.returncode == 0, done.stderr
