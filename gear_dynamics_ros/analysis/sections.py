"""Poincare sections of the gear model and of reference systems with known answers.

The gear section is the stage-1 mesh phase 2 pi k (MODEL.md section 7): the
stepper steps to it exactly. For Lyapunov exponents the model is wrapped as a
:class:`~gear_dynamics_ros.analysis.motion.PoincareMap` whose state is the body
state (u, u') and whose observation is the mesh state (x, x'), so the rigid
rotation of the train (neutral, and invisible in x) does not enter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..model.parameters import GearTrainParameters
from ..solver.stepper import MeshStepper


@dataclass
class Section:
    """Poincare points of one run (dimensionless)."""

    tau: np.ndarray  # (n,)
    x: np.ndarray  # (n, coordinates)
    xdot: np.ndarray  # (n, coordinates)
    span: np.ndarray  # (coordinates,) range of each x over the sampled trajectory of the same stretch


def run_transient(stepper: MeshStepper, periods: float) -> None:
    """Integrate and discard ``periods`` stage-1 mesh periods."""
    if periods > 0:
        stepper.advance_periods(periods)


def poincare_section(stepper: MeshStepper, points: int) -> Section:
    """The next ``points`` Poincare events of the stepper (a few samples past the last one).

    See also: :func:`lyapunov`, :func:`..bifurcation.orbit_diagram`, :func:`..motion.zero_one_test`.
    """
    taus, xs, xds = [], [], []
    count = 0
    lo = np.full(stepper.train.num_coordinates, np.inf)
    hi = -lo
    while count < points:
        block = stepper.advance_periods(max(1.0, points - count) + 0.5)
        if block.diverged:
            raise RuntimeError(f"the state diverged at tau = {block.tau[-1]:.6g}")
        taus.append(block.poincare_tau)
        xs.append(block.poincare_x)
        xds.append(block.poincare_xdot)
        lo, hi = np.minimum(lo, block.x.min(axis=0)), np.maximum(hi, block.x.max(axis=0))
        count += len(block.poincare_tau)
    tau, x, xd = np.concatenate(taus), np.concatenate(xs), np.concatenate(xds)
    return Section(tau[:points], x[:points], xd[:points], hi - lo)


class StepperMap:
    """A MeshStepper seen as a Poincare map (one stage-1 mesh period per section)."""

    def __init__(self, stepper: MeshStepper, keep_sections: bool = False):
        self.stepper = stepper
        self._n = max(1, round(stepper.mesh_period / stepper.dtau_sample))
        self.sections: list[np.ndarray] = [] if keep_sections else None  # Poincare x met on the way

    def get_state(self) -> np.ndarray:
        return np.concatenate([self.stepper.u, self.stepper.v])

    def set_state(self, state: np.ndarray) -> None:
        nb_ = self.stepper.train.num_bodies
        full = self.stepper.get_state()
        full["u"], full["v"] = state[:nb_].copy(), state[nb_:].copy()
        del full["mode"]  # a displaced state: contact modes from its own displacements
        self.stepper.set_state(full)

    def next_section(self) -> np.ndarray:
        block = self.stepper.advance(self._n)
        if self.sections is not None and len(block.poincare_x):
            self.sections.append(block.poincare_x)
        return np.concatenate([block.x[-1], block.xdot[-1]])


#: switch window (fraction of a step) for the two trajectories of a Lyapunov estimate
LYAPUNOV_SWITCH_WINDOW = 0.0


@dataclass
class LyapunovReference:
    """The reference trajectory of a Lyapunov estimate, recorded so the perturbed twin can run elsewhere.

    Everything :func:`twin_exponent` needs: the stepper's settings and full state at the start, and what
    the reference map showed the estimate (its state before each section and its observation after).
    """

    params: GearTrainParameters
    sample_rate: float
    operating_point: tuple[float, float, float]  # xi, omega_m, backlash of the stepper at the start
    start: dict  # the stepper's get_state() at the start
    states: np.ndarray  # (periods + 2, 2 bodies) (u, u') at the start and after each section
    observed: np.ndarray  # (periods + 1, 2 coordinates) (x, x') at the end of each section
    sections: np.ndarray  # (n, coordinates) Poincare x met on the way
    mesh_period: float  # stage-1 mesh period, tau
    section_tau: float  # one section of the map: a whole number of samples, close to one mesh period
    periods: int


class _RecordedMap:
    """A recorded reference replayed as a PoincareMap: the same numbers, in the order they were met."""

    def __init__(self, ref: LyapunovReference):
        self.ref, self.k = ref, 0

    def get_state(self) -> np.ndarray:
        return self.ref.states[self.k].copy()

    def set_state(self, state: np.ndarray) -> None:  # pragma: no cover - the estimate never moves its reference
        raise AssertionError("a recorded reference cannot be displaced")

    def next_section(self) -> np.ndarray:
        self.k += 1
        return self.ref.observed[self.k - 1].copy()


def record_reference(stepper: MeshStepper, periods: int) -> LyapunovReference:
    """Advance the stepper as the reference of a Lyapunov estimate does (periods + 1 sections), recording it."""
    start = stepper.get_state()
    window = stepper.switch_window
    stepper.switch_window = LYAPUNOV_SWITCH_WINDOW
    try:
        ref = StepperMap(stepper, keep_sections=True)
        states, observed = [ref.get_state()], []
        for _ in range(periods + 1):
            observed.append(ref.next_section())
            states.append(ref.get_state())
    finally:
        stepper.switch_window = window
    sections = np.concatenate(ref.sections) if ref.sections else np.empty((0, stepper.train.num_coordinates))
    return LyapunovReference(stepper.params, stepper.sample_rate, (stepper.xi, stepper.omega_m, stepper.backlash),
                             start, np.array(states), np.array(observed), sections,
                             stepper.mesh_period, ref._n * stepper.dtau_sample, periods)


def twin_exponent(ref: LyapunovReference, d0: float = 1e-7) -> float:
    """Largest Lyapunov exponent per stage-1 mesh period: a twin of the recorded reference, displaced by d0."""
    from .motion import lyapunov_two_trajectories

    twin = MeshStepper(ref.params, ref.sample_rate)
    twin.xi, twin.omega_m, twin.backlash = ref.operating_point
    twin.set_state(ref.start)
    # Each decision to kick rather than cut at a contact change moves the result by the kick's truncation
    # error, far above d0 at the default window: with every change located, the map is smooth.
    twin.switch_window = LYAPUNOV_SWITCH_WINDOW
    lam_per_section = lyapunov_two_trajectories(_RecordedMap(ref), StepperMap(twin), ref.periods, d0)
    return lam_per_section * ref.mesh_period / ref.section_tau


def lyapunov(stepper: MeshStepper, periods: int, d0: float = 1e-7) -> tuple[float, np.ndarray]:
    """Largest Lyapunov exponent per stage-1 mesh period, from the stepper's current state.

    The stepper itself is the reference, advanced by periods + 1 sections (its Poincare points on the way
    are returned too); a twin built from the same parameters carries the perturbed trajectory. The two
    halves are :func:`record_reference` and :func:`twin_exponent`, which may run in other processes.

    See also: :func:`..motion.lyapunov_two_trajectories` (the method, for any Poincare map),
    :func:`poincare_section`.
    """
    ref = record_reference(stepper, periods)
    return twin_exponent(ref, d0), ref.sections


# ----------------------------------------------------------------------------- reference systems


@nb.njit(cache=True)
def _duffing_period(state, delta, alpha, beta, gamma, omega, steps):
    """RK4 over one forcing period of x'' + delta x' + alpha x + beta x^3 = gamma cos(omega t)."""
    x, v, t = state[0], state[1], state[2]
    h = 2.0 * math.pi / omega / steps
    for _ in range(steps):
        k1x = v
        k1v = gamma * math.cos(omega * t) - delta * v - alpha * x - beta * x ** 3
        x2, v2 = x + 0.5 * h * k1x, v + 0.5 * h * k1v
        k2x = v2
        k2v = gamma * math.cos(omega * (t + 0.5 * h)) - delta * v2 - alpha * x2 - beta * x2 ** 3
        x3, v3 = x + 0.5 * h * k2x, v + 0.5 * h * k2v
        k3x = v3
        k3v = gamma * math.cos(omega * (t + 0.5 * h)) - delta * v3 - alpha * x3 - beta * x3 ** 3
        x4, v4 = x + h * k3x, v + h * k3v
        k4x = v4
        k4v = gamma * math.cos(omega * (t + h)) - delta * v4 - alpha * x4 - beta * x4 ** 3
        x += h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        t += h
    state[0], state[1], state[2] = x, v, t


