"""``gear-dynamics``: the offline command line over the same core as the nodes."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .model.parameters import ParameterError, default_preset_path, load_parameters
from .solver.stepper import MeshStepper, SampleBlock

#: samples integrated per kernel call in offline runs (bounds memory of a call)
CHUNK_SAMPLES = 1 << 16


def _parameters(args: argparse.Namespace):
    files = args.config or [str(default_preset_path("paper"))]
    extra = {}
    if getattr(args, "sample_rate", None) is not None:
        extra["sample_rate"] = args.sample_rate
    if getattr(args, "transient_periods", None) is not None:
        extra["transient_periods"] = args.transient_periods
    return load_parameters(files, args.set, extra)


def run_simulation(stepper: MeshStepper, n_samples: int, transient_samples: int) -> SampleBlock:
    """Integrate a transient (discarded), then n_samples recorded samples."""
    left = transient_samples
    while left > 0:
        block = stepper.advance(min(left, CHUNK_SAMPLES))
        if block.diverged:
            raise RuntimeError(f"the state diverged during the transient at tau = {block.tau[-1]:.6g}")
        left -= len(block)
    parts: list[SampleBlock] = []
    left = n_samples
    while left > 0:
        block = stepper.advance(min(left, CHUNK_SAMPLES))
        parts.append(block)
        if block.diverged:
            raise RuntimeError(f"the state diverged at tau = {block.tau[-1]:.6g}")
        left -= len(block)
    if not parts:
        parts.append(stepper.advance(0))
    return SampleBlock(
        np.concatenate([p.tau for p in parts]),
        np.concatenate([p.x for p in parts]),
        np.concatenate([p.xdot for p in parts]),
        np.concatenate([p.poincare_tau for p in parts]),
        np.concatenate([p.poincare_x for p in parts]),
        np.concatenate([p.poincare_xdot for p in parts]),
    )


def _write_output(path: Path, stepper: MeshStepper, block: SampleBlock) -> None:
    channels = list(stepper.train.channels)
    t = stepper.seconds(block.tau)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        params = stepper.params.as_dict()
        np.savez_compressed(
            path,
            t=t,
            tau=block.tau,
            x=block.x,
            xdot=block.xdot,
            channels=np.array(channels),
            poincare_tau=block.poincare_tau,
            poincare_x=block.poincare_x,
            poincare_xdot=block.poincare_xdot,
            parameters=np.array(json.dumps(params)),
            w_d=stepper.train.w_d,
            sample_rate=stepper.sample_rate,
            initial_x=stepper.initial_x,
            initial_xdot=stepper.initial_xdot,
            **{f"param_{k}": np.asarray(v) for k, v in params.items()},
        )
    elif suffix == ".csv":
        header = ",".join(["t", "tau"] + channels + [c.replace("x_", "xdot_", 1) for c in channels])
        np.savetxt(path, np.column_stack([t, block.tau, block.x, block.xdot]), delimiter=",", header=header,
                   comments="", fmt="%.10g")
    else:
        raise ParameterError(f"--out {str(path)!r}: unknown extension {suffix!r}; allowed: .npz, .csv")


def cmd_simulate(args: argparse.Namespace) -> int:
    params = _parameters(args)
    stepper = MeshStepper(params)
    if args.duration is not None:
        if not args.duration > 0:
            raise ParameterError(f"--duration = {args.duration!r}: allowed: > 0 seconds")
        n_samples = round(args.duration * stepper.sample_rate)
    else:
        if not args.periods > 0:
            raise ParameterError(f"--periods = {args.periods!r}: allowed: > 0")
        n_samples = int(np.ceil(args.periods * stepper.mesh_period / stepper.dtau_sample - 1e-9))
    transient = int(np.ceil(params.transient_periods * stepper.mesh_period / stepper.dtau_sample - 1e-9))
    if args.out:  # fail on a bad path before the run, not after it
        out = Path(args.out)
        if out.suffix.lower() not in (".npz", ".csv"):
            raise ParameterError(f"--out {args.out!r}: unknown extension {out.suffix!r}; allowed: .npz, .csv")
        if not out.parent.exists():
            raise ParameterError(f"--out {args.out!r}: directory {str(out.parent)!r} does not exist")
    stepper.advance(1)  # compile (or load the cached kernel) outside the timing
    stepper.reset()
    start = time.perf_counter()
    block = run_simulation(stepper, n_samples, transient)
    wall = time.perf_counter() - start
    simulated = stepper.seconds(float(stepper.tau[0]))
    if args.out:
        _write_output(Path(args.out), stepper, block)
    x_r1p1 = block.poincare_x[:, stepper.train.channels.index("x_r1p1")] if len(block.poincare_tau) else np.array([])
    summary = {
        "preset": args.config or [str(default_preset_path("paper"))],
        "xi": params.xi,
        "omega_m": params.omega_m,
        "backlash": params.backlash,
        "input_speed_rad_s": stepper.input_speed,
        "w_d_rad_s": stepper.train.w_d,
        "sample_rate_hz": stepper.sample_rate,
        "step_tau": stepper.step,
        "contact_method": params.contact_method,
        "transient_periods": params.transient_periods,
        "recorded_samples": len(block),
        "recorded_span_s": float(len(block) / stepper.sample_rate),
        "simulated_total_s": simulated,
        "poincare_events": len(block.poincare_tau),
        "poincare_x_r1p1_spread": float(np.ptp(x_r1p1)) if len(x_r1p1) else None,
        "wall_s": wall,
        "real_time_factor": simulated / wall if wall > 0 else float("inf"),
        "rk4_steps": stepper.stats.trials,
        "contact_changes": stepper.stats.crossings,
        "initial_x": [round(float(v), 9) for v in stepper.initial_x],
        "out": args.out,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"gear-dynamics simulate: xi = {params.xi:g}, omega_m = {params.omega_m:g} "
              f"(input speed {stepper.input_speed:.1f} rad/s), backlash = {params.backlash:g}")
        print(f"  transient   {params.transient_periods} mesh periods, then {len(block)} samples at "
              f"{stepper.sample_rate:g} Hz = {summary['recorded_span_s']:.6f} s recorded")
        print(f"  simulated   {simulated:.6f} s in {wall:.3f} s wall: real-time factor {summary['real_time_factor']:.2f}")
        print(f"  integrator  RK4, step {stepper.step:.4f} tau, contacts '{params.contact_method}', "
              f"{stepper.stats.trials} steps, {stepper.stats.crossings} contact changes")
        spread = summary["poincare_x_r1p1_spread"]
        print(f"  poincare    {len(block.poincare_tau)} events; x_r1p1 spread {spread:.3g}" if spread is not None
              else "  poincare    0 events")
        if args.out:
            print(f"  written     {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gear-dynamics", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="integrate the model offline and print a summary or write samples")
    sim.add_argument("--config", action="append", metavar="FILE",
                     help="ROS 2 parameter file (repeatable; later files override earlier). Default: the paper preset")
    sim.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    span = sim.add_mutually_exclusive_group(required=True)
    span.add_argument("--periods", type=float, help="recorded span in stage-1 mesh periods")
    span.add_argument("--duration", type=float, help="recorded span in seconds of simulated time")
    sim.add_argument("--transient-periods", type=int, help="mesh periods integrated and discarded first")
    sim.add_argument("--sample-rate", type=float, help="output sample rate, Hz")
    sim.add_argument("--out", help="write samples: .npz or .csv")
    sim.add_argument("--json", action="store_true", help="print the summary as JSON")
    sim.set_defaults(func=cmd_simulate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as err:
        print(f"gear-dynamics: error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"gear-dynamics: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
