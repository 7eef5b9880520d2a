"""sim_node pieces in this process: message packing, and the divergence guard (a poisoned stepper)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from tests.support import DDS_SETTINGS

pytestmark = pytest.mark.ros


def test_pack_and_decode_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages

    rng = np.random.default_rng(0)
    t, x, xd = np.arange(7) / 51200.0, rng.normal(size=(7, 15)), rng.normal(size=(7, 15))
    msg = deserialize_message(serialize_message(messages.pack_samples(t, x, xd)), Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("samples", 7, 7 * 31), ("channels", 31, 31)]
    for a, b in zip(messages.decode_batch(msg), (t, x, xd), strict=True):
        np.testing.assert_array_equal(a, b)
    tau = t * 33848.9
    ev = messages.decode_poincare(messages.pack_poincare(t, tau, x, xd))
    for a, b in zip(ev, (t, tau, x, xd), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="expected"):
        messages.decode_batch(messages.pack_poincare(t, tau, x, xd))
    empty = messages.decode_batch(messages.pack_samples(t[:0], x[:0], xd[:0]))
    assert empty[1].shape == (0, 15)
    names = messages.sample_columns(["a", "b"])
    assert names == ["t", "a", "b", "xdot_a", "xdot_b"]


@pytest.mark.parametrize("rows, columns", [(7, 31), (0, 31), (1, 1), (512, 31), (3, 32)])
def test_directly_serialized_tables_are_the_messages_rclpy_would_serialize(rows, columns):
    """sim_node publishes bytes built by serialize_table; a subscriber must get the same message as from
    pack_table, for every label length and shape (CDR alignment depends on both)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages

    table = np.random.default_rng(rows).normal(size=(rows, columns))
    for label in (messages.SAMPLES_LABEL, messages.EVENTS_LABEL, "s", "abcd"):
        data = messages.serialize_table(table, label)
        reference = serialize_message(messages._pack(table, label))
        assert len(data) == len(reference)
        msg = deserialize_message(data, Float64MultiArray)
        assert msg == messages._pack(table, label)
        np.testing.assert_array_equal(messages.decode_rows(msg), table)
    t, x, xd = table[:, 0], np.ones((rows, 15)), np.zeros((rows, 15))
    msg = deserialize_message(messages.serialize_samples(t, x, xd), Float64MultiArray)
    assert msg == messages.pack_samples(t, x, xd)
    msg = deserialize_message(messages.serialize_poincare(t, 2 * t, x, xd), Float64MultiArray)
    assert msg == messages.pack_poincare(t, 2 * t, x, xd)
    assert messages.direct_serialization_matches()  # so the bytes above are the directly built ones


