"""Helpers for the analysis_node tests: sim_node, analysis_node (and recorder_node) in subprocesses, a probe in
the test process.

Reuses tests.nodes.conftest (isolated random ROS_DOMAIN_ID, localhost discovery,
fast-discovery Fast DDS profile, ROS_LOG_DIR under tmp_path, waits for matching).
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from tests.nodes.conftest import MATCH_TIMEOUT_S, ROOT, Probe, SimProcess, ros_env  # noqa: F401 (fixture)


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
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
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


@pytest.fixture
def make_inprocess(tmp_path, monkeypatch):
    """make_inprocess(NodeClass, **parameters) -> a node in this process, in a context of its own, whose
    /diagnostics publications are kept in node.diagnostics instead; closed and destroyed after the test."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=random.randint(1, 200))
    made = []

    def make(node_class, **overrides):
        node = node_class(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        node.diagnostics = []
        node._diag_pub.publish = node.diagnostics.append
        made.append(node)
        return node

    yield make
    for node in made:
        node.close()
        node.destroy_node()
    rclpy.try_shutdown(context=context)


def feed(node, topic: str, data: bytes, stamp_ns: int = 0) -> None:
    """Serialized bytes into the raw callback of a node's subscription to topic, as the executor would."""
    sub = next(s for s in node._subs if s.topic_name == topic)
    sub.callback(data, {"received_timestamp": stamp_ns, "source_timestamp": stamp_ns})


def wait_for_writer(node, timeout_s: float = 10.0) -> None:
    """Until the node's writer thread has taken everything fed so far (written, or dropped while failing)."""
    deadline = time.monotonic() + timeout_s
    while node._writer.backlog_bytes and time.monotonic() < deadline:
        time.sleep(0.01)


@pytest.fixture
def nodes(ros_env):  # noqa: F811 (the imported fixture)
    """nodes(sim_args, analysis_args, recorder_args=None) -> (sim, analysis, probe); with recorder_args a
    recorder_node too (probe.recorder), started before the source; all cleaned up after the test."""
    started: list[Any] = []

    def start(sim_args=(), analysis_args=(), recorder_args=None) -> tuple[SimProcess, AnalysisProcess, AnalysisProbe]:
        probe = AnalysisProbe(ros_env["domain"])
        started.append(probe)
        probe.subscribe()
        probe.subscribe_analysis()
        if recorder_args is not None:
            probe.recorder = AnalysisProcess(ros_env["env"], ros_env["logs"], list(recorder_args), "recorder_node")
            started.append(probe.recorder)
        sim = SimProcess(ros_env["env"], ros_env["logs"], list(sim_args))
        started.append(sim)
        analysis = AnalysisProcess(ros_env["env"], ros_env["logs"], list(analysis_args))
        started.append(analysis)
        probe.procs = [sim, analysis] + ([probe.recorder] if probe.recorder else [])
        return sim, analysis, probe

    yield start
    for thing in reversed(started):
        if isinstance(thing, SimProcess):
            thing.kill()
        else:
            thing.close()
