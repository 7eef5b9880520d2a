"""Parameter loading and validation (gear_dynamics_ros.model.parameters).

Expected values are MODEL.md's (sections 3-6) or hand calculations from
Table 1, never values produced by the code under test.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from gear_dynamics_ros.model.parameters import (
    PARAMETER_SPECS,
    GearTrainParameters,
    ParameterError,
    default_preset_path,
    load_parameters,
    parse_assignment,
    read_parameter_file,
    validate,
)
from tests.support import PAPER, PHYSICAL

I_S1, I_P1, I_C1 = 6.355e-4, 0.005, 0.053
R_BS1, R_BP1, R_BC1 = 0.033, 0.058, 0.092
K_SP1 = 4.5e8
Z_S1, Z_R1 = 14, 64
M_EQ1 = 1.0 / (R_BS1**2 / I_S1 + R_BP1**2 / I_P1 + R_BC1**2 / I_C1)
W_D = math.sqrt(K_SP1 / M_EQ1)  # MODEL.md section 5: 33 849 rad/s


def omega_for_speed(speed_rad_s: float) -> float:
    """MODEL.md section 3/5: w_m = w_s Z_s Z_r / (Z_s + Z_r), Omega = w_m / w_d."""
    return speed_rad_s * Z_S1 * Z_R1 / (Z_S1 + Z_R1) / W_D


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def paper() -> GearTrainParameters:
    return load_parameters([PAPER])


def refuse(assignments: list[str], *needles: str) -> str:
    """load_parameters over the paper preset must raise a ParameterError naming every needle."""
    with pytest.raises(ParameterError) as info:
        load_parameters([PAPER], assignments)
    message = str(info.value)
    for needle in needles:
        assert needle in message, f"{needle!r} not in error message {message!r}"
    return message


# ------------------------------------------------------------------ the preset


def test_hand_scales_match_model_md():
    # guards the hand calculation the other tests rely on (MODEL.md section 5)
    assert M_EQ1 == pytest.approx(0.3928, abs=5e-5)
    assert W_D == pytest.approx(33849, abs=0.5)


def test_paper_preset_loads_with_table_values(paper):
    assert isinstance(paper, GearTrainParameters)
    assert paper.planets == (3, 4)
    assert paper.num_stages == 2
    assert paper.num_coordinates == 15
    assert paper.sun_teeth == (14, 17)
    assert paper.ring_teeth == (64, 59)
    assert paper.sun_inertia == (6.355e-4, 0.009)
    assert paper.carrier_radius == (0.092, 0.107)
    assert paper.k_sp == (4.5e8, 4.1e8)
    assert paper.k_rp == (5.1e8, 4.4e8)
    assert paper.shaft_stiffness == (1e9,)
    assert paper.nominal_clearance == 5e-6
    assert paper.error_amplitude == 1.5
    assert paper.xi == 0.1
    assert paper.omega_m == 1.06
    assert paper.backlash == 1.0
    assert paper.frequency_ratio_mode == "given"
    assert paper.frequency_ratio == (5.571,)
    assert paper.balance_load is True
    # MODEL.md section 6 initial state: xbar_rp(0) = 0.1 for stage 1, all else 0
    assert paper.initial_x == (0.0,) * 3 + (0.1,) * 3 + (0.0,) * 9
    assert paper.initial_xdot == (0.0,) * 15
    assert isinstance(paper.transient_periods, int)


def test_default_preset_path_finds_the_presets():
    path = default_preset_path("paper")
    assert path.name == "paper.yaml" and path.is_file()
    assert default_preset_path("physical").name == "physical.yaml"
    with pytest.raises(ParameterError, match="no_such_preset"):
        default_preset_path("no_such_preset")


def test_physical_preset_differs_only_in_frequency_ratio_mode(paper):
    physical = load_parameters([PHYSICAL])
    diff = {k for k, v in paper.as_dict().items() if physical.as_dict()[k] != v}
    assert diff == {"frequency_ratio_mode"}
    assert physical.frequency_ratio_mode == "geometric"


def test_values_are_immutable(paper):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper.xi = 0.2  # type: ignore[misc]
    assert isinstance(paper.planets, tuple)


# ------------------------------------------------------------------ validation: refused values


def test_negative_inertia_is_refused():
    msg = refuse(["sun_inertia=[-1.0, 0.009]"], "sun_inertia", "-1.0", "allowed", "> 0")
    assert "[0]" in msg  # names the offending entry


def test_negative_scalar_is_refused():
    refuse(["nominal_clearance=-5e-6"], "nominal_clearance", "-5e-06", "allowed", "> 0")


def test_zero_planets_in_a_stage_is_refused():
    refuse(["planets=[0, 4]"], "planets", "[0, 4]", "allowed", "[1, 12]")


def test_no_stage_at_all_is_refused_naming_planets():
    # An empty train: every per-stage list empty, every joint list empty.
    # The message must name planets, the value seen ([]) and what is allowed
    # (at least one stage), not some other list's length.
    values = load_parameters([PAPER]).as_dict()
    for spec in PARAMETER_SPECS:
        if spec.length:
            values[spec.name] = []
    with pytest.raises(ParameterError) as info:
        validate(values)
    message = str(info.value)
    assert "planets" in message and "[]" in message
    assert "at least one stage" in message, message
    assert "-1" not in message, message  # no negative 'exactly -1 entries' demand


def test_empty_planets_over_preset_is_refused_naming_planets():
    refuse(["planets=[]"], "planets", "[]", "at least one stage")


def test_nan_is_refused():
    refuse(["xi=.nan"], "xi", "nan", "finite", "allowed", "[0, 2]")


def test_nan_inside_a_list_is_refused():
    refuse(["k_sp=[.nan, 4.1e8]"], "k_sp", "nan", "finite", "allowed")


def test_inf_is_refused():
    refuse(["omega_m=.inf"], "omega_m", "inf", "finite", "allowed")
    refuse(["torque_in=-.inf"], "torque_in", "-inf", "finite", "allowed")


def test_unknown_key_by_assignment_is_refused():
    msg = refuse(["no_such_key=1"], "no_such_key", "unknown", "known")
    assert "xi" in msg and "omega_m" in msg  # lists what is allowed


def test_unknown_key_in_file_is_refused(tmp_path):
    extra = write(tmp_path, "extra.yaml", "sim_node:\n  ros__parameters:\n    no_such_key: 3.0\n")
    with pytest.raises(ParameterError) as info:
        load_parameters([PAPER, extra])
    msg = str(info.value)
    assert "no_such_key" in msg and "unknown" in msg and "xi" in msg


def test_unknown_key_in_validate_is_refused(paper):
    values = paper.as_dict() | {"zeta": 0.1}
    with pytest.raises(ParameterError, match="zeta"):
        validate(values)


def test_string_for_float_is_refused():
    refuse(["xi=abc"], "xi", "'abc'", "wrong type", "allowed", "float")


def test_quoted_number_for_float_is_refused():
    # a quoted YAML string is a string, as for ROS 2
    refuse(["xi='0.1'"], "xi", "'0.1'", "wrong type", "float")


def test_plain_nan_names_the_yaml_spelling():
    # YAML reads nan and inf as text; the message says how to write them
    refuse(["xi=nan"], "xi", "'nan'", "wrong type", ".nan and .inf")
    refuse(["omega_m=-inf"], "omega_m", "'-inf'", ".nan and .inf")
    refuse(["xi=.nan"], "xi", "nan", "not a finite number")


def test_float_for_bool_is_refused():
    refuse(["balance_load=1.0"], "balance_load", "1.0", "wrong type", "true or false")


def test_int_for_bool_is_refused():
    refuse(["balance_load=1"], "balance_load", "1", "wrong type", "true or false")


def test_bool_for_float_is_refused():
    refuse(["xi=true"], "xi", "True", "wrong type", "float")


def test_non_integer_for_int_is_refused():
    refuse(["transient_periods=2.5"], "transient_periods", "2.5", "integer", "allowed")


def test_string_for_list_is_refused():
    refuse(["k_sp=big"], "k_sp", "'big'", "wrong type", "list")


def test_bad_choice_is_refused():
    refuse(["contact_method=euler"], "contact_method", "'euler'", "locate", "plain")


def test_above_upper_bound_is_refused():
    refuse(["xi=2.5"], "xi", "2.5", "allowed", "[0, 2]")


def test_per_stage_list_of_wrong_length_is_refused():
    refuse(["sun_teeth=[14]"], "sun_teeth", "[14]", "allowed", "exactly 2", "stage")


def test_joint_list_of_wrong_length_is_refused():
    refuse(["shaft_stiffness=[1e9, 1e9]"], "shaft_stiffness", "1000000000.0", "exactly 1", "joint")


def test_initial_state_of_wrong_length_is_refused():
    refuse(["initial_x=[0.0, 0.1]"], "initial_x", "[0.0, 0.1]", "exactly 15")


def test_partial_file_alone_is_refused_as_missing(tmp_path):
    partial = write(tmp_path, "partial.yaml", "sim_node:\n  ros__parameters:\n    xi: 0.05\n")
    with pytest.raises(ParameterError) as info:
        load_parameters([partial])
    msg = str(info.value)
    assert "missing" in msg
    for key in ("omega_m", "planets", "k_sp", "initial_x", "transient_periods"):
        assert key in msg, msg
    missing_list = msg.split("missing parameter(s)", 1)[1].split(";", 1)[0]
    assert "xi" not in [k.strip() for k in missing_list.split(",")]
    assert "preset" in msg  # says what to do


def test_malformed_yaml_file_is_refused(tmp_path):
    bad = write(tmp_path, "bad.yaml", "sim_node:\n  ros__parameters:\n    xi: [0.1, \n  omega_m: {\n")
    with pytest.raises(ParameterError) as info:
        load_parameters([PAPER, bad])
    msg = str(info.value)
    assert str(bad) in msg and "YAML" in msg


def test_malformed_assignment_value_is_refused():
    refuse(["xi=[0.1"], "xi", "YAML")


def test_assignment_without_equals_is_refused():
    with pytest.raises(ParameterError, match="key=value"):
        parse_assignment("xi")


def test_file_without_node_block_is_refused(tmp_path):
    other = write(tmp_path, "other.yaml", "other_node:\n  ros__parameters:\n    xi: 0.05\n")
    with pytest.raises(ParameterError) as info:
        load_parameters([PAPER, other])
    msg = str(info.value)
    assert str(other) in msg and "sim_node" in msg and "/**" in msg and "other_node" in msg


def test_file_that_is_not_a_mapping_is_refused(tmp_path):
    listing = write(tmp_path, "list.yaml", "- xi\n- 0.05\n")
    with pytest.raises(ParameterError, match="list"):
        read_parameter_file(listing)


def test_block_without_ros_parameters_is_refused(tmp_path):
    bare = write(tmp_path, "bare.yaml", "sim_node:\n  xi: 0.05\n")
    with pytest.raises(ParameterError, match="ros__parameters"):
        read_parameter_file(bare)


def test_unreadable_path_is_refused(tmp_path):
    missing = tmp_path / "does_not_exist.yaml"
    with pytest.raises(ParameterError) as info:
        load_parameters([PAPER, missing])
    assert str(missing) in str(info.value) and "cannot read" in str(info.value)
    with pytest.raises(ParameterError, match="cannot read"):
        load_parameters([tmp_path])  # a directory


def test_wildcard_block_is_read(tmp_path):
    wild = write(tmp_path, "wild.yaml", "/**:\n  ros__parameters:\n    backlash: 0.5\n")
    assert load_parameters([PAPER, wild]).backlash == 0.5


# ------------------------------------------------------------------ input_speed


def test_input_speed_sets_omega_m():
    p = load_parameters([PAPER], ["input_speed=3000"])
    assert p.omega_m == pytest.approx(omega_for_speed(3000.0), rel=1e-12)
    assert p.omega_m == pytest.approx(1.0181, abs=1e-4)


def test_omega_1_06_is_about_29800_rpm():
    # MODEL.md section 5: Omega_1 = 1.06 is an input speed of about 29 800 rpm
    p = load_parameters([PAPER], [f"input_speed={29800 * 2 * math.pi / 60}"])
    assert p.omega_m == pytest.approx(1.06, rel=2e-3)


def test_input_speed_later_assignment_wins_over_omega_m():
    p = load_parameters([PAPER], ["omega_m=0.5", "input_speed=3000"])
    assert p.omega_m == pytest.approx(omega_for_speed(3000.0), rel=1e-12)
    q = load_parameters([PAPER], ["input_speed=3000", "omega_m=0.5"])
    assert q.omega_m == 0.5


def test_input_speed_and_different_omega_m_are_refused(paper):
    values = paper.as_dict() | {"input_speed": 3000.0}  # omega_m = 1.06 stays
    with pytest.raises(ParameterError) as info:
        validate(values)
    msg = str(info.value)
    assert "input_speed" in msg and "omega_m" in msg and "3000" in msg and "1.06" in msg


def test_input_speed_and_agreeing_omega_m_are_accepted(paper):
    values = paper.as_dict() | {"input_speed": 3000.0, "omega_m": omega_for_speed(3000.0)}
    assert validate(values).omega_m == pytest.approx(omega_for_speed(3000.0), rel=1e-9)


def test_input_speed_alone_replaces_omega_m_in_validate(paper):
    values = paper.as_dict()
    del values["omega_m"]
    values["input_speed"] = 2000.0
    assert validate(values).omega_m == pytest.approx(omega_for_speed(2000.0), rel=1e-12)


@pytest.mark.parametrize("bad", ["-3000", "0", ".nan", "abc"])
def test_bad_input_speed_is_refused(bad):
    refuse([f"input_speed={bad}"], "input_speed")


# ------------------------------------------------------------------ YAML numbers as ROS 2 reads them


def test_exponent_numbers_without_dot_are_floats():
    key, value = parse_assignment("shaft_stiffness=[1e9]")
    assert key == "shaft_stiffness" and value == [1e9] and isinstance(value[0], float)
    key, value = parse_assignment("k_sp=[4.5e8, 4.1e8]")
    assert value == [4.5e8, 4.1e8] and all(isinstance(v, float) for v in value)
    assert parse_assignment("nominal_clearance=5e-6")[1] == 5e-6
    assert parse_assignment("omega_m=-1E2")[1] == -100.0


def test_integers_stay_integers():
    _, value = parse_assignment("planets=[3, 4]")
    assert value == [3, 4] and all(type(v) is int for v in value)
    assert type(parse_assignment("transient_periods=10")[1]) is int


def test_exponent_numbers_in_a_file_are_floats(tmp_path):
    layer = write(
        tmp_path,
        "numbers.yaml",
        "sim_node:\n  ros__parameters:\n    k_sp: [4.5e8, 4.1e8]\n    shaft_stiffness: [2e9]\n"
        "    nominal_clearance: 1e-5\n    k_rp: [5e8, 4e8]\n",
    )
    raw = read_parameter_file(layer)
    assert raw["shaft_stiffness"] == [2e9] and isinstance(raw["shaft_stiffness"][0], float)
    assert isinstance(raw["nominal_clearance"], float) and raw["nominal_clearance"] == 1e-5
    p = load_parameters([PAPER, layer])
    assert p.k_sp == (4.5e8, 4.1e8)
    assert p.k_rp == (5e8, 4e8)
    assert p.shaft_stiffness == (2e9,)
    assert p.nominal_clearance == 1e-5


def test_integer_for_float_is_accepted_as_float():
    p = load_parameters([PAPER], ["xi=0", "k_sp=[450000000, 410000000]"])
    assert p.xi == 0.0 and isinstance(p.xi, float)
    assert p.k_sp == (4.5e8, 4.1e8) and all(isinstance(v, float) for v in p.k_sp)


# ------------------------------------------------------------------ layering and replace


def test_second_file_changes_only_xi(tmp_path, paper):
    layer = write(tmp_path, "xi.yaml", "sim_node: {ros__parameters: {xi: 0.05}}\n")
    layered = load_parameters([PAPER, layer])
    assert layered.xi == 0.05
    base, new = paper.as_dict(), layered.as_dict()
    assert {k for k in base if base[k] != new[k]} == {"xi"}


def test_later_file_wins_and_assignments_win_over_files(tmp_path):
    a = write(tmp_path, "a.yaml", "sim_node: {ros__parameters: {xi: 0.05, backlash: 0.5}}\n")
    b = write(tmp_path, "b.yaml", "sim_node: {ros__parameters: {xi: 0.07}}\n")
    p = load_parameters([PAPER, a, b])
    assert (p.xi, p.backlash) == (0.07, 0.5)
    q = load_parameters([PAPER, a, b], ["xi=0.03"])
    assert q.xi == 0.03
    r = load_parameters([PAPER, a, b], ["xi=0.03"], {"xi": 0.02})
    assert r.xi == 0.02


def test_replace_returns_validated_copy(paper):
    changed = paper.replace(xi=0.05)
    assert changed.xi == 0.05 and paper.xi == 0.1
    assert {k for k, v in paper.as_dict().items() if changed.as_dict()[k] != v} == {"xi"}


def test_replace_validates(paper):
    with pytest.raises(ParameterError, match="xi"):
        paper.replace(xi=-0.1)
    with pytest.raises(ParameterError, match="sun_teeth"):
        paper.replace(sun_teeth=(14,))
    with pytest.raises(ParameterError, match="not_a_key"):
        paper.replace(not_a_key=1.0)
    with pytest.raises(ParameterError, match="xi"):
        paper.replace(xi=float("nan"))


def test_replace_normalises_lists_to_tuples(paper):
    changed = paper.replace(k_sp=[4e8, 4e8])
    assert changed.k_sp == (4e8, 4e8) and isinstance(changed.k_sp, tuple)


def test_input_speed_out_of_range_is_refused_in_its_own_terms():
    # the limits are omega_m's, turned into speeds of this train (0.001 and 20 times w_d (Zs + Zr) / (Zs Zr))
    message = refuse(["input_speed=1e5"], "input_speed = 100000.0 rad/s", "gives omega_m = 33.9",
                     "[2.94667, 58933.4] rad/s")
    assert "omega_m = 33.9366: above" not in message
