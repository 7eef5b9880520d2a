"""docs/live-view.md: its parameter table and its channel table say what view_node declares and serves."""

from __future__ import annotations

import re
from pathlib import Path

from gear_dynamics_ros.nodes import view_channels as vc
from gear_dynamics_ros.nodes.view_node import VIEW_SPECS

DOC = Path(__file__).resolve().parents[2] / "docs" / "live-view.md"


def table_rows(heading: str) -> list[list[str]]:
    """The cells of the first table after the heading, header and rule left out."""
    lines = DOC.read_text().split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    block = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        block.append([c.strip() for c in line.strip("|").split("|")])
    return block[2:]


def test_parameter_table_matches_the_specs():
    rows = {r[0].strip("`"): r for r in table_rows("## Parameters")}
    assert set(rows) == {s.name for s in VIEW_SPECS}
    for spec in VIEW_SPECS:
        _, default, runtime, _ = rows[spec.name]
        assert runtime == ("yes" if spec.runtime else "no"), spec.name
        shown = default.strip("`").removesuffix(" Hz")
        want = spec.default if not isinstance(spec.default, tuple) else f"[{', '.join(spec.default)}]"
        assert shown == f"{want:g}" if isinstance(want, float) else shown == str(want), (spec.name, default)
        if spec.low is not None and spec.high is not None and spec.kind in ("int", "float"):
            assert re.search(rf"\({spec.low:g} to {spec.high:g}\)", rows[spec.name][3]), spec.name


def test_channel_table_lists_every_field():
    rows = table_rows("## Channels")
    served = vc.schemas(["<signal>"])
    assert [r[0].strip("`") for r in rows] == list(served)
    for row in rows:
        named = set(re.findall(r"`(\w+)`", row[1]))
        assert named == set(served[row[0].strip("`")]["properties"]), row[0]
