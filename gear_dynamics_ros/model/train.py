"""The gear train as matrices: bodies, mesh coordinates, scales (MODEL.md 1-6).

Body coordinates u_j = r_bj theta_j (m); mesh coordinates x = A u - e(t) (m).
Everything handed to the solver is dimensionless (MODEL.md section 5):
tau = w_d t, xbar = x / b_c, and forces are divided by k_m,sp1 b_c, so that
``ubar'' = minv_bar * (force_bar - A^T f_bar)`` with
``f_bar = kappa(tau) g(xbar) + zeta xbar'``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .parameters import GearTrainParameters

SUN_PLANET, RING_PLANET, SHAFT = 0, 1, 2


def dimensional_scales(values: Mapping[str, Any]) -> tuple[float, float]:
    """(w_d in rad/s, m_eq1 in kg) of MODEL.md section 5."""
    m_s = values["sun_inertia"][0] / values["sun_base_radius"][0] ** 2
    m_p = values["planet_inertia"][0] / values["planet_base_radius"][0] ** 2
    m_c = values["carrier_inertia"][0] / values["carrier_radius"][0] ** 2
    m_eq1 = 1.0 / (1.0 / m_s + 1.0 / m_p + 1.0 / m_c)
    return math.sqrt(values["k_sp"][0] / m_eq1), m_eq1


def mesh_per_sun_turn(sun_teeth: int, ring_teeth: int) -> float:
    """w_m / w_s of a stage with its ring fixed: Z_s Z_r / (Z_s + Z_r) (mesh cycles per sun radian), dimensionless."""
    return sun_teeth * ring_teeth / (sun_teeth + ring_teeth)


def channel_names(planets: tuple[int, ...] | list[int]) -> list[str]:
    """Mesh coordinate names in the paper's order (Eq. 9), extended to any train."""
    names: list[str] = []
    for n, count in enumerate(planets, start=1):
        names += [f"x_s{n}p{i}" for i in range(1, count + 1)]
        names += [f"x_r{n}p{i}" for i in range(1, count + 1)]
    names += [f"x_c{n}s{n + 1}" for n in range(1, len(planets))]
    return names


def body_names(planets: tuple[int, ...] | list[int]) -> list[str]:
    names: list[str] = []
    for n, count in enumerate(planets, start=1):
        names += [f"s{n}"] + [f"p{n}_{i}" for i in range(1, count + 1)] + [f"c{n}"]
    return names


def stage_frequency_ratios(p: GearTrainParameters) -> np.ndarray:
    """R_n = Omega_1 / Omega_n for every stage (R_1 = 1), dimensionless."""
    if p.frequency_ratio_mode == "given":
        joint = list(p.frequency_ratio)
    else:  # geometric: carrier n drives sun n+1 rigidly, w_m = w_c Z_r = w_s Z_s Z_r / (Z_s + Z_r)
        joint = [
            p.ring_teeth[n] * (p.sun_teeth[n + 1] + p.ring_teeth[n + 1]) / (p.sun_teeth[n + 1] * p.ring_teeth[n + 1])
            for n in range(p.num_stages - 1)
        ]
    return np.cumprod([1.0] + joint)


