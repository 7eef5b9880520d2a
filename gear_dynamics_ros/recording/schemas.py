"""MCAP schema text, type hash and QoS metadata of ROS 2 message types, as rosbag2 (Jazzy) writes them.

- :func:`message_definition`: the ``ros2msg`` schema data: the type's ``.msg`` text, then
  for every type it uses (depth first, each type's dependencies in sorted order, each
  once) a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's text. This is the
  algorithm of rosbag2's ``LocalMessageDefinitionSource``; readers (rosbag2, Foxglove,
  mcap_ros2) find the sections by the delimiter, not by their order.
- :func:`type_hash`: the RIHS01 hash of the type (``share/<pkg>/msg/<Type>.json``), the
  channel metadata ``topic_type_hash``.
- :func:`offered_qos_profiles`: the channel metadata ``offered_qos_profiles``: a YAML
  sequence of profiles in rosbag2's version-9 form (policy names as strings, durations as
  ``sec``/``nsec``); :func:`qos_profiles_from_yaml` reads it back (version 9 strings or the
  older integer enums).

The ``.msg`` and ``.json`` files are found through the ament index
(``ament_index_python``); where the index is not set up (PyPI wheels without
``AMENT_PREFIX_PATH``), under ``<prefix>/share/<pkg>`` for the interpreter's prefix and the
prefix the package's Python module is installed in.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from .errors import RecordingError

SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DELIMITER = "=" * 80 + "\n"
#: first token of each line of a .msg file (rosbag2's MSG_FIELD_TYPE_REGEX)
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_MAX_DEPTH = 50

#: RMW_DURATION_INFINITE as rmw reports it for an offered profile without a limit
INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807
# "Infinite" as Foxy-era rmw implementations reported it (rosbag2 maps these to infinite too)
_FOXY_INFINITE_SEC = 0x7FFFFFFF


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """('std_msgs', 'msg', 'Float64MultiArray') for 'std_msgs/msg/Float64MultiArray' or 'std_msgs/Float64MultiArray'."""
    match = _TYPE_NAME.match(type_name or "")
    if match is None:
        raise RecordingError(f"message type {type_name!r}: not a ROS 2 type name; expected 'package/msg/Type'")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def package_share_directory(package: str) -> Path:
    """share/<package> from the ament index, else from the installation prefixes (see the module notes)."""
    # not indexed, or AMENT_PREFIX_PATH unset (OSError, PackageNotFoundError, ...): try the prefixes below
    with contextlib.suppress(Exception):
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    candidates = [Path(sys.prefix) / "share" / package]
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        candidates += [parent / "share" / package for parent in Path(spec.origin).resolve().parents]
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise RecordingError(
        f"message package {package!r} is not installed: not in the ament index and no "
        f"share/{package} under {sys.prefix}")


@lru_cache(maxsize=256)
def _interface_text(package: str, namespace: str, name: str, extension: str) -> str:
    path = package_share_directory(package) / namespace / f"{name}{extension}"
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(f"message type {package}/{namespace}/{name}: {path} does not exist "
                             f"(package {package!r} is installed but has no such interface)") from None


def _dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a .msg text, as 'pkg/Type', sorted, each once."""
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


@lru_cache(maxsize=256)
def message_definition(type_name: str) -> str:
    """The rosbag2-style full definition text of a message type (MCAP schema data, encoding ros2msg)."""
    package, namespace, name = split_type_name(type_name)
    seen: set[str] = set()

    def append(package: str, namespace: str, name: str, depth: int) -> str:
        if depth <= 0:
            raise RecordingError(f"message type {type_name!r}: dependencies nested deeper than {_MAX_DEPTH}")
        text = _interface_text(package, namespace, name, ".msg")
        result = text
        for dep in _dependencies(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            dep_package, dep_namespace, dep_name = split_type_name(dep)
            result += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep_package, dep_namespace, dep_name, depth - 1)
        return result

    return append(package, namespace, name, _MAX_DEPTH)


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str | None:
    """The RIHS01 type hash ('RIHS01_<64 hex>') from share/<pkg>/msg/<Type>.json, or None if there is none."""
    package, namespace, name = split_type_name(type_name)
    try:
        doc = json.loads(_interface_text(package, namespace, name, ".json"))
    except (RecordingError, ValueError):
        return None
    full = f"{package}/{namespace}/{name}"
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry.get("hash_string")
    return None


def message_class(type_name: str) -> type:
    """The rclpy message class of a type name ('pkg/msg/Type': ``getattr(import pkg.msg, Type)``)."""
    package, namespace, name = split_type_name(type_name)
    module_name = f"{package}.{namespace}"
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise RecordingError(f"message type {type_name!r} is not installed (import {module_name} failed: {err})") \
            from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise RecordingError(f"message type {type_name!r} is not installed ({module_name} has no {name!r})")
    return cls


# ---------------------------------------------------------------------------- QoS


def _policy_name(policy: Any, system_default: str) -> str:
    # SYSTEM_DEFAULT resolved to what Fast DDS offers, as rosbag2 sees it through discovery
    name = getattr(policy, "name", str(policy)).lower()
    return system_default if name == "system_default" else name


