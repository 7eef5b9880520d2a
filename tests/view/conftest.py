"""Fixtures of the view tests: sim_node (and analysis_node) from tests/conftest.py, view_node as a
process of its own on a port the system picks (port:=0; the URL is read from its log), and a Foxglove protocol
client on 127.0.0.1."""

from __future__ import annotations

import re
import time
from typing import Any

import pytest

from tests.support import AnalysisProcess

from .client import FoxgloveClient

URL_LINE = re.compile(r"serving the Foxglove WebSocket protocol at (ws://127\.0\.0\.1:\d+)")


def wait_for_url(proc: AnalysisProcess, timeout: float = 60.0) -> str:
    """The URL view_node logs once it listens."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = URL_LINE.search(proc.stderr())
        if found:
            return found.group(1)
        if not proc.alive():
            raise AssertionError(f"view_node exited ({proc.proc.returncode}):\n{proc.stderr()[-3000:]}")
        time.sleep(0.1)
    raise AssertionError(f"view_node logged no URL within {timeout:g} s:\n{proc.stderr()[-3000:]}")


@pytest.fixture
def view(ros_env):
    """view(*ros_args) -> (view_node process, its URL); the process and any clients are ended after the test."""
    started: list[Any] = []

    def start(*args: str) -> tuple[AnalysisProcess, str]:
        proc = AnalysisProcess(ros_env["env"], ros_env["logs"], ["-p", "port:=0", *args], node="view_node")
        started.append(proc)
        return proc, wait_for_url(proc)

    yield start
    for proc in started:
        proc.kill()


@pytest.fixture
def clients():
    """clients(url) -> a connected FoxgloveClient, closed after the test."""
    made: list[FoxgloveClient] = []

    def make(url: str) -> FoxgloveClient:
        made.append(FoxgloveClient(url))
        return made[-1]

    yield make
    for client in made:
        client.close()
