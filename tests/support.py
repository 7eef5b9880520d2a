"""Helpers shared by the tests (the fixtures are in tests/conftest.py): the presets, node processes started
with ``python -m``, an rclpy probe node in the test process, real rclpy-serialized messages.

Each node test gets its own random ROS_DOMAIN_ID, localhost-only discovery, a Fast DDS profile with fast
initial announcements, and ROS_LOG_DIR under tmp_path. Waits are for matching or for data, with generous
timeouts; never fixed sleeps.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

#: a log time (ns) the recording tests start at
T0 = 1_700_000_000_000_000_000
#: the paper preset's sample rate (Hz), for the synthetic streams below
STREAM_RATE = 51200.0

ROOT = Path(__file__).resolve().parents[1]


PAPER = ROOT / "config" / "paper.yaml"


PHYSICAL = ROOT / "config" / "physical.yaml"


#: the paper train's channels in the paper's order, as the issue names them (not taken from the code)
PAPER_CHANNELS = [
    "x_s1p1", "x_s1p2", "x_s1p3", "x_r1p1", "x_r1p2", "x_r1p3", "x_s2p1", "x_s2p2", "x_s2p3", "x_s2p4",
    "x_r2p1", "x_r2p2", "x_r2p3", "x_r2p4", "x_c1s2",
]


#: the suite's Fast DDS profile: UDP on the loopback interface only, no shared memory (why: in the file)
PROFILE = Path(__file__).resolve().parent / "fastdds_loopback_udp.xml"
#: the DDS settings of every node a test starts: its profile, which confines discovery and data to 127.0.0.1
#: (LOCALHOST would have rmw_fastrtps add shared memory over it)
DDS_SETTINGS = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
    "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE),
    "FASTDDS_DEFAULT_PROFILES_FILE": str(PROFILE),
}


#: discovery between two processes takes 0.2 - 3 s here; leave ample room on a loaded machine
MATCH_TIMEOUT_S = 30.0


class SimProcess:
    """sim_node started with ``python -m`` and the paper preset, stdout/stderr to files."""

    def __init__(self, env: dict[str, str], logs: Path, args: list[str], command: list[str] | None = None):
        self.stdout_path, self.stderr_path = logs / "sim_node.stdout", logs / "sim_node.stderr"
        cmd = (command or [sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node"]) + [
            "--ros-args", "--params-file", "config/paper.yaml", *args]
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=err)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def stacks(self) -> str:
        """Ask the node for every thread's stack (SIGUSR1, answered also while it is held in native code); the
        tail of its stderr after it."""
        if self.alive():
            self.proc.send_signal(signal.SIGUSR1)
            time.sleep(1.0)
        return self.stderr()[-6000:]

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send sig and wait for the exit status; a node still there after timeout is asked for its stacks,
        killed, and fails the test with them."""
        if self.alive():
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            tail = self.stacks()
            self.kill()
            raise AssertionError(f"the node did not exit within {timeout:.0f} s of {signal.Signals(sig).name}; "
                                 f"its stacks and stderr:\n{tail}") from None

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait(timeout=10)


