"""config/foxglove_layout.json: every panel reads a channel and a field that view_node serves."""

from __future__ import annotations

import json
import re
from pathlib import Path

from gear_dynamics_ros.nodes import view_channels as vc

ROOT = Path(__file__).resolve().parents[2]
PATH = re.compile(r"^(/view/[\w/]+)\.(\w+)(\[:\])?$")


def layout_paths(layout: dict) -> list[tuple[str, str, str]]:
    """(panel, message path, how it is used) of every path the layout's panels read."""
    out = []
    for panel, cfg in layout["configById"].items():
        for p in cfg.get("paths", []):
            out.append((panel, p["value"], "y"))
        if "xAxisPath" in cfg:
            out.append((panel, cfg["xAxisPath"]["value"], "x"))
        if "topicPath" in cfg:
            out.append((panel, cfg["topicPath"], "topic"))
    return out


def test_layout_reads_only_what_the_view_serves():
    layout = json.loads((ROOT / "config" / "foxglove_layout.json").read_text())
    served = vc.schemas(["x_r1p1", "a_stage1"])  # view_node's default signals
    for panel, path, use in layout_paths(layout):
        if use == "topic":
            assert path in served, (panel, path)
            continue
        m = PATH.match(path)
        assert m, (panel, path)
        topic, field, sliced = m.groups()
        assert topic in served and field in served[topic]["properties"], (panel, path)
        cfg = layout["configById"][panel]
        is_array = served[topic]["properties"][field]["type"] == "array"
        # Path (current) x axis: arrays of the newest message; timestamp plots: scalars over time
        assert is_array == bool(sliced) == (cfg["xAxisVal"] == "currentCustom"), (panel, path)
    panels = set()

    def walk(node):
        if isinstance(node, str):
            panels.add(node)
        else:
            assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert panels == set(layout["configById"])
    assert {p.split("!")[0] for p in panels} <= {"Plot", "RawMessages"}
    seen = {topic for _, path, _ in layout_paths(layout) for topic in served if path.startswith(topic)}
    assert seen == set(served)  # every channel has a panel


def test_layout_is_installed_with_the_package():
    assert 'glob("config/*.json")' in (ROOT / "setup.py").read_text()
