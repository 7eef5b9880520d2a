"""The parameter tables of docs/interfaces.md, generated from the schemas the nodes declare.

Run: .venv/bin/python docs/parameter_tables.py [--check]

Rewrites each table between its marker comments (``<!-- parameters:NAME:begin -->`` and
``<!-- parameters:NAME:end -->``) in docs/interfaces.md; with --check, changes nothing and
exits 1 if a table differs from what the code declares (tests/test_docs.py runs that check).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "interfaces.md"
PAPER = ROOT / "config" / "paper.yaml"


def _cell(value: object) -> str:
    text = str(value).replace("|", "\\|")
    return text if text else "-"


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def model_table() -> list[str]:
    from gear_dynamics_ros.model.parameters import PARAMETER_SPECS, read_parameter_file
    from gear_dynamics_ros.nodes.sim_node import RUNTIME_MODEL

    paper = read_parameter_file(PAPER)
    rows = ["| parameter | unit | allowed | `config/paper.yaml` | runtime | meaning |", "|---|---|---|---|---|---|"]
    for s in PARAMETER_SPECS:
        rows.append(f"| `{s.name}` | {_cell(s.unit)} | {_cell(s.allowed())} | {_cell(_value(paper.get(s.name, '')))} "
                    f"| {'yes' if s.name in RUNTIME_MODEL else 'no'} | {_cell(s.description)} |")
    return rows


def sim_node_table() -> list[str]:
    from gear_dynamics_ros.model.node_parameters import SIM_NODE_PARAMETERS
    from gear_dynamics_ros.model.parameters import SPECS_BY_NAME, load_parameters
    from gear_dynamics_ros.model.train import build_train

    train = build_train(load_parameters([PAPER]))
    omega = SPECS_BY_NAME["omega_m"]
    low, high = train.input_speed(omega.low), train.input_speed(omega.high)
    rows = ["| parameter | default | unit | allowed | runtime | meaning |", "|---|---|---|---|---|---|",
            (f"| `input_speed` | from `omega_m` | rad/s | a float in [{low:.6g}, {high:.6g}] (the paper train) | yes "
             "| angular speed of sun 1; the same value as `omega_m` (set either, the other follows) |")]
    return rows + _node_rows(SIM_NODE_PARAMETERS)[2:]


def _node_rows(specs) -> list[str]:
    rows = ["| parameter | default | unit | allowed | runtime | meaning |", "|---|---|---|---|---|---|"]
    for s in specs:
        rows.append(f"| `{s.name}` | {_cell(_value(s.default))} | {_cell(s.unit)} | {_cell(s.allowed())} "
                    f"| {'yes' if s.runtime else 'no'} | {_cell(s.description)} |")
    return rows


def analysis_node_table() -> list[str]:
    from gear_dynamics_ros.analysis.rolling import SETTINGS
    from gear_dynamics_ros.nodes.analysis_node import NODE_SPECS

    return _node_rows([*SETTINGS, *NODE_SPECS])


def recorder_node_table() -> list[str]:
    from gear_dynamics_ros.nodes.mcap_recording import RECORD_SPECS
    from gear_dynamics_ros.nodes.recorder_node import NAMESPACES_SPEC

    return _node_rows([*RECORD_SPECS, NAMESPACES_SPEC])


def fleet_node_table() -> list[str]:
    from gear_dynamics_ros.fleet import FLEET_NODE_PARAMETERS

    return _node_rows(FLEET_NODE_PARAMETERS)


def condition_node_table() -> list[str]:
    from gear_dynamics_ros.nodes.condition_node import CONDITION_SPECS

    return _node_rows(CONDITION_SPECS)


TABLES: dict[str, Callable[[], list[str]]] = {
    "model": model_table,
    "sim_node": sim_node_table,
    "analysis_node": analysis_node_table,
    "recorder_node": recorder_node_table,
    "condition_node": condition_node_table,
    "fleet_node": fleet_node_table,
}


def render(text: str) -> str:
    """text with every marked table replaced by the generated one; KeyError for a missing marker."""
    for name, make in TABLES.items():
        pattern = re.compile(rf"(<!-- parameters:{name}:begin -->\n).*?(<!-- parameters:{name}:end -->)", re.DOTALL)
        if not pattern.search(text):
            raise KeyError(f"docs/interfaces.md has no <!-- parameters:{name}:begin --> ... end markers")
        body = "\n".join(make()) + "\n"
        text = pattern.sub(lambda m, body=body: m.group(1) + body + m.group(2), text)
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 if a table differs; write nothing")
    args = parser.parse_args()
    text = DOC.read_text()
    new = render(text)
    if args.check:
        if new != text:
            print("docs/interfaces.md: parameter tables differ from the code; run "
                  ".venv/bin/python docs/parameter_tables.py", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
