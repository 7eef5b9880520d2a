"""/diagnostics for the package's nodes: one status shape, one process CPU-share meter."""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

HARDWARE_ID = "gear_dynamics_ros"


def make_status(node_name: str, what: str, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticStatus:
    """A status named '<node>: <what>' with its values as strings."""
    return DiagnosticStatus(level=level, name=f"{node_name}: {what}", message=message, hardware_id=HARDWARE_ID,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def namespaced_name(namespace: str, node_name: str = "sim_node") -> str:
    """A node's name in its /diagnostics statuses: 'sim_node', or 'gearbox_01/sim_node' in a namespace (a fleet's
    gearboxes all report on /diagnostics, so the namespace tells them apart)."""
    ns = namespace.strip("/")
    return f"{ns}/{node_name}" if ns else node_name


def sim_status_name(namespace: str, what: str = "simulation") -> str:
    """The name of the status of the sim_node in that namespace: 'sim_node: simulation', ..."""
    return f"{namespaced_name(namespace)}: {what}"


def diagnostic_array(node: Any, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """The statuses stamped with the node's clock."""
    array = DiagnosticArray(status=statuses)
    array.header.stamp = node.get_clock().now().to_msg()
    return array


class CpuShare:
    """This process's CPU time per wall second since the previous reading (1.0 = one core)."""

    def __init__(self) -> None:
        self._mark = (time.monotonic(), time.process_time())

    def read(self) -> float:
        now, cpu = time.monotonic(), time.process_time()
        wall0, cpu0 = self._mark
        self._mark = (now, cpu)
        return (cpu - cpu0) / max(now - wall0, 1e-9)
