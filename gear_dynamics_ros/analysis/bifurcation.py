"""Bifurcation sweeps with continuation, split into segments that run side by side.

A sweep steps one parameter through a list of values. At each value the model
integrates ``transient_periods`` stage-1 mesh periods (discarded), records
``points`` Poincare points, and classifies the motion (with the largest
Lyapunov exponent over ``lyapunov_periods``). The final state at one value is
the initial state at the next (continuation, as the paper does).

Parallel runs split the value list into contiguous segments; each segment
starts from the configured initial state and continues within itself. Where
the response is hysteretic, a segment's first value may land on another branch
than a serial sweep would; ``workers=1`` reproduces the serial sweep exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.parameters import SPECS_BY_NAME, GearTrainParameters, ParameterError, validate
from ..solver.stepper import MeshStepper
from .motion import MotionClass, classify
from .sections import collect_section, gear_lyapunov, run_transient

#: parameters the stepper can change in place (everything else rebuilds it, keeping the state)
LIVE_PARAMETERS = ("xi", "omega_m", "backlash", "input_speed")


def sweepable(name: str) -> None:
    """Refuse parameters that cannot be swept (structure, lists, strings)."""
    if name == "input_speed":
        return
    spec = SPECS_BY_NAME.get(name)
    if spec is None:
        raise ParameterError(f"--param {name!r}: unknown parameter; sweepable: any float parameter or input_speed")
    if spec.kind != "float":
        raise ParameterError(f"--param {name!r}: a {spec.kind} parameter cannot be swept; allowed: float parameters")


@dataclass
class SweepSettings:
    name: str
    transient_periods: int = 800
    points: int = 100
    channel: str = "x_r1p1"
    lyapunov_periods: int = 400


@dataclass
class SweepPoint:
    value: float
    poincare: np.ndarray  # (points,) of the channel
    motion: MotionClass


def set_parameter(stepper: MeshStepper, name: str, value: float) -> MeshStepper:
    """The stepper at a new parameter value, state kept (a new stepper if it must be rebuilt)."""
    if name in LIVE_PARAMETERS:
        setattr(stepper, name, value)
        return stepper
    current = stepper.params.as_dict()
    current.update(xi=stepper.xi, omega_m=stepper.omega_m, backlash=stepper.backlash)
    current[name] = value
    fresh = MeshStepper(validate(current), stepper.sample_rate)
    fresh.set_state(stepper.get_state())
    return fresh


def analyse_value(stepper: MeshStepper, settings: SweepSettings) -> tuple[np.ndarray, MotionClass]:
    """Transient, section, Lyapunov exponent and class at the stepper's current values."""
    run_transient(stepper, settings.transient_periods)
    column = stepper.train.channels.index(settings.channel)
    section = collect_section(stepper, settings.points)
    lam, more = gear_lyapunov(stepper, settings.lyapunov_periods) if settings.lyapunov_periods > 0 else (
        float("nan"), section.x[:0])
    # the 0-1 test wants a long series: the recorded points and those of the Lyapunov run
    series = np.concatenate([section.x[:, column], more[:, column]])
    motion = classify(section.x[:, column], lam, series_for_01=series, scale=float(section.span[column]))
    return section.x[:, column], motion


def run_segment(params: GearTrainParameters, settings: SweepSettings, values: list[float],
                state: dict | None = None, progress: Callable[[int], None] | None = None) -> tuple[list[SweepPoint], dict]:
    """Continuation over values; returns the points and the final state."""
    stepper = MeshStepper(params)
    if state is not None:
        stepper.set_state(state)
    out = []
    for v in values:
        stepper = set_parameter(stepper, settings.name, float(v))
        pts, motion = analyse_value(stepper, settings)
        out.append(SweepPoint(float(v), pts, motion))
        if progress:
            progress(1)
    return out, stepper.get_state()


def _segment_job(args: tuple) -> list[SweepPoint]:
    params, settings, values = args
    return run_segment(params, settings, values)[0]


def split(values: list[float], parts: int) -> list[list[float]]:
    parts = max(1, min(parts, len(values)))
    bounds = np.linspace(0, len(values), parts + 1).round().astype(int)
    return [values[bounds[i]: bounds[i + 1]] for i in range(parts)]


def sweep(params: GearTrainParameters, settings: SweepSettings, values: list[float], workers: int = 1,
          scheduler: str | None = None, progress: Callable[[int], None] | None = None,
          initial_state: dict | None = None) -> tuple[list[SweepPoint], dict | None]:
    """Run a sweep; returns the points in value order and, for serial runs, the final state."""
    sweepable(settings.name)
    if workers < 1:
        raise ParameterError(f"--workers = {workers}: allowed: >= 1")
    if scheduler:
        return _sweep_dask(params, settings, values, workers, scheduler, progress), None
    if workers == 1:
        return run_segment(params, settings, values, initial_state, progress)
    segments = split(values, workers)
    results: list[SweepPoint] = []
    import multiprocessing

    with ProcessPoolExecutor(len(segments), mp_context=multiprocessing.get_context("spawn")) as pool:
        for seg in pool.map(_segment_job, [(params, settings, s) for s in segments]):
            results.extend(seg)
            if progress:
                progress(len(seg))
    return results, None


def _sweep_dask(params, settings, values, workers, address, progress) -> list[SweepPoint]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as err:  # pragma: no cover - dask is in requirements.txt
        raise ParameterError(f"--scheduler needs dask.distributed: {err}") from None
    try:
        client = Client(address, timeout="10s")
    except OSError as err:
        raise ParameterError(f"--scheduler {address!r}: cannot connect: {err}") from None
    try:
        n_workers = max(workers, len(client.scheduler_info().get("workers", {})), 1)
        segments = split(values, n_workers)
        futures = [client.submit(_segment_job, (params, settings, s), pure=False) for s in segments]
        by_future = {}
        for fut in as_completed(futures):
            seg = fut.result()
            by_future[fut.key] = seg
            if progress:
                progress(len(seg))
        return [p for fut in futures for p in by_future[fut.key]]
    finally:
        client.close()


def values_between(start: float, stop: float, num: int, flag: str = "--num") -> list[float]:
    if num < 1:
        raise ParameterError(f"{flag} = {num}: allowed: >= 1")
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ParameterError(f"--start {start!r} / --stop {stop!r}: allowed: finite numbers")
    return [float(v) for v in np.linspace(start, stop, num)]


def to_arrays(points: list[SweepPoint]) -> dict[str, Any]:
    return {
        "values": np.array([p.value for p in points]),
        "poincare": np.array([p.poincare for p in points]),
        "motion": np.array([p.motion.label for p in points]),
        "period": np.array([p.motion.period for p in points]),
        "lyapunov": np.array([p.motion.lyapunov for p in points]),
        "zero_one_k": np.array([p.motion.zero_one_k for p in points]),
        "distinct_points": np.array([p.motion.distinct_points for p in points]),
        "attractor_size": np.array([p.motion.attractor_size for p in points]),
    }
