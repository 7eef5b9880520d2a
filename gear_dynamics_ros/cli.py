"""``gear-dynamics``: the offline command line over the same core as the nodes."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .model.parameters import ParameterError, default_preset_path, load_parameters
from .solver.stepper import MeshStepper, SampleBlock

#: samples per kernel call in an offline run's transient, which is discarded (bounds its memory)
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
    """Integrate a transient (discarded), then n_samples recorded samples.

    The record is one kernel call writing straight into the arrays returned: chunks joined afterwards
    cost a copy of the whole record and first touches of its memory twice over (measured: 12 to 78 ms
    of a 0.36 to 0.48 s run of 4 s at 51.2 kHz, most in a fresh process), and twice its memory at the
    peak. Calls of any size give the same samples bit for bit."""
    left = transient_samples
    while left > 0:
        block = stepper.advance(min(left, CHUNK_SAMPLES))
        if block.diverged:
            raise RuntimeError(f"the state diverged during the transient at tau = {block.tau[-1]:.6g}")
        left -= len(block)
    block = stepper.advance(n_samples)
    if block.diverged:
        raise RuntimeError(f"the state diverged at tau = {block.tau[-1]:.6g}")
    return block


def _write_output(path: Path, stepper: MeshStepper, block: SampleBlock) -> None:
    channels = list(stepper.train.channels)
    t = stepper.seconds(block.tau)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        params = stepper.params.as_dict()
        with path.open("wb") as fh:  # a file object: numpy would append .npz to a name ending in .NPZ
            np.savez_compressed(
                fh,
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
        if not (args.duration > 0 and math.isfinite(args.duration)):
            raise ParameterError(f"--duration = {args.duration!r}: allowed: a finite number of seconds > 0")
        n_samples = round(args.duration * stepper.sample_rate)
        if n_samples == 0:
            raise ParameterError(f"--duration = {args.duration!r} s: shorter than half a sample interval "
                                 f"(1/{stepper.sample_rate:g} s); allowed: >= {0.5 / stepper.sample_rate:.3g} s")
    else:
        if not (args.periods > 0 and math.isfinite(args.periods)):
            raise ParameterError(f"--periods = {args.periods!r}: allowed: a finite number > 0")
        n_samples = int(np.ceil(args.periods * stepper.mesh_period / stepper.dtau_sample - 1e-9))
    transient = int(np.ceil(params.transient_periods * stepper.mesh_period / stepper.dtau_sample - 1e-9))
    _check_out(args.out, (".npz", ".csv"))
    stepper.advance(1)  # compile (or load the cached kernel) outside the timing
    stepper.reset()
    stepper.reset_counters()  # the summary counts the run's steps, not the warm-up's
    # the error a recorded sample carries builds up from the start: the estimate covers transient and record
    acc = stepper.tune(transient + n_samples)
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
        "tolerance": stepper.tolerance,
        "error_estimate": stepper.error_estimate,
        "steps_per_sample": stepper.sub_steps,
        "min_steps_per_sample": stepper.stable_sub_steps,
        "error_probe_rk4_steps": acc.rk4_steps,
        "error_probe_s": acc.wall_s,
        "transient_periods": params.transient_periods,
        "recorded_samples": len(block),
        "recorded_span_s": float(len(block) / stepper.sample_rate),
        "simulated_total_s": simulated,
        "poincare_events": len(block.poincare_tau),
        "poincare_x_r1p1_spread": float(np.ptp(x_r1p1)) if len(x_r1p1) else None,
        "wall_s": wall,
        "real_time_factor": simulated / wall if wall > 0 else float("inf"),
        "rk4_steps": stepper.stats.trials,
        "contact_changes": stepper.stats.kicks + stepper.stats.grazes,
        "contact_changes_located": stepper.stats.crossings,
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
              f"{stepper.stats.trials} steps, {stepper.stats.kicks + stepper.stats.grazes} contact changes "
              f"({stepper.stats.crossings} of them located and the step redone)")
        met = "within" if acc.met else "NOT within"
        print(f"  accuracy    estimated error {acc.estimate:.2g} ({met} tolerance {acc.tolerance:.2g}) over the "
              f"{acc.horizon} samples: {acc.sub_steps} steps per sample (max_step and stability: "
              f"{acc.minimum}); measured in {acc.rk4_steps} RK4 steps, {acc.wall_s * 1e3:.0f} ms")
        spread = summary["poincare_x_r1p1_spread"]
        print(f"  poincare    {len(block.poincare_tau)} events; x_r1p1 spread {spread:.3g}" if spread is not None
              else "  poincare    0 events")
        if args.out:
            print(f"  written     {args.out}")
    return 0


class Progress:
    """A progress bar on stderr (a line per 10 % when stderr is not a terminal)."""

    def __init__(self, total: int, label: str):
        self.total, self.done, self.label = max(total, 1), 0, label
        self.start = time.perf_counter()
        self._last_decile = -1
        self.tty = sys.stderr.isatty()

    def __call__(self, n: int = 1) -> None:
        self.done += n
        frac = self.done / self.total
        elapsed = time.perf_counter() - self.start
        eta = elapsed / frac * (1 - frac) if frac > 0 else 0.0
        if self.tty:
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label} [{bar:<30}] {self.done}/{self.total}  {elapsed:.0f} s, eta {eta:.0f} s")
            if self.done >= self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif int(frac * 10) != self._last_decile:
            self._last_decile = int(frac * 10)
            print(f"{self.label}: {self.done}/{self.total} ({elapsed:.1f} s)", file=sys.stderr, flush=True)


def _settings(args: argparse.Namespace, name: str, params):
    from .analysis.bifurcation import SweepSettings

    channels = list(MeshStepper(params).train.channels)
    if args.channel not in channels:
        raise ParameterError(f"--channel {args.channel!r}: unknown; allowed: {', '.join(channels)}")
    if args.points < 1:
        raise ParameterError(f"--points = {args.points}: allowed: >= 1")
    return SweepSettings(name, params.transient_periods, args.points, args.channel, args.lyapunov_periods)


def _check_out(path: str | None, suffixes: tuple[str, ...], flag: str = "--out") -> None:
    """Refuse an output path before the run, not after it: wrong extension, no such directory, a
    directory of that name, or a place that cannot be written (tried by opening the file)."""
    if path is None:
        return
    out = Path(path)
    if out.suffix.lower() not in suffixes:
        raise ParameterError(f"{flag} {path!r}: unknown extension {out.suffix!r}; allowed: {', '.join(suffixes)}")
    if not out.parent.is_dir():
        raise ParameterError(f"{flag} {path!r}: directory {str(out.parent)!r} does not exist")
    if out.is_dir():
        raise ParameterError(f"{flag} {path!r}: is a directory")
    existed = out.exists()
    try:
        with open(out, "ab"):
            pass
    except OSError as err:
        raise ParameterError(f"{flag} {path!r}: cannot write there: {err.strerror or err}") from None
    if not existed:
        out.unlink()


def cmd_bifurcate(args: argparse.Namespace) -> int:
    from .analysis.bifurcation import Workers, orbit_diagram, sweepable, to_arrays, values_between
    from .analysis.plots import bifurcation_plot

    sweepable(args.param)
    params = _parameters(args)
    settings = _settings(args, args.param, params)
    _check_out(args.out, (".npz",))
    _check_out(args.plot, (".png", ".pdf", ".svg"), "--plot")
    values = values_between(args.start, args.stop, args.num)
    branches = {"up": [("up", values)], "down": [("down", values[::-1])],
                "both": [("up", values), ("down", values[::-1])]}[args.direction]
    results, labels = [], []
    state = None
    with Workers(args.workers, args.scheduler) as pool:  # connects (or refuses the address) before any work
        progress = Progress(len(values) * len(branches), f"bifurcate {args.param}")
        start = time.perf_counter()
        for branch, vals in branches:
            # down continues from where up ended (segments: from the configured initial state)
            pts, state = orbit_diagram(params, settings, vals, progress=progress, segments=args.segments, pool=pool,
                               initial_state=state if branch == "down" else None)
            results += pts
            labels += [branch] * len(pts)
        wall = time.perf_counter() - start
    arrays = to_arrays(results)
    arrays["branch"] = np.array(labels)
    counts: dict[str, int] = {}
    for m in arrays["motion"]:
        counts[str(m)] = counts.get(str(m), 0) + 1
    if args.out:
        np.savez_compressed(args.out, **arrays, parameter=args.param, channel=args.channel,
                            parameters=np.array(json.dumps(params.as_dict())), wall_s=wall)
    if args.plot:
        bifurcation_plot(args.plot, arrays["values"], arrays["poincare"], arrays["lyapunov"], arrays["motion"],
                         args.param, args.channel, args.title or f"{args.param} sweep ({args.direction})",
                         arrays["branch"])
    print(json.dumps({"parameter": args.param, "values": len(results), "wall_s": round(wall, 2),
                      "values_per_minute": round(60 * len(results) / wall, 1) if wall > 0 else None,
                      "workers": pool.used, "segments": args.segments, "motion_counts": counts, "out": args.out,
                      "plot": args.plot}))
    return 0


def cmd_classify(args: argparse.Namespace) -> int:
    from .analysis.bifurcation import analyse_value

    params = _parameters(args)
    settings = _settings(args, "xi", params)
    stepper = MeshStepper(params)
    start = time.perf_counter()
    points, motion = analyse_value(stepper, settings)
    result = motion.as_dict()
    result.update(xi=params.xi, omega_m=params.omega_m, backlash=params.backlash, channel=args.channel,
                  points=len(points), chaos_decided_by="lyapunov" if args.lyapunov_periods > 0 else "0-1 test",
                  wall_s=round(time.perf_counter() - start, 3))
    print(json.dumps(result))
    return 0


def cmd_figure(args: argparse.Namespace) -> int:
    from .analysis.plots import four_panel_figure

    params = _parameters(args)
    _check_out(args.out, (".png", ".pdf", ".svg"))
    stepper = MeshStepper(params)
    channels = list(stepper.train.channels)
    if args.channel not in channels:
        raise ParameterError(f"--channel {args.channel!r}: unknown; allowed: {', '.join(channels)}")
    transient = int(np.ceil(params.transient_periods * stepper.mesh_period / stepper.dtau_sample))
    n = int(np.ceil(args.periods * stepper.mesh_period / stepper.dtau_sample))
    stepper.tune(transient + n)
    block = run_simulation(stepper, n, transient)
    col = channels.index(args.channel)
    title = args.title or (f"xi = {params.xi:g}, omega_m = {params.omega_m:g}, backlash = {params.backlash:g}")
    four_panel_figure(args.out, block.tau, block.x[:, col], block.xdot[:, col], block.poincare_x[:, col],
                      block.poincare_xdot[:, col], params.omega_m, args.channel, title)
    print(json.dumps({"out": args.out, "samples": len(block), "poincare_points": len(block.poincare_tau)}))
    return 0


def cmd_regime_map(args: argparse.Namespace) -> int:
    from .analysis.bifurcation import SweepSettings, Workers, regime_map, sweepable, values_between
    from .analysis.plots import regime_map_plot

    (xname, xa, xb, nx), (yname, ya, yb, ny) = args.x, args.y
    for name in (xname, yname):
        sweepable(name)
    xv = values_between(float(xa), float(xb), int(nx), f"--x {xname} {xa} {xb} N")
    yv = values_between(float(ya), float(yb), int(ny), f"--y {yname} {ya} {yb} N")
    base = _parameters(args)
    settings = _settings(args, xname, base)
    _check_out(args.out, (".npz",))
    _check_out(args.plot, (".png", ".pdf", ".svg"), "--plot")
    row_settings = SweepSettings(xname, settings.transient_periods, settings.points, settings.channel,
                                 settings.lyapunov_periods)
    rows = [base.replace(**{yname: y}) if yname != "input_speed" else base.replace(input_speed=y) for y in yv]
    labels: list[str] = []
    codes = np.zeros((len(yv), len(xv)), dtype=int)
    lyap = np.zeros((len(yv), len(xv)))
    with Workers(args.workers, args.scheduler) as pool:  # connects (or refuses the address) before any work
        progress = Progress(len(xv) * len(yv), "regime-map")
        start = time.perf_counter()
        # each row one continuation along x from the configured initial state; rows side by side
        for i, pts in enumerate(regime_map(rows, row_settings, xv, pool, progress)):
            for j, p in enumerate(pts):
                if p.motion.label not in labels:
                    labels.append(p.motion.label)
                codes[i, j] = labels.index(p.motion.label)
                lyap[i, j] = p.motion.lyapunov
        wall = time.perf_counter() - start
    order = sorted(labels, key=lambda s: (not s.startswith("period"), int(s.split("-")[1]) if s.startswith("period")
                                          else 0, s))
    remap = np.array([order.index(lbl) for lbl in labels]) if labels else np.zeros(0, dtype=int)
    codes = remap[codes] if labels else codes
    if args.out:
        np.savez_compressed(args.out, x_values=xv, y_values=yv, x_name=xname, y_name=yname, motion_code=codes,
                            motion_labels=np.array(order), lyapunov=lyap)
    if args.plot:
        regime_map_plot(args.plot, np.array(xv), np.array(yv), codes, lyap, xname, yname, order)
    print(json.dumps({"cells": codes.size, "wall_s": round(wall, 2), "workers": pool.used, "labels": order,
                      "out": args.out, "plot": args.plot}))
    return 0


def cmd_warmup(args: argparse.Namespace) -> int:
    from .solver.warmup import main as warmup

    warmup()
    return 0


def cmd_live(args: argparse.Namespace) -> int:
    from .nodes.live import run_live

    if args.fleet is not None:
        from .nodes.live_fleet import run_live_fleet

        if args.set or args.view:
            raise ParameterError("--fleet: --set and --view are for a single sim_node; put per-gearbox overrides "
                                 "in the fleet file")
        return run_live_fleet(args.fleet, args.config, args.seconds, args.record_dir, args.json)
    return run_live(args.config, args.seconds, args.record_dir, args.set, args.json,
                    view_port=args.view_port if args.view else None)


def cmd_analyze(args: argparse.Namespace) -> int:
    from .analysis.recording_analysis import analyse_recording
    from .recording.errors import RecordingError

    first = Path(args.files[0])
    out = args.out or str(first.with_name(first.stem + "_analysis"))
    try:
        summary = analyse_recording(args.files, out, args.channel, args.namespace, args.settle, args.points,
                                    require_samples=args.gear is None)
        if args.gear is not None:
            from .analysis.recording_condition import recording_condition

            summary["condition"] = recording_condition(args.files, args.gear, args.stage, args.namespace)
            Path(summary["summary_file"]).write_text(json.dumps(summary, indent=2) + "\n")
    except RecordingError as err:
        print(f"gear-dynamics analyze: error: {err}", file=sys.stderr)
        return 2
    for s in summary["segments"]:
        cause = "start" if s["started_by"] is None else f"{s['started_by']['topic']} = {s['started_by']['value']:g}"
        print(f"segment {s['index']}: {cause}; xi = {s['xi']}, omega_m = {s['omega_m']}; "
              f"{s['samples_analysed']} samples, {s['poincare_points']} Poincare points: {s['motion']['label']}",
              file=sys.stderr)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_condition(args: argparse.Namespace) -> int:
    from .analysis import condition, condition_output
    from .sensor.accelerometer import AccelerometerSpec

    params = _parameters(args)
    if not (args.seconds > 0 and math.isfinite(args.seconds)):
        raise ParameterError(f"--seconds = {args.seconds!r}: allowed: a finite number of seconds > 0")
    if not 1 <= args.stage <= params.num_stages:
        raise ParameterError(f"--stage = {args.stage}: allowed: 1 to {params.num_stages}")
    _check_out(args.out, (".json", ".csv"))
    _check_out(args.plot, (".png", ".pdf", ".svg"), "--plot")
    band = tuple(args.band) if args.band else None
    if band is not None and not 0 < band[0] < band[1] < params.sample_rate / 2:
        raise ParameterError(f"--band {band[0]:g} {band[1]:g}: allowed: 0 < LOW < HIGH < "
                             f"{params.sample_rate / 2:g} Hz (Nyquist)")
    spec = AccelerometerSpec(snr_db=args.snr_db, seed=args.seed)
    start = time.perf_counter()
    record = condition.simulate_sensor(params, args.seconds, spec)
    simulated = time.perf_counter() - start
    if args.kurtogram:
        band = condition.kurtogram_band_for(record, args.stage)
    try:
        report = condition.condition_report(record, params, args.gear, args.stage, band=band, segment_s=args.segment)
    except ValueError as err:
        raise ParameterError(str(err)) from None
    summary = condition_output.summary(report, params, simulate_wall_s=simulated)
    if args.out:
        condition_output.write_table(Path(args.out), report)
    if args.plot:
        condition_output.plot(report, args.plot)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(condition_output.text(summary))
    return 0


def cmd_regime_score(args: argparse.Namespace) -> int:
    from .analysis.regime_score import Reading, score_reading

    params = _parameters(args)
    channels = list(MeshStepper(params).train.channels)
    if args.channel not in channels:
        raise ParameterError(f"--channel {args.channel!r}: unknown; allowed: {', '.join(channels)}")
    result = score_reading(Reading(params, params.transient_periods, args.channel))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"gear-dynamics regime-score: {result['score']} of {result['claims']} of the paper's claims reproduced "
          f"({result['wall_s']:.1f} s)")
    for r in result["results"]:
        mark = "yes" if r["reproduced"] else "no "
        print(f"  {mark}  {r['claim']:<40} paper {r['paper']:<15} this reading {r['reading']}")
    return 0


def cmd_dataset(args: argparse.Namespace) -> int:
    from .analysis.bifurcation import Workers
    from .dataset import build, read_spec, records

    spec = read_spec(args.spec)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {args.out!r}: exists and is not a directory")
    rows = records(spec)
    total = len(rows)
    pending = sum(not (out / r["file"]).exists() for r in rows)
    print(f"gear-dynamics dataset: {total} records ({total - pending} already there), "
          f"{spec.record_seconds:g} s each, into {args.out}", file=sys.stderr)
    start = time.perf_counter()
    summary = build(spec, out, Workers(args.workers, args.scheduler), Progress(pending, "records"),
                    log=lambda text: print(text, file=sys.stderr))
    summary["wall_s"] = time.perf_counter() - start
    print(json.dumps(summary, indent=2))
    return 1 if summary["failed"] else 0


def cmd_recover(args: argparse.Namespace) -> int:
    from .recording.errors import RecordingError
    from .recording.reader import recover

    def error(text: str) -> int:
        print(f"gear-dynamics recover: error: {text}", file=sys.stderr)
        return 2

    source = Path(args.file)
    if args.out is not None:
        out = Path(args.out)
        if out.is_dir():
            return error(f"--out {args.out!r}: is a directory; give a file name")
        if not out.parent.is_dir():
            return error(f"--out {args.out!r}: directory {str(out.parent)!r} does not exist")
        if out.exists() and source.exists() and not out.samefile(source):
            return error(f"--out {args.out!r}: the file exists; remove it or give another name "
                         "(nothing is overwritten but FILE itself, when --out is left out)")
    try:
        report = recover(source, args.out)
    except RecordingError as err:
        return error(str(err))
    print(report.summary())
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", action="append", metavar="FILE",
                   help="ROS 2 parameter file (repeatable; later files override earlier). Default: the paper preset")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    p.add_argument("--transient-periods", type=int, help="mesh periods integrated and discarded first")


def _analysis_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--points", type=int, default=100, help="Poincare points recorded per value")
    p.add_argument("--channel", default="x_r1p1", help="channel of the Poincare values")
    p.add_argument("--lyapunov-periods", type=int, default=400,
                   help="mesh periods for the largest Lyapunov exponent (0: decide chaos by the 0-1 test)")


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

    bif = sub.add_parser("bifurcate", help="bifurcation diagram with continuation")
    _common(bif)
    _analysis_options(bif)
    bif.add_argument("--param", required=True, help="parameter to sweep (any float parameter, or input_speed)")
    bif.add_argument("--start", type=float, required=True)
    bif.add_argument("--stop", type=float, required=True)
    bif.add_argument("--num", type=int, required=True)
    bif.add_argument("--direction", choices=("up", "down", "both"), default="up")
    bif.add_argument("--out", help="results (.npz)")
    bif.add_argument("--plot", help="diagram (.png, .pdf, .svg)")
    bif.add_argument("--title", help="plot title")
    bif.add_argument("--workers", type=int, default=1,
                     help="local processes for the Lyapunov exponent and class of each value; the continuation "
                          "itself runs serially, so the result is the serial sweep's")
    bif.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                     help="a Dask distributed scheduler whose workers take that per-value work instead")
    bif.add_argument("--segments", action="store_true",
                     help="NOT a continuation: split the values into one segment per worker, each starting from "
                          "the configured initial state (faster; a segment may land on another branch)")
    bif.set_defaults(func=cmd_bifurcate)

    reg = sub.add_parser("regime-map", help="two-parameter map of the motion class and Lyapunov exponent")
    _common(reg)
    _analysis_options(reg)
    reg.add_argument("--x", nargs=4, required=True, metavar=("NAME", "A", "B", "N"))
    reg.add_argument("--y", nargs=4, required=True, metavar=("NAME", "A", "B", "N"))
    reg.add_argument("--out", help="results (.npz)")
    reg.add_argument("--plot", help="map (.png, .pdf, .svg)")
    reg.add_argument("--workers", type=int, default=1,
                     help="local processes; rows (each one continuation along --x) run side by side")
    reg.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                     help="a Dask distributed scheduler whose workers take the rows instead")
    reg.set_defaults(func=cmd_regime_map)

    fig = sub.add_parser("figure", help="the paper's four panels for one parameter set")
    _common(fig)
    fig.add_argument("--periods", type=float, default=300, help="recorded mesh periods")
    fig.add_argument("--sample-rate", type=float, default=204800.0,
                     help="output sample rate, Hz (default 4 x 51.2 kHz, for smooth trajectories)")
    fig.add_argument("--channel", default="x_r1p1")
    fig.add_argument("--out", required=True, help="image (.png, .pdf, .svg)")
    fig.add_argument("--title")
    fig.set_defaults(func=cmd_figure)

    live = sub.add_parser("live", help="run sim_node, analysis_node and recorder_node for a while, record to MCAP, "
                          "summarise")
    live.add_argument("--config", help="ROS 2 parameter file for the three nodes (default: the paper preset)")
    live.add_argument("--seconds", type=float, default=3.0,
                      help="wall-clock seconds to run, counted from when the stream reaches the recording "
                           "(start-up may take up to 60 s)")
    live.add_argument("--record-dir", default="recordings", help="where the MCAP files go")
    live.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a sim_node parameter")
    live.add_argument("--json", action="store_true", help="print the summary as JSON")
    live.add_argument("--fleet", metavar="FILE", help="run fleet_node with this fleet file (and recorder_node on "
                      "every gearbox) instead; a summary per gearbox")
    live.add_argument("--view", action="store_true",
                      help="also view_node: a live view for Foxglove (prints 'view: ws://127.0.0.1:PORT' once data "
                           "flows; docs/live-view.md)")
    live.add_argument("--view-port", type=int, default=8765, metavar="PORT",
                      help="TCP port of the view on 127.0.0.1 (0: any free port)")
    live.set_defaults(func=cmd_live)
    warm = sub.add_parser("warmup", help="compile the numba kernels of this install now (a node's or a run's first "
                                         "start would otherwise compile them: about 1-2 minutes)")
    warm.set_defaults(func=cmd_warmup)

    cls = sub.add_parser("classify", help="print the motion class as one JSON object")
    _common(cls)
    _analysis_options(cls)
    cls.set_defaults(func=cmd_classify)

    ana = sub.add_parser("analyze", help="segment a recorded sim_node run (MCAP) by its inputs; plots and motion "
                                         "class per segment")
    ana.add_argument("files", nargs="+", metavar="FILE.mcap", help="recording(s), in order (a split recording)")
    ana.add_argument("--channel", default="x_r1p1", help="channel analysed")
    ana.add_argument("--out", help="directory for the PNGs and analysis.json (default: FILE_analysis)")
    ana.add_argument("--namespace", default="/", help="namespace of sim_node's topics in the recording (one "
                                                      "gearbox of a fleet recording: gearbox_02)")
    ana.add_argument("--settle", type=float, default=0.05, metavar="SECONDS",
                     help="simulated time dropped at the start of each segment")
    ana.add_argument("--points", type=int, default=500, help="last Poincare points of a segment used to classify")
    ana.add_argument("--gear", choices=("sun", "planet", "ring", "carrier"),
                     help="also the gear's condition indicators from the recorded accelerometer and tachometer "
                          "(key 'condition'; docs/condition-monitoring.md)")
    ana.add_argument("--stage", type=int, default=1, help="stage of --gear and of its accelerometer (1-based)")
    ana.set_defaults(func=cmd_analyze)

    con = sub.add_parser("condition", help="simulate a run through the virtual sensor and compute a gear's "
                                           "condition indicators (TSA, FM4, NA4, ...; docs/condition-monitoring.md)")
    _common(con)
    con.add_argument("--seconds", type=float, default=4.0, help="recorded seconds after the transient")
    con.add_argument("--gear", choices=("sun", "planet", "ring", "carrier"), default="planet",
                     help="gear whose averages the indicators are computed on")
    con.add_argument("--stage", type=int, default=1, help="stage of the gear and of the accelerometer (1-based)")
    con.add_argument("--snr-db", type=float, default=40.0, help="accelerometer signal-to-noise ratio, dB")
    con.add_argument("--seed", type=int, default=0, help="seed of the accelerometer noise")
    con.add_argument("--segment", type=float, default=0.5, metavar="SECONDS",
                     help="span of each record in the indicator trend (NA4 and NB4 trended over them)")
    band = con.add_mutually_exclusive_group()
    band.add_argument("--band", type=float, nargs=2, metavar=("LOW_HZ", "HIGH_HZ"),
                      help="envelope band (default: the sensor's resonance +- 25 %%)")
    band.add_argument("--kurtogram", action="store_true",
                      help="envelope band: the one the kurtogram of the stage's signal picks (Antoni 2007)")
    con.add_argument("--json", action="store_true", help="print the indicators as one JSON object")
    con.add_argument("--out", metavar="FILE", help="the indicator trend as a table (.csv or .json)")
    con.add_argument("--plot", metavar="FILE", help="figure: the gear's averages, order spectrum, envelope "
                     "spectrum, indicator trend (.png, .pdf, .svg)")
    con.set_defaults(func=cmd_condition)

    rs = sub.add_parser("regime-score", help="how many of the paper's regime claims a reading reproduces "
                                             "(docs/paper-reproduction.md)")
    _common(rs)
    rs.add_argument("--channel", default="x_r1p1", help="channel of the Poincare section")
    rs.add_argument("--json", action="store_true", help="print score, claims and per-claim results as JSON")
    rs.set_defaults(func=cmd_regime_score)

    ds = sub.add_parser("dataset", help="a labelled vibration dataset from a spec: HDF5 records, labels.csv, a card "
                                        "(docs/datasets.md)")
    ds.add_argument("spec", metavar="SPEC.yaml", help="the dataset spec (base, factors, design, ...)")
    ds.add_argument("--out", required=True, metavar="DIR", help="the dataset's directory (an interrupted run "
                    "resumes there)")
    ds.add_argument("--workers", type=int, default=1, help="local worker processes")
    ds.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run the records on this Dask scheduler's workers")
    ds.set_defaults(func=cmd_dataset)

    rcv = sub.add_parser("recover", help="finalise an MCAP file left unfinished (a recorder killed, a disk full)",
                         description="Rewrite every readable message of FILE into a finalised MCAP file "
                         "(summary, statistics, indexes) that any MCAP reader opens, and print one line: the "
                         "messages, channels and time span kept and the bytes dropped from a torn tail. Without "
                         "--out, FILE is replaced in place (through FILE.recovering, synced, then renamed: FILE "
                         "is either the old or the new file, never half of one); a finalised, intact FILE is "
                         "left as it is; a file a running recorder holds is refused. Exit 2 with one line for "
                         "a file that cannot be recovered.")
    rcv.add_argument("file", metavar="FILE.mcap", help="the recording to recover")
    rcv.add_argument("--out", metavar="FILE.mcap", help="write the recovered file here instead and keep FILE "
                     "(must not exist yet)")
    rcv.set_defaults(func=cmd_recover)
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
    except OSError as err:  # a write that failed after the checks (a full disk, say)
        where = f"{err.filename}: " if err.filename else ""
        print(f"gear-dynamics: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
