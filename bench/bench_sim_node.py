"""Live sim_node at 51.2 kHz with one subscriber in another process.

Measures, in one run: the achieved real-time factor (simulated seconds received per
wall second), the node's CPU share of one core (from /proc), the share of wall time
it spends integrating and publishing (its compute_share, so headroom = 1 / share),
and the end-to-end latency from a sample's due time to its receipt here.

Run: .venv/bin/python bench/bench_sim_node.py [--seconds 10] [--rounds 3]
Two configurations: the dimensionless stream alone (sensor_outputs:=false) and with the
physical outputs and accelerometers; their compute-share ratio is the sensor's cost. Each
also runs as fast as it goes (realtime:=false) with the same subscriber: the real-time
factor it then reaches is the headroom measured directly. (In real time the node sleeps
between batches and each batch starts with cold caches, which makes 1 / compute share
the lower, more pessimistic figure.)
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
PROFILE = discovery_profile()


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(seconds: float, extra: list[str]) -> dict:
    domain = random.randint(100, 200)
    os.environ.update({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                       "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE), "ROS_LOG_DIR": "/tmp/gear_dynamics_bench_log"})
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages

    proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node", "--ros-args",
                             "--params-file", str(ROOT / "config" / "paper.yaml"), *extra], env=dict(os.environ))
    rclpy.init()
    node = rclpy.create_node("bench_subscriber")
    received: list[tuple[float, float, int]] = []  # (receipt monotonic, t of last sample, samples)
    diag: dict[str, str] = {}

    def on_samples(msg):
        t, _, _ = messages.decode_batch(msg)
        received.append((time.monotonic(), float(t[-1]), len(t)))

    def on_diag(msg):
        for s in msg.status:
            if s.name.startswith("sim_node"):
                diag.update({kv.key: kv.value for kv in s.values})

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Float64MultiArray, "/mesh_displacement", on_samples, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    try:
        deadline = time.monotonic() + 60
        while not received and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        warm_end = time.monotonic() + 2.0  # let discovery and the first batches settle
        while time.monotonic() < warm_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        received.clear()
        cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
        shares = []
        while time.monotonic() < wall0 + seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
            if "compute_share" in diag:
                shares.append(float(diag.pop("compute_share")))
        wall = time.monotonic() - wall0
        cpu = cpu_seconds(proc.pid) - cpu0
        rate = 51200.0
        sim_span = sum(n for _, _, n in received) / rate
        if "realtime:=false" in extra:  # as fast as it goes: the real-time factor is the headroom itself
            return {
                "achieved real-time factor (simulated s received / wall s) = headroom": f"{sim_span / wall:.2f}",
                "node CPU share of one core (/proc)": f"{cpu / wall:.2f}",
                "batches received": f"{len(received)}",
            }
        origin = float(diag.get("schedule_origin_monotonic_s", "nan"))
        origin_sample = int(diag.get("schedule_origin_sample", "0"))
        lat = np.array([r - (origin + (round(t * rate) - origin_sample) / rate) for r, t, _ in received])
        share = float(np.median(shares)) if shares else float("nan")
        return {
            "achieved real-time factor (simulated s received / wall s)": f"{sim_span / wall:.3f}",
            "node CPU share of one core (/proc)": f"{cpu / wall:.2f}",
            "node compute share (integrating and publishing)": f"{share:.3f}",
            "real-time headroom (1 / compute share)": f"{1 / share:.1f}x",
            "batches received": f"{len(received)}",
            "end-to-end latency, last sample of a batch: median / p99 / max (ms)":
                f"{1e3 * np.median(lat):.1f} / {1e3 * np.percentile(lat, 99):.1f} / {1e3 * lat.max():.1f}",
            "dropped samples, late batches (node)": f"{diag.get('dropped_samples')}, {diag.get('late_batches')}",
        }
    finally:
        proc.send_signal(2)
        proc.wait(timeout=20)
        node.destroy_node()
        rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0, help="per run")
    parser.add_argument("--rounds", type=int, default=3,
                        help="runs of each configuration, alternated, so that drift in the machine's speed "
                             "hits both alike; the tables show the run with the median compute share")
    args = parser.parse_args()
    key = "node compute share (integrating and publishing)"
    runs: dict[str, list[dict[str, str]]] = {"plain": [], "sensor": [], "plain_fast": [], "sensor_fast": []}
    for _ in range(args.rounds):
        runs["plain"].append(measure(args.seconds, ["-p", "sensor_outputs:=false"]))
        runs["sensor"].append(measure(args.seconds, ["-p", "sensor_outputs:=true"]))
        runs["plain_fast"].append(measure(args.seconds, ["-p", "sensor_outputs:=false", "-p", "realtime:=false"]))
        runs["sensor_fast"].append(measure(args.seconds, ["-p", "sensor_outputs:=true", "-p", "realtime:=false"]))

    def median_run(rs):
        return sorted(rs, key=lambda r: float(r[key]))[len(rs) // 2]

    plain, sensor = median_run(runs["plain"]), median_run(runs["sensor"])
    print(f"# sim_node live at 51.2 kHz, one subscriber to mesh_displacement in another process, {args.rounds} "
          f"alternated runs of {args.seconds:g} s per configuration; the median run of each")
    print("| figure | dimensionless stream only | with physical outputs and accelerometers |")
    print("|---|---|---|")
    for k in plain:
        print(f"| {k} | {plain[k]} | {sensor[k]} |")
    fast_key = "achieved real-time factor (simulated s received / wall s) = headroom"
    fast = {name: sorted(runs[name], key=lambda r: float(r[fast_key]))[len(runs[name]) // 2]
            for name in ("plain_fast", "sensor_fast")}
    print("\n# the same, as fast as it goes (realtime:=false), the same subscriber; the median run of each")
    print("| figure | dimensionless stream only | with physical outputs and accelerometers |")
    print("|---|---|---|")
    for k in fast["plain_fast"]:
        print(f"| {k} | {fast['plain_fast'][k]} | {fast['sensor_fast'][k]} |")
    print("real-time factors, run by run: dimensionless "
          f"{[float(r[fast_key]) for r in runs['plain_fast']]}, with physical outputs "
          f"{[float(r[fast_key]) for r in runs['sensor_fast']]}")
    shares = {name: [float(r[key]) for r in runs[name]] for name in ("plain", "sensor")}
    ratios = [b / a - 1 for a, b in zip(shares["plain"], shares["sensor"])]
    print(f"\ncompute shares, run by run: dimensionless {shares['plain']}, with physical outputs {shares['sensor']}")
    print(f"physical outputs cost, pair by pair: {', '.join(f'{100 * r:.1f} %' for r in ratios)}; "
          f"median {100 * sorted(ratios)[len(ratios) // 2]:.1f} % more compute than the dimensionless stream")


if __name__ == "__main__":
    main()
