"""The README's first command: `gear-dynamics live` runs the three nodes, records, and summarises the file."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.support import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_live_records_a_gapless_run_and_summarises_it(ros_env, tmp_path):
    from mcap.reader import make_reader

    record = tmp_path / "rec"
    proc = subprocess.run(
        # input_speed written as a whole number: sim_node declares it a double, so live must pass 3000.0
        [sys.executable, "-m", "gear_dynamics_ros.cli", "live", "--seconds", "2", "--record-dir", str(record), "--json",
         "--set", "input_speed=3000"],
        env=ros_env["env"], cwd=ROOT, capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL,
        check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    summary = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert summary["exit_codes"] == {"sim_node": 0, "analysis_node": 0, "recorder_node": 0}
    (rec,) = summary["recordings"]
    assert rec["sample_gaps"] == 0 and rec["samples"] > 51200
    assert {"/mesh_displacement", "/poincare", "/mesh_physical", "/accelerometer", "/diagnostics", "/spectrum",
            "/motion"} <= set(rec["messages"])
    assert rec["motion"]["label"] == "period-1"  # the paper case at xi 0.1 from the initial state
    # the stage-1 mesh frequency: w_s Z_s Z_r / (Z_s + Z_r) / 2 pi = 3000 * 14 * 64 / 78 / 2 pi = 5484.5 Hz
    # (5712.5 Hz at the preset's 3123.5 rad/s); the spectrum's bins are 12.5 Hz wide
    assert abs(rec["spectrum_peak_hz"] - 3000 * 14 * 64 / 78 / (2 * 3.141592653589793)) < 10
    with open(rec["file"], "rb") as f:  # finalised: summary and statistics agree with the summary printed
        stats = make_reader(f).get_summary().statistics
    assert stats.message_count == sum(rec["messages"].values())
