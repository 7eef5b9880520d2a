"""Where the batch kernel's time goes: its vectorised passes against the per-lane control, measured.

Run: .venv/bin/python bench/bench_batch_breakdown.py [--size 16] [--seconds 0.25] [--repeats 7] [--extra 4]

The batch kernel (solver/batch_kernel.py) advances groups of four gearboxes in rounds: a vectorised
pass for the start of every lane's trial step (its accelerations and mesh state), one for the trial
steps (excitation, frozen-mode tables, RK4), one that takes the accepted ends, and between them each
lane's scalar control (the prediction of the step, the search for contact changes, the switches and
kicks, targets, Poincare events, the sample output). A copy of the module, written to
bench/generated/, runs each pass --extra more times per round on request; the passes only compute
from what is already there, so the results are unchanged (checked) and the time grows by --extra
times the pass's cost. What no pass accounts for is the control. The same gearboxes (bench_batch.py's
operating points), run one after another by MeshStepper (the single kernel), are timed in the same
rounds. Times are the thread's CPU time, best of --repeats, per lane trial step (a trial step of one
gearbox, RK4 from a start; the kernels count them alike).

The last line is the batch's bound if its control cost nothing: the single kernel's time per trial step
over the passes' time per lane trial step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from bench_batch import PAPER, operating_point
from bench_kernel_breakdown import load_generated_module

from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.solver import batch_kernel, structures
from gear_dynamics_ros.solver.batch import DIVERGENCE_LIMIT, MAX_SPLITS_PER_STEP, BatchStepper
from gear_dynamics_ros.solver.kernel import C_TRIALS
from gear_dynamics_ros.solver.stepper import MeshStepper

#: (name, the pass's call in _run_group); pass i runs config[3 + i] more times per round
PASSES = (
    ("start pass: accelerations and mesh state at the start", "        _start_pass(F)\n"),
    ("trial pass: excitation, frozen-mode tables, RK4, mesh state at the end", "        _trial_pass(F, I)\n"),
    ("accept pass: the accepted ends become the starts", "        _accept_pass(F)\n"),
)
#: the unpackings of config that take three fields; the copy's config has one more per pass
UNPACKED = ("    sub_steps, _, divergence_limit = config\n", "    sub_steps, max_splits, divergence_limit = config\n")


def breakdown_source() -> str:
    """batch_kernel.py with pass i of PASSES repeated config[3 + i] more times per round."""
    text = Path(batch_kernel.__file__).read_text()
    for line in UNPACKED:
        if text.count(line) != 1:
            sys.exit(f"bench_batch_breakdown: {line.strip()!r} is no longer one line of batch_kernel.py")
        names = [name.strip() for name in line.split("=")[0].split(",")]
        fields = ", ".join(f"config[{i}]" for i in range(3))
        text = text.replace(line, f"    {', '.join(names)} = {fields}\n", 1)
    for i, (name, line) in enumerate(PASSES):
        if text.count(line) != 1:
            sys.exit(f"bench_batch_breakdown: the pass {name!r} is no longer one call in batch_kernel.py: {line!r}")
        call = line.strip()
        text = text.replace(line, f"        for _again in range(config[{3 + i}]):\n            {call}\n{line}", 1)
    return text


def load_breakdown_kernel():
    return load_generated_module("batch_kernel_breakdown", breakdown_source())


def outputs(module, m: int, n: int) -> tuple:
    """The kernel's output arrays for m lanes of n samples (events: at most one per sample)."""
    nc, nst = module.NC, module.NST
    return (np.empty((m, n)), np.empty((m, n, nc)), np.empty((m, n, nc)), np.empty((m, n, nst)),
            np.empty((2, m, n, nst)), np.empty((m, n, nst), dtype=np.int64), np.empty((m, n)),
            np.empty((m, n, nc)), np.empty((m, n, nc)))


def run_batch(module, lanes, m: int, n: int, config: tuple) -> tuple[float, np.ndarray, int]:
    """CPU seconds of n samples of the m lanes from lanes (not changed), their samples, and their trial steps."""
    floats, ints = lanes[0].copy(), lanes[1].copy()
    out = outputs(module, m, n)
    with structures.lanes_vectorised():
        start = time.thread_time()
        module.advance(n, floats, ints, config, out)
        spent = time.thread_time() - start
    trials = ints.reshape(ints.shape[0], -1, module.LANES)[:, module.I_COUNT + C_TRIALS].reshape(-1)[:m].sum()
    return spent, out[1].copy(), int(trials)


