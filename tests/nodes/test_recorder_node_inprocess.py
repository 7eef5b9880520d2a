"""recorder_node in this process: gaps it counts, parameter refusals, an unwritable directory and its retry,
the runtime switch. (Over DDS, from other processes: test_end_to_end.py.)"""

from __future__ import annotations

import pytest

from tests.support import feed, stream_messages, wait_for_writer

pytestmark = pytest.mark.ros


@pytest.fixture
def make_recorder(make_inprocess):
    from gear_dynamics_ros.nodes.recorder_node import RecorderNode

    return lambda **overrides: make_inprocess(RecorderNode, **overrides)


def _feed(node, topic: str, data: bytes) -> None:
    feed(node, topic, data, stamp_ns=1)


def _recording(node):
    node._publish_diagnostics()
    (status,) = node.diagnostics[-1].status
    assert status.name == "recorder_node: recording"
    return status, {kv.key: kv.value for kv in status.values}


def _counts(path) -> dict[str, int]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    return {topics[k]: v for k, v in summary.statistics.channel_message_counts.items()}


def test_recorder_counts_gaps_and_restarts_and_records_every_topic(make_recorder, tmp_path):
    from gear_dynamics_ros.nodes.recorder_node import recorded_topics

    node = make_recorder(record_dir=str(tmp_path / "rec"))
    names = {s.topic_name for s in node._subs}
    assert {"/mesh_displacement", "/poincare", "/mesh_physical", "/accelerometer", "/tachometer/pulses", "/speed",
            "/damping", "/spectrum", "/motion", "/condition", "/diagnostics", "/clock",
            "/mesh_displacement/description", "/ground_truth"} == names == {node.resolve_topic_name(t[0]) for t in recorded_topics()}
    desc, batches = stream_messages(6)
    _, restart = stream_messages(1)
    _feed(node, "/mesh_displacement/description", desc)
    for b in batches[:3] + batches[4:]:  # batch 3 (512 samples) never arrives
        _feed(node, "/mesh_displacement", b)
    _feed(node, "/mesh_displacement", restart[0])  # the source started again from t = 0
    status, values = _recording(node)
    assert (values["gaps"], values["missing_samples"], values["restarts"], values["batches"]) == ("1", "512", "1", "6")
    assert "1 gaps" in status.message
    node.stop_recording()
    (path,) = sorted((tmp_path / "rec").glob("*.mcap"))
    assert _counts(path) == {"/mesh_displacement/description": 1, "/mesh_displacement": 6}


def test_recorder_parameters_are_checked(make_recorder):
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.parameter import Parameter

    from gear_dynamics_ros.model.parameters import ParameterError

    node = make_recorder(record=False)
    result = node.set_parameters([Parameter("record_dir", value="/tmp/elsewhere")])[0]
    assert not result.successful and "read-only" in result.reason
    result = node.set_parameters([Parameter("record", value="yes")])[0]
    assert not result.successful and "type" in result.reason.lower()
    _, values = _recording(node)
    assert values["refused_parameters"] == "2" and "wrong type" in values["last_refused_parameter"]
    assert node.get_parameter("record_dir").value == "./recordings" and node.get_parameter("record").value is False
    with pytest.raises(ParameterError, match="record_compression = 'lz5': not allowed; allowed: one of 'zstd', 'none'"):
        make_recorder(record_compression="lz5")
    with pytest.raises(InvalidParameterValueException, match="record_split_size_mb out of range"):
        make_recorder(record_split_size_mb=-1.0)  # rclpy's range check of the descriptor, before ours


def test_recorder_unwritable_directory_is_reported_and_retry_recovers(make_recorder, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the recording directory should be")
    node = make_recorder(record_dir=str(blocker / "recordings"))
    status, values = _recording(node)
    assert status.level == DiagnosticStatus.ERROR
    assert "not_a_directory" in values["last_error"] and status.message == values["last_error"]
    desc, batches = stream_messages(6)
    _feed(node, "/mesh_displacement/description", desc)
    _feed(node, "/mesh_displacement", batches[0])  # nowhere to go: dropped, the node goes on
    wait_for_writer(node)  # taken (and dropped) by the writer thread before the retry below

    blocker.unlink()
    node._retry_recording()
    for b in batches[1:3]:
        _feed(node, "/mesh_displacement", b)
    status, values = _recording(node)
    assert status.level == DiagnosticStatus.OK, status.message
    first = values["file"]
    # the runtime switch: off (the file is finalised), then on (a new file)
    assert node.set_parameters([Parameter("record", value=False)])[0].successful
    _feed(node, "/mesh_displacement", batches[3])  # not recorded
    assert node.set_parameters([Parameter("record", value=True)])[0].successful
    _feed(node, "/mesh_displacement", batches[4])
    node.stop_recording()
    files = sorted((blocker / "recordings").glob("*.mcap"))
    assert len(files) == 2 and str(files[0]) == first
    # the description fed while nothing could be written, and while recording was off, starts each file
    assert _counts(files[0]) == {"/mesh_displacement/description": 1, "/mesh_displacement": 2}
    assert _counts(files[1]) == {"/mesh_displacement/description": 1, "/mesh_displacement": 1}
