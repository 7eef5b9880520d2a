"""fleet_node: M virtual gearboxes in one process, each under its own namespace, on one real-time schedule.

    ros2 run gear_dynamics_ros fleet_node --ros-args --params-file config/paper.yaml -p count:=8
    ros2 run gear_dynamics_ros fleet_node --ros-args -p fleet_file:=docs/data/fleet_example.yaml

Every gearbox is a sim_node (node ``sim_node`` in namespace ``gearbox_01`` ...) with sim_node's
parameters, inputs (``/gearbox_01/speed``, ``/gearbox_01/damping``, its parameter services), data
topics, description and statuses, so analysis_node, condition_node, recorder_node and replay work
on any one of them with a namespace (``--ros-args -r __ns:=/gearbox_01``). The base of every
gearbox is the ``sim_node`` block of the ``--params-file`` (or the paper preset), then the fleet
file's overrides (:mod:`gear_dynamics_ros.fleet`). On top of sim_node's topics, each gearbox
publishes ``ground_truth`` (std_msgs/String, latched JSON, republished on every change): its fault
labels and operating point from the parameters in force.

The fleet node itself: one timer integrates the same samples of every gearbox (their kernels in
``threads`` worker threads: the compiled kernels and the sensor chain run without the interpreter
lock) and publishes them; ``speed`` and ``damping`` (std_msgs/Float64, in the fleet node's
namespace) set every gearbox at once; one /diagnostics message a second holds the fleet's status
"fleet_node: fleet" and each gearbox's "gearbox_NN/sim_node: simulation" and "...: condition".
When it cannot keep up, the one schedule skips ahead for every gearbox alike (WARN, logged): no
gearbox falls behind the others. Speed profiles and degradation laws (fleet file) are applied in
simulated time: the speed every batch, the severity (which re-measures the step) every
``update_period_s``, when the parameters and the ground truth are brought up to date too.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("fleet_node")

import json
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, String

from ..fleet import (
    FLEET_NODE_PARAMETERS,
    FLEET_WIDE,
    GEARBOX_SPECS,
    Fleet,
    GearboxSpec,
    copies,
    ground_truth,
    read_fleet_file,
)
from ..model.node_parameters import NODE_PARAMETERS
from ..model.parameters import ParameterError, is_shared_block, node_blocks
from ..solver.warmup import prepare_kernels
from .diagnostics import CpuShare, diagnostic_array, make_status
from .executor import DirectExecutor
from .parameter_gate import CommandLineParameters, ParameterGate, ros_value
from .realtime import RealtimeSchedule, batch_size
from .sim_node import CLOSE_ACK_S, DIAGNOSTICS_PERIOD_S, MAX_BATCH_FACTOR, SimNode, _stamp
from .spin import QUIET_PUBLISHER, run_until_signal

NODE_NAME = "fleet_node"
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class GearboxNode(SimNode):
    """One gearbox of a fleet: a sim_node whose batches, /clock and /diagnostics the fleet drives (the fleet
    gives it the fleet's schedule once every gearbox is made)."""

    _fleet_member = True

    def __init__(self, spec: GearboxSpec, values: dict[str, Any], **node_kwargs: Any):
        overrides = []
        for name, value in values.items():
            s = GEARBOX_SPECS.get(name) or NODE_PARAMETERS.get(name)
            overrides.append(Parameter(name, value=float(value) if s is None else ros_value(s, value)))
        self.spec = spec
        self._law_update = False
        self.busy_s = 0.0  # seconds in this gearbox's advance and outputs (its worker thread's share)
        self.fleet_time_s = 0.0  # simulated time since the fleet's stream started: the laws' time
        try:
            super().__init__(namespace=spec.name, use_global_arguments=False, parameter_overrides=overrides,
                             **node_kwargs)
        except ParameterError as err:
            raise ParameterError(f"{spec.name}: {err}") from None
        for speed in spec.speed_profile.speeds if spec.speed_profile is not None else ():
            reason = self._check_speed(speed)  # the train's range, known only now
            if reason:
                raise ParameterError(f"{spec.name}: speed_profile: {reason}")
        self._truth_pub = self.create_publisher(String, "ground_truth", LATCHED, event_callbacks=QUIET_PUBLISHER)
        self.publish_truth()

    def step(self, n: int) -> None:
        """Integrate n samples and publish them (in a worker thread: one gearbox is in one thread at a time, and
        rclpy's publishers may publish from any thread)."""
        start = time.perf_counter()
        self.publish_batch(self.batch_outputs(self._stepper.advance(n)))
        self.busy_s += time.perf_counter() - start

    def follow_laws(self, t_s: float, n: int) -> None:
        """Before a batch starting at simulated time t_s: the speed profile's speed, else sim_node's ramp."""
        if self.spec.speed_profile is None:
            self._apply_ramp(n)
            return
        speed = self.spec.speed_profile.speed(t_s)
        if speed != self._stepper.input_speed:
            self._stepper.input_speed = speed
            self._speed_target = speed

    def update_laws(self, t_s: float) -> None:
        """Every update_period_s: the degradation's severity set as a parameter (the step is re-measured), the
        profile's speed written back to the parameters; the ground truth republished if anything changed."""
        changed = False
        if self.spec.degradation is not None:
            severity = self.spec.degradation.severity(t_s)
            if severity != self._params.fault_severity:
                self._law_update = True
                try:
                    self.set_parameters([Parameter("fault_severity", Parameter.Type.DOUBLE, severity)])
                finally:
                    self._law_update = False
                changed = True
        if self.spec.speed_profile is not None and self._stepper.omega_m != self._params.omega_m:
            st = self._stepper
            self._params = self._params.replace(omega_m=st.omega_m)
            with self._gate.syncing():
                self.set_parameters([Parameter("omega_m", Parameter.Type.DOUBLE, st.omega_m),
                                     Parameter("input_speed", Parameter.Type.DOUBLE, st.input_speed)])
            self._publish_description()
            changed = True
        if changed:
            self.publish_truth()

    def _check(self, params: list[Parameter]) -> str | None:
        for p in params:
            if p.name in FLEET_WIDE:
                return f"{p.name} is the fleet's (one schedule for every gearbox): set it on /{NODE_NAME}"
        return super()._check(params)

    def _apply(self, params: list[Parameter]) -> None:
        if self.spec.speed_profile is not None and not self._law_update and \
                {p.name for p in params} & {"omega_m", "input_speed"}:
            self.spec.speed_profile = None
            self.get_logger().info("a speed input takes over from the speed profile")
        if self.spec.degradation is not None and not self._law_update and "fault_severity" in {p.name for p in params}:
            self.spec.degradation = None
            self.get_logger().info("a fault_severity change ends the degradation law")
        super()._apply(params)

    def _after_set(self, params: list[Parameter]) -> None:
        super()._after_set(params)
        if not self._law_update:
            self.publish_truth()

    def publish_truth(self) -> None:
        """The labels in force from the next sample on: time_s is that sample's t (the stream's clock),
        fleet_time_s the laws' clock."""
        st = self._stepper
        truth = ground_truth(self.spec.name, self._params, st.input_speed, float(st.seconds(float(st.tau[0]))),
                             self.fleet_time_s, self.spec.degradation, self.spec.speed_profile)
        truth["fault_severity"] = float(st.fault_severity)
        self._truth_pub.publish(String(data=json.dumps(truth, sort_keys=True)))

    def wait_acked(self, deadline: float) -> bool:
        for pub in self._pubs.values():
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                return False
        return True


def _base_values(command_line: CommandLineParameters) -> dict[str, Any]:
    """The sim_node blocks of the command line's parameter files, then ``-p sim_node:name:=value``: the base
    every gearbox starts from (keys a gearbox does not take, in a /** block, are left out)."""
    base: dict[str, Any] = {}
    for _path, data in command_line.files:
        for key, block in node_blocks(data, "/sim_node"):
            shared = is_shared_block(key)
            base.update({k: v for k, v in block.items() if not shared or k in GEARBOX_SPECS or k == "input_speed"})
    for node, name, value in command_line.assignments:
        if node is not None and node.strip("/") == "sim_node":
            base[name] = value
    return base


class FleetNode(Node):
    """The gearboxes of a fleet, advanced together in real time (see the module)."""

    def __init__(self, *, command_line: CommandLineParameters | None = None, **node_kwargs: Any) -> None:
        command_line = command_line or CommandLineParameters()
        self._gate = ParameterGate(NODE_NAME, FLEET_NODE_PARAMETERS, command_line, node_kwargs.get("namespace", ""))
        self._gate.read_only_note = " (it fixes the fleet)"
        super().__init__(NODE_NAME, **self._gate.node_kwargs(node_kwargs))
        self._node = self._gate.declare(self)
        self._gate.refuse_unknown(self)
        self.gearboxes: list[GearboxNode] = []
        self._pool: ThreadPoolExecutor | None = None
        prepare_kernels(self.get_logger().warn, self.get_logger().info)
        fleet = self._fleet(_base_values(command_line))
        n = self._node
        self._realtime = bool(n["realtime"])
        started = time.monotonic()
        shared = {"realtime": n["realtime"], "batch_rate": n["batch_rate"], "max_backlog": n["max_backlog"],
                  "streams": list(n["streams"])}
        for spec in fleet.gearboxes:
            values = {**fleet.base, **shared, **spec.overrides}
            try:
                self.gearboxes.append(GearboxNode(spec, values, context=self.context))
            except ParameterError as err:
                raise ParameterError(f"{fleet.source}: {err}" if fleet.source != "count" else str(err)) from None
        rates = {g._rate for g in self.gearboxes}
        if len(rates) != 1:
            raise ParameterError(f"the gearboxes' sample rates differ ({sorted(rates)} Hz); a fleet has one rate")
        self._rate = rates.pop()
        self._nominal = max(1, round(self._rate / n["batch_rate"]))
        self._schedule = RealtimeSchedule(self._rate, self._nominal, n["max_backlog"], MAX_BATCH_FACTOR)
        for g in self.gearboxes:
            g._schedule = self._schedule  # one schedule: each gearbox's statuses report the fleet's drops
        threads = n["threads"] or min(os.cpu_count() or 1, len(self.gearboxes))
        self._threads = min(threads, len(self.gearboxes))
        self._pool = ThreadPoolExecutor(self._threads, thread_name_prefix="gearbox") if self._threads > 1 else None
        self._index = 0  # samples integrated of every gearbox since the fleet started
        self._next_update = n["update_period_s"]
        self._batches = 0
        self._busy_s = 0.0
        self._cpu = CpuShare()
        self._diag = (time.monotonic(), 0.0, 0, [0.0] * len(self.gearboxes))
        self._events: dict[str, tuple[bytes, str, int]] = {}
        self._last_warn = -math.inf
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10, event_callbacks=QUIET_PUBLISHER)
        self._clock_pub = None if self._realtime else self.create_publisher(ClockMsg, "/clock", 10,
                                                                            event_callbacks=QUIET_PUBLISHER)
        self._gate.attach(self, None, self._apply)
        self.create_subscription(Float64, "speed", lambda m: self._to_all("speed", m), 10)
        self.create_subscription(Float64, "damping", lambda m: self._to_all("damping", m), 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / n["batch_rate"] if self._realtime else 0.0, self._on_batch, clock=steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f"{len(self.gearboxes)} gearboxes ({self.gearboxes[0].spec.name} ... {self.gearboxes[-1].spec.name}) "
            f"from {fleet.source}, ready in {time.monotonic() - started:.1f} s; {self._rate:g} samples/s, "
            f"{self._nominal} per batch, {self._threads} thread(s), streams {', '.join(n['streams'])}; "
            + ("real time" if self._realtime else "as fast as possible (publishing /clock)"))

    def _fleet(self, base: dict[str, Any]) -> Fleet:
        n = self._node
        if n["fleet_file"]:
            if n["count"] != 1:
                raise ParameterError(f"count = {n['count']} and fleet_file = {n['fleet_file']!r}: allowed: one of "
                                     "them (the file lists its gearboxes)")
            return read_fleet_file(n["fleet_file"], base)
        return copies(n["count"], base, n["seed"])

    def _apply(self, params: list[Parameter]) -> None:
        """The fleet's runtime parameter (max_backlog; the gate refuses the read-only ones)."""
        for p in params:
            if p.name == "max_backlog":
                self._node["max_backlog"] = p.value
                self._schedule.max_backlog_s = p.value

    # ------------------------------------------------------------------ batches

    def _on_batch(self) -> None:
        start = time.perf_counter()
        n = batch_size(self._schedule, self._realtime, self._index, self._report_skip)
        if n <= 0:
            return
        t_s = self._index / self._rate
        for g in self.gearboxes:
            g.follow_laws(t_s, n)
        if self._pool is not None:
            for _ in self._pool.map(lambda g: g.step(n), self.gearboxes):
                pass  # each gearbox done (an exception is raised here)
        else:
            for g in self.gearboxes:
                g.step(n)
        self._index += n
        for g in self.gearboxes:
            g.fleet_time_s = self._index / self._rate
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=_stamp(self._index / self._rate)))
        t_end = self._index / self._rate
        if t_end >= self._next_update:
            self._next_update = (math.floor(t_end / self._node["update_period_s"]) + 1) * self._node["update_period_s"]
            for g in self.gearboxes:
                g.update_laws(t_end)
        self._batches += 1
        self._busy_s += time.perf_counter() - start

    def _report_skip(self, dropped: int) -> None:
        sch = self._schedule
        text = (f"cannot keep up: {(dropped + self._nominal) / self._rate:.3f} s behind the wall clock "
                f"(max_backlog {sch.max_backlog_s:g} s); every gearbox skips ahead alike, dropped {dropped} "
                f"samples each ({sch.dropped_samples} in all)")
        self._event("backlog", DiagnosticStatus.WARN, text)
        for g in self.gearboxes:
            g._event("backlog", DiagnosticStatus.WARN, text)
        now = time.monotonic()
        if now - self._last_warn > 1.0:
            self.get_logger().warn(text)
            self._last_warn = now

    def _event(self, kind: str, level: bytes, text: str) -> None:
        count = self._events[kind][2] + 1 if kind in self._events else 1
        self._events[kind] = (level, text, count)

    def _to_all(self, topic: str, msg: Float64) -> None:
        """A fleet-wide input: each gearbox takes it as from its own topic (and refuses it alike)."""
        for g in self.gearboxes:
            (g._on_speed if topic == "speed" else g._on_damping)(msg)

    # ------------------------------------------------------------------ status

    def _publish_diagnostics(self) -> None:
        statuses = [self._fleet_status()]
        for g in self.gearboxes:
            statuses += g.statuses()
        self._diag_pub.publish(diagnostic_array(self, statuses))

    def _fleet_status(self) -> DiagnosticStatus:
        now = time.monotonic()
        wall0, busy0, index0, gear0 = self._diag
        wall = max(now - wall0, 1e-9)
        gear = [g.busy_s for g in self.gearboxes]
        self._diag = (now, self._busy_s, self._index, gear)
        rtf = (self._index - index0) / self._rate / wall
        share = (self._busy_s - busy0) / wall
        per_gearbox = [(b - a) / wall for a, b in zip(gear0, gear, strict=True)]
        slowest = max(range(len(per_gearbox)), key=per_gearbox.__getitem__)
        events, self._events = self._events, {}
        level = max([lvl for lvl, _, _ in events.values()], default=DiagnosticStatus.OK)
        message = ("; ".join(text + (f" ({k} times)" if k > 1 else "") for _, text, k in events.values())
                   if events else f"{len(self.gearboxes)} gearboxes running, real-time factor {rtf:.2f}")
        sch = self._schedule
        behind = sch.behind(now, self._index) if self._realtime else None
        values = {
            "gearboxes": len(self.gearboxes), "threads": self._threads, "real_time_factor": f"{rtf:.4f}",
            "compute_share": f"{share:.4f}", "headroom": f"{1.0 / share:.3f}" if share > 0 else "n/a",
            "process_cpu_share": f"{self._cpu.read():.4f}",
            "gearbox_compute_share_mean": f"{sum(per_gearbox) / len(per_gearbox):.4f}",
            "gearbox_compute_share_max": f"{per_gearbox[slowest]:.4f}",
            "slowest_gearbox": self.gearboxes[slowest].spec.name,
            "simulated_time_s": repr(self._index / self._rate), "batches": self._batches,
            "samples_behind": str(behind) if behind is not None else "n/a (realtime: false)",
            "late_batches": sch.late_batches, "skips": sch.skips, "dropped_samples_per_gearbox": sch.dropped_samples,
            "restarts": sum(g._restarts for g in self.gearboxes), "sample_rate_hz": repr(self._rate),
            "realtime": str(self._realtime).lower(),
        }
        return make_status(self.get_name(), "fleet", level, message, values)

    # ------------------------------------------------------------------ shutdown

    def close(self) -> None:
        """Give the reliable subscribers up to CLOSE_ACK_S (all gearboxes together) to acknowledge what was
        published, as sim_node does; then stop the worker threads."""
        deadline = time.monotonic() + CLOSE_ACK_S
        for g in self.gearboxes:
            if not g.wait_acked(deadline):
                break
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def destroy_node(self) -> None:
        for g in self.gearboxes:
            g.destroy_node()
        super().destroy_node()


class FleetExecutor(DirectExecutor):
    """DirectExecutor that spins a fleet node together with its gearboxes."""

    def add_node(self, node: Node) -> bool:
        added = super().add_node(node)
        for g in getattr(node, "gearboxes", ()):
            super().add_node(g)
        return added


def main(args: list[str] | None = None) -> int:
    """Run the fleet until SIGINT or SIGTERM (or an external shutdown); returns the exit status."""
    return run_until_signal(FleetNode, NODE_NAME, args, make_executor=FleetExecutor)


if __name__ == "__main__":
    sys.exit(main())
