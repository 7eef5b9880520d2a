"""view_node over real DDS and a real Foxglove protocol client: sim_node, analysis_node and view_node are
processes of their own; the test receives the same stream over DDS and compares."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from gear_dynamics_ros.nodes import view_channels as vc

from .client import SUBPROTOCOL

pytestmark = pytest.mark.ros

SAMPLE_RATE = 51200.0
X_R1P1 = 4  # column of x_r1p1 in mesh_displacement (t, then the paper's channel order)
A_STAGE1 = 1  # column of a_stage1 in accelerometer
K_R1P1 = 3  # x_r1p1 among the channels (the poincare table's x block)


def subscribe_accelerometer(probe) -> list[np.ndarray]:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages

    got: list[np.ndarray] = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    probe.subs["accelerometer"] = probe.node.create_subscription(
        Float64MultiArray, "/accelerometer", lambda m: got.append(messages.decode_rows(m).copy()), qos)
    return got


def check_waveform(received, t_all: np.ndarray, v_all: np.ndarray, points: int) -> None:
    """Each message: contiguous at the sample rate, at most `points`, equal to the DDS stream at those times.

    view_node may have buffered samples from before the probe's subscription matched; a message that reaches
    back before the probe's first sample is checked for its shape only, and only the first two may."""
    assert received, "no waveform messages"
    for n, r in enumerate(received):
        t, v = np.array(r.doc["time"]), np.array(r.doc["value"])
        assert len(t) == len(v) and 0 < len(t) <= points
        assert np.allclose(np.diff(t), 1.0 / SAMPLE_RATE, rtol=0, atol=1e-9), "samples not contiguous"
        if t[0] < t_all[0]:
            assert n < 2, f"message {n} reaches back before the stream the probe received"
            continue
        i = np.searchsorted(t_all, t)
        assert np.all(i < len(t_all)) and np.array_equal(t_all[i], t), "times the stream did not carry"
        assert np.array_equal(v_all[i], v), "values differ from the stream's"
    assert max(len(r.doc["time"]) for r in received) == points  # spans two 512-sample batches, joined


def rate(received, since: float, until: float) -> float:
    return sum(since <= r.at < until for r in received) / (until - since)


def test_view_serves_the_stream_to_a_protocol_client(nodes, view, clients):
    from std_msgs.msg import Float64

    sim, analysis, probe = nodes()
    accel = subscribe_accelerometer(probe)
    viewer, url = view("-p", "waveform_points:=1024", "-p", "waveform_rate:=5.0", "-p", "poincare_rate:=4.0",
                     "-p", "poincare_points:=4096")
    probe.procs.append(viewer)
    probe.wait_matched(sim)
    damping = probe.node.create_publisher(Float64, "/damping", 10)
    client = clients(url)
    assert client.subprotocol == SUBPROTOCOL
    advertised = client.wait_channels(7)
    assert set(advertised) == set(vc.schemas(["x_r1p1", "a_stage1"]))
    assert {c["encoding"] for c in advertised.values()} == {"json"}
    assert {c["schemaEncoding"] for c in advertised.values()} == {"jsonschema"}
    client.subscribe(sorted(advertised))
    probe.until(lambda: probe.spectra and len(client.of(vc.SPECTRUM)) >= 2 and client.of(vc.MOTION)
                and len(client.of(vc.INDICATORS)) >= 2, 90, "spectra, a verdict and indicators through the view")
    start = time.monotonic()
    probe.until(lambda: time.monotonic() > start + 3, 10, "3 s of the view")
    damping.publish(Float64(data=0.08))
    changed = time.monotonic()
    probe.until(lambda: time.monotonic() > changed + 3, 10, "3 s after the damping message")
    client.close()
    probe.drain()

    assert all(r.timestamp_ns > 0 for r in client.received)
    assert {r.subscription for r in client.received} == set(client.subscriptions)
    t_all, x_all, _ = probe.all_samples()
    check_waveform(client.of(vc.WAVEFORM + "x_r1p1"), t_all, x_all[:, X_R1P1 - 1], 1024)
    acc = np.concatenate(accel)
    check_waveform(client.of(vc.WAVEFORM + "a_stage1"), acc[:, 0], acc[:, A_STAGE1], 1024)
    for signal in ("x_r1p1", "a_stage1"):  # decimated: at most 5 messages/s (of 100 batches/s)
        assert 3.0 <= rate(client.of(vc.WAVEFORM + signal), start, changed + 3) <= 5.5
    check_spectrum(client.of(vc.SPECTRUM), probe.spectra)
    check_poincare(client.of(vc.POINCARE), probe, changed)
    check_status(client, changed)
    for proc in (sim, analysis, viewer):
        assert proc.stop() == 0