@dataclass(frozen=True)
class GearTrain:
    """The train of a parameter set, in matrices. Build with :func:`build_train`."""

    params: GearTrainParameters
    channels: tuple[str, ...]
    bodies: tuple[str, ...]
    connectivity: np.ndarray  # A, (coordinates, bodies), entries 0, +1, -1
    mass: np.ndarray  # equivalent masses M_j, kg
    rigid_mode: np.ndarray  # null vector of A, normalised so that the sun-1 entry is 2 (paper) or its own scale
    w_d: float  # rad/s
    m_eq1: float  # kg
    kind: np.ndarray  # per coordinate: SUN_PLANET, RING_PLANET or SHAFT
    stage: np.ndarray  # per coordinate: stage index (0-based; a shaft takes its driving stage)
    mean_stiffness: np.ndarray  # k_m per coordinate, N/m (K for shafts)
    stiffness_amplitude: np.ndarray  # k_a per coordinate, N/m
    unit_damping: np.ndarray  # c / xi per mesh (N s/m), 0 for shafts
    fixed_damping: np.ndarray  # damping that does not scale with xi (shafts), N s/m
    error_amplitude: np.ndarray  # Ebar per coordinate (0 for shafts), dimensionless
    error_phase: np.ndarray  # phi_e per coordinate, rad
    stiffness_phase: np.ndarray  # phi_k per coordinate, rad
    has_backlash: np.ndarray  # bool per coordinate
    ratios: np.ndarray  # Omega_1 / Omega_n per stage
    force: np.ndarray  # external force on each body, N (T_in / r_bs1, -T_out / r_bcN)
    torque_out: float  # N m, the value in force (balanced or given)

    @property
    def num_coordinates(self) -> int:
        return len(self.channels)

    @property
    def num_bodies(self) -> int:
        return len(self.bodies)

    @property
    def nominal_clearance(self) -> float:
        return self.params.nominal_clearance

    def damping(self, xi: float) -> np.ndarray:
        """Viscous coefficient of every coordinate at damping ratio xi, N s/m."""
        return xi * self.unit_damping + self.fixed_damping

    def mesh_frequencies(self, omega_m: float) -> np.ndarray:
        """Omega_n of every stage for a stage-1 value omega_m (dimensionless)."""
        return omega_m / self.ratios

    def input_speed(self, omega_m: float) -> float:
        """Sun-1 speed in rad/s for a dimensionless stage-1 mesh frequency."""
        return omega_m * self.w_d / mesh_per_sun_turn(self.params.sun_teeth[0], self.params.ring_teeth[0])

    def omega_from_input_speed(self, speed: float) -> float:
        return speed * mesh_per_sun_turn(self.params.sun_teeth[0], self.params.ring_teeth[0]) / self.w_d

    def excitation(self, phases: np.ndarray, omega_m: float) -> tuple[np.ndarray, np.ndarray]:
        """ebar and debar/dtau per coordinate for stage phases phi_n (rad)."""
        arg = phases[self.stage] + self.error_phase
        omega = self.mesh_frequencies(omega_m)[self.stage]
        return self.error_amplitude * np.sin(arg), self.error_amplitude * omega * np.cos(arg)

    def remove_rigid(self, velocity: np.ndarray) -> np.ndarray:
        """Remove the rigid-mode component, M-orthogonally (zero rigid momentum)."""
        v, m = self.rigid_mode, self.mass
        return velocity - v * (v @ (m * velocity)) / (v @ (m * v))

    def consistent_initial_state(
        self, x0: np.ndarray, xdot0: np.ndarray, phases: np.ndarray, omega_m: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares ubar, ubar' for a requested xbar(0), xbar'(0) (MODEL.md section 6).

        No consistent state need have exactly these values (x + e must lie in
        range(A)); pinv gives the closest, and the rigid component is removed.
        """
        e, edot = self.excitation(phases, omega_m)
        pinv = np.linalg.pinv(self.connectivity)
        return self.remove_rigid(pinv @ (x0 + e)), self.remove_rigid(pinv @ (xdot0 + edot))


def build_train(p: GearTrainParameters) -> GearTrain:
    """Assemble the matrices of MODEL.md sections 1-4 for any number of stages."""
    stages = p.num_stages
    bodies = body_names(p.planets)
    channels = channel_names(p.planets)
    index = {name: j for j, name in enumerate(bodies)}
    nb, nc = len(bodies), len(channels)

    mass = np.empty(nb)
    for n in range(stages):
        s = n + 1
        mass[index[f"s{s}"]] = p.sun_inertia[n] / p.sun_base_radius[n] ** 2
        mass[index[f"c{s}"]] = p.carrier_inertia[n] / p.carrier_radius[n] ** 2
        for i in range(1, p.planets[n] + 1):
            mass[index[f"p{s}_{i}"]] = p.planet_inertia[n] / p.planet_base_radius[n] ** 2

    a = np.zeros((nc, nb))
    kind = np.zeros(nc, dtype=np.int64)
    stage = np.zeros(nc, dtype=np.int64)
    k_mean = np.zeros(nc)
    k_amp = np.zeros(nc)
    unit_c = np.zeros(nc)
    fixed_c = np.zeros(nc)
    err_amp = np.zeros(nc)
    err_phase = np.zeros(nc)
    has_backlash = np.zeros(nc, dtype=bool)

    row = 0
    for n in range(stages):
        s, count = n + 1, p.planets[n]
        m_s, m_r = mass[index[f"s{s}"]], p.ring_inertia[n] / p.ring_base_radius[n] ** 2
        m_p = p.planet_inertia[n] / p.planet_base_radius[n] ** 2
        k_a_sp = p.k_a_ratio * p.k_sp[n] if p.k_a_ratio > 0 else p.k_a_sp[n]
        k_a_rp = p.k_a_ratio * p.k_rp[n] if p.k_a_ratio > 0 else p.k_a_rp[n]
        for kind_code, k_m, k_a, c_unit, z, gamma in (
            # MODEL.md section 4: c_sp uses M_s, c_rp the (fixed) ring's M_r
            (SUN_PLANET, p.k_sp[n], k_a_sp, 2.0 * math.sqrt(p.k_sp[n] / (1 / m_s + 1 / m_p)), -p.sun_teeth[n], 0.0),
            (RING_PLANET, p.k_rp[n], k_a_rp, 2.0 * math.sqrt(p.k_rp[n] / (1 / m_r + 1 / m_p)), p.ring_teeth[n], p.gamma_sr[n]),
        ):
            for i in range(1, count + 1):
                planet = index[f"p{s}_{i}"]
                if kind_code == SUN_PLANET:  # x_sp = u_s - u_p - u_c - e_sp
                    a[row, index[f"s{s}"]], a[row, planet], a[row, index[f"c{s}"]] = 1.0, -1.0, -1.0
                else:  # x_rp = u_p - u_c - e_rp (ring fixed)
                    a[row, planet], a[row, index[f"c{s}"]] = 1.0, -1.0
                psi = 2.0 * math.pi * (i - 1) / count if p.planet_phasing == "sequential" else 0.0
                kind[row], stage[row] = kind_code, n
                k_mean[row], k_amp[row], unit_c[row] = k_m, k_a, c_unit
                err_amp[row] = p.error_amplitude
                err_phase[row] = z * psi + gamma
                has_backlash[row] = True
                row += 1
    for n in range(stages - 1):  # x_cs = u_c(n) - u_s(n+1)
        a[row, index[f"c{n + 1}"]], a[row, index[f"s{n + 2}"]] = 1.0, -1.0
        kind[row], stage[row] = SHAFT, n
        k_mean[row], fixed_c[row] = p.shaft_stiffness[n], p.shaft_damping[n]
        row += 1
    stiff_phase = err_phase + np.where(kind == SHAFT, 0.0, p.stiffness_phase_offset)

    # The rigid rotation of the whole train: the null vector of A (rank nb - 1).
    _, sing, vt = np.linalg.svd(a)
    if nb - np.sum(sing > 1e-9 * sing[0]) != 1:
        raise ValueError(f"connectivity has rank {np.sum(sing > 1e-9 * sing[0])}, expected {nb - 1}")
    rigid = vt[-1] / vt[-1][0] * 2.0  # sun 1 entry 2, as MODEL.md writes it

    w_d, m_eq1 = dimensional_scales(p.as_dict())
    force = np.zeros(nb)
    force[index["s1"]] = p.torque_in / p.sun_base_radius[0]
    last = index[f"c{stages}"]
    r_out = p.carrier_radius[-1]
    if p.balance_load:  # v . force = 0
        torque_out = p.torque_in / p.sun_base_radius[0] * rigid[index["s1"]] / rigid[last] * r_out
    else:
        torque_out = p.torque_out
    force[last] = -torque_out / r_out

    return GearTrain(
        params=p,
        channels=tuple(channels),
        bodies=tuple(bodies),
        connectivity=a,
        mass=mass,
        rigid_mode=rigid,
        w_d=w_d,
        m_eq1=m_eq1,
        kind=kind,
        stage=stage,
        mean_stiffness=k_mean,
        stiffness_amplitude=k_amp,
        unit_damping=unit_c,
        fixed_damping=fixed_c,
        error_amplitude=err_amp,
        error_phase=err_phase,
        stiffness_phase=stiff_phase,
        has_backlash=has_backlash,
        ratios=stage_frequency_ratios(p),
        force=force,
        torque_out=torque_out,
    )
