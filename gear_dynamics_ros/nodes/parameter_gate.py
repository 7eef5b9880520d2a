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

On a change (the callbacks :meth:`ParameterGate.attach` installs): a whole number for a float
parameter is converted, and an undeclared name is refused by name (rclpy's own answer names an
empty list), logged and counted with the node's other refusals.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.parameter import Parameter

from ..model.parameters import (
    ParameterError,
    ParameterSpec,
    is_shared_block,
    node_blocks,
    parse_yaml,
    read_yaml_file,
    refusal,
    unknown_parameter_message,
)
from .descriptors import descriptor, type_refusal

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
        for node, name, value in self.assignments:
            if node is None or _node_matches(node, fqn):
                out.append((name, f"-p {name}:={value}"))
        return out


def _node_matches(node: str, fqn: str) -> bool:
    return node.strip("/") in (fqn.strip("/"), fqn.rsplit("/", 1)[-1])


def _assignment(text: str) -> tuple[str | None, str, Any]:
    target, sep, raw = text.partition(":=")
    if not sep or not target:
        raise ParameterError(f"-p {text!r}: expected name:=value")
    node, _, name = target.rpartition(":")
    return (node or None), name, parse_yaml(raw, f"-p {target}")


def float_names(specs: Iterable[ParameterSpec]) -> list[str]:
    """The names of the float and float-list parameters among specs."""
    return [s.name for s in specs if s.kind in ("float", "float[]")]


def _is_whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


