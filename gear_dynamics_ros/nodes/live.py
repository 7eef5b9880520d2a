"""``gear-dynamics live``: sim_node, analysis_node and recorder_node for a bounded run, recorded to MCAP, then
summarised; with ``--view``, view_node too (a live view in Foxglove, docs/live-view.md).

The main job of the README. The nodes run as separate processes on one
ROS_DOMAIN_ID (the caller's, or a random one with localhost-only discovery so a
demonstration never talks to other machines); after the run each gets SIGINT
(the source first, the recorder last), which finalises the recording, and the
newest MCAP file is read back and summarised.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..model.parameters import ParameterError, default_preset_path

#: the longest start-up accepted (s), and the file size (bytes) taken as "the stream is being recorded": the
#: recorder writes its first chunk (1 MB) after about 40 ms of stream
START_UP_LIMIT_S = 60.0
STREAMING_BYTES = 1_000_000
#: the Fast DDS profile with faster discovery announcements, used unless the user names one
DISCOVERY_PROFILE = "fastdds_fast_discovery.xml"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def discovery_profile() -> Path:
    """The shipped Fast DDS profile with faster discovery announcements (config/, installed with the presets)."""
    return default_preset_path("paper").parent / DISCOVERY_PROFILE


def _start(module: str, params_file: Path, extra: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", f"gear_dynamics_ros.nodes.{module}", "--ros-args", "--params-file",
           str(params_file), *extra]
    out = open(log, "wb")  # noqa: SIM115 - closed when the process is reaped
    return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)


def summarise_recording(path: Path) -> dict:
    """Message counts, the sample stream's span and gaps, and the last motion verdict of a recording."""
    from ..recording.reader import read_messages
    from . import messages

    counts: dict[str, int] = {}
    t_first = t_last = None
    samples = 0
    gaps = 0
    rate = None
    motion = None
    peaks = None
    for topic, _type, _log, _pub, msg in read_messages(path):
        counts[topic] = counts.get(topic, 0) + 1
        if topic.endswith("mesh_displacement/description") and rate is None:
            rate = messages.decode_description(msg)["sample_rate_hz"]
        elif topic.endswith("/mesh_displacement"):
            t, _, _ = messages.decode_batch(msg)
            if len(t):
                if t_last is not None and rate and abs(t[0] - t_last - 1.0 / rate) > 0.5 / rate:
                    gaps += 1
                t_first = t[0] if t_first is None else t_first
                t_last = t[-1]
                samples += len(t)
        elif topic.endswith("/motion"):
            motion = json.loads(msg.data)
        elif topic.endswith("/spectrum"):
            peaks = msg
    summary = {
        "file": str(path),
        "size_mb": round(path.stat().st_size / 1e6, 3),
        "messages": counts,
        "samples": samples,
        "simulated_span_s": None if t_first is None else round(t_last - t_first + (1.0 / rate if rate else 0), 6),
        "sample_gaps": gaps,
        "motion": motion,
    }
    if peaks is not None:
        rows, cols = peaks.layout.dim[0].size, peaks.layout.dim[1].size
        table = np.frombuffer(peaks.data, dtype=np.float64).reshape(rows, cols)
        summary["spectrum_peak_hz"] = float(table[np.argmax(table[:, 1]), 0])
    return summary


def _shown(value: Any, spec: str = "") -> str:
    """A summary value; n/a where there is none (a short run's verdict may lack the 0-1 test)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return format(value, spec)


def format_summary(summary: dict) -> list[str]:
    """The text lines of live's summary (the --json form is the dict itself)."""
    lines = []
    for rec in summary["recordings"]:
        lines.append(f"  recording   {rec['file']} ({rec['size_mb']:.1f} MB)")
        lines.append("  messages    " + ", ".join(f"{k.lstrip('/')} {v}" for k, v in sorted(rec["messages"].items())))
        lines.append(f"  stream      {rec['samples']} samples = {_shown(rec['simulated_span_s'])} s simulated, "
                     f"{rec['sample_gaps']} gaps")
        m = rec.get("motion") or {}
        if m.get("label") == "settling":
            lines.append(f"  motion      {_shown(m.get('label'))}: {_shown(m.get('window'))} of the "
                         f"{_shown(m.get('window_needed'))} Poincare events of {_shown(m.get('channel'))} that a "
                         "verdict needs (a longer --seconds gives one)")
        elif m:
            lines.append(f"  motion      {_shown(m.get('label'))} (last {_shown(m.get('window'))} Poincare events of "
                         f"{_shown(m.get('channel'))}, 0-1 K {_shown(m.get('zero_one_k'), '.2f')}, "
                         f"{_shown(m.get('distinct_points'))} distinct points)")
        if "spectrum_peak_hz" in rec:
            lines.append(f"  spectrum    dominant line {rec['spectrum_peak_hz']:.1f} Hz")
    lines.append("  exit codes  " + ", ".join(f"{k} {v}" for k, v in summary["exit_codes"].items()))
    return lines