@pytest.mark.parametrize("rows, columns", [(7, 31), (0, 31), (1, 1), (512, 31), (3, 32)])
def test_tables_read_from_cdr_bytes_equal_the_deserialized_messages(rows, columns):
    """The analysis node reads mesh_displacement and poincare straight from their bytes
    (messages.rows_from_cdr); on rclpy's own serialization, for every shape, label length and data
    offset (CDR alignment depends on all three), that must give the table rclpy's deserialization gives."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    from gear_dynamics_ros.nodes import messages

    table = np.random.default_rng(rows + 1).normal(size=(rows, columns))
    for row_label in (messages.SAMPLES_LABEL, messages.EVENTS_LABEL, "s", "abcd"):
        for offset in (0, 1, 3):
            layout = MultiArrayLayout(dim=[MultiArrayDimension(label=row_label, size=rows, stride=rows * columns),
                                           MultiArrayDimension(label=messages.CHANNELS_LABEL, size=columns,
                                                               stride=columns)], data_offset=offset)
            msg = Float64MultiArray(layout=layout, data=np.concatenate((np.full(offset, 9.0), table.ravel())))
            data = serialize_message(msg)
            expected = messages._rows([(row_label, rows), (messages.CHANNELS_LABEL, columns)], offset,
                                      np.frombuffer(deserialize_message(data, Float64MultiArray).data), row_label)
            np.testing.assert_array_equal(messages.rows_from_cdr(data, row_label), expected)
            np.testing.assert_array_equal(expected, table)
            with pytest.raises(ValueError, match="expected"):  # the other label
                messages.rows_from_cdr(data, "other")
            for cut in (3, 9, len(data) - 8):  # truncated bytes: refused, never a wrong table
                if 0 < cut < len(data) and rows * columns:
                    with pytest.raises(ValueError):
                        messages.rows_from_cdr(data[:cut], row_label)
    t, x, xd = table[:, 0], np.ones((rows, 15)), np.zeros((rows, 15))
    for got, want in zip(messages.decode_batch_cdr(messages.serialize_samples(t, x, xd)), (t, x, xd), strict=True):
        np.testing.assert_array_equal(got, want)
    ev = messages.decode_poincare_cdr(serialize_message(messages.pack_poincare(t, 2 * t, x, xd)))
    for got, want in zip(ev, (t, 2 * t, x, xd), strict=True):
        np.testing.assert_array_equal(got, want)
    big_endian = b"\x00\x00" + serialize_message(messages.pack_samples(t, x, xd))[2:]
    with pytest.raises(ValueError, match="little-endian"):
        messages.rows_from_cdr(big_endian)


@pytest.fixture
def node(tmp_path, monkeypatch):
    import rclpy
    from rclpy.context import Context

    from gear_dynamics_ros.nodes.sim_node import SimNode

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path))
    for key, value in DDS_SETTINGS.items():
        monkeypatch.setenv(key, value)
    context = Context()
    rclpy.init(context=context, domain_id=random.randint(1, 200))
    n = SimNode(context=context)
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    n.published = {"samples": [], "diagnostics": []}
    # the node publishes the batches serialized (messages.serialize_samples)
    n._pubs["mesh_displacement"].publish = lambda data: n.published["samples"].append(deserialize_message(data, Float64MultiArray))
    n._diag_pub.publish = n.published["diagnostics"].append
    n._realtime = False  # one nominal batch per call, independent of the wall clock
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=context)


def test_data_publishers_go_without_event_handlers_and_inputs_keep_theirs(node):
    quiet = [node._description_pub, node._diag_pub, *node._pubs.values()]
    assert set(node._pubs) == {"mesh_displacement", "poincare", "mesh_physical", "accelerometer", "tachometer/pulses"}
    assert all(not pub.event_handlers for pub in quiet)
    inputs = [s for s in node.subscriptions if s.topic_name in ("/speed", "/damping")]
    assert len(inputs) == 2 and all(s.event_handlers for s in inputs)


@pytest.mark.parametrize("how", ["non-finite", "diverged"])
def test_divergence_guard_restarts_and_reports(node, how):
    from diagnostic_msgs.msg import DiagnosticStatus

    from gear_dynamics_ros.nodes.messages import decode_batch

    stepper = node._stepper
    real_advance = stepper.advance

    def poisoned(n):
        block = real_advance(n)
        if how == "non-finite":
            block.x[100:, 3] = np.nan
        else:
            block.diverged = True
        return block

    stepper.advance = poisoned
    node._on_batch()
    del stepper.advance
    node._on_batch()
    node._publish_diagnostics()

    kept = 100 if how == "non-finite" else 512
    t1, x1, _ = decode_batch(node.published["samples"][0])
    t2, x2, _ = decode_batch(node.published["samples"][1])
    assert len(t1) == kept and len(t2) == 512 and np.isfinite(x1).all() and np.isfinite(x2).all()
    assert t2[0] == pytest.approx(t1[0] + 512 / 51200.0, rel=1e-12)  # time kept running through the restart
    assert stepper.stats.restarts == 1 and node._restarts == 1
    status = node.published["diagnostics"][-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.ERROR and "diverged" in status.message
    assert values["restarts"] == "1" and "restarted" in values["last_divergence"]


def test_diagnostics_report_the_error_estimate_and_follow_changes(node):
    """/diagnostics carries the tolerance, the steps per sample and the stepper's error estimate; omega_m 6 needs
    more than 3 steps for 1e-4 (3.1e-3 at 3), and a looser tolerance set at runtime gives them back."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    def report() -> tuple[int, dict[str, str]]:
        node._on_batch()
        node._publish_diagnostics()
        status = node.published["diagnostics"][-1].status[0]
        return status.level, {kv.key: kv.value for kv in status.values}

    level, values = report()
    assert level == DiagnosticStatus.OK
    assert values["steps_per_sample"] == "3" and float(values["tolerance"]) == 1e-4
    assert 0 < float(values["error_estimate"]) <= 1e-4 and float(values["error_probe_ms"]) > 0
    assert node.set_parameters([Parameter("omega_m", value=6.0)])[0].successful
    _, values = report()
    assert int(values["steps_per_sample"]) > 3 and float(values["error_estimate"]) <= 1e-4
    assert node.set_parameters([Parameter("tolerance", value=1e-2)])[0].successful
    _, values = report()
    assert values["steps_per_sample"] == "3" and 1e-4 < float(values["error_estimate"]) <= 1e-2
