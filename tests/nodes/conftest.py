"""Helpers for the node tests: sim_node in a subprocess, an rclpy probe node in the test process.

Each test gets its own random ROS_DOMAIN_ID, localhost-only discovery, a Fast DDS
profile with fast initial announcements, and ROS_LOG_DIR under tmp_path. Waits are
for matching or for data, with generous timeouts; never fixed sleeps.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gear_dynamics_ros.nodes.live import discovery_profile

ROOT = Path(__file__).resolve().parents[2]
PROFILE = discovery_profile()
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

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send sig and wait for the exit status."""
        if self.alive():
            self.proc.send_signal(sig)
        return self.proc.wait(timeout=timeout)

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
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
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


@pytest.fixture
def ros_env(tmp_path, monkeypatch) -> dict[str, Any]:
    """A fresh random domain for this test; the environment for the child and for this process."""
    domain = random.randint(1, 200)
    logs = tmp_path / "ros_log"
    logs.mkdir()
    settings = {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE),
        "FASTDDS_DEFAULT_PROFILES_FILE": str(PROFILE),
        "ROS_LOG_DIR": str(logs),
        "RCUTILS_COLORIZED_OUTPUT": "0",
    }
    for key, value in settings.items():
        monkeypatch.setenv(key, value)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return {"domain": domain, "env": env, "logs": tmp_path}


@pytest.fixture
def launch(ros_env):
    """launch(*ros_args, clock=False) -> (SimProcess, Probe); both are cleaned up after the test."""
    started: list[Any] = []

    def start(*args: str, clock: bool = False, command: list[str] | None = None,
              env: dict[str, str] | None = None) -> tuple[SimProcess, Probe]:
        probe = Probe(ros_env["domain"])
        started.append(probe)
        probe.subscribe(clock=clock)
        sim = SimProcess(env or ros_env["env"], ros_env["logs"], list(args), command)
        started.append(sim)
        return sim, probe

    yield start
    for thing in reversed(started):
        if isinstance(thing, SimProcess):
            thing.kill()
        else:
            thing.close()
