"""`gear-dynamics live --view`: the main job with view_node as a fourth process, seen by a protocol client."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time

import pytest

from tests.support import ROOT, free_port

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def lines_of(stream) -> queue.Queue:
    out: queue.Queue = queue.Queue()

    def pump():
        for line in stream:
            out.put(line)
        out.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return out


def test_live_view_prints_its_url_and_streams(ros_env, tmp_path, clients):
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gear_dynamics_ros.cli", "live", "--seconds", "8", "--record-dir", str(tmp_path / "rec"),
         "--json", "--view", "--view-port", str(port)],
        env=ros_env["env"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
        text=True)
    try:
        stdout = lines_of(proc.stdout)
        seen: list[str] = []
        deadline = time.monotonic() + 120
        while not any(line.startswith("view: ") for line in seen):
            line = stdout.get(timeout=max(deadline - time.monotonic(), 0.1))
            assert line is not None and time.monotonic() < deadline, f"no view line in {seen}\n{proc.stderr.read()}"
            seen.append(line)
        assert seen[-1] == f"view: ws://127.0.0.1:{port}\n"
        connected = time.monotonic()
        client = clients(seen[-1].split()[1])
        topics = client.wait_channels(4, timeout=5)
        client.subscribe(sorted(topics))
        while time.monotonic() < connected + 5 and len(client.received) < 20:
            time.sleep(0.05)
        assert len(client.received) >= 20, {t: len(client.of(t)) for t in topics}
        assert len({r.topic for r in client.received}) >= 3
        client.close()
        proc.wait(timeout=120)
        rest = "".join(iter(lambda: stdout.get(timeout=10), None))  # the pump's lines, up to its end
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, proc.stderr.read()
    summary = json.loads(rest[rest.index("{"):])
    assert summary["exit_codes"] == {"sim_node": 0, "analysis_node": 0, "recorder_node": 0, "view_node": 0}
