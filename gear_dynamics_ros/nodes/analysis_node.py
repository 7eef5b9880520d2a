"""analysis_node: rolling spectra and motion classification of sim_node's stream (and, with record:=true, its
MCAP recording in this process; recorder_node records in a process of its own by default).

Wires ROS topics, parameters and timers around
:class:`~gear_dynamics_ros.analysis.rolling.RollingAnalysis` (all numerics) and
:class:`~gear_dynamics_ros.nodes.mcap_recording.McapRecording` (recording, shared with recorder_node).

Subscribes (reliable; serialized, so the recorder writes the bytes as received):
``mesh_displacement``, ``poincare``, ``mesh_displacement/description`` (transient
local), ``speed``, ``damping``, ``/diagnostics`` and, while recording only,
``/clock`` and sim_node's sensor outputs (``messages.SENSOR_UNITS``).

Publishes ``spectrum`` (std_msgs/Float64MultiArray, see :func:`pack_spectrum`),
``motion`` (std_msgs/String, JSON, latched) and ``/diagnostics`` (statuses
"analysis_node: motion", "analysis_node: spectrum", "analysis_node: recording",
"analysis_node: stream").

The windows restart (and report "settling" until they are full again) on a
``speed`` or ``damping`` message, a new description, a restart of sim_node's
model (its /diagnostics ``restarts`` count) and a gap in the samples.

Classification runs in a worker thread (the 0-1 test over 4096 points takes
about 0.5 s); a tick that finds the previous one still running is skipped and
counted. Recording writes run in a writer thread behind a bounded queue.
Everything else runs in the executor's thread.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("analysis_node")

import dataclasses
import json
import math
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String

from ..analysis.rolling import (
    SETTINGS,
    SETTINGS_BY_NAME,
    AnalysisSettings,
    MotionInput,
    MotionReport,
    RollingAnalysis,
    Spectrum,
    StreamInfo,
    classify_motion,
)
from ..model.parameters import ParameterError, ParameterSpec
from . import messages
from .diagnostics import CpuShare, diagnostic_array, make_status, namespaced_name, sim_status_name
from .mcap_recording import (
    DATA_QOS,
    DEFAULT_QOS,
    IN_DATA_QOS,
    LATCHED_QOS,
    RECORD_RETRY_S,
    RECORD_SPECS,
    McapRecording,
)
from .mcap_recording import type_name as _type_name
from .parameter_gate import CommandLineParameters, ParameterGate
from .spin import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, run_until_signal

NODE_NAME = "analysis_node"
DIAGNOSTICS_PERIOD_S = 1.0
SPECTRUM_ROWS_LABEL = "bins"
FREQUENCY_COLUMN = "frequency_hz"
#: logged once, when the first mesh_displacement batch arrives (`gear-dynamics live` waits for it)
STREAM_RECEIVED = "mesh_displacement: stream received"


#: analysis_node's own parameters (the analysis settings are rolling.SETTINGS)
NODE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("spectrum_rate", "float", "Hz", "spectra published per second of wall clock", low=0.1, high=50.0,
                  default=2.0, runtime=True),
    ParameterSpec("classify_rate", "float", "Hz", "motion verdicts per second of wall clock", low=0.1, high=20.0,
                  default=1.0, runtime=True),
    # recorder_node records by default, in its own process; here recording is the one-process option
    *(dataclasses.replace(s, default=False, description=(
        "record the package's topics, the inputs and /diagnostics to MCAP in this process (recorder_node "
        "does it in its own)")) if s.name == "record" else s for s in RECORD_SPECS),
)


# ---------------------------------------------------------------------- the spectrum message


def pack_spectrum(spectrum: Spectrum) -> Float64MultiArray:
    """``spectrum``: rows = bins, columns frequency_hz then one PSD column per channel (1/Hz), row-major.

    layout.dim[0] = ("bins", n, n * c), layout.dim[1] = ("frequency_hz,<channel>,...", c, c),
    data_offset 0: the column names are dim[1]'s label, comma-separated.
    """
    table = np.ascontiguousarray(spectrum.table(), dtype=np.float64)
    n, c = table.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=SPECTRUM_ROWS_LABEL, size=n, stride=n * c),
        MultiArrayDimension(label=",".join((FREQUENCY_COLUMN, *spectrum.channels)), size=c, stride=c),
    ]
    msg.layout.data_offset = 0
    from array import array

    msg.data = array("d", table.tobytes())
    return msg


def decode_spectrum(msg: Float64MultiArray) -> tuple[list[str], np.ndarray]:
    """(column names, table (bins, columns)) of a ``spectrum`` message."""
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].label != SPECTRUM_ROWS_LABEL or not dims[1].label.startswith(FREQUENCY_COLUMN):
        raise ValueError(f"layout {[(d.label, d.size) for d in dims]}: expected [('bins', n), "
                         f"('{FREQUENCY_COLUMN},<channels>', c)]")
    columns = dims[1].label.split(",")
    data = np.frombuffer(msg.data, dtype=np.float64)
    n, c = dims[0].size, dims[1].size
    return columns, data[msg.layout.data_offset : msg.layout.data_offset + n * c].reshape(n, c)


# ---------------------------------------------------------------------- descriptors




def _clean(value: float) -> str:
    return repr(float(value)) if math.isfinite(value) else "nan"


class AnalysisNode(McapRecording, Node):
    """Rolling spectra and motion verdicts of the live stream; records the topics to MCAP."""

    RECORD_RETRY_NOTE = McapRecording.RECORD_RETRY_NOTE + ", the analysis goes on"

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        self._gate = ParameterGate(NODE_NAME, [*SETTINGS, *NODE_SPECS], command_line, node_kwargs.get("namespace", ""))
        self._gate.read_only_note = " (it fixes the recording's files)"
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        values = self._gate.declare(self)
        settings = AnalysisSettings().replace(**{s.name: values[s.name] for s in SETTINGS})
        reason = settings.check()
        if reason:
            raise ParameterError(reason)
        self._node: dict[str, Any] = {s.name: values[s.name] for s in NODE_SPECS}
        self._gate.refuse_unknown(self)
        self._analysis = RollingAnalysis(settings)
        self._init_state(settings)
        self._init_recording()  # the recorder is optional: gear_dynamics_ros.recording.writer
        self._make_topics()
        self._gate.attach(self, self._check, self._apply, self._after_set)
        self._make_timers()
        if self._node["record"]:
            self._start_recording()
        self.get_logger().info(
            f"analysing {list(settings.spectrum_channels)} (Welch {settings.welch_length} samples, "
            f"{settings.spectrum_window_s:g} s) and the Poincare section of {settings.classify_channel} "
            f"({settings.classify_window} events); recording "
            + (f"to {self._node['record_dir']}" if self._node["record"] else "off")
        )

    def _init_state(self, settings: AnalysisSettings) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="classify")
        self._job: Future | None = None
        self._closing = False
        self._job_started = 0.0
        self._motion: MotionReport = MotionReport("settling", settings.classify_channel, 0, settings.classify_window)
        self._spectrum: Spectrum | None = None
        self._sim_restarts: str | None = None
        self._skipped_classifications = 0
        self._classify_s = 0.0
        self._spectrum_s = 0.0
        self._busy_s = 0.0  # wall seconds in callbacks (time.perf_counter)
        self._cpu = CpuShare()
        self._diag_wall, self._diag_busy = time.monotonic(), 0.0
        self._stream_error: str | None = None
        self._stream_seen = False

    def _make_topics(self) -> None:
        self._record_topics: dict[str, tuple[str, QoSProfile]] = {}
        quiet = {"event_callbacks": QUIET_PUBLISHER}
        self._spectrum_pub = self.create_publisher(Float64MultiArray, "spectrum", DEFAULT_QOS, **quiet)
        self._motion_pub = self.create_publisher(String, "motion", LATCHED_QOS, **quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10, **quiet)
        analysed = [
            ("mesh_displacement", Float64MultiArray, IN_DATA_QOS, DATA_QOS, self._on_batch),
            ("poincare", Float64MultiArray, IN_DATA_QOS, DATA_QOS, self._on_poincare),
            ("mesh_displacement/description", String, LATCHED_QOS, LATCHED_QOS, self._on_description),
            ("speed", Float64, DEFAULT_QOS, DEFAULT_QOS, self._on_speed),
            ("damping", Float64, DEFAULT_QOS, DEFAULT_QOS, self._on_damping),
            ("/diagnostics", DiagnosticArray, QoSProfile(depth=100), DEFAULT_QOS, self._on_diagnostics),
        ]
        # only recorded (subscribed while recording): /clock and sim_node's optional sensor outputs
        self._record_only = [("/clock", ClockMsg, DEFAULT_QOS, DEFAULT_QOS, None)] + [
            (name, Float64MultiArray, IN_DATA_QOS, DATA_QOS, None) for name in messages.SENSOR_UNITS]
        self._subs = [self._subscribe(*entry) for entry in analysed]
        for topic, msg_type, _, offered, _ in self._record_only:
            self._record_topics[self.resolve_topic_name(topic)] = (_type_name(msg_type), offered)
        self._record_topics[self._spectrum_pub.topic_name] = (_type_name(Float64MultiArray), DEFAULT_QOS)
        self._record_topics[self._motion_pub.topic_name] = (_type_name(String), LATCHED_QOS)
        self._classified = self.create_guard_condition(self._on_classified)

    def _make_timers(self) -> None:
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)  # wall time also under use_sim_time
        self._spectrum_timer = self.create_timer(1.0 / self._node["spectrum_rate"], self._on_spectrum_tick,
                                                 clock=self._steady)
        self._classify_timer = self.create_timer(1.0 / self._node["classify_rate"], self._on_classify_tick,
                                                 clock=self._steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.create_timer(RECORD_RETRY_S, self._retry_recording, clock=self._steady)

    # ------------------------------------------------------------------ inputs

    def _subscribe(self, topic: str, msg_type: type, qos: QoSProfile, offered: QoSProfile, handler):
        """A serialized (raw) subscription whose bytes are recorded as received, then analysed (if handler)."""
        name = self.resolve_topic_name(topic)
        self._record_topics[name] = (_type_name(msg_type), offered)
        return self.create_subscription(msg_type, topic, self._receiver(name, msg_type, handler, topic in CDR_TOPICS),
                                        qos, raw=True, event_callbacks=QUIET_SUBSCRIPTION)

    def _receiver(self, name: str, msg_type: type, handler, cdr: bool):
        """The raw callback of a topic: record the bytes as received, then give the analysis the bytes
        themselves (cdr) or the message deserialized once."""

        def receive(data: bytes, info: dict) -> None:
            start = time.perf_counter()
            self._record(name, data, info)
            if handler is not None:
                try:
                    handler(data if cdr else deserialize_message(data, msg_type))
                except ValueError as err:  # a message of an unexpected layout: report, go on
                    self._stream_error = f"{name}: {err}"
            self._busy_s += time.perf_counter() - start

        return receive

    def _input_gaps(self) -> tuple[int, int]:
        return self._analysis.gaps, self._analysis.missing_samples

    def _on_batch(self, data: bytes) -> None:
        t, x, _ = _table(data, messages.decode_batch_cdr, messages.decode_batch)
        if not self._stream_seen:  # `gear-dynamics live` counts its seconds from this line (see live.py)
            self._stream_seen = True
            self.get_logger().info(STREAM_RECEIVED + (f" (first batch at t = {t[0]:.6f} s)" if len(t) else ""))
        gap = self._analysis.add_batch(t, x)
        if gap:
            self.get_logger().warn(f"mesh_displacement: gap at {gap} ({self._analysis.gaps} in all); windows restart")

    def _on_poincare(self, data: bytes) -> None:
        t, _, x, _ = _table(data, messages.decode_poincare_cdr, messages.decode_poincare)
        self._analysis.add_events(t, x)

    def _on_description(self, msg: String) -> None:
        try:
            info = StreamInfo.from_description(messages.decode_description(msg))
        except (ValueError, json.JSONDecodeError) as err:
            self._stream_error = f"mesh_displacement/description: {err}"
            self.get_logger().error(self._stream_error)
            return
        self._stream_error = None
        self._analysis.set_stream(info, "new stream description (operating point or stream changed)")
        reason = self._analysis.settings.check(info.channels, info.sample_rate)
        if reason:
            self.get_logger().error(f"the configured analysis does not fit the stream: {reason}")
        self._restart_outputs()

    def _on_speed(self, msg: Float64) -> None:
        self._operating_point_changed(f"speed message {msg.data!r} rad/s")

    def _on_damping(self, msg: Float64) -> None:
        self._operating_point_changed(f"damping message xi = {msg.data!r}")

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != sim_status_name(self.get_namespace()):
                continue
            restarts = next((kv.value for kv in status.values if kv.key == "restarts"), None)
            if self._sim_restarts is not None and restarts is not None and restarts != self._sim_restarts:
                self._operating_point_changed(f"sim_node restarted its model (restarts = {restarts})")
            self._sim_restarts = restarts

    def _operating_point_changed(self, reason: str) -> None:
        self._analysis.reset(reason)
        self._restart_outputs()

    def _restart_outputs(self) -> None:
        self._spectrum = None
        self._motion = MotionReport("settling", self._analysis.settings.classify_channel, 0,
                                    self._analysis.settings.classify_window)

    # ------------------------------------------------------------------ outputs

    def _on_spectrum_tick(self) -> None:
        start = time.perf_counter()
        spectrum = self._analysis.spectrum()
        if spectrum is not None:
            self._spectrum = spectrum
            self._publish(self._spectrum_pub, pack_spectrum(spectrum))
        self._spectrum_s = time.perf_counter() - start
        self._busy_s += self._spectrum_s

    def _on_classify_tick(self) -> None:
        if self._job is not None:
            self._skipped_classifications += 1
            return
        inp = self._analysis.motion_input()
        if isinstance(inp, MotionReport):  # settling
            self._motion = inp
            self._publish_motion(inp)
            return
        self._job_started = time.perf_counter()
        self._job = self._pool.submit(classify_motion, inp, self._analysis.settings.classify_window)
        self._job.add_done_callback(self._wake)
        self._job_input = inp

    def _wake(self, _job: Future) -> None:
        """Worker thread: hand the result to the executor's thread (guard conditions are thread-safe)."""
        if not self._closing:
            self._classified.trigger()

    def _on_classified(self) -> None:
        job, self._job = self._job, None
        if job is None:
            return
        self._classify_s = time.perf_counter() - self._job_started
        try:
            report, _ = job.result()
        except Exception as err:  # noqa: BLE001 - a numerical failure must not end the node
            self.get_logger().error(f"motion classification failed: {err!r}")
            return
        inp: MotionInput = self._job_input
        if inp.generation != self._analysis.generation:
            return  # the windows restarted meanwhile: the verdict is of a past operating point
        self._motion = report
        self._publish_motion(report)

    def _publish_motion(self, report: MotionReport) -> None:
        doc = report.as_dict()
        stream = self._analysis.stream
        if stream is not None:
            doc["xi"] = stream.parameters.get("xi")
            doc["omega_m"] = stream.parameters.get("omega_m")
            doc["input_speed_rad_s"] = stream.parameters.get("input_speed")
        self._publish(self._motion_pub, String(data=json.dumps(doc)))

    def _publish(self, publisher, msg: Any) -> None:
        """Publish; while recording, serialize once and both publish and record those bytes."""
        if self._recorder is None:
            publisher.publish(msg)
            return
        data = serialize_message(msg)
        publisher.publish(data)
        now = time.time_ns()
        self._record(publisher.topic_name, data, {"received_timestamp": now, "source_timestamp": now})

    # ------------------------------------------------------------------ recording

    def close(self) -> None:
        """Stop the worker and finalise the recording (before destroy_node)."""
        self._closing = True
        self._pool.shutdown(wait=True, cancel_futures=True)  # a running classification ends within a second
        self.stop_recording()

    # ------------------------------------------------------------------ parameters

    def _analysis_changes(self, params: list[Parameter]) -> dict[str, Any]:
        return {p.name: list(p.value) if SETTINGS_BY_NAME[p.name].kind == "str[]" else p.value
                for p in params if p.name in SETTINGS_BY_NAME}

    def _check(self, params: list[Parameter]) -> str | None:
        """The settings as a whole (the gate has checked each value): channels of the stream, window lengths."""
        analysis = self._analysis_changes(params)
        if not analysis:
            return None
        new = self._analysis.settings.replace(**analysis)
        stream = self._analysis.stream
        return new.check(stream.channels if stream else None, stream.sample_rate if stream else None)

    def _apply(self, params: list[Parameter]) -> None:
        analysis = self._analysis_changes(params)
        if analysis:
            self._analysis.configure(self._analysis.settings.replace(**analysis))
            self._restart_outputs()
        self._node.update({p.name: p.value for p in params if p.name in self._node})

    def _after_set(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        if "spectrum_rate" in names:
            self._spectrum_timer.cancel()
            self.destroy_timer(self._spectrum_timer)
            self._spectrum_timer = self.create_timer(1.0 / self._node["spectrum_rate"], self._on_spectrum_tick,
                                                     clock=self._steady)
        if "classify_rate" in names:
            self._classify_timer.cancel()
            self.destroy_timer(self._classify_timer)
            self._classify_timer = self.create_timer(1.0 / self._node["classify_rate"], self._on_classify_tick,
                                                     clock=self._steady)
        if "record" in names:
            self._record_switched()

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        busy = (self._busy_s - self._diag_busy) / max(now - self._diag_wall, 1e-9)
        self._diag_wall, self._diag_busy = now, self._busy_s
        statuses = [self._motion_status(), self._spectrum_status(), self._recording_status(now),
                    self._stream_status(self._cpu.read(), busy)]
        self._diag_pub.publish(diagnostic_array(self, statuses))  # recorded by the /diagnostics subscription

    def _status(self, what: str, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticStatus:
        return make_status(namespaced_name(self.get_namespace(), self.get_name()), what, level, message, values)

    def _waiting(self) -> str | None:
        a = self._analysis
        if self._stream_error:
            return self._stream_error
        if a.stream is None:
            return "waiting for mesh_displacement/description"
        if a.channel_error:
            return a.channel_error
        if a.state == "waiting":
            return "waiting for mesh_displacement"
        return None

    def _motion_status(self) -> DiagnosticStatus:
        m = self._motion
        values = {k: ("" if v is None else v) for k, v in m.as_dict().items()}
        values["classify_s"] = f"{self._classify_s:.4f}"
        values["skipped_classifications"] = self._skipped_classifications
        waiting = self._waiting()
        if waiting:
            level = DiagnosticStatus.ERROR if (self._analysis.channel_error or self._stream_error) else \
                DiagnosticStatus.STALE
            return self._status("motion", level, waiting, values)
        if m.settling:
            return self._status("motion", DiagnosticStatus.OK,
                                f"settling: {m.window} of {m.window_needed} Poincare events since "
                                f"{self._analysis.last_reset}", values)
        level = DiagnosticStatus.OK if m.label.startswith("period-") else DiagnosticStatus.WARN
        k = "n/a" if m.zero_one_k is None or not math.isfinite(m.zero_one_k) else f"{m.zero_one_k:.3f}"
        return self._status("motion", level, f"{m.label} ({m.distinct_points} distinct points, 0-1 K {k})", values)

    def _spectrum_status(self) -> DiagnosticStatus:
        a = self._analysis
        s = self._spectrum
        mesh = a.mesh_hz
        values: dict[str, Any] = {
            "f_m1_hz": _clean(mesh[0]) if len(mesh) > 0 else "nan",
            "f_m2_hz": _clean(mesh[1]) if len(mesh) > 1 else "nan",
            "channels": ",".join(a.settings.spectrum_channels),
            "welch_length": a.settings.welch_length, "welch_overlap": a.settings.welch_overlap,
            "spectrum_window_s": a.settings.spectrum_window_s, "window_fill": f"{a.spectrum_fill():.3f}",
            "compute_s": f"{self._spectrum_s:.4f}",
        }
        waiting = self._waiting()
        if waiting:
            level = DiagnosticStatus.ERROR if (a.channel_error or self._stream_error) else DiagnosticStatus.STALE
            return self._status("spectrum", level, waiting, values)
        if s is None:
            return self._status("spectrum", DiagnosticStatus.OK,
                                f"settling: window {a.spectrum_fill():.0%} full since {a.last_reset}", values)
        values.update(bin_hz=_clean(s.bin_hz), t_first=repr(s.t_first), t_last=repr(s.t_last), segments=s.segments)
        parts = []
        for channel, peaks in s.peaks.items():
            for i, p in enumerate(peaks, start=1):
                key = f"{channel}_peak{i}"
                values[f"{key}_hz"] = _clean(p.frequency_hz)
                values[f"{key}_order_m1"] = _clean(p.order_m1)
                values[f"{key}_order_m2"] = _clean(p.order_m2)
                values[f"{key}_psd"] = _clean(p.psd)
            if peaks:
                p = peaks[0]
                order = f", {p.order_m1:.3f} f_m1" if math.isfinite(p.order_m1) else ""
                parts.append(f"{channel}: {p.frequency_hz:.1f} Hz{order}")
        return self._status("spectrum", DiagnosticStatus.OK, "dominant peak " + "; ".join(parts), values)

    def _stream_status(self, cpu_share: float, busy: float) -> DiagnosticStatus:
        a = self._analysis
        info = a.stream
        values = {
            "state": a.state, "sample_rate_hz": repr(info.sample_rate) if info else "n/a",
            "input_speed_rad_s": repr(info.input_speed) if info else "n/a",
            "xi": repr(info.parameters.get("xi")) if info else "n/a",
            "batches": a.batches, "poincare_events": a.events_received, "gaps": a.gaps,
            "missing_samples": a.missing_samples, "resets": a.resets, "last_reset": a.last_reset,
            "refused_parameters": self._gate.refused, "last_refused_parameter": self._gate.last_refused,
            "process_cpu_share": f"{cpu_share:.4f}", "callback_share": f"{busy:.4f}",
        }
        waiting = self._waiting()
        level = DiagnosticStatus.OK
        if waiting:
            level = DiagnosticStatus.ERROR if (a.channel_error or self._stream_error) else DiagnosticStatus.STALE
        message = waiting or f"{a.state}; {a.gaps} gaps, {a.resets} window restarts"
        return self._status("stream", level, message, values)


#: the high-rate topics, read straight from their CDR bytes (messages.rows_from_cdr) without a message object
CDR_TOPICS = ("mesh_displacement", "poincare")


def _table(data: bytes, from_cdr, from_message):
    """A table read from CDR bytes; bytes that reader refuses (big-endian CDR, say) go through rclpy's
    deserialization, whose decoder raises the ValueError that names a wrong layout."""
    try:
        return from_cdr(data)
    except ValueError:
        return from_message(deserialize_message(data, Float64MultiArray))


#: after SIGINT/SIGTERM, keep taking the messages already in flight for this long before closing the file
DRAIN_ON_STOP_S = 0.5


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or an external shutdown); the recording is finalised first."""
    return run_until_signal(AnalysisNode, NODE_NAME, args, drain_s=DRAIN_ON_STOP_S)

if __name__ == "__main__":
    sys.exit(main())
