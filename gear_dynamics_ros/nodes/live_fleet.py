"""``gear-dynamics live --fleet FILE``: fleet_node and recorder_node for a bounded run, then a summary per gearbox.

fleet_node runs the fleet file (its gearboxes' base: ``--config``'s sim_node block, else the paper
preset), recorder_node records every gearbox (its ``namespaces``); after ``--seconds``
(counted from when the stream reaches the recording) both get SIGINT and the new MCAP files are
read back: per gearbox its labels (the last ground truth), the accelerometer samples recorded,
their simulated span and gaps, and the stage-1 accelerometer's RMS, kurtosis and crest factor;
for the fleet, its last "fleet_node: fleet" status (real-time factor, headroom, skips).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..model.parameters import ParameterError
from .live import (
    START_UP_LIMIT_S,
    STREAMING_BYTES,
    _params_path,
    _prepare,
    _shown,
    _start,
    _stop,
    exit_codes_and_recordings,
)

#: the fleet status keys the summary keeps
FLEET_KEYS = ("gearboxes", "threads", "real_time_factor", "compute_share", "headroom", "process_cpu_share",
              "skips", "dropped_samples_per_gearbox", "late_batches")


class _Gearbox:
    """Running sums of one gearbox's recorded accelerometer (stage 1) and its last labels."""

    def __init__(self) -> None:
        self.samples = 0
        self.gaps = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.rate: float | None = None
        self.sums = np.zeros(2)  # sum of a^2, of a^4
        self.peak = 0.0
        self.truth: dict[str, Any] | None = None

    def add(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        t, a = rows[:, 0], rows[:, 1]
        if self.t_last is not None and self.rate and abs(t[0] - self.t_last - 1.0 / self.rate) > 0.5 / self.rate:
            self.gaps += 1
        self.t_first = float(t[0]) if self.t_first is None else self.t_first
        self.t_last = float(t[-1])
        self.samples += len(t)
        self.sums += [(a * a).sum(), (a ** 4).sum()]
        self.peak = max(self.peak, float(np.abs(a).max()))

    def summary(self) -> dict[str, Any]:
        n = self.samples
        out: dict[str, Any] = {"samples": n, "sample_gaps": self.gaps,
                               "simulated_span_s": None if self.t_first is None else
                               round(self.t_last - self.t_first + (1.0 / self.rate if self.rate else 0.0), 6)}
        if n:
            ms = self.sums[0] / n
            rms = float(np.sqrt(ms))
            # about zero (the housing's response has no mean), so the moments are taken about zero
            out.update(rms_m_s2=rms, crest_factor=self.peak / rms if rms else None,
                       kurtosis=float(self.sums[1] / n / ms ** 2) if ms else None)
        truth = self.truth or {}
        out["labels"] = {k: truth.get(k) for k in ("healthy", "fault_gear", "fault_stage", "fault_planet",
                                                    "fault_tooth", "fault_severity", "wear_level",
                                                    "input_speed_rad_s", "degradation")}
        return out


def summarise_fleet_recording(paths: list[Path]) -> dict[str, Any]:
    """Per gearbox (namespace): labels, recorded accelerometer span, gaps and indicators; the fleet's status."""
    from ..recording.reader import read_messages
    from . import messages

    boxes: dict[str, _Gearbox] = {}
    fleet: dict[str, str] = {}
    for path in paths:
        for topic, _type, _log, _pub, msg in read_messages(path, latched_copies=False):
            ns, _, name = topic[1:].partition("/")
            if name == "accelerometer":
                boxes.setdefault(ns, _Gearbox()).add(np.asarray(messages.decode_rows(msg)))
            elif name == "mesh_displacement/description":
                boxes.setdefault(ns, _Gearbox()).rate = float(messages.decode_description(msg)["sample_rate_hz"])
            elif name == "ground_truth":
                boxes.setdefault(ns, _Gearbox()).truth = json.loads(msg.data)
            elif topic == "/diagnostics":
                for status in msg.status:
                    if status.name == "fleet_node: fleet":
                        values = {kv.key: kv.value for kv in status.values}
                        fleet = {k: values.get(k) for k in FLEET_KEYS}
    return {"files": [str(p) for p in paths], "fleet": fleet,
            "gearboxes": {ns: box.summary() for ns, box in sorted(boxes.items()) if ns.startswith("gearbox_")}}


def format_fleet_summary(summary: dict[str, Any]) -> list[str]:
    f = summary["fleet"]
    fleet = (f"  fleet       {_shown(f.get('gearboxes'))} gearboxes, real-time factor "
             f"{_shown(f.get('real_time_factor'))}, headroom {_shown(f.get('headroom'))}, skips {_shown(f.get('skips'))}")
    lines = [f"  recording   {', '.join(summary['files'])}", fleet,
             "  gearbox      labels                              samples  span s  gaps  rms m/s^2  kurtosis  crest"]
    for ns, g in summary["gearboxes"].items():
        lab = g["labels"]
        label = ("healthy" if lab.get("healthy") else
                 f"{lab.get('fault_gear')} fault {lab.get('fault_severity', 0.0):.3g}"
                 + (" (degrading)" if lab.get("degradation") else "")
                 + (f", wear {lab['wear_level']:g}" if lab.get("wear_level") else ""))
        lines.append(f"  {ns:<12} {label:<35} {g['samples']:>7}  {_shown(g['simulated_span_s'], '.3f'):>6}  "
                     f"{g['sample_gaps']:>4}  {_shown(g.get('rms_m_s2'), '.4g'):>9}  "
                     f"{_shown(g.get('kurtosis'), '.3f'):>8}  {_shown(g.get('crest_factor'), '.2f'):>5}")
    lines.append("  exit codes  " + ", ".join(f"{k} {v}" for k, v in summary["exit_codes"].items()))
    return lines


def run_live_fleet(fleet_file: str, params_file: str | None, seconds: float, record_dir: str,
                   as_json: bool = False) -> int:
    if not Path(fleet_file).is_file():
        raise ParameterError(f"--fleet {fleet_file!r}: no such file")
    params = _params_path(params_file, seconds)
    from ..fleet import read_fleet_file

    fleet = read_fleet_file(fleet_file, {})  # refused here, in one line, before any node starts
    record, env = _prepare(record_dir)
    # the recorder subscribes to every gearbox from its start (a pattern would find them as discovery does)
    names = ",".join(g.name for g in fleet.gearboxes)
    before = set(record.glob("*.mcap"))
    logs = record / "ros_log"
    logs.mkdir(exist_ok=True)
    print(f"gear-dynamics live: fleet_node ({fleet_file}) + recorder_node for {seconds:g} s on ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']}, base {params}, recording to {record}", flush=True)
    procs = {"recorder_node": _start("recorder_node", params, ["-p", f"record_dir:={record}", "-p", "record:=true",
                                                               "-p", f"namespaces:=[{names}]"], env,
                                     logs / "recorder_node.log")}
    procs["fleet_node"] = _start("fleet_node", params, ["-p", f"fleet_file:={Path(fleet_file).resolve()}"], env,
                                 logs / "fleet_node.log")
    try:
        deadline = time.monotonic() + START_UP_LIMIT_S
        while not any(f.stat().st_size > STREAMING_BYTES for f in set(record.glob("*.mcap")) - before):
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f"{', '.join(dead)} exited early; see {logs}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"no stream reached the recording within {START_UP_LIMIT_S:g} s; see {logs}")
            time.sleep(0.1)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if any(p.poll() is not None for p in procs.values()):
                raise RuntimeError(f"a node exited during the run; see {logs}")
            time.sleep(0.1)
    finally:
        _stop(procs)
    codes, new = exit_codes_and_recordings(procs, record, before, logs)
    if not new:
        return 1
    summary = {"exit_codes": codes, **summarise_fleet_recording(new)}
    print(json.dumps(summary, indent=2) if as_json else "\n".join(format_fleet_summary(summary)))
    return 0 if all(c == 0 for c in codes.values()) else 1
