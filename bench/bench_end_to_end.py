"""End-to-end real-time factor: the simulate command as a user runs it, start-up cancelled.

Run: .venv/bin/python bench/bench_end_to_end.py [--repeats 3] [--long 4.2] [--short 0.2]

The wall time of `gear-dynamics simulate --config config/paper.yaml --duration LONG --sample-rate
51200` minus that of the same command with `--duration SHORT` (interpreter start, imports, the
cached kernels' load, the transient and the error probe cancel) gives LONG - SHORT simulated
seconds. The two commands alternate, each round one of each; the real-time factor is
(LONG - SHORT) / (median of the rounds' differences). Each command is a fresh process. Each
round also shows the real-time factor the LONG command's summary reports for its own run
(transient and record over their wall time): free of the start-up, whose spread from round to
round on a shared host can exceed the difference itself, it is the steadier figure of the two.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CLI = Path(sys.executable).with_name("gear-dynamics")


def wall(duration: float) -> tuple[float, str]:
    cmd = [str(CLI), "simulate", "--config", str(ROOT / "config" / "paper.yaml"), "--duration", str(duration),
           "--sample-rate", "51200"]
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - t
    if done.returncode != 0:
        raise SystemExit(f"bench_end_to_end: {' '.join(cmd)} failed: {done.stderr.strip().splitlines()[-1:]}")
    return elapsed, done.stdout


def in_run_factor(summary: str) -> float:
    """The real-time factor the command's summary reports for its own run (transient and record, no start-up)."""
    found = re.search(r"real-time factor ([0-9.]+)", summary)
    if found is None:
        raise SystemExit(f"bench_end_to_end: no real-time factor in the command's summary: {summary!r}")
    return float(found.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long", type=float, default=4.2)
    ap.add_argument("--short", type=float, default=0.2)
    args = ap.parse_args()
    print(f"# end to end: gear-dynamics simulate --config config/paper.yaml --sample-rate 51200, --duration "
          f"{args.long} minus --duration {args.short}, {os.cpu_count()} cores")
    wall(args.short)  # page in the interpreter, packages and kernels once
    rows = []
    for r in range(args.repeats):
        long_wall, summary = wall(args.long)
        short_wall, _ = wall(args.short)
        rows.append((r + 1, long_wall, short_wall, long_wall - short_wall, in_run_factor(summary)))
    span = args.long - args.short
    print(f"\n| round | wall, {args.long} s (s) | wall, {args.short} s (s) | difference (s) | real-time factor "
          f"| the {args.long} s run's own real-time factor |")
    print("|---|---|---|---|---|---|")
    for r, lw, sw, d, own in rows:
        print(f"| {r} | {lw:.3f} | {sw:.3f} | {d:.3f} | {span / d:.1f} | {own:.2f} |")
    median = float(np.median([row[3] for row in rows]))
    print(f"\nreal-time factor, {span:g} simulated s over the median difference {median:.3f} s: {span / median:.1f}")
    print(f"the {args.long} s run's own real-time factor (its summary: transient and record over their wall time, "
          f"no start-up), median: {float(np.median([row[4] for row in rows])):.2f}")
    for line in summary.splitlines():
        if line.strip().startswith(("simulated", "integrator", "accuracy")):
            print(f"the {args.long} s run's summary: {line.strip()}")


if __name__ == "__main__":
    main()
