"""analysis_node over real DDS: sim_node and analysis_node in subprocesses, an rclpy probe in this process."""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

RATE = 51200.0
CHANNELS = [
    "x_s1p1", "x_s1p2", "x_s1p3", "x_r1p1", "x_r1p2", "x_r1p3",
    "x_s2p1", "x_s2p2", "x_s2p3", "x_s2p4", "x_r2p1", "x_r2p2", "x_r2p3", "x_r2p4", "x_c1s2",
]
R1P1 = CHANNELS.index("x_r1p1")
OK, WARN = b"\x00", b"\x01"


def mesh_frequency(speed: float) -> float:
    """Stage-1 mesh frequency in Hz for a sun-1 speed in rad/s (Z_s 14, Z_r 64)."""
    return speed * 14 * 64 / (14 + 64) / (2 * math.pi)


def param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value).to_parameter_msg()


def offline_check(probe, verdict):
    """The probe's own Poincare points and samples over the verdict's span give the same class offline."""
    from gear_dynamics_ros.analysis.motion import classify

    probe.until(lambda: probe.samples and probe.samples[-1][0][-1] >= verdict["t_last"], 10, "the window's samples")
    probe.until(lambda: probe.poincare and probe.poincare[-1][0][-1] >= verdict["t_last"], 10, "the window's events")
    pt, _, px, _ = probe.all_poincare()
    inside = (pt >= verdict["t_first"]) & (pt <= verdict["t_last"])
    points = px[inside, R1P1]
    assert len(points) == verdict["window"] == 256
    assert pt[inside][0] == verdict["t_first"] and pt[inside][-1] == verdict["t_last"]
    t, x, _ = probe.all_samples()
    k = np.rint(t * RATE)
    span = (k >= math.ceil(verdict["t_first"] * RATE - 1e-6)) & (k <= math.floor(verdict["t_last"] * RATE + 1e-6))
    scale = float(np.ptp(x[span, R1P1]))
    assert scale == pytest.approx(verdict["attractor_size"], rel=1e-12)
    offline = classify(points, scale=scale)
    assert offline.label == verdict["label"]
    assert offline.distinct_points == verdict["distinct_points"] and offline.period == verdict["period"]
    if verdict["zero_one_k"] is not None:
        assert offline.zero_one_k == pytest.approx(verdict["zero_one_k"], rel=1e-12)
    return offline


def received_whole_window(probe):
    """A verdict filter: the probe holds the verdict's whole window (its subscriptions can match sim_node's
    publishers a little after the first messages went out, and the first verdict covers only ~50 ms)."""
    def first(batches):
        return next((float(b[0][0]) for b in batches if len(b[0])), None)

    def where(m):
        starts = (first(probe.poincare), first(probe.samples))
        return None not in starts and m["t_first"] >= max(starts)
    return where


def test_motion_period_1_then_aperiodic_agrees_with_offline(nodes):
    from std_msgs.msg import Float64

    sim, analysis, probe = nodes(["-p", "xi:=0.12"], ["-p", "record:=false"])
    damping = probe.node.create_publisher(Float64, "/damping", 10)
    probe.wait_matched(sim, ("samples", "poincare", "motion"))
    probe.until(lambda: damping.get_subscription_count() >= 2, 30, "both nodes subscribed to /damping")

    verdict = probe.verdict(where=received_whole_window(probe))
    assert verdict["label"] == "period-1", verdict
    assert verdict["channel"] == "x_r1p1" and verdict["xi"] == 0.12
    offline_check(probe, verdict)
    motion = probe.status("motion", lambda d: d["label"] == "period-1")
    assert motion["level"] == OK and motion["message"].startswith("period-1")

    resets = int(probe.status("stream")["resets"])
    changed_at = probe.samples[-1][0][-1]
    count = len(probe.motion)
    damping.publish(Float64(data=0.03))
    # the windows restart (on the message, then on sim_node's new description) and refill
    status = probe.status("stream", lambda d: int(d["resets"]) >= resets + 2)
    assert "description" in status["last_reset"] or "damping" in status["last_reset"]
    covered = received_whole_window(probe)
    verdict = probe.verdict(after=count, where=lambda m: m["xi"] == 0.03 and covered(m))  # xi: sim_node's description
    assert verdict["t_first"] > changed_at  # the window holds only the new operating point
    assert verdict["label"] in ("chaotic", "quasi-periodic"), verdict
    print(f"xi 0.03: {verdict['label']}, K {verdict['zero_one_k']}, {verdict['distinct_points']} distinct points")
    offline_check(probe, verdict)
    motion = probe.status("motion", lambda d: d["label"] in ("chaotic", "quasi-periodic"))
    assert motion["level"] == WARN

    assert analysis.stop(signal.SIGINT) == 0
    assert "Traceback" not in analysis.stderr(), analysis.stderr()


