"""The ``gear-dynamics`` command line, run as a real subprocess.

Expected values come from MODEL.md (section 5: w_d = 33 849 rad/s, Omega_1 = 1.06;
section 7: one Poincare event per stage-1 mesh period T = 2 pi / Omega_1) and
the paper preset's sample rate (51 200 Hz), by hand.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support import PAPER_CHANNELS

REPO = Path(__file__).resolve().parents[1]

# ---- MODEL.md sections 5-6, by hand ----------------------------------------
_M_S1, _M_P1, _M_C1 = 6.355e-4 / 0.033**2, 0.005 / 0.058**2, 0.053 / 0.092**2
M_EQ1 = 1.0 / (1.0 / _M_S1 + 1.0 / _M_P1 + 1.0 / _M_C1)
W_D = math.sqrt(4.5e8 / M_EQ1)  # 33 849 rad/s
OMEGA = 1.06
SAMPLE_RATE = 51200.0
DTAU = W_D / SAMPLE_RATE  # tau per output sample
PERIOD = 2 * math.pi / OMEGA  # stage-1 mesh period in tau

FAST = ["--transient-periods", "10"]


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gear_dynamics_ros.cli", *args],
        cwd=REPO,
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def ok(*args: str) -> subprocess.CompletedProcess:
    proc = run_cli(*args)
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc


def summary(*args: str) -> dict:
    return json.loads(ok("simulate", *args, "--json").stdout)


def test_hand_scales():
    assert W_D == pytest.approx(33849, abs=0.5)


def test_text_summary_reports_real_time_factor_and_poincare_events():
    proc = ok("simulate", "--periods", "20", *FAST)
    out = proc.stdout
    assert re.search(r"real-time factor\s+[0-9.]+(e[+-]?\d+)?", out), out
    m = re.search(r"poincare\s+(\d+) events", out)
    assert m, out
    assert int(m.group(1)) == 20  # one per stage-1 mesh period
    assert "Traceback" not in proc.stderr


def test_json_summary():
    s = summary("--periods", "20", *FAST)
    assert s["recorded_samples"] == math.ceil(20 * PERIOD / DTAU)
    assert s["recorded_samples"] == 180
    assert s["poincare_events"] == 20
    assert s["w_d_rad_s"] == pytest.approx(W_D, rel=1e-9)
    assert s["omega_m"] == OMEGA and s["xi"] == 0.1 and s["backlash"] == 1.0
    assert s["sample_rate_hz"] == SAMPLE_RATE
    assert s["transient_periods"] == 10
    assert s["recorded_span_s"] == pytest.approx(180 / SAMPLE_RATE, rel=1e-12)
    assert s["input_speed_rad_s"] == pytest.approx(OMEGA * W_D * 78 / (14 * 64), rel=1e-9)
    assert s["real_time_factor"] > 0
    # transient (ceil(10 T / dtau) samples) plus the recorded ones
    total = math.ceil(10 * PERIOD / DTAU) + 180
    assert s["simulated_total_s"] == pytest.approx(total * DTAU / W_D, rel=1e-9)
    assert len(s["initial_x"]) == 15


def test_npz_output(tmp_path):
    out = tmp_path / "run.npz"
    s = summary("--periods", "20", *FAST, "--out", str(out))
    assert out.is_file()
    n = math.ceil(20 * PERIOD / DTAU)
    with np.load(out) as data:
        for key in ("t", "tau", "x", "xdot", "channels", "poincare_tau", "poincare_x", "poincare_xdot", "parameters"):
            assert key in data.files, key
        t, tau, x, xdot = data["t"], data["tau"], data["x"], data["xdot"]
        assert x.shape == (n, 15) and xdot.shape == (n, 15)
        assert tau.shape == (n,) and t.shape == (n,)
        assert [str(c) for c in data["channels"]] == PAPER_CHANNELS
        np.testing.assert_allclose(t, tau / W_D, rtol=1e-12)
        np.testing.assert_allclose(np.diff(tau), DTAU, rtol=1e-9)
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(xdot))
        ptau = data["poincare_tau"]
        assert ptau.shape == (20,) == (s["poincare_events"],)
        assert data["poincare_x"].shape == (20, 15) and data["poincare_xdot"].shape == (20, 15)
        np.testing.assert_allclose(np.diff(ptau), PERIOD, rtol=1e-9)
        # at stage-1 mesh phase 2 pi k: tau a whole number of periods
        k = ptau / PERIOD
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)
        # inside the recorded span
        assert ptau[0] >= tau[0] - DTAU and ptau[-1] <= tau[-1] + 1e-9
        params = json.loads(str(data["parameters"]))
        assert params["xi"] == 0.1 and params["planets"] == [3, 4] and params["transient_periods"] == 10


def test_csv_output(tmp_path):
    out = tmp_path / "run.csv"
    ok("simulate", "--periods", "20", *FAST, "--out", str(out))
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert ",".join(header).startswith("t,tau,x_s1p1")
    assert header[: 2 + 15] == ["t", "tau"] + PAPER_CHANNELS
    assert len(header) == 2 + 2 * 15
    assert len(body) == math.ceil(20 * PERIOD / DTAU)
    values = np.array(body, dtype=float)
    assert values.shape[1] == len(header)
    np.testing.assert_allclose(values[:, 0], values[:, 1] / W_D, rtol=1e-8)
    np.testing.assert_allclose(np.diff(values[:, 1]), DTAU, rtol=1e-6)


def test_bad_set_exits_2_naming_the_key():
    proc = run_cli("simulate", "--periods", "2", *FAST, "--set", "xi=-1")
    assert proc.returncode == 2
    assert "xi" in proc.stderr and "-1" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_unknown_output_extension_exits_2(tmp_path):
    out = tmp_path / "run.txt"
    proc = run_cli("simulate", "--periods", "2", *FAST, "--out", str(out))
    assert proc.returncode == 2
    assert ".txt" in proc.stderr and ".npz" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_missing_output_directory_exits_2(tmp_path):
    out = tmp_path / "no_such_dir" / "run.npz"
    proc = run_cli("simulate", "--periods", "2", *FAST, "--out", str(out))
    assert proc.returncode == 2
    assert "no_such_dir" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("make", ["directory", "read_only_dir", "under_a_file"])
def test_unwritable_output_exits_2_before_the_run(tmp_path, make):
    if make == "directory":
        out = tmp_path / "run.npz"
        out.mkdir()
    elif make == "read_only_dir":
        # /proc refuses new files even to root, which a chmod would not
        out = Path("/proc") / "gear_dynamics_test_run.npz"
    else:
        (tmp_path / "plain_file").write_text("")
        out = tmp_path / "plain_file" / "run.npz"
    proc = run_cli("simulate", "--periods", "2", *FAST, "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert "--out" in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stdout == "", "refused before the run"


def test_bifurcate_plot_path_is_checked_before_the_sweep(tmp_path):
    proc = run_cli("bifurcate", "--param", "omega_m", "--start", "1.0", "--stop", "1.1", "--num", "2",
                   "--out", str(tmp_path / "ok.npz"), "--plot", "/proc/gear_dynamics_test.png")
    assert proc.returncode == 2, proc.stderr
    assert "--plot" in proc.stderr and "cannot write" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "ok.npz").exists()


@pytest.mark.parametrize("assignment, needles", [
    ("nosuchkey=1", ["unknown parameter 'nosuchkey'"]),
    ("xi=-1", ["xi", "-1", "below 0"]),
    ("realtime=3", ["realtime", "true or false"]),
    ("batch_rate=0", ["batch_rate = 0", "below 1", "[1, 1000] Hz"]),
    ("xi", ["expected key=value"]),
])
def test_live_refuses_a_bad_set_before_any_node_starts(tmp_path, assignment, needles):
    record = tmp_path / "rec"
    proc = run_cli("live", "--seconds", "1", "--record-dir", str(record), "--set", assignment)
    assert proc.returncode == 2, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and "exited early" not in proc.stderr
    assert not record.exists(), "nothing started, nothing written"


def test_live_refuses_an_unwritable_record_dir(tmp_path):
    (tmp_path / "plain_file").write_text("")
    for where, needle in ((tmp_path / "plain_file", "not a directory"), (Path("/proc/gear_dynamics_rec"), "cannot")):
        proc = run_cli("live", "--seconds", "1", "--record-dir", str(where))
        assert proc.returncode == 2, proc.stderr
        assert "--record-dir" in proc.stderr and needle in proc.stderr and "Traceback" not in proc.stderr


def test_duration_sets_sample_count():
    s = summary("--duration", "0.001", *FAST)
    assert s["recorded_samples"] == round(0.001 * SAMPLE_RATE) == 51
    assert s["recorded_span_s"] == pytest.approx(51 / SAMPLE_RATE, rel=1e-12)


def test_non_positive_duration_exits_2():
    proc = run_cli("simulate", "--duration", "0", *FAST)
    assert proc.returncode == 2 and "duration" in proc.stderr


def test_input_speed_changes_omega_m():
    s = summary("--periods", "2", *FAST, "--set", "input_speed=3000")
    # MODEL.md sections 3 and 5: Omega_1 = w_s Z_s Z_r / (Z_s + Z_r) / w_d
    assert s["omega_m"] == pytest.approx(3000 * 14 * 64 / 78 / W_D, rel=1e-9)
    assert s["omega_m"] == pytest.approx(1.0181, abs=1e-4)
    assert s["input_speed_rad_s"] == pytest.approx(3000.0, rel=1e-9)
    assert s["recorded_samples"] == math.ceil(2 * 2 * math.pi / s["omega_m"] / DTAU)


def test_sample_rate_option():
    s = summary("--periods", "2", *FAST, "--sample-rate", "25600")
    assert s["sample_rate_hz"] == 25600.0
    assert s["recorded_samples"] == math.ceil(2 * PERIOD / (W_D / 25600.0))


def test_layered_config_file(tmp_path):
    layer = tmp_path / "xi.yaml"
    layer.write_text("sim_node: {ros__parameters: {xi: 0.05}}\n")
    s = summary("--config", str(REPO / "config" / "paper.yaml"), "--config", str(layer), "--periods", "2", *FAST)
    assert s["xi"] == 0.05 and s["omega_m"] == OMEGA


@pytest.mark.parametrize("args, needle", [
    (["--periods", "inf"], "--periods"), (["--duration", "inf"], "--duration"),
    (["--duration", "1e-9"], "shorter than half a sample"),
])
def test_infinite_or_empty_spans_exit_2(args, needle):
    proc = run_cli("simulate", *args, *FAST)
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr


def test_upper_case_npz_is_written_where_asked(tmp_path):
    out = tmp_path / "run.NPZ"
    ok("simulate", "--periods", "2", *FAST, "--out", str(out))
    assert out.is_file() and not (tmp_path / "run.NPZ.npz").exists()
    assert "x" in np.load(out).files


def test_summary_counts_the_run_not_the_warm_up():
    s = summary("--duration", str(1 / SAMPLE_RATE), "--transient-periods", "0")
    assert s["recorded_samples"] == 1
    assert 3 <= s["rk4_steps"] <= 4, "one sample is 3 steps (4 if a contact change cuts one); +3 for a warm-up"


def test_a_record_longer_than_a_kernel_chunk_is_the_stepper_run_split_anyhow(tmp_path):
    """The record (70 000 samples, more than the transient's chunks of 65 536) is the paper model's run as
    MeshStepper gives it in calls of 997 and 1000 samples, every sample in place (call splits are bit-identical
    by the kernel's contract): nothing dropped, repeated or shifted where the command's calls meet."""
    from gear_dynamics_ros.cli import CHUNK_SAMPLES
    from gear_dynamics_ros.model.parameters import default_preset_path, load_parameters
    from gear_dynamics_ros.solver.stepper import MeshStepper

    n = 70_000
    assert n > CHUNK_SAMPLES
    out = tmp_path / "run.npz"
    summary("--duration", str(n / SAMPLE_RATE), *FAST, "--out", str(out))
    st = MeshStepper(load_parameters([default_preset_path("paper")], ["transient_periods=10"]))
    transient = math.ceil(10 * PERIOD / DTAU - 1e-9)
    st.tune(transient + n)
    left = transient
    while left > 0:
        left -= len(st.advance(min(left, 997)))
    x = np.concatenate([st.advance(min(1000, n - k)).x for k in range(0, n, 1000)])
    with np.load(out) as data:
        assert data["x"].shape == (n, 15)
        np.testing.assert_array_equal(data["x"], x)
