"""Every node stops within a few seconds of SIGINT or SIGTERM, whatever state it is in.

Two nodes stuck on purpose in the middle of their shutdown (in native code that keeps the
interpreter lock, in a callback that never returns) must still end within the step limits of
nodes/spin.py, the recorder with its file finalised; and the package's three nodes, started
and stopped many times on a loaded machine, each stop within STOP_BOUND_S.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gear_dynamics_ros.nodes.spin import BACKSTOP_S, STEP_LIMIT_S, STUCK_STATUS
from tests.support import ROOT

pytestmark = pytest.mark.ros

#: what a loaded machine adds to a limit: scheduling, the faulthandler dump, the exit itself (s)
SLACK_S = 4.0

#: a node whose destroy_node never returns and keeps the interpreter lock (as the stuck destroy_node of the
#: issue did: it ignored further signals), so the watchdog's Python thread cannot run
STUCK_IN_DESTROY = r"""
import ctypes, sys
from rclpy.node import Node
from gear_dynamics_ros.nodes.spin import run_until_signal

class StuckInDestroy(Node):
    def __init__(self, command_line=None):
        super().__init__("stuck_in_destroy")
        self.create_timer(0.05, self._tick)
        self._said = False

    def _tick(self):
        if not self._said:
            self._said = True
            print("spinning", flush=True)

    def destroy_node(self):
        ctypes.PyDLL(None).sleep(600)  # PyDLL: the call keeps the interpreter lock

sys.exit(run_until_signal(StuckInDestroy, "stuck_in_destroy", sys.argv))
"""

#: recorder_node, recording, that records a speed message and then hangs in a callback for good
STUCK_RECORDER = r"""
import sys, time
from std_msgs.msg import Float64
from gear_dynamics_ros.nodes.recorder_node import DRAIN_ON_STOP_S, NODE_NAME, RecorderNode
from gear_dynamics_ros.nodes.spin import run_until_signal

class StuckRecorder(RecorderNode):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._speed_pub = self.create_publisher(Float64, "speed", 10)
        self._ticks = 0
        self.create_timer(0.1, self._tick)

    def _tick(self):
        self._ticks += 1
        if self._ticks <= 3:
            self._speed_pub.publish(Float64(data=321.0))  # received by this node's own subscription
        elif self._ticks > 5 and self._recorder is not None and self._recorder.messages_written:
            print("stuck", flush=True)
            time.sleep(600)  # a callback that never returns