class ParameterGate:
    """A node's parameters: declared from ParameterSpecs, checked at start-up and on every change.

    name, namespace: the node's own (before remaps). specs: the parameters it declares from specs.
    command_line: the process's ``--ros-args`` (None: nothing to check). extra_floats: float
    parameters it declares itself (sim_node's input_speed). Refusals go to the node's log.

    The node creates the gate before ``Node.__init__`` (for :meth:`node_kwargs`), declares with
    :meth:`declare`, then hands its own checks and actions to :meth:`attach`. Every refusal, at a
    change or from a topic (:meth:`refuse`), is counted in ``refused`` and kept in ``last_refused``.
    """

    def __init__(self, name: str, specs: Iterable[ParameterSpec], command_line: CommandLineParameters | None,
                 namespace: str = "", extra_floats: Iterable[str] = ()) -> None:
        self.command_line = command_line or CommandLineParameters()
        self.fqn = self.command_line.fqn(name, namespace)
        self.specs: dict[str, ParameterSpec] = {s.name: s for s in specs}
        self.float_names = frozenset([*float_names(self.specs.values()), *extra_floats])
        self.refused = 0
        self.last_refused = "none"
        self.log_note = ""  # appended to each refusal in the log (what the node does about it)
        self.read_only_note = ""  # why a read-only parameter is (said when a change is refused)
        self._node: Any = None
        self._syncing = False
        self._on_refuse: Callable[[str], None] | None = None

    # ------------------------------------------------------------------ start-up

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

    def declare(self, node: Any, specs: Iterable[ParameterSpec] | None = None,
                defaults: dict[str, Any] | None = None) -> dict[str, Any]:
        """Declare specs (default: all the gate's) on node with their descriptors; returns name -> value.
        defaults: values that replace the specs' own defaults. Raises ParameterError for a value a spec
        refuses."""
        self._node = node
        values: dict[str, Any] = {}
        for spec in self.specs.values() if specs is None else specs:
            self.specs[spec.name] = spec
            default = spec.default if defaults is None or spec.name not in defaults else defaults[spec.name]
            default = ros_value(spec, default)
            value = node.declare_parameter(spec.name, default, spec_descriptor(spec)).value
            value = list(value) if spec.kind.endswith("[]") and value is not None else value
            values[spec.name] = [] if value is None else value
            reason = refusal(spec, values[spec.name])
            if reason:
                raise ParameterError(reason)
        return values

    def refuse_unknown(self, node: Any) -> None:
        """Raise ParameterError (one line) for the first key of the node's own block or ``-p`` it does not
        declare."""
        known = set(node.list_parameters([], 0).names)
        for name, where in self.command_line.own_keys(self.fqn):
            if name not in known:
                raise ParameterError(unknown_parameter_message(name, known, where))

    # ------------------------------------------------------------------ changes

    def attach(self, node: Any, check: Callable[[list[Parameter]], str | None] | None,
               apply: Callable[[list[Parameter]], None] | None,
               after: Callable[[list[Parameter]], None] | None = None,
               on_refuse: Callable[[str], None] | None = None) -> None:
        """Install the node's pre-set, on-set and post-set callbacks. check(params): the node's own refusal
        (after the gate's: unknown name, read-only, type, the spec's range), None to accept; apply(params):
        take accepted values; after(params): once they are set; on_refuse(text): besides the log."""
        self._node, self._on_refuse = node, on_refuse

        def before(params: list[Parameter]) -> list[Parameter]:
            # before rclpy's own checks, so every refusal is counted and logged
            params = [self._whole_to_float(p) for p in params]
            if not self._syncing:
                reason = self.refusal(params) or (check(params) if check else None)
                if reason:
                    self.refuse(f"parameter change {[p.name for p in params]}", reason)
            return params

        def on_set(params: list[Parameter]) -> SetParametersResult:
            if self._syncing:
                return SetParametersResult(successful=True)
            reason = self.refusal(params) or (check(params) if check else None)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            if apply:
                apply(params)
            return SetParametersResult(successful=True)

        def post_set(params: list[Parameter]) -> None:
            if after and not self._syncing:
                after(params)

        node.add_pre_set_parameters_callback(before)
        node.add_on_set_parameters_callback(on_set)
        node.add_post_set_parameters_callback(post_set)

    def refusal(self, params: list[Parameter]) -> str | None:
        """The gate's refusal of a change (undeclared name, read-only, wrong type, out of the spec), or None."""
        node = self._node
        for p in params:
            if not node.has_parameter(p.name):
                return unknown_parameter_message(p.name, node.list_parameters([], 0).names, "set_parameters")
            spec = self.specs.get(p.name)
            if spec is None:
                continue  # rclpy's own (use_sim_time, ...) and those the node checks itself
            desc = node.describe_parameter(p.name)
            if desc.read_only:
                return f"{p.name} is read-only at runtime{self.read_only_note}; restart the node with the new value"
            reason = type_refusal(p, desc.type) or refusal(spec, p.value)
            if reason:
                return reason
        return None

    def refuse(self, source: str, reason: str) -> None:
        """Count, keep and log a refusal (of a parameter change, or of a value on an input topic)."""
        self.refused += 1
        self.last_refused = f"{source}: {reason}"
        if self._on_refuse is not None:
            self._on_refuse(self.last_refused)
        if self._node is not None:
            self._node.get_logger().warn(f"refused {self.last_refused}{self.log_note}")

    @contextmanager
    def syncing(self) -> Iterator[None]:
        """Set parameters inside without the checks and callbacks (a node keeping two views of one value)."""
        self._syncing = True
        try:
            yield
        finally:
            self._syncing = False

    def _whole_to_float(self, p: Parameter) -> Parameter:
        if self._node is None or not self._node.has_parameter(p.name):
            return p
        declared = self._node.describe_parameter(p.name).type
        if declared == ParameterType.PARAMETER_DOUBLE and p.type_ == Parameter.Type.INTEGER:
            return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        if declared == ParameterType.PARAMETER_DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        return p


def spec_descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of a spec: type, description with the unit, range, read-only unless runtime."""
    low = 0.0 if spec.positive and spec.low is None else spec.low
    return descriptor(spec.name, spec.kind, spec.unit, spec.description, low, spec.high, spec.runtime,
                      spec.allowed())


def ros_value(spec: ParameterSpec, value: Any) -> Any:
    """A value in the type the ROS parameter is declared with (an empty list: its Parameter.Type)."""
    if spec.kind == "float":
        return float(value)
    if spec.kind.endswith("[]"):
        if not value:
            return {"float[]": Parameter.Type.DOUBLE_ARRAY, "int[]": Parameter.Type.INTEGER_ARRAY,
                    "str[]": Parameter.Type.STRING_ARRAY}[spec.kind]
        convert = {"float[]": float, "int[]": int, "str[]": str}[spec.kind]
        return [convert(v) for v in value]
    return value


def _as_float(value: Any) -> float | list[float] | None:
    """A whole number (or a list of them) as floats; None for anything else."""
    if _is_whole(value):
        return float(value)
    if isinstance(value, list) and value and all(_is_whole(v) for v in value):
        return [float(v) for v in value]
    return None
