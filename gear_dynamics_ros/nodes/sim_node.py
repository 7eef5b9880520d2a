"""sim_node: the gear train as a live virtual vibration sensor.

Wires ROS parameters, topics and timers around :class:`MeshStepper`; all
numerics are the stepper's, all message layouts are :mod:`.messages`'.

Parameters: every key of the model schema (defaults: the ``paper`` preset),
plus ``input_speed`` (rad/s of sun 1, the same value as ``omega_m``),
``realtime``, ``batch_rate``, ``speed_ramp_limit`` and ``max_backlog``.
At runtime ``xi``, ``omega_m`` / ``input_speed``, ``backlash``, ``torque_in``, the fault and wear keys,
``tolerance``, ``speed_ramp_limit`` and ``max_backlog`` can change; the rest is read-only.

Topics: subscribes ``speed`` and ``damping`` (std_msgs/Float64); publishes (those of
``streams``, by default all) ``mesh_displacement``, ``poincare``, the sensor tables
(std_msgs/Float64MultiArray),
``mesh_displacement/description`` (std_msgs/String, latched JSON),
``/diagnostics`` and, with ``realtime: false``, ``/clock``. The layouts are
documented in :mod:`.messages`.

Real time: each batch integrates the samples due since the first batch
(wall-clock elapsed * sample_rate), at most MAX_BATCH_FACTOR nominal batches at
once. A backlog beyond ``max_backlog`` seconds is dropped: the schedule skips
ahead (counted, logged, WARN on /diagnostics) while the published simulated
time stays contiguous; it then lags the wall clock by the dropped time.

/diagnostics (about 1 Hz, one status "sim_node: simulation"): level OK, or WARN
for a refused input or a skip, ERROR for a divergence since the last report; keys
real_time_factor (simulated s per wall s since the last report), compute_share
(wall-time fraction spent integrating and publishing), process_cpu_share,
samples_behind, batches, late_batches (batches more than one batch period behind),
skips, dropped_samples, xi, omega_m, input_speed_rad_s (and its ramp target),
backlash, torque_in_N_m, integrator_step_tau/_s, steps_per_sample, tolerance,
error_estimate (the stepper's measured estimate of its error, solver/accuracy.py;
WARN where it exceeds the tolerance), error_probe_ms, simulated_time_s,
refused_inputs, last_refused_input, restarts, last_divergence.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("sim_node")

import dataclasses
import gc
import math
import sys
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, String

from ..model.node_parameters import NODE_PARAMETERS, SIM_NODE_PARAMETERS, STREAMS
from ..model.parameters import (
    PARAMETER_SPECS,
    SPECS_BY_NAME,
    GearTrainParameters,
    ParameterError,
    ParameterSpec,
    default_preset_path,
    input_speed_refusal,
    read_parameter_file,
    validate,
)
from ..sensor.accelerometer import AccelerometerSpec
from ..sensor.chain import SensorChain
from ..solver.accuracy import probe_samples
from ..solver.stepper import MeshStepper, SampleBlock
from ..solver.warmup import prepare_kernels
from . import messages
from .diagnostics import CpuShare, diagnostic_array, make_status, namespaced_name
from .parameter_gate import CommandLineParameters, ParameterGate, spec_descriptor
from .realtime import RealtimeSchedule, batch_size
from .spin import QUIET_PUBLISHER, run_until_signal

NODE_NAME = "sim_node"
#: at shutdown, the longest wait for subscribers to acknowledge the data already published (s)
CLOSE_ACK_S = 2.0
#: model parameters that may change while the simulation runs
RUNTIME_MODEL = ("xi", "omega_m", "backlash", "torque_in", "fault_gear", "fault_stage", "fault_planet",
                 "fault_tooth", "fault_severity", "fault_error", "wear_stage", "wear_level", "tolerance")
#: runtime changes that need a new stepper (it continues from the old one's state)
REBUILD_MODEL = ("torque_in", "fault_gear", "fault_stage", "fault_planet", "fault_tooth", "fault_error", "wear_stage")
#: a realtime batch never integrates more than this many nominal batches (the rest waits or is dropped)
MAX_BATCH_FACTOR = 4
DIAGNOSTICS_PERIOD_S = 1.0


@dataclasses.dataclass
class BatchOutputs:
    """One batch, ready to publish: the block, how many samples are finite, the serialized messages by topic."""

    block: SampleBlock
    keep: int
    data: dict[str, bytes] = dataclasses.field(default_factory=dict)
    t_last: float | None = None  # simulated time of the last kept sample, s


def _stamp(seconds: float) -> Time:
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=min(round((seconds - sec) * 1e9), 999_999_999))


def _model_specs() -> list[ParameterSpec]:
    """The model's specs as sim_node declares them (those of RUNTIME_MODEL may change while it runs)."""
    return [dataclasses.replace(s, runtime=s.name in RUNTIME_MODEL) for s in PARAMETER_SPECS]


