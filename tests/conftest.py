"""Shared fixtures: presets and the independent reference model."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "paper.yaml"
PHYSICAL = ROOT / "config" / "physical.yaml"

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return PAPER
