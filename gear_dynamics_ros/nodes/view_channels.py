"""The live view's channels: plot-ready JSON messages for Foxglove, their schemas, and the decimation that keeps
them at a rate a browser can draw. No rclpy here; :mod:`.view_node` feeds it from the package's topics.

Channels (JSON, each with its JSON schema; times in s, arrays of equal length within a message):

``/view/waveform/<signal>``
    ``time``, ``value``: the newest ``waveform_points`` samples of the signal, contiguous at the stream's sample
    rate (exactly the published values), at most ``waveform_rate`` messages per second.
``/view/spectrum``
    ``frequency_hz``, ``power`` (the PSD, 1/Hz), ``power_db`` (10 log10 of it): one column of analysis_node's
    ``spectrum``, every message, every bin.
``/view/poincare``
    ``x``, ``dxdtau``: the Poincare section of one channel, the newest ``poincare_points`` events since the last
    operating-point change (``generation`` counts the resets), at most ``poincare_rate`` messages per second.
``/view/motion``
    analysis_node's verdict, with ``class_code`` for plotting (period-n: n, settling 0, quasi-periodic -1,
    chaotic -2).
``/view/indicators``
    sim_node's real-time factor and the condition indicators of the stage-1 accelerometer, once per report.
``/view/operating_point``
    the operating point in force: speed, damping, backlash, load, fault and wear.

Non-finite numbers go out as JSON null (JSON has no NaN).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from fnmatch import fnmatch
from typing import Any

import numpy as np

PREFIX = "/view"
WAVEFORM = PREFIX + "/waveform/"
SPECTRUM = PREFIX + "/spectrum"
POINCARE = PREFIX + "/poincare"
MOTION = PREFIX + "/motion"
INDICATORS = PREFIX + "/indicators"
OPERATING_POINT = PREFIX + "/operating_point"
#: motion labels that are not period-n, as plotted (class_code)
CLASS_CODES = {"settling": 0, "quasi-periodic": -1, "chaotic": -2}
#: the operating-point keys, in the order shown; from sim_node's description and its /diagnostics
OPERATING_KEYS = ("input_speed_rad_s", "input_speed_target_rad_s", "omega_m", "xi", "backlash", "torque_in_N_m",
                  "fault_gear", "fault_stage", "fault_planet", "fault_tooth", "fault_severity", "wear_stage",
                  "wear_level")
#: sim_node's "condition" status values published as indicators (its fault keys go to the operating point)
INDICATOR_KEYS = ("rms", "peak", "crest_factor", "kurtosis", "mesh_energy", "sideband_energy", "sideband_ratio")


# ---------------------------------------------------------------------- schemas

def _array(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": ["number", "null"]}, "description": description}


def _number(description: str) -> dict[str, Any]:
    return {"type": ["number", "null"], "description": description}


def _text(description: str) -> dict[str, Any]:
    return {"type": "string", "description": description}


def _schema(title: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": properties}


WAVEFORM_SCHEMA = _schema("gear_dynamics_ros.view.Waveform", {
    "signal": _text("column name"), "topic": _text("ROS topic it comes from"), "unit": _text("unit of value"),
    "sample_rate_hz": _number("samples per second"), "time": _array("simulated time of each sample, s"),
    "value": _array("the signal's samples"),
})
SPECTRUM_SCHEMA = _schema("gear_dynamics_ros.view.Spectrum", {
    "channel": _text("spectrum column"), "bin_hz": _number("bin width, Hz"),
    "frequency_hz": _array("bin frequencies, Hz"), "power": _array("one-sided PSD, 1/Hz of the channel's unit^2"),
    "power_db": _array("10 log10(power)"), "peak_hz": _number("frequency of the strongest bin above 0 Hz"),
})
POINCARE_SCHEMA = _schema("gear_dynamics_ros.view.Poincare", {
    "channel": _text("mesh coordinate"), "generation": {"type": "integer", "description": "resets so far"},
    "reset_reason": _text("why the scatter last started afresh"), "events": {
        "type": "integer", "description": "events since the reset"},
    "count": {"type": "integer", "description": "points in this message"},
    "x": _array("xbar at each event (dimensionless)"), "dxdtau": _array("dxbar/dtau at each event (dimensionless)"),
})
MOTION_SCHEMA = _schema("gear_dynamics_ros.view.Motion", {
    "label": _text("period-n, quasi-periodic, chaotic or settling"),
    "class_code": {"type": "integer", "description": "period-n: n; settling 0; quasi-periodic -1; chaotic -2"},
    "period": _number("n of period-n"), "zero_one_k": _number("0-1 test K"),
    "distinct_points": _number("distinct Poincare points"), "window": _number("events classified"),
    "window_needed": _number("events a verdict needs"), "channel": _text("classified channel"),
})
INDICATORS_SCHEMA = _schema("gear_dynamics_ros.view.Indicators", {
    "simulated_time_s": _number("simulated time at the report, s"),
    "real_time_factor": _number("simulated s per wall s since the previous report"),
    **{k: _number(f"stage-1 accelerometer {k.replace('_', ' ')} over the last second") for k in INDICATOR_KEYS},
})
OPERATING_POINT_SCHEMA = _schema("gear_dynamics_ros.view.OperatingPoint", {
    "source": _text("what the values were last taken from"),
    **{k: (_text(k) if k == "fault_gear" else _number(k)) for k in OPERATING_KEYS},
})


def schemas(signals: Sequence[str]) -> dict[str, dict[str, Any]]:
    """topic -> JSON schema of every channel of a view of these waveform signals."""
    out = {WAVEFORM + s: WAVEFORM_SCHEMA for s in signals}
    out.update({SPECTRUM: SPECTRUM_SCHEMA, POINCARE: POINCARE_SCHEMA, MOTION: MOTION_SCHEMA,
                INDICATORS: INDICATORS_SCHEMA, OPERATING_POINT: OPERATING_POINT_SCHEMA})
    return out


# ---------------------------------------------------------------------- decimation

class RateGate:
    """Opens at most ``rate`` times per second of wall clock (``due(now)``, now from time.monotonic)."""

    def __init__(self, rate: float) -> None:
        self.period = 1.0 / rate
        self._next = -math.inf

    def due(self, now: float) -> bool:
        if now < self._next:
            return False
        # from the previous deadline while on time, so that late arrivals do not lower the mean rate; after a
        # pause from now, so that no burst follows it
        self._next = self._next + self.period if now - self._next < self.period else now + self.period
        return True


class Tail:
    """The newest ``limit`` rows of a growing table (chunks kept as they came; joined when read)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._chunks: list[np.ndarray] = []
        self._rows = 0
        self.added = 0  # rows added since the last clear

    def clear(self) -> None:
        self._chunks, self._rows, self.added = [], 0, 0

    def add(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        self._chunks.append(np.array(rows, dtype=np.float64))  # a copy: rows may view a message's buffer
        self._rows += len(rows)
        self.added += len(rows)
        while self._rows - len(self._chunks[0]) >= self.limit:
            self._rows -= len(self._chunks.pop(0))

    def rows(self) -> np.ndarray:
        if not self._chunks:
            return np.zeros((0, 0))
        return np.concatenate(self._chunks)[-self.limit:]

    def __len__(self) -> int:
        return min(self._rows, self.limit)


class SampleWindow(Tail):
    """The newest samples of one signal, contiguous at the sample rate: a gap in time starts it afresh."""

    def __init__(self, limit: int, sample_rate: float) -> None:
        super().__init__(limit)
        self.sample_rate = sample_rate
        self._last_t: float | None = None
        self.gaps = 0

    def add_samples(self, t: np.ndarray, value: np.ndarray) -> None:
        if not len(t):
            return
        if self._last_t is not None and abs(t[0] - self._last_t - 1.0 / self.sample_rate) > 0.5 / self.sample_rate:
            self.clear()
            self.gaps += 1
        self._last_t = float(t[-1])
        self.add(np.column_stack((t, value)))


class PoincareScatter(Tail):
    """The Poincare points (x, dx/dtau) of one channel since the last reset; the newest ``limit`` kept."""

    def __init__(self, limit: int) -> None:
        super().__init__(limit)
        self.generation = 0
        self.reason = "start"

    def reset(self, reason: str) -> None:
        self.clear()
        self.generation += 1
        self.reason = reason


# ---------------------------------------------------------------------- messages

def finite_list(values: Iterable[float]) -> list[float | None]:
    """A list of floats for JSON, each non-finite value as None (null)."""
    a = np.asarray(values, dtype=np.float64)
    out = a.tolist()
    if not np.isfinite(a).all():
        out = [v if math.isfinite(v) else None for v in out]
    return out


def _finite(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def waveform_message(signal: str, topic: str, unit: str, sample_rate: float, rows: np.ndarray) -> dict[str, Any]:
    """rows: (n, 2) of time (s) and value, as SampleWindow.rows() gives them."""
    return {"signal": signal, "topic": topic, "unit": unit, "sample_rate_hz": sample_rate,
            "time": finite_list(rows[:, 0]), "value": finite_list(rows[:, 1])}


def spectrum_message(channel: str, columns: Sequence[str], table: np.ndarray) -> dict[str, Any] | None:
    """One column of analysis_node's spectrum (its column names and (bins, columns) table); None if absent."""
    if channel not in columns[1:]:
        return None
    f, psd = table[:, 0], table[:, list(columns).index(channel)]
    with np.errstate(divide="ignore", invalid="ignore"):
        db = np.round(10.0 * np.log10(psd), 3)  # display precision; power keeps the exact values
    peak = float(f[1 + int(np.argmax(psd[1:]))]) if len(f) > 1 else None
    return {"channel": channel, "bin_hz": _finite(f[1] - f[0]) if len(f) > 1 else None,
            "frequency_hz": finite_list(f), "power": finite_list(psd), "power_db": finite_list(db), "peak_hz": peak}


def poincare_message(channel: str, scatter: PoincareScatter) -> dict[str, Any]:
    rows = scatter.rows()
    x, dx = (rows[:, 0], rows[:, 1]) if len(rows) else ((), ())
    return {"channel": channel, "generation": scatter.generation, "reset_reason": scatter.reason,
            "events": scatter.added, "count": len(rows), "x": finite_list(x), "dxdtau": finite_list(dx)}


def class_code(label: str, period: Any) -> int:
    """The motion class as a number for a plot: period-n -> n, else CLASS_CODES (unknown labels: -3)."""
    if label.startswith("period-"):
        try:
            return int(period if period is not None else label.split("-", 1)[1])
        except ValueError:
            return -3
    return CLASS_CODES.get(label, -3)


def motion_message(doc: Mapping[str, Any]) -> dict[str, Any]:
    """analysis_node's ``motion`` JSON as plot-ready fields."""
    label = str(doc.get("label", ""))
    out: dict[str, Any] = {"label": label, "class_code": class_code(label, doc.get("period")),
                           "channel": str(doc.get("channel", ""))}
    for key in ("period", "zero_one_k", "distinct_points", "window", "window_needed"):
        out[key] = _finite(doc.get(key))
    return out


def indicators_message(simulation: Mapping[str, str], condition: Mapping[str, str] | None) -> dict[str, Any]:
    """The values of sim_node's "simulation" and "condition" statuses (key -> text) as numbers."""
    out = {"simulated_time_s": _finite(simulation.get("simulated_time_s")),
           "real_time_factor": _finite(simulation.get("real_time_factor"))}
    out.update({k: _finite((condition or {}).get(k)) for k in INDICATOR_KEYS})
    return out


def operating_point(parameters: Mapping[str, Any], simulation: Mapping[str, str] | None,
                    condition: Mapping[str, str] | None) -> dict[str, Any]:
    """The operating point in force: the description's parameters, overridden by the newest /diagnostics values
    (which follow a speed ramp as it goes)."""
    values: dict[str, Any] = {
        "input_speed_rad_s": parameters.get("input_speed"), "omega_m": parameters.get("omega_m"),
        "xi": parameters.get("xi"), "backlash": parameters.get("backlash"),
        "torque_in_N_m": parameters.get("torque_in"),
        **{k: parameters.get(k) for k in OPERATING_KEYS if k.startswith(("fault_", "wear_"))},
    }
    sources = ["description"] if parameters else []
    for status, name in ((simulation, "simulation"), (condition, "condition")):
        if status:
            values.update({k: status[k] for k in OPERATING_KEYS if k in status})
            sources.append(f"sim_node: {name}")
    out: dict[str, Any] = {"source": ", ".join(sources) or "none yet"}
    for key in OPERATING_KEYS:
        value = values.get(key)
        out[key] = (str(value) if value is not None else "") if key == "fault_gear" else _finite(value)
    return out


# ---------------------------------------------------------------------- signals of the stream

def signal_sources(description: Mapping[str, Any]) -> dict[str, tuple[str, int, str]]:
    """signal name -> (ROS topic, column, unit) of every column a stream description offers (time excluded)."""
    out: dict[str, tuple[str, int, str]] = {}
    units = description.get("units", {})
    # a description without "streams" (an older sim_node) published every topic
    published = "mesh_displacement" in description.get("streams", ["mesh_displacement"])
    for i, name in enumerate(description.get("columns", []) if published else []):
        if i:
            out[name] = ("mesh_displacement", i, str(units.get(name, "")))
    for topic, info in (description.get("sensor_topics") or {}).items():
        for i, name in enumerate(info.get("columns", [])):
            if i and name not in out:
                out[name] = (topic, i, column_unit(str(info.get("unit", "")), name))
    return out


def column_unit(text: str, column: str) -> str:
    """The unit of a column from a sensor topic's unit text ("a_stage*: housing acceleration, m/s^2; ...")."""
    for part in text.split("; "):
        pattern, _, rest = part.partition(": ")
        if fnmatch(column, pattern):
            return rest.rsplit(", ", 1)[-1]
    return ""


def unknown_signal_message(signal: str, sources: Mapping[str, tuple[str, int, str]]) -> str:
    """The one line for a configured signal that the stream does not carry."""
    by_topic: dict[str, list[str]] = {}
    for name, (topic, _, _) in sources.items():
        by_topic.setdefault(topic, []).append(name)
    offered = "; ".join(f"{topic}: {', '.join(names)}" for topic, names in by_topic.items())
    return f"signals: {signal!r} is not a column of the stream; allowed: {offered}"


# ---------------------------------------------------------------------- the server side

class ChannelMeter:
    """Messages and points sent per channel, for the rates on /diagnostics."""

    def __init__(self, topics: Iterable[str]) -> None:
        self.messages = dict.fromkeys(topics, 0)
        self.points = dict.fromkeys(self.messages, 0)
        self._mark = (time.monotonic(), dict(self.messages), dict(self.points))

    def count(self, topic: str, points: int) -> None:
        self.messages[topic] += 1
        self.points[topic] += points

    def rates(self) -> dict[str, tuple[float, float]]:
        """topic -> (messages/s, points/s) since the previous call."""
        now = time.monotonic()
        then, messages, points = self._mark
        wall = max(now - then, 1e-9)
        self._mark = (now, dict(self.messages), dict(self.points))
        return {t: ((self.messages[t] - messages[t]) / wall, (self.points[t] - points[t]) / wall)
                for t in self.messages}


def encode(doc: Mapping[str, Any]) -> bytes:
    """A message as the JSON bytes a channel sends (NaN refused: the builders give null)."""
    return json.dumps(doc, allow_nan=False, separators=(",", ":")).encode()


class ViewServer:
    """The Foxglove WebSocket server (foxglove-sdk, subprotocol foxglove.sdk.v1) and the view's channels, in a
    foxglove context of their own. ParameterError (one line) when it cannot listen on host:port."""

    def __init__(self, host: str, port: int, signals: Sequence[str], name: str = "gear_dynamics_ros view") -> None:
        import foxglove

        from ..model.parameters import ParameterError

        self._context = foxglove.Context()
        self.schemas = schemas(signals)
        self._channels = {
            topic: foxglove.Channel(topic, message_encoding="json", context=self._context, schema=foxglove.Schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()))
            for topic, schema in self.schemas.items()}
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context)
        except RuntimeError as err:
            reason = str(err).split("Failed to bind port: ", 1)[-1]
            raise ParameterError(f"host = {host!r}, port = {port!r}: cannot listen there: {reason}; allowed: a free "
                                 "port (0: any free port) on an address of this machine") from None
        self.port = int(self._server.port)
        self.url = f"ws://{f'[{host}]' if ':' in host else host}:{self.port}"
        self.meter = ChannelMeter(self.schemas)

    def wanted(self, topic: str) -> bool:
        """Whether a client subscribes to the channel (nothing is built or encoded for one nobody watches)."""
        return self._channels[topic].has_sinks()

    def send(self, topic: str, doc: Mapping[str, Any], points: int) -> None:
        self._channels[topic].log(encode(doc))
        self.meter.count(topic, points)

    def close(self) -> None:
        self._server.stop()
