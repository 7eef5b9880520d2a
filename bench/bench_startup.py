"""Time from a node's launch to its first mesh_displacement message, for each way the package is installed.

    .venv/bin/python bench/bench_startup.py [--colcon-prefix install/gear_dynamics_ros] [--pip-target DIR] [--runs 3]

Install paths: the venv of scripts/bootstrap.sh (``.venv/bin/sim_node``) and, with --colcon-prefix,
a plain ``colcon build`` (the ament prefix's ``lib/gear_dynamics_ros/sim_node``, which
``ros2 run gear_dynamics_ros sim_node`` starts) and, with --pip-target, a bare ``pip install``
followed by its one-line warm-up. For each start it also reports the samples the
node dropped in its first seconds (its /diagnostics ``dropped_samples``: anything compiled or
loaded after the real-time clock started shows there). Loopback only, a random ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def ament_env(prefix: Path) -> dict[str, str]:
    env = dict(os.environ)
    site = next(prefix.glob("lib/python3*/site-packages"))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", sys.prefix)])
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    return env


def pip_target_install(target: Path) -> tuple[list[str], dict[str, str]]:
    """A bare pip install of this repository into target and its warm-up; (sim_node command, environment)."""
    if target.exists():
        raise SystemExit(f"--pip-target {target}: exists; give a new directory")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(ROOT)],
                   check=True)
    env = dict(os.environ, PYTHONPATH=str(target))
    subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", "warmup"], env=env, cwd=target, check=True,
                   stdout=subprocess.DEVNULL)
    return [sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node"], env


def first_message(command: list[str], env: dict[str, str], timeout: float = 600.0) -> dict[str, float]:
    """Launch command; (seconds to the first mesh_displacement message, samples dropped in the first 3 s)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes.live import discovery_profile

    domain = random.randint(1, 200)
    logs = Path(tempfile.mkdtemp(prefix="startup_"))
    env = dict(env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(logs),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(discovery_profile()))
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")})
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("startup_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got: dict[str, float] = {}
    dropped: list[int] = []
    node.create_subscription(Float64MultiArray, "/mesh_displacement",
                             lambda _m: got.setdefault("first", time.monotonic()),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: dropped.extend(
        int(kv.value) for s in m.status if s.name.endswith(": simulation") for kv in s.values
        if kv.key == "dropped_samples"), 100)
    start = time.monotonic()
    proc = subprocess.Popen(command + ["--ros-args", "--params-file", str(ROOT / "config" / "paper.yaml")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while "first" not in got and time.monotonic() - start < timeout and proc.poll() is None:
            executor.spin_once(timeout_sec=0.01)
        first = got.get("first", float("nan")) - start
        end = time.monotonic() + 3.5
        while time.monotonic() < end and proc.poll() is None:
            executor.spin_once(timeout_sec=0.01)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return {"first_message_s": round(first, 2), "dropped_samples_first_3s": max(dropped, default=-1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--colcon-prefix", type=Path, help="install/gear_dynamics_ros of a colcon workspace")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--pip-target", type=Path, metavar="DIR",
                        help="also a bare pip install: `pip install --no-deps --target DIR .` of this repository, then "
                             "its one-line warm-up (DIR must not exist)")
    parser.add_argument("--json", action="store_true", help="also print every run as JSON")
    args = parser.parse_args()
    paths = {"venv (scripts/bootstrap.sh)": ([str(ROOT / ".venv" / "bin" / "sim_node")], dict(os.environ))}
    if args.colcon_prefix:
        prefix = args.colcon_prefix.resolve()
        paths["colcon build (ros2 run path)"] = ([str(prefix / "lib" / "gear_dynamics_ros" / "sim_node")],
                                                ament_env(prefix))
    if args.pip_target:
        paths["pip install --target, then gear-dynamics warmup"] = pip_target_install(args.pip_target.resolve())
    results = {}
    print("| install path | first message after launch (s), each run | median (s) | samples dropped in the first 3 s |")
    print("|---|---|---|---|")
    for name, (command, env) in paths.items():
        runs = [first_message(command, env) for _ in range(args.runs)]
        results[name] = runs
        firsts = sorted(r["first_message_s"] for r in runs)
        print(f"| {name} | {', '.join(f'{f:.2f}' for f in firsts)} | {firsts[len(firsts) // 2]:.2f} | "
              f"{', '.join(str(r['dropped_samples_first_3s']) for r in runs)} |")
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
