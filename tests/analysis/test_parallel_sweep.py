"""A parallel sweep is the serial continuation: local processes and a Dask cluster on loopback give its numbers.

The range is the issue's: xi 0.05 to 0.12 in 8 values has coexisting attractors, and a sweep split into two
segments puts values 5 to 7 on the period-1 branch where the continuation is quasi-periodic.
"""

from __future__ import annotations

import json
import pickle
import socket
import time

import numpy as np
import pytest

from gear_dynamics_ros.analysis.bifurcation import SweepSettings, orbit_diagram, run_segment, values_between
from gear_dynamics_ros.analysis.sections import lyapunov, record_reference, twin_exponent
from gear_dynamics_ros.cli import main
from gear_dynamics_ros.model.parameters import load_parameters
from gear_dynamics_ros.solver.stepper import MeshStepper
from tests.support import PAPER

from .test_bifurcation import run_cli

ISSUE = SweepSettings("xi", transient_periods=200, points=50, lyapunov_periods=100)
VALUES = values_between(0.05, 0.12, 8)
#: a shorter CLI run over the same range (split in two, its third value already lands on period-1)
CLI_ARGS = ("--transient-periods", "200", "--points", "50", "--lyapunov-periods", "50")
POINT_TOL = 1e-6


def params(*sets):
    return load_parameters([PAPER], list(sets))


def labels(points):
    return [p.motion.label for p in points]


def assert_same_sweep(expected, got):
    assert [p.value for p in got] == [p.value for p in expected]
    assert labels(got) == labels(expected)
    for a, b in zip(expected, got):
        assert np.max(np.abs(a.poincare - b.poincare)) <= POINT_TOL, a.value
        assert a.motion.lyapunov == b.motion.lyapunov or (np.isnan(a.motion.lyapunov) and np.isnan(b.motion.lyapunov))


@pytest.fixture(scope="module")
def serial():
    return orbit_diagram(params(), ISSUE, VALUES)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")  # in requirements.txt; never absent in CI
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


def test_the_lyapunov_job_carries_everything_it_needs():
    """The twin run from a pickled reference (as a worker gets it) is the in-process estimate, bit for bit."""
    a, b = MeshStepper(params("xi=0.06")), MeshStepper(params("xi=0.06"))
    a.advance_periods(100)
    b.advance_periods(100)
    lam, sections = lyapunov(a, 40)
    ref = pickle.loads(pickle.dumps(record_reference(b, 40)))
    assert twin_exponent(ref) == lam
    assert np.array_equal(ref.sections, sections)
    assert all(np.array_equal(v, b.get_state()[k]) for k, v in a.get_state().items()), "the same reference state"


@pytest.mark.slow
def test_two_local_workers_give_the_serial_sweep(serial):
    points, state = serial
    par, par_state = orbit_diagram(params(), ISSUE, VALUES, workers=2)
    assert_same_sweep(points, par)
    assert all(np.array_equal(v, par_state[k]) for k, v in state.items()), "the same final state to continue from"


@pytest.mark.slow
def test_a_dask_cluster_on_loopback_gives_the_serial_sweep(serial, cluster):
    par, _ = orbit_diagram(params(), ISSUE, VALUES, scheduler=cluster.scheduler_address)
    assert_same_sweep(serial[0], par)


@pytest.mark.slow
def test_segments_are_independent_continuations_and_leave_the_branch(serial):
    p = params()
    seg, state = orbit_diagram(p, ISSUE, VALUES, workers=2, segments=True)
    assert state is None
    first, _ = run_segment(p, ISSUE, VALUES[:4])
    second, _ = run_segment(p, ISSUE, VALUES[4:])
    for a, b in zip(seg, first + second):
        assert np.array_equal(a.poincare, b.poincare)
    # the reason they are opt-in: on this range the second segment starts on another attractor
    assert labels(seg) != labels(serial[0])


def _bifurcate(tmp_path, name, *extra):
    out = tmp_path / f"{name}.npz"
    r = run_cli("bifurcate", "--param", "xi", "--start", "0.05", "--stop", "0.12", "--num", "4", *CLI_ARGS,
                "--direction", "both", "--out", str(out), *extra)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), np.load(out)


@pytest.mark.slow
def test_cli_workers_and_scheduler_give_the_serial_diagram(tmp_path, cluster):
    """Both directions (down continues from where up ended), serially, on 2 processes and on 2 Dask workers."""
    one, ref = _bifurcate(tmp_path, "one")
    assert one["workers"] == 1
    wrong = {}
    for name, extra in (("two", ("--workers", "2")), ("dask", ("--scheduler", cluster.scheduler_address))):
        summary, data = _bifurcate(tmp_path, name, *extra)
        checks = {
            "workers": summary["workers"] == 2,  # the processes or cluster workers the run had
            "branch": list(data["branch"]) == list(ref["branch"]),
            "motion": list(data["motion"]) == list(ref["motion"]),
            "poincare": bool(np.max(np.abs(data["poincare"] - ref["poincare"])) <= POINT_TOL),
        }
        wrong[name] = [k for k, ok in checks.items() if not ok]
    assert wrong == {"two": [], "dask": []}


@pytest.mark.slow
def test_cli_regime_map_rows_side_by_side_are_the_serial_map(tmp_path):
    maps = []
    for workers in ("1", "2"):
        out = tmp_path / f"m{workers}.npz"
        r = run_cli("regime-map", "--x", "xi", "0.05", "0.12", "4", "--y", "omega_m", "1.06", "1.08", "2", *CLI_ARGS,
                    "--workers", workers, "--out", str(out))
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["workers"] == int(workers)
        data = np.load(out)
        maps.append((list(data["motion_labels"][data["motion_code"]].ravel()), data["lyapunov"]))
    assert maps[1][0] == maps[0][0]
    assert np.array_equal(maps[1][1], maps[0][1])


def _cli_in_process(capsys, *args):
    rc = main(["bifurcate", "--param", "xi", "--start", "0.1", "--stop", "0.12", "--num", "2",
               "--transient-periods", "10", "--points", "5", "--lyapunov-periods", "0", *args])
    return rc, capsys.readouterr()


@pytest.mark.parametrize("address", ["foo:bar", "tcp://127.0.0.1:notaport", "tcp://127.0.0.1", "tcp://:8786",
                                     "tcp://127.0.0.1:99999", "inproc://x", ""])
def test_a_malformed_scheduler_address_is_one_line(tmp_path, capsys, address):
    out = tmp_path / "b.npz"
    rc, cap = _cli_in_process(capsys, "--scheduler", address, "--out", str(out))
    assert rc == 2
    assert cap.err.count("\n") == 1 and f"--scheduler {address!r}" in cap.err and "tcp://HOST:PORT" in cap.err
    assert cap.out == "" and not out.exists(), "refused before the sweep"


def test_workers_and_scheduler_together_are_refused(capsys):
    rc, cap = _cli_in_process(capsys, "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786")
    assert rc == 2 and cap.err.count("\n") == 1 and "--workers 2 with --scheduler" in cap.err


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line(tmp_path):
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = time.perf_counter()
    r = run_cli("bifurcate", "--param", "xi", "--start", "0.1", "--stop", "0.12", "--num", "2",
                "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "b.npz"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "cannot connect" in r.stderr, r.stderr
    assert time.perf_counter() - start < 60
    assert not (tmp_path / "b.npz").exists()
