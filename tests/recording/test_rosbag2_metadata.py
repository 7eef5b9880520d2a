"""The ``rosbag2`` Metadata record of every finished and recovered file, read back with mcap's own reader and
checked against the file's own Statistics, channels and schemas.

The layout followed is rosbag2 Jazzy's MCAP storage (rosbag2_storage_mcap/src/mcap_storage.cpp,
``update_metadata`` writes it and ``read_metadata`` reads it back; the YAML is BagMetadata as encoded
by rosbag2_storage/include/rosbag2_storage/yaml.hpp, version 9).
"""

from __future__ import annotations

from pathlib import Path

import yaml

from gear_dynamics_ros.recording.reader import recover
from gear_dynamics_ros.recording.writer import McapRecorder
from tests.support import DIAGNOSTICS, FLOAT_ARRAY, diagnostics, float_array, serialize

T0 = 1_700_000_000_000_000_000
EXPECTED_KEYS = ["version", "storage_identifier", "duration", "starting_time", "message_count",
                 "topics_with_message_count", "compression_format", "compression_mode", "relative_file_paths",
                 "files", "custom_data", "ros_distro"]


def record(tmp_path: Path, **kwargs) -> McapRecorder:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rec = McapRecorder(tmp_path / "rec", chunk_size=4000, **kwargs)
    rec.add_topic("/mesh_displacement", FLOAT_ARRAY, QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    rec.add_topic("/diagnostics", DIAGNOSTICS, QoSProfile(depth=10))
    rec.add_topic("/mesh_displacement/description", "std_msgs/msg/String",
                  QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    rec.write("/mesh_displacement/description", serialize(String(data="{}")), T0, T0)
    for i in range(120):
        rec.write("/mesh_displacement", serialize(float_array(i, 32)), T0 + 10_000_000 * i, T0 + 10_000_000 * i)
        if i % 10 == 0:
            rec.write("/diagnostics", serialize(diagnostics(i)), T0 + 10_000_000 * i + 1, T0 + 10_000_000 * i)
    return rec


def bag_metadata(path: str | Path):
    """(rosbag2 metadata as parsed YAML, Statistics, channels by id, schemas by id) by mcap's reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 1, [m.name for m in records]
    assert list(records[0].metadata) == ["serialized_metadata"]
    return yaml.safe_load(records[0].metadata["serialized_metadata"]), summary.statistics, summary.channels, \
        summary.schemas


def check_against_file(path: str | Path) -> dict:
    doc, stats, channels, schemas = bag_metadata(path)
    assert list(doc) == EXPECTED_KEYS
    assert doc["version"] == 9 and doc["storage_identifier"] == "mcap" and doc["ros_distro"] == "jazzy"
    assert doc["message_count"] == stats.message_count
    assert doc["starting_time"] == {"nanoseconds_since_epoch": stats.message_start_time}
    assert doc["duration"] == {"nanoseconds": stats.message_end_time - stats.message_start_time}
    assert doc["relative_file_paths"] == [Path(path).name]
    by_name = {t["topic_metadata"]["name"]: t for t in doc["topics_with_message_count"]}
    assert sorted(by_name) == sorted(c.topic for c in channels.values())
    for cid, channel in channels.items():
        entry = by_name[channel.topic]
        meta = entry["topic_metadata"]
        assert entry["message_count"] == stats.channel_message_counts.get(cid, 0)
        assert meta["type"] == schemas[channel.schema_id].name
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == channel.metadata["topic_type_hash"]
        assert meta["type_description_hash"].startswith("RIHS01_")
        assert meta["offered_qos_profiles"] == yaml.safe_load(channel.metadata["offered_qos_profiles"])
    return doc


def test_a_finished_file_carries_rosbag2_metadata(tmp_path):
    rec = record(tmp_path)
    rec.close()
    doc = check_against_file(rec.files[0])
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in doc["topics_with_message_count"]}
    assert counts == {"/mesh_displacement": 120, "/diagnostics": 12, "/mesh_displacement/description": 1}
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
           for t in doc["topics_with_message_count"]}
    assert qos["/mesh_displacement/description"]["durability"] == "transient_local"
    assert qos["/mesh_displacement"]["depth"] == 50 and qos["/mesh_displacement"]["reliability"] == "reliable"


def test_every_split_file_carries_its_own(tmp_path):
    rec = record(tmp_path, split_size_bytes=20_000, compression="none")
    rec.close()
    assert len(rec.files) > 2
    total = sum(check_against_file(f)["message_count"] for f in rec.files)
    copies = len(rec.files) - 1  # each later file starts with a copy of the latched description
    assert total == 120 + 12 + 1 + copies


def test_a_recovered_file_carries_it_too(tmp_path):
    rec = record(tmp_path, compression="none")
    rec.flush()
    # the file as a recorder killed now leaves it: chunks on disk, no summary (the recorder is never closed)
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(Path(rec.files[0]).read_bytes())
    report = recover(cut)
    assert report.rewritten
    doc = check_against_file(cut)
    assert doc["message_count"] == report.messages == 133

