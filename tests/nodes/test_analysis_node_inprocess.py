"""analysis_node pieces in this process: the spectrum message, refusals, and recording to an unwritable place."""

from __future__ import annotations

import numpy as np
import pytest

from tests.support import feed as _feed
from tests.support import stream_messages, wait_for_writer

pytestmark = pytest.mark.ros

RATE = 51200.0


def test_spectrum_message_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.analysis.rolling import Spectrum
    from gear_dynamics_ros.nodes.analysis_node import decode_spectrum, pack_spectrum

    f = np.arange(5) * 6.25
    psd = np.arange(10, dtype=float).reshape(5, 2)
    s = Spectrum(f, psd, ("x_r1p1", "x_s1p1"), 1.0, 2.0, 8, 1, (1.0, 0.2), {})
    msg = deserialize_message(serialize_message(pack_spectrum(s)), Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("bins", 5, 15),
                                                                      ("frequency_hz,x_r1p1,x_s1p1", 3, 3)]
    columns, table = decode_spectrum(msg)
    assert columns == ["frequency_hz", "x_r1p1", "x_s1p1"]
    np.testing.assert_array_equal(table, np.column_stack((f, psd)))
    # what a consumer without this package does
    cols = msg.layout.dim[1].label.split(",")
    rows = np.frombuffer(msg.data).reshape(msg.layout.dim[0].size, msg.layout.dim[1].size)
    np.testing.assert_array_equal(rows[:, cols.index("x_s1p1")], psd[:, 1])


@pytest.fixture
def make_node(make_inprocess):
    from gear_dynamics_ros.nodes.analysis_node import AnalysisNode

    return lambda **overrides: make_inprocess(AnalysisNode, **overrides)


def _status(node, name: str):
    node._publish_diagnostics()
    status = next(s for s in node.diagnostics[-1].status if s.name == f"analysis_node: {name}")
    return status, {kv.key: kv.value for kv in status.values}


def test_unknown_channel_is_refused_naming_the_allowed_ones(make_node):
    from rclpy.parameter import Parameter

    node = make_node(record=False)
    desc, _ = stream_messages(0)
    _feed(node, "/mesh_displacement/description", desc)
    result = node.set_parameters([Parameter("spectrum_channels", value=["x_r1p1", "x_nope"])])[0]
    assert not result.successful
    assert "unknown channel 'x_nope'" in result.reason and "x_s1p1" in result.reason and "x_c1s2" in result.reason
    result = node.set_parameters([Parameter("welch_length", value=60000)])[0]
    assert not result.successful and "longer than the spectrum window" in result.reason
    result = node.set_parameters([Parameter("record_dir", value="/tmp/elsewhere")])[0]
    assert not result.successful and "read-only" in result.reason
    assert node.get_parameter("spectrum_channels").value == ["x_r1p1"]
    result = node.set_parameters([Parameter("spectrum_channels", value=["x_s1p1", "x_r1p1"]),
                                  Parameter("welch_length", value=4096)])[0]
    assert result.successful, result.reason
    assert node._analysis.settings.spectrum_channels == ("x_s1p1", "x_r1p1")
    _, values = _status(node, "stream")
    assert values["refused_parameters"] == "3" and "record_dir" in values["last_refused_parameter"]


def test_unwritable_directory_is_an_error_the_analysis_goes_on_and_retry_recovers(make_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    pytest.importorskip("gear_dynamics_ros.recording.writer")
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the recording directory should be")
    node = make_node(record=True, record_dir=str(blocker / "recordings"), spectrum_window_s=0.2, welch_length=2048,
                     settle_s=0.0)
    status, values = _status(node, "recording")
    assert status.level == DiagnosticStatus.ERROR
    assert "not_a_directory" in values["last_error"] and status.message == values["last_error"]

    desc, batches = stream_messages(40)
    _feed(node, "/mesh_displacement/description", desc)
    for b in batches[:25]:
        _feed(node, "/mesh_displacement", b)
    node._on_spectrum_tick()
    assert node._spectrum is not None  # the analysis goes on without the recorder
    assert abs(node._spectrum.peaks["x_r1p1"][0].frequency_hz - 1828.2) <= node._spectrum.bin_hz

    wait_for_writer(node)  # taken (and dropped) by the writer thread before the retry below
    blocker.unlink()  # the directory can be made now: the 10 s retry starts a file
    node._retry_recording()
    for b in batches[25:]:
        _feed(node, "/mesh_displacement", b)
    status, values = _status(node, "recording")
    assert status.level == DiagnosticStatus.OK, status.message
    assert values["last_error"] == "none" and int(values["dropped_messages"]) >= 26  # while it could not write
    path = values["file"]
    node.stop_recording()  # writes what is queued, then finalises

    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    assert counts["/mesh_displacement"] == 15


def test_record_can_be_switched_at_runtime(make_node, tmp_path):
    from rclpy.parameter import Parameter

    pytest.importorskip("gear_dynamics_ros.recording.writer")
    node = make_node(record=True, record_dir=str(tmp_path / "rec"))
    desc, batches = stream_messages(4)
    _feed(node, "/mesh_displacement/description", desc)
    _feed(node, "/mesh_displacement", batches[0])
    assert node.set_parameters([Parameter("record", value=False)])[0].successful
    _feed(node, "/mesh_displacement", batches[1])  # not recorded
    assert node.set_parameters([Parameter("record", value=True)])[0].successful
    _feed(node, "/mesh_displacement", batches[2])
    node.stop_recording()

    from mcap.reader import make_reader

    files = sorted((tmp_path / "rec").glob("*.mcap"))
    assert len(files) == 2
    counts = []
    for path in files:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts.append({topics[k]: v for k, v in summary.statistics.channel_message_counts.items()})
    assert counts[0]["/mesh_displacement"] == 1 and counts[1]["/mesh_displacement"] == 1
