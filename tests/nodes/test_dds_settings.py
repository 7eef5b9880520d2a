"""The suite's DDS settings (tests/fastdds_loopback_udp.xml): nodes talk over loopback UDP, no shared memory."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gear_dynamics_ros.nodes.live import discovery_profile
from tests.support import PROFILE

SHM = Path("/dev/shm")


def fast_dds_files() -> set[str]:
    return {name for name in os.listdir(SHM) if name.startswith("fastrtps_")} if SHM.is_dir() else set()


def discovery_config(path: Path) -> str:
    found = ET.parse(path).getroot().findall(".//{*}discovery_config")
    assert len(found) == 1, path
    return ET.canonicalize(ET.tostring(found[0]), strip_text=True)


def test_the_suite_profile_keeps_the_shipped_discovery_settings():
    """The suite's profile copies config/fastdds_fast_discovery.xml's announcements (Fast DDS 2.x profiles do not
    include one another): the copy must not drift from what users run."""
    assert discovery_config(PROFILE) == discovery_config(discovery_profile())


@pytest.mark.ros
@pytest.mark.skipif(not SHM.is_dir(), reason="no /dev/shm")
def test_a_node_and_a_probe_exchange_samples_without_shared_memory(launch):
    before = fast_dds_files()
    sim, probe = launch()
    probe.wait_matched(sim, ("samples",))
    probe.spin_until(lambda: len(probe.samples) > 20, 30, "samples", sim)
    # Fast DDS's shared-memory transport makes a segment per participant and a file per port it listens on
    assert fast_dds_files() - before == set()
    assert sim.stop() == 0
