"""gear-dynamics live's text summary, for verdicts of every completeness a run can end with."""

from __future__ import annotations

import math

from gear_dynamics_ros.nodes.live import format_summary


def recording(motion):
    return {"file": "/r/x.mcap", "size_mb": 30.6, "messages": {"/mesh_displacement": 112}, "samples": 57107,
            "simulated_span_s": 1.115371, "sample_gaps": 0, "motion": motion}


def summary(*recs):
    return {"recordings": list(recs), "exit_codes": {"sim_node": 0, "analysis_node": 0, "recorder_node": 0}}


def test_a_short_run_still_settling_is_summarised_not_a_traceback():
    # what a 1 s run records: analysis_node has not yet seen the events a verdict needs
    settling = {"label": "settling", "period": None, "distinct_points": None, "zero_one_k": None, "window": 0,
                "channel": "x_r1p1", "window_needed": 256}
    lines = format_summary(summary(recording(settling)))
    motion = [line for line in lines if line.strip().startswith("motion")]
    assert motion == [("  motion      settling: 0 of the 256 Poincare events of x_r1p1 that a verdict needs "
                       "(a longer --seconds gives one)")]
    assert lines[-1] == "  exit codes  sim_node 0, analysis_node 0, recorder_node 0"


def test_a_full_verdict_and_missing_values():
    full = {"label": "period-1", "distinct_points": 1, "zero_one_k": 0.004, "window": 256, "channel": "x_r1p1",
            "window_needed": 256}
    odd = {"label": "chaotic", "distinct_points": None, "zero_one_k": math.nan, "window": 256, "channel": "x_r1p1",
           "window_needed": 256}
    lines = format_summary(summary(recording(full), recording(odd), recording(None)))
    motion = [line for line in lines if line.strip().startswith("motion")]
    assert motion == [
        "  motion      period-1 (last 256 Poincare events of x_r1p1, 0-1 K 0.00, 1 distinct points)",
        "  motion      chaotic (last 256 Poincare events of x_r1p1, 0-1 K n/a, n/a distinct points)",
    ]
    assert sum(line.startswith("  recording") for line in lines) == 3