def _ros_literal(value: Any) -> str:
    """A value as a ``-p name:=value`` literal that ROS reads back in the same type."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # always with a point or exponent: a double, never an integer
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_ros_literal(v) for v in value) + "]"
    return str(value)


def sim_node_overrides(params_file: Path, sets: list[str]) -> list[str]:
    """``--set KEY=VALUE`` as sim_node ``-p`` arguments, each checked before any node starts.

    Model keys are checked as ``simulate`` checks them (against the parameter file, so list lengths are
    known), sim_node's own keys as sim_node checks them. Each is written in the type sim_node declares:
    rclpy would refuse ``input_speed:=3000`` as an INTEGER for a DOUBLE parameter, and would take an
    unknown key without complaint.
    """
    from ..model.node_parameters import NODE_PARAMETERS
    from ..model.parameters import DERIVED_INPUTS, SPECS_BY_NAME, load_parameters, parse_assignment, refusal
    from .parameter_gate import ros_value

    model: list[tuple[str, str, Any]] = []
    args: list[str] = []
    for text in sets:
        key, value = parse_assignment(text, NODE_PARAMETERS)
        if key in NODE_PARAMETERS:
            reason = refusal(NODE_PARAMETERS[key], value)
            if reason:
                raise ParameterError(f"--set {text!r}: {reason}")
            args += ["-p", f"{key}:={_ros_literal(value if isinstance(value, bool) else float(value))}"]
        else:
            model.append((key, text, value))
    checked = load_parameters([params_file], [text for _, text, _ in model]).as_dict()
    for key, _, value in model:
        # input_speed: checked by load_parameters, which derived omega_m from it
        value = float(value) if key in DERIVED_INPUTS else ros_value(SPECS_BY_NAME[key], checked[key])
        args += ["-p", f"{key}:={_ros_literal(value)}"]
    return args


def _view_url(procs: dict[str, subprocess.Popen], logs: Path) -> str | None:
    """view_node's URL once it streams (its log says so), else None; "" without a view."""
    if "view_node" not in procs:
        return ""
    from .view_node import streaming_url

    return streaming_url((logs / "view_node.log").read_bytes())


def _wait_then_run(procs: dict[str, subprocess.Popen], record: Path, before: set[Path], logs: Path,
                   seconds: float) -> None:
    """Wait until the stream reaches the recording, analysis_node (and view_node), then run for seconds;
    RuntimeError if a node exits or the stream is not everywhere within START_UP_LIMIT_S."""
    # the run's seconds count from when the stream reaches the file and analysis_node has it too (start-up,
    # the 800-period transient and discovery take a few seconds, more on a loaded machine; discovery may
    # reach the two subscribers seconds apart, and a late analysis_node would miss its spectrum window)
    from .analysis_node import STREAM_RECEIVED

    started = None
    recorded = False
    waiting: list[str] = []
    deadline = time.monotonic() + START_UP_LIMIT_S
    while time.monotonic() < deadline:
        dead = [n for n, p in procs.items() if p.poll() is not None]
        if dead:
            raise RuntimeError(f"{', '.join(dead)} exited early; see {logs}")
        if started is None:
            new = set(record.glob("*.mcap")) - before
            recorded = recorded or any(f.stat().st_size > STREAMING_BYTES for f in new)
            view = _view_url(procs, logs)
            waiting = [name for name, ready in (
                ("the recording", recorded),
                ("analysis_node", STREAM_RECEIVED.encode() in (logs / "analysis_node.log").read_bytes()),
                ("view_node", view is not None)) if not ready]
            if not waiting:
                started = time.monotonic()
                deadline = started + seconds
                if view:
                    print(f"view: {view}", flush=True)
        time.sleep(0.1)
    if started is None:
        silent = [n for n in procs if not (logs / f"{n}.log").stat().st_size]
        hint = f" ({', '.join(silent)} logged nothing: still starting)" if silent else ""
        raise RuntimeError(f"no stream reached {' or '.join(waiting)} within {START_UP_LIMIT_S:g} s{hint}; see {logs}")


