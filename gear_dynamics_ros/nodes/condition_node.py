"""condition_node: live condition monitoring of one gear from sim_node's accelerometer and tachometer.

    ros2 run gear_dynamics_ros condition_node --ros-args -p gear:=planet -p stage:=1

Every ``averaging_s`` seconds of the stream it does what ``gear-dynamics condition`` does
offline (analysis/condition.py): the tachometer's pulses (with their revolution count) give the
shaft angle, the stage's accelerometer is resampled in angle and averaged per gear (McFadden's
windowed TSA per planet, or the sun's, or the carrier TSA for ring and carrier), and the gear
indicators are computed on the averages, NA4 and NB4 with their variance trended over the windows
since the stream (or the gear, stage or operating point) changed.

Topics in: ``accelerometer``, ``tachometer/pulses``, ``mesh_displacement/description`` (the model's
parameters: teeth, planets, mesh phases, the sensor's angle and resonance), ``speed`` and ``damping``
(a change restarts the trend). Out: ``condition`` (std_msgs/String, one JSON object per window:
the indicators, per planet as lists, their units, the averages' counts, the window) and the
/diagnostics status "condition_node: condition". Parameters (all settable at run time): gear,
stage, averaging_s, band_low_hz and band_high_hz (the envelope band; 0: the sensor's resonance
+- 25 %). A window that cannot be analysed (too short for the gear's averages, a stream without
pulses) is reported on /diagnostics with its one-line reason; the node goes on.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("condition_node")

import json
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, String

from ..analysis import condition
from ..model.parameters import SPECS_BY_NAME, ParameterSpec, validate
from . import messages
from .diagnostics import diagnostic_array, make_status, namespaced_name
from .mcap_recording import DEFAULT_QOS, IN_DATA_QOS, LATCHED_QOS
from .parameter_gate import CommandLineParameters, ParameterGate
from .spin import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, run_until_signal

NODE_NAME = "condition_node"

CONDITION_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("gear", "str", "", "gear whose averages the indicators are computed on",
                  choices=condition.GEARS, default="planet", runtime=True),
    ParameterSpec("stage", "int", "", "stage of the gear and of its accelerometer, 1-based", low=1, high=100,
                  default=1, runtime=True),
    ParameterSpec("averaging_s", "float", "s", "span of each averaging window (one JSON message per window)",
                  low=0.05, high=600.0, default=1.0, runtime=True),
    ParameterSpec("band_low_hz", "float", "Hz", "envelope band's lower edge; 0: the sensor resonance - 25 %",
                  low=0.0, high=1e6, default=0.0, runtime=True),
    ParameterSpec("band_high_hz", "float", "Hz", "envelope band's upper edge; 0: the sensor resonance + 25 %",
                  low=0.0, high=1e6, default=0.0, runtime=True),
)

#: indicator units (all the TSA indicators are dimensionless ratios of the gear's average)
UNITS = {"rms": "m/s^2", "crest_factor": "dimensionless", "kurtosis": "dimensionless",
         **{k: "dimensionless" for k in ("fm0", "fm4", "na4", "nb4", "m6a", "m8a", "er", "slf", "ser")},
         "envelope_at_fault": "m/s^2", "fault_frequency_hz": "Hz", "mesh_frequency_hz": "Hz",
         "signal_rms": "m/s^2", "signal_kurtosis": "dimensionless", "signal_crest_factor": "dimensionless"}


class ConditionNode(Node):
    """See the module."""

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        self._gate = ParameterGate(NODE_NAME, CONDITION_SPECS, command_line, node_kwargs.get("namespace", ""))
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        self._settings: dict[str, Any] = self._gate.declare(self)
        self._gate.refuse_unknown(self)
        self._params = None  # the model's parameters, from the description
        self._description: dict[str, Any] = {}
        self._windows = 0
        self._last: dict[str, Any] | None = None
        self._problem = "waiting for mesh_displacement/description"
        self._restart("start")
        quiet = {"event_callbacks": QUIET_PUBLISHER}
        self._pub = self.create_publisher(String, "condition", DEFAULT_QOS, **quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10, **quiet)
        sub = {"event_callbacks": QUIET_SUBSCRIPTION}
        self._subs = [
            self.create_subscription(Float64MultiArray, "accelerometer", self._on_accelerometer, IN_DATA_QOS,
                                     raw=True, **sub),
            self.create_subscription(Float64MultiArray, "tachometer/pulses", self._on_pulses, IN_DATA_QOS, raw=True,
                                     **sub),
            self.create_subscription(String, "mesh_displacement/description", self._on_description, LATCHED_QOS,
                                     **sub),
            self.create_subscription(Float64, "speed", lambda m: self._restart(f"speed {m.data!r} rad/s"),
                                     DEFAULT_QOS, **sub),
            self.create_subscription(Float64, "damping", lambda m: self._restart(f"damping {m.data!r}"),
                                     DEFAULT_QOS, **sub),
        ]
        self._gate.attach(self, self._check, self._apply)
        self.create_timer(1.0, self._publish_diagnostics)

    # ------------------------------------------------------------------ inputs

    def _restart(self, reason: str) -> None:
        """Drop the buffered samples and the trend (a new stream, gear or operating point)."""
        self._t: list[np.ndarray] = []
        self._a: list[np.ndarray] = []
        self._pulses: list[np.ndarray] = []
        self._trends = None
        self._restart_reason = reason

    def _on_description(self, msg: String) -> None:
        try:
            doc = messages.decode_description(msg)
            values = {k: v for k, v in doc["parameters"].items() if k in SPECS_BY_NAME}
            self._params = validate(values)
        except (ValueError, KeyError, TypeError) as err:
            self._params, self._problem = None, f"mesh_displacement/description: {str(err).splitlines()[0]}"
            self.get_logger().error(self._problem)
            return
        self._description = {**doc["parameters"], "sample_rate_hz": doc.get("sample_rate_hz")}
        self._problem = None
        self._restart("new stream description")

    def _on_accelerometer(self, data: bytes) -> None:
        rows = np.array(messages.rows_from_cdr(data))
        self._t.append(rows[:, 0])
        self._a.append(rows[:, 1:-1])
        if self._t[-1][-1] - self._t[0][0] >= self._settings["averaging_s"]:
            self._analyse_window()

    def _on_pulses(self, data: bytes) -> None:
        rows = np.array(messages.rows_from_cdr(data))
        if rows.shape[1] >= 2:
            self._pulses.append(rows[:, :2])

    # ------------------------------------------------------------------ analysis

    def _analyse_window(self) -> None:
        t, a = np.concatenate(self._t), np.concatenate(self._a)
        pulses = np.concatenate(self._pulses) if self._pulses else np.empty((0, 2))
        self._t, self._a = [], []
        self._pulses = [pulses[-1:]] if len(pulses) else []  # the last pulse starts the next window's angle
        if self._params is None:
            return
        start = time.perf_counter()
        try:
            report = self._report(t, a, pulses)
        except (ValueError, RuntimeError) as err:
            self._problem = f"window at t = {t[-1]:.3f} s: {str(err).splitlines()[0]}"
            self.get_logger().warn(self._problem, throttle_duration_sec=10.0)
            return
        self._problem = None
        self._windows += 1
        doc = {"t_s": float(t[-1]), "window_s": float(t[-1] - t[0]), "gear": report.gear, "stage": report.stage,
               "window": self._windows, "indicators": report.indicators, "units": UNITS,
               "trend_restarted_by": self._restart_reason, "analysis_wall_s": time.perf_counter() - start}
        self._last = doc
        self._pub.publish(String(data=json.dumps(doc)))

    def _report(self, t: np.ndarray, a: np.ndarray, pulses: np.ndarray):
        s, params = self._settings, self._params
        stage = int(s["stage"])
        if stage > params.num_stages:
            raise ValueError(f"stage {stage}: allowed: 1 to {params.num_stages}")
        keep = (pulses[:, 0] >= t[0]) & (pulses[:, 0] <= t[-1]) if len(pulses) else np.zeros(0, bool)
        pulses = pulses[keep]
        if len(pulses) < 3:
            raise ValueError(f"{len(pulses)} tachometer pulses in the window; allowed: at least 3")
        record = condition.SensorRecord(t, a, pulses[:, 0], float(self._description["sample_rate_hz"]),
                                        int(pulses[0, 1]))
        band = (s["band_low_hz"], s["band_high_hz"]) if s["band_high_hz"] > s["band_low_hz"] > 0 else None
        if self._trends is None:
            self._trends = condition.new_trends(params, s["gear"], stage)
        return condition.condition_report(
            record, params, s["gear"], stage, float(self._description.get("accelerometer_angle", 0.0)), band,
            segment_s=0.0, resonance_hz=float(self._description.get("accelerometer_resonance_hz", 9000.0)),
            trends=self._trends)

    # ------------------------------------------------------------------ parameters

    def _check(self, params: list[Parameter]) -> str | None:
        values = {**self._settings, **{p.name: p.value for p in params}}
        if values["band_high_hz"] and values["band_high_hz"] <= values["band_low_hz"]:
            return (f"band_low_hz = {values['band_low_hz']:g}, band_high_hz = {values['band_high_hz']:g}: "
                    "allowed: low < high, or both 0 (the sensor's resonance +- 25 %)")
        return None

    def _apply(self, params: list[Parameter]) -> None:
        self._settings.update({p.name: p.value for p in params if p.name in self._settings})
        if {p.name for p in params} & {"gear", "stage"}:
            self._restart(f"{', '.join(p.name for p in params)} set")

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        values: dict[str, Any] = {"gear": self._settings["gear"], "stage": self._settings["stage"],
                                  "windows": self._windows, "refused_parameters": self._gate.refused}
        if self._last is not None:
            ind = self._last["indicators"]
            for key in ("fm0", "fm4", "na4", "nb4", "m6a", "m8a", "er", "slf", "ser", "envelope_at_fault"):
                values[f"{key} ({UNITS[key]})"] = json.dumps(ind[key])
            values["averages"] = json.dumps(ind["averages"])
            values["window_s"] = f"{self._last['window_s']:.3f}"
        level, message = ((DiagnosticStatus.WARN, self._problem) if self._problem
                          else (DiagnosticStatus.OK, f"{self._windows} windows analysed"))
        status = make_status(namespaced_name(self.get_namespace(), self.get_name()), "condition", level, message, values)
        self._diag_pub.publish(diagnostic_array(self, [status]))


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or an external shutdown)."""
    return run_until_signal(ConditionNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
