"""Shared fixtures: presets and the independent reference model."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "paper.yaml"
PHYSICAL = ROOT / "config" / "physical.yaml"
#: the paper train's channels in the paper's order, as the issue names them (not taken from the code)
PAPER_CHANNELS = [
    "x_s1p1", "x_s1p2", "x_s1p3", "x_r1p1", "x_r1p2", "x_r1p3", "x_s2p1", "x_s2p2", "x_s2p3", "x_s2p4",
    "x_r2p1", "x_r2p2", "x_r2p3", "x_r2p4", "x_c1s2",
]

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return PAPER