def _stop(procs: dict[str, subprocess.Popen]) -> None:
    """SIGINT to each node, the source first, the recorder last (a node that does not exit in 30 s is killed)."""
    for name in ("sim_node", "fleet_node", "analysis_node", "view_node", "recorder_node"):
        p = procs.get(name)
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def exit_codes_and_recordings(procs: dict[str, subprocess.Popen], record: Path, before: set[Path], logs: Path
                              ) -> tuple[dict[str, int], list[Path]]:
    """After the nodes stopped: their exit codes, and the MCAP files the run wrote (oldest first; none is said on
    stderr)."""
    codes = {n: p.returncode for n, p in procs.items()}
    new = sorted(set(record.glob("*.mcap")) - before, key=lambda p: p.stat().st_mtime)
    if not new:
        print(f"gear-dynamics live: no recording was written (exit codes {codes}); logs in {logs}", file=sys.stderr)
    return codes, new


def _params_path(params_file: str | None, seconds: float) -> Path:
    """The parameter file (checked), after checking seconds."""
    if not seconds > 0:
        raise ParameterError(f"--seconds = {seconds!r}: allowed: > 0")
    params = Path(params_file) if params_file else default_preset_path("paper")
    if not params.is_file():
        raise ParameterError(f"--config {str(params)!r}: no such file")
    return params


def _prepare(record_dir: str) -> tuple[Path, dict[str, str]]:
    """The recording directory (made, checked writable) and the nodes' environment; called once every argument
    has been checked (a refused run writes nothing)."""
    record = Path(record_dir).resolve()
    if record.exists() and not record.is_dir():
        raise ParameterError(f"--record-dir {str(record)!r}: is a file, not a directory")
    try:
        record.mkdir(parents=True, exist_ok=True)
        probe = record / f".gear_dynamics_write_check_{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise ParameterError(f"--record-dir {str(record)!r}: cannot write there: {err.strerror or err}") from None
    env = dict(os.environ)
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.randint(1, 200))
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_LOG_DIR", str(record / "ros_log"))
    # first discovery between processes otherwise takes about 2.8 s about half the time (shared/ROS.md)
    profile = discovery_profile()
    if profile.is_file() and not any(env.get(v) for v in PROFILE_VARIABLES):
        env.update(dict.fromkeys(PROFILE_VARIABLES, str(profile)))
    return record, env


def run_live(params_file: str | None, seconds: float, record_dir: str, sets: list[str], as_json: bool = False,
             view_port: int | None = None) -> int:
    """The run; view_port: also view_node, serving on 127.0.0.1:view_port (0: any free port), None: no view."""
    if view_port is not None and not 0 <= view_port <= 65535:
        raise ParameterError(f"--view-port = {view_port!r}: allowed: 0 to 65535 (0: any free port)")
    params = _params_path(params_file, seconds)
    extra = sim_node_overrides(params, sets)
    record, env = _prepare(record_dir)
    before = set(record.glob("*.mcap"))
    logs = record / "ros_log"
    logs.mkdir(exist_ok=True)
    print(f"gear-dynamics live: sim_node + analysis_node + recorder_node{' + view_node' * (view_port is not None)} "
          f"for {seconds:g} s on ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']}, parameters {params}, recording to {record}", flush=True)
    recorder = _start("recorder_node", params, ["-p", f"record_dir:={record}", "-p", "record:=true"], env,
                      logs / "recorder_node.log")
    analysis = _start("analysis_node", params, ["-p", "record:=false"], env, logs / "analysis_node.log")
    sim = _start("sim_node", params, extra, env, logs / "sim_node.log")
    procs = {"sim_node": sim, "analysis_node": analysis, "recorder_node": recorder}
    if view_port is not None:
        procs["view_node"] = _start("view_node", params, ["-p", f"port:={view_port}"], env, logs / "view_node.log")
    try:
        _wait_then_run(procs, record, before, logs, seconds)
    finally:
        _stop(procs)
    codes, new = exit_codes_and_recordings(procs, record, before, logs)
    if not new:
        return 1
    summary = {"exit_codes": codes, "recordings": [summarise_recording(p) for p in new]}
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        print("\n".join(format_summary(summary)))
    return 0 if all(c == 0 for c in codes.values()) else 1