def _duration(value: Any) -> tuple[int, int]:
    ns = int(getattr(value, "nanoseconds", value or 0))
    if ns <= 0 or ns >= (1 << 63) - 1:  # unspecified (0) is offered as infinite
        return INFINITE_SEC, INFINITE_NSEC
    return ns // 1_000_000_000, ns % 1_000_000_000


def _profile_yaml(qos: Any) -> str:
    lines = [
        f"- history: {_policy_name(qos.history, 'keep_last')}",
        f"  depth: {int(qos.depth)}",
        f"  reliability: {_policy_name(qos.reliability, 'reliable')}",
        f"  durability: {_policy_name(qos.durability, 'volatile')}",
    ]
    for key, value in (("deadline", qos.deadline), ("lifespan", qos.lifespan)):
        sec, nsec = _duration(value)
        lines += [f"  {key}:", f"    sec: {sec}", f"    nsec: {nsec}"]
    lines.append(f"  liveliness: {_policy_name(qos.liveliness, 'automatic')}")
    sec, nsec = _duration(qos.liveliness_lease_duration)
    lines += ["  liveliness_lease_duration:", f"    sec: {sec}", f"    nsec: {nsec}"]
    lines.append(f"  avoid_ros_namespace_conventions: {'true' if qos.avoid_ros_namespace_conventions else 'false'}")
    return "\n".join(lines)


def offered_qos_profiles(qos: Any) -> str:
    """The ``offered_qos_profiles`` YAML of one rclpy QoSProfile (or a list; a plain int is a keep-last depth).

    Unspecified durations are written as infinite and SYSTEM_DEFAULT policies as what
    Fast DDS offers for them (keep_last, reliable, volatile, automatic), which is what a
    recorder sees of a publisher; like yaml-cpp's ``YAML::Dump``, no final newline.
    """
    profiles = list(qos) if isinstance(qos, (list, tuple)) else [qos]
    if any(isinstance(p, int) and not isinstance(p, bool) for p in profiles):  # a depth, as rclpy accepts
        from rclpy.qos import QoSProfile

        profiles = [QoSProfile(depth=p) if isinstance(p, int) else p for p in profiles]
    return "\n".join(_profile_yaml(p) for p in profiles) if profiles else "[]"


_HISTORY_V8 = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY_V8 = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY_V8 = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS_V8 = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic", 4: "unknown",
                  5: "best_available"}


def _enum(enum_type: Any, value: Any, table: dict[int, str]) -> Any | None:
    name = table.get(value, "unknown") if isinstance(value, int) and not isinstance(value, bool) else str(value)
    return getattr(enum_type, name.upper(), None) if name not in ("unknown", "") else None


def _from_duration(node: Any):
    from rclpy.duration import Duration

    if not isinstance(node, dict):
        return Duration()
    sec, nsec = int(node.get("sec", 0)), int(node.get("nsec", 0))
    if sec >= _FOXY_INFINITE_SEC:  # infinite (any of its spellings): leave unspecified
        return Duration()
    return Duration(seconds=sec, nanoseconds=nsec)


def qos_profiles_from_yaml(text: str) -> list:
    """rclpy QoSProfiles of an ``offered_qos_profiles`` string (version 9 names or version <= 8 integers).

    Unknown or missing policies keep rclpy's defaults; KEEP_LAST with depth 0 (what
    discovery reports for history) gets depth 10. Raises ValueError for text that is not
    such a YAML sequence.
    """
    import yaml
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    if not text or not text.strip():
        return []
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"offered_qos_profiles is not YAML: {err}") from None
    if not isinstance(doc, list) or not all(isinstance(p, dict) for p in doc):
        raise ValueError(f"offered_qos_profiles: expected a YAML sequence of mappings, got {type(doc).__name__}")
    out = []
    for entry in doc:
        history = _enum(HistoryPolicy, entry.get("history"), _HISTORY_V8)
        if history in (None, HistoryPolicy.SYSTEM_DEFAULT):
            history = HistoryPolicy.KEEP_LAST
        depth = int(entry.get("depth") or 0)
        if history == HistoryPolicy.KEEP_LAST and depth <= 0:
            depth = 10
        profile = QoSProfile(history=history, depth=depth)
        reliability = _enum(ReliabilityPolicy, entry.get("reliability"), _RELIABILITY_V8)
        if reliability is not None:
            profile.reliability = reliability
        durability = _enum(DurabilityPolicy, entry.get("durability"), _DURABILITY_V8)
        if durability is not None:
            profile.durability = durability
        liveliness = _enum(LivelinessPolicy, entry.get("liveliness"), _LIVELINESS_V8)
        if liveliness is not None:
            profile.liveliness = liveliness
        profile.deadline = _from_duration(entry.get("deadline"))
        profile.lifespan = _from_duration(entry.get("lifespan"))
        profile.liveliness_lease_duration = _from_duration(entry.get("liveliness_lease_duration"))
        profile.avoid_ros_namespace_conventions = bool(entry.get("avoid_ros_namespace_conventions", False))
        out.append(profile)
    return out