def check_spectrum(received, spectra) -> None:
    for r in received:
        f, p, db = r.doc["frequency_hz"], r.doc["power"], r.doc["power_db"]
        assert len(f) == len(p) == len(db) == 4097  # welch_length 8192: every bin, 0 to 25.6 kHz
        assert r.doc["bin_hz"] == 6.25 and r.doc["channel"] == "x_r1p1"
        assert np.allclose(np.diff(f), 6.25)
        assert np.allclose(np.array(db, dtype=float), 10 * np.log10(p), atol=1e-3)
    # the same spectra analysis_node publishes, column x_r1p1, value for value
    published = [table[:, 1].tolist() for _, table, _ in spectra]
    assert all(r.doc["power"] in published for r in received[-3:-1])


def check_poincare(received, probe, changed: float) -> None:
    before = [r.doc for r in received if r.at < changed]
    after = [r.doc for r in received if r.at > changed + 0.5]
    assert before and after
    for docs in (before, after):  # within one generation the scatter only grows (up to its limit)
        by_generation: dict[int, list[int]] = {}
        for d in docs:
            by_generation.setdefault(d["generation"], []).append(d["count"])
            assert len(d["x"]) == len(d["dxdtau"]) == d["count"] <= 4096
        assert all(c == sorted(c) for c in by_generation.values())
    assert any(len(set(c)) > 1 for c in [[d["count"] for d in before if d["generation"] == before[-1]["generation"]],
                                         [d["count"] for d in after if d["generation"] == after[-1]["generation"]]])
    # the damping message resets it at once (sim_node's new description resets it once more)
    reset = next(r.doc for r in received if "damping message" in r.doc["reset_reason"])
    assert reset["generation"] > before[-1]["generation"] and reset["count"] < before[-1]["count"]
    last = [d["count"] for d in received_docs(received) if d["generation"] == after[-1]["generation"]]
    assert after[-1]["generation"] >= reset["generation"] and last[0] < last[-1]
    # the points are the section sim_node published: (x, dx/dtau) of x_r1p1 at its events
    _, _, x, xdot = probe.all_poincare()
    events = set(zip(x[:, K_R1P1].tolist(), xdot[:, K_R1P1].tolist(), strict=True))
    assert set(zip(after[-1]["x"], after[-1]["dxdtau"], strict=True)) <= events


def received_docs(received) -> list[dict]:
    return [r.doc for r in received]


def check_status(client, changed: float) -> None:
    motion = client.of(vc.MOTION)
    assert all(r.doc["class_code"] == vc.class_code(r.doc["label"], r.doc["period"]) for r in motion)
    assert any(r.doc["label"] == "period-1" and r.doc["class_code"] == 1 for r in motion)  # the paper case
    for r in client.of(vc.INDICATORS):
        assert 0.5 < r.doc["real_time_factor"] < 2.0
        assert r.doc["rms"] > 0 and math.isfinite(r.doc["kurtosis"]) and r.doc["crest_factor"] >= 1
    ops = client.of(vc.OPERATING_POINT)
    assert ops[0].doc["xi"] == 0.1 and ops[0].doc["fault_gear"] == "none" and ops[0].doc["backlash"] == 1.0
    assert abs(ops[0].doc["input_speed_rad_s"] - 3123.5) < 1
    assert ops[-1].doc["xi"] == 0.08 and any(r.doc["xi"] == 0.08 for r in ops if r.at < changed + 2)
