"""The parameter checks every node of the package shares, at start-up and on every change.

At start-up (:class:`CommandLineParameters`, read from the process's ``--ros-args``
before rclpy parses them):

- a parameter file that is missing, unreadable, not UTF-8 or not valid YAML is refused
  in one line naming the file and the place (rcl would raise a multi-line RCLError);
- a key of the node's own block (``sim_node:``, ``/sim_node:``, ``/**/sim_node:``) or a
  ``-p`` override that the node does not declare is refused in one line naming the key
  and the nearest known key, before anything streams (a ``/**`` block may hold keys for
  other nodes and is not checked);
- a whole number where a float is declared (``xi: 1``) is taken as that float, as
  ``gear-dynamics`` takes it (rcl types it as an integer, which rclpy would refuse).

On a change (:meth:`ParameterGate.before_set`, from the node's pre-set callback): a whole
number for a float parameter is converted, and an undeclared name is refused by name
(rclpy's own answer names an empty list), logged and counted with the node's other refusals.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from ..model.parameters import (
    ParameterError,
    is_shared_block,
    node_blocks,
    parse_yaml,
    read_yaml_file,
    unknown_parameter_message,
)

#: --ros-args flags that take a value (rcl's arguments.h); the others are switches
_VALUED_FLAGS = {"-r", "--remap", "-p", "--param", "--params-file", "--log-level", "-e", "--enclave",
                 "--log-config-file", "--log-file-name"}


@dataclass(frozen=True)
class CommandLineParameters:
    """What a process's ``--ros-args`` give its nodes: parameter files (read and checked), ``-p``
    overrides as (node or None, name, value), and the node-name and namespace remaps."""

    files: tuple[tuple[Path, dict[str, Any]], ...] = ()
    assignments: tuple[tuple[str | None, str, Any], ...] = ()
    node_name: str | None = None
    namespace: str | None = None

    @classmethod
    def from_args(cls, args: Sequence[str]) -> CommandLineParameters:
        """Parse the ``--ros-args`` sections of args; ParameterError (one line) for a bad file or ``-p``."""
        files: list[tuple[Path, dict[str, Any]]] = []
        assignments: list[tuple[str | None, str, Any]] = []
        node_name = namespace = None
        in_ros = False
        items = list(args)
        i = 0
        while i < len(items):
            arg = items[i]
            i += 1
            if arg == "--ros-args":
                in_ros = True
                continue
            if not in_ros:
                continue
            if arg == "--":
                in_ros = False
                continue
            if arg not in _VALUED_FLAGS:
                continue
            if i >= len(items):
                raise ParameterError(f"--ros-args {arg}: a value must follow")
            value = items[i]
            i += 1
            if arg == "--params-file":
                files.append((Path(value), read_yaml_file(value)))
            elif arg in ("-p", "--param"):
                assignments.append(_assignment(value))
            elif arg in ("-r", "--remap"):
                target, _, new = value.rpartition(":=")
                if target.endswith("__node"):
                    node_name = new
                elif target.endswith("__ns"):
                    namespace = new
        return cls(tuple(files), tuple(assignments), node_name, namespace)

    def fqn(self, name: str, namespace: str = "") -> str:
        """The node's fully qualified name after the remaps."""
        ns = (self.namespace if self.namespace is not None else namespace).strip("/")
        node = self.node_name or name
        return f"/{ns}/{node}" if ns else f"/{node}"

    def values(self, fqn: str) -> dict[str, Any]:
        """Every value the command line sets for that node, as rcl resolves them (files in order, a file's
        blocks in order, then ``-p``)."""
        out: dict[str, Any] = {}
        for _path, data in self.files:
            for _key, block in node_blocks(data, fqn):
                out.update(block)
        for node, name, value in self.assignments:
            if node is None or _node_matches(node, fqn):
                out[name] = value
        return out

    def own_keys(self, fqn: str) -> list[tuple[str, str]]:
        """(name, where) of every key set for that node by name: its blocks and ``-p``, not ``/**`` blocks."""
        out: list[tuple[str, str]] = []
        for path, data in self.files:
            for key, block in node_blocks(data, fqn):
                if not is_shared_block(key):
                    out += [(name, f"{path}: block {key!r}") for name in block]
        for node, name, _value in self.assignments:
            if node is None or _node_matches(node, fqn):
                out.append((name, f"-p {name}:={_value}"))
        return out


