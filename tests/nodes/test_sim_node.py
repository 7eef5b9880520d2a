"""sim_node over real DDS: sim_node in a subprocess, an rclpy probe in this process."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest

pytestmark = pytest.mark.ros

RATE = 51200.0
MATCH_TIMEOUT_S = 30.0  # as in conftest: discovery on a loaded machine
CHANNELS = [
    "x_s1p1", "x_s1p2", "x_s1p3", "x_r1p1", "x_r1p2", "x_r1p3",
    "x_s2p1", "x_s2p2", "x_s2p3", "x_s2p4", "x_r2p1", "x_r2p2", "x_r2p3", "x_r2p4", "x_c1s2",
]
R1P1 = CHANNELS.index("x_r1p1")
ZS, ZR = 14, 64


def mesh_frequency(speed: float) -> float:
    """Stage-1 mesh frequency in Hz for a sun-1 speed in rad/s."""
    return speed * ZS * ZR / (ZS + ZR) / (2 * math.pi)


def check_contiguous(t: np.ndarray) -> None:
    """Every t is k / rate for consecutive integers k (to 1e-12 relative): uniform, no gaps."""
    k = np.rint(t * RATE)
    assert np.all(np.diff(k) == 1), f"gaps or repeats at sample(s) {np.flatnonzero(np.diff(k) != 1)[:5]}"
    np.testing.assert_allclose(t, k / RATE, rtol=1e-12, atol=0)
    # differences of doubles near t ~ 1 s carry ulp(t) / dt ~ 1e-11 of rounding, hence 1e-9 here
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=1e-9, atol=0)


def float_value(d: dict[str, str], key: str) -> float:
    return float(d[key])


def test_uniform_samples_and_description(launch, record_property):
    sim, probe = launch()
    probe.wait_matched(sim)
    desc = probe.spin_until(lambda: probe.descriptions and probe.descriptions[-1], MATCH_TIMEOUT_S,
                            "the latched description", sim)
    assert desc["columns"] == ["t"] + CHANNELS + ["xdot_" + c for c in CHANNELS]
    assert desc["poincare_columns"] == ["t", "tau"] + CHANNELS + ["xdot_" + c for c in CHANNELS]
    assert desc["sample_rate_hz"] == RATE
    assert desc["nominal_clearance_m"] == 5.0e-6
    assert desc["w_d_rad_s"] == pytest.approx(33848.918, rel=1e-6)
    assert desc["units"]["t"] == "s"
    assert desc["parameters"]["xi"] == 0.1 and desc["parameters"]["omega_m"] == 1.06
    assert desc["parameters"]["input_speed"] == pytest.approx(3123.469352, rel=1e-8)
    assert "x_m" in desc["si"] and "t_s" in desc["si"]

    probe.spin_until(lambda: probe.sample_count() >= 2 * RATE, 30, "2 s of samples", sim)
    assert all(layout == [("samples", layout[0][1]), ("channels", 31)] for layout in probe.layouts)
    t, x, xdot = probe.all_samples()
    check_contiguous(t)
    assert x.shape == (len(t), 15) and xdot.shape == (len(t), 15)
    assert np.isfinite(x).all() and np.isfinite(xdot).all()

    # Poincare events: t = tau / w_d, one per stage-1 mesh period (2 pi / omega_m in tau)
    probe.spin_until(lambda: len(probe.poincare) > 10, 10, "Poincare events", sim)
    pt, ptau, px, pxd = probe.all_poincare()
    np.testing.assert_allclose(pt, ptau / desc["w_d_rad_s"], rtol=1e-12)
    np.testing.assert_allclose(np.diff(ptau), 2 * math.pi / 1.06, rtol=1e-6)
    assert px.shape == pxd.shape == (len(pt), 15)

    diag = probe.wait_diagnostics(lambda d: int(d["batches"]) > 100, sim, "diagnostics after 100 batches")
    for key in ("real_time_factor", "samples_behind", "late_batches", "dropped_samples", "xi", "omega_m",
                "input_speed_rad_s", "backlash", "integrator_step_tau", "last_refused_input", "restarts"):
        assert key in diag
    assert float_value(diag, "integrator_step_tau") == pytest.approx(0.6611116795 / 3, rel=1e-8)
    for key in ("real_time_factor", "compute_share", "process_cpu_share", "late_batches", "dropped_samples"):
        record_property(key, diag[key])
        print(f"{key} = {diag[key]}")
    assert sim.alive()


def test_speed_moves_mesh_frequency_peak(launch):
    before_speed, after_speed = 1000.0, 600.0
    sim, probe = launch("-p", f"input_speed:={before_speed}")
    from std_msgs.msg import Float64

    pub = probe.node.create_publisher(Float64, "/speed", 10)
    probe.wait_matched(sim)
    probe.wait_subscribed(pub, sim)
    desc = probe.spin_until(lambda: probe.descriptions and probe.descriptions[-1], MATCH_TIMEOUT_S,
                            "the description", sim)
    assert desc["parameters"]["input_speed"] == pytest.approx(before_speed, rel=1e-12)
    n = int(RATE)  # 1 s: 1 Hz bins
    probe.spin_until(lambda: probe.sample_count() >= n, 30, "1 s of samples", sim)
    _, x_before, _ = probe.all_samples()

    pub.publish(Float64(data=after_speed))
    diag = probe.wait_diagnostics(lambda d: float_value(d, "input_speed_rad_s") == pytest.approx(after_speed),
                                  sim, "the new speed on /diagnostics")
    changed = float_value(diag, "simulated_time_s") + 0.05  # all samples after this are at the new speed
    probe.spin_until(lambda: probe.samples[-1][0][-1] > changed + 1.0 + 1.0 / RATE, 30, "1 s at the new speed", sim)
    t, x, _ = probe.all_samples()
    check_contiguous(t)
    after = x[t > changed][:n, R1P1]
    for segment, speed in ((x_before[:n, R1P1], before_speed), (after, after_speed)):
        spectrum = np.abs(np.fft.rfft(segment - segment.mean()))
        freqs = np.fft.rfftfreq(n, 1.0 / RATE)
        peak = freqs[np.argmax(spectrum)]
        assert abs(peak - mesh_frequency(speed)) <= RATE / n, (speed, peak, mesh_frequency(speed))


def test_damping_scatters_and_collapses_poincare_section(launch):
    from std_msgs.msg import Float64

    sim, probe = launch()  # omega_m = 1.06, xi = 0.1 from the preset
    pub = probe.node.create_publisher(Float64, "/damping", 10)
    probe.wait_matched(sim, ("poincare", "diagnostics"))
    probe.wait_subscribed(pub, sim)

    def events_after(t0: float, skip: int, count: int) -> np.ndarray:
        def ready():
            if not probe.poincare:
                return None
            pt, _, px, _ = probe.all_poincare()
            sel = px[pt > t0, R1P1]
            return (sel[skip : skip + count],) if len(sel) >= skip + count else None

        return probe.spin_until(ready, 30, f"{skip + count} Poincare events after t = {t0:.3f} s", sim)[0]

    def set_damping(xi: float) -> float:
        pub.publish(Float64(data=xi))
        diag = probe.wait_diagnostics(lambda d: float_value(d, "xi") == xi, sim, f"xi = {xi} on /diagnostics")
        return float_value(diag, "simulated_time_s")

    # from the initial state (after the preset's transient) xi = 0.1 gives period-1 motion: one point
    assert np.ptp(events_after(0.0, 0, 300)) < 1e-3

    scattered = events_after(set_damping(0.03), 300, 500)
    assert np.ptp(scattered) > 0.5, np.ptp(scattered)
    assert len(np.unique(np.round(scattered, 3))) > 100  # not a few-point periodic orbit

    # at omega_m = 1.06, xi = 0.1 is bistable: besides the period-1 point there is a scattered
    # attractor (spread ~0.47) that 0.03 -> 0.1 reaches about 3 times in 4 (depending on the
    # instant of the switch). Through xi = 0.2 (unique period-1 attractor) the period-1 branch
    # is followed down to 0.1, deterministically.
    set_damping(0.2)
    collapsed = events_after(set_damping(0.1), 300, 300)
    assert np.ptp(collapsed) < 1e-3, np.ptp(collapsed)


def test_bad_inputs_are_refused(launch):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from std_msgs.msg import Float64

    sim, probe = launch()
    speed = probe.node.create_publisher(Float64, "/speed", 10)
    damping = probe.node.create_publisher(Float64, "/damping", 10)
    probe.wait_matched(sim)
    probe.wait_subscribed(speed, sim)
    probe.wait_subscribed(damping, sim)

    speed.publish(Float64(data=math.nan))
    diag = probe.wait_diagnostics(lambda d: "'speed'" in d["last_refused_input"], sim, "the refused speed")
    assert "nan" in diag["last_refused_input"] and "allowed" in diag["last_refused_input"]
    assert diag["level"] == b"\x01"  # WARN

    damping.publish(Float64(data=-0.5))
    diag = probe.wait_diagnostics(lambda d: "'damping'" in d["last_refused_input"], sim, "the refused damping")
    assert "-0.5" in diag["last_refused_input"] and "[0, 2]" in diag["last_refused_input"]

    def set_parameters(name: str, value: ParameterValue):
        client = probe.node.create_client(SetParameters, "/sim_node/set_parameters")
        probe.spin_until(client.service_is_ready, MATCH_TIMEOUT_S, "/sim_node/set_parameters", sim)
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)]))
        probe.spin_until(future.done, 15, "the set_parameters response", sim)
        return future.result().results[0]

    result = set_parameters("xi", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))
    assert not result.successful and "-1.0" in result.reason
    diag = probe.wait_diagnostics(lambda d: "xi = -1.0" in d["last_refused_input"], sim, "the refused xi = -1")
    assert "allowed" in diag["last_refused_input"]

    # structural parameters are read-only; the reason says so
    result = set_parameters("planets", ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                                                      integer_array_value=[3, 3]))
    assert not result.successful and "read-only" in result.reason

    # nothing changed and the simulation runs on
    assert sim.alive()
    count = len(probe.samples)
    probe.spin_until(lambda: len(probe.samples) > count + 20, 15, "samples after the refusals", sim)
    diag = probe.wait_diagnostics(lambda d: True, sim, "diagnostics")
    assert float_value(diag, "xi") == 0.1 and float_value(diag, "omega_m") == 1.06
    assert int(diag["refused_inputs"]) == 4
    client = probe.node.create_client(GetParameters, "/sim_node/get_parameters")
    probe.spin_until(client.service_is_ready, MATCH_TIMEOUT_S, "/sim_node/get_parameters", sim)
    future = client.call_async(GetParameters.Request(names=["xi", "planets"]))
    probe.spin_until(future.done, 15, "the get_parameters response", sim)
    xi, planets = future.result().values
    assert xi.double_value == 0.1 and list(planets.integer_array_value) == [3, 4]


def test_runtime_parameters(launch):
    """omega_m and input_speed are one value; torque_in rebuilds the stepper and keeps the stream going."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    sim, probe = launch()
    probe.wait_matched(sim)
    setter = probe.node.create_client(SetParameters, "/sim_node/set_parameters")
    getter = probe.node.create_client(GetParameters, "/sim_node/get_parameters")
    probe.spin_until(lambda: setter.service_is_ready() and getter.service_is_ready(), MATCH_TIMEOUT_S,
                     "the parameter services", sim)

    def call(client, request):
        future = client.call_async(request)
        probe.spin_until(future.done, 15, "a parameter service response", sim)
        return future.result()

    def double(name, value):
        return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))

    res = call(setter, SetParameters.Request(parameters=[double("omega_m", 0.5), double("torque_in", 20.0),
                                                         double("backlash", 0.8)]))
    assert all(r.successful for r in res.results), [r.reason for r in res.results]
    values = call(getter, GetParameters.Request(names=["omega_m", "input_speed", "torque_in"])).values
    assert values[0].double_value == 0.5
    assert values[1].double_value == pytest.approx(0.5 * 33848.918 * (ZS + ZR) / (ZS * ZR), rel=1e-6)
    assert values[2].double_value == 20.0

    res = call(setter, SetParameters.Request(parameters=[double("input_speed", 800.0)]))
    assert res.results[0].successful, res.results[0].reason
    values = call(getter, GetParameters.Request(names=["omega_m", "input_speed"])).values
    assert values[1].double_value == 800.0
    assert values[0].double_value == pytest.approx(800.0 * ZS * ZR / (ZS + ZR) / 33848.918, rel=1e-6)

    # omega_m = 0 is refused (the range is [0.001, 20]: a stage that does not turn has no mesh period)
    res = call(setter, SetParameters.Request(parameters=[double("omega_m", 0.0)]))
    assert not res.results[0].successful and "0.001" in res.results[0].reason

    diag = probe.wait_diagnostics(lambda d: float_value(d, "input_speed_rad_s") == pytest.approx(800.0), sim, "speed 800")
    assert float_value(diag, "backlash") == 0.8 and float_value(diag, "torque_in_N_m") == 20.0
    count = probe.sample_count()
    probe.spin_until(lambda: probe.sample_count() > count + RATE / 2, 30, "samples after the changes", sim)
    t, x, _ = probe.all_samples()
    check_contiguous(t)  # the rebuild kept time running
    assert np.isfinite(x).all()
    desc = probe.descriptions[-1]
    assert desc["parameters"]["torque_in"] == 20.0 and desc["parameters"]["input_speed"] == 800.0

    # with a ramp limit of 100 rad/s^2 the speed moves from 800 to 300 rad/s over 5 s of simulated time
    res = call(setter, SetParameters.Request(parameters=[double("speed_ramp_limit", 100.0), double("input_speed", 300.0)]))
    assert all(r.successful for r in res.results), [r.reason for r in res.results]
    first = probe.wait_diagnostics(lambda d: float_value(d, "input_speed_target_rad_s") == 300.0, sim, "target 300")
    later = probe.wait_diagnostics(lambda d: True, sim, "the next diagnostics")
    speeds = [float_value(d, "input_speed_rad_s") for d in (first, later)]
    assert 300.0 < speeds[1] < speeds[0] <= 800.0, speeds
    rate = (speeds[0] - speeds[1]) / (float_value(later, "simulated_time_s") - float_value(first, "simulated_time_s"))
    assert rate == pytest.approx(100.0, rel=0.05)  # per-batch steps: within a batch of the nominal slope


