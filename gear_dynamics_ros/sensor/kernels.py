"""Compiled per-sample loops of the virtual sensor (numba, cached): forces and the accelerometer chain.

numpy would need a dozen temporary arrays per batch for the same arithmetic; at
100 batches per second that overhead was a fifth of the simulation's own cost.
"""

from __future__ import annotations

import math

import numba as nb

_jit = nb.njit(cache=True, nogil=True)


@_jit
def mesh_forces(x, xdot, cos_phase, sin_phase, stage, k_mean, k_amp, cos_k, sin_k, is_shaft, backlash, c_w,
                b_c, out):
    """f = b_c (k(t) g(x) + c w_d x') per sample and coordinate; shafts without clearance."""
    for i in range(x.shape[0]):
        for l in range(x.shape[1]):
            n = stage[l]
            k = k_mean[l] + k_amp[l] * (cos_phase[i, n] * cos_k[l] - sin_phase[i, n] * sin_k[l])
            xl = x[i, l]
            if is_shaft[l]:
                g = xl
            elif xl > backlash:
                g = xl - backlash
            elif xl < -backlash:
                g = xl + backlash
            else:
                g = 0.0
            out[i, l] = b_c * (k * g + c_w[l] * xdot[i, l])


@nb.njit(cache=True, nogil=True, inline="always")
def _sosfilt_sample(sos, zi, y):
    """One sample through second-order sections (transposed direct form II)."""
    for s in range(sos.shape[0]):
        xin = y
        y = sos[s, 0] * xin + zi[s, 0]
        zi[s, 0] = sos[s, 1] * xin - sos[s, 4] * y + zi[s, 1]
        zi[s, 1] = sos[s, 2] * xin - sos[s, 5] * y
    return y


@_jit
def accelerometer(ring_forces, carrier, planet_angles, sensor_angle, width, sos_res, zi_res, sos_aa, zi_aa, out):
    """Planet-pass window, housing resonance and anti-alias filter (second-order sections, transposed
    direct form II, the state layout of scipy.signal.sosfilt's zi), sample by sample."""
    two_pi = 2.0 * math.pi
    inv_two_pi = 1.0 / two_pi
    half = 0.5 * width
    for i in range(ring_forces.shape[0]):
        f = 0.0
        for p in range(ring_forces.shape[1]):
            d = carrier[i] + planet_angles[p] - sensor_angle + math.pi
            d = d - two_pi * math.floor(d * inv_two_pi) - math.pi  # wrapped to [-pi, pi), as % would
            if abs(d) < half:
                f += 0.5 * (1.0 + math.cos(two_pi * d / width)) * ring_forces[i, p]
        out[i] = _sosfilt_sample(sos_aa, zi_aa, _sosfilt_sample(sos_res, zi_res, f))
