"""view_node with bad values: one line and a safe state (the rest of the view goes on), over real DDS."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from gear_dynamics_ros.nodes import view_channels as vc
from tests.support import ROOT

pytestmark = pytest.mark.ros


def view_statuses(probe) -> list[dict]:
    from diagnostic_msgs.msg import DiagnosticArray

    got: list[dict] = []

    def on_diag(msg):
        for s in msg.status:
            if s.name == "view_node: view":
                got.append({"level": s.level, "message": s.message, **{kv.key: kv.value for kv in s.values}})

    probe.subs["view_diagnostics"] = probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    return got


def set_view_parameters(probe, *params):
    from rcl_interfaces.srv import SetParameters

    client = probe.node.create_client(SetParameters, "/view_node/set_parameters")
    probe.until(client.service_is_ready, 30, "/view_node/set_parameters")
    future = client.call_async(SetParameters.Request(parameters=[p.to_parameter_msg() for p in params]))
    probe.until(future.done, 15, "the set_parameters response")
    return future.result().results


def test_unknown_signal_is_one_line_and_the_rest_goes_on(launch, view, clients):
    from rclpy.parameter import Parameter

    sim, probe = launch()
    statuses = view_statuses(probe)
    proc, url = view("-p", "signals:=[x_r1p1, a_stage3]")

    def until(predicate, timeout, what):
        assert proc.alive(), proc.stderr()[-3000:]
        return probe.spin_until(predicate, timeout, what, sim)

    probe.until = until
    client = clients(url)
    client.subscribe(sorted(client.wait_channels(7)))
    wave = vc.WAVEFORM + "x_r1p1"
    probe.until(lambda: len(client.of(wave)) >= 3, 60, "x_r1p1 waveforms")
    line = "signals: 'a_stage3' is not a column of the stream; allowed: "
    err = probe.until(lambda: next((s for s in statuses if line in s["message"]), None), 15, "the ERROR status")
    assert err["level"] == b"\x02" and err["shown"] == "x_r1p1" and "accelerometer: a_stage1, a_stage2" in err["message"]
    logged = [ln for ln in proc.stderr().splitlines() if line in ln]
    assert len(logged) == 1, logged  # said once, not at every batch
    assert not client.of(vc.WAVEFORM + "a_stage3")

    # at runtime: a smaller window is taken at once; an unknown Poincare channel is refused with the allowed names
    (ok,) = set_view_parameters(probe, Parameter("waveform_points", value=256))
    (refused,) = set_view_parameters(probe, Parameter("poincare_channel", value="x_nope"))
    assert ok.successful
    assert not refused.successful and refused.reason.startswith("poincare_channel: unknown channel 'x_nope'; allowed:")
    assert "x_r1p1" in refused.reason
    changed = time.monotonic()
    probe.until(lambda: len([r for r in client.of(wave) if r.at > changed + 0.5]) >= 3, 30, "waveforms after")
    assert {len(r.doc["time"]) for r in client.of(wave) if r.at > changed + 0.5} == {256}
    assert max(len(r.doc["time"]) for r in client.of(wave) if r.at < changed) == 512
    t = np.array(client.of(wave)[-1].doc["time"])
    assert np.allclose(np.diff(t), 1 / 51200.0, rtol=0, atol=1e-9)
    assert proc.stop() == 0 and "Traceback" not in proc.stderr()


def test_a_port_in_use_stops_the_node_with_one_line(ros_env):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.view_node", "--ros-args", "-p",
                               f"port:={port}"], cwd=ROOT, env=ros_env["env"], capture_output=True, text=True,
                              timeout=120, check=False)
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("[FATAL] [view_node]: ") and f"port = {port}: cannot listen there" in lines[0]
    assert "Address already in use" in lines[0]


def run_view(env: dict, *ros_args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.nodes.view_node", "--ros-args", "--params-file",
                           "config/paper.yaml", *ros_args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120, check=False, stdin=subprocess.DEVNULL)


def test_the_shared_gate_checks_view_node_parameters(ros_env, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("view_node:\n  ros__parameters:\n    waveform_pionts: 256\n")
    for args, words in ((["--params-file", str(bad)], ["unknown parameter 'waveform_pionts'",
                                                        "nearest known: 'waveform_points'", str(bad)]),
                        (["-p", "signals:=[x_r1p1, x_r1p1]"], ["signals = ['x_r1p1', 'x_r1p1']: allowed: 1 to 8"]),
                        (["-p", "host:=localhost"], ["host = 'localhost': not an IP address"]),
                        (["-p", "waveform_rate:=0.0"], ["waveform_rate", "out of range", "Min: 0.1"])):
        proc = run_view(ros_env["env"], "-p", "port:=0", *args)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 1 and len(lines) == 1, proc.stderr
        assert lines[0].startswith("[FATAL] [view_node]: invalid parameters: ")
        assert all(w in lines[0] for w in words), lines[0]
