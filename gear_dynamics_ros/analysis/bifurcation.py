"""Bifurcation sweeps with continuation; the independent work per value runs side by side.

A sweep steps one parameter through a list of values. At each value the model
integrates ``transient_periods`` stage-1 mesh periods (discarded), records
``points`` Poincare points, and classifies the motion (with the largest
Lyapunov exponent over ``lyapunov_periods``). The final state at one value is
the initial state at the next (continuation, as the paper does).

What runs where:

- the continuation chain is serial, in the calling process: transient,
  section and the reference trajectory of the Lyapunov estimate (the stepper
  itself, whose state the next value starts from);
- per value, the perturbed twin of the Lyapunov estimate and the
  classification are independent of the chain and of each other: they run in
  local processes (``workers`` > 1) or on a Dask cluster (``scheduler``), the
  same function as a serial sweep runs in-process, so every worker count gives
  the serial sweep's numbers bit for bit;
- a regime map's rows (each its own continuation from the configured initial
  state) run side by side.

``segments=True`` keeps the older split: the value list is cut into one
contiguous segment per worker, each starting from the configured initial
state. That is not a continuation across segment boundaries: where the
response is hysteretic, a segment's first value may land on another branch.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import as_completed as _as_completed
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from ..model.parameters import SPECS_BY_NAME, GearTrainParameters, ParameterError, validate
from ..solver.stepper import MeshStepper
from .motion import MotionClass, classify
from .sections import LyapunovReference, poincare_section, record_reference, run_transient, twin_exponent

#: parameters the stepper can change in place (everything else rebuilds it, keeping the state)
LIVE_PARAMETERS = ("xi", "omega_m", "backlash", "input_speed")

#: seconds to reach a Dask scheduler (and for it to have a worker) before giving up
SCHEDULER_TIMEOUT_S = 5.0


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


@dataclass
class ValueJob:
    """What the chain hands on at one value: its Poincare points and what the class still needs."""

    value: float
    poincare: np.ndarray  # (points,) of the channel
    scale: float  # range of the channel over the recorded stretch (the attractor size)
    column: int  # the channel's column in the mesh coordinates
    reference: LyapunovReference | None  # None when lyapunov_periods = 0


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


def continue_value(stepper: MeshStepper, settings: SweepSettings, value: float = float("nan")) -> ValueJob:
    """The chain's part at one value: transient, section, Lyapunov reference (advances the stepper)."""
    run_transient(stepper, settings.transient_periods)
    column = stepper.train.channels.index(settings.channel)
    section = poincare_section(stepper, settings.points)
    ref = record_reference(stepper, settings.lyapunov_periods) if settings.lyapunov_periods > 0 else None
    return ValueJob(value, section.x[:, column], float(section.span[column]), column, ref)


def finish_value(job: ValueJob) -> SweepPoint:
    """The independent part at one value: the Lyapunov twin and the class."""
    if job.reference is not None:
        lam, more = twin_exponent(job.reference), job.reference.sections[:, job.column]
    else:
        lam, more = float("nan"), job.poincare[:0]
    # the 0-1 test wants a long series: the recorded points and those of the Lyapunov run
    series = np.concatenate([job.poincare, more])
    return SweepPoint(job.value, job.poincare, classify(job.poincare, lam, series_for_01=series, scale=job.scale))


def analyse_value(stepper: MeshStepper, settings: SweepSettings) -> tuple[np.ndarray, MotionClass]:
    """Transient, section, Lyapunov exponent and class at the stepper's current values."""
    point = finish_value(continue_value(stepper, settings))
    return point.poincare, point.motion


def check_scheduler(address: str) -> None:
    """Refuse a Dask scheduler address that is not [tcp|tls]://HOST:PORT, before trying to connect."""
    from distributed.comm.addressing import parse_address, parse_host_port

    refusal = f"--scheduler {address!r}: not a scheduler address; allowed: tcp://HOST:PORT (PORT 1 to 65535)"
    try:
        scheme, location = parse_address(address, strict=False)
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        raise ParameterError(refusal) from None
    if scheme not in ("tcp", "tls") or not host or not 0 < int(port) < 65536:
        raise ParameterError(refusal)


def _load_kernel() -> None:
    """A worker process's start: import the model and load the compiled kernel from numba's cache."""
    from ..model.parameters import default_preset_path, load_parameters

    MeshStepper(load_parameters([default_preset_path("paper")])).advance(1)


