"""Is the real-time factor limited by numba? The kernel against a C transcription of itself.

Run: .venv/bin/python bench/bench_numba_vs_c.py [--seconds 1.0] [--repeats 9] [--cc gcc]

bench/c_transcription/advance.c follows kernel.advance statement by statement. This script
builds it with the C compiler twice (into a temporary folder, nothing is installed):

- ``C generic``: the same loops over the structure tables as the numba kernel, with restrict
  pointers, -O3 -march=native and fused multiply-add contraction;
- ``C specialised``: the same, with the paper train's structure (stage and planet counts, offsets)
  as compile-time constants, so gcc unrolls the loops over planets and meshes.

Before timing, each build must reproduce the numba kernel on five cases (paper, physical preset,
plain RK4, switch window 0, a chaotic operating point; calls of three sizes with a speed change
between them): the same number of steps, trial steps, located crossings and kicks, and samples
and Poincare events equal to round-off (the two compilers contract multiply-adds differently).
Then the paper case at the default step is timed, the variants alternated within each round,
so the machine's changes of speed touch them alike; best and median of --repeats rounds.

The package does not use the C code: it is a measurement of how much of the kernel's cost is
code generation (this ratio) and how much the located scheme's own arithmetic.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.solver import stepper as stepper_module
from gear_dynamics_ros.solver.stepper import MeshStepper, SampleBlock

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "bench" / "c_transcription" / "advance.c"
PAPER = ROOT / "config" / "paper.yaml"
PHYSICAL = ROOT / "config" / "physical.yaml"
SAMPLE_RATE = 51200.0
FLAGS = ["-O3", "-march=native", "-ffp-contract=fast", "-fno-math-errno", "-fPIC", "-shared"]

PLAIN_ROW = "C spec., plain"

CASES = {
    "paper": (PAPER, []),
    "physical preset": (PHYSICAL, []),
    "plain RK4": (PAPER, ["contact_method=plain"]),
    "switch window 0": (PAPER, ["switch_window=0"]),
    "chaotic (xi 0.03, omega_m 1.5)": (PAPER, ["xi=0.03", "omega_m=1.5"]),
}


def structure_header(st: MeshStepper) -> str:
    """structure.h for -DSPEC: the train's tables as constants."""
    def table(name, a):
        return f"static const int64_t {name}[{len(a)}] = {{{', '.join(str(int(x)) for x in a)}}};"
    return "\n".join([
        f"#define NST {st.params.num_stages}",
        f"#define NM {st._num_meshes}",
        f"#define NB {st.u.shape[0]}",
        f"#define NC {st.train.num_coordinates}",
        table("BO", st._body_offset), table("PL", st._planets), table("MO", st._mesh_offset),
        table("MS", st._mesh_stage), "",
    ])


