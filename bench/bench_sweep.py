"""Sweep throughput: parameter values per minute, 800 transient + 100 recorded periods, 1 and 2 workers.

Run: .venv/bin/python bench/bench_sweep.py [--num 40] [--lyapunov-periods 0 400]
Both runs are made in one invocation, so their ratio is the speed-up on this machine. The continuation
itself runs serially (a parallel sweep gives the serial result); the workers take the per-value
Lyapunov twins and classifications, so they pay only where those are the work.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gear_dynamics_ros.analysis.bifurcation import SweepSettings, orbit_diagram, values_between
from gear_dynamics_ros.model.parameters import load_parameters

PAPER = Path(__file__).resolve().parents[1] / "config" / "paper.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--num", type=int, default=40, help="parameter values per sweep")
    parser.add_argument("--lyapunov-periods", type=int, nargs="+", default=[0, 400],
                        help="periods of the Lyapunov estimate per value, one table each (0: the 0-1 test)")
    args = parser.parse_args()
    params = load_parameters([PAPER])
    values = values_between(0.02, 0.12, args.num)
    orbit_diagram(params, SweepSettings("xi", 800, 100, "x_r1p1", 0), values[:1])  # load the compiled kernel
    for periods in args.lyapunov_periods:
        settings = SweepSettings("xi", 800, 100, "x_r1p1", periods)
        print(f"# sweep of xi over {args.num} values, 800 transient + 100 recorded periods, "
              f"Lyapunov periods {periods}")
        print("| workers | wall (s) | values per minute | speed-up |")
        print("|---|---|---|---|")
        base = None
        for workers in (1, 2):
            start = time.perf_counter()
            orbit_diagram(params, settings, values, workers=workers)
            wall = time.perf_counter() - start
            base = base or wall
            print(f"| {workers} | {wall:.2f} | {60 * args.num / wall:.0f} | {base / wall:.2f} |")
        print()

if __name__ == "__main__":
    main()
