"""ROS parameter descriptors of the package's nodes: type, description with unit, range, read-only."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

PARAMETER_TYPES = {
    "float": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "str": ParameterType.PARAMETER_STRING,
    "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "int[]": ParameterType.PARAMETER_INTEGER_ARRAY,
    "str[]": ParameterType.PARAMETER_STRING_ARRAY,
}
TYPE_NAMES = {v: k for k, v in PARAMETER_TYPES.items()}


def type_refusal(param, expected: int) -> str | None:
    """Why a parameter change of the wrong ROS type (expected: the declared ParameterType) is refused, or None."""
    if param.type_.value == expected:
        return None
    return f"{param.name} = {param.value!r}: wrong type {param.type_.name}; allowed: {TYPE_NAMES.get(expected)}"


def descriptor(name: str, kind: str, unit: str, text: str, low: float | None, high: float | None,
               runtime: bool, allowed: str) -> ParameterDescriptor:
    """A descriptor whose description names the unit and whether the value may change at runtime."""
    unit_text = f" [{unit}]" if unit else ""
    access = "changeable at runtime" if runtime else "read-only at runtime (restart the node to change it)"
    d = ParameterDescriptor(name=name, type=PARAMETER_TYPES[kind], description=f"{text}{unit_text}; {access}",
                            additional_constraints=f"allowed: {allowed}", read_only=not runtime)
    if low is not None and high is not None:
        if kind == "float":
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif kind == "int":
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return d
