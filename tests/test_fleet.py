"""The fleet description without ROS: names, seeds, generators, the laws against plain numpy, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from gear_dynamics_ros.fleet import copies, gearbox_names, ground_truth, read_fleet_file
from gear_dynamics_ros.model.parameters import ParameterError, read_parameter_file
from tests.support import PAPER


def _fleet(tmp_path, text: str):
    path = tmp_path / "fleet.yaml"
    path.write_text(text)
    return read_fleet_file(path, {"xi": 0.1})


def test_names_have_two_digits_or_as_many_as_the_count_needs():
    assert gearbox_names(3) == ["gearbox_01", "gearbox_02", "gearbox_03"]
    assert gearbox_names(100)[0] == "gearbox_001" and gearbox_names(100)[-1] == "gearbox_100"


def test_copies_differ_only_in_their_noise_seed():
    fleet = copies(4, {"xi": 0.1}, seed=7)
    assert [g.overrides for g in fleet.gearboxes] == [{"accelerometer_seed": 7 + 100 * i} for i in range(4)]
    with pytest.raises(ParameterError, match="count = 0"):
        copies(0, {})


def test_generators_and_entries_in_order(tmp_path):
    fleet = _fleet(tmp_path, f"""\
fleet:
  base: {PAPER}
  set: {{xi: 0.12}}
  seed: 10
  gearboxes:
    - {{input_speed: 2500}}
  generate:
    - {{healthy: 2}}
    - {{faulty: 3, fault_gear: planet, fault_planet: 2, severities: [0.2, 0.4]}}
    - {{degrading: 1, fault_gear: sun, law: exponential, from: 0.1, to: 0.7, over_s: 9.0}}
""")
    names = [g.name for g in fleet.gearboxes]
    assert names == [f"gearbox_0{i}" for i in range(1, 8)]
    assert fleet.base["xi"] == 0.12 and fleet.base["omega_m"] == read_parameter_file(PAPER)["omega_m"]
    first, *rest = fleet.gearboxes
    assert first.overrides == {"accelerometer_seed": 10, "input_speed": 2500.0}
    assert [g.overrides.get("fault_severity") for g in rest] == [0.0, 0.0, 0.2, 0.4, 0.2, 0.1]
    assert [g.overrides["accelerometer_seed"] for g in rest] == [10 + 100 * i for i in range(1, 7)]
    assert all(g.overrides["fault_planet"] == 2 for g in rest[2:5])
    assert rest[-1].degradation is not None and rest[-1].degradation.time_constant_s == 3.0


def test_laws_against_numpy(tmp_path):
    fleet = _fleet(tmp_path, """\
fleet:
  gearboxes:
    - {speed_profile: [[0.0, 2000.0], [2.0, 3000.0], [5.0, 2500.0]]}
    - {fault_gear: ring, degradation: {law: linear, from: 0.05, to: 0.45, over_s: 4.0}}
    - {fault_gear: sun, degradation: {law: exponential, from: 0.0, to: 0.6, over_s: 10.0, time_constant_s: 2.5}}
""")
    profile, linear, exponential = (g.speed_profile or g.degradation for g in fleet.gearboxes)
    t = np.linspace(-1.0, 12.0, 157)
    np.testing.assert_allclose([profile.speed(x) for x in t], np.interp(t, [0, 2, 5], [2000, 3000, 2500]), rtol=1e-12)
    np.testing.assert_allclose([linear.severity(x) for x in t], 0.05 + 0.4 * np.clip(t / 4.0, 0, 1), rtol=1e-12)
    tc = np.clip(t, 0, 10)
    expected = np.where(t >= 10, 0.6, 0.6 * (np.exp(tc / 2.5) - 1) / (np.exp(10 / 2.5) - 1))
    np.testing.assert_allclose([exponential.severity(x) for x in t], expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("entry, words", [
    ("{fault_severty: 0.2}", ("fleet.gearboxes[0]: unknown parameter 'fault_severty'; nearest known: "
                             "'fault_severity'")),
    ("{realtime: false}", "realtime is set for the whole fleet"),
    ("{xi: -0.1}", "fleet.gearboxes[0]: xi"),
    ("{speed_profile: [[0, 2000], [0, 2500]]}", "must increase"),
    ("{degradation: {law: linear, from: 0, to: 0.5, over_s: 3}}", "a degradation needs a fault_gear"),
    ("{fault_gear: sun, degradation: {law: linear, from: 0, to: 1.5, over_s: 3}}", "degradation.to: fault_severity"),
    ("{input_speed: -3}", "input_speed = -3: allowed: a speed > 0"),
])
def test_bad_entries_are_refused_in_one_line(tmp_path, entry, words):
    with pytest.raises(ParameterError) as err:
        _fleet(tmp_path, f"fleet:\n  gearboxes:\n    - {entry}\n")
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("text, words", [
    ("gearboxes: []\n", "one top-level key 'fleet'"),
    ("fleet: {}\n", "the fleet has no gearboxes"),
    ("fleet:\n  generate:\n    - {faulty: 2, fault_gear: sun}\n", "'severities' must list"),
    ("fleet:\n  generate:\n    - {healthy: 1, faulty: 1}\n", "exactly one of healthy, faulty, degrading"),
    ("fleet:\n  gearbox: []\n", "unknown parameter 'gearbox'; nearest known: 'gearboxes'"),
])
def test_bad_files_are_refused_in_one_line(tmp_path, text, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(").replace("[", r"\[")):
        _fleet(tmp_path, text)


def test_ground_truth_labels_from_the_values_in_force():
    values = read_parameter_file(PAPER)
    healthy = ground_truth("gearbox_01", values, 3000.0, 0.5, 0.4, None, None)
    assert healthy["healthy"] and not healthy["faulty"] and healthy["time_s"] == 0.5 and healthy["fleet_time_s"] == 0.4
    zero = ground_truth("g", {**values, "fault_gear": "sun", "fault_severity": 0.0}, 3000.0, 0.0, 0.0, None, None)
    assert zero["healthy"]  # a fault of severity 0 changes nothing in the model
    worn = ground_truth("g", {**values, "wear_level": 0.2}, 3000.0, 0.0, 0.0, None, None)
    assert not worn["healthy"] and not worn["faulty"]
    faulty = ground_truth("g", {**values, "fault_gear": "ring", "fault_severity": 0.3}, 3000.0, 0.0, 0.0, None, None)
    assert faulty["faulty"] and not faulty["healthy"] and faulty["fault_gear"] == "ring"
