"""Where the located kernel's time goes: its cost per RK4 step, part by part, measured.

Run: .venv/bin/python bench/bench_kernel_breakdown.py [--seconds 1.0] [--repeats 7] [--extra 8]

Each part of a located step that only computes from what is already there (evaluating the
right-hand side at the start, the excitation with the frozen-mode tables, the RK4 stages, the mesh
state at the end, the mesh accelerations, the prediction of the step, the search for contact
changes at the end, the sample output) is done --extra more times in a copy of kernel.py, one part
at a time; the results are unchanged (checked), the time grows by --extra times that part's cost.
So part cost = (time with the part repeated - time without) / (--extra x calls of the part), and
what no part accounts for (control flow, contact switches with their kicks, copies) is the rest.
All runs alternate within each round on the paper case at 51.2 kHz; times are the thread's CPU
time, best of --repeats, which other processes on the machine disturb least. The plain step of
bench_rk4_floor.py's specialised floor (RK4 on g(x), nothing else) is timed in the same rounds.

Then the same copy runs with parts switched off, each run adding one to the last: without the
contact handling (no prediction, no search for changes, so no switches or kicks: the modes stay
those of the start, the motion is wrong, the cost of the rest right); without Poincare events as
well; and without the mesh states only the contact handling reads. What is left is the step the
located scheme integrates between contact changes, timed against bench_rk4_floor.py's specialised
frozen-mode floor, the same arithmetic written lean, in the same rounds.

The copy is written to bench/generated/ (numba caches it there; the first run compiles it, a few
minutes).
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.solver import kernel
from gear_dynamics_ros.solver.stepper import MeshStepper

PAPER = ROOT / "config" / "paper.yaml"
#: (name, statement in kernel.py to repeat, what it is called per: "trial", "step" or "sample")
PARTS = (
    ("right-hand side at the start (k1)", "    rhs_frozen(w, W_U, W_V, W_K1, pre, ps, model)\n", "step"),
    ("mesh accelerations at the start", "    mesh_accel(w, W_K1, ex, ps, mx, XDD0)\n", "step"),
    ("prediction of the step", "    hs = _predicted_step(h, h_nom, b, window, mode, mx)\n", "step"),
    ("excitation and frozen-mode tables, middle and end",
     "            _excite_frozen(cs, CE, SE, model[1], model[0], act, off, ex, pre, pe, True)\n", "trial"),
    ("RK4 stages 2-4 and the update", "        rk4(hs, w, ex, pre, ps, pe, model, b, True, True)\n", "trial"),
    ("mesh state at the end", "        mesh_state(w, W_NEW_U, W_NEW_V, ex, pe, mx, X1, mx, XD1)\n", "trial"),
    ("contact changes at the end", "        frac, which = _changes_at_end(hs, state, model, config, work, pe)\n", "trial"),
    ("sample output", "        if not _write_sample(k, state, config, work, out):\n", "sample"),
)
FIRST_REPEAT_FLAG = kernel.NUM_FLAGS
#: set: no prediction of the step and no search for contact changes at its end, so no switches and no kicks
#: (the modes stay those of the start: the motion is wrong, the cost of everything else is right)
NO_CONTACTS_FLAG = FIRST_REPEAT_FLAG + len(PARTS)
#: set: no Poincare events, so no steps cut at them and no event records (the cost of everything else is right)
NO_EVENTS_FLAG = NO_CONTACTS_FLAG + 1
EVENT_TEST = "\n        is_event = t_ev <= target\n"
#: set: nor the mesh states only the contact handling reads (the start's mesh accelerations, the end's mesh
#: state), so what is left is the step the located scheme integrates between contact changes
NO_MESH_STATES_FLAG = NO_EVENTS_FLAG + 1
MESH_STATE_CALLS = ("\n    mesh_accel(w, W_K1, ex, ps, mx, XDD0)\n",
                    "\n        mesh_state(w, W_NEW_U, W_NEW_V, ex, pe, mx, X1, mx, XD1)\n")
#: the calls the contact flag skips, and what stands in for them
CONTACT_CALLS = (
    ("\n    hs = _predicted_step(h, h_nom, b, window, mode, mx)\n", "hs = h"),
    ("\n        frac, which = _changes_at_end(hs, state, model, config, work, pe)\n", "frac, which = 1.0, -1"),
)
#: the runs with parts switched off, each adding one to the last: (what is off, the flags set)
SWITCHED_OFF = (
    ("contact handling", (NO_CONTACTS_FLAG,)),
    ("contact handling and Poincare events", (NO_CONTACTS_FLAG, NO_EVENTS_FLAG)),
    ("contact handling, Poincare events and mesh states", (NO_CONTACTS_FLAG, NO_EVENTS_FLAG, NO_MESH_STATES_FLAG)),
)


def _switchable(text: str, line: str, flag: int, stand_in: str | None = None) -> str:
    """text with the statement line (one of kernel.py's, newline before and after) run only while
    flags[flag] is 0; while it is set, stand_in runs instead (if given)."""
    if text.count(line) != 1:
        sys.exit(f"bench_kernel_breakdown: {line.strip()!r} is no longer one statement of kernel.py")
    indent = re.match(r" *", line[1:]).group(0)
    if stand_in is None:
        guarded = f"\n{indent}if not flags[{flag}]:\n{indent}    {line.strip()}\n"
    else:
        guarded = f"\n{indent}if flags[{flag}]:\n{indent}    {stand_in}\n{indent}else:\n{indent}    {line.strip()}\n"
    return text.replace(line, guarded, 1)


def breakdown_source() -> str:
    """kernel.py with each part of PARTS repeated flags[FIRST_REPEAT_FLAG + i] more times."""
    text = Path(kernel.__file__).read_text()
    text = text.replace(f"NUM_FLAGS = {kernel.NUM_FLAGS}\n", f"NUM_FLAGS = {NO_MESH_STATES_FLAG + 1}\n", 1)
    for i, (name, line, _) in enumerate(PARTS):
        if text.count(line) != 1:
            sys.exit(f"bench_kernel_breakdown: the part {name!r} is no longer one statement of kernel.py: {line!r}")
        indent = re.match(r" *", line).group(0)
        flags = "work[7]" if "_write_sample" in line else "flags"
        call = line.strip()
        if call.startswith("if not "):  # the sample output: repeat the call, keep the test
            repeat = f"{indent}for _again in range({flags}[{FIRST_REPEAT_FLAG + i}]):\n{indent}    {call[7:-1]}\n"
        else:
            repeat = f"{indent}for _again in range({flags}[{FIRST_REPEAT_FLAG + i}]):\n{indent}    {call}\n"
        text = text.replace(line, repeat + line, 1) if not call.startswith("hs =") else text.replace(
            line, line + f"{indent}for _again in range({flags}[{FIRST_REPEAT_FLAG + i}]):\n"
                         f"{indent}    hs = _predicted_step(h, h_nom, b, window, mode, mx)\n", 1)
    for line, stand_in in CONTACT_CALLS:
        text = _switchable(text, line, NO_CONTACTS_FLAG, stand_in)
    if text.count(EVENT_TEST) != 1:
        sys.exit(f"bench_kernel_breakdown: {EVENT_TEST.strip()!r} is no longer one statement of kernel.py")
    text = text.replace(EVENT_TEST, f"{EVENT_TEST[:-1]} and not work[7][{NO_EVENTS_FLAG}]\n", 1)
    for line in MESH_STATE_CALLS:
        text = _switchable(text, line, NO_MESH_STATES_FLAG)
    return text


def load_generated_module(name: str, text: str):
    """text as the module name, written to bench/generated/ (rewritten only when it changed, so that numba's
    cache beside it stays valid) and imported."""
    folder = ROOT / "bench" / "generated"
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def load_breakdown_kernel():
    return load_generated_module("kernel_breakdown", breakdown_source())


def run(module, st: MeshStepper, n: int, repeats_of: dict[int, int]) -> tuple[float, np.ndarray, np.ndarray]:
    """CPU seconds of n samples from the stepper's initial state with the breakdown kernel, the samples and the
    counters."""
    st.reset()
    work = module.empty_work()
    for i, extra in repeats_of.items():
        work[7][FIRST_REPEAT_FLAG + i] = extra
    counters = np.zeros(5, dtype=np.int64)
    pending = np.zeros(1 + 2 * module.NM, dtype=np.int64)
    nc, nst = st.train.num_coordinates, st.params.num_stages
    state = (st.tau, st.sample_index, st.u, st.v, st.phase, st._c, st._s, st.turns, st.mode, st._act, st._off)
    config = (int(st.sub_steps), float(st.dtau_sample), int(st._method), float(st.backlash), float(st._window_tau()),
              64, 1e6)
    max_ev = int(n * st.dtau_sample / st.mesh_period) + 2
    out = (np.empty(n), np.empty((n, nc)), np.empty((n, nc)), np.empty((n, nst)), np.empty((2, n, nst)),
           np.empty((n, nst), dtype=np.int64), np.empty(max_ev), np.empty((max_ev, nc)), np.empty((max_ev, nc)))
    start = time.thread_time()
    done, _, _ = module.advance(n, state, st._model(), config, work, out, counters, pending)
    return time.thread_time() - start, out[1][:done].copy(), counters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated span per run, s")
    parser.add_argument("--repeats", type=int, default=7, help="rounds (best of them shown)")
    parser.add_argument("--extra", type=int, default=8, help="extra evaluations of the part under test")
    args = parser.parse_args()
    st = MeshStepper(load_parameters([PAPER]))
    n = round(args.seconds * st.sample_rate)
    started = time.perf_counter()
    module = load_breakdown_kernel()
    run(module, st, 2, {})
    print(f"# breakdown kernel loaded (or compiled) in {time.perf_counter() - started:.1f} s")
    from bench_rk4_floor import SpecialisedRK4  # the specialised plain-RK4 floor, timed the same way

    plain = SpecialisedRK4(st)
    plain.run(2)
    frozen_plain = SpecialisedRK4(st, frozen=True)
    frozen_plain.run(2)

    def floor_ns_per_step(floor) -> float:
        floor.reset(st)
        start = time.thread_time()
        floor.run(n)
        return (time.thread_time() - start) / (n * floor.sub_steps) * 1e9

    _, x_base, counters = run(module, st, n, {})
    for i, (name, _, _) in enumerate(PARTS):
        _, x, c = run(module, st, n, {i: 1})
        if not (np.array_equal(x, x_base) and np.array_equal(c, counters)):
            sys.exit(f"bench_kernel_breakdown: repeating {name!r} changed the results; not timing")
    calls = {"trial": counters[kernel.C_TRIALS], "step": counters[kernel.C_STEPS], "sample": n}
    trials = int(counters[kernel.C_TRIALS])
    off_flags = [{flag - FIRST_REPEAT_FLAG: 1 for flag in flags} for _, flags in SWITCHED_OFF]
    off_trials = []
    for (what, _), flags in zip(SWITCHED_OFF, off_flags):
        _, x, c = run(module, st, n, flags)
        if len(x) != n or c[kernel.C_KICKS] != 0:
            sys.exit(f"bench_kernel_breakdown: the run without {what} stopped early or switched a contact")
        off_trials.append(int(c[kernel.C_TRIALS]))
    base, parts, floor, frozen_floor = [], [[] for _ in PARTS], [], []
    off_times = [[] for _ in SWITCHED_OFF]
    for _ in range(args.repeats):
        base.append(run(module, st, n, {})[0])
        for i in range(len(PARTS)):
            parts[i].append(run(module, st, n, {i: args.extra})[0])
        floor.append(floor_ns_per_step(plain))
        frozen_floor.append(floor_ns_per_step(frozen_plain))
        for times, flags in zip(off_times, off_flags):
            times.append(run(module, st, n, flags)[0])
    (frozen, smooth, lean), (frozen_trials, smooth_trials, bare_trials) = off_times, off_trials
    t0 = min(base)
    total_ns = t0 / trials * 1e9
    print(f"\npaper case, {n} samples at 51.2 kHz, {st.sub_steps} steps per sample: {trials} RK4 steps "
          f"({counters[kernel.C_STEPS]} accepted), {counters[kernel.C_KICKS]} kicks; CPU time best of {args.repeats}")
    print("\n| part | calls per RK4 step | ns per RK4 step | share |")
    print("|---|---|---|---|")
    accounted = 0.0
    for i, (name, _, per) in enumerate(PARTS):
        per_call = max(min(parts[i]) - t0, 0.0) / (args.extra * calls[per])
        ns = per_call * calls[per] / trials * 1e9
        accounted += ns
        print(f"| {name} | {calls[per] / trials:.3f} | {ns:.0f} | {ns / total_ns:.0%} |")
    rest = total_ns - accounted
    print(f"| rest: control flow, contact switches and kicks, copies | - | {rest:.0f} | {rest / total_ns:.0%} |")
    print(f"| **located kernel, all** | 1 | **{total_ns:.0f}** | 100% |")
    print(f"| specialised plain-RK4 floor (bench_rk4_floor.py), same rounds | 1 | {min(floor):.0f} | "
          f"{min(floor) / total_ns:.0%} |")
    frozen_ns = min(frozen) / frozen_trials * 1e9
    print("\n| the located kernel without its contact handling, same rounds | RK4 steps | ns per RK4 step | "
          "of the whole kernel's |")
    print("|---|---|---|---|")
    print(f"| no prediction, no search for changes, no switches or kicks (modes frozen: the motion wrong, the rest's "
          f"cost right) | {frozen_trials} | {frozen_ns:.0f} | {frozen_ns / total_ns:.0%} |")
    print(f"| so the contact handling in place, per RK4 step of the real run | - | "
          f"{min(base) * 1e9 / trials - frozen_ns * frozen_trials / trials:.0f} | "
          f"{1 - frozen_ns * frozen_trials / (min(base) * 1e9):.0%} |")
    smooth_ns = min(smooth) / smooth_trials * 1e9
    print(f"| no contact handling and no Poincare events (no steps cut at them, no event records) | {smooth_trials} | "
          f"{smooth_ns:.0f} | {smooth_ns / total_ns:.0%} |")
    print(f"| so the events in place, per RK4 step of the run without contact handling | - | "
          f"{frozen_ns - smooth_ns * smooth_trials / frozen_trials:.0f} | "
          f"{(min(frozen) - min(smooth)) / (min(base)):.0%} |")
    bare_ns = min(lean) / bare_trials * 1e9
    print(f"| and without the mesh states only the contact handling reads (the start's mesh accelerations, the end's "
          f"mesh state) | {bare_trials} | {bare_ns:.0f} | {bare_ns / total_ns:.0%} |")
    print(f"| specialised frozen-mode RK4 floor (bench_rk4_floor.py), same rounds | - | {min(frozen_floor):.0f} | "
          f"{min(frozen_floor) / total_ns:.0%} |")
    print(f"\nreal-time factor at 51.2 kHz from the kernel's CPU time: {args.seconds / t0:.2f}")


if __name__ == "__main__":
    main()