def _node_matches(node: str, fqn: str) -> bool:
    return node.strip("/") in (fqn.strip("/"), fqn.rsplit("/", 1)[-1])


def _assignment(text: str) -> tuple[str | None, str, Any]:
    target, sep, raw = text.partition(":=")
    if not sep or not target:
        raise ParameterError(f"-p {text!r}: expected name:=value")
    node, _, name = target.rpartition(":")
    return (node or None), name, parse_yaml(raw, f"-p {target}")


def _is_whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


class ParameterGate:
    """A node's start-up and runtime parameter checks (see the module).

    name, namespace: the node's own (before remaps). float_names: the parameters it declares
    as floats or float lists. command_line: the process's ``--ros-args`` (None: nothing to check).
    """

    def __init__(self, name: str, float_names: Iterable[str], command_line: CommandLineParameters | None,
                 namespace: str = "") -> None:
        self.command_line = command_line or CommandLineParameters()
        self.fqn = self.command_line.fqn(name, namespace)
        self.float_names = frozenset(float_names)

    def node_kwargs(self, node_kwargs: dict[str, Any]) -> dict[str, Any]:
        """Node() keyword arguments: whole numbers given for float parameters as floats (these overrides win
        over rcl's, which typed them as integers), and undeclared names let through to the gate's refusal
        (which names them) instead of rclpy's exception."""
        overrides = list(node_kwargs.pop("parameter_overrides", None) or [])
        for name, value in self.command_line.values(self.fqn).items():
            if name in self.float_names:
                converted = _as_float(value)
                if converted is not None:
                    overrides.append(Parameter(name, value=converted))
        return {**node_kwargs, "parameter_overrides": overrides, "allow_undeclared_parameters": True}

    def refuse_unknown(self, node: Any) -> None:
        """Raise ParameterError (one line) for the first key of the node's own block or ``-p`` it does not
        declare."""
        known = set(node.list_parameters([], 0).names)
        for name, where in self.command_line.own_keys(self.fqn):
            if name not in known:
                raise ParameterError(unknown_parameter_message(name, known, where))

    def before_set(self, node: Any, params: list[Parameter]) -> tuple[list[Parameter], str | None]:
        """(the parameters with whole numbers for floats converted, the refusal of an undeclared name or None)."""
        out: list[Parameter] = []
        refusal = None
        for p in params:
            if not node.has_parameter(p.name):
                known = node.list_parameters([], 0).names
                refusal = refusal or unknown_parameter_message(p.name, known, "set_parameters")
                out.append(p)
                continue
            declared = node.describe_parameter(p.name).type
            converted = None
            if declared == ParameterType.PARAMETER_DOUBLE and p.type_ == Parameter.Type.INTEGER:
                converted = float(p.value)
            elif declared == ParameterType.PARAMETER_DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
                converted = [float(v) for v in p.value]
            out.append(p if converted is None else Parameter(p.name, Parameter.Type.from_parameter_value(converted),
                                                              converted))
        return out, refusal

    @staticmethod
    def unknown_refusal(node: Any, params: list[Parameter]) -> str | None:
        """The refusal of the first undeclared name among params (for the on-set callback), or None."""
        for p in params:
            if not node.has_parameter(p.name):
                return unknown_parameter_message(p.name, node.list_parameters([], 0).names, "set_parameters")
        return None


def _as_float(value: Any) -> float | list[float] | None:
    """A whole number (or a list of them) as floats; None for anything else."""
    if _is_whole(value):
        return float(value)
    if isinstance(value, list) and value and all(_is_whole(v) for v in value):
        return [float(v) for v in value]
    return None
