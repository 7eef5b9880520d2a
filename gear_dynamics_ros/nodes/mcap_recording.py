"""MCAP recording inside a node: the parameters, the writer thread, errors and their retry, the status.

Shared by recorder_node (recording in a process of its own, the default of the
launch file and of ``gear-dynamics live``) and analysis_node (``record:=true``
records there, in one process with the analysis). The host node provides:
``self._node`` (its parameter values), ``self._record_topics`` (topic -> (type name,
offered QoS)), ``self._record_only`` and ``self._subscribe`` (the subscriptions
made only while recording), ``self._status`` (a DiagnosticStatus named after the
node), ``self._input_gaps()`` ((gaps, missing samples) of mesh_displacement) and
calls ``self._record(topic, data, info)`` from its raw callbacks.

Every file stands alone: the last message of each latched (transient-local) topic is kept
here also while nothing records, and a new recorder (``record`` switched on again, a retry
after the directory could not be used) starts its first file with it, as McapRecorder
starts each later file. The first start also recovers, in place, the unfinished files
(no footer: a recorder killed) of this prefix in ``record_dir`` that no running recorder
holds, and logs a line for each.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..model.parameters import ParameterSpec

#: what sim_node offers (its README): the QoS written as offered_qos_profiles
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEFAULT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: subscriptions to the data topics: 3 s of batches, room to catch up after a stall before KEEP_LAST
#: drops (which shows as a gap)
IN_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=300, reliability=ReliabilityPolicy.RELIABLE)

RECORD_RETRY_S = 10.0
#: start of the recording files' names (McapRecorder's prefix); unfinished files of it are recovered at start
RECORD_PREFIX = "gear_dynamics"
#: messages waiting for the writer thread beyond this many bytes are dropped (and reported)
RECORD_BACKLOG_BYTES = 64 * 1024 * 1024
COMPRESSIONS = ("zstd", "none")

#: the recording parameters of recorder_node and analysis_node
RECORD_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("record", "bool", "", "record the package's topics, the inputs and /diagnostics to MCAP",
                  default=True, runtime=True),
    ParameterSpec("record_dir", "str", "", "directory of the MCAP files (created if missing)", low=1,
                  default="./recordings", allowed_text="a directory path"),
    ParameterSpec("record_split_size_mb", "float", "MB", "start a new file after this many MB (10^6 bytes); 0 = never",
                  low=0.0, high=1e6, default=0.0),
    ParameterSpec("record_split_duration_s", "float", "s", "start a new file after this much wall time; 0 = never",
                  low=0.0, high=1e6, default=0.0),
    ParameterSpec("record_compression", "str", "", "chunk compression of the MCAP files: 'zstd' or 'none'",
                  choices=COMPRESSIONS, default="zstd"),
)


def type_name(msg_type: type) -> str:
    """'std_msgs/msg/Float64MultiArray' of a message class."""
    module = msg_type.__module__.split(".")[0]
    return f"{module}/msg/{msg_type.__name__}"


class _BackgroundWriter:
    """Feeds a (thread-safe) McapRecorder from its own thread: compression and disk writes do not hold up the
    callbacks (zstd and os.write release the GIL). Order is kept; the backlog is bounded by bytes."""

    def __init__(self, recorder: Any, max_bytes: int = RECORD_BACKLOG_BYTES) -> None:
        self.recorder = recorder
        self._max = max_bytes
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.backlog_bytes = 0
        self.dropped = 0  # refused here because the backlog was full
        self.error: str | None = None  # an exception from write() (the recorder itself never raises for I/O)
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    def put(self, topic: str, data: bytes, log_ns: int, pub_ns: int) -> bool:
        with self._lock:
            if self.backlog_bytes + len(data) > self._max:
                self.dropped += 1
                return False
            self.backlog_bytes += len(data)
        self._queue.put((topic, data, log_ns, pub_ns))
        return True

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self.recorder.write(*item)
            except Exception as err:  # noqa: BLE001 - reported by the node; the thread goes on
                self.error = f"writing {item[0]}: {err!r}"
            with self._lock:
                self.backlog_bytes -= len(item[1])

    def close(self) -> None:
        """Write everything queued, then stop the thread (the recorder stays open)."""
        self._queue.put(None)
        self._thread.join()


class McapRecording:
    """The recording half of a node (see the module for what the host provides)."""

    #: appended to a recording error in the log: what the node does about it
    RECORD_RETRY_NOTE = f"; retrying every {RECORD_RETRY_S:g} s"

    def _init_recording(self) -> None:
        self._recorder: Any = None
        self._writer: _BackgroundWriter | None = None
        self._record_error: str | None = None
        self._record_level = DiagnosticStatus.OK
        self._record_reported: str | None = None  # last error logged (each distinct one once)
        self._record_bytes_mark = (time.monotonic(), 0)
        self._record_subs: list[Any] = []
        self._record_latched: dict[str, tuple[bytes, int]] = {}  # latched topic -> (CDR bytes, publish time)
        self._recovered_unfinished = False

    def _recover_unfinished(self) -> None:
        """Recover the unfinished files of a recorder that was killed (see the module); once per node."""
        self._recovered_unfinished = True
        try:
            from ..recording.reader import recover_unfinished

            results = recover_unfinished(self._node["record_dir"], RECORD_PREFIX)
        except Exception as err:  # noqa: BLE001 - recording goes on without it
            self.get_logger().warn(f"recording: looking for unfinished files failed: {err}")
            return
        for result in results:
            if isinstance(result, Exception):
                self.get_logger().warn(f"recording: cannot recover an unfinished file: {result}")
            else:
                self.get_logger().info(f"recording: {result.summary()}")

    def _start_recording(self) -> None:
        try:
            from ..recording.writer import McapRecorder
        except ImportError as err:
            self._set_record_error(DiagnosticStatus.WARN, f"recorder not available (recording.writer: {err})")
            return
        n = self._node
        if not self._recovered_unfinished:
            self._recover_unfinished()
        try:
            recorder = McapRecorder(
                n["record_dir"], prefix=RECORD_PREFIX, split_size_bytes=round(n["record_split_size_mb"] * 1e6),
                split_duration_s=float(n["record_split_duration_s"]), compression=n["record_compression"],
            )
            for topic, (type_name, qos) in self._record_topics.items():
                recorder.add_topic(topic, type_name, qos=qos)
            for topic, (data, publish_ns) in self._record_latched.items():
                recorder.hold_latched(topic, data, publish_ns)  # state that came while no recorder ran
        except Exception as err:  # noqa: BLE001 - unwritable directory, disk full: report, retry, analysis goes on
            self._set_record_error(DiagnosticStatus.ERROR, f"cannot record to {n['record_dir']!r}: {err}")
            return
        self._recorder = recorder
        self._writer = _BackgroundWriter(recorder)
        self._record_bytes_mark = (time.monotonic(), 0)
        if not self._record_subs:
            self._record_subs = [self._subscribe(*entry) for entry in self._record_only]
        if recorder.healthy:
            self._record_ok()
            self.get_logger().info(f"recording to {n['record_dir']!r} ({n['record_compression']})")
        else:
            self._set_record_error(DiagnosticStatus.ERROR, recorder.last_error or "recorder not healthy")

    def _record(self, topic: str, data: bytes, info: dict) -> None:
        log_ns = info.get("received_timestamp") or time.time_ns()
        pub_ns = info.get("source_timestamp") or log_ns
        entry = self._record_topics.get(topic)
        if entry is not None and getattr(entry[1], "durability", None) == DurabilityPolicy.TRANSIENT_LOCAL:
            self._record_latched[topic] = (data, pub_ns)
        writer = self._writer
        if writer is None:
            return
        if not writer.put(topic, data, log_ns, pub_ns) and self._record_level == DiagnosticStatus.OK:
            self._set_record_error(DiagnosticStatus.WARN, f"the disk does not keep up: more than "
                                   f"{RECORD_BACKLOG_BYTES / 1e6:.0f} MB waiting, messages dropped")
        if self._record_level != DiagnosticStatus.ERROR:
            if not writer.recorder.healthy:
                self._set_record_error(DiagnosticStatus.ERROR, writer.recorder.last_error or "recorder not healthy")
            elif writer.error:
                self._set_record_error(DiagnosticStatus.ERROR, writer.error)

    def _set_record_error(self, level: bytes, text: str) -> None:
        self._record_level, self._record_error = level, text
        if text != self._record_reported:
            self._record_reported = text
            log = self.get_logger().error if level == DiagnosticStatus.ERROR else self.get_logger().warn
            log(f"recording: {text}" + (self.RECORD_RETRY_NOTE if level == DiagnosticStatus.ERROR else ""))

    def _record_ok(self) -> None:
        if self._record_level == DiagnosticStatus.ERROR and self._record_reported:
            self.get_logger().info("recording: writing again")
        self._record_level, self._record_error, self._record_reported = DiagnosticStatus.OK, None, None

    def _retry_recording(self) -> None:
        if not self._node["record"] or self._record_level != DiagnosticStatus.ERROR:
            return
        if self._recorder is None:
            self._start_recording()
            return
        try:
            self._recorder.retry()
        except Exception as err:  # noqa: BLE001
            self._set_record_error(DiagnosticStatus.ERROR, str(err) or repr(err))
            return
        if self._recorder.healthy:
            if self._writer is not None:
                self._writer.error = None
            self._record_ok()
        else:
            self._set_record_error(DiagnosticStatus.ERROR, self._recorder.last_error or "recorder not healthy")

    def stop_recording(self) -> None:
        """Write what is queued and close (finalise) the recording; safe to call twice."""
        recorder, writer = self._recorder, self._writer
        self._recorder = self._writer = None
        for sub in self._record_subs:
            self.destroy_subscription(sub)
        self._record_subs = []
        if writer is not None:
            writer.close()
        if recorder is None:
            return
        try:
            recorder.close()
        except Exception as err:  # noqa: BLE001
            self.get_logger().error(f"recording: closing failed: {err}")
            return
        files = list(getattr(recorder, "files", []))
        self.get_logger().info(f"recording closed: {recorder.messages_written} messages in "
                               f"{', '.join(map(str, files)) or 'no file'}")


    def _record_switched(self) -> None:
        """After a change of the runtime parameter ``record``: start or stop."""
        if self._node["record"] and self._recorder is None:
            self._start_recording()
        elif not self._node["record"]:
            self.stop_recording()
            self._record_ok()

    def _recording_status(self, now: float) -> DiagnosticStatus:
        n, rec, writer = self._node, self._recorder, self._writer
        gaps, missing = self._input_gaps()
        if writer is not None and self._record_level == DiagnosticStatus.WARN and \
                writer.backlog_bytes < RECORD_BACKLOG_BYTES / 2:
            self._record_ok()  # the writer caught up
        values: dict[str, Any] = {"record": str(n["record"]).lower(), "directory": n["record_dir"],
                                  "compression": n["record_compression"], "gaps": gaps,
                                  "missing_samples": missing, "last_error": self._record_error or "none"}
        if rec is not None and writer is not None:
            files = list(rec.files)
            written = int(rec.bytes_written)
            t0, b0 = self._record_bytes_mark
            rate = (written - b0) / 1e6 / max(now - t0, 1e-9) * 60.0
            self._record_bytes_mark = (now, written)
            values.update(file=str(files[-1]) if files else "none", files=len(files),
                          messages=int(rec.messages_written), bytes=written, mb_per_min=f"{rate:.2f}",
                          dropped_messages=int(getattr(rec, "messages_dropped", 0)) + writer.dropped,
                          backlog_mb=f"{writer.backlog_bytes / 1e6:.1f}")
        if not n["record"]:
            return self._status("recording", DiagnosticStatus.OK, f"recording off; {gaps} gaps in the input",
                                values)
        if self._record_error:
            return self._status("recording", self._record_level, self._record_error, values)
        return self._status("recording", DiagnosticStatus.OK,
                            f"recording {values.get('file', '')}, {values.get('mb_per_min', '0')} MB/min, "
                            f"{gaps} gaps", values)

