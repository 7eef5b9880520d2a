"""recorder_node: records the package's topics, the inputs and /diagnostics to MCAP, in a process of its own.

    ros2 run gear_dynamics_ros recorder_node --ros-args --params-file config/paper.yaml

The launch file and ``gear-dynamics live`` record with it. In its own process the
recording (taking 27 MB/s of messages, zstd, the disk) shares neither the GIL nor a
core's time slices with analysis_node, which keeps its headroom; a disk that stalls
cannot hold up the analysis. analysis_node can still record itself
(``record:=true`` there) where one process is wanted.

Topics: every sim_node output (mesh_displacement, its description, poincare, the
sensor outputs), /clock, the inputs speed and damping, analysis_node's spectrum and
motion, condition_node's condition, and /diagnostics, each as raw CDR bytes with its receive and publish times.
Parameters (same names, meanings and checks as analysis_node's): record (runtime
switch), record_dir, record_split_size_mb, record_split_duration_s,
record_compression. Its /diagnostics status "recorder_node: recording" carries the
file, messages, MB per minute, dropped messages, backlog, the sample gaps it counted
in mesh_displacement, and its process CPU share.

SIGINT or SIGTERM: what is in flight is taken for half a second, then the file is
finalised (summary, statistics). SIGKILL: everything up to the last complete chunk
stays readable; the node's next start recovers the file in place and logs what it kept
(``gear-dynamics recover FILE`` does the same by hand). Every file, also each file of a
split recording, starts with the last message of each latched topic (the stream
description, the motion verdict), so that any one file analyses and replays alone.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("recorder_node")

import fnmatch
import json
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, String

from ..model.parameters import ParameterSpec
from . import messages
from .diagnostics import CpuShare, diagnostic_array, make_status, namespaced_name
from .mcap_recording import (
    DATA_QOS,
    DEFAULT_QOS,
    IN_DATA_QOS,
    LATCHED_QOS,
    RECORD_RETRY_S,
    RECORD_SPECS,
    McapRecording,
    type_name,
)
from .parameter_gate import CommandLineParameters, ParameterGate
from .spin import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, run_until_signal

NODE_NAME = "recorder_node"
#: how often the graph is scanned for new namespaces matching a pattern of ``namespaces`` (s)
DISCOVERY_PERIOD_S = 1.0
NAMESPACES_SPEC = ParameterSpec(
    "namespaces", "str[]", "", "the namespaces whose sim_node (or fleet gearbox) topics are recorded: names "
    "('gearbox_01') or patterns ('gearbox_*', matched as new ones appear); empty: this node's own", default=[],
    allowed_text="a list of namespaces or fnmatch patterns")
DIAGNOSTICS_PERIOD_S = 1.0
#: after SIGINT/SIGTERM, keep taking the messages already in flight for this long before closing the file
DRAIN_ON_STOP_S = 0.5


def gearbox_topics() -> list[tuple[str, type, QoSProfile, QoSProfile]]:
    """(topic relative to a sim_node's namespace, message type, subscription QoS, QoS its publisher offers) of
    what recorder_node records of each sim_node or fleet gearbox: its streams, inputs and ground truth, and
    what analysis_node and condition_node publish beside it."""
    data = [("mesh_displacement", Float64MultiArray), ("poincare", Float64MultiArray)] + [
        (name, Float64MultiArray) for name in messages.SENSOR_UNITS]
    return [(topic, t, IN_DATA_QOS, DATA_QOS) for topic, t in data] + [
        ("mesh_displacement/description", String, LATCHED_QOS, LATCHED_QOS),
        ("ground_truth", String, LATCHED_QOS, LATCHED_QOS),
        ("speed", Float64, DEFAULT_QOS, DEFAULT_QOS),
        ("damping", Float64, DEFAULT_QOS, DEFAULT_QOS),
        ("spectrum", Float64MultiArray, DEFAULT_QOS, DEFAULT_QOS),
        ("motion", String, LATCHED_QOS, LATCHED_QOS),
        ("condition", String, DEFAULT_QOS, DEFAULT_QOS),
    ]


def recorded_topics() -> list[tuple[str, type, QoSProfile, QoSProfile]]:
    """(topic, message type, subscription QoS, QoS its publisher offers) of everything recorder_node records in
    its own namespace."""
    return gearbox_topics() + [
        ("/diagnostics", DiagnosticArray, QoSProfile(depth=100), DEFAULT_QOS),
        ("/clock", ClockMsg, DEFAULT_QOS, DEFAULT_QOS),
    ]


def namespace_of(topic: str) -> str | None:
    """The namespace ('/gearbox_01') of a topic that is one of gearbox_topics() under it, else None."""
    for name, *_ in gearbox_topics():
        if topic.endswith("/" + name):
            ns = topic[: -len(name) - 1]
            return ns if ns.startswith("/") else None
    return None


class StreamContinuity:
    """Gaps in one table topic's sample times: a batch that does not start one sample after the last one ended
    (a gap), or starts before it (the source restarted)."""

    def __init__(self) -> None:
        self.t_last: float | None = None
        self.gaps = self.missing = self.restarts = self.batches = 0

    def add(self, t, period: float | None) -> None:
        if not len(t):
            return
        self.batches += 1
        dt = period or (float(t[1] - t[0]) if len(t) > 1 else None)
        if self.t_last is not None and dt:
            step = (t[0] - self.t_last) / dt
            if step < 0.5:
                self.restarts += 1
            elif step > 1.5:
                self.gaps += 1
                self.missing += round(step) - 1
        self.t_last = float(t[-1])


class RecorderNode(McapRecording, Node):
    """Records the package's topics to MCAP (see the module)."""

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        self._gate = ParameterGate(NODE_NAME, [*RECORD_SPECS, NAMESPACES_SPEC], command_line,
                                   node_kwargs.get("namespace", ""))
        self._gate.read_only_note = " (it fixes the recording's files)"
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        self._node: dict[str, Any] = self._gate.declare(self)
        self._gate.refuse_unknown(self)
        self._init_recording()
        self._record_topics: dict[str, tuple[str, QoSProfile]] = {}
        self._record_only: list[Any] = []  # everything is subscribed from the start
        # the sample streams' continuity, from the batches' own times: per table topic
        self._continuity: dict[str, StreamContinuity] = {}
        self._sample_period: dict[str, float] = {}  # namespace -> 1 / its description's sample rate
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10, event_callbacks=QUIET_PUBLISHER)
        self._namespaces: set[str] = set()
        self._patterns: list[str] = []
        self._subs: list[Any] = []
        own = self.get_namespace().rstrip("/")
        for entry in self._node["namespaces"] or [own or "/"]:
            if any(c in entry for c in "*?["):
                self._patterns.append("/" + entry.strip("/"))
            else:
                self._add_namespace("/" + entry.strip("/"))
        self._subs += [self._subscribe(topic, t, qos, offered) for topic, t, qos, offered in recorded_topics()
                       if topic.startswith("/")]
        self._gate.attach(self, None, lambda params: self._node.update({p.name: p.value for p in params
                                                                        if p.name in self._node}), self._after_set)
        self._cpu = CpuShare()
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # wall time also under use_sim_time
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.create_timer(RECORD_RETRY_S, self._retry_recording, clock=steady)
        if self._patterns:
            self.create_timer(DISCOVERY_PERIOD_S, self._discover, clock=steady)
        if self._node["record"]:
            self._start_recording()
        self.get_logger().info(f"{len(self._subs)} topics"
                               + (f" and the namespaces matching {self._patterns}" if self._patterns else "")
                               + "; recording "
                               + (f"to {self._node['record_dir']}" if self._node["record"] else "off"))

    # ------------------------------------------------------------------ inputs

    def _add_namespace(self, namespace: str) -> None:
        """Record the gearbox topics under namespace ('/' for the root) from now on."""
        if namespace in self._namespaces:
            return
        self._namespaces.add(namespace)
        prefix = namespace.rstrip("/")
        for topic, t, qos, offered in gearbox_topics():
            name = f"{prefix}/{topic}"
            handler = None
            if topic in ("mesh_displacement", "accelerometer"):
                handler = self._continuity_handler(name, namespace)
            elif topic == "mesh_displacement/description":
                handler = self._description_handler(namespace)
            self._subs.append(self._subscribe(name, t, qos, offered, handler))

    def _discover(self) -> None:
        """Subscribe to the gearbox topics of every new namespace that matches a pattern of ``namespaces``."""
        for topic, _types in self.get_topic_names_and_types():
            ns = namespace_of(topic)
            if ns is not None and ns not in self._namespaces and any(fnmatch.fnmatchcase(ns, p)
                                                                      for p in self._patterns):
                self.get_logger().info(f"recording the namespace {ns}")
                self._add_namespace(ns)

    def _subscribe(self, topic: str, msg_type: type, qos: QoSProfile, offered: QoSProfile, handler=None):
        name = self.resolve_topic_name(topic)
        self._record_topics[name] = (type_name(msg_type), offered)
        if self._recorder is not None:  # a namespace found while recording: its channels join the file
            self._recorder.add_topic(name, type_name(msg_type), qos=offered)

        def receive(data: bytes, info: dict) -> None:
            self._record(name, data, info)
            if handler is not None:
                handler(data)

        return self.create_subscription(msg_type, topic, receive, qos, raw=True, event_callbacks=QUIET_SUBSCRIPTION)

    def _description_handler(self, namespace: str):
        def on_description(data: bytes) -> None:
            try:
                rate = float(json.loads(deserialize_message(data, String).data)["sample_rate_hz"])
            except (ValueError, KeyError, TypeError) as err:
                self.get_logger().warn(f"{namespace} mesh_displacement/description unreadable ({err}); gaps from the "
                                       "batches' times")
                return
            if rate > 0:
                self._sample_period[namespace] = 1.0 / rate
        return on_description

    def _continuity_handler(self, topic: str, namespace: str):
        stream = self._continuity[topic] = StreamContinuity()

        def on_batch(data: bytes) -> None:
            try:
                t = messages.rows_from_cdr(data)[:, 0]
            except ValueError:
                return  # recorded as it came; not a table this node can check
            stream.add(t, self._sample_period.get(namespace))
        return on_batch

    def _input_gaps(self) -> tuple[int, int]:
        return (sum(s.gaps for s in self._continuity.values()), sum(s.missing for s in self._continuity.values()))

    # ------------------------------------------------------------------ parameters

    def _after_set(self, params: list[Parameter]) -> None:
        if "record" in {p.name for p in params}:
            self._record_switched()

    # ------------------------------------------------------------------ diagnostics

    def _status(self, what: str, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticStatus:
        return make_status(namespaced_name(self.get_namespace(), self.get_name()), what, level, message, values)

    def _publish_diagnostics(self) -> None:
        status = self._recording_status(time.monotonic())
        status.values.extend(KeyValue(key=k, value=str(v)) for k, v in (
            ("batches", sum(c.batches for c in self._continuity.values())),
            ("restarts", sum(c.restarts for c in self._continuity.values())),
            ("namespaces", " ".join(sorted(self._namespaces))),
            ("process_cpu_share", f"{self._cpu.read():.4f}"),
            ("refused_parameters", self._gate.refused), ("last_refused_parameter", self._gate.last_refused)))
        self._diag_pub.publish(diagnostic_array(self, [status]))

    def close(self) -> None:
        """Finalise the recording (before destroy_node)."""
        self.stop_recording()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or an external shutdown); the recording is finalised first."""
    return run_until_signal(RecorderNode, NODE_NAME, args, drain_s=DRAIN_ON_STOP_S)


if __name__ == "__main__":
    sys.exit(main())