class Probe:
    """The test's side: one rclpy node in its own context, on the test's domain."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("sim_node_test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.layouts: list[list[tuple[str, int]]] = []
        self.poincare: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.diagnostics: list[dict[str, str]] = []
        self.descriptions: list[dict[str, Any]] = []
        self.clock: list[float] = []
        self.subs: dict[str, Any] = {}

    def subscribe(self, clock: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray, String

        from gear_dynamics_ros.nodes import messages

        data = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def on_samples(msg):
            self.layouts.append([(d.label, d.size) for d in msg.layout.dim])
            self.samples.append(messages.decode_batch(msg))

        def on_diag(msg):
            for status in msg.status:
                if status.name.startswith("sim_node"):
                    d = {kv.key: kv.value for kv in status.values}
                    d["level"], d["message"], d["_wall"] = status.level, status.message, time.monotonic()
                    d["_name"] = status.name
                    self.diagnostics.append(d)

        node = self.node
        self.subs["samples"] = node.create_subscription(Float64MultiArray, "/mesh_displacement", on_samples, data)
        self.subs["poincare"] = node.create_subscription(
            Float64MultiArray, "/poincare", lambda m: self.poincare.append(messages.decode_poincare(m)), data)
        self.subs["description"] = node.create_subscription(
            String, "/mesh_displacement/description",
            lambda m: self.descriptions.append(messages.decode_description(m)), latched)
        self.subs["diagnostics"] = node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
        if clock:
            clock_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            self.subs["clock"] = node.create_subscription(
                Clock, "/clock", lambda m: self.clock.append(m.clock.sec + m.clock.nanosec * 1e-9), clock_qos)

    def spin_until(self, predicate: Callable[[], Any], timeout: float, what: str, sim: SimProcess | None = None):
        """Spin until predicate() is truthy (returned); fail with what after timeout."""
        deadline = time.monotonic() + timeout
        while True:
            result = predicate()
            if result:
                return result
            if sim is not None and not sim.alive():
                raise AssertionError(f"sim_node exited ({sim.proc.returncode}) while waiting for {what}:\n"
                                     f"{sim.stderr()[-3000:]}")
            if time.monotonic() > deadline:
                where = f"; sim_node's stacks and stderr:\n{sim.stacks()}" if sim is not None else ""
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}{where}")
            self.executor.spin_once(timeout_sec=0.02)

    def drain(self, quiet_s: float = 0.5, timeout: float = 10.0) -> None:
        """Take every message already delivered: spin until nothing new arrives for quiet_s
        (one spin_once handles one callback only, so a single call would leave a queue behind)."""
        deadline = time.monotonic() + timeout
        last_change, seen = time.monotonic(), -1
        while time.monotonic() < deadline:
            count = len(self.samples) + len(self.poincare) + len(self.diagnostics)
            if count != seen:
                seen, last_change = count, time.monotonic()
            elif time.monotonic() - last_change > quiet_s:
                return
            self.executor.spin_once(timeout_sec=0.02)

    def wait_matched(self, sim: SimProcess, subs=("samples", "description", "diagnostics")) -> None:
        self.spin_until(lambda: all(self.subs[s].get_publisher_count() > 0 for s in subs),
                        MATCH_TIMEOUT_S, f"sim_node publishers of {list(subs)}", sim)

    def wait_subscribed(self, publisher, sim: SimProcess) -> None:
        self.spin_until(lambda: publisher.get_subscription_count() > 0, MATCH_TIMEOUT_S,
                        f"sim_node's subscription to {publisher.topic_name}", sim)

    def wait_diagnostics(self, predicate: Callable[[dict[str, str]], bool], sim: SimProcess, what: str,
                         timeout: float = 15.0) -> dict[str, str]:
        """The first 'sim_node: simulation' status from now on that satisfies predicate (the 'condition' status
        that comes with it has other keys)."""
        start = len(self.diagnostics)
        return self.spin_until(lambda: next((d for d in self.diagnostics[start:]
                                             if d["_name"].endswith(": simulation") and predicate(d)), None),
                               timeout, what, sim)

    def sample_count(self) -> int:
        return sum(len(t) for t, _, _ in self.samples)

    def all_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.concatenate([s[0] for s in self.samples]), np.concatenate([s[1] for s in self.samples]),
                np.concatenate([s[2] for s in self.samples]))

    def all_poincare(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return tuple(np.concatenate([p[i] for p in self.poincare]) for i in range(4))

    def close(self) -> None:
        import rclpy

        from gear_dynamics_ros.nodes.spin import release_handles

        release_handles(self.executor)  # before the node goes (see there)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class AnalysisProcess(SimProcess):
    """analysis_node (or another of the package's nodes) started with ``python -m`` and config/paper.yaml,
    stdout/stderr to files."""

    def __init__(self, env: dict[str, str], logs: Path, args: list[str], node: str = "analysis_node"):
        self.stdout_path, self.stderr_path = logs / f"{node}.stdout", logs / f"{node}.stderr"
        cmd = [sys.executable, "-m", f"gear_dynamics_ros.nodes.{node}", "--ros-args", "--params-file",
               "config/paper.yaml", *args]
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=err)


class AnalysisProbe(Probe):
    """The sim_node probe, plus the analysis node's spectrum, motion and /diagnostics statuses."""

    def __init__(self, domain_id: int):
        super().__init__(domain_id)
        self.spectra: list[tuple[list[str], Any, float]] = []  # (columns, table, receipt time)
        self.motion: list[dict[str, Any]] = []
        self.analysis_diagnostics: list[dict[str, dict[str, Any]]] = []
        self.recorder_diagnostics: list[dict[str, dict[str, Any]]] = []
        self.procs: list[SimProcess] = []
        self.recorder: AnalysisProcess | None = None

    def subscribe_analysis(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, String

        from gear_dynamics_ros.nodes.analysis_node import decode_spectrum

        def on_spectrum(msg):
            columns, table = decode_spectrum(msg)
            self.spectra.append((columns, table.copy(), time.monotonic()))

        def on_diag(msg):
            for node, into in (("analysis_node", self.analysis_diagnostics),
                               ("recorder_node", self.recorder_diagnostics)):
                statuses = {}
                for status in msg.status:
                    if status.name.startswith(node + ": "):
                        d = {kv.key: kv.value for kv in status.values}
                        d["level"], d["message"] = status.level, status.message
                        statuses[status.name.split(": ", 1)[1]] = d
                if statuses:
                    into.append(statuses)

        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node = self.node
        self.subs["spectrum"] = node.create_subscription(Float64MultiArray, "/spectrum", on_spectrum, 10)
        self.subs["motion"] = node.create_subscription(
            String, "/motion", lambda m: self.motion.append(json.loads(m.data)), latched)
        self.subs["analysis_diagnostics"] = node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)

    def until(self, predicate, timeout: float, what: str):
        """spin_until, failing early (with its stderr) if any started process exited."""
        deadline = time.monotonic() + timeout
        while True:
            result = predicate()
            if result:
                return result
            for proc in self.procs:
                if not proc.alive():
                    raise AssertionError(f"{proc.stderr_path.stem} exited ({proc.proc.returncode}) while waiting "
                                         f"for {what}:\n{proc.stderr()[-3000:]}")
            if time.monotonic() > deadline:
                where = "".join(f"\n{proc.stderr_path.stem}'s stacks and stderr:\n{proc.stacks()}"
                                for proc in self.procs)
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}{where}")
            self.executor.spin_once(timeout_sec=0.02)

    def verdict(self, after: int = 0, timeout: float = 30.0, where=lambda m: True) -> dict[str, Any]:
        """The first motion verdict (not 'settling') after the first `after` received for which where() holds."""
        return self.until(lambda: next((m for m in self.motion[after:] if m["label"] != "settling" and where(m)),
                                       None), timeout, "a motion verdict")

    def status(self, name: str, predicate=lambda d: True, timeout: float = 15.0,
               node: str = "analysis_node") -> dict[str, Any]:
        seen = self.recorder_diagnostics if node == "recorder_node" else self.analysis_diagnostics
        start = len(seen)
        return self.until(lambda: next((d[name] for d in seen[start:] if name in d and predicate(d[name])), None),
                          timeout, f"{node}'s {name!r} status")

    def set_parameters(self, *params) -> list[Any]:
        from rcl_interfaces.srv import SetParameters

        client = self.node.create_client(SetParameters, "/analysis_node/set_parameters")
        self.until(client.service_is_ready, MATCH_TIMEOUT_S, "/analysis_node/set_parameters")
        future = client.call_async(SetParameters.Request(parameters=list(params)))
        self.until(future.done, 15, "the set_parameters response")
        return future.result().results


