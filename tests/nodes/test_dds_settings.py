"""The suite's DDS settings (tests/fastdds_loopback_udp.xml): nodes talk over loopback UDP, no shared memory."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

SHM = Path("/dev/shm")


def fast_dds_files() -> set[str]:
    return {name for name in os.listdir(SHM) if name.startswith("fastrtps_")} if SHM.is_dir() else set()


@pytest.mark.skipif(not SHM.is_dir(), reason="no /dev/shm")
def test_a_node_and_a_probe_exchange_samples_without_shared_memory(launch):
    before = fast_dds_files()
    sim, probe = launch()
    probe.wait_matched(sim, ("samples",))
    probe.spin_until(lambda: len(probe.samples) > 20, 30, "samples", sim)
    # Fast DDS's shared-memory transport makes a segment per participant and a file per port it listens on
    assert fast_dds_files() - before == set()
    assert sim.stop() == 0
