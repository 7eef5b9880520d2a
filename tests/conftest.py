"""Fixtures of every test folder: the presets, a ROS environment of its own per test, node processes and
in-process nodes (helpers in tests/support.py)."""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.support import DDS_SETTINGS, PAPER, AnalysisProbe, AnalysisProcess, Probe, SimProcess, clean_up, plain_env

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def ros_env(tmp_path, monkeypatch) -> dict[str, Any]:
    """A fresh random domain for this test; the environment for the child and for this process."""
    domain = random.randint(1, 200)
    logs = tmp_path / "ros_log"
    logs.mkdir()
    settings = {
        **DDS_SETTINGS,
        "ROS_LOG_DIR": str(logs),
        "RCUTILS_COLORIZED_OUTPUT": "0",
    }
    for key, value in settings.items():
        monkeypatch.setenv(key, value)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return {"domain": domain, "env": env, "logs": tmp_path}


@pytest.fixture
def launch(ros_env):
    """launch(*ros_args, clock=False) -> (SimProcess, Probe); both are cleaned up after the test."""
    started: list[Any] = []

    def start(*args: str, clock: bool = False, command: list[str] | None = None,
              env: dict[str, str] | None = None) -> tuple[SimProcess, Probe]:
        probe = Probe(ros_env["domain"])
        started.append(probe)
        probe.subscribe(clock=clock)
        sim = SimProcess(env or ros_env["env"], ros_env["logs"], list(args), command)
        started.append(sim)
        return sim, probe

    yield start
    clean_up(started)


@pytest.fixture
def make_inprocess(tmp_path, monkeypatch):
    """make_inprocess(NodeClass, **parameters) -> a node in this process, in a context of its own, whose
    /diagnostics publications are kept in node.diagnostics instead; closed and destroyed after the test."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "log"))
    for key, value in DDS_SETTINGS.items():
        monkeypatch.setenv(key, value)
    context = Context()
    rclpy.init(context=context, domain_id=random.randint(1, 200))
    made = []

    def make(node_class, **overrides):
        node = node_class(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        node.diagnostics = []
        node._diag_pub.publish = node.diagnostics.append
        made.append(node)
        return node

    yield make
    for node in made:
        node.close()
        node.destroy_node()
    rclpy.try_shutdown(context=context)


@pytest.fixture
def nodes(ros_env):
    """nodes(sim_args, analysis_args, recorder_args=None) -> (sim, analysis, probe); with recorder_args a
    recorder_node too (probe.recorder), started before the source; all cleaned up after the test."""
    started: list[Any] = []

    def start(sim_args=(), analysis_args=(), recorder_args=None) -> tuple[SimProcess, AnalysisProcess, AnalysisProbe]:
        probe = AnalysisProbe(ros_env["domain"])
        started.append(probe)
        probe.subscribe()
        probe.subscribe_analysis()
        if recorder_args is not None:
            probe.recorder = AnalysisProcess(ros_env["env"], ros_env["logs"], list(recorder_args), "recorder_node")
            started.append(probe.recorder)
        sim = SimProcess(ros_env["env"], ros_env["logs"], list(sim_args))
        started.append(sim)
        analysis = AnalysisProcess(ros_env["env"], ros_env["logs"], list(analysis_args))
        started.append(analysis)
        probe.procs = [sim, analysis] + ([probe.recorder] if probe.recorder else [])
        return sim, analysis, probe

    yield start
    clean_up(started)


@pytest.fixture
def env(tmp_path) -> dict[str, str]:
    return plain_env(tmp_path)


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return PAPER
