"""replay over real DDS: replay in a subprocess, a subscriber (Probe) in this process."""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gear_dynamics_ros.recording.writer import McapRecorder
from tests.support import FLOAT_ARRAY, MATCH_TIMEOUT_S, ROOT, Probe, Replay, float_array, serialize, subscribe_latched

pytestmark = pytest.mark.ros

T0 = 1_750_000_000_000_000_000
#: irregular gaps (ms) between recorded messages: 40 messages over about 2 s
GAPS_MS = [20, 80, 35, 60, 45, 70, 25, 55, 50, 40] * 4


@pytest.fixture
def player(ros_env):
    started: list[Replay] = []

    def start(*args: str) -> Replay:
        r = Replay(ros_env["env"], ros_env["logs"], *args)
        started.append(r)
        return r

    yield start
    for r in started:
        r.kill()


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env["domain"])
    yield p
    p.close()


def record_file(directory: Path) -> tuple[str, list[int]]:
    """/samples (40 arrays, irregular timing), /diagnostics-free, a latched /desc String; returns (path, log times)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    rec = McapRecorder(directory)
    rec.add_topic("/samples", FLOAT_ARRAY, QoSProfile(depth=50))
    rec.add_topic("/desc", "std_msgs/msg/String", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    rec.write("/desc", serialize(String(data="description")), T0 - 1000, T0 - 1000)
    log, times = T0, []
    for i, gap in enumerate(GAPS_MS):
        log += gap * 1_000_000
        rec.write("/samples", serialize(float_array(i, 16)), log, log)
        times.append(log)
    rec.close()
    return rec.files[0], times


def subscribe_samples(probe: Probe, topic: str = "/samples") -> list[tuple[float, float]]:
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    got: list[tuple[float, float]] = []
    probe.subs[topic] = probe.node.create_subscription(
        Float64MultiArray, topic, lambda m: got.append((time.monotonic(), m.data[0])), QoSProfile(depth=1000))
    return got


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_replay_keeps_order_content_and_pace(tmp_path, probe, player, rate):
    path, times = record_file(tmp_path)
    got = subscribe_samples(probe)
    desc = subscribe_latched(probe)
    replay = player(path, "--rate", str(rate), "--wait-for-subscribers", str(MATCH_TIMEOUT_S))
    probe.spin_until(lambda: len(got) >= len(times) or replay.proc.poll() is not None, MATCH_TIMEOUT_S + 30,
                     "the replayed messages")
    probe.spin_until(lambda: desc, 5, "the latched description")
    assert replay.wait() == 0, replay.stderr()
    assert [v for _, v in got] == [float(i) for i in range(len(times))], "every message, in order"
    assert desc == ["description"]
    recorded = (times[-1] - times[0]) / 1e9 / rate
    received = got[-1][0] - got[0][0]
    assert received == pytest.approx(recorded, rel=0.10), f"span {received:.3f} s, recorded {recorded:.3f} s"
    for (arrival, _), log in zip(got, times):  # every message on schedule, not only the span
        assert abs((arrival - got[0][0]) - (log - times[0]) / 1e9 / rate) < 0.1
    assert "Traceback" not in replay.stderr()


def test_replay_of_a_file_written_by_mcap_ros2(tmp_path, probe, player):
    """No package code involved in writing: schema text by hand, no channel metadata."""
    from mcap_ros2.writer import Writer
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data\n")
        for i in range(10):
            w.write_message("/chatter", schema, {"data": f"hello {i}"}, log_time=T0 + i * 50_000_000)
        w.finish()
    got: list[str] = []
    probe.subs["chatter"] = probe.node.create_subscription(String, "/chatter", lambda m: got.append(m.data),
                                                           QoSProfile(depth=100))
    replay = player(str(path), "--wait-for-subscribers", str(MATCH_TIMEOUT_S))
    probe.spin_until(lambda: len(got) >= 10 or replay.proc.poll() is not None, MATCH_TIMEOUT_S + 20, "/chatter")
    probe.spin_until(lambda: replay.proc.poll() is not None, 20, "replay to end")
    assert replay.wait() == 0, replay.stderr()
    assert got == [f"hello {i}" for i in range(10)]
    assert "default (no offered_qos_profiles)" in replay.stderr()


def test_start_offset_clock_and_latched_state(tmp_path, probe, player):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    path, times = record_file(tmp_path)
    got = subscribe_samples(probe)
    desc = subscribe_latched(probe)
    clock: list[int] = []
    probe.subs["clock"] = probe.node.create_subscription(
        Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    offset = 1.0
    replay = player(path, "--start-offset", str(offset), "--clock", "50", "--wait-for-subscribers",
                    str(MATCH_TIMEOUT_S))
    probe.spin_until(lambda: replay.proc.poll() is not None, MATCH_TIMEOUT_S + 20, "replay to end")
    assert replay.wait() == 0, replay.stderr()
    probe.spin_until(lambda: desc, 5, "the latched description")
    start = T0 - 1000 + int(offset * 1e9)  # from the first message, /desc, 1 us before T0
    expected = [float(i) for i, log in enumerate(times) if log >= start]
    assert [v for _, v in got] == expected
    assert desc == ["description"], "the latched message before the offset is still handed out"
    assert len(clock) >= 20
    assert start <= clock[0] and max(clock) <= times[-1] + 50_000_000
    assert all(b >= a for a, b in itertools.pairwise(clock))
    # at 50 Hz, not once more per played message: at rate 1 the stamps are at least one period apart
    assert min(b - a for a, b in itertools.pairwise(clock)) >= 0.9 * 20_000_000
    assert len(clock) <= 50 * (times[-1] - start) / 1e9 + 3


def test_loop_until_sigterm_and_sigint(tmp_path, probe, player):
    path, times = record_file(tmp_path)
    got = subscribe_samples(probe)
    for sig in (signal.SIGTERM, signal.SIGINT):
        got.clear()
        replay = player(path, "--loop", "--rate", "8", "--topics", "/samples", "--wait-for-subscribers",
                        str(MATCH_TIMEOUT_S))
        probe.spin_until(lambda r=replay: len(got) > 2 * len(times) or r.proc.poll() is not None,
                         MATCH_TIMEOUT_S + 20, "two loops")
        assert replay.proc.poll() is None, replay.stderr()
        replay.proc.send_signal(sig)
        assert replay.wait(10) == 0, replay.stderr()
        assert "Traceback" not in replay.stderr()
        values = [v for _, v in got]
        assert values[: 2 * len(times)] == [float(i) for i in range(len(times))] * 2


def test_bad_files_exit_2_without_traceback(tmp_path, ros_env):
    from mcap.writer import Writer

    text = tmp_path / "text.mcap"
    text.write_text("hello")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    unknown = tmp_path / "unknown.mcap"
    with open(unknown, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        cid = w.register_channel("/thing", "cdr", w.register_schema("nonexistent_msgs/msg/Thing", "ros2msg", b""))
        w.add_message(cid, 1, b"\x00\x01\x00\x00", 1)
        w.finish()
    cases = {
        str(tmp_path / "missing.mcap"): "no such file",
        str(text): "not an MCAP file",
        str(empty): "empty file",
        str(unknown): "none of its topics can be played",
    }
    for path, reason in cases.items():
        done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.replay", path], check=False,
                              cwd=ROOT, env=ros_env["env"], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (path, done.stderr)
        assert reason in done.stderr and "replay: error:" in done.stderr
        assert "Traceback" not in done.stderr
    valid, _ = record_file(tmp_path)
    done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.replay", valid, "--start-offset", "60"],
                          check=False, cwd=ROOT, env=ros_env["env"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "beyond the end" in done.stderr and "Traceback" not in done.stderr
    done = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.replay", str(text), "--rate", "0"],
                          check=False, cwd=ROOT, env=ros_env["env"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--rate" in done.stderr
