"""sim_node's physical outputs over real DDS: forces, SI displacements, accelerometers, tachometer, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.support import MATCH_TIMEOUT_S

pytestmark = pytest.mark.ros


def subscribe_sensor(probe):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from gear_dynamics_ros.nodes import messages

    got = {name: [] for name in messages.SENSOR_UNITS}
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    for name in got:
        probe.subs[name] = probe.node.create_subscription(
            Float64MultiArray, "/" + name, lambda m, n=name: got[n].append(messages.decode_rows(m).copy()), qos)
    return got


def test_physical_topics_share_the_sample_times(launch):
    sim, probe = launch()
    got = subscribe_sensor(probe)
    probe.wait_matched(sim, subs=("samples", "description", *got))
    probe.spin_until(lambda: probe.sample_count() > 20000 and all(sum(len(a) for a in got[n]) > 20000 for n in
                                                                  ("accelerometer", "mesh_physical")),
                     MATCH_TIMEOUT_S, "20000 samples and rows of every sensor topic", sim)
    t, x, _ = probe.all_samples()
    phys = np.concatenate(got["mesh_physical"])
    assert phys.shape[1] == 1 + 15 + 15
    common = np.intersect1d(t, phys[:, 0])
    assert len(common) > 10000
    i, j = np.searchsorted(t, common), np.searchsorted(phys[:, 0], common)
    assert np.allclose(phys[j, 16:], x[i] * 5e-6, rtol=1e-12, atol=0)
    # the shaft force is K b_c xbar (no clearance, no damping in the paper)
    assert np.allclose(phys[j, 15], 1e9 * 5e-6 * x[i, 14], rtol=1e-12)
    acc = np.concatenate(got["accelerometer"])
    assert acc.shape[1] == 4 and np.isfinite(acc).all() and np.std(acc[:, 1]) > 0
    assert np.all((acc[:, 3] >= 0) & (acc[:, 3] < 2 * math.pi))
    pulses = np.concatenate(got["tachometer/pulses"])[:, 0]
    speed = 1.06 * 33848.918 * (14 + 64) / (14 * 64)
    assert np.allclose(np.diff(pulses), 2 * math.pi / speed, rtol=1e-6)
    desc = probe.descriptions[-1]
    assert desc["sensor_topics"]["accelerometer"]["columns"] == ["t", "a_stage1", "a_stage2", "input_shaft_angle"]
    assert desc["sensor_topics"]["mesh_physical"]["columns"][1] == "f_s1p1"
    assert sim.stop() == 0


def test_fault_severity_changes_while_running(launch):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    sim, probe = launch("-p", "fault_gear:=sun")
    probe.wait_matched(sim)
    client = probe.node.create_client(SetParameters, "/sim_node/set_parameters")
    probe.spin_until(lambda: client.service_is_ready(), MATCH_TIMEOUT_S, "set_parameters service", sim)

    def set_double(name, value):
        req = SetParameters.Request(parameters=[ParameterMsg(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        fut = client.call_async(req)
        probe.spin_until(lambda: fut.done(), MATCH_TIMEOUT_S, f"set {name}", sim)
        return fut.result().results[0]

    assert set_double("fault_severity", 0.5).successful
    cond = probe.spin_until(
        lambda: next((d for d in reversed(probe.diagnostics) if d.get("fault_severity") == "0.5"), None),
        MATCH_TIMEOUT_S, "condition status with the new severity", sim)
    assert float(cond["kurtosis"]) > 0 and cond["fault_gear"] == "sun"
    refused = set_double("fault_severity", 2.0)
    assert not refused.successful and "fault_severity" in refused.reason
    assert sim.alive()
    assert sim.stop() == 0
