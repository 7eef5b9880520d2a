"""Schema text, type hash and QoS metadata, against the installed .msg/.json files and mcap_ros2's parser."""

from __future__ import annotations

import json
import re

import pytest
import yaml

from gear_dynamics_ros.recording.errors import RecordingError
from gear_dynamics_ros.recording.schemas import (
    message_class,
    message_definition,
    offered_qos_profiles,
    package_share_directory,
    qos_profiles_from_yaml,
    type_hash,
)
from tests.support import DIAGNOSTICS, FLOAT_ARRAY, diagnostics, float_array, serialize

SEP = "=" * 80


def sections(text: str) -> dict[str, str]:
    """{'': root text, 'pkg/Type': text} split at the rosbag2 delimiter."""
    parts = text.split("\n" + SEP + "\n")
    out = {"": parts[0]}
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        assert head.startswith("MSG: "), head
        out[head[5:]] = body
    return out


def msg_text(package: str, name: str) -> str:
    return (package_share_directory(package) / "msg" / f"{name}.msg").read_text()


def test_float64multiarray_definition():
    text = message_definition(FLOAT_ARRAY)
    assert text.startswith(msg_text("std_msgs", "Float64MultiArray"))
    parts = sections(text)
    assert set(parts) == {"", "std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension"}
    assert parts["std_msgs/MultiArrayLayout"] == msg_text("std_msgs", "MultiArrayLayout")
    assert parts["std_msgs/MultiArrayDimension"] == msg_text("std_msgs", "MultiArrayDimension")
    # depth first, as rosbag2's LocalMessageDefinitionSource writes it
    assert text.index("MSG: std_msgs/MultiArrayLayout") < text.index("MSG: std_msgs/MultiArrayDimension")


def test_diagnostic_array_definition_has_every_dependency_once():
    text = message_definition(DIAGNOSTICS)
    parts = sections(text)
    assert set(parts) == {"", "std_msgs/Header", "builtin_interfaces/Time", "diagnostic_msgs/DiagnosticStatus",
                          "diagnostic_msgs/KeyValue"}
    assert len(re.findall(r"^MSG: ", text, flags=re.MULTILINE)) == 4
    # each level's dependencies in sorted order
    assert text.index("MSG: diagnostic_msgs/DiagnosticStatus") < text.index("MSG: std_msgs/Header")


@pytest.mark.parametrize("type_name,make", [(FLOAT_ARRAY, float_array), (DIAGNOSTICS, diagnostics)])
def test_mcap_ros2_decodes_rclpy_bytes_with_our_schema(type_name, make):
    from mcap_ros2._dynamic import generate_dynamic

    decoders = generate_dynamic(type_name, message_definition(type_name))
    decoded = decoders[type_name](serialize(make(7)))
    if type_name == FLOAT_ARRAY:
        assert list(decoded.data) == [float(7 + k) for k in range(64)]
        assert decoded.layout.dim[0].label == "samples"
    else:
        assert decoded.header.frame_id == "frame 7"
        assert decoded.status[0].values[0].value == "7"
        assert decoded.status[0].message == "µ-test"


def test_type_hash_from_json():
    doc = json.loads((package_share_directory("std_msgs") / "msg" / "Float64MultiArray.json").read_text())
    expected = next(e["hash_string"] for e in doc["type_hashes"] if e["type_name"] == FLOAT_ARRAY)
    assert type_hash(FLOAT_ARRAY) == expected
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", type_hash(DIAGNOSTICS))
    assert type_hash("std_msgs/Float64MultiArray") == expected  # the short form too


def test_qos_yaml_as_rosbag2_jazzy_writes_it():
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    text = offered_qos_profiles(latched)
    assert text.splitlines() == [
        "- history: keep_last", "  depth: 1", "  reliability: reliable", "  durability: transient_local",
        "  deadline:", "    sec: 9223372036", "    nsec: 854775807",
        "  lifespan:", "    sec: 9223372036", "    nsec: 854775807",
        "  liveliness: automatic",
        "  liveliness_lease_duration:", "    sec: 9223372036", "    nsec: 854775807",
        "  avoid_ros_namespace_conventions: false",
    ]
    assert not text.endswith("\n")
    doc = yaml.safe_load(text)
    assert isinstance(doc, list) and doc[0]["durability"] == "transient_local"

    best = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, lifespan=Duration(seconds=10))
    back = qos_profiles_from_yaml(offered_qos_profiles([best, latched]))
    assert [p.reliability for p in back] == [ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE]
    assert back[0].depth == 5 and back[0].lifespan.nanoseconds == 10 * 10**9
    assert back[1].durability == DurabilityPolicy.TRANSIENT_LOCAL and back[1].deadline.nanoseconds == 0


def test_qos_yaml_of_older_rosbag2_integer_enums():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    v8 = ("- history: 3\n  depth: 0\n  reliability: 2\n  durability: 1\n  deadline:\n    sec: 9223372036\n"
          "    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n"
          "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
          "  avoid_ros_namespace_conventions: false")
    (p,) = qos_profiles_from_yaml(v8)
    assert p.reliability == ReliabilityPolicy.BEST_EFFORT and p.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert p.history == HistoryPolicy.KEEP_LAST and p.depth == 10
    with pytest.raises(ValueError, match="sequence"):
        qos_profiles_from_yaml("just text")


def test_unknown_types_are_clear_errors():
    with pytest.raises(RecordingError, match="'nonexistent_msgs' is not installed"):
        message_definition("nonexistent_msgs/msg/Thing")
    with pytest.raises(RecordingError, match="std_msgs/msg/NoSuchType"):
        message_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(RecordingError, match="not a ROS 2 type name"):
        message_definition("Float64MultiArray")
    with pytest.raises(RecordingError, match="is not installed"):
        message_class("nonexistent_msgs/msg/Thing")
    assert message_class(FLOAT_ARRAY).__name__ == "Float64MultiArray"
