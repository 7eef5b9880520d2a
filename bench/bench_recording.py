"""Recording the full 51.2 kHz stream plus events: loss, CPU share, MB per simulated minute.

Runs sim_node, analysis_node and, where it records, recorder_node (separate processes)
for --seconds per configuration: recorder_node recording with zstd and uncompressed
(the default design: analysis_node does not record), analysis_node recording itself
(record:=true, one process) with zstd and uncompressed, and nobody recording. For each:
the analysis node's CPU share of one core (/proc), the recorder's, the samples in the
file and the gaps between its batches (loss), and the file size per simulated minute.
Headroom = 1 / CPU share. The CPU share is also split by thread (main, the other Python
threads such as the MCAP writer, the middleware's), which shows where recording costs.

Executor comparison (issue 16), in the same invocation: analysis_node alone on the same stream
(nobody recording), spun on DirectExecutor (the package's), rclpy's SingleThreadedExecutor and
rclpy's EventsExecutor (rclpy.experimental), --executor-repeats times each, interleaved, so the
spread between repeats of one executor is the measurement's noise; with the gaps the analysis
node logged (an executor that falls behind loses samples). EventsExecutor cannot spin the node as
it is (no guard conditions, no raw callbacks with message info), so in these rows, for all three,
the node is adapted to it (see ANALYSIS_ON).

Run: .venv/bin/python bench/bench_recording.py [--seconds 10] [--executor-repeats 2] [--executors-only]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gear_dynamics_ros.nodes.live import discovery_profile

ROOT = Path(__file__).resolve().parents[1]
PROFILE = discovery_profile()


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds of a process by kind of thread: the main thread (executor, callbacks, analysis), the
    other Python threads (the MCAP writer, the classifier pool) and the middleware's (named dds.*)."""
    out = {"main": 0.0, "other Python": 0.0, "DDS": 0.0}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            name = (task / "comm").read_text().strip()
        except (FileNotFoundError, ProcessLookupError):
            continue
        kind = "main" if task.name == str(pid) else ("DDS" if name.startswith("dds") else "other Python")
        out[kind] += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return out


#: analysis_node's main() with another executor: (import, factory) per name
EXECUTORS = {
    "DirectExecutor": ("from gear_dynamics_ros.nodes.executor import DirectExecutor", "DirectExecutor"),
    "SingleThreadedExecutor": ("from rclpy.executors import SingleThreadedExecutor", "SingleThreadedExecutor"),
    "EventsExecutor": ("from rclpy.experimental import EventsExecutor", "EventsExecutor"),
}
#: rclpy 7.1.6's EventsExecutor cannot spin analysis_node as it is: it refuses guard conditions (RuntimeError
#: "Guard conditions not supported" at the first spin), which the node uses to take a classification back from
#: its worker thread, and a raw subscription whose callback takes the message info (SystemError "null argument
#: to internal routine" at the first message), which every subscription of the node is (the receive times go
#: into recordings). For all three executors alike, then, the guard condition is a 20 Hz timer that looks for
#: the finished job, and the raw callbacks get an empty message info (nothing is recorded in these runs).
ANALYSIS_ON = """import sys, types
from gear_dynamics_ros.nodes import analysis_node as a
from gear_dynamics_ros.nodes.spin import run_until_signal
{0}

class ComparableAnalysisNode(a.AnalysisNode):
    def create_guard_condition(self, callback, callback_group=None):
        self.create_timer(0.05, lambda: self._job is not None and self._job.done() and callback())
        return types.SimpleNamespace(trigger=lambda: None)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False, **kwargs):
        if raw:
            with_info = callback
            callback = lambda data: with_info(data, {{}})  # noqa: E731
        return super().create_subscription(msg_type, topic, callback, qos_profile, raw=raw, **kwargs)

sys.exit(run_until_signal(ComparableAnalysisNode, a.NODE_NAME, drain_s=a.DRAIN_ON_STOP_S, make_executor={1}))
"""