class SimNode(Node):
    """Streams the simulated mesh displacements at the wall clock's pace (or as fast as possible)."""

    #: set by a fleet's gearbox nodes: the fleet drives the batches, /clock and the diagnostics
    _fleet_member = False

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        self._gate = ParameterGate(NODE_NAME, [*_model_specs(), *SIM_NODE_PARAMETERS], command_line,
                                   node_kwargs.get("namespace", ""), extra_floats=["input_speed"])
        self._gate.log_note = "; the simulation continues unchanged"
        self._gate.read_only_note = " (it fixes the model's matrices, the stream layout or the scheduling)"
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        # every kernel loaded (or compiled, said at once) before the clock starts: the first batch drops nothing
        prepare_kernels(self.get_logger().warn, self.get_logger().info)
        preset = read_parameter_file(default_preset_path("paper"))
        values = self._gate.declare(self, defaults={s.name: preset[s.name] for s in PARAMETER_SPECS})
        self._params: GearTrainParameters = validate({s.name: values[s.name] for s in PARAMETER_SPECS})
        self._node = {s.name: values[s.name] for s in SIM_NODE_PARAMETERS}
        self._stepper = MeshStepper(self._params)
        self._declare_input_speed()
        self._gate.refuse_unknown(self)
        self._rate = self._stepper.sample_rate
        self._realtime = bool(self._node["realtime"])
        self._nominal = max(1, round(self._rate / self._node["batch_rate"]))
        self._schedule = RealtimeSchedule(self._rate, self._nominal, self._node["max_backlog"], MAX_BATCH_FACTOR)
        self._run_transient()
        self._init_counters()
        self._make_publishers()
        self._sensor = self._make_sensor()
        self.create_subscription(Float64, "speed", self._on_speed, 10)
        self.create_subscription(Float64, "damping", self._on_damping, 10)
        self._gate.attach(self, self._check, self._apply, self._after_set,
                          on_refuse=lambda text: self._event("refused", DiagnosticStatus.WARN, "refused " + text))
        if not self._fleet_member:
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(1.0 / self._node["batch_rate"] if self._realtime else 0.0, self._on_batch, clock=steady)
            self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self._publish_description()
        # a full collection now, not in the first batches (after a first compile it took about a second),
        # and what exists now is left out of later ones
        gc.collect()
        gc.freeze()
        st = self._stepper
        # a fleet says it once for all of its gearboxes
        (self.get_logger().debug if self._fleet_member else self.get_logger().info)(
            f"simulating at {self._rate:g} samples/s, {self._nominal} per batch, "
            f"{'real time' if self._realtime else 'as fast as possible (publishing /clock)'}; "
            f"xi = {st.xi:g}, omega_m = {st.omega_m:g} (input speed {st.input_speed:.6g} rad/s), "
            f"backlash = {st.backlash:g}")

    # ------------------------------------------------------------------ start-up

    def _declare_input_speed(self) -> None:
        """input_speed: omega_m in rad/s of sun 1, with the range the train gives; a file's value wins."""
        train = self._stepper.train
        omega = SPECS_BY_NAME["omega_m"]
        low, high = train.input_speed(omega.low), train.input_speed(omega.high)
        spec = ParameterSpec("input_speed", "float", "rad/s",
                             "angular speed of sun 1; the same value as omega_m (set either)", low=low, high=high,
                             runtime=True, allowed_text=f"a finite speed in [{low:.6g}, {high:.6g}] rad/s")
        derived = train.input_speed(self._params.omega_m)
        speed = self.declare_parameter("input_speed", derived, spec_descriptor(spec)).value
        if not math.isclose(speed, derived, rel_tol=1e-9):  # the parameter file gave input_speed: it wins
            reason = self._check_speed(speed)
            if reason:
                raise ParameterError(reason)
            self._params = self._params.replace(omega_m=train.omega_from_input_speed(speed))
            self._stepper.omega_m = self._params.omega_m
            self.set_parameters([Parameter("omega_m", Parameter.Type.DOUBLE, self._params.omega_m)])
        self._speed_target = self._stepper.input_speed

    def _run_transient(self) -> None:
        """The transient (MODEL.md): integrated, not published; the step chosen for the error the stream's first
        samples carry, built up over the transient (later changes probe 20 mesh periods from where they happen)."""
        st = self._stepper
        samples = math.ceil(self._params.transient_periods * st.mesh_period / st.dtau_sample - 1e-9)
        st.tune(samples + probe_samples(st))
        transient = st.advance(samples)
        if transient.diverged:
            self.get_logger().error("the state diverged during the transient; restarting from the initial state")
            self._stepper.restart()

    def _init_counters(self) -> None:
        self._batches = 0
        self._restarts = 0
        self._last_divergence = "none"
        self._events: dict[str, tuple[bytes, str, int]] = {}  # kind -> (level, last text, count) since last report
        self._busy_s = 0.0  # wall seconds spent integrating and publishing (time.perf_counter)
        self._last_warn = -math.inf
        self._cpu = CpuShare()
        self._diag_wall, self._diag_busy = time.monotonic(), 0.0
        self._diag_index = int(self._stepper.sample_index[0])

    def _make_publishers(self) -> None:
        quiet = {"event_callbacks": QUIET_PUBLISHER}
        self._data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._streams = frozenset(self._node["streams"])
        sensor = set(messages.SENSOR_UNITS) if self._node["sensor_outputs"] else set()
        #: data topic -> publisher, of the streams this node publishes
        self._pubs = {name: self.create_publisher(Float64MultiArray, name, self._data_qos, **quiet)
                      for name in STREAMS if name in self._streams and (name in sensor or name not in
                                                                         messages.SENSOR_UNITS)}
        self._description_pub = self.create_publisher(String, "mesh_displacement/description", latched, **quiet)
        # a fleet's gearboxes report in the fleet node's /diagnostics and on its /clock
        self._diag_pub = None if self._fleet_member else self.create_publisher(DiagnosticArray, "/diagnostics", 10,
                                                                                **quiet)
        self._clock_pub = None if self._realtime or self._fleet_member else self.create_publisher(ClockMsg, "/clock",
                                                                                                  10, **quiet)

    def _make_sensor(self) -> SensorChain | None:
        """The virtual sensor chain (``sensor_outputs``), else None."""
        if not self._node["sensor_outputs"]:
            return None
        n = self._node
        spec = AccelerometerSpec(
            angle=n["accelerometer_angle"], path_width=n["accelerometer_path_width"],
            resonance_hz=n["accelerometer_resonance_hz"], resonance_damping=n["accelerometer_damping"],
            modal_mass=n["accelerometer_modal_mass"], antialias_hz=n["accelerometer_antialias_hz"],
            snr_db=n["accelerometer_snr_db"], seed=n["accelerometer_seed"])
        try:
            return SensorChain(self._stepper, spec)
        except ValueError as err:
            raise ParameterError(str(err)) from None

    # ------------------------------------------------------------------ batches

    def _on_batch(self) -> None:
        start = time.perf_counter()
        st = self._stepper
        n = batch_size(self._schedule, self._realtime, int(st.sample_index[0]), self._report_skip)
        if n <= 0:
            return
        self._apply_ramp(n)
        self.publish_batch(self.batch_outputs(st.advance(n)))
        self._busy_s += time.perf_counter() - start

    def batch_outputs(self, block: SampleBlock) -> BatchOutputs:
        """What a batch publishes, serialized: the samples up to the first non-finite one, the Poincare events
        within them, the sensor tables. Touches no ROS entity (a fleet runs it in worker threads)."""
        st = self._stepper
        ok_x = np.isfinite(block.x).all(axis=1) & np.isfinite(block.xdot).all(axis=1)
        keep = len(block) if ok_x.all() else int(np.argmin(ok_x))
        out = BatchOutputs(block, keep)
        if not keep:
            return out
        t = st.seconds(block.tau[:keep])
        out.t_last = float(t[-1])
        if "mesh_displacement" in self._streams:
            out.data["mesh_displacement"] = messages.serialize_samples(t, block.x[:keep], block.xdot[:keep])
        ev = np.isfinite(block.poincare_x).all(axis=1) & (block.poincare_tau <= block.tau[keep - 1])
        if "poincare" in self._streams and ev.any():
            out.data["poincare"] = messages.serialize_poincare(
                st.seconds(block.poincare_tau[ev]), block.poincare_tau[ev], block.poincare_x[ev],
                block.poincare_xdot[ev])
        if self._sensor is not None:
            self._sensor_outputs(block if keep == len(block) else block.head(keep), out.data)
        return out

    def publish_batch(self, out: BatchOutputs) -> None:
        """Publish a batch's outputs; a divergence restarts the stepper from the initial state."""
        for name, data in out.data.items():
            self._pubs[name].publish(data)
        if self._clock_pub is not None and out.t_last is not None:
            self._clock_pub.publish(ClockMsg(clock=_stamp(out.t_last)))
        self._batches += 1
        block, keep, st = out.block, out.keep, self._stepper
        if block.diverged or keep < len(block):
            tau = float(block.tau[-1]) if len(block) else float(st.tau[0])
            self._last_divergence = (
                f"t = {st.seconds(tau):.6f} s: {'|x| or |dx| beyond limit' if block.diverged else 'non-finite data'}"
                f" at xi = {st.xi:g}, omega_m = {st.omega_m:g}, backlash = {st.backlash:g}; "
                f"{len(block) - keep} samples discarded; restarted from the initial state"
            )
            self.get_logger().error(f"simulation diverged at {self._last_divergence}")
            self._event("divergence", DiagnosticStatus.ERROR, "diverged at " + self._last_divergence)
            st.restart()
            self._restarts += 1

    def _report_skip(self, dropped: int) -> None:
        sch = self._schedule
        text = (f"cannot keep up: {(dropped + self._nominal) / self._rate:.3f} s behind the wall clock "
                f"(max_backlog {sch.max_backlog_s:g} s); skipping ahead, dropped {dropped} samples "
                f"({sch.dropped_samples} in all)")
        self._event("backlog", DiagnosticStatus.WARN, text)
        now = time.monotonic()
        if now - self._last_warn > 1.0:
            self.get_logger().warn(text)
            self._last_warn = now

    def _sensor_outputs(self, block: SampleBlock, data: dict[str, bytes]) -> None:
        """The physical outputs of the block (same sample times as the stream), serialized into data."""
        out = self._sensor.process(block)
        if "mesh_physical" in self._streams:  # t, forces, displacements
            data["mesh_physical"] = messages.serialize_table(out.physical_rows)
        # the tachometer angle travels with the accelerometers, as a DAQ records a tacho channel
        if "accelerometer" in self._streams:
            data["accelerometer"] = messages.serialize_table(out.accelerometer_rows)
        if "tachometer/pulses" in self._streams and len(out.pulses):
            data["tachometer/pulses"] = messages.serialize_table(np.column_stack((out.pulses, out.pulse_revolutions)))

    def _apply_ramp(self, n: int) -> None:
        """Move the speed towards the target, by at most speed_ramp_limit * (n / sample_rate)."""
        st = self._stepper
        if st.omega_m == self._params.omega_m:
            return
        current, target = st.input_speed, self._speed_target
        step = self._node["speed_ramp_limit"] * n / self._rate
        if step == 0.0 or abs(target - current) <= step:
            st.omega_m = self._params.omega_m  # exactly the target
        else:
            st.input_speed = current + math.copysign(step, target - current)

    # ------------------------------------------------------------------ inputs

    def _check_speed(self, value: Any) -> str | None:
        return input_speed_refusal(value, self._stepper.train.input_speed(1.0))

    def _refuse(self, source: str, reason: str) -> None:
        self._gate.refuse(source, reason)

    def _event(self, kind: str, level: bytes, text: str) -> None:
        """Something the next diagnostics message must report (its level and last text)."""
        count = self._events[kind][2] + 1 if kind in self._events else 1
        self._events[kind] = (level, text, count)

    def _on_speed(self, msg: Float64) -> None:
        reason = self._check_speed(msg.data)
        if reason:
            self._refuse("topic 'speed'", reason)
            return
        self._set_from_topic("speed", Parameter("input_speed", Parameter.Type.DOUBLE, float(msg.data)))

    def _on_damping(self, msg: Float64) -> None:
        try:
            self._params.replace(xi=msg.data)
        except ParameterError as err:
            self._refuse("topic 'damping'", str(err))
            return
        self._set_from_topic("damping", Parameter("xi", Parameter.Type.DOUBLE, float(msg.data)))

    def _set_from_topic(self, topic: str, param: Parameter) -> None:
        result = self.set_parameters([param])[0]
        if not result.successful:
            self._refuse(f"topic {topic!r}", result.reason)

    # ------------------------------------------------------------------ parameters

    def _changes(self, params: list[Parameter]) -> tuple[str | None, dict[str, Any], dict[str, Any]]:
        """(reason for refusal or None, model changes, node-parameter changes), without side effects; the gate
        has checked names, types, ranges and read-only already."""
        model: dict[str, Any] = {}
        node: dict[str, Any] = {}
        speed = None
        for p in params:
            if p.name == "input_speed":
                reason = self._check_speed(p.value)
                if reason:
                    return reason, {}, {}
                speed = float(p.value)
            elif p.name in RUNTIME_MODEL:
                model[p.name] = p.value
            elif p.name in NODE_PARAMETERS:
                node[p.name] = p.value
        if speed is not None:
            omega = self._stepper.train.omega_from_input_speed(speed)
            if "omega_m" in model and not math.isclose(omega, model["omega_m"], rel_tol=1e-9):
                reason = (f"input_speed = {speed!r} rad/s gives omega_m = {omega:.9g}, but omega_m = "
                          f"{model['omega_m']!r} was also given; allowed: one of them, or values that agree")
                return reason, {}, {}
            model["omega_m"] = omega
        if model:
            try:
                self._params.replace(**model)
            except ParameterError as err:
                return str(err), {}, {}
        return None, model, node

    def _check(self, params: list[Parameter]) -> str | None:
        return self._changes(params)[0]

    def _apply(self, params: list[Parameter]) -> None:
        _, model, node = self._changes(params)
        self._node.update(node)
        self._schedule.max_backlog_s = self._node["max_backlog"]
        if not model:
            return
        st = self._stepper
        new = self._params.replace(**model)
        if any(k in model and getattr(new, k) != getattr(self._params, k) for k in REBUILD_MODEL):
            self._rebuild(new)
        if "fault_severity" in model:
            self._stepper.fault_severity = new.fault_severity
        if "wear_level" in model:
            self._stepper.wear_level = new.wear_level
        if "tolerance" in model:
            self._stepper.tolerance = new.tolerance
        if "xi" in model:
            self._stepper.xi = new.xi
        if "backlash" in model:
            self._stepper.backlash = new.backlash
        if "omega_m" in model:
            self._speed_target = st.train.input_speed(new.omega_m)
            if self._node["speed_ramp_limit"] == 0.0:
                self._stepper.omega_m = new.omega_m
        self._params = new

    def _rebuild(self, params: GearTrainParameters) -> None:
        """A new load needs a new stepper; it continues from the old one's state."""
        old = self._stepper
        new = MeshStepper(params.replace(xi=old.xi, omega_m=old.omega_m, backlash=old.backlash))
        new.set_state(old.get_state())
        self._stepper = new
        if self._sensor is not None:
            self._sensor.stepper = new  # same train, same scales; filters and noise carry on
        self.get_logger().info(f"torque_in = {params.torque_in:g} N m, fault {params.fault_gear} "
                               f"(severity {params.fault_severity:g}): stepper rebuilt, state kept")

    def _after_set(self, params: list[Parameter]) -> None:
        """Keep omega_m and input_speed, two views of one value, in step; describe the new operating point."""
        names = {p.name for p in params}
        sync = None
        if "omega_m" in names and "input_speed" not in names:
            sync = Parameter("input_speed", Parameter.Type.DOUBLE, self._stepper.train.input_speed(self._params.omega_m))
        elif "input_speed" in names and "omega_m" not in names:
            sync = Parameter("omega_m", Parameter.Type.DOUBLE, self._params.omega_m)
        if sync is not None:
            with self._gate.syncing():
                self.set_parameters([sync])
        if names & (set(RUNTIME_MODEL) | {"input_speed"}):
            self._publish_description()

    # ------------------------------------------------------------------ status

    def _resolved(self) -> dict[str, Any]:
        out = self._params.as_dict()
        out["input_speed"] = self._stepper.train.input_speed(self._params.omega_m)
        out.update(self._node)
        return out

    def _publish_description(self) -> None:
        st = self._stepper
        doc = messages.stream_description(
            st.train.channels, st.sample_rate, st.train.w_d, st.train.nominal_clearance, self._resolved()
        )
        # the data topics published (parameter streams), so a consumer knows which of the columns below come
        doc["streams"] = [name for name in STREAMS if name in self._pubs]
        if self._sensor is not None:
            doc["sensor_topics"] = {
                name: {"columns": cols, "unit": messages.SENSOR_UNITS[name]}
                for name, cols in messages.sensor_columns(st.train.channels, st.params.num_stages).items()
                if name in self._pubs
            }
        self._description_pub.publish(messages.pack_description(doc))

    def _publish_diagnostics(self) -> None:
        self._diag_pub.publish(diagnostic_array(self, self.statuses()))

    def statuses(self) -> list[DiagnosticStatus]:
        """The node's /diagnostics statuses since the last report (simulation, and condition where known)."""
        events, self._events = self._events, {}
        condition = self._condition_status()
        return [self._simulation_status(events)] + ([condition] if condition is not None else [])

    @property
    def status_name(self) -> str:
        """The node's name in its /diagnostics statuses: 'sim_node', or 'gearbox_01/sim_node' in a namespace."""
        return namespaced_name(self.get_namespace(), self.get_name())

    def _simulation_status(self, events: dict[str, tuple[bytes, str, int]]) -> DiagnosticStatus:
        """The 'sim_node: simulation' status since the last report: its rates, counters and operating point."""
        st, sch = self._stepper, self._schedule
        now = time.monotonic()
        index = int(st.sample_index[0])
        wall = max(now - self._diag_wall, 1e-9)
        rtf = (index - self._diag_index) / self._rate / wall
        busy = (self._busy_s - self._diag_busy) / wall
        self._diag_wall, self._diag_busy, self._diag_index = now, self._busy_s, index
        behind = sch.behind(now, index) if self._realtime else None
        if not st.error_estimate <= st.tolerance:  # nan too: the probe diverged
            text = f"estimated error {st.error_estimate:.3g} above tolerance {st.tolerance:g} at {st.sub_steps} steps"
            events = {**events, "accuracy": (DiagnosticStatus.WARN, text + " per sample", 1)}
        level = max([lvl for lvl, _, _ in events.values()], default=DiagnosticStatus.OK)
        message = ("; ".join(text + (f" ({n} times)" if n > 1 else "") for _, text, n in events.values())
                   if events else f"running, real-time factor {rtf:.2f}")
        probe_ms = f"{st.accuracy.wall_s * 1e3:.3f}" if st.accuracy is not None else "n/a (step kept from a state)"
        values = {
            "real_time_factor": f"{rtf:.4f}", "compute_share": f"{busy:.4f}",
            "process_cpu_share": f"{self._cpu.read():.4f}", "realtime": str(self._realtime).lower(),
            "simulated_time_s": repr(float(st.seconds(index * st.dtau_sample))),
            "samples_behind": str(behind) if behind is not None else "n/a (realtime: false)",
            "batches": self._batches, "late_batches": sch.late_batches, "skips": sch.skips,
            "dropped_samples": sch.dropped_samples, "xi": repr(st.xi), "omega_m": repr(st.omega_m),
            "input_speed_rad_s": repr(st.input_speed), "input_speed_target_rad_s": repr(self._speed_target),
            "backlash": repr(st.backlash), "torque_in_N_m": repr(self._params.torque_in),
            "integrator_step_tau": repr(st.step), "integrator_step_s": repr(float(st.seconds(st.step))),
            "steps_per_sample": st.sub_steps, "tolerance": repr(st.tolerance),
            "error_estimate": repr(st.error_estimate), "error_probe_ms": probe_ms,
            "sample_rate_hz": repr(st.sample_rate), "refused_inputs": self._gate.refused,
            "last_refused_input": self._gate.last_refused, "restarts": self._restarts,
            "last_divergence": self._last_divergence,
            # sample k is due at monotonic time origin + (k - origin_sample) / rate (CLOCK_MONOTONIC is
            # machine-wide, so a consumer on this machine can measure its end-to-end latency)
            "schedule_origin_monotonic_s": repr(sch.origin_s) if sch.origin_s is not None else "n/a",
            "schedule_origin_sample": sch.origin_sample,
        }
        return make_status(self.status_name, "simulation", level, message, values)

    def _condition_status(self) -> DiagnosticStatus | None:
        """The stage-1 accelerometer's condition indicators over the last second, with the fault in force."""
        indicators = self._sensor.indicators() if self._sensor is not None else None
        if indicators is None:
            return None
        values = {k: repr(float(v)) for k, v in indicators.items()}
        values.update(fault_gear=self._params.fault_gear, fault_severity=repr(self._stepper.fault_severity),
                      wear_level=repr(self._stepper.wear_level))
        message = (f"stage-1 accelerometer over the last second: rms {indicators['rms']:.4g} m/s^2, "
                   f"kurtosis {indicators['kurtosis']:.3g}")
        return make_status(self.status_name, "condition", DiagnosticStatus.OK, message, values)

    def close(self) -> None:
        """Before the node goes (after SIGINT or SIGTERM): give the reliable subscribers up to CLOSE_ACK_S to
        acknowledge the data published, since DDS drops a writer's unacknowledged samples with the writer; a
        subscriber a few batches behind (a recorder on a loaded machine) otherwise lost the last ones."""
        deadline = time.monotonic() + CLOSE_ACK_S
        for pub in self._pubs.values():
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                break


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or an external shutdown); returns the exit status."""
    return run_until_signal(SimNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
