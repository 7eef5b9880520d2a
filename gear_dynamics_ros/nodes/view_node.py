"""view_node: a live view of the stream for Foxglove, over the Foxglove WebSocket protocol (foxglove-sdk).

    ros2 run gear_dynamics_ros view_node --ros-args --params-file config/paper.yaml
    # then in Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765,
    # and import config/foxglove_layout.json

A node of its own process, not part of analysis_node: turning arrays into JSON text for a browser costs
about a microsecond per number, and that work, the decimation and the server's threads must not take CPU
(or the interpreter lock) from the real-time analysis; the view can also be started, stopped or left out
without touching the analysis or the recording. When no client subscribes to a channel, nothing is built
or encoded for it.

Subscribes: the topics of the chosen ``signals`` (mesh_displacement and/or sim_node's sensor topics, best
effort: a view may lose a batch, but never makes the writer resend one), ``poincare`` (best effort),
``mesh_displacement/description``, ``speed``, ``damping``, analysis_node's ``spectrum`` and ``motion``,
and ``/diagnostics``. Publishes ``/diagnostics`` (status "view_node: view": the URL, each channel's
messages and points per second, what it could not show and why).

The channels and their fields are :mod:`.view_channels`'. What is shown at full rate and what is decimated:

- waveforms: decimated. sim_node publishes 51,200 samples/s per signal (100 batches of 512); a browser's
  plot cannot redraw that. Each message is the newest ``waveform_points`` samples (default 512: 10 ms),
  contiguous and exactly as published (no averaging, no resampling), at most ``waveform_rate`` messages/s
  (default 10): at most 5,120 of the 51,200 points/s per signal (10 %).
- Poincare section: decimated in time, not in points. Each message carries the whole scatter since the last
  operating-point change (newest ``poincare_points`` events, default 2048), at most ``poincare_rate``
  messages/s (default 2); events arrive at the stage-1 mesh frequency (about 5,700/s at the preset).
- spectrum, motion, indicators, operating point: full rate (every message of analysis_node, about 2/s and
  1/s; sim_node's /diagnostics, 1/s) and full resolution (every spectrum bin).

Bad values: an unknown signal or Poincare channel is one line in the log and on /diagnostics (ERROR), and the
rest of the view goes on; a host or port it cannot listen on stops the node at start-up with one line.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("view_node")

import ipaddress
import json
import re
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, String

from ..model.parameters import ParameterError, ParameterSpec
from . import messages
from . import view_channels as vc
from .diagnostics import CpuShare, diagnostic_array, make_status, namespaced_name, sim_status_name
from .mcap_recording import DEFAULT_QOS, LATCHED_QOS
from .parameter_gate import CommandLineParameters, ParameterGate
from .spin import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, run_until_signal

NODE_NAME = "view_node"
DIAGNOSTICS_PERIOD_S = 1.0
MAX_SIGNALS = 8
#: logged once, when the first batch of a shown signal is in (`gear-dynamics live --view` waits for it)
STREAMING = "view streaming at "
#: the view's data subscriptions: a lost batch only shortens a waveform; the writer never resends for the view
VIEW_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)

VIEW_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("host", "str", "", "address the Foxglove WebSocket server listens on (127.0.0.1: this machine "
                  "only)", default="127.0.0.1", allowed_text="an IP address of this machine, e.g. 127.0.0.1"),
    ParameterSpec("port", "int", "", "TCP port of the server; 0 = any free port (the log names it)", low=0,
                  high=65535, default=8765),
    ParameterSpec("signals", "str[]", "", "columns shown as waveforms: of mesh_displacement (x_r1p1, xdot_x_r1p1) or "
                  "of a sensor topic (a_stage1, f_s1p1)", default=("x_r1p1", "a_stage1"),
                  allowed_text=f"1 to {MAX_SIGNALS} distinct column names of mesh_displacement or of sim_node's "
                  "sensor topics"),
    ParameterSpec("waveform_points", "int", "samples", "most samples per waveform message (contiguous, at the "
                  "stream's sample rate)", low=16, high=8192, default=512, runtime=True),
    ParameterSpec("waveform_rate", "float", "Hz", "most waveform messages per second, per signal", low=0.1,
                  high=50.0, default=10.0, runtime=True),
    ParameterSpec("spectrum_channel", "str", "", "column of analysis_node's spectrum that is shown",
                  default="x_r1p1", runtime=True, low=1, allowed_text="a column of analysis_node's spectrum"),
    ParameterSpec("poincare_channel", "str", "", "mesh coordinate whose Poincare section is shown",
                  default="x_r1p1", runtime=True, low=1, allowed_text="a channel of the stream"),
    ParameterSpec("poincare_points", "int", "events", "most points of the Poincare scatter (the newest are kept)",
                  low=16, high=50000, default=2048, runtime=True),
    ParameterSpec("poincare_rate", "float", "Hz", "most Poincare scatter messages per second", low=0.1,
                  high=20.0, default=2.0, runtime=True),
)


def settings_refusal(values: dict[str, Any]) -> str | None:
    """What the start-up values as a whole get wrong (each value has passed its spec), or None."""
    try:
        ipaddress.ip_address(values["host"])
    except ValueError:
        return f"host = {values['host']!r}: not an IP address; allowed: {VIEW_SPECS[0].allowed()}"
    signals = list(values["signals"])
    if not 1 <= len(signals) <= MAX_SIGNALS or len(set(signals)) != len(signals) or not all(signals):
        return f"signals = {signals!r}: allowed: {VIEW_SPECS[2].allowed()}"
    return None


def streaming_url(log: bytes | str) -> str | None:
    """The URL in a view_node log once it streams (its STREAMING line), else None."""
    text = log.decode(errors="replace") if isinstance(log, bytes) else log
    found = re.search(re.escape(STREAMING) + r"(ws://\S+)", text)
    return found.group(1) if found else None


class ViewNode(Node):
    """Serves the stream, the spectrum, the Poincare section and the status as plot-ready Foxglove channels."""

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        self._gate = ParameterGate(NODE_NAME, VIEW_SPECS, command_line, node_kwargs.get("namespace", ""))
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        self._p = self._gate.declare(self)
        self._gate.refuse_unknown(self)
        reason = settings_refusal(self._p)
        if reason:
            raise ParameterError(reason)
        self._signals: list[str] = list(self._p["signals"])
        self._init_state()
        self._view = vc.ViewServer(self._p["host"], self._p["port"], self._signals)
        self._make_topics()
        self._gate.attach(self, self._check, self._apply)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f"serving the Foxglove WebSocket protocol at {self._view.url}: {len(self._view.schemas)} channels "
            f"({', '.join(self._view.schemas)}); waveforms of {self._signals}: at most "
            f"{self._p['waveform_points']} samples, {self._p['waveform_rate']:g} messages/s each")

    def _init_state(self) -> None:
        self._description: dict[str, Any] | None = None
        self._sources: dict[str, tuple[str, int, str]] = {}  # shown signal -> (topic, column, unit)
        self._windows: dict[str, vc.SampleWindow] = {}
        self._wave_gates = {s: vc.RateGate(self._p["waveform_rate"]) for s in self._signals}
        self._data_subs: dict[str, Any] = {}
        self._problems: dict[str, str] = {}  # what -> the one line said about it (logged once)
        self._scatter = vc.PoincareScatter(self._p["poincare_points"])
        self._poincare_gate = vc.RateGate(self._p["poincare_rate"])
        self._poincare_column: int | None = None
        self._channels: tuple[str, ...] = ()
        self._simulation: dict[str, str] | None = None
        self._condition: dict[str, str] | None = None
        self._streaming = False
        self._cpu = CpuShare()

    def _make_topics(self) -> None:
        quiet = {"event_callbacks": QUIET_SUBSCRIPTION}
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10, event_callbacks=QUIET_PUBLISHER)
        self.create_subscription(String, "mesh_displacement/description", self._on_description, LATCHED_QOS, **quiet)
        self.create_subscription(Float64MultiArray, "poincare", self._on_poincare, VIEW_DATA_QOS, raw=True, **quiet)
        self.create_subscription(Float64, "speed", lambda m: self._reset_scatter(f"speed message {m.data!r} rad/s"),
                                 DEFAULT_QOS)
        self.create_subscription(Float64, "damping", lambda m: self._reset_scatter(f"damping message xi = {m.data!r}"),
                                 DEFAULT_QOS)
        self.create_subscription(Float64MultiArray, "spectrum", self._on_spectrum, DEFAULT_QOS, **quiet)
        self.create_subscription(String, "motion", self._on_motion, LATCHED_QOS, **quiet)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, QoSProfile(depth=100), **quiet)

    # ------------------------------------------------------------------ problems

    def _problem(self, what: str, text: str | None) -> None:
        """Keep (and log once) or clear the one line about `what`."""
        if text is None:
            self._problems.pop(what, None)
            return
        if self._problems.get(what) != text:
            self.get_logger().error(text)
        self._problems[what] = text

    # ------------------------------------------------------------------ the stream

    def _on_description(self, msg: String) -> None:
        try:
            doc = messages.decode_description(msg)
            rate = float(doc["sample_rate_hz"])
            sources = vc.signal_sources(doc)
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            self._problem("description", f"mesh_displacement/description: unreadable ({err!r}); the view waits for "
                          "the next one")
            return
        self._problem("description", None)
        self._description = doc
        self._channels = tuple(messages.mesh_channels(doc.get("columns", [])))
        self._resolve_signals(sources, rate)
        self._resolve_poincare()
        self._reset_scatter("new stream description (operating point or stream changed)")
        self._send_operating_point()

    def _resolve_signals(self, sources: dict[str, tuple[str, int, str]], rate: float) -> None:
        """Find each shown signal's topic and column in the description; subscribe to the topics needed."""
        self._sources = {}
        for signal in self._signals:
            if signal not in sources:
                self._problem(f"signal {signal}", vc.unknown_signal_message(signal, sources))
                continue
            self._problem(f"signal {signal}", None)
            self._sources[signal] = sources[signal]
            window = self._windows.get(signal)
            if window is None or window.sample_rate != rate:
                self._windows[signal] = vc.SampleWindow(self._p["waveform_points"], rate)
            topic = sources[signal][0]
            if topic not in self._data_subs:
                self._data_subs[topic] = self.create_subscription(
                    Float64MultiArray, topic, self._table_receiver(topic), VIEW_DATA_QOS, raw=True,
                    event_callbacks=QUIET_SUBSCRIPTION)

    def _table_receiver(self, topic: str):
        def receive(data: bytes) -> None:
            try:
                rows = messages.rows_from_cdr(data)
            except ValueError as err:
                self._problem(topic, f"{topic}: {err}")
                return
            now = time.monotonic()
            for signal, (source, column, unit) in self._sources.items():
                if source != topic:
                    continue
                window = self._windows[signal]
                window.add_samples(rows[:, 0], rows[:, column])
                self._announce()
                out = vc.WAVEFORM + signal
                if self._view.wanted(out) and self._wave_gates[signal].due(now):
                    self._view.send(out, vc.waveform_message(signal, topic, unit, window.sample_rate, window.rows()),
                                    len(window))

        return receive

    def _announce(self) -> None:
        if not self._streaming:  # `gear-dynamics live --view` prints the URL once this line is in the log
            self._streaming = True
            self.get_logger().info(STREAMING + self._view.url)

    # ------------------------------------------------------------------ the Poincare section

    def _resolve_poincare(self) -> None:
        channel = self._p["poincare_channel"]
        if channel in self._channels:
            self._poincare_column = self._channels.index(channel)
            self._problem("poincare_channel", None)
        else:
            self._poincare_column = None
            self._problem("poincare_channel", f"poincare_channel: unknown channel {channel!r}; allowed: "
                          + ", ".join(self._channels))

    def _on_poincare(self, data: bytes) -> None:
        if self._poincare_column is None:
            return
        try:
            _, _, x, xdot = messages.decode_poincare_cdr(data)
        except ValueError as err:
            self._problem("poincare", f"poincare: {err}")
            return
        k = self._poincare_column
        self._scatter.add(np.column_stack((x[:, k], xdot[:, k])))
        if self._view.wanted(vc.POINCARE) and self._poincare_gate.due(time.monotonic()):
            self._send_poincare()

    def _reset_scatter(self, reason: str) -> None:
        """An operating-point change: the scatter starts afresh, and the clients see it emptied at once."""
        self._scatter.reset(reason)
        if self._view.wanted(vc.POINCARE):
            self._send_poincare()

    def _send_poincare(self) -> None:
        doc = vc.poincare_message(self._p["poincare_channel"], self._scatter)
        self._view.send(vc.POINCARE, doc, doc["count"])

    # ------------------------------------------------------------------ analysis and status

    def _on_spectrum(self, msg: Float64MultiArray) -> None:
        from .analysis_node import decode_spectrum

        try:
            columns, table = decode_spectrum(msg)
        except ValueError as err:
            self._problem("spectrum", f"spectrum: {err}")
            return
        doc = vc.spectrum_message(self._p["spectrum_channel"], columns, table)
        self._problem("spectrum", None if doc is not None else (
            f"spectrum_channel: {self._p['spectrum_channel']!r} is not a column of analysis_node's spectrum; "
            f"allowed: {', '.join(columns[1:])}"))
        if doc is not None and self._view.wanted(vc.SPECTRUM):
            self._view.send(vc.SPECTRUM, doc, len(doc["frequency_hz"]))

    def _on_motion(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
            out = vc.motion_message(doc)
        except (ValueError, AttributeError) as err:
            self._problem("motion", f"motion: not a verdict ({err})")
            return
        self._problem("motion", None)
        if self._view.wanted(vc.MOTION):
            self._view.send(vc.MOTION, out, 1)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        statuses = {s.name: {kv.key: kv.value for kv in s.values} for s in msg.status}
        simulation = sim_status_name(self.get_namespace())
        if simulation not in statuses:
            return
        self._simulation = statuses[simulation]
        self._condition = statuses.get(sim_status_name(self.get_namespace(), "condition"))
        if self._view.wanted(vc.INDICATORS):
            self._view.send(vc.INDICATORS, vc.indicators_message(self._simulation, self._condition), 1)
        self._send_operating_point()

    def _send_operating_point(self) -> None:
        if self._view.wanted(vc.OPERATING_POINT):
            parameters = (self._description or {}).get("parameters", {})
            self._view.send(vc.OPERATING_POINT, vc.operating_point(parameters, self._simulation, self._condition), 1)

    def _publish_diagnostics(self) -> None:
        values: dict[str, Any] = {"url": self._view.url, "signals": ",".join(self._signals),
                                  "shown": ",".join(self._sources), "problems": " | ".join(self._problems.values())}
        for topic, (per_s, points) in self._view.meter.rates().items():
            key = topic.removeprefix(vc.PREFIX + "/").replace("/", "_")
            values[f"{key}_messages_per_s"] = f"{per_s:.2f}"
            values[f"{key}_points_per_s"] = f"{points:.0f}"
        values.update(poincare_generation=self._scatter.generation, poincare_events=self._scatter.added,
                      refused_parameters=self._gate.refused, last_refused_parameter=self._gate.last_refused,
                      process_cpu_share=f"{self._cpu.read():.4f}")
        if self._problems:
            level, text = DiagnosticStatus.ERROR, "; ".join(self._problems.values())
        elif self._description is None:
            level, text = DiagnosticStatus.STALE, "waiting for mesh_displacement/description"
        else:
            level, text = DiagnosticStatus.OK, f"serving {self._view.url}"
        status = make_status(namespaced_name(self.get_namespace(), self.get_name()), "view", level, text, values)
        self._diag_pub.publish(diagnostic_array(self, [status]))

    # ------------------------------------------------------------------ parameters

    def _check(self, params: list[Parameter]) -> str | None:
        for p in params:
            if p.name == "poincare_channel" and self._channels and p.value not in self._channels:
                return f"poincare_channel: unknown channel {p.value!r}; allowed: {', '.join(self._channels)}"
        return None

    def _apply(self, params: list[Parameter]) -> None:
        self._p.update({p.name: p.value for p in params if p.name in self._p})
        names = {p.name for p in params}
        if "waveform_points" in names:
            for window in self._windows.values():
                window.limit = self._p["waveform_points"]
        if "waveform_rate" in names:
            self._wave_gates = {s: vc.RateGate(self._p["waveform_rate"]) for s in self._signals}
        if "poincare_points" in names:
            self._scatter.limit = self._p["poincare_points"]
        if "poincare_rate" in names:
            self._poincare_gate = vc.RateGate(self._p["poincare_rate"])
        if "poincare_channel" in names and self._description is not None:
            self._resolve_poincare()
            self._reset_scatter(f"poincare_channel = {self._p['poincare_channel']!r}")

    def close(self) -> None:
        """Stop the server (its clients see the connection close) before the node goes."""
        self._view.close()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or an external shutdown); returns the exit status."""
    return run_until_signal(ViewNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
