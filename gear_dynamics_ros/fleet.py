"""A fleet of virtual gearboxes, without ROS: who is in it, with which overrides, and what each one's condition is.

fleet_node (nodes/fleet_node.py) and ``gear-dynamics live --fleet`` build their gearboxes from a
:class:`Fleet`: ``count`` copies of a base (a preset's ``sim_node`` block), or a fleet file::

    fleet:
      base: paper.yaml              # a parameter file (its sim_node block), relative to this file;
                                    # default: the --params-file given to fleet_node, else the paper preset
      set: {accelerometer_snr_db: 30.0}   # for every gearbox
      seed: 0                       # gearbox i's accelerometer_seed: seed + SEED_STRIDE * (i - 1)
      gearboxes:                    # one entry per gearbox, in order: its overrides
        - {input_speed: 2200.0}
        - {fault_gear: planet, fault_planet: 2, fault_severity: 0.3}
        - {speed_profile: [[0.0, 2000.0], [10.0, 3000.0]]}
      generate:                     # then these, appended in order
        - {healthy: 6}
        - {faulty: 2, fault_gear: sun, severities: [0.2, 0.4]}
        - {degrading: 1, fault_gear: ring, law: linear, from: 0.0, to: 0.6, over_s: 60.0}

A gearbox's overrides are model keys, sim_node keys (not the fleet-wide realtime, batch_rate,
max_backlog) and ``input_speed``, plus two laws in simulated time t (s since the fleet's start):

- ``speed_profile``: [[t, input speed in rad/s], ...], t increasing from 0: the speed
  interpolated linearly, held after the last point;
- ``degradation``: {law, from, to, over_s[, time_constant_s]}: the fault severity
  ``linear``: from + (to - from) min(t / over_s, 1);
  ``exponential``: from + (to - from) (e^(t/T) - 1) / (e^(over_s/T) - 1) up to over_s, then to
  (T = time_constant_s, default over_s / 3: slow at first, then faster, as a growing crack).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .model.node_parameters import NODE_PARAMETERS, SIM_NODE_PARAMETERS, STREAMS
from .model.parameters import (
    PARAMETER_SPECS,
    ParameterError,
    ParameterSpec,
    check_spec_value,
    node_blocks,
    parse_yaml,
    read_yaml_file,
    unknown_parameter_message,
)

#: gearbox i's default accelerometer_seed is seed + SEED_STRIDE * (i - 1): its stages draw from seed + n
SEED_STRIDE = 100
#: sim_node keys the fleet sets for every gearbox alike (one schedule drives them all)
FLEET_WIDE = ("realtime", "batch_rate", "max_backlog")
#: keys of a gearbox's entry besides the parameters
LAW_KEYS = ("speed_profile", "degradation")
#: keys a gearbox's entry may override
GEARBOX_SPECS: dict[str, ParameterSpec] = {
    s.name: s for s in (*PARAMETER_SPECS, *SIM_NODE_PARAMETERS) if s.name not in FLEET_WIDE}
DEGRADATION_LAWS = ("linear", "exponential")
#: what every gearbox of a fleet publishes unless its entry says otherwise: what a condition-monitoring
#: pipeline consumes (the accelerometers with the tachometer angle, the pulses, the Poincare events); the
#: model's full state (mesh_displacement, 12 MB/s per gearbox) and mesh_physical are there to ask for
FLEET_STREAMS = ("poincare", "accelerometer", "tachometer/pulses")
#: fleet_node's parameters (every gearbox's come from the base and the fleet file)
FLEET_NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("count", "int", "", "gearboxes: copies of the base, each with its own noise seed (or fleet_file)",
                  low=1, high=999, default=1),
    ParameterSpec("fleet_file", "str", "", "a fleet file (gear_dynamics_ros.fleet): base, per-gearbox overrides, "
                  "generators; empty: count copies", default="", allowed_text="a path to a YAML file, or empty"),
    ParameterSpec("seed", "int", "", "gearbox i's accelerometer_seed is seed + 100 (i - 1) (count copies; a "
                  "fleet file has its own)", low=0, high=2**31 - 1, default=0),
    ParameterSpec("streams", "str[]", "", "every gearbox's data topics (sim_node's streams)", choices=STREAMS,
                  default=list(FLEET_STREAMS),
                  allowed_text="a list of topic names, each one of " + ", ".join(repr(s) for s in STREAMS)),
    ParameterSpec("threads", "int", "", "worker threads integrating the gearboxes; 0: one per core, at most one "
                  "per gearbox", low=0, high=256, default=0),
    ParameterSpec("update_period_s", "float", "s", "simulated time between updates of the degradation laws' "
                  "severities, the profiled speeds' parameters and the ground truth", low=0.01, high=3600.0,
                  default=1.0),
    *(NODE_PARAMETERS[name] for name in FLEET_WIDE),
)
#: the labels on a gearbox's ground_truth topic that come from its parameters in force
TRUTH_KEYS = ("fault_gear", "fault_stage", "fault_planet", "fault_tooth", "fault_severity", "fault_error",
              "wear_stage", "wear_level", "xi", "omega_m", "backlash", "torque_in")


@dataclass(frozen=True)
class Degradation:
    """The fault severity as a function of simulated time (see the module)."""

    law: str
    start: float
    end: float
    over_s: float
    time_constant_s: float

    def severity(self, t: float) -> float:
        if t >= self.over_s:
            return self.end
        t = max(t, 0.0)
        if self.law == "linear":
            share = t / self.over_s
        else:
            tc = self.time_constant_s
            share = math.expm1(t / tc) / math.expm1(self.over_s / tc)
        return self.start + (self.end - self.start) * share

    def as_dict(self) -> dict[str, Any]:
        return {"law": self.law, "from": self.start, "to": self.end, "over_s": self.over_s,
                "time_constant_s": self.time_constant_s}


@dataclass(frozen=True)
class SpeedProfile:
    """Input speed (rad/s) against simulated time (s): linear between points, held after the last."""

    times: tuple[float, ...]
    speeds: tuple[float, ...]

    def speed(self, t: float) -> float:
        times, speeds = self.times, self.speeds
        if t <= times[0]:
            return speeds[0]
        for k in range(1, len(times)):
            if t <= times[k]:
                share = (t - times[k - 1]) / (times[k] - times[k - 1])
                return speeds[k - 1] + (speeds[k] - speeds[k - 1]) * share
        return speeds[-1]


@dataclass
class GearboxSpec:
    """One gearbox: its namespace, its parameter overrides on the base, its laws in time."""

    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    speed_profile: SpeedProfile | None = None
    degradation: Degradation | None = None


@dataclass
class Fleet:
    """The base parameters every gearbox starts from, and the gearboxes."""

    base: dict[str, Any]
    gearboxes: list[GearboxSpec]
    source: str = ""  # the fleet file, or "count"

    def __len__(self) -> int:
        return len(self.gearboxes)


def gearbox_names(count: int) -> list[str]:
    """gearbox_01 ... gearbox_NN: two digits, more where count needs them."""
    width = max(2, len(str(count)))
    return [f"gearbox_{i:0{width}d}" for i in range(1, count + 1)]


def copies(count: int, base: Mapping[str, Any], seed: int = 0) -> Fleet:
    """count copies of base, each with its own noise seed."""
    if count < 1:
        raise ParameterError(f"count = {count}: allowed: a whole number >= 1 (or a fleet_file)")
    names = gearbox_names(count)
    return Fleet(dict(base), [GearboxSpec(n, {"accelerometer_seed": seed + SEED_STRIDE * i})
                              for i, n in enumerate(names)], "count")


def read_fleet_file(path: str | Path, default_base: Mapping[str, Any]) -> Fleet:
    """A fleet file (see the module); ParameterError in one line naming the file and the key."""
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"fleet file {where!r}: cannot read: {getattr(err, 'strerror', None) or err}") from None
    data = parse_yaml(text, f"fleet file {where!r}")
    if not isinstance(data, Mapping) or set(data) != {"fleet"} or not isinstance(data["fleet"], Mapping):
        seen = list(data) if isinstance(data, Mapping) else type(data).__name__
        raise ParameterError(f"{where}: expected one top-level key 'fleet' holding a mapping; saw {seen}")
    doc = dict(data["fleet"])
    _no_unknown(doc, ("base", "set", "seed", "gearboxes", "generate"), f"{where}: fleet")
    base = dict(default_base)
    if "base" in doc:
        base_path = (path.parent / str(doc["base"])).resolve()
        blocks = node_blocks(read_yaml_file(base_path), "/sim_node")
        if not blocks:
            raise ParameterError(f"{where}: base {str(doc['base'])!r}: no 'sim_node:' block in {base_path}")
        for _key, block in blocks:
            base.update(block)
    shared = _overrides(doc.get("set") or {}, f"{where}: fleet.set")
    base.update(shared)
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"{where}: fleet.seed = {seed!r}: allowed: a whole number >= 0")
    entries: list[tuple[dict[str, Any], str]] = []
    for i, entry in enumerate(doc.get("gearboxes") or []):
        if not isinstance(entry, Mapping):
            raise ParameterError(f"{where}: fleet.gearboxes[{i}] = {entry!r}: expected a mapping of overrides")
        entries.append((dict(entry), f"{where}: fleet.gearboxes[{i}]"))
    for i, gen in enumerate(doc.get("generate") or []):
        entries += _generated(gen, f"{where}: fleet.generate[{i}]")
    if not entries:
        raise ParameterError(f"{where}: the fleet has no gearboxes; give fleet.gearboxes or fleet.generate")
    names = gearbox_names(len(entries))
    gearboxes = []
    for i, ((entry, at), name) in enumerate(zip(entries, names, strict=True)):
        spec = GearboxSpec(name, {"accelerometer_seed": seed + SEED_STRIDE * i})
        spec.speed_profile = _profile(entry.pop("speed_profile"), f"{at}.speed_profile") \
            if "speed_profile" in entry else None
        spec.degradation = _degradation(entry.pop("degradation"), f"{at}.degradation") \
            if "degradation" in entry else None
        spec.overrides.update(_overrides(entry, at))
        if spec.degradation is not None and {**base, **spec.overrides}.get("fault_gear", "none") == "none":
            raise ParameterError(f"{at}: a degradation needs a fault_gear (sun, planet or ring) to grow")
        gearboxes.append(spec)
    return Fleet(base, gearboxes, str(path))


def _no_unknown(doc: Mapping[str, Any], known: Sequence[str], where: str) -> None:
    for key in doc:
        if key not in known:
            raise ParameterError(unknown_parameter_message(str(key), known, where))


def _overrides(entry: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Checked parameter overrides (input_speed as given: its range depends on the train)."""
    out: dict[str, Any] = {}
    for key, value in entry.items():
        if key == "input_speed":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ParameterError(f"{where}: input_speed = {value!r}: allowed: a speed > 0 in rad/s")
            out[key] = float(value)
            continue
        if key in FLEET_WIDE:
            raise ParameterError(f"{where}: {key} is set for the whole fleet (a fleet_node parameter), "
                                 "not per gearbox")
        spec = GEARBOX_SPECS.get(key)
        if spec is None:
            raise ParameterError(unknown_parameter_message(str(key), [*GEARBOX_SPECS, "input_speed", *LAW_KEYS],
                                                           where))
        if spec.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        try:
            check_spec_value(spec, value)
        except ParameterError as err:
            raise ParameterError(f"{where}: {err}") from None
        out[key] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def _number(value: Any, where: str, low: float = -math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < low:
        raise ParameterError(f"{where} = {value!r}: allowed: a finite number >= {low:g}")
    return float(value)


def _profile(value: Any, where: str) -> SpeedProfile:
    if not isinstance(value, (list, tuple)) or not value:
        raise ParameterError(f"{where} = {value!r}: allowed: a list of [t_s, input speed rad/s] points")
    times, speeds = [], []
    for k, point in enumerate(value):
        if not isinstance(point, (list, tuple)) or len(point) != 2:
            raise ParameterError(f"{where}[{k}] = {point!r}: allowed: [t_s, input speed rad/s]")
        times.append(_number(point[0], f"{where}[{k}][0]", 0.0))
        speeds.append(_number(point[1], f"{where}[{k}][1]", 0.0))
        if speeds[-1] == 0.0:
            raise ParameterError(f"{where}[{k}][1] = 0: allowed: a speed > 0 in rad/s")
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise ParameterError(f"{where}: the times {times} must increase")
    return SpeedProfile(tuple(times), tuple(speeds))


def _degradation(value: Any, where: str) -> Degradation:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{where} = {value!r}: allowed: {{law, from, to, over_s[, time_constant_s]}}")
    _no_unknown(value, ("law", "from", "to", "over_s", "time_constant_s"), where)
    law = value.get("law", "linear")
    if law not in DEGRADATION_LAWS:
        raise ParameterError(f"{where}.law = {law!r}: allowed: one of {', '.join(DEGRADATION_LAWS)}")
    for key in ("from", "to", "over_s"):
        if key not in value:
            raise ParameterError(f"{where}: {key!r} is missing")
    start, end = _number(value["from"], f"{where}.from", 0.0), _number(value["to"], f"{where}.to", 0.0)
    severity = GEARBOX_SPECS["fault_severity"]
    for key, v in (("from", start), ("to", end)):
        try:
            check_spec_value(severity, v)
        except ParameterError as err:
            raise ParameterError(f"{where}.{key}: {err}") from None
    over = _number(value["over_s"], f"{where}.over_s", 0.0)
    if over == 0.0:
        raise ParameterError(f"{where}.over_s = 0: allowed: a time > 0 in s")
    tc = _number(value.get("time_constant_s", over / 3.0), f"{where}.time_constant_s", 0.0)
    if tc == 0.0:
        raise ParameterError(f"{where}.time_constant_s = 0: allowed: a time > 0 in s")
    return Degradation(law, start, end, over, tc)


def _generated(gen: Any, where: str) -> list[tuple[dict[str, Any], str]]:
    """The entries of a generator: {healthy: N}, {faulty: K, severities: [...], ...}, {degrading: K, law, ...}."""
    if not isinstance(gen, Mapping):
        raise ParameterError(f"{where} = {gen!r}: expected {{healthy: N}}, {{faulty: K, ...}} or {{degrading: K, ...}}")
    gen = dict(gen)
    kinds = [k for k in ("healthy", "faulty", "degrading") if k in gen]
    if len(kinds) != 1:
        raise ParameterError(f"{where}: name exactly one of healthy, faulty, degrading; saw {list(gen)}")
    kind = kinds[0]
    count = gen.pop(kind)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ParameterError(f"{where}.{kind} = {count!r}: allowed: a whole number >= 1")
    if kind == "healthy":
        if gen:
            raise ParameterError(f"{where}: a healthy generator takes no other keys; saw {list(gen)}")
        return [({"fault_gear": "none", "fault_severity": 0.0, "wear_level": 0.0}, f"{where} #{k + 1}")
                for k in range(count)]
    if kind == "faulty":
        severities = gen.pop("severities", None)
        if not isinstance(severities, (list, tuple)) or not severities:
            raise ParameterError(f"{where}: 'severities' must list the fault severities, given in turn")
        if gen.get("fault_gear", "none") == "none":
            raise ParameterError(f"{where}: a faulty generator needs fault_gear (sun, planet or ring)")
        return [({**gen, "fault_severity": severities[k % len(severities)]}, f"{where} #{k + 1}")
                for k in range(count)]
    law = {k: gen.pop(k) for k in ("law", "from", "to", "over_s", "time_constant_s") if k in gen}
    if gen.get("fault_gear", "none") == "none":
        raise ParameterError(f"{where}: a degrading generator needs fault_gear (sun, planet or ring)")
    return [({**gen, "degradation": law, "fault_severity": float(law.get("from", 0.0))}, f"{where} #{k + 1}")
            for k in range(count)]


def ground_truth(name: str, params: Any, input_speed: float, time_s: float, fleet_time_s: float,
                 degradation: Degradation | None, speed_profile: SpeedProfile | None) -> dict[str, Any]:
    """The labels of one gearbox from its parameters in force (a GearTrainParameters or mapping), for a pipeline
    to be scored against: healthy, the fault and wear, the operating point, the laws."""
    values = params.as_dict() if hasattr(params, "as_dict") else dict(params)
    truth = {k: values[k] for k in TRUTH_KEYS}
    # the tooth's error scales with the severity too (MODEL.md): at severity 0 the gear is healthy
    fault = truth["fault_gear"] != "none" and truth["fault_severity"] > 0.0
    truth["fault_severity"] = float(truth["fault_severity"])
    truth.update(gearbox=name, healthy=not fault and float(truth["wear_level"]) == 0.0, faulty=bool(fault),
                 input_speed_rad_s=float(input_speed), time_s=float(time_s), fleet_time_s=float(fleet_time_s),
                 degradation=degradation.as_dict() if degradation is not None else None,
                 speed_profile=([list(p) for p in zip(speed_profile.times, speed_profile.speeds, strict=True)]
                                if speed_profile is not None else None))
    return truth