def feed(node, topic: str, data: bytes, stamp_ns: int = 0) -> None:
    """Serialized bytes into the raw callback of a node's subscription to topic, as the executor would."""
    sub = next(s for s in node._subs if s.topic_name == topic)
    sub.callback(data, {"received_timestamp": stamp_ns, "source_timestamp": stamp_ns})


def wait_for_writer(node, timeout_s: float = 10.0) -> None:
    """Until the node's writer thread has taken everything fed so far (written, or dropped while failing)."""
    deadline = time.monotonic() + timeout_s
    while node._writer.backlog_bytes and time.monotonic() < deadline:
        time.sleep(0.01)


FLOAT_ARRAY = "std_msgs/msg/Float64MultiArray"


DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"


def float_array(i: int, n: int = 64):
    """A Float64MultiArray whose values encode i (values i, i + 1, ...), with a layout."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="samples", size=n, stride=n)]
    msg.data = [float(i + k) for k in range(n)]
    return msg


def diagnostics(i: int):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = i, 17
    msg.header.frame_id = f"frame {i}"
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name=f"status {i}", message="µ-test",
                                   hardware_id="hw", values=[KeyValue(key="i", value=str(i))])]
    return msg


def serialize(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def plain_env(tmp_path: Path) -> dict[str, str]:
    """Environment for a child process that needs rclpy but no DDS."""
    env = dict(os.environ)
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_python(code: str, env: dict[str, str], timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], check=False, cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout, **kwargs)


def stream_messages(n_batches: int, k0: int = 0):
    """Serialized description and batches of a synthetic stream (a 1828 Hz sine on x_r1p1)."""
    from rclpy.serialization import serialize_message

    from gear_dynamics_ros.model.parameters import default_preset_path, read_parameter_file
    from gear_dynamics_ros.model.train import channel_names
    from gear_dynamics_ros.nodes import messages

    channels = channel_names([3, 4])
    params = read_parameter_file(default_preset_path("paper"))
    params["input_speed"] = 1000.0
    desc = serialize_message(messages.pack_description(
        messages.stream_description(channels, STREAM_RATE, 33848.918, 5e-6, params)))
    batches = []
    for b in range(n_batches):
        k = np.arange(k0 + 512 * b, k0 + 512 * (b + 1))
        t = k / STREAM_RATE
        x = np.zeros((512, 15))
        x[:, channels.index("x_r1p1")] = np.sin(2 * math.pi * 1828.2 * t)
        batches.append(serialize_message(messages.pack_samples(t, x, x)))
    return desc, batches


class Replay:
    def __init__(self, env: dict[str, str], logs: Path, *args: str):
        self.stderr_path = logs / f"replay_{time.monotonic_ns()}.stderr"
        with open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.replay", *args], cwd=ROOT,
                                         env=env, stdout=subprocess.DEVNULL, stderr=err)

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def wait(self, timeout: float = 30) -> int:
        return self.proc.wait(timeout=timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def subscribe_latched(probe: Probe, topic: str = "/desc") -> list[str]:
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    got: list[str] = []
    probe.subs[topic] = probe.node.create_subscription(
        String, topic, lambda m: got.append(m.data), QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    return got


def latched_qos():
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def fill(rec: Any, n: int, dt_ns: int = 10_000_000, size: int = 64) -> list[tuple]:
    """n arrays on /samples, a DiagnosticArray every 10th; returns (topic, log, publish, payload index) in order."""
    written = []
    for i in range(n):
        log = T0 + i * dt_ns
        assert rec.write("/samples", serialize(float_array(i, size)), log, log - 1000)
        written.append(("/samples", log, log - 1000, i))
        if i % 10 == 0:
            assert rec.write("/diagnostics", serialize(diagnostics(i)), log + 1, log)
            written.append(("/diagnostics", log + 1, log, i))
    return written


def new_recorder(directory: Path, **kwargs) -> Any:
    """A McapRecorder with /samples (Float64MultiArray) and /diagnostics."""
    from rclpy.qos import QoSProfile

    from gear_dynamics_ros.recording.writer import McapRecorder

    rec = McapRecorder(directory, **kwargs)
    rec.add_topic("/samples", FLOAT_ARRAY, QoSProfile(depth=50))
    rec.add_topic("diagnostics", DIAGNOSTICS)  # a leading '/' is added
    return rec


def free_port() -> int:
    """A TCP port free on 127.0.0.1 just now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def mounted_tmpfs(mountpoint: Path, size: str) -> Iterator[Path]:
    """A real tmpfs of that size (``256k``, ``1m``) at mountpoint, for full-disk tests (skips where mount is
    not allowed); unmounted afterwards."""
    import pytest

    mountpoint.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mountpoint)], check=False,
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as err:
        pytest.skip(f"cannot mount a tmpfs: {err}")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.strip()}")
    try:
        yield mountpoint
    finally:
        subprocess.run(["umount", "-l", str(mountpoint)], check=False, capture_output=True, timeout=10)


def clean_up(started: list) -> None:
    """Kill the node processes and close the probes a fixture started, last first."""
    for thing in reversed(started):
        if isinstance(thing, SimProcess):
            thing.kill()
        else:
            thing.close()