class Workers:
    """Where the independent jobs run: in this process (count 1), in local processes, or on a Dask cluster.

    A context manager; ``submit`` returns a concurrent.futures.Future in every case (done at once in
    this process). ``used``: the processes or cluster workers the jobs had (at most one per job).
    """

    def __init__(self, count: int = 1, scheduler: str | None = None):
        if count < 1:
            raise ParameterError(f"--workers = {count}: allowed: >= 1")
        if scheduler is not None:
            if count != 1:
                raise ParameterError(f"--workers {count} with --scheduler: the cluster's workers do the work; "
                                     "allowed: one of the two")
            check_scheduler(scheduler)
        self.count, self.scheduler = count, scheduler
        self.size = count  # workers available (a cluster's, once connected)
        self._jobs = 0
        self._client = self._executor = None

    def __enter__(self) -> Self:
        if self.scheduler is not None:
            self._connect()
        elif self.count > 1:
            self._executor = ProcessPoolExecutor(self.count, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_load_kernel)
            for _ in range(self.count):  # start every process now: they load while the chain's first value runs
                self._executor.submit(int)
        return self

    def _connect(self) -> None:
        from dask.distributed import Client

        try:
            self._client = Client(self.scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except OSError as err:
            raise ParameterError(f"--scheduler {self.scheduler!r}: cannot connect: {err}") from None
        try:
            self._client.wait_for_workers(1, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError):
            self._client.close()
            raise ParameterError(f"--scheduler {self.scheduler!r}: the scheduler has no workers "
                                 f"(waited {SCHEDULER_TIMEOUT_S:g} s)") from None
        self.size = len(self._client.scheduler_info().get("workers", {}))
        self._executor = self._client.get_executor(pure=False)

    def __exit__(self, *exc: object) -> None:
        if self._client is not None:
            self._client.close()
        elif self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)

    @property
    def used(self) -> int:
        return max(1, min(self.size, self._jobs))

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> Future:
        self._jobs += 1
        if self._executor is None:
            done: Future = Future()
            done.set_result(fn(arg))
            return done
        return self._executor.submit(fn, arg)


class _Tally:
    """Futures in submission order; progress counted once per job, as each is seen finished."""

    def __init__(self, progress: Callable[[int], None] | None, counts: Callable[[Any], int]):
        self.progress, self.counts = progress, counts
        self.futures: list[Future] = []
        self._open: set[Future] = set()

    def add(self, fut: Future) -> None:
        self.futures.append(fut)
        self._open.add(fut)
        self._report([f for f in self._open if f.done()])

    def _report(self, done: list[Future]) -> None:
        for fut in done:
            self._open.discard(fut)
            if self.progress:
                self.progress(self.counts(fut.result()))

    def results(self) -> list:
        for fut in _as_completed(list(self._open)):
            self._report([fut])
        return [f.result() for f in self.futures]


def _gather(futures: list[Future], progress: Callable[[int], None] | None, counts: Callable[[Any], int]) -> list:
    tally = _Tally(progress, counts)
    for fut in futures:
        tally.add(fut)
    return tally.results()


def run_continuation(params: GearTrainParameters, settings: SweepSettings, values: list[float], pool: Workers,
                     state: dict | None = None,
                     progress: Callable[[int], None] | None = None) -> tuple[list[SweepPoint], dict]:
    """Continuation over values (serial), the independent part of each value on the pool; points and final state."""
    stepper = MeshStepper(params)
    if state is not None:
        stepper.set_state(state)
    tally = _Tally(progress, lambda _: 1)
    for v in values:
        stepper = set_parameter(stepper, settings.name, float(v))
        tally.add(pool.submit(finish_value, continue_value(stepper, settings, float(v))))
    return tally.results(), stepper.get_state()


def run_segment(params: GearTrainParameters, settings: SweepSettings, values: list[float],
                state: dict | None = None, progress: Callable[[int], None] | None = None) -> tuple[list[SweepPoint], dict]:
    """Continuation over values, all in this process; returns the points and the final state."""
    return run_continuation(params, settings, values, Workers(1), state, progress)


def _segment_job(args: tuple) -> list[SweepPoint]:
    params, settings, values = args
    return run_segment(params, settings, values)[0]


def split(values: list[float], parts: int) -> list[list[float]]:
    parts = max(1, min(parts, len(values)))
    bounds = np.linspace(0, len(values), parts + 1).round().astype(int)
    return [values[bounds[i]: bounds[i + 1]] for i in range(parts)]


def orbit_diagram(params: GearTrainParameters, settings: SweepSettings, values: list[float], workers: int = 1,
                  scheduler: str | None = None, progress: Callable[[int], None] | None = None,
                  initial_state: dict | None = None, segments: bool = False,
                  pool: Workers | None = None) -> tuple[list[SweepPoint], dict | None]:
    """The orbit (bifurcation) diagram of one parameter by continuation; returns the points in value order
    and the final state (None for segments).

    ``pool`` (open) is used instead of ``workers``/``scheduler`` where given. With ``segments`` the
    values are split into one segment per worker, each from the configured initial state.

    See also: :func:`regime_map` (two parameters), :func:`..sections.poincare_section`,
    :func:`..sections.lyapunov`, :func:`..motion.classify`.
    """
    sweepable(settings.name)
    if pool is None:
        with Workers(workers, scheduler) as own:
            return orbit_diagram(params, settings, values, progress=progress, initial_state=initial_state,
                                 segments=segments, pool=own)
    if not segments:
        return run_continuation(params, settings, values, pool, initial_state, progress)
    futures = [pool.submit(_segment_job, (params, settings, s)) for s in split(values, pool.size)]
    return [p for seg in _gather(futures, progress, len) for p in seg], None


def regime_map(rows: list[GearTrainParameters], settings: SweepSettings, values: list[float], pool: Workers,
               progress: Callable[[int], None] | None = None) -> list[list[SweepPoint]]:
    """One continuation over values per row of parameters, from the configured initial state; rows side by side."""
    sweepable(settings.name)
    futures = [pool.submit(_segment_job, (row, settings, values)) for row in rows]
    return _gather(futures, progress, len)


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
