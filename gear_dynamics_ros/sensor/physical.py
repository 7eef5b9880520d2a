"""Physical outputs of the model: mesh forces (N) and displacements (m), the input shaft's angle.

The stepper's samples are dimensionless (MODEL.md section 5); this module turns
them into what instruments measure. No ROS here. The sensor chain computes them in
one compiled pass (kernels.sensor_batch); the numpy functions here are the plain
formulation the tests check that pass against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.train import SHAFT, GearTrain, mesh_per_sun_turn


@dataclass(frozen=True)
class PhysicalScales:
    """Per-coordinate constants that turn (xbar, xbar', phase) into SI."""

    b_c: float  # m
    w_d: float  # rad/s
    k_mean: np.ndarray  # N/m
    k_amp: np.ndarray  # N/m
    stiffness_phase: np.ndarray  # rad
    stage: np.ndarray
    is_shaft: np.ndarray
    cos_stiffness_phase: np.ndarray
    sin_stiffness_phase: np.ndarray

    @classmethod
    def of(cls, train: GearTrain) -> PhysicalScales:
        return cls(train.nominal_clearance, train.w_d, train.mean_stiffness, train.stiffness_amplitude,
                   train.stiffness_phase, train.stage, train.kind == SHAFT, np.cos(train.stiffness_phase),
                   np.sin(train.stiffness_phase))


def backlash_function(x: np.ndarray, b: float) -> np.ndarray:
    """g(x) of MODEL.md Eq. 7, vectorised: x - clip(x, -b, b) is x - b above b, 0 inside, x + b below -b."""
    return x - np.clip(x, -b, b)


def carrier_angle(train: GearTrain, stage: int, phase: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """Carrier angle of a stage (rad, wrapped to [0, 2 pi)): w_m = w_c Z_r with the ring fixed.

    The whole mesh cycles are reduced modulo Z_r first, so the angle keeps full
    precision however long the run.
    """
    z_r = train.params.ring_teeth[stage]
    cycles = np.mod(turns[:, stage], z_r)
    return (2.0 * math.pi * cycles + phase[:, stage]) / z_r


def input_shaft_angle(train: GearTrain, phase: np.ndarray, turns: np.ndarray) -> np.ndarray:
    """Angle of sun 1 (rad, unwrapped from the start of the run; its rigid rotation)."""
    ratio = mesh_per_sun_turn(train.params.sun_teeth[0], train.params.ring_teeth[0])
    return (2.0 * math.pi * turns[:, 0] + phase[:, 0]) / ratio


def once_per_revolution(t: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Times (s) at which the unwrapped shaft angle crosses 2 pi k, linearly interpolated between samples."""
    rev = np.floor(angle / (2.0 * math.pi))
    idx = np.flatnonzero(np.diff(rev) > 0)
    target = (rev[idx + 1]) * 2.0 * math.pi
    frac = (target - angle[idx]) / (angle[idx + 1] - angle[idx])
    return t[idx] + frac * (t[idx + 1] - t[idx])
