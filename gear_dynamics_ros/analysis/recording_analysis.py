"""Offline analysis of a recorded sim_node run (``gear-dynamics analyze``).

Reads ``mesh_displacement``, ``poincare``, ``mesh_displacement/description`` and the
inputs ``speed`` and ``damping`` from MCAP recordings (decoded with
:mod:`gear_dynamics_ros.nodes.messages`), splits the run into segments at every
recorded input message (the first segment runs from the start to the first input; an
input that sim_node refused still starts a segment, and the description says what was
in effect), and for each segment:

- drops the first ``settle_s`` seconds of simulated time (the response to the change);
- classifies the motion with :func:`..motion.classify` from the last ``points`` Poincare
  values of the channel, with scale = the range (ptp) of the channel's samples in the
  segment. No Lyapunov exponent can be computed from a recording (it needs the model
  state), so an aperiodic segment is called chaotic or quasi-periodic by the 0-1 test
  (K > 0.5: chaotic);
- draws the time history, phase trajectory, Poincare map and power spectrum
  (:func:`..plots.four_panel_figure`, tau = t * w_d with w_d from the description).

Batches belong to a segment by their log time (receive time); Poincare events by their
log time and, within it, by lying inside the segment's span of simulated time.
Memory: three float64 per sample of a segment (t, the channel and its derivative).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model.parameters import ParameterError
from .motion import classify

CHAOS_DECIDED_BY = "0-1 test (no Lyapunov exponent from a recording)"
SUMMARY_NAME = "analysis.json"
INPUT_TOPICS = ("speed", "damping")
MIN_SAMPLES = 16


@dataclass
class Segment:
    """One stretch of the run between two inputs: the channel's samples and Poincare events."""

    index: int
    start_ns: int  # log time of the input that started it (or of the first message)
    end_ns: int | None  # log time of the next input (None: to the end)
    started_by: dict[str, Any] | None
    t: list[np.ndarray] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    xdot: list[np.ndarray] = field(default_factory=list)
    pt: list[np.ndarray] = field(default_factory=list)
    px: list[np.ndarray] = field(default_factory=list)
    pxdot: list[np.ndarray] = field(default_factory=list)
    first_batch_ns: int | None = None
    last_batch_ns: int | None = None

    def arrays(self) -> tuple[np.ndarray, ...]:
        def cat(parts: list[np.ndarray]) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0)

        return cat(self.t), cat(self.x), cat(self.xdot), cat(self.pt), cat(self.px), cat(self.pxdot)


def _topic(namespace: str, name: str) -> str:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def classify_segment(t: np.ndarray, x: np.ndarray, px: np.ndarray, points: int) -> dict[str, Any]:
    """Motion class of one segment from its samples (t, x) and Poincare values px (the channel)."""
    if len(t) < MIN_SAMPLES or len(px) < 2:
        return {"label": "insufficient data", "reason": f"{len(t)} samples and {len(px)} Poincare points "
                f"after settling; need >= {MIN_SAMPLES} and >= 2"}
    pts = px[-points:]
    motion = classify(pts, series_for_01=pts, scale=float(np.ptp(x)))
    out = motion.as_dict()
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


def _latest(descriptions: list[tuple[int, dict]], before_ns: int | None) -> dict | None:
    chosen = None
    for log_ns, doc in descriptions:
        if before_ns is None or log_ns < before_ns:
            chosen = doc
    return chosen if chosen is not None else (descriptions[0][1] if descriptions else None)


