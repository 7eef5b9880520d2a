"""Compiled per-sample loops of the virtual sensor (numba, cached): the physical outputs and the accelerometer
chain.

numpy would need a dozen temporary arrays per batch for the same arithmetic; at
100 batches per second that overhead was a fifth of the simulation's own cost.
"""

from __future__ import annotations

import math

import numba as nb

_jit = nb.njit(cache=True, nogil=True)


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
def accelerometer(forces, columns, carrier, planet_angles, sensor_angle, width, sos_res, zi_res, sos_aa, zi_aa, out):
    """Planet-pass window, housing resonance and anti-alias filter (second-order sections, transposed
    direct form II, the state layout of scipy.signal.sosfilt's zi), sample by sample. Planet p's
    ring-mesh force is forces[i, columns[p]] (read in place from the published table)."""
    two_pi = 2.0 * math.pi
    inv_two_pi = 1.0 / two_pi
    half = 0.5 * width
    for i in range(forces.shape[0]):
        f = 0.0
        for p in range(columns.shape[0]):
            d = carrier[i] + planet_angles[p] - sensor_angle + math.pi
            d = d - two_pi * math.floor(d * inv_two_pi) - math.pi  # wrapped to [-pi, pi), as % would
            if abs(d) < half:
                f += 0.5 * (1.0 + math.cos(two_pi * d / width)) * forces[i, columns[p]]
        out[i] = _sosfilt_sample(sos_aa, zi_aa, _sosfilt_sample(sos_res, zi_res, f))


@_jit
def physical_batch(t, x, xdot, phase, cos_phase, sin_phase, turns, stage, k_mean, k_amp, cos_k, sin_k, is_shaft,
                   backlash, c_w, b_c, ring_teeth, sun_ratio, table, carrier, shaft_angle, unwrapped, last_t,
                   last_angle, pulses):
    """One batch of the physical outputs, written where they are published from:

    table[i] = [t, forces (N), displacements (m)] (the mesh_physical rows), carrier[n, i] the carrier
    angle of stage n (rad in [0, 2 pi), whole mesh cycles reduced modulo Z_r first, so the angle keeps
    full precision however long the run), shaft_angle[i] the input shaft angle wrapped to [0, 2 pi) and
    unwrapped[i] the same unwrapped (rad). cos_phase, sin_phase: of phase (numpy computes them faster,
    vectorised). Returns the number of once-per-revolution pulses written to pulses: the times (s) where the
    unwrapped angle crosses 2 pi k, linearly interpolated between samples, the first interval starting at
    (last_t, last_angle), the previous batch's last sample (last_t nan: none).
    """
    n_pulses = 0
    two_pi = 2.0 * math.pi
    nc = x.shape[1]
    nst = carrier.shape[0]
    for i in range(x.shape[0]):
        table[i, 0] = t[i]
        a = (two_pi * turns[i, 0] + phase[i, 0]) / sun_ratio
        unwrapped[i] = a
        t0, a0 = (last_t, last_angle) if i == 0 else (t[i - 1], unwrapped[i - 1])
        if t0 == t0:  # not nan
            rev = math.floor(a / two_pi)
            if rev > math.floor(a0 / two_pi):
                pulses[n_pulses] = t0 + (rev * two_pi - a0) / (a - a0) * (t[i] - t0)
                n_pulses += 1
        w = a - two_pi * math.floor(a / two_pi)
        shaft_angle[i] = w if w < two_pi else 0.0
        for n in range(nst):
            z = ring_teeth[n]
            cycles = turns[i, n] % z
            carrier[n, i] = (two_pi * cycles + phase[i, n]) / z
        for l in range(nc):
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
            table[i, 1 + l] = b_c * (k * g + c_w[l] * xdot[i, l])
            table[i, 1 + nc + l] = b_c * xl
    return n_pulses
