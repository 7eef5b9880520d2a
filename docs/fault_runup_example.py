"""A run-up with a sun tooth fault growing in severity, recorded to MCAP, and an indicator plotted from it.

Run (after scripts/bootstrap.sh): .venv/bin/python docs/fault_runup_example.py [--seconds 16]
Writes recordings/fault_runup/*.mcap and the figure (--figure, default docs/figures/fault_runup.png), prints the
table. Uses the caller's ROS_DOMAIN_ID, or a random one with localhost-only discovery.

sim_node runs in real time with a sun tooth fault (fault_error 4 b_c, severity 0);
the script ramps the input speed from 1500 to 3000 rad/s (speed topic,
speed_ramp_limit 150 rad/s^2, 10 s), then, at 3000 rad/s, raises fault_severity in
steps to 0.9 (parameter service), while recorder_node records everything. The plot
is read back from the recording only: with the speed held, the RMS and the
sideband-energy ratio of the stage-1 accelerometer rise with the severity.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=24.0)
    parser.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "fault_runup.png"),
                        help="where the figure goes (default: the README's figure)")
    args = parser.parse_args()
    out_dir = ROOT / "recordings" / "fault_runup"
    out_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if "ROS_DOMAIN_ID" not in env:  # the caller's domain, else a random one kept to this machine
        env["ROS_DOMAIN_ID"] = str(random.randint(1, 200))
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    env.setdefault("ROS_LOG_DIR", str(out_dir / "ros_log"))
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")})
    params = str(ROOT / "config" / "paper.yaml")
    before = set(out_dir.glob("*.mcap"))
    procs = [
        subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.recorder_node", "--ros-args", "--params-file",
                          params, "-p", f"record_dir:={out_dir}"], env=env),
        subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.analysis_node", "--ros-args", "--params-file",
                          params], env=env),
        subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.nodes.sim_node", "--ros-args", "--params-file",
                          params, "-p", "input_speed:=1500.0", "-p", "fault_gear:=sun", "-p", "fault_error:=4.0",
                          "-p", "speed_ramp_limit:=150.0", "-p", "xi:=0.12"], env=env),
    ]
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node("fault_runup_driver")
    speed = node.create_publisher(Float64, "/speed", 10)
    client = node.create_client(SetParameters, "/sim_node/set_parameters")
    try:
        def sim_node_matched() -> bool:
            # recorder_node subscribes to /speed too: a count of one may be the recorder alone
            readers = node.get_subscriptions_info_by_topic("/speed")
            return (any(r.node_name == "sim_node" for r in readers)
                    and speed.get_subscription_count() >= len(readers))

        deadline = time.monotonic() + 60
        while (not client.service_is_ready() or not sim_node_matched()) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        speed.publish(Float64(data=3000.0))  # the run-up, at the node's ramp limit (10 s)
        start = time.monotonic()
        run_up = 11.0
        while time.monotonic() < start + run_up:
            rclpy.spin_once(node, timeout_sec=0.1)
        severities = [0.15, 0.3, 0.45, 0.6, 0.75, 0.9]
        hold = (args.seconds - run_up) / len(severities)
        for k, sev in enumerate(severities):
            req = SetParameters.Request(parameters=[Parameter(name="fault_severity", value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=float(sev)))])
            fut = client.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
            while time.monotonic() < start + run_up + (k + 1) * hold:
                rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
            p.wait(timeout=30)
        node.destroy_node()
        rclpy.shutdown()

    from gear_dynamics_ros.recording.reader import read_messages

    files = sorted(set(out_dir.glob("*.mcap")) - before)
    rows = []
    for path in files:
        for topic, _t, log_ns, _p, msg in read_messages(path, topics=["/diagnostics"]):
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                if st.name.endswith("condition"):
                    rows.append((log_ns * 1e-9, float(values["sideband_ratio"]), float(values["fault_severity"]),
                                 float(values["kurtosis"]), float(values["rms"])))
                elif st.name.endswith("simulation") and rows:
                    rows[-1] = rows[-1] + (float(values["input_speed_rad_s"]),)
    rows = [r for r in rows if len(r) == 6]
    data = np.array(rows)
    data[:, 0] -= data[0, 0]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(data[:, 0], data[:, 4], "o-", label="RMS (m/s^2), stage-1 accelerometer, last 1 s")
    a1.set_ylabel("RMS (m/s^2)")
    a1b = a1.twinx()
    a1b.plot(data[:, 0], data[:, 1], "gs-", label="sideband energy / mesh energy")
    a1b.set_ylabel("sideband ratio")
    a1.legend(loc="upper left", fontsize=8)
    a1b.legend(loc="lower right", fontsize=8)
    a1.set_title(f"read back from {files[0].name}", fontsize=9)
    a2.plot(data[:, 0], data[:, 2], "r.-", label="fault_severity")
    a2.set_ylabel("severity")
    ax = a2.twinx()
    ax.plot(data[:, 0], data[:, 5], "k--", label="input speed (rad/s)")
    ax.set_ylabel("input speed (rad/s)")
    a2.set_xlabel("wall time (s)")
    a2.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.figure, dpi=120)
    print("| t (s) | fault_severity | input speed (rad/s) | rms (m/s^2) | sideband ratio | kurtosis |")
    print("|---|---|---|---|---|---|")
    for t, side, sev, kurt, rms, spd in data:
        print(f"| {t:.1f} | {sev:.2f} | {spd:.0f} | {rms:.4g} | {side:.3f} | {kurt:.3f} |")
    print("recording:", ", ".join(str(f) for f in files))


if __name__ == "__main__":
    main()
