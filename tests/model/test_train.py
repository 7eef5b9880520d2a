"""The gear train as matrices (gear_dynamics_ros.model.train), MODEL.md sections 1-6.

Expected values are hand calculations from MODEL.md and Table 1, written out
here independently of the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_dynamics_ros.model.parameters import PARAMETER_SPECS, ParameterError, load_parameters, validate
from gear_dynamics_ros.model.train import (
    RING_PLANET,
    SHAFT,
    SUN_PLANET,
    build_train,
    channel_names,
    dimensional_scales,
    stage_frequency_ratios,
)
from tests.support import PAPER, PAPER_CHANNELS, PHYSICAL

TABLE = {
    # stage: (I_s, I_p, I_r, I_c, r_bs, r_bp, r_br, r_bc, k_sp, k_rp, Z_s, Z_r)
    1: (6.355e-4, 0.005, 1.67, 0.053, 0.033, 0.058, 0.150, 0.092, 4.5e8, 5.1e8, 14, 64),
    2: (0.009, 0.013, 3.35, 3.276, 0.048, 0.059, 0.166, 0.107, 4.1e8, 4.4e8, 17, 59),
}


def masses(stage: int) -> tuple[float, float, float, float]:
    """(M_s, M_p, M_r, M_c) = I / r_b^2, MODEL.md section 1."""
    i_s, i_p, i_r, i_c, r_s, r_p, r_r, r_c = TABLE[stage][:8]
    return i_s / r_s**2, i_p / r_p**2, i_r / r_r**2, i_c / r_c**2


def hand_scales() -> tuple[float, float]:
    m_s, m_p, _, m_c = masses(1)
    m_eq1 = 1.0 / (1.0 / m_s + 1.0 / m_p + 1.0 / m_c)
    return math.sqrt(TABLE[1][8] / m_eq1), m_eq1


W_D, M_EQ1 = hand_scales()


def same_angle(a, b, tol=1e-9) -> bool:
    """Angles equal modulo 2 pi."""
    return bool(np.all(np.abs(np.exp(1j * np.asarray(a)) - np.exp(1j * np.asarray(b))) < tol))


@pytest.fixture(scope="module")
def paper():
    return load_parameters([PAPER])


@pytest.fixture(scope="module")
def train(paper):
    return build_train(paper)


def body(train, name: str) -> int:
    return train.bodies.index(name)


def row(train, name: str) -> int:
    return train.channels.index(name)


# ------------------------------------------------------------------ coordinates and connectivity


def test_paper_channels(train):
    assert list(train.channels) == PAPER_CHANNELS
    assert train.num_coordinates == 15
    assert channel_names([3, 4]) == PAPER_CHANNELS


def test_paper_bodies(train):
    # MODEL.md section 1: 11 free bodies, s1, p1_1..p1_3, c1, s2, p2_1..p2_4, c2
    assert train.num_bodies == 11
    assert sorted(train.bodies) == sorted(
        ["s1", "p1_1", "p1_2", "p1_3", "c1", "s2", "p2_1", "p2_2", "p2_3", "p2_4", "c2"]
    )


def test_connectivity_shape_and_rank(train):
    a = train.connectivity
    assert a.shape == (15, 11)
    assert set(np.unique(a)) <= {-1.0, 0.0, 1.0}
    assert np.linalg.matrix_rank(a) == 10


def expected_connectivity(train, planets) -> np.ndarray:
    """x_sp = u_s - u_p - u_c, x_rp = u_p - u_c, x_cs = u_c(n) - u_s(n+1) (MODEL.md section 2)."""
    a = np.zeros((len(train.channels), len(train.bodies)))
    for n, count in enumerate(planets, start=1):
        for i in range(1, count + 1):
            r = row(train, f"x_s{n}p{i}")
            a[r, body(train, f"s{n}")] = 1
            a[r, body(train, f"p{n}_{i}")] = -1
            a[r, body(train, f"c{n}")] = -1
            r = row(train, f"x_r{n}p{i}")
            a[r, body(train, f"p{n}_{i}")] = 1
            a[r, body(train, f"c{n}")] = -1
    for n in range(1, len(planets)):
        r = row(train, f"x_c{n}s{n + 1}")
        a[r, body(train, f"c{n}")] = 1
        a[r, body(train, f"s{n + 1}")] = -1
    return a


def test_connectivity_entries(train):
    np.testing.assert_array_equal(train.connectivity, expected_connectivity(train, [3, 4]))


def expected_rigid(train, planets) -> np.ndarray:
    """u_p = u_c, u_s = 2 u_c within a stage; u_s(n+1) = u_c(n): sun 1 = 2, halving per stage."""
    v = np.zeros(len(train.bodies))
    sun = 2.0
    for n, count in enumerate(planets, start=1):
        v[body(train, f"s{n}")] = sun
        v[body(train, f"c{n}")] = sun / 2
        for i in range(1, count + 1):
            v[body(train, f"p{n}_{i}")] = sun / 2
        sun /= 2
    return v


def test_rigid_mode(train):
    v = train.rigid_mode
    order = ["s1", "p1_1", "p1_2", "p1_3", "c1", "s2", "p2_1", "p2_2", "p2_3", "p2_4", "c2"]
    in_model_md_order = np.array([v[body(train, b)] for b in order])
    expected = np.array([2, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0.5, 0.5])
    # proportional to MODEL.md's vector (and normalised as it writes it)
    assert np.allclose(in_model_md_order / in_model_md_order[0] * 2, expected, atol=1e-12)
    assert np.allclose(in_model_md_order, expected, atol=1e-12)
    assert np.allclose(train.connectivity @ v, 0.0, atol=1e-12)


def test_coordinate_kinds_and_stages(train):
    kinds = [SUN_PLANET] * 3 + [RING_PLANET] * 3 + [SUN_PLANET] * 4 + [RING_PLANET] * 4 + [SHAFT]
    np.testing.assert_array_equal(train.kind, kinds)
    np.testing.assert_array_equal(train.stage, [0] * 6 + [1] * 8 + [0])
    np.testing.assert_array_equal(train.has_backlash, [True] * 14 + [False])


# ------------------------------------------------------------------ masses, scales, stiffness


def test_equivalent_masses(train):
    for n in (1, 2):
        m_s, m_p, _, m_c = masses(n)
        assert train.mass[body(train, f"s{n}")] == pytest.approx(m_s, rel=1e-12)
        assert train.mass[body(train, f"c{n}")] == pytest.approx(m_c, rel=1e-12)
        for i in range(1, (3, 4)[n - 1] + 1):
            assert train.mass[body(train, f"p{n}_{i}")] == pytest.approx(m_p, rel=1e-12)


def test_dimensional_scales(train, paper):
    # MODEL.md section 5: m_eq1 = 0.3928 kg, w_d = 33 849 rad/s (5.387 kHz)
    assert train.m_eq1 == pytest.approx(0.3928, abs=5e-5)
    assert train.w_d == pytest.approx(33849, abs=0.5)
    assert train.w_d / (2 * math.pi) == pytest.approx(5387, abs=0.5)
    assert train.m_eq1 == pytest.approx(M_EQ1, rel=1e-12)
    assert train.w_d == pytest.approx(W_D, rel=1e-12)
    assert dimensional_scales(paper.as_dict()) == pytest.approx((W_D, M_EQ1), rel=1e-12)


def test_mesh_stiffness(train):
    expected = [4.5e8] * 3 + [5.1e8] * 3 + [4.1e8] * 4 + [4.4e8] * 4 + [1e9]
    np.testing.assert_allclose(train.mean_stiffness, expected, rtol=1e-12)
    np.testing.assert_allclose(train.stiffness_amplitude, [50.0] * 14 + [0.0], rtol=1e-12)
    np.testing.assert_allclose(train.error_amplitude, [1.5] * 14 + [0.0], rtol=1e-12)


def test_stiffness_amplitude_ratio_replaces_absolute_values(paper):
    tr = build_train(paper.replace(k_a_ratio=0.2))
    expected = 0.2 * np.array([4.5e8] * 3 + [5.1e8] * 3 + [4.1e8] * 4 + [4.4e8] * 4)
    np.testing.assert_allclose(tr.stiffness_amplitude[:14], expected, rtol=1e-12)
    assert tr.stiffness_amplitude[14] == 0.0


def test_input_speed_conversion(train):
    # MODEL.md section 5: Omega_1 = 1.06 is about 29 800 rpm of sun 1
    speed = 1.06 * W_D * (14 + 64) / (14 * 64)
    assert train.input_speed(1.06) == pytest.approx(speed, rel=1e-12)
    assert train.input_speed(1.06) * 60 / (2 * math.pi) == pytest.approx(29800, rel=2e-3)
    assert train.omega_from_input_speed(speed) == pytest.approx(1.06, rel=1e-12)


# ------------------------------------------------------------------ load


def test_no_load_by_default(train):
    assert train.torque_out == 0.0
    np.testing.assert_array_equal(train.force, np.zeros(11))


def test_balanced_load(paper):
    t_in = 10.0
    tr = build_train(paper.replace(torque_in=t_in))
    # MODEL.md section 4: T_out = 4 (r_bc2 / r_bs1) T_in = 12.97 T_in
    assert tr.torque_out == pytest.approx(4 * 0.107 / 0.033 * t_in, rel=1e-12)
    assert tr.torque_out / t_in == pytest.approx(12.97, abs=5e-3)
    expected = np.zeros(11)
    expected[body(tr, "s1")] = t_in / 0.033
    expected[body(tr, "c2")] = -tr.torque_out / 0.107
    np.testing.assert_allclose(tr.force, expected, rtol=1e-12)
    assert abs(tr.rigid_mode @ tr.force) < 1e-9 * abs(t_in / 0.033)


def test_given_output_torque_when_not_balanced(paper):
    tr = build_train(paper.replace(torque_in=10.0, balance_load=False, torque_out=100.0))
    assert tr.torque_out == 100.0
    assert tr.force[body(tr, "s1")] == pytest.approx(10.0 / 0.033, rel=1e-12)
    assert tr.force[body(tr, "c2")] == pytest.approx(-100.0 / 0.107, rel=1e-12)


# ------------------------------------------------------------------ damping


def test_mesh_damping(train):
    xi = 0.1
    c = train.damping(xi)
    for n, count in ((1, 3), (2, 4)):
        m_s, m_p, m_r, _ = masses(n)
        k_sp, k_rp = TABLE[n][8], TABLE[n][9]
        c_sp = 2 * xi * math.sqrt(k_sp / (1 / m_s + 1 / m_p))
        c_rp = 2 * xi * math.sqrt(k_rp / (1 / m_r + 1 / m_p))  # the fixed ring's M_r
        for i in range(1, count + 1):
            assert c[row(train, f"x_s{n}p{i}")] == pytest.approx(c_sp, rel=1e-12)
            assert c[row(train, f"x_r{n}p{i}")] == pytest.approx(c_rp, rel=1e-12)
    # hand numbers, 4 digits: stage 1 c_sp = 2746, c_rp = 5452 N s/m at xi = 0.1
    assert c[row(train, "x_s1p1")] == pytest.approx(2746.4, abs=0.5)
    assert c[row(train, "x_r1p1")] == pytest.approx(5452.1, abs=0.5)
    assert c[row(train, "x_s2p1")] == pytest.approx(5595.7, abs=0.5)
    assert c[row(train, "x_r2p1")] == pytest.approx(7985.6, abs=0.5)
    assert c[row(train, "x_c1s2")] == 0.0  # the paper's shaft has no damping


def test_damping_scales_with_xi_and_shaft_damping_does_not(paper):
    tr = build_train(paper.replace(shaft_damping=(7.0,)))
    c1, c2 = tr.damping(0.05), tr.damping(0.15)
    np.testing.assert_allclose(c2[:14], 3 * c1[:14], rtol=1e-12)
    assert c1[14] == c2[14] == 7.0
    assert np.all(tr.damping(0.0)[:14] == 0.0)


# ------------------------------------------------------------------ stage frequency ratio


def test_given_frequency_ratio(train, paper):
    np.testing.assert_allclose(train.ratios, [1.0, 5.571], rtol=1e-12)
    np.testing.assert_allclose(stage_frequency_ratios(paper), [1.0, 5.571], rtol=1e-12)
    np.testing.assert_allclose(train.mesh_frequencies(1.06), [1.06, 1.06 / 5.571], rtol=1e-12)


def test_geometric_frequency_ratio():
    tr = build_train(load_parameters([PHYSICAL]))
    # MODEL.md section 3: Z_r1 (Z_s2 + Z_r2) / (Z_s2 Z_r2) = 64 * 76 / (17 * 59) = 4.849
    assert tr.ratios[1] == pytest.approx(64 * 76 / (17 * 59), rel=1e-12)
    assert tr.ratios[1] == pytest.approx(4.849, abs=5e-4)
    assert tr.ratios[0] == 1.0


# ------------------------------------------------------------------ phasing


def test_sequential_planet_phasing(train):
    # MODEL.md section 3: psi_i = 2 pi (i-1)/N, phi_e,sp = -Z_s psi_i, phi_e,rp = Z_r psi_i (+ gamma_sr = 0)
    for n, count, z_s, z_r in ((1, 3, 14, 64), (2, 4, 17, 59)):
        for i in range(1, count + 1):
            psi = 2 * math.pi * (i - 1) / count
            assert same_angle(train.error_phase[row(train, f"x_s{n}p{i}")], -z_s * psi)
            assert same_angle(train.error_phase[row(train, f"x_r{n}p{i}")], z_r * psi)
    # the default stiffness phases equal the error phases (phi_k - phi_e = 0)
    assert same_angle(train.stiffness_phase[:14], train.error_phase[:14])


def test_sequential_phasing_is_not_trivial(train):
    # stage 1 sun meshes: -14 * 2 pi / 3 is 2 pi / 3 mod 2 pi, not 0
    assert not same_angle(train.error_phase[row(train, "x_s1p2")], 0.0, tol=1e-3)
    assert same_angle(train.error_phase[row(train, "x_s1p2")], 2 * math.pi / 3)
    # stage 2 ring meshes: 59 * pi / 2 is 3 pi / 2 mod 2 pi
    assert same_angle(train.error_phase[row(train, "x_r2p2")], 3 * math.pi / 2)


def test_in_phase_gamma_and_stiffness_offset(paper):
    tr = build_train(paper.replace(planet_phasing="in_phase", gamma_sr=(0.3, -0.2), stiffness_phase_offset=0.4))
    for n, count, gamma in ((1, 3, 0.3), (2, 4, -0.2)):
        for i in range(1, count + 1):
            sp, rp = row(tr, f"x_s{n}p{i}"), row(tr, f"x_r{n}p{i}")
            assert same_angle(tr.error_phase[sp], 0.0)
            assert same_angle(tr.error_phase[rp], gamma)
            assert same_angle(tr.stiffness_phase[sp], 0.4)
            assert same_angle(tr.stiffness_phase[rp], gamma + 0.4)


def test_excitation_signal(train):
    # e_l = E sin(phi_n + phi_el), de/dtau = E Omega_n cos(...)
    phases = np.array([0.7, -1.1])
    e, edot = train.excitation(phases, 1.06)
    omega = np.array([1.06, 1.06 / 5.571])
    for n, count, z_s in ((1, 3, 14), (2, 4, 17)):
        for i in range(1, count + 1):
            psi = 2 * math.pi * (i - 1) / count
            r = row(train, f"x_s{n}p{i}")
            assert e[r] == pytest.approx(1.5 * math.sin(phases[n - 1] - z_s * psi), abs=1e-12)
            assert edot[r] == pytest.approx(1.5 * omega[n - 1] * math.cos(phases[n - 1] - z_s * psi), abs=1e-12)
    assert e[14] == 0.0 and edot[14] == 0.0


def test_consistent_initial_state(train, paper):
    # MODEL.md section 6: u(0) = pinv(A)(x0 + e(0)), rigid component removed
    x0 = np.asarray(paper.initial_x)
    e, _ = train.excitation(np.zeros(2), paper.omega_m)
    u0, v0 = train.consistent_initial_state(x0, np.zeros(15), np.zeros(2), paper.omega_m)
    a = train.connectivity
    # A u0 is the projection of x0 + e onto range(A), found independently by least squares
    target = x0 + e
    coef, *_ = np.linalg.lstsq(a, target, rcond=None)
    np.testing.assert_allclose(a @ u0, a @ coef, atol=1e-10)
    # zero rigid momentum
    assert abs(train.rigid_mode @ (train.mass * u0)) < 1e-10
    assert abs(train.rigid_mode @ (train.mass * v0)) < 1e-10


# ------------------------------------------------------------------ other trains


def stage_values(paper, planets, stage_source) -> dict:
    """A parameter mapping for a train with the given planets; stage k copies paper stage stage_source[k]."""
    base = paper.as_dict()
    values = dict(base)
    joints = len(planets) - 1
    for spec in PARAMETER_SPECS:
        if spec.length == "stages":
            values[spec.name] = [base[spec.name][s] for s in stage_source]
        elif spec.length == "joints":
            values[spec.name] = [base[spec.name][0]] * joints
        elif spec.length == "coordinates":
            values[spec.name] = [0.0] * (2 * sum(planets) + joints)
    values["planets"] = list(planets)
    return values


def test_one_stage_train(paper):
    values = stage_values(paper, [3], [0])
    assert values["shaft_stiffness"] == [] and values["frequency_ratio"] == []
    assert len(values["initial_x"]) == 6
    p = validate(values)
    tr = build_train(p)
    assert list(tr.channels) == ["x_s1p1", "x_s1p2", "x_s1p3", "x_r1p1", "x_r1p2", "x_r1p3"]
    assert tr.connectivity.shape == (6, 5)
    assert np.linalg.matrix_rank(tr.connectivity) == 4
    np.testing.assert_array_equal(tr.connectivity, expected_connectivity(tr, [3]))
    np.testing.assert_allclose(tr.rigid_mode, expected_rigid(tr, [3]), atol=1e-12)
    np.testing.assert_allclose(tr.ratios, [1.0])
    # scales are stage 1's, as for the paper train
    assert tr.w_d == pytest.approx(W_D, rel=1e-12)
    # balanced load: v_s1 = 2, v_c1 = 1, so T_out = 2 (r_bc1 / r_bs1) T_in
    loaded = build_train(p.replace(torque_in=10.0))
    assert loaded.torque_out == pytest.approx(2 * 0.092 / 0.033 * 10.0, rel=1e-12)


def test_one_stage_train_refuses_a_joint_entry(paper):
    values = stage_values(paper, [3], [0])
    values["shaft_stiffness"] = [1e9]
    with pytest.raises(ParameterError, match="shaft_stiffness"):
        validate(values)


def test_three_stage_train(paper):
    planets = [3, 4, 3]
    p = validate(stage_values(paper, planets, [0, 1, 0]))
    tr = build_train(p)
    expected_names = (
        [f"x_s1p{i}" for i in (1, 2, 3)] + [f"x_r1p{i}" for i in (1, 2, 3)]
        + [f"x_s2p{i}" for i in (1, 2, 3, 4)] + [f"x_r2p{i}" for i in (1, 2, 3, 4)]
        + [f"x_s3p{i}" for i in (1, 2, 3)] + [f"x_r3p{i}" for i in (1, 2, 3)]
        + ["x_c1s2", "x_c2s3"]
    )
    assert list(tr.channels) == expected_names
    assert tr.num_coordinates == 22 == p.num_coordinates
    nb = (3 + 2) + (4 + 2) + (3 + 2)
    assert tr.num_bodies == nb
    assert tr.connectivity.shape == (22, nb)
    assert np.linalg.matrix_rank(tr.connectivity) == nb - 1
    np.testing.assert_array_equal(tr.connectivity, expected_connectivity(tr, planets))
    np.testing.assert_allclose(tr.rigid_mode, expected_rigid(tr, planets), atol=1e-12)
    np.testing.assert_allclose(tr.connectivity @ tr.rigid_mode, 0.0, atol=1e-12)
    np.testing.assert_array_equal(tr.kind[-2:], [SHAFT, SHAFT])
    np.testing.assert_array_equal(tr.stage[-2:], [0, 1])
    # given ratios compound: Omega_1 / Omega_3 = 5.571^2
    np.testing.assert_allclose(tr.ratios, [1.0, 5.571, 5.571**2], rtol=1e-12)
    # balanced load: v_s1 = 2, v_c3 = 1/4, so T_out = 8 (r_bc3 / r_bs1) T_in (stage 3 copies stage 1: r_bc = 0.092)
    loaded = build_train(p.replace(torque_in=10.0))
    assert loaded.torque_out == pytest.approx(8 * 0.092 / 0.033 * 10.0, rel=1e-12)
    assert abs(loaded.rigid_mode @ loaded.force) < 1e-9 * 10.0 / 0.033


def test_three_stage_geometric_ratios(paper):
    values = stage_values(paper, [3, 4, 3], [0, 1, 0])
    values["frequency_ratio_mode"] = "geometric"
    tr = build_train(validate(values))
    r12 = 64 * (17 + 59) / (17 * 59)
    r23 = 59 * (14 + 64) / (14 * 64)
    np.testing.assert_allclose(tr.ratios, [1.0, r12, r12 * r23], rtol=1e-12)
