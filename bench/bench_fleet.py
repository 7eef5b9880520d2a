"""fleet_node at 51.2 kHz with M gearboxes, one subscriber in another process on every gearbox's accelerometer.

Run: .venv/bin/python bench/bench_fleet.py [--sizes 1 4 8 16 32] [--seconds 12] [--streams ...]

For each M: fleet_node (count:=M copies of config/paper.yaml, the default streams unless
--streams) runs in real time, and this process subscribes (raw, through the package's
DirectExecutor) to every ``/gearbox_NN/accelerometer`` and to /diagnostics. After every stream
has arrived and 2 s more, over --seconds: each gearbox's received samples per second (the
slowest and the median, as a share of 51.2 kHz), the fleet process's CPU share of one core
(/proc), this subscriber's, the fleet's compute share (wall-time fraction of its batches, from
its "fleet_node: fleet" status, median) with headroom = 1 / compute share, and the skips.
Then the same fleet as fast as it goes (realtime:=false), the same subscriber: the fleet's
real-time factor (its status, median) is the headroom measured directly; the slowest gearbox's
received rate shows whether the subscriber kept up with it.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gear_dynamics_ros.nodes.live import discovery_profile

ROOT = Path(__file__).resolve().parents[1]
RATE = 51200.0


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(m: int, seconds: float, realtime: bool, streams: list[str] | None) -> dict[str, float]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages
    from gear_dynamics_ros.nodes.executor import DirectExecutor

    domain = random.randint(100, 200)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(discovery_profile()), ROS_LOG_DIR="/tmp/gear_dynamics_bench_log")
    extra = ["-p", f"streams:=[{','.join(streams)}]"] if streams else []
    proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.fleet_node", "--ros-args",
                             "--params-file", str(ROOT / "config" / "paper.yaml"), "-p", f"count:={m}",
                             "-p", f"realtime:={'true' if realtime else 'false'}", *extra], env=env)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("bench_fleet_subscriber", context=context)
    counts = np.zeros(m, dtype=np.int64)
    fleet: dict[str, str] = {}
    shares: list[float] = []
    rtfs: list[float] = []
    width = max(2, len(str(m)))

    def on_accelerometer(i: int):
        def receive(data: bytes) -> None:
            counts[i] += messages.rows_from_cdr(data).shape[0]
        return receive

    def on_diag(msg) -> None:
        for s in msg.status:
            if s.name == "fleet_node: fleet":
                fleet.update({kv.key: kv.value for kv in s.values})
                shares.append(float(fleet["compute_share"]))
                rtfs.append(float(fleet["real_time_factor"]))

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE)
    for i in range(m):
        node.create_subscription(Float64MultiArray, f"/gearbox_{i + 1:0{width}d}/accelerometer",
                                 on_accelerometer(i), qos, raw=True)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    executor = DirectExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 120
        while not counts.all() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None:
                raise SystemExit(f"bench_fleet: fleet_node exited with status {proc.returncode} at M = {m}")
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        start = counts.copy()
        shares.clear()
        rtfs.clear()
        skips0 = int(fleet.get("skips", 0))
        cpu0, own0, wall0 = cpu_seconds(proc.pid), time.process_time(), time.monotonic()
        while time.monotonic() < wall0 + seconds:
            executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - wall0
        cpu, own = cpu_seconds(proc.pid) - cpu0, time.process_time() - own0
        rates = (counts - start) / wall
        share = float(np.median(shares)) if shares else float("nan")
        return {"slowest": rates.min() / RATE, "median": float(np.median(rates)) / RATE, "fleet_cpu": cpu / wall,
                "subscriber_cpu": own / wall, "compute_share": share, "rtf": float(np.median(rtfs)) if rtfs else float("nan"), "skips": int(fleet.get("skips", 0)) - skips0,
                "threads": int(fleet.get("threads", 0))}
    finally:
        proc.send_signal(2)
        proc.wait(timeout=30)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 8, 16, 32])
    ap.add_argument("--seconds", type=float, default=12.0, help="measured wall seconds per run")
    ap.add_argument("--streams", nargs="+", default=None, help="every gearbox's streams (default: fleet_node's)")
    args = ap.parse_args()
    streams = ", ".join(args.streams) if args.streams else "fleet_node's default (poincare, accelerometer, tachometer/pulses)"
    print(f"fleet_node, count:=M copies of config/paper.yaml, streams: {streams}; {os.cpu_count()} cores; one "
          f"subscriber process on every gearbox's accelerometer; {args.seconds:g} s measured per run\n")
    print("| M | real time: slowest / median gearbox, share of 51.2 kHz received | fleet CPU (cores) | "
          "subscriber CPU (cores) | fleet compute share | headroom (1 / compute share) | skips | "
          "as fast as it goes: the fleet's real-time factor (= headroom measured) | slowest gearbox received, x real time | "
          "fleet CPU (cores) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in args.sizes:
        rt = measure(m, args.seconds, True, args.streams)
        fast = measure(m, args.seconds, False, args.streams)
        print(f"| {m} | {100 * rt['slowest']:.1f} % / {100 * rt['median']:.1f} % | {rt['fleet_cpu']:.2f} | "
              f"{rt['subscriber_cpu']:.2f} | {rt['compute_share']:.3f} | {1 / rt['compute_share']:.2f}x | "
              f"{rt['skips']} | {fast['rtf']:.2f} | {fast['slowest']:.2f} | {fast['fleet_cpu']:.2f} |", flush=True)
    print(f"\nthreads: the fleet's worker threads ({rt['threads']} here: one per core, at most one per gearbox)")


if __name__ == "__main__":
    main()
