"""Bifurcation sweeps of the gear model: continuation, classes, the CLI (parallel runs: test_parallel_sweep)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gear_dynamics_ros.analysis.bifurcation import SweepSettings, orbit_diagram, run_segment, split
from gear_dynamics_ros.analysis.sections import lyapunov, poincare_section
from gear_dynamics_ros.model.parameters import ParameterError, load_parameters
from gear_dynamics_ros.solver.stepper import MeshStepper
from tests.support import PAPER, ROOT

FAST = SweepSettings("xi", transient_periods=300, points=60, lyapunov_periods=200)


def params(*sets):
    return load_parameters([PAPER], list(sets))


def test_damping_orders_the_motion():
    """Light damping is chaotic (positive exponent), heavy damping periodic (negative)."""
    pts, _ = orbit_diagram(params(), FAST, [0.03, 0.12])
    light, heavy = pts
    assert light.motion.label == "chaotic" and light.motion.lyapunov > 0.01
    assert heavy.motion.label == "period-1" and heavy.motion.lyapunov < -0.01
    assert np.ptp(heavy.poincare) < 1e-3 * np.ptp(light.poincare)


def test_continuation_carries_the_state():
    """Two calls of one segment equal one call over both values."""
    p = params()
    both, _ = run_segment(p, FAST, [0.08, 0.09])
    _, state = run_segment(p, FAST, [0.08])
    second, _ = run_segment(p, FAST, [0.09], state)
    assert np.array_equal(both[1].poincare, second[0].poincare)


def test_sweeping_backlash_and_a_rebuilt_parameter():
    p = params()
    pts, _ = orbit_diagram(p, SweepSettings("backlash", 200, 30, lyapunov_periods=0), [0.5, 1.0])
    assert len(pts) == 2 and all(len(q.poincare) == 30 for q in pts)
    pts, _ = orbit_diagram(p, SweepSettings("torque_in", 200, 30, lyapunov_periods=0), [0.0, 20.0])
    assert not np.allclose(pts[0].poincare.mean(), pts[1].poincare.mean())


def test_structural_parameters_are_refused():
    with pytest.raises(ParameterError, match="planets"):
        orbit_diagram(params(), SweepSettings("planets"), [1.0])
    with pytest.raises(ParameterError, match="unknown"):
        orbit_diagram(params(), SweepSettings("nonsense"), [1.0])


def test_split_keeps_order_and_covers_everything():
    vals = list(range(11))
    parts = split(vals, 3)
    assert [v for part in parts for v in part] == vals and len(parts) == 3


def test_lyapunov_sections_come_from_the_reference_trajectory():
    st = MeshStepper(params("xi=0.12"))
    st.advance_periods(300)
    lam, sections = lyapunov(st, 50)
    assert lam < 0
    assert 45 <= len(sections) <= 51
    again = poincare_section(st, 5)
    assert np.all(np.diff(again.tau) > 0)


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "gear_dynamics_ros.cli", *args], cwd=cwd, capture_output=True,
                          text=True, env=dict(os.environ), timeout=300, check=False)


def test_cli_bifurcate_writes_the_documented_arrays(tmp_path):
    out, plot = tmp_path / "b.npz", tmp_path / "b.png"
    r = run_cli("bifurcate", "--param", "xi", "--start", "0.05", "--stop", "0.12", "--num", "3",
                "--transient-periods", "800", "--points", "40", "--lyapunov-periods", "100",
                "--out", str(out), "--plot", str(plot))
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["values"] == 3
    data = np.load(out)
    assert np.allclose(data["values"], [0.05, 0.085, 0.12])
    assert data["poincare"].shape == (3, 40)
    assert data["motion"].shape == (3,) and data["lyapunov"].shape == (3,)
    assert str(data["motion"][-1]) == "period-1"
    assert json.loads(str(data["parameters"]))["xi"] == 0.1  # the base parameters
    assert plot.stat().st_size > 10_000


def test_cli_bifurcate_both_directions(tmp_path):
    out = tmp_path / "b.npz"
    r = run_cli("bifurcate", "--param", "xi", "--start", "0.1", "--stop", "0.12", "--num", "2", "--direction",
                "both", "--transient-periods", "100", "--points", "20", "--lyapunov-periods", "0", "--out", str(out))
    assert r.returncode == 0, r.stderr
    data = np.load(out)
    assert list(data["branch"]) == ["up", "up", "down", "down"]
    assert np.allclose(data["values"], [0.1, 0.12, 0.12, 0.1])


def test_cli_classify_prints_one_json_object():
    r = run_cli("classify", "--set", "xi=0.12", "--transient-periods", "300", "--lyapunov-periods", "150")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["label"] == "period-1" and result["period"] == 1 and result["lyapunov"] < 0
    assert {"zero_one_k", "distinct_points", "attractor_size"} <= set(result)


def test_cli_figure_and_errors(tmp_path):
    png = tmp_path / "f.png"
    r = run_cli("figure", "--set", "xi=0.1", "--transient-periods", "100", "--periods", "50", "--out", str(png))
    assert r.returncode == 0, r.stderr and png.stat().st_size > 10_000
    bad = run_cli("bifurcate", "--param", "planets", "--start", "1", "--stop", "2", "--num", "2")
    assert bad.returncode == 2 and "planets" in bad.stderr and "Traceback" not in bad.stderr
    bad = run_cli("bifurcate", "--param", "xi", "--start", "0.1", "--stop", "0.2", "--num", "2", "--channel", "x_q")
    assert bad.returncode == 2 and "x_q" in bad.stderr


def test_cli_regime_map(tmp_path):
    out, plot = tmp_path / "m.npz", tmp_path / "m.png"
    r = run_cli("regime-map", "--x", "omega_m", "1.0", "1.1", "2", "--y", "xi", "0.05", "0.12", "2",
                "--transient-periods", "150", "--points", "30", "--lyapunov-periods", "80", "--out", str(out),
                "--plot", str(plot))
    assert r.returncode == 0, r.stderr
    data = np.load(out)
    assert data["motion_code"].shape == (2, 2) and data["lyapunov"].shape == (2, 2)
    assert plot.exists()