class DuffingMap:
    """Stroboscopic map of the forced Duffing oscillator (a system with known answers).

    Defaults are the double-well case x'' + 0.3 x' - x + x^3 = gamma cos(1.2 t):
    gamma = 0.20 period-1, 0.28 period-2, 0.29 period-4, 0.37 period-5, 0.50 chaotic.
    """

    def __init__(self, gamma: float, delta: float = 0.3, alpha: float = -1.0, beta: float = 1.0,
                 omega: float = 1.2, steps_per_period: int = 200, x0: float = 1.0, v0: float = 0.0):
        self.params = (delta, alpha, beta, gamma, omega, steps_per_period)
        self.state = np.array([x0, v0, 0.0])

    def get_state(self) -> np.ndarray:
        return self.state[:2].copy()

    def set_state(self, state: np.ndarray) -> None:
        self.state[:2] = state

    def next_section(self) -> np.ndarray:
        _duffing_period(self.state, *self.params)
        return self.state[:2].copy()

    def points(self, transient: int, n: int) -> np.ndarray:
        for _ in range(transient):
            self.next_section()
        return np.array([self.next_section() for _ in range(n)])


class LogisticMap:
    """x -> r x (1 - x): r = 3.2 period-2, 3.5 period-4, 3.83 period-3, 4 chaotic with lambda = ln 2."""

    def __init__(self, r: float, x0: float = 0.3):
        self.r = r
        self.x = np.array([x0])

    def get_state(self) -> np.ndarray:
        return self.x.copy()

    def set_state(self, state: np.ndarray) -> None:
        self.x = np.asarray(state, dtype=float).copy()

    def next_section(self) -> np.ndarray:
        self.x = self.r * self.x * (1.0 - self.x)
        return self.x.copy()

    def points(self, transient: int, n: int) -> np.ndarray:
        for _ in range(transient):
            self.next_section()
        return np.array([self.next_section() for _ in range(n)])