def test_spectrum_parameters_recording_and_sigterm(nodes, tmp_path):
    from std_msgs.msg import Float64

    speed = 1000.0
    record_dir = tmp_path / "recordings"
    sim, analysis, probe = nodes(["-p", f"input_speed:={speed}"],
                                 ["-p", f"record_dir:={record_dir}", "-p", "record:=true"])
    speed_pub = probe.node.create_publisher(Float64, "/speed", 10)
    probe.wait_matched(sim, ("samples", "spectrum"))

    # ---- the spectrum: layout, and the dominant peak at the stage-1 mesh frequency (within one bin)
    columns, table, _ = probe.until(lambda: probe.spectra and probe.spectra[-1], 30, "a spectrum")
    assert columns == ["frequency_hz", "x_r1p1"] and table.shape == (8192 // 2 + 1, 2)
    f, psd = table[:, 0], table[:, 1]
    assert f[1] - f[0] == pytest.approx(6.25) and f[-1] == pytest.approx(RATE / 2)
    f_m1 = mesh_frequency(speed)
    peak = f[1 + np.argmax(psd[1:])]
    assert abs(peak - f_m1) <= 6.25, (peak, f_m1)
    spectrum = probe.status("spectrum", lambda d: "x_r1p1_peak1_hz" in d)
    assert float(spectrum["f_m1_hz"]) == pytest.approx(f_m1, rel=1e-9)
    assert float(spectrum["f_m2_hz"]) == pytest.approx(f_m1 / 5.571, rel=1e-9)
    assert abs(float(spectrum["x_r1p1_peak1_hz"]) - f_m1) <= 6.25
    assert float(spectrum["x_r1p1_peak1_order_m1"]) == pytest.approx(1.0, abs=6.25 / f_m1)
    assert all(f"x_r1p1_peak{i}_order_m2" in spectrum for i in range(1, 6))

    # ---- parameters: refusals with reasons, then an accepted change
    bad = probe.set_parameters(param("spectrum_channels", ["x_r1p1", "x_nope"]))[0]
    assert not bad.successful and "x_nope" in bad.reason and "x_s1p1" in bad.reason and "x_c1s2" in bad.reason
    assert not probe.set_parameters(param("welch_length", 100000))[0].successful
    assert not probe.set_parameters(param("welch_overlap", 1.5))[0].successful
    ro = probe.set_parameters(param("record_dir", "/tmp/other"))[0]
    assert not ro.successful
    good = probe.set_parameters(param("spectrum_channels", ["x_r1p1", "x_s1p1"]), param("welch_length", 4096))
    assert all(r.successful for r in good), [r.reason for r in good]
    count = len(probe.spectra)
    columns, table, _ = probe.until(lambda: len(probe.spectra) > count and probe.spectra[-1][0] != ["frequency_hz",
                                    "x_r1p1"] and probe.spectra[-1], 30, "a spectrum with two channels")
    assert columns == ["frequency_hz", "x_r1p1", "x_s1p1"] and table.shape == (4096 // 2 + 1, 3)
    stream = probe.status("stream", lambda d: int(d["refused_parameters"]) >= 4)
    assert "read-only" in stream["last_refused_parameter"]

    # ---- recording: an input is recorded too; SIGTERM finalises the file and exits 0
    probe.until(lambda: speed_pub.get_subscription_count() >= 2, 30, "both nodes subscribed to /speed")
    speed_pub.publish(Float64(data=speed))
    probe.status("stream", lambda d: "speed message" in d["last_reset"] or "description" in d["last_reset"])
    rec = probe.status("recording", lambda d: int(d.get("messages", 0)) > 0)
    assert rec["level"] == OK and float(rec["mb_per_min"]) > 0, rec
    seen_before_stop = probe.samples[-1][0][0]
    assert analysis.stop(signal.SIGTERM) == 0
    stderr = analysis.stderr()
    assert "Traceback" not in stderr, stderr
    assert "recording closed" in stderr
    end = time.monotonic() + 1.0  # drain what was in flight to the probe
    while time.monotonic() < end:
        probe.executor.spin_once(timeout_sec=0.02)
    check_recording(record_dir, probe, seen_before_stop)


def check_recording(record_dir, probe, seen_before_stop: float) -> None:
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    files = sorted(record_dir.glob("*.mcap"))
    assert len(files) == 1, files
    with open(files[0], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # finalised: summary and Statistics
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
        assert {"/mesh_displacement", "/poincare", "/mesh_displacement/description", "/speed", "/damping",
                "/diagnostics", "/clock", "/spectrum", "/motion"} <= set(topics.values())
        assert {c.schema_id for c in summary.channels.values()} <= set(summary.schemas)
        assert summary.schemas[next(c.schema_id for c in summary.channels.values()
                                    if c.topic == "/mesh_displacement")].name == "std_msgs/msg/Float64MultiArray"
        batches = [deserialize_message(m.data, Float64MultiArray)
                   for _, _, m in reader.iter_messages(topics=["/mesh_displacement"])]
        first_t = [float(b.data[0]) for b in batches]
        sizes = np.array([b.layout.dim[0].size for b in batches])
    assert counts["/speed"] == 1 and counts["/mesh_displacement/description"] >= 2
    assert counts["/spectrum"] >= 2 and counts["/motion"] >= 1 and counts["/diagnostics"] >= 2
    assert counts["/mesh_displacement"] == len(first_t) > 100
    # exactly the batches the probe saw over the recorded span: none lost, none repeated
    seen = np.array([s[0][0] for s in probe.samples])
    rec = np.array(first_t)
    assert np.all(np.diff(rec) > 0)
    keep = rec >= seen[0]  # the probe may have matched later than the recorder
    rec, sizes = rec[keep], sizes[keep]
    in_span = seen[(seen >= rec[0]) & (seen <= rec[-1])]
    missing, extra = sorted(set(in_span) - set(rec)), sorted(set(rec) - set(in_span))
    assert not extra, f"recorded but never sent: {extra[:5]}"
    # a batch the analysis node lost (KEEP_LAST overflow on an overloaded machine) lies in a gap of the file
    ends = rec[:-1] + sizes[:-1] / RATE
    gaps = [(e, s) for e, s in zip(ends, rec[1:], strict=True) if abs(s - e) > 0.5 / RATE]
    assert all(any(e - 1e-9 <= m < s for e, s in gaps) for m in missing), (
        f"{len(rec)} recorded, {len(in_span)} seen; not recorded {missing[:5]}, gaps {gaps[:5]}")
    if gaps:
        print(f"the analysis node lost {len(missing)} batches ({len(gaps)} gaps) on this machine")
    # and up to the stop: the node drains what is in flight for 0.5 s after SIGTERM
    assert rec[-1] >= seen_before_stop - 0.1