sys.exit(run_until_signal(StuckRecorder, NODE_NAME, sys.argv, drain_s=DRAIN_ON_STOP_S))
"""


def _start(script: str, env: dict[str, str], args: list[str], logs: Path, name: str) -> subprocess.Popen:
    with open(logs / f"{name}.stdout", "wb") as out, open(logs / f"{name}.stderr", "wb") as err:
        return subprocess.Popen([sys.executable, "-c", script, *args], cwd=ROOT, env=env, stdout=out, stderr=err)


def _wait_for_output(proc: subprocess.Popen, path: Path, text: str, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text.encode() not in path.read_bytes():
        if proc.poll() is not None:
            raise AssertionError(f"exited ({proc.returncode}) before printing {text!r}")
        if time.monotonic() > deadline:
            raise AssertionError(f"no {text!r} within {timeout_s:g} s")
        time.sleep(0.05)


def _stop_and_time(proc: subprocess.Popen, sig: int, limit_s: float) -> float:
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        proc.wait(timeout=limit_s + 30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"still running {limit_s + 30:g} s after {signal.Signals(sig).name}") from None
    return time.monotonic() - t0


def test_a_node_stuck_in_native_code_at_destroy_exits(ros_env):
    logs = ros_env["logs"]
    proc = _start(STUCK_IN_DESTROY, ros_env["env"], [], logs, "stuck_in_destroy")
    try:
        _wait_for_output(proc, logs / "stuck_in_destroy.stdout", "spinning")
        elapsed = _stop_and_time(proc, signal.SIGTERM, STEP_LIMIT_S + BACKSTOP_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = (logs / "stuck_in_destroy.stderr").read_text(errors="replace")
    # the Python watchdog is held up with the main thread; faulthandler's thread ends the process
    assert proc.returncode == 1, err[-3000:]
    assert "Timeout" in err and "destroy_node" in err, err[-3000:]
    assert elapsed < STEP_LIMIT_S + BACKSTOP_S + SLACK_S, (elapsed, err[-3000:])


def test_a_recorder_stuck_in_a_callback_exits_with_its_file_finalised(ros_env, tmp_path):
    from gear_dynamics_ros.nodes.recorder_node import DRAIN_ON_STOP_S
    from gear_dynamics_ros.recording.reader import is_finalised, read_messages

    logs, out = ros_env["logs"], tmp_path / "rec"
    out.mkdir()
    args = ["--ros-args", "--params-file", "config/paper.yaml", "-p", f"record_dir:={out}", "-p", "record:=true"]
    proc = _start(STUCK_RECORDER, ros_env["env"], args, logs, "stuck_recorder")
    try:
        _wait_for_output(proc, logs / "stuck_recorder.stdout", "stuck")
        elapsed = _stop_and_time(proc, signal.SIGINT, DRAIN_ON_STOP_S + STEP_LIMIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = (logs / "stuck_recorder.stderr").read_text(errors="replace")
    assert proc.returncode == STUCK_STATUS, err[-3000:]
    stuck = [line for line in err.splitlines() if "shutdown stuck" in line]
    assert len(stuck) == 1 and "leaving the spin loop after SIGINT" in stuck[0], err[-3000:]
    assert elapsed < DRAIN_ON_STOP_S + STEP_LIMIT_S + SLACK_S, (elapsed, err[-3000:])
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 1 and is_finalised(files[0]), (files, err[-3000:])
    speeds = [m for topic, _t, _l, _p, m in read_messages(files[0]) if topic == "/speed"]
    assert speeds and speeds[0].data == 321.0


# ---------------------------------------------------------------------- many start/stop cycles under load

#: every node, whatever it was doing, has exited this long after its signal (s): the longest step of
#: nodes/spin.py with its backstop, and the few fast steps around it, on a loaded machine
STOP_BOUND_S = 0.5 + STEP_LIMIT_S + BACKSTOP_S + SLACK_S
#: cycles of analysis_node and recorder_node, in groups of six; sim_node, whose start-up costs about 4 s of
#: CPU (five times theirs), is stopped with them in the first (during its start-up) and the last of each group
#: (streaming for a while), and streams across the others
CYCLES = 24
SIM_STOPS = (0, 5)
#: what each node logs once it is constructed and spinning
STARTED = {"recorder_node": b"topics; recording", "analysis_node": b"analysing", "sim_node": b"simulating at"}
#: what analysis_node logs once sim_node's stream reaches it
STREAMING = b"stream received"


@pytest.mark.parametrize(("form", "name", "sig"), [("python -m", "sim_node", signal.SIGINT),
                                                  ("console script", "sim_node", signal.SIGINT),
                                                  ("python -m", "recorder_node", signal.SIGTERM)])
def test_a_signal_during_the_imports_ends_the_node_with_one_line_and_status_0(ros_env, tmp_path, form, name, sig):
    # numpy's C import of datetime turned a KeyboardInterrupt there into an ImportError and a long traceback
    # (exit 1); the signal is sent just after numpy's import finished, while the node's other imports go on
    command = ([sys.executable, "-m", f"gear_dynamics_ros.nodes.{name}"] if form == "python -m"
               else [str(Path(sys.executable).parent / name)])
    env = dict(ros_env["env"], PYTHONPROFILEIMPORTTIME="1")  # each finished import: a line on stderr
    proc = subprocess.Popen([*command, "--ros-args", "--params-file", "config/paper.yaml", "-p",
                             f"record_dir:={tmp_path}"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    seen = []
    give_up = threading.Timer(90.0, proc.kill)  # a start-up that never imports numpy ends the loop below
    give_up.start()
    try:
        for line in proc.stderr:
            seen.append(line)
            if line.split(b"|")[-1].strip() == b"numpy":
                proc.send_signal(sig)
                break
        else:
            raise AssertionError(f"no import of numpy seen:\n{b''.join(seen[-20:]).decode(errors='replace')}")
        rest = proc.communicate(timeout=60)[1]
    finally:
        give_up.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    said = [line for line in rest.decode(errors="replace").splitlines() if not line.startswith("import time:")]
    assert proc.returncode == 0, "\n".join(said[-40:])
    assert said == [f"[INFO] [{name}]: stopped by {signal.Signals(sig).name} during start-up"], said[-40:]


def _burn() -> subprocess.Popen:
    """Load for the other core: a busy loop in a process of its own."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _start_node(name: str, env: dict[str, str], logs: Path) -> subprocess.Popen:
    extra = ["-p", f"record_dir:={logs}", "-p", "record:=true"] if name == "recorder_node" else []
    with open(logs / f"{name}.log", "wb") as log:
        return subprocess.Popen([sys.executable, "-m", f"gear_dynamics_ros.nodes.{name}", "--ros-args",
                                 "--params-file", "config/paper.yaml", *extra], cwd=ROOT, env=env, stdout=log,
                                stderr=subprocess.STDOUT)


def _wait_logged(logs: dict[str, Path], procs: dict[str, subprocess.Popen], wanted: dict[str, bytes],
                 cycle: int) -> dict[str, float]:
    """Until each node in wanted has logged its text; when each did (monotonic)."""
    deadline = time.monotonic() + 90
    seen: dict[str, float] = {}
    while len(seen) < len(wanted):
        for name, text in wanted.items():
            if name not in seen and text in logs[name].read_bytes():
                seen[name] = time.monotonic()
        assert time.monotonic() < deadline, f"cycle {cycle}: not all of {list(wanted.values())} within 90 s"
        dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
        assert not dead, f"cycle {cycle}: exited early {dead}"
        time.sleep(0.05)
    return seen


