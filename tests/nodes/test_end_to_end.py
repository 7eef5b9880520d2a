"""sim_node -> recorder_node (beside analysis_node) -> MCAP, read back independently, replayed; SIGTERM
finalises, SIGKILL recovers. (analysis_node recording in its own process: test_analysis_node.py.)

Everything runs over real DDS in separate processes (fixtures in tests/conftest.py).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.support import MATCH_TIMEOUT_S, ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def only_file(directory):
    files = sorted(directory.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


def samples_from(messages) -> tuple[np.ndarray, np.ndarray]:
    """t and x of mesh_displacement batches, decoded from the documented layout only (works for
    rclpy messages and for mcap_ros2's own message objects alike)."""
    t, x = [], []
    for msg in messages:
        rows, cols = msg.layout.dim[0].size, msg.layout.dim[1].size
        table = np.asarray(msg.data, dtype=np.float64).reshape(rows, cols)
        n = (cols - 1) // 2
        t.append(table[:, 0])
        x.append(table[:, 1: 1 + n])
    return np.concatenate(t), np.concatenate(x)


def test_recording_holds_every_published_batch_and_replays(nodes, tmp_path, ros_env):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    record = tmp_path / "rec"
    sim, analysis, probe = nodes(analysis_args=["-p", "record:=false"], recorder_args=["-p", f"record_dir:={record}"])
    recorder = probe.recorder
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    probe.wait_matched(sim)
    probe.until(lambda: probe.status("recording", lambda d: int(d.get("messages", "0")) > 0, timeout=60,
                                     node="recorder_node"), 60, "the recorder writing")
    probe.until(lambda: probe.sample_count() > 3 * 51200, 60, "3 s of samples")
    gaps = probe.status("recording", timeout=30, node="recorder_node")
    assert gaps["gaps"] == "0" and gaps["missing_samples"] == "0" and int(gaps["batches"]) > 100, gaps
    assert sim.stop(signal.SIGINT) == 0  # the source stops first: nothing is in flight afterwards
    probe.drain()  # take the last batches here too (the recorder's queue drains on close)
    assert analysis.stop(signal.SIGINT) == 0
    assert recorder.stop(signal.SIGTERM) == 0
    path = only_file(record)
    assert "Traceback" not in recorder.stderr() and "recording closed" in recorder.stderr()

    # finalised: summary and statistics, readable by the independent decoder, every message decodes
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    decoded = list(read_ros2_messages(str(path)))
    assert len(decoded) == summary.statistics.message_count
    topics = {m.channel.topic for m in decoded}
    assert {"/mesh_displacement", "/poincare", "/diagnostics", "/spectrum", "/motion"} <= topics
    rec_t, rec_x = samples_from(m.ros_msg for m in decoded if m.channel.topic == "/mesh_displacement")

    # no gap in sample time from the first recorded sample to the last
    rate = 51200.0
    k = np.round(rec_t * rate).astype(np.int64)
    assert np.array_equal(np.diff(k), np.ones(len(k) - 1, dtype=np.int64))
    # and over their common span the recording equals what the live subscriber received
    live_t, live_x, _ = probe.all_samples()
    common = np.intersect1d(np.round(live_t * rate).astype(np.int64), k)
    assert len(common) > 2 * 51200
    i = np.searchsorted(np.round(live_t * rate).astype(np.int64), common)
    j = np.searchsorted(k, common)
    assert np.array_equal(live_x[i], rec_x[j])
    # both kept everything up to sim_node's last batch (discovery decides where each one starts)
    assert rec_t[-1] == live_t[-1]

    # replay of that file: the same batches, in order, at the recorded pace
    log_times = [m.log_time_ns for m in decoded if m.channel.topic == "/mesh_displacement"]
    replay_probe_received = []

    probe.node.create_subscription(Float64MultiArray, "/mesh_displacement",
                                   lambda m: replay_probe_received.append((time.monotonic(), m)), qos)
    cmd = [sys.executable, "-m", "gear_dynamics_ros.nodes.replay", str(path), "--topics", "/mesh_displacement",
           "--wait-for-subscribers", str(MATCH_TIMEOUT_S)]  # the new process's discovery, on a loaded machine
    player = subprocess.Popen(cmd, cwd=ROOT, env=ros_env["env"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        span = (log_times[-1] - log_times[0]) * 1e-9
        try:
            probe.spin_until(lambda: len(replay_probe_received) >= len(log_times), span + 2 * MATCH_TIMEOUT_S,
                             "the replay")
        except AssertionError as timeout:
            player.kill()
            raise AssertionError(f"{timeout}: {len(replay_probe_received)} of {len(log_times)} batches arrived; "
                                 f"the player's stderr:\n{player.communicate()[1].decode()[-3000:]}") from None
        assert player.wait(timeout=30) == 0
    finally:
        if player.poll() is None:
            player.kill()
    got_t, got_x = samples_from(m for _, m in replay_probe_received[: len(log_times)])
    assert np.array_equal(got_t, rec_t) and np.array_equal(got_x, rec_x)
    played = replay_probe_received[len(log_times) - 1][0] - replay_probe_received[0][0]
    assert played == pytest.approx(span, rel=0.15)


def test_sigkill_during_recording_leaves_a_recoverable_file(nodes, tmp_path):
    from gear_dynamics_ros.recording.reader import ReadReport, read_messages, recover

    record = tmp_path / "rec"
    sim, analysis, probe = nodes(analysis_args=["-p", "record:=false"], recorder_args=["-p", f"record_dir:={record}"])
    probe.wait_matched(sim)
    probe.until(lambda: probe.status("recording", lambda d: int(d.get("messages", "0")) > 2000, timeout=60,
                                     node="recorder_node"), 60, "the recorder writing 2000 messages")
    probe.procs.remove(probe.recorder)  # its death is the point here
    probe.recorder.proc.send_signal(signal.SIGKILL)
    probe.recorder.proc.wait(timeout=10)
    path = only_file(record)
    report = ReadReport(str(path))
    recovered_live = list(read_messages(path, report=report))
    assert not report.finalised and len(recovered_live) > 500  # everything up to the last complete chunk
    out = tmp_path / "recovered.mcap"
    again = recover(path, out)
    assert again.messages == len(recovered_live)
    from mcap_ros2.reader import read_ros2_messages

    assert len(list(read_ros2_messages(str(out)))) == len(recovered_live)
    assert sim.alive() and analysis.alive()