def test_not_realtime_publishes_clock(launch):
    sim, probe = launch("-p", "realtime:=false", clock=True)
    probe.wait_matched(sim, ("samples", "clock", "diagnostics"))
    probe.spin_until(lambda: probe.sample_count() >= 2 * RATE and len(probe.clock) > 10, 30, "2 s and /clock", sim)
    t, _, _ = probe.all_samples()
    check_contiguous(t)
    assert {len(s[0]) for s in probe.samples} == {512}  # fixed samples per batch
    # /clock carries the time of each batch's last sample
    last = np.array([s[0][-1] for s in probe.samples])
    assert all(np.min(np.abs(last - c)) < 2e-9 for c in probe.clock[:50])
    diag = probe.wait_diagnostics(lambda d: float_value(d, "real_time_factor") > 0, sim, "diagnostics")
    print(f"realtime: false, real-time factor {diag['real_time_factor']}, cpu {diag['process_cpu_share']}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_ends_cleanly(launch, sig):
    sim, probe = launch()
    probe.wait_matched(sim, ("samples",))
    probe.spin_until(lambda: len(probe.samples) > 5, 30, "samples", sim)
    assert sim.stop(sig) == 0
    stderr = sim.stderr()
    assert "Traceback" not in stderr, stderr


def test_sigusr1_prints_the_stacks_and_the_node_goes_on(launch):
    sim, probe = launch()
    probe.wait_matched(sim, ("samples",))
    probe.spin_until(lambda: len(probe.samples) > 5, 30, "samples", sim)
    sim.proc.send_signal(signal.SIGUSR1)
    before = len(probe.samples)
    probe.spin_until(lambda: len(probe.samples) > before + 50, 30, "samples after SIGUSR1", sim)
    stderr = sim.stderr()
    assert "most recent call first" in stderr and "sim_node.py" in stderr and "in run_until_signal" in stderr, stderr
    assert "Traceback" not in stderr
    assert sim.stop() == 0


def test_backlog_is_reported_and_dropped(launch):
    """With 66 RK4 steps per sample (max_step 0.01) no machine keeps up: WARN, backlog dropped, stream contiguous."""
    sim, probe = launch("-p", "max_step:=0.01", "-p", "max_backlog:=0.1")
    probe.wait_matched(sim)
    diag = probe.wait_diagnostics(lambda d: int(d["skips"]) > 0, sim, "a skip on /diagnostics", timeout=30)
    assert int(diag["dropped_samples"]) > 0
    assert diag["level"] == b"\x01" and "cannot keep up" in diag["message"]
    assert float_value(diag, "real_time_factor") < 1.0
    t, _, _ = probe.all_samples()
    check_contiguous(t)  # the schedule skipped ahead; simulated time did not jump
    assert sim.stop(signal.SIGTERM) == 0
    assert "cannot keep up" in sim.stderr()