@pytest.mark.slow
def test_nodes_stop_within_the_bound_in_many_cycles_under_load(ros_env, tmp_path):
    from gear_dynamics_ros.recording.reader import is_finalised

    rng = random.Random(os.environ.get("GD_STOP_SEED", "shutdown"))
    env = ros_env["env"]
    burner = _burn()
    results = []
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    startup_s = dict.fromkeys(STARTED, 0.0)  # from its start until a node has logged it is up, last seen
    try:
        for cycle in range(CYCLES):
            folder = tmp_path / f"cycle{cycle:02d}"
            folder.mkdir()
            with_sim = cycle % 6 in SIM_STOPS or cycle == CYCLES - 1  # sim_node is stopped in this cycle too
            # in turn: at a random moment of the start-up (at once, the imports, rclpy.init, the node's
            # construction: up to the start-up time last seen); just after every node is up (its first
            # callbacks, discovery); while the stream flows through all three
            stage = ("starting", "started", "streaming")[cycle % 3]
            names = ["recorder_node", "analysis_node"] + ([] if "sim_node" in procs else ["sim_node"])
            delay = {"starting": rng.choice([0.0, rng.uniform(0.0, max(startup_s[n] for n in names))]),
                     "started": rng.uniform(0.0, 0.5), "streaming": rng.uniform(0.0, 1.5)}[stage]
            sig = rng.choice([signal.SIGINT, signal.SIGTERM])
            spawned = time.monotonic()
            for name in names:
                procs[name] = _start_node(name, env, folder)
                logs[name] = folder / f"{name}.log"
            if stage == "started":
                seen = _wait_logged(logs, procs, {n: STARTED[n] for n in names}, cycle)
                startup_s.update({n: t - spawned for n, t in seen.items()})
            elif stage == "streaming":
                _wait_logged(logs, procs, {"analysis_node": STREAMING}, cycle)
            time.sleep(delay)
            stopping = {n: p for n, p in procs.items() if n != "sim_node" or with_sim}
            t0 = time.monotonic()
            for p in stopping.values():
                p.send_signal(sig)
            times = {}
            for name, p in stopping.items():
                try:
                    p.wait(timeout=max(0.1, t0 + STOP_BOUND_S - time.monotonic()))
                    times[name] = time.monotonic() - t0
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
                    times[name] = None
            results.append((cycle, stage, round(delay, 2), sig, times, {n: p.returncode for n, p in stopping.items()},
                            dict(logs), folder))
            for name in stopping:
                del procs[name]
    finally:
        burner.kill()
        burner.wait()
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    print(f"\n{'cycle':>5} {'stage':>9} {'delay':>5} {'signal':>7}  exit s (status) per node stopped")
    slowest = 0.0
    for cycle, stage, delay, sig, times, codes, _, _ in results:
        cells = "  ".join(f"{n} {'HUNG' if t is None else f'{t:.2f}'} ({codes[n]})" for n, t in times.items())
        print(f"{cycle:>5} {stage:>9} {delay:>5} {signal.Signals(sig).name:>7}  {cells}")
        slowest = max([slowest, *(t for t in times.values() if t is not None)])
    print(f"slowest exit {slowest:.2f} s (bound {STOP_BOUND_S:g} s)")
    for cycle, _stage, _delay, sig, times, codes, cycle_logs, folder in results:
        for name, t in times.items():
            log = cycle_logs[name].read_text(errors="replace")
            assert t is not None, f"cycle {cycle}: {name} still running {STOP_BOUND_S:g} s after its signal:\n{log[-3000:]}"
            # 0: a clean stop (also during the node's imports, entry_points.py); killed by the signal, or 1 after
            # a KeyboardInterrupt traceback: the signal came in Python's own start-up, before any of the
            # package's code; the watchdog's status, with its line: a step overran and was cut short (the table
            # shows it)
            early = codes[name] == -sig or (codes[name] == 1 and sig == signal.SIGINT
                                            and log.rstrip().endswith("KeyboardInterrupt"))
            watchdog = (codes[name] == STUCK_STATUS and "shutdown stuck" in log) or \
                (codes[name] == 1 and "Timeout (" in log)
            assert codes[name] == 0 or early or watchdog, f"cycle {cycle}: {name} exited {codes[name]}:\n{log[-3000:]}"
        for f in folder.glob("*.mcap"):
            if codes["recorder_node"] in (0, STUCK_STATUS):  # the recording was closed before either
                assert is_finalised(f), f"cycle {cycle}: {f.name} not finalised"
