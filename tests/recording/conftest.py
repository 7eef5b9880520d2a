"""Helpers for the recording tests: real rclpy-serialized messages, subprocess runners.

The ROS fixtures (random ROS_DOMAIN_ID, localhost discovery, fast Fast DDS announcements,
ROS_LOG_DIR in tmp_path) are those of tests/nodes/conftest.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.nodes.conftest import MATCH_TIMEOUT_S, PROFILE, ROOT, Probe, SimProcess, ros_env  # noqa: F401

FLOAT_ARRAY = "std_msgs/msg/Float64MultiArray"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"


def float_array(i: int, n: int = 64):
    """A Float64MultiArray whose values encode i (values i, i + 1, ...), with a layout."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="samples", size=n, stride=n)]
    msg.data = [float(i + k) for k in range(n)]
    return msg


def diagnostics(i: int):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = i, 17
    msg.header.frame_id = f"frame {i}"
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name=f"status {i}", message="µ-test",
                                   hardware_id="hw", values=[KeyValue(key="i", value=str(i))])]
    return msg


def serialize(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def plain_env(tmp_path: Path) -> dict[str, str]:
    """Environment for a child process that needs rclpy but no DDS."""
    env = dict(os.environ)
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_python(code: str, env: dict[str, str], timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], check=False, cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout, **kwargs)


@pytest.fixture
def env(tmp_path) -> dict[str, str]:
    return plain_env(tmp_path)
