"""Compiled per-sample loops of the virtual sensor (numba, cached): the physical outputs and the accelerometer
chain.

numpy would need a dozen temporary arrays per batch for the same arithmetic; at
100 batches per second that overhead was a fifth of the simulation's own cost.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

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


@nb.njit(cache=True, nogil=True, inline="always")
def _accelerometers(forces, columns, carrier, planet_offset, width, sos_res, zi_res, sos_aa, zi_aa, noise, noise_gain,
                    rms, alpha, out, out_col):
    """Each stage k's sensor into out[:, out_col + k]: planet-pass window, housing resonance and anti-alias
    filter (second-order sections, transposed direct form II, the state layout of scipy.signal.sosfilt's
    zi), sample by sample, then the noise.

    Planet p of stage k has its ring-mesh force in forces[i, columns[k, p]] (read in place from the
    published table; a column < 0 pads a stage with fewer planets) and is at carrier[k, i] + planet_offset[k, p]
    - pi from the sensor (planet_offset: planet angle - sensor angle + pi, wrapped to [0, 2 pi), see
    planet_offsets). Noise: with noise_gain[k] > 0,
    noise[k] (standard normal) times noise_gain[k] times the running RMS rms[k] of the noiseless
    signal, which is first moved towards this batch's RMS by the fraction alpha (rms[k] nan: none yet).
    """
    two_pi = 2.0 * math.pi
    inv_two_pi = 1.0 / two_pi
    n = forces.shape[0]
    for k in range(columns.shape[0]):
        half = 0.5 * width[k]
        col = out_col + k
        sq = 0.0
        for i in range(n):
            f = 0.0
            for p in range(columns.shape[1]):
                if columns[k, p] < 0:
                    break
                d = carrier[k, i] + planet_offset[k, p]
                if d >= two_pi:  # a carrier angle in [0, 2 pi), as the chain gives: one subtraction wraps it
                    d -= two_pi
                if not 0.0 <= d < two_pi:  # any other angle
                    d -= two_pi * math.floor(d * inv_two_pi)
                d -= math.pi  # the distance from the sensor in [-pi, pi), as % would give
                if abs(d) < half:
                    f += 0.5 * (1.0 + math.cos(two_pi * d / width[k])) * forces[i, columns[k, p]]
            y = _sosfilt_sample(sos_aa[k], zi_aa[k], _sosfilt_sample(sos_res[k], zi_res[k], f))
            out[i, col] = y
            sq += y * y
        if n and noise_gain[k] > 0.0:
            batch_rms = math.sqrt(sq / n)
            rms[k] = batch_rms if rms[k] != rms[k] else (1.0 - alpha) * rms[k] + alpha * batch_rms
            scale = rms[k] * noise_gain[k]
            for i in range(n):
                out[i, col] += noise[k, i] * scale


@_jit
def accelerometers(forces, columns, carrier, planet_offset, width, sos_res, zi_res, sos_aa, zi_aa, noise, noise_gain,
                   rms, alpha, out, out_col):
    """_accelerometers on its own (one sensor's batch, or several)."""
    _accelerometers(forces, columns, carrier, planet_offset, width, sos_res, zi_res, sos_aa, zi_aa, noise, noise_gain,
                    rms, alpha, out, out_col)


def planet_offsets(planet_angles, sensor_angle):
    """planet_offset of _accelerometers: planet angle - sensor angle + pi, wrapped to [0, 2 pi)."""
    off = np.mod(np.asarray(planet_angles, dtype=np.float64) - sensor_angle + math.pi, 2.0 * math.pi)
    return np.where(off >= 2.0 * math.pi, 0.0, off)


@nb.njit(cache=True, nogil=True, inline="always")
def _physical_rows(t, x, xdot, phase, cos_phase, sin_phase, turns, stage, k_mean, k_amp, cos_k, sin_k, is_shaft,
                   backlash, c_w, b_c, ring_teeth, sun_ratio, table, carrier, shaft_angle, unwrapped, last_t,
                   last_angle, pulses):
    """One batch of the physical outputs, written where they are published from:

    table[i] = [t, forces (N), displacements (m)] (the mesh_physical rows), carrier[n, i] the carrier
    angle of stage n (rad in [0, 2 pi), whole mesh cycles reduced modulo Z_r first, so the angle keeps
    full precision however long the run), shaft_angle[i] the input shaft angle wrapped to [0, 2 pi) and
    unwrapped[i] the same unwrapped (rad). cos_phase, sin_phase: of phase (the stepper's own, from
    its block). Returns the number of once-per-revolution pulses written to pulses: the times (s) where the
    unwrapped angle crosses 2 pi k, linearly interpolated between samples, the first interval starting at
    (last_t, last_angle), the previous batch's last sample (last_t nan: none).
    """
    n_pulses = 0
    two_pi = 2.0 * math.pi
    nc = x.shape[1]
    nst = carrier.shape[0]
    # the backlash of each coordinate's g(x) (0 for a shaft: g(x) = x), so that g needs no branches
    clear = np.empty(nc)
    for l in range(nc):
        clear[l] = 0.0 if is_shaft[l] else backlash
    # whole mesh cycles change about once in ten samples: the modulo Z_r is redone only then
    last_turn = np.full(nst, -1, dtype=np.int64)
    cycles = np.zeros(nst, dtype=np.int64)
    rev_prev = math.floor(last_angle / two_pi)
    for i in range(x.shape[0]):
        table[i, 0] = t[i]
        a = (two_pi * turns[i, 0] + phase[i, 0]) / sun_ratio
        unwrapped[i] = a
        rev = math.floor(a / two_pi)
        t0, a0 = (last_t, last_angle) if i == 0 else (t[i - 1], unwrapped[i - 1])
        if t0 == t0 and rev > rev_prev:  # noqa: PLR0124 - t0 nan: no sample before
            pulses[n_pulses] = t0 + (rev * two_pi - a0) / (a - a0) * (t[i] - t0)
            n_pulses += 1
        rev_prev = rev
        w = a - two_pi * rev
        shaft_angle[i] = w if w < two_pi else 0.0
        for n in range(nst):
            if turns[i, n] != last_turn[n]:
                last_turn[n] = turns[i, n]
                cycles[n] = turns[i, n] % ring_teeth[n]
            carrier[n, i] = (two_pi * cycles[n] + phase[i, n]) / ring_teeth[n]
        for l in range(nc):
            n = stage[l]
            k = k_mean[l] + k_amp[l] * (cos_phase[i, n] * cos_k[l] - sin_phase[i, n] * sin_k[l])
            xl = x[i, l]
            g = xl - min(max(xl, -clear[l]), clear[l])  # x - b, 0 or x + b; x for a shaft
            table[i, 1 + l] = b_c * (k * g + c_w[l] * xdot[i, l])
            table[i, 1 + nc + l] = b_c * xl
    return n_pulses


@_jit
def sensor_batch(t, x, xdot, phase, cos_phase, sin_phase, turns, stage, k_mean, k_amp, cos_k, sin_k, is_shaft,
                 backlash, c_w, b_c, ring_teeth, sun_ratio, table, carrier, unwrapped, last_t, last_angle, pulses,
                 columns, planet_offset, width, sos_res, zi_res, sos_aa, zi_aa, noise, noise_gain, rms, alpha, accel):
    """One batch of the whole sensor chain in one call: _physical_rows into table (mesh_physical) and the
    carrier angles, then _accelerometers into accel[:, 1:1 + stages] (the accelerometer rows; the input shaft
    angle goes to accel[:, -1] and t to accel[:, 0]). Returns the number of tachometer pulses."""
    n_pulses = _physical_rows(t, x, xdot, phase, cos_phase, sin_phase, turns, stage, k_mean, k_amp, cos_k, sin_k,
                              is_shaft, backlash, c_w, b_c, ring_teeth, sun_ratio, table, carrier, accel[:, -1],
                              unwrapped, last_t, last_angle, pulses)
    for i in range(t.shape[0]):
        accel[i, 0] = t[i]
    _accelerometers(table, columns, carrier, planet_offset, width, sos_res, zi_res, sos_aa, zi_aa, noise, noise_gain,
                    rms, alpha, accel, 1)
    return n_pulses