def run_alone(steppers, states, n: int) -> tuple[float, int]:
    """CPU seconds of n samples of each stepper from its state in states, one after another, and their trials."""
    spent, trials = 0.0, 0
    for st, state in zip(steppers, states):
        st.set_state(state)
        st.reset_counters()
        start = time.thread_time()
        st.advance(n)
        spent += time.thread_time() - start
        trials += st.stats.trials
    return spent, trials


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=16, help="gearboxes in the batch (M)")
    parser.add_argument("--seconds", type=float, default=0.25, help="simulated span per gearbox per run, s")
    parser.add_argument("--repeats", type=int, default=7, help="rounds (best of them shown)")
    parser.add_argument("--extra", type=int, default=4, help="extra runs of the pass under test per round")
    args = parser.parse_args()
    m, n = args.size, round(args.seconds * 51200)
    params = [load_parameters([PAPER], operating_point(i, m)) for i in range(m)]
    batch = BatchStepper(params)
    batch.advance(2000)  # past the first samples' start-up
    lanes = (batch._lanes[0].copy(), batch._lanes[1].copy())
    alone = [MeshStepper(p) for p in params]
    for st in alone:
        st.sub_steps = batch.sub_steps
        st.advance(2000)
    states = [st.get_state() for st in alone]
    started = time.perf_counter()
    module = load_breakdown_kernel()
    base_config = (int(batch.sub_steps), MAX_SPLITS_PER_STEP, DIVERGENCE_LIMIT) + (0,) * len(PASSES)
    run_batch(module, lanes, m, 2, base_config)  # compiles it, or loads it from the cache
    print(f"# breakdown batch kernel loaded (or compiled) in {time.perf_counter() - started:.1f} s")

    def config_with(i: int, extra: int) -> tuple:
        return base_config[:3] + tuple(extra if j == i else 0 for j in range(len(PASSES)))

    _, x_base, trials = run_batch(module, lanes, m, n, base_config)
    for i, (name, _) in enumerate(PASSES):
        _, x, t = run_batch(module, lanes, m, n, config_with(i, 1))
        if not (np.array_equal(x, x_base) and t == trials):
            sys.exit(f"bench_batch_breakdown: repeating {name!r} changed the results; not timing")
    base, parts, single = [], [[] for _ in PASSES], []
    for _ in range(args.repeats):
        base.append(run_batch(module, lanes, m, n, base_config)[0])
        for i in range(len(PASSES)):
            parts[i].append(run_batch(module, lanes, m, n, config_with(i, args.extra))[0])
        spent, alone_trials = run_alone(alone, states, n)
        single.append(spent / alone_trials)
    total_ns = min(base) / trials * 1e9
    single_ns = min(single) * 1e9
    print(f"\nM = {m} gearboxes (bench_batch.py's operating points), {n} samples each at 51.2 kHz, "
          f"{batch.sub_steps} steps per sample: {trials} lane trial steps; CPU time best of {args.repeats}")
    print("\n| part | ns per lane trial step | share |")
    print("|---|---|---|")
    passes_ns = 0.0
    for i, (name, _) in enumerate(PASSES):
        ns = max(min(parts[i]) - min(base), 0.0) / args.extra / trials * 1e9
        passes_ns += ns
        print(f"| {name} | {ns:.0f} | {ns / total_ns:.0%} |")
    rest = total_ns - passes_ns
    print(f"| rest: each lane's scalar control, kicks, events, sample output | {rest:.0f} | {rest / total_ns:.0%} |")
    print(f"| **batch kernel, all** | **{total_ns:.0f}** | 100% |")
    print(f"| single kernel, the same gearboxes one after another, same rounds | {single_ns:.0f} | "
          f"{single_ns / total_ns:.0%} |")
    print(f"\nbatch x single: {single_ns / total_ns:.2f}; with the control free (the passes alone): "
          f"{single_ns / passes_ns:.2f}")


if __name__ == "__main__":
    main()