def analyse_recording(paths: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str],
                      channel: str = "x_r1p1", namespace: str = "/", settle_s: float = 0.05,
                      points: int = 500, require_samples: bool = True) -> dict[str, Any]:
    """Segment, classify and plot recorded runs (files in order); writes PNGs and analysis.json into out_dir.

    Returns the summary (also written as JSON). RecordingError for a file that cannot be
    used, ParameterError for a bad argument. require_samples False: a recording without
    mesh_displacement (a fleet's default streams) gives a summary without segments.
    """
    from rclpy.serialization import deserialize_message

    from ..nodes import messages
    from ..recording.errors import RecordingError
    from ..recording.reader import McapRecording, ReadReport, message_type
    from .plots import four_panel_figure

    if not math.isfinite(settle_s) or settle_s < 0:
        raise ParameterError(f"--settle {settle_s!r}: allowed: seconds >= 0")
    if points < 2:
        raise ParameterError(f"--points {points!r}: allowed: an integer >= 2")
    samples_topic = _topic(namespace, "mesh_displacement")
    poincare_topic = _topic(namespace, "poincare")
    description_topic = _topic(namespace, "mesh_displacement/description")
    input_topics = [_topic(namespace, name) for name in INPUT_TOPICS]
    recordings = [McapRecording(p) for p in paths]

    # pass 1: descriptions and inputs (small)
    descriptions: list[tuple[int, dict]] = []
    inputs: list[tuple[int, str, float]] = []
    first_ns: int | None = None
    reports: list[ReadReport] = []
    described: set[str] = set()  # the namespaces with a stream description (a fleet's gearboxes)
    for rec in recordings:
        report = ReadReport(str(rec.path))
        reports.append(report)
        classes: dict[int, type] = {}
        for info, raw in rec.iter_raw(None, report):
            first_ns = raw.log_time if first_ns is None else min(first_ns, raw.log_time)
            if info.topic.endswith("/mesh_displacement/description"):
                described.add(info.topic[: -len("/mesh_displacement/description")] or "/")
            if info.topic != description_topic and info.topic not in input_topics:
                continue
            cls = classes.get(info.id) or classes.setdefault(info.id, message_type(info, rec.path))
            try:
                msg = deserialize_message(raw.data, cls)
                if info.topic == description_topic:
                    descriptions.append((raw.log_time, messages.decode_description(msg)))
                else:
                    inputs.append((raw.log_time, info.topic, float(msg.data)))
            except Exception as err:  # noqa: BLE001 - bad CDR or JSON raise several kinds
                raise RecordingError(f"{info.topic} message at log time {raw.log_time} ns: not what sim_node "
                                     f"publishes there ({info.type_name}): {err}", rec.path) from None
    names = ", ".join(str(r.path) for r in recordings)
    if first_ns is None:
        raise RecordingError("no readable messages", names)
    if not descriptions:
        if described:
            raise RecordingError(f"no {description_topic} message; the recording holds the namespaces "
                                 f"{', '.join(sorted(described))}: choose one with --namespace", names)
        raise RecordingError(f"no {description_topic} message (sim_node's latched stream description, needed "
                             "for the channel names and w_d); record that topic too", names)
    desc = descriptions[-1][1]
    columns = desc.get("columns", [])
    channels = messages.mesh_channels(columns)
    if channel not in channels:
        raise ParameterError(f"--channel {channel!r}: not in the recording; allowed: {', '.join(channels)}")
    col = channels.index(channel)
    w_d = float(desc["w_d_rad_s"])
    inputs.sort()
    segments = [Segment(0, first_ns, inputs[0][0] if inputs else None, None)]
    for k, (log_ns, topic, value) in enumerate(inputs):
        end = inputs[k + 1][0] if k + 1 < len(inputs) else None
        segments.append(Segment(k + 1, log_ns, end, {"topic": topic, "value": value,
                                                     "log_time_s": (log_ns - first_ns) / 1e9}))
    bounds = np.array([s.start_ns for s in segments[1:]], dtype=np.int64)

    # pass 2: samples and Poincare events, only the channel's columns kept
    batches = 0
    for rec in recordings:
        for msg in rec.messages([samples_topic, poincare_topic]):
            seg = segments[int(np.searchsorted(bounds, msg.log_time_ns, side="right"))]
            try:
                if msg.topic == samples_topic:
                    t, x, xdot = messages.decode_batch(msg.message)
                    seg.t.append(t.copy())
                    seg.x.append(x[:, col].copy())
                    seg.xdot.append(xdot[:, col].copy())
                    seg.first_batch_ns = msg.log_time_ns if seg.first_batch_ns is None else seg.first_batch_ns
                    seg.last_batch_ns = msg.log_time_ns
                    batches += 1
                else:
                    pt, _, px, pxdot = messages.decode_poincare(msg.message)
                    seg.pt.append(pt.copy())
                    seg.px.append(px[:, col].copy())
                    seg.pxdot.append(pxdot[:, col].copy())
            except (ValueError, IndexError) as err:
                raise RecordingError(f"{msg.topic} message at log time {msg.log_time_ns} ns does not have the "
                                     f"sim_node layout: {err}", rec.path) from None
    if batches == 0 and require_samples:
        raise RecordingError(f"no {samples_topic} messages to analyse", names)

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ParameterError(f"--out {str(out)!r}: cannot create the directory: {err.strerror or err}") from None
    results = []
    for seg in segments if batches else []:  # no samples (a fleet's default streams): no motion to classify
        t, x, xdot, pt, px, pxdot = seg.arrays()
        # the description in force in the middle of the segment's samples, not the last one before its end:
        # sim_node republishes its description on an input, and a recorder can log that description a little
        # before the input message itself
        mid = (None if seg.first_batch_ns is None or seg.last_batch_ns is None
               else (seg.first_batch_ns + seg.last_batch_ns) // 2)
        doc = _latest(descriptions, mid if mid is not None else seg.end_ns)
        params = doc.get("parameters", {})
        entry: dict[str, Any] = {
            "index": seg.index + 1,
            "started_by": seg.started_by,
            "start_s": (seg.start_ns - first_ns) / 1e9,
            "end_s": None if seg.end_ns is None else (seg.end_ns - first_ns) / 1e9,
            "xi": params.get("xi"), "omega_m": params.get("omega_m"), "backlash": params.get("backlash"),
            "input_speed_rad_s": params.get("input_speed"),
            "samples": len(t),
        }
        if len(t):
            keep = t >= t[0] + settle_s
            inside = (pt >= t[0] + settle_s) & (pt <= t[-1])
            t, x, xdot = t[keep], x[keep], xdot[keep]
            pt, px, pxdot = pt[inside], px[inside], pxdot[inside]
            entry.update(t_start_s=float(t[0]) if len(t) else None, t_end_s=float(t[-1]) if len(t) else None)
        entry.update(samples_analysed=len(t), poincare_points=len(px),
                     motion=classify_segment(t, x, px, points), chaos_decided_by=CHAOS_DECIDED_BY, plot=None)
        omega_m = params.get("omega_m")
        if len(t) >= MIN_SAMPLES and omega_m:
            name = f"segment_{seg.index + 1:02d}_{channel}.png"
            cause = ("start" if seg.started_by is None
                     else f"{seg.started_by['topic']} = {seg.started_by['value']:g}")
            title = (f"segment {seg.index + 1} ({cause}): xi = {params.get('xi', float('nan')):g}, "
                     f"omega_m = {omega_m:g} - {entry['motion']['label']}")
            four_panel_figure(out / name, t * w_d, x, xdot, px, pxdot, float(omega_m), channel, title)
            entry["plot"] = str(out / name)
        results.append(entry)
    summary = {
        "files": [str(r.path) for r in recordings],
        "channel": channel,
        "namespace": namespace,
        "settle_s": settle_s,
        "poincare_points_used": points,
        "w_d_rad_s": w_d,
        "sample_rate_hz": desc.get("sample_rate_hz"),
        "inputs": len(inputs),
        "segments": results,
        "unreadable_bytes": sum(r.unreadable_bytes for r in reports),
        "finalised": all(r.finalised for r in reports),
        "read_problems": [p for r in reports for p in r.problems],
    }
    path = out / SUMMARY_NAME
    summary["summary_file"] = str(path)
    try:
        path.write_text(json.dumps(summary, indent=2) + "\n")
    except OSError as err:
        raise ParameterError(f"--out {str(out)!r}: cannot write {SUMMARY_NAME}: {err.strerror or err}") from None
    return summary