def build(cc: str, folder: Path, name: str, extra: list[str]) -> ctypes.CDLL:
    out = folder / f"lib{name}.so"
    subprocess.run([cc, *FLAGS, *extra, "-I", str(folder), "-o", str(out), str(SOURCE), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.advance_c.restype = ctypes.c_int64
    return lib


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    if not a.flags.c_contiguous:
        raise ValueError(f"array of shape {a.shape} is not C-contiguous")
    return ctypes.c_void_p(a.ctypes.data)


def advance_c(lib: ctypes.CDLL, st: MeshStepper, n_samples: int) -> SampleBlock:
    """MeshStepper.advance with the C transcription in place of kernel.advance (same state arrays)."""
    nc, nst = st.train.num_coordinates, st.params.num_stages
    out_tau, out_x, out_xd = np.empty(n_samples), np.empty((n_samples, nc)), np.empty((n_samples, nc))
    max_ev = int(n_samples * st.dtau_sample / st.mesh_period) + 2
    ev_tau, ev_x, ev_xd = np.empty(max_ev), np.empty((max_ev, nc)), np.empty((max_ev, nc))
    out_phase, out_cs = np.empty((n_samples, nst)), np.empty((2, n_samples, nst))
    out_turns = np.empty((n_samples, nst), dtype=np.int64)
    shaft = st._shaft if st._shaft.size else np.zeros((1, 2))
    ret = np.zeros(2, dtype=np.int64)
    w = st._work
    i64, f64, p = ctypes.c_int64, ctypes.c_double, _ptr
    done = lib.advance_c(
        i64(n_samples), i64(st.sub_steps), f64(st.dtau_sample), p(st.sample_index), p(st.tau), p(st.u), p(st.v),
        p(st.phase), p(st._c), p(st._s), p(st.mode), p(st._act), p(st._off), i64(st._method), f64(st._backlash),
        p(st._mesh), p(st._mesh_stage), p(st._omega), p(st._minv), p(st._acc0), p(st._body_offset), p(st._planets),
        p(st._mesh_offset), p(shaft), i64(nst), i64(st._num_meshes), i64(st.u.shape[0]), i64(nc),
        p(w["ex"]), p(w["w"]), p(w["wx"]), p(w["cm"]), p(w["sm"]), p(w["ce"]), p(w["se"]), p(w["pre"]),
        p(st._counters), i64(stepper_module.MAX_SPLITS_PER_STEP), p(out_tau), p(out_x), p(out_xd),
        p(ev_tau), p(ev_x), p(ev_xd), i64(max_ev), f64(stepper_module.DIVERGENCE_LIMIT),
        p(st.turns), p(out_phase), p(out_turns), p(st._fault),
        f64(st._window_tau()),
        p(st._kick_dir), p(st._kick_damp), p(st._ex_valid), p(out_cs), p(st._pending), p(ret))
    if done < 0:
        raise ValueError("train too large for the C transcription (at most 8 stages and 64 meshes)")
    n_ev = int(ret[0])
    st._sync_stats()
    return SampleBlock(out_tau, out_x, out_xd, ev_tau[:n_ev], ev_x[:n_ev], ev_xd[:n_ev], phase=out_phase,
                       turns=out_turns, cos_phase=out_cs[0], sin_phase=out_cs[1]).head(int(done))


def check_agreement(libs: dict[str, ctypes.CDLL]) -> bool:
    """Each C build against the numba kernel on CASES; True if all agree."""
    ok = True
    print("agreement with the numba kernel (7777 samples in calls of 3000, 777, 4000; omega_m +1 % between):")
    for case, (preset, assignments) in CASES.items():
        params = load_parameters([preset], assignments)
        for name, lib in libs.items():
            if name.endswith("specialised") and preset != PAPER:
                continue  # built for the paper train's structure
            a, b = MeshStepper(params), MeshStepper(params)
            xa, xb, ea, eb = [], [], [], []
            for n in (3000, 777, 4000):
                ba, bb = a.advance(n), advance_c(lib, b, n)
                xa += [ba.x, ba.xdot]
                xb += [bb.x, bb.xdot]
                ea += [ba.poincare_x, ba.poincare_xdot]
                eb += [bb.poincare_x, bb.poincare_xdot]
                a.omega_m = b.omega_m = a.omega_m * 1.01
            same_counts = a._counters.tolist() == b._counters.tolist()
            shapes = [x.shape for x in xa + ea] == [x.shape for x in xb + eb]
            dx = max(float(np.abs(p - q).max()) for p, q in zip(xa + ea, xb + eb)) if shapes else np.inf
            agree = same_counts and shapes and dx <= 1e-9
            ok &= agree
            print(f"  {case:32s} {name:15s} counts {'equal' if same_counts else 'DIFFER'}, "
                  f"max |difference| {dx:.1e}  {'ok' if agree else 'MISMATCH'}")
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated span per timed run, s")
    parser.add_argument("--repeats", type=int, default=9, help="timed rounds (best and median shown)")
    parser.add_argument("--cc", default=os.environ.get("CC", "gcc"), help="C compiler")
    args = parser.parse_args()
    if shutil.which(args.cc) is None:
        sys.exit(f"bench_numba_vs_c: C compiler {args.cc!r} not found (--cc or CC)")

    paper = MeshStepper(load_parameters([PAPER], []))
    paper.advance(2)  # compile or load the cached numba kernel
    with tempfile.TemporaryDirectory(prefix="gear_dynamics_c_") as tmp:
        folder = Path(tmp)
        (folder / "structure.h").write_text(structure_header(paper))
        libs = {"C generic": build(args.cc, folder, "generic", []),
                "C specialised": build(args.cc, folder, "specialised", ["-DSPEC"])}
        if not check_agreement(libs):
            sys.exit("bench_numba_vs_c: the C transcription no longer matches kernel.advance; not timing it")

        n = round(args.seconds * SAMPLE_RATE)
        runners = {"numba kernel": None, **libs, PLAIN_ROW: libs["C specialised"]}
        steppers = {name: MeshStepper(load_parameters([PAPER], ["contact_method=plain"] if name == PLAIN_ROW else []))
                    for name in runners}
        walls: dict[str, list[float]] = {name: [] for name in runners}
        for _ in range(args.repeats):
            for name, lib in runners.items():
                st = steppers[name]
                st.reset()
                st._counters[:] = 0
                start = time.perf_counter()
                if lib is None:
                    st.advance(n)
                else:
                    advance_c(lib, st, n)
                walls[name].append(time.perf_counter() - start)

    simulated = n / SAMPLE_RATE
    base = np.array(walls["numba kernel"])
    print(f"\npaper case, default step h = {paper.step:.4f} tau ({paper.sub_steps} steps per sample), "
          f"{n} samples = {simulated:g} s at {SAMPLE_RATE:g} Hz, {args.repeats} rounds, one thread")
    print(f"{'':16s} {'real-time factor':>22s} {'ns per RK4 trial step':>22s} {'speed-up over numba':>22s}")
    print(f"{'':16s} {'best':>10s} {'median':>11s} {'best':>22s} {'best':>10s} {'median':>11s}")
    for name, t in walls.items():
        t = np.array(t)
        trials = int(steppers[name]._counters[1])
        print(f"{name:16s} {simulated / t.min():10.2f} {simulated / np.median(t):11.2f} "
              f"{t.min() / trials * 1e9:22.0f} {base.min() / t.min():10.2f} {np.median(base) / np.median(t):11.2f}")
    print(f"(compiler flags: {' '.join(FLAGS[:-2])}; target real-time factor 15. The last row is RK4 alone,")
    print(" no contact handling, at the same step: error 2.6e-3 against the reference, so not a usable setting;")
    print(" it shows what the located scheme's bookkeeping costs on top of the RK4 stages)")


if __name__ == "__main__":
    main()
