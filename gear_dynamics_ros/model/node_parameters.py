"""sim_node's own (not model) parameters, without rclpy: ``gear-dynamics`` reads the same ``sim_node``
block of a parameter file and must know these keys as well as the node does."""

from __future__ import annotations

from typing import Any

#: node (not model) parameters: name -> (default, unit, description, low, high, runtime)
NODE_PARAMETERS: dict[str, tuple[Any, str, str, float | None, float | None, bool]] = {
    "realtime": (True, "", "true: simulated time follows the wall clock; false: as fast as possible, publishing /clock",
                 None, None, False),
    "batch_rate": (100.0, "Hz", "messages per second of wall clock (realtime) or of simulated time", 1.0, 1000.0, False),
    "speed_ramp_limit": (0.0, "rad/s^2", "largest rate of change of the input speed, applied per batch; 0 = instantaneous",
                         0.0, 1e9, True),
    "max_backlog": (0.5, "s", "realtime: a backlog beyond this is dropped (the schedule skips ahead)", 0.01, 60.0, True),
    "sensor_outputs": (True, "", "publish mesh forces, SI displacements, accelerometers and the tachometer",
                       None, None, False),
    "accelerometer_angle": (0.0, "rad", "position of each stage's housing accelerometer (planet 1 starts at 0)",
                            -7.0, 7.0, False),
    "accelerometer_path_width": (2.0944, "rad", "angular width of the planet-pass transfer window", 0.01, 6.2832,
                                 False),
    "accelerometer_resonance_hz": (9000.0, "Hz", "housing/sensor resonance", 10.0, 25000.0, False),
    "accelerometer_damping": (0.05, "", "damping ratio of that resonance", 0.001, 0.99, False),
    "accelerometer_modal_mass": (5.0, "kg", "modal mass of the housing mode", 0.001, 1e6, False),
    "accelerometer_antialias_hz": (20000.0, "Hz", "anti-alias low-pass cut-off", 10.0, 25000.0, False),
    "accelerometer_snr_db": (40.0, "dB", "signal-to-noise ratio of the accelerometer", -20.0, 200.0, False),
}


def sim_node_float_names() -> list[str]:
    """sim_node's parameters declared as floats (model, node and input_speed)."""
    from .parameters import PARAMETER_SPECS

    return ([s.name for s in PARAMETER_SPECS if s.kind in ("float", "float[]")] + ["input_speed"]
            + [n for n, spec in NODE_PARAMETERS.items() if not isinstance(spec[0], bool)])
