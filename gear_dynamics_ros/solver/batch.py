"""Many gearboxes of one train structure advanced in one call (the batch kernel, :mod:`.batch_kernel`).

``BatchStepper(params_list).advance(n)`` returns one :class:`.stepper.SampleBlock` per gearbox, each
what a :class:`.stepper.MeshStepper` of that parameter set gives alone at the batch's steps per sample
(the largest any member chose). Each gearbox keeps its own parameters, faults, speed and state;
``set(i, omega_m=..., xi=..., backlash=..., fault_severity=...)`` changes gearbox i between calls, as
the same assignments on its MeshStepper would. A gearbox that diverged is stopped: later calls give
it no samples, with ``diverged`` set.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..model.parameters import GearTrainParameters, ParameterError
from . import kernel, structures
from .stepper import DIVERGENCE_LIMIT, MAX_SPLITS_PER_STEP, MIN_SWITCH_WINDOW, MeshStepper, SampleBlock, StepperStats

#: the operating-point quantities set() changes (MeshStepper's properties of these names)
SETTABLE = ("omega_m", "xi", "backlash", "fault_severity")
#: lane state quantities kept by a member MeshStepper under these attribute names
_STATE = {"u": "u", "v": "v", "phase": "phase", "cos": "_c", "sin": "_s", "turns": "turns"}


class BatchStepper:
    """Gearboxes of one structure, one MeshStepper each for the tables and operating-point changes, their
    states integrated together in the batch kernel's lanes."""

    def __init__(self, params_list: list[GearTrainParameters], sample_rate: float | None = None):
        params_list = list(params_list)
        if not params_list:
            raise ParameterError("BatchStepper: no parameter sets; allowed: one or more")
        planets = tuple(params_list[0].planets)
        for i, p in enumerate(params_list):
            if tuple(p.planets) != planets:
                raise ParameterError(f"BatchStepper: gearbox {i} has planets {tuple(p.planets)} per stage, gearbox 0 "
                                     f"{planets}; a batch holds one train structure")
            if p.contact_method != "locate":
                raise ParameterError(f"BatchStepper: gearbox {i} has contact_method {p.contact_method!r}; "
                                     "allowed: 'locate'")
        self.members = [MeshStepper(p, sample_rate) for p in params_list]
        self._kernel = structures.batch_kernel_for(planets)
        self._lanes = self._kernel.empty_lanes(len(self.members))
        self.sub_steps = 0
        self._chosen = [st.sub_steps for st in self.members]  # each member's own choice
        for i in range(len(self.members)):
            self._field(i, "state")[...] = self._kernel.S_READY
            self._load(i)
        self._retune()

    def __len__(self) -> int:
        return len(self.members)

    def _field(self, i: int, name: str) -> np.ndarray:
        return self._kernel.lane_field(self._lanes, i, name)

    # ------------------------------------------------------------------ lanes <-> members

    def _load(self, i: int) -> None:
        """Gearbox i's state and model tables from its member into its lane."""
        st, f = self.members[i], self._field
        for name, attr in _STATE.items():
            f(i, name)[...] = getattr(st, attr)
        f(i, "mode")[...], f(i, "act")[...], f(i, "off")[...] = st.mode, st._act, st._off
        f(i, "tau")[...], f(i, "sample_index")[...] = st.tau[0], st.sample_index[0]
        f(i, "pending")[...] = st._pending
        f(i, "ex_valid")[...] = f(i, "ex_valid") * st._ex_valid[0]  # the member zeroes it where the start changed
        mesh, omega, minv, acc0, shaft, fault, kick_dir, kick_damp = st._model()
        f(i, "mesh")[...], f(i, "fault")[...], f(i, "shaft")[...] = mesh.T, fault.T, shaft.T
        f(i, "omega")[...], f(i, "minv")[...], f(i, "acc0")[...] = omega, minv, acc0
        f(i, "kick_dir")[...], f(i, "kick_damp")[...] = kick_dir, kick_damp
        f(i, "dtau_sample")[...], f(i, "backlash")[...] = st.dtau_sample, st.backlash
        f(i, "window")[...] = max(st.switch_window, MIN_SWITCH_WINDOW) * st.dtau_sample / max(self.sub_steps, 1)

    def _store(self, i: int) -> None:
        """Gearbox i's lane into its member: the state, the pending early switches with the state before them,
        and the start's excitation, so that the member's setters and probes see what its own run would."""
        st, f = self.members[i], self._field
        for name, attr in _STATE.items():
            setattr(st, attr, f(i, name).copy())
        st.tau, st.sample_index = np.array([float(f(i, "tau"))]), np.array([int(f(i, "sample_index"))])
        st._set_modes(f(i, "mode"))
        st._pending[:] = f(i, "pending")
        work = st._work
        work[2][kernel.W_EARLY_U], work[2][kernel.W_EARLY_V] = f(i, "early_u"), f(i, "early_v")
        work[0][work[-1][kernel.F_START]] = f(i, "ex_start")
        st._ex_valid[0] = f(i, "ex_valid")

    def set(self, i: int, **values: float) -> None:
        """Change gearbox i's operating point between calls (the names of SETTABLE), as its MeshStepper's
        setters do: early switches taken back, tables rebuilt, steps per sample chosen anew."""
        for name in values:
            if name not in SETTABLE:
                raise ParameterError(f"BatchStepper.set: {name!r} cannot be set; allowed: {', '.join(SETTABLE)}")
        self._store(i)
        st = self.members[i]
        for name, value in values.items():
            setattr(st, name, value)
        self._chosen[i] = st.sub_steps
        self._load(i)
        self._retune()

    def _retune(self) -> None:
        """The batch's steps per sample: the most any member chose. Where that changes, every lane takes back
        its early switches (their window was a fraction of the old step), as MeshStepper.tune does."""
        sub_steps, changed = max(self._chosen), max(self._chosen) != self.sub_steps
        for i, st in enumerate(self.members):
            if changed and self.sub_steps:
                self._store(i)
                st._take_back_early()
            st.sub_steps = sub_steps
        self.sub_steps = sub_steps
        if changed:
            for i in range(len(self.members)):
                self._load(i)

    # ------------------------------------------------------------------ stepping

    def advance(self, n_samples: int) -> list[SampleBlock]:
        """Advance every gearbox by n_samples output samples (may be 0); one block per gearbox."""
        whole = isinstance(n_samples, numbers.Integral) or (isinstance(n_samples, float) and n_samples.is_integer())
        if isinstance(n_samples, (bool, np.bool_)) or not whole or n_samples < 0:
            raise ValueError(f"n_samples = {n_samples!r}: allowed: a whole number >= 0")
        n, m = int(n_samples), len(self.members)
        k = self._kernel
        max_ev = max(int(n * st.dtau_sample * st.omega_m / (2.0 * math.pi)) + 2 for st in self.members)
        out = (np.empty((m, n)), np.empty((m, n, k.NC)), np.empty((m, n, k.NC)), np.empty((m, n, k.NST)),
               np.empty((2, m, n, k.NST)), np.empty((m, n, k.NST), dtype=np.int64), np.empty((m, max_ev)),
               np.empty((m, max_ev, k.NC)), np.empty((m, max_ev, k.NC)))
        started = structures.first_compile_note(k)
        with structures.lanes_vectorised():  # the first call compiles the kernel (or loads it from the cache)
            k.advance(n, *self._lanes, (int(self.sub_steps), MAX_SPLITS_PER_STEP, DIVERGENCE_LIMIT), out)
        if started is not None:
            structures.log_first_compile(k, started)
        blocks = []
        for i in range(m):
            done, n_ev, status = (int(self._field(i, name)) for name in ("done", "events", "status"))
            if status == kernel.STATUS_EVENT_OVERFLOW:  # cannot happen with max_ev above; fail loudly if it does
                raise RuntimeError("Poincare event buffer overflow")
            block = SampleBlock(out[0][i], out[1][i], out[2][i], out[6][i, :n_ev], out[7][i, :n_ev], out[8][i, :n_ev],
                                phase=out[3][i], turns=out[5][i], cos_phase=out[4][0, i], sin_phase=out[4][1, i])
            block = block.head(done)
            block.diverged = int(self._field(i, "state")) == k.S_DIVERGED
            blocks.append(block)
        return blocks

    @property
    def stats(self) -> list[StepperStats]:
        """Per gearbox: its steps, trials, located crossings, grazes and kicks since the start."""
        c = kernel
        return [StepperStats(steps=int(v[c.C_STEPS]), trials=int(v[c.C_TRIALS]), crossings=int(v[c.C_CROSSINGS]),
                             grazes=int(v[c.C_GRAZES]), kicks=int(v[c.C_KICKS]))
                for v in (self._field(i, "counters") for i in range(len(self.members)))]

    @property
    def rounds(self) -> list[int]:
        """Per gearbox: the rounds its lane group ran (each round, one trial step per lane that needed one)."""
        return [int(self._field(i, "counters")[self._kernel.C_ROUNDS]) for i in range(len(self.members))]
