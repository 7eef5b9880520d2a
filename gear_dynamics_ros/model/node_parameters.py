"""sim_node's own (not model) parameters, without rclpy: ``gear-dynamics`` reads the same ``sim_node``
block of a parameter file and must know these keys as well as the node does."""

from __future__ import annotations

from .parameters import ParameterSpec


def _node(name: str, kind: str, default, unit: str, description: str, low=None, high=None,
          runtime: bool = False) -> ParameterSpec:
    return ParameterSpec(name, kind, unit, description, low=low, high=high, default=default, runtime=runtime)


#: the data topics sim_node can publish (parameter ``streams``): the model's, then the sensor chain's
STREAMS = ("mesh_displacement", "poincare", "mesh_physical", "accelerometer", "tachometer/pulses")

#: sim_node's parameters besides the model's
SIM_NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    _node("realtime", "bool", True, "",
          "true: simulated time follows the wall clock; false: as fast as possible, publishing /clock"),
    _node("batch_rate", "float", 100.0, "Hz", "messages per second of wall clock (realtime) or of simulated time",
          1.0, 1000.0),
    _node("speed_ramp_limit", "float", 0.0, "rad/s^2",
          "largest rate of change of the input speed, applied per batch; 0 = instantaneous", 0.0, 1e9, True),
    _node("max_backlog", "float", 0.5, "s", "realtime: a backlog beyond this is dropped (the schedule skips ahead)",
          0.01, 60.0, True),
    _node("sensor_outputs", "bool", True, "",
          "publish mesh forces, SI displacements, accelerometers and the tachometer"),
    _node("accelerometer_angle", "float", 0.0, "rad",
          "position of each stage's housing accelerometer (planet 1 starts at 0)", -7.0, 7.0),
    _node("accelerometer_path_width", "float", 2.0944, "rad", "angular width of the planet-pass transfer window",
          0.01, 6.2832),
    _node("accelerometer_resonance_hz", "float", 9000.0, "Hz", "housing/sensor resonance", 10.0, 25000.0),
    _node("accelerometer_damping", "float", 0.05, "dimensionless", "damping ratio of that resonance", 0.001, 0.99),
    _node("accelerometer_modal_mass", "float", 5.0, "kg", "modal mass of the housing mode", 0.001, 1e6),
    _node("accelerometer_antialias_hz", "float", 20000.0, "Hz", "anti-alias low-pass cut-off", 10.0, 25000.0),
    _node("accelerometer_snr_db", "float", 40.0, "dB", "signal-to-noise ratio of the accelerometer", -20.0, 200.0),
    _node("accelerometer_seed", "int", 0, "",
          "seed of the accelerometers' noise (stage n draws from seed + n); a fleet gives each gearbox its own",
          0, 2**31 - 1),
    ParameterSpec("streams", "str[]", "", "the data topics published (the description, /diagnostics and /clock "
                  "always are); the sensor topics also need sensor_outputs", choices=STREAMS, default=list(STREAMS),
                  allowed_text="a list of topic names, each one of " + ", ".join(repr(s) for s in STREAMS)),
)
NODE_PARAMETERS: dict[str, ParameterSpec] = {s.name: s for s in SIM_NODE_PARAMETERS}

