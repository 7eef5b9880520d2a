"""The view's channels without DDS: decimation, messages, signal lookup, and the Foxglove server with a real
protocol client on 127.0.0.1."""

from __future__ import annotations

import json
import math
import socket
import time

import numpy as np
import pytest

from gear_dynamics_ros.model.parameters import ParameterError
from gear_dynamics_ros.nodes import messages
from gear_dynamics_ros.nodes import view_channels as vc

from .client import SUBPROTOCOL, FoxgloveClient, decode_message_data

FS = 51200.0


def test_rate_gate_keeps_the_mean_rate_and_allows_no_burst_after_a_pause():
    gate = vc.RateGate(10.0)
    arrivals = np.arange(0.0, 10.0, 0.01) + 0.003 * np.sin(np.arange(1000))  # 100 batches/s, jittered
    opened = [t for t in arrivals if gate.due(t)]
    assert len(opened) in (100, 101)  # 10/s, not fewer for arrivals that come just after each deadline
    assert min(np.diff(opened)) > 0.08
    later = [t for t in np.arange(20.0, 21.0, 0.01) if gate.due(t)]  # after a 10 s pause
    assert len(later) in (10, 11) and min(np.diff(later)) > 0.08


def test_sample_window_is_the_newest_contiguous_samples():
    w = vc.SampleWindow(1024, FS)
    k = 0
    for _ in range(5):  # 512-sample batches, as sim_node publishes them
        t = (k + np.arange(512)) / FS
        w.add_samples(t, np.sin(t))
        k += 512
    rows = w.rows()
    assert rows.shape == (1024, 2) and len(w) == 1024
    assert np.allclose(np.diff(rows[:, 0]), 1 / FS, rtol=0, atol=1e-12) and rows[-1, 0] == (k - 1) / FS
    assert np.array_equal(rows[:, 1], np.sin(rows[:, 0]))
    t = (k + 100 + np.arange(512)) / FS  # 100 samples missing: the window starts afresh
    w.add_samples(t, t)
    assert w.gaps == 1 and len(w) == 512 and w.rows()[0, 0] == t[0]


def test_tail_copies_what_it_keeps():
    buf = np.arange(6.0).reshape(3, 2)
    tail = vc.Tail(10)
    tail.add(buf)
    buf[:] = -1  # a message buffer reused
    assert tail.rows()[0].tolist() == [0.0, 1.0]


def test_poincare_scatter_keeps_the_newest_and_resets():
    s = vc.PoincareScatter(2048)
    for i in range(0, 3000, 57):  # about 57 events per batch
        s.add(np.column_stack((np.arange(i, i + 57), -np.arange(i, i + 57))).astype(float))
    doc = vc.poincare_message("x_r1p1", s)
    assert doc["count"] == 2048 == len(doc["x"]) == len(doc["dxdtau"]) and doc["events"] == 3021
    assert doc["x"][-1] == 3020 and doc["dxdtau"][0] == -(3021 - 2048)
    s.reset("damping message xi = 0.05")
    doc = vc.poincare_message("x_r1p1", s)
    assert doc == {"channel": "x_r1p1", "generation": 1, "reset_reason": "damping message xi = 0.05", "events": 0,
                   "count": 0, "x": [], "dxdtau": []}


def test_non_finite_numbers_go_out_as_null():
    assert vc.finite_list([1.0, math.nan, math.inf, -2.5]) == [1.0, None, None, -2.5]
    with pytest.raises(ValueError):
        vc.encode({"x": math.nan})
    table = np.column_stack((np.arange(5) * 6.25, [0.0, 1e-3, 1.0, 1e-2, 0.0]))
    doc = vc.spectrum_message("x_r1p1", ["frequency_hz", "x_r1p1"], table)
    assert doc["power_db"] == [None, -30.0, 0.0, -20.0, None] and doc["peak_hz"] == 12.5 and doc["bin_hz"] == 6.25
    assert json.loads(vc.encode(doc))["power"] == table[:, 1].tolist()
    assert vc.spectrum_message("x_s1p1", ["frequency_hz", "x_r1p1"], table) is None


def description() -> dict:
    """A stream description as sim_node publishes it (the paper train's channels, sensor outputs on)."""
    from tests.support import PAPER_CHANNELS

    doc = messages.stream_description(PAPER_CHANNELS, FS, 33848.9, 5e-6, {"xi": 0.1, "input_speed": 3123.5})
    doc["sensor_topics"] = {name: {"columns": cols, "unit": messages.SENSOR_UNITS[name]}
                            for name, cols in messages.sensor_columns(PAPER_CHANNELS, 2).items()}
    return doc


