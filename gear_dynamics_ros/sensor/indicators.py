"""Condition indicators on an acceleration signal: RMS, peak, crest factor, kurtosis, sideband energy."""

from __future__ import annotations

import math

import numpy as np


def condition_indicators(a: np.ndarray, sample_rate: float, mesh_hz: float, carrier_hz: float,
                         harmonics: int = 3, sidebands: int = 3) -> dict[str, float]:
    """The standard statistical indicators and the energy around the mesh harmonics.

    sideband_energy: power in the lines m f_mesh +- k f_carrier (m = 1..harmonics,
    k = 1..sidebands), each the peak within one bin; mesh_energy: the lines m f_mesh;
    sideband_ratio = sideband_energy / mesh_energy.
    """
    a = np.asarray(a, dtype=float)
    if len(a) < 16:
        raise ValueError(f"condition indicators need at least 16 samples, got {len(a)}")
    mean = float(a.mean())
    d = a - mean
    var = float(np.mean(d * d))
    rms = float(np.sqrt(np.mean(a * a)))
    peak = float(np.max(np.abs(a)))
    kurt = float(np.mean(d ** 4) / var ** 2) if var > 0 else float("nan")
    window = np.hanning(len(a))
    spec = np.abs(np.fft.rfft(d * window)) ** 2
    freqs = np.fft.rfftfreq(len(a), 1.0 / sample_rate)
    df = freqs[1] - freqs[0]

    def line(f: float) -> float:
        if not 0 < f < freqs[-1]:
            return 0.0
        k = round(f / df)
        return float(spec[max(k - 1, 0): k + 2].max())

    mesh = sum(line(m * mesh_hz) for m in range(1, harmonics + 1))
    side = sum(line(m * mesh_hz + s * k * carrier_hz) for m in range(1, harmonics + 1)
               for k in range(1, sidebands + 1) for s in (-1, 1))
    return {
        "rms": rms,
        "peak": peak,
        "crest_factor": peak / rms if rms > 0 else float("nan"),
        "kurtosis": kurt,
        "mesh_energy": mesh,
        "sideband_energy": side,
        "sideband_ratio": side / mesh if mesh > 0 else math.inf,
    }
