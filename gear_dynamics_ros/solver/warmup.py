"""Compile (or load from numba's cache) the kernels, so the first real run starts at once."""

from __future__ import annotations

import time


def main() -> None:
    from ..model.parameters import default_preset_path, load_parameters
    from ..sensor.accelerometer import AccelerometerSpec
    from ..sensor.chain import SensorChain
    from .stepper import MeshStepper

    start = time.perf_counter()
    stepper = MeshStepper(load_parameters([default_preset_path("paper")]))
    SensorChain(stepper, AccelerometerSpec()).process(stepper.advance(2))
    print(f"numba kernels ready in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