def test_signals_are_found_in_the_description():
    sources = vc.signal_sources(description())
    assert sources["x_r1p1"] == ("mesh_displacement", 4, "dimensionless (xbar = x / b_c)")
    assert sources["xdot_x_r1p1"][:2] == ("mesh_displacement", 19)
    assert sources["a_stage1"] == ("accelerometer", 1, "m/s^2")
    assert sources["f_s1p1"] == ("mesh_physical", 1, "N")
    assert sources["x_s1p1_m"][:2] == ("mesh_physical", 16) and sources["x_s1p1_m"][2].startswith("m")
    assert "t" not in sources
    line = vc.unknown_signal_message("a_stage3", sources)
    assert "\n" not in line and line.startswith("signals: 'a_stage3' is not a column of the stream; allowed: ")
    # a fleet gearbox's default streams: no mesh_displacement, so none of its columns is offered
    fleet = {**description(), "streams": ["poincare", "accelerometer", "tachometer/pulses"]}
    fleet["sensor_topics"] = {k: v for k, v in fleet["sensor_topics"].items() if k in fleet["streams"]}
    sources = vc.signal_sources(fleet)
    assert "x_r1p1" not in sources and "f_s1p1" not in sources and sources["a_stage1"] == ("accelerometer", 1, "m/s^2")
    assert "accelerometer: a_stage1, a_stage2, input_shaft_angle" in line


def test_motion_and_operating_point_messages():
    assert [vc.class_code(lbl, p) for lbl, p in [("period-1", 1), ("period-3", None), ("settling", None),
                                                 ("quasi-periodic", None), ("chaotic", None)]] == [1, 3, 0, -1, -2]
    doc = vc.motion_message({"label": "chaotic", "period": None, "zero_one_k": 0.93, "window": 256})
    assert doc["class_code"] == -2 and doc["zero_one_k"] == 0.93 and doc["period"] is None
    op = vc.operating_point({"xi": 0.1, "input_speed": 3123.5, "backlash": 1.0, "fault_gear": "none"},
                            {"xi": "0.08", "input_speed_rad_s": "3000.0", "backlash": "1.0"},
                            {"fault_gear": "sun", "fault_severity": "0.3"})
    assert op["xi"] == 0.08 and op["input_speed_rad_s"] == 3000.0 and op["fault_gear"] == "sun"
    assert op["fault_severity"] == 0.3 and op["source"] == "description, sim_node: simulation, sim_node: condition"
    ind = vc.indicators_message({"real_time_factor": "0.9981", "simulated_time_s": "2.5"},
                                {"rms": "1.5", "kurtosis": "nan"})
    assert ind["real_time_factor"] == 0.9981 and ind["rms"] == 1.5 and ind["kurtosis"] is None


def test_every_message_matches_its_schema_fields():
    s = vc.PoincareScatter(10)
    rows = np.column_stack((np.arange(4) / FS, np.arange(4.0)))
    built = {
        vc.WAVEFORM + "x_r1p1": vc.waveform_message("x_r1p1", "mesh_displacement", "", FS, rows),
        vc.SPECTRUM: vc.spectrum_message("x_r1p1", ["frequency_hz", "x_r1p1"], np.ones((3, 2))),
        vc.POINCARE: vc.poincare_message("x_r1p1", s),
        vc.MOTION: vc.motion_message({"label": "period-1", "period": 1}),
        vc.INDICATORS: vc.indicators_message({}, None),
        vc.OPERATING_POINT: vc.operating_point({}, None, None),
    }
    for topic, schema in vc.schemas(["x_r1p1"]).items():
        assert set(built[topic]) == set(schema["properties"]), topic


# ---------------------------------------------------------------------- the server

def test_server_speaks_the_protocol_and_builds_nothing_nobody_watches():
    server = vc.ViewServer("127.0.0.1", 0, ["x_r1p1"])
    try:
        client = FoxgloveClient(server.url)
        try:
            assert client.subprotocol == SUBPROTOCOL
            advertised = client.wait_channels(len(server.schemas))
            assert set(advertised) == set(server.schemas)
            assert json.loads(advertised[vc.MOTION]["schema"]) == vc.MOTION_SCHEMA
            assert not server.wanted(vc.MOTION)
            client.subscribe([vc.MOTION])
            deadline = time.monotonic() + 10
            while not server.wanted(vc.MOTION) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert server.wanted(vc.MOTION) and not server.wanted(vc.POINCARE)
            doc = vc.motion_message({"label": "period-2", "period": 2})
            server.send(vc.MOTION, doc, 1)
            while not client.received and time.monotonic() < deadline:
                time.sleep(0.01)
            (got,) = client.received
            assert got.topic == vc.MOTION and got.subscription == 1 and got.doc == doc and got.timestamp_ns > 0
            assert server.meter.messages[vc.MOTION] == 1
        finally:
            client.close()
    finally:
        server.close()


def test_message_data_frame_layout():
    frame = bytes([1]) + (7).to_bytes(4, "little") + (123).to_bytes(8, "little") + b"{}"
    assert decode_message_data(frame) == (7, 123, b"{}")
    with pytest.raises(ValueError):
        decode_message_data(bytes([2]) + frame[1:])


def test_a_port_in_use_is_one_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ParameterError) as err:
            vc.ViewServer("127.0.0.1", port, ["x_r1p1"])
    text = str(err.value)
    assert "\n" not in text and f"port = {port}" in text and "Address already in use" in text
    assert "allowed: a free port (0: any free port)" in text
