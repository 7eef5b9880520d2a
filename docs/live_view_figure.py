"""The live view's figure and rates: `gear-dynamics live --view`, a Foxglove protocol client on 127.0.0.1.

Run: .venv/bin/python docs/live_view_figure.py   (writes docs/figures/live_view.png, prints the rates table)

The client speaks the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1, the `websockets` package) as
Foxglove does, subscribes to every channel, and keeps what arrives; halfway through the run it sends damping
xi = 0.03 on /damping (the Poincare scatter starts afresh). The figure draws, with matplotlib, the messages the
panels of config/foxglove_layout.json draw: the newest of each array channel, the scalars over time.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures" / "live_view.png"


def start_live(seconds: float, record_dir: str, env: dict[str, str]) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "gear_dynamics_ros.cli", "live", "--view", "--view-port", "0",
                             "--seconds", str(seconds), "--record-dir", record_dir], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        print(line, end="", flush=True)
        if line.startswith("view: "):
            return proc, line.split()[1]
    raise SystemExit(f"live ended without a view line (exit {proc.wait()})")


def collect(url: str, until: float, got: list) -> None:
    """Subscribe to every advertised channel; append (topic, receipt time, message) until `until`."""
    with connect(url, subprotocols=["foxglove.sdk.v1"], proxy=None, compression=None, max_size=None) as ws:
        channels: dict[int, str] = {}
        subs: dict[int, str] = {}
        while time.monotonic() < until:
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:
                return
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "advertise":
                    new = [c for c in op["channels"] if c["id"] not in channels]
                    channels.update({c["id"]: c["topic"] for c in new})
                    start = len(subs) + 1
                    subs.update({start + i: c["topic"] for i, c in enumerate(new)})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": start + i, "channelId": c["id"]} for i, c in enumerate(new)]}))
            elif frame[0] == 1:  # MessageData: opcode, uint32 subscription, uint64 timestamp, payload
                sub = int.from_bytes(frame[1:5], "little")
                got.append((subs[sub], time.monotonic(), json.loads(frame[13:])))


def send_damping(domain: int, xi: float) -> float:
    """Publish xi on /damping once sim_node, analysis_node, view_node and recorder_node subscribe (a message sent
    before sim_node matches never reaches it); returns when (time.monotonic)."""
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import Float64

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("live_view_figure", context=context)
    pub = node.create_publisher(Float64, "/damping", 10)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 4 and time.monotonic() < deadline:
        time.sleep(0.05)
    pub.publish(Float64(data=xi))
    sent = time.monotonic()
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return sent


def points(doc: dict) -> int:
    for key in ("time", "frequency_hz", "x"):
        if key in doc:
            return len(doc[key])
    return 1


def rates(got: list, since: float, until: float) -> list[tuple[str, float, float]]:
    """(channel, messages/s, points/s) over [since, until)."""
    out = []
    for topic in sorted({t for t, _, _ in got}):
        inside = [d for t, at, d in got if t == topic and since <= at < until]
        out.append((topic, len(inside) / (until - since), sum(points(d) for d in inside) / (until - since)))
    return out


def figure(got: list, changed: float, path: Path) -> None:
    last = {t: d for t, _, d in got}
    fig, ax = plt.subplots(2, 3, figsize=(15, 7.5))
    for a, signal, unit in ((ax[0, 0], "x_r1p1", "xbar"), (ax[1, 0], "a_stage1", "m/s^2")):
        d = last[f"/view/waveform/{signal}"]
        a.plot(d["time"], d["value"], lw=0.8)
        a.set(title=f"/view/waveform/{signal}: newest {len(d['time'])} samples", xlabel="simulated time [s]",
              ylabel=unit)
        a.ticklabel_format(axis="x", useOffset=False)
    s = last["/view/spectrum"]
    ax[0, 1].plot(s["frequency_hz"], s["power_db"], lw=0.7)
    ax[0, 1].set(title=f"/view/spectrum ({s['channel']}), peak {s['peak_hz']:.1f} Hz", xlabel="frequency [Hz]",
                 ylabel="dB re 1/Hz")
    before = [d for t, at, d in got if t == "/view/poincare" and at < changed][-1]
    after = last["/view/poincare"]
    ax[1, 1].plot(after["x"], after["dxdtau"], ".", ms=1.5, color="tab:orange",
                  label=f"after xi = 0.03 ({after['count']} points)")
    ax[1, 1].plot(before["x"], before["dxdtau"], "o", ms=8, color="tab:red", mec="black", zorder=3,
                  label=f"xi = 0.1 ({before['count']} points)")
    ax[1, 1].set(title="/view/poincare (x_r1p1)", xlabel="xbar", ylabel="dxbar/dtau")
    ax[1, 1].legend(loc="upper right", fontsize=8)
    t0 = got[0][1]
    for a, series in ((ax[0, 2], [("/view/motion", "class_code"), ("/view/motion", "zero_one_k"),
                                  ("/view/indicators", "real_time_factor")]),
                      (ax[1, 2], [("/view/indicators", "kurtosis"), ("/view/indicators", "crest_factor"),
                                  ("/view/indicators", "rms")])):
        for topic, key in series:
            pts = [(at - t0, d[key]) for t, at, d in got if t == topic and d.get(key) is not None]
            if pts:
                a.plot(*zip(*pts, strict=True), ".-", label=key)
        a.axvline(changed - t0, color="grey", ls=":", lw=1)
        a.set(xlabel="wall time since connecting [s]")
        a.legend(fontsize=8)
    ax[0, 2].set(title="/view/motion, /view/indicators")
    ax[1, 2].set(title="condition indicators (stage-1 accelerometer)")
    fig.suptitle("The live view's channels as a Foxglove protocol client received them during gear-dynamics live "
                 "--view (drawn with matplotlib)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=16.0, help="the run's length (s, after start-up)")
    parser.add_argument("--out", default=str(FIG), help="the figure (.png)")
    args = parser.parse_args()
    domain = random.randint(1, 200)
    from gear_dynamics_ros.nodes.live import PROFILE_VARIABLES, discovery_profile

    settings = {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                **dict.fromkeys(PROFILE_VARIABLES, str(discovery_profile()))}
    os.environ.update(settings)  # this process's own node (the damping message) too
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_live(args.seconds, tmp, env)
        connected = time.monotonic()
        got: list = []
        reader = threading.Thread(target=collect, args=(url, connected + args.seconds - 1, got))
        reader.start()
        time.sleep(args.seconds / 2)
        changed = send_damping(domain, 0.03)
        reader.join()
        proc.stdout.read()
        proc.wait()
    xi = [d["xi"] for t, _, d in got if t == "/view/operating_point"]
    print(f"xi in force: {xi[0]} at the start, {xi[-1]} at the end")
    print(f"first message {got[0][1] - connected:.2f} s after connecting; "
          f"{sum(at < connected + 5 for _, at, _ in got)} messages in the first 5 s")
    rtf = [d["real_time_factor"] for t, at, d in got if t == "/view/indicators" and connected + 2 <= at < changed
           and d["real_time_factor"] is not None]
    print(f"measured from {2:g} s after connecting to the damping message ({changed - connected - 2:.1f} s); "
          f"sim_node's real-time factor {min(rtf):.2f} to {max(rtf):.2f}; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    print("| channel | messages/s | points/s |\n|---|---|---|")
    for topic, per_s, pts in rates(got, connected + 2, changed):
        print(f"| `{topic}` | {per_s:.2f} | {pts:,.0f} |")
    figure(got, changed, Path(args.out))
    print(args.out)


if __name__ == "__main__":
    main()
