"""Localised tooth faults and wear: tooth tracking, signatures where theory puts them, severity 0 = healthy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_dynamics_ros.model.parameters import ParameterError, load_parameters
from gear_dynamics_ros.sensor.accelerometer import AccelerometerSpec
from gear_dynamics_ros.sensor.chain import SensorChain
from gear_dynamics_ros.solver.stepper import MeshStepper
from tests.support import PAPER

FS = 51200.0
BASE = ["xi=0.12"]


def stepper(*sets):
    st = MeshStepper(load_parameters([PAPER], BASE + list(sets)))
    st.advance_periods(400)
    return st


def pulse_times(signal: np.ndarray, t: np.ndarray, min_gap: float) -> np.ndarray:
    """Times of the separated peaks of a pulse train (above half its maximum)."""
    level = 0.5 * signal.max()
    idx = np.flatnonzero((signal[1:-1] > level) & (signal[1:-1] >= signal[:-2]) & (signal[1:-1] >= signal[2:])) + 1
    keep = [idx[0]] if len(idx) else []
    for i in idx[1:]:
        if t[i] - t[keep[-1]] > min_gap:
            keep.append(i)
    return t[np.array(keep, dtype=int)]


def test_severity_zero_is_the_healthy_run_exactly():
    healthy = stepper().advance(5000)
    faulty_zero = stepper("fault_gear=sun", "fault_tooth=3", "fault_severity=0.0").advance(5000)
    assert np.array_equal(healthy.x, faulty_zero.x)
    worn_zero = stepper("wear_level=0.0").advance(5000)
    assert np.array_equal(healthy.x, worn_zero.x)


def test_runtime_severity_zero_restores_the_healthy_model():
    st = stepper("fault_gear=ring", "fault_severity=0.3")
    st.fault_severity = 0.0
    assert not st._fault[:, 0].any()


def test_sun_tooth_fault_meets_each_planet_once_per_sun_revolution_relative_to_the_carrier():
    """Impacts at N f_m / Z_s in all (N per Z_s mesh cycles), each planet every Z_s mesh cycles."""
    healthy = stepper()
    faulty = stepper("fault_gear=sun", "fault_tooth=5", "fault_severity=0.4", "fault_error=1.0")
    a, b = healthy.advance(round(0.1 * FS)), faulty.advance(round(0.1 * FS))
    t = healthy.seconds(a.tau)
    f_m = 1.06 * healthy.train.w_d / (2 * math.pi)
    z_s, n_pl = 14, 3
    all_times = []
    for i in range(n_pl):  # the extra error lowers x_sp_i while the faulty tooth is in that mesh
        d = a.x[:, i] - b.x[:, i]
        times = pulse_times(d, t, 0.5 * z_s / f_m)
        assert len(times) >= 0.1 * f_m / z_s - 2
        assert np.allclose(np.diff(times), z_s / f_m, rtol=0.05), (i, np.diff(times))
        all_times.append(times)
    rate = sum(len(x) for x in all_times) / (t[-1] - t[0])
    assert rate == pytest.approx(n_pl * f_m / z_s, rel=0.1)
    ring = a.x[:, 3:6] - b.x[:, 3:6]  # the ring meshes see the fault only through the dynamics
    assert np.abs(ring).max() < np.abs(a.x[:, :3] - b.x[:, :3]).max()


def test_planet_tooth_fault_recurs_once_per_planet_revolution_relative_to_the_carrier():
    """A planet tooth meets the sun and the ring once each per Z_p mesh cycles (f_m / Z_p)."""
    healthy = stepper()
    faulty = stepper("fault_gear=planet", "fault_planet=2", "fault_tooth=7", "fault_severity=0.4",
                     "fault_error=1.0")
    a, b = healthy.advance(round(0.1 * FS)), faulty.advance(round(0.1 * FS))
    t = healthy.seconds(a.tau)
    f_m = 1.06 * healthy.train.w_d / (2 * math.pi)
    z_p = 25
    for col in (1, 4):  # x_s1p2 and x_r1p2: the faulty planet's two meshes
        times = pulse_times(a.x[:, col] - b.x[:, col], t, 0.5 * z_p / f_m)
        assert len(times) >= 0.1 * f_m / z_p - 2
        assert np.allclose(np.diff(times), z_p / f_m, rtol=0.05), (col, np.diff(times))
    direct = np.abs(a.x[:, [1, 4]] - b.x[:, [1, 4]]).max()
    others = np.abs(a.x[:, [0, 2, 3, 5]] - b.x[:, [0, 2, 3, 5]]).max()
    assert others < direct


def test_indicators_rise_with_fault_severity():
    kurtosis = []
    for severity in (0.0, 0.2, 0.5):
        st = stepper("fault_gear=sun", f"fault_severity={severity}", "fault_error=1.0")
        chain = SensorChain(st, AccelerometerSpec(snr_db=40.0))
        chain.process(st.advance(round(0.5 * FS)))
        kurtosis.append(chain.indicators()["kurtosis"])
    assert kurtosis[0] < kurtosis[1] < kurtosis[2], kurtosis


def test_wear_grows_the_response():
    healthy = stepper().advance(round(0.05 * FS))
    worn = stepper("wear_level=0.5").advance(round(0.05 * FS))
    assert np.std(worn.x[:, 3]) > np.std(healthy.x[:, 3])


@pytest.mark.parametrize("sets, key", [
    (["fault_gear=sun", "fault_tooth=14"], "fault_tooth"),  # the stage-1 sun has 14 teeth: 0..13
    (["fault_gear=planet", "fault_planet=4"], "fault_planet"),  # stage 1 has 3 planets
    (["fault_stage=3"], "fault_stage"),
    (["fault_severity=1.0"], "fault_severity"),
])
def test_bad_fault_settings_are_refused(sets, key):
    with pytest.raises(ParameterError, match=key):
        load_parameters([PAPER], sets)


def test_ring_tooth_fault_is_passed_by_each_planet_once_per_carrier_revolution():
    """Each planet passes the faulty ring tooth once per Z_r mesh cycles; N passes per carrier revolution."""
    healthy = stepper()
    faulty = stepper("fault_gear=ring", "fault_tooth=10", "fault_severity=0.4", "fault_error=1.0")
    a, b = healthy.advance(round(0.1 * FS)), faulty.advance(round(0.1 * FS))
    t = healthy.seconds(a.tau)
    f_m = 1.06 * healthy.train.w_d / (2 * math.pi)
    z_r = 64
    count = 0
    for col in (3, 4, 5):  # x_r1p1..3
        times = pulse_times(a.x[:, col] - b.x[:, col], t, 0.5 * z_r / f_m)
        assert len(times) >= 0.1 * f_m / z_r - 2
        assert np.allclose(np.diff(times), z_r / f_m, rtol=0.05), (col, np.diff(times))
        count += len(times)
    assert count / (t[-1] - t[0]) == pytest.approx(3 * f_m / z_r, rel=0.15)