def run(seconds: float, record: bool, compression: str, recorder: bool = False, executor: str | None = None) -> dict:
    """One configuration; record: someone records, in recorder_node (recorder) or in analysis_node; executor:
    analysis_node spun on that one of EXECUTORS (None: its own main())."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(100, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE), ROS_LOG_DIR=tempfile.mkdtemp())
    out = Path(tempfile.mkdtemp())
    params = str(ROOT / "config" / "paper.yaml")
    in_analysis = record and not recorder
    start = ["-m", "gear_dynamics_ros.nodes.analysis_node"] if executor is None else [
        "-c", ANALYSIS_ON.format(*EXECUTORS[executor])]
    analysis_log = out / "analysis_node.log"
    with open(analysis_log, "wb") as log:
        analysis = subprocess.Popen([sys.executable, *start, "--ros-args",
                                     "--params-file", params, "-p", f"record:={str(in_analysis).lower()}",
                                     "-p", f"record_dir:={out}", "-p", f"record_compression:={compression}"],
                                    env=env, stdout=log, stderr=subprocess.STDOUT)
    rec_proc = None
    if record and recorder:
        rec_proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.recorder_node", "--ros-args",
                                     "--params-file", params, "-p", f"record_dir:={out}",
                                     "-p", f"record_compression:={compression}"],
                                    env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3.0)  # the analysis node subscribes before the source starts, so it sees every batch
    sim = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node", "--ros-args",
                            "--params-file", params], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    time.sleep(4.0)  # transient and discovery
    c0, w0, t0 = cpu_seconds(analysis.pid), time.monotonic(), thread_cpu(analysis.pid)
    r0 = (cpu_seconds(rec_proc.pid), thread_cpu(rec_proc.pid)) if rec_proc else None
    time.sleep(seconds)
    wall = time.monotonic() - w0
    share = (cpu_seconds(analysis.pid) - c0) / wall
    threads = {k: (v - t0[k]) / wall for k, v in thread_cpu(analysis.pid).items()}
    result = {"cpu": share, "threads": threads}
    if rec_proc:
        result["recorder_cpu"] = (cpu_seconds(rec_proc.pid) - r0[0]) / wall
        result["recorder_threads"] = {k: (v - r0[1][k]) / wall for k, v in thread_cpu(rec_proc.pid).items()}
    sim.send_signal(signal.SIGINT)
    sim.wait(timeout=30)
    time.sleep(1.0)
    for proc in (analysis, rec_proc):
        if proc is not None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)
    # the analysis node warns once per gap in the samples it received (lost batches)
    result["analysis_gaps"] = analysis_log.read_text(errors="replace").count("mesh_displacement: gap at")
    result["analysis_exit"] = analysis.returncode
    if record:
        from gear_dynamics_ros.recording.reader import read_messages

        files = sorted(out.glob("*.mcap"))
        size = sum(f.stat().st_size for f in files)
        t_first = t_last = None
        batches = 0
        gaps = 0
        last = None
        for f in files:
            for topic, _ty, _l, _p, msg in read_messages(f, topics=["/mesh_displacement"]):
                rows, cols = msg.layout.dim[0].size, msg.layout.dim[1].size
                t0 = msg.data[0]
                t1 = msg.data[(rows - 1) * cols]
                if last is not None and abs(t0 - last - 1 / 51200) > 0.5 / 51200:
                    gaps += 1
                t_first = t0 if t_first is None else t_first
                last = t_last = t1
                batches += 1
        span = t_last - t_first
        result.update(mb_per_min=size / 1e6 / span * 60, batches=batches, gaps=gaps, span=span)
    return result


def compare_executors(seconds: float, repeats: int) -> None:
    """analysis_node alone on the same stream, on each of EXECUTORS, repeats times, interleaved."""
    runs: dict[str, list[dict]] = {name: [] for name in EXECUTORS}
    for _ in range(repeats):
        for name in EXECUTORS:
            runs[name].append(run(seconds, False, "zstd", executor=name))
    print(f"\n# analysis_node alone on the live 51.2 kHz stream, by executor, {seconds:g} s per run, {repeats} runs "
          "each, interleaved")
    print("| executor | analysis_node CPU share of one core, per run | mean | main thread, mean | gaps logged | "
          "exit status |")
    print("|---|---|---|---|---|---|")
    for name, rs in runs.items():
        cpu = [r["cpu"] for r in rs]
        main_thread = sum(r["threads"]["main"] for r in rs) / len(rs)
        print(f"| {name} | {', '.join(f'{c:.3f}' for c in cpu)} | {sum(cpu) / len(cpu):.3f} | {main_thread:.3f} | "
              f"{', '.join(str(r['analysis_gaps']) for r in rs)} | {', '.join(str(r['analysis_exit']) for r in rs)} |")
    direct = runs["DirectExecutor"]
    noise = max(max(r["cpu"] for r in rs) - min(r["cpu"] for r in rs) for rs in runs.values())
    base = sum(r["cpu"] for r in direct) / len(direct)
    print(f"\nnoise (largest spread between runs of one executor): {noise:.3f}; against DirectExecutor's mean "
          f"{base:.3f}: " + ", ".join(f"{name} {sum(r['cpu'] for r in rs) / len(rs) - base:+.3f}"
                                      for name, rs in runs.items() if name != "DirectExecutor"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--executor-repeats", type=int, default=2)
    parser.add_argument("--executors-only", action="store_true", help="only the executor comparison")
    args = parser.parse_args()
    if args.executors_only:
        compare_executors(args.seconds, args.executor_repeats)
        return
    rows = [("recorder_node, zstd", run(args.seconds, True, "zstd", recorder=True)),
            ("recorder_node, uncompressed", run(args.seconds, True, "none", recorder=True)),
            ("analysis_node records itself, zstd", run(args.seconds, True, "zstd")),
            ("analysis_node records itself, uncompressed", run(args.seconds, True, "none")),
            ("not recording", run(args.seconds, False, "zstd"))]
    print(f"# analysis_node (and recorder_node) on the live 51.2 kHz stream (all sim_node topics), {args.seconds:g} s "
          "per row")
    print("| configuration | analysis_node CPU share of one core | analysis_node headroom | recorder_node CPU share "
          "| MB per simulated minute | batches in file | gaps |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows:
        extra = (f"{r['mb_per_min']:.0f} | {r['batches']} ({r['span']:.1f} s) | {r['gaps']}" if "mb_per_min" in r
                 else "- | - | -")
        rec = f"{r['recorder_cpu']:.2f}" if "recorder_cpu" in r else "-"
        print(f"| {name} | {r['cpu']:.2f} | {1 / r['cpu']:.1f}x | {rec} | {extra} |")
    print("\nCPU share by thread (main: executor, callbacks, analysis; other Python: the MCAP writer and the "
          "classifier; DDS: the middleware's):")
    for name, r in rows:
        print(f"  {name}: analysis_node " + ", ".join(f"{k} {v:.3f}" for k, v in r["threads"].items())
              + ("; recorder_node " + ", ".join(f"{k} {v:.3f}" for k, v in r["recorder_threads"].items())
                 if "recorder_threads" in r else ""))
    compare_executors(args.seconds, args.executor_repeats)


if __name__ == "__main__":
    main()
