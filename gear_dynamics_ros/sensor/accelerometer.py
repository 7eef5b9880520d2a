"""A virtual accelerometer on the ring gear housing of one stage.

Each ring-planet mesh force reaches the sensor through a transfer path whose
gain depends on the planet's angular distance from the sensor as the carrier
turns (McFadden and Smith 1985; Inalpolat and Kahraman 2009): a Hann window of
angular width ``path_width`` centred on the sensor. The summed force drives one
housing mode (``resonance_hz``, ``resonance_damping``, modal mass
``modal_mass``): acceleration / force = s^2 / (m (s^2 + 2 zeta w s + w^2)).
An anti-alias low-pass (Butterworth, ``antialias_order``) and white noise at
``snr_db`` (relative to the running RMS of the noiseless signal) follow.
Filter states carry over between calls, so batches join seamlessly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal


@dataclass(frozen=True)
class AccelerometerSpec:
    stage: int = 0  # 0-based stage whose ring carries the sensor
    angle: float = 0.0  # rad, sensor position in the housing frame (planet 1 starts at 0)
    path_width: float = 2.0 * math.pi / 3.0  # rad, angular width of the transfer-path window
    resonance_hz: float = 9000.0  # Hz, housing/sensor mode
    resonance_damping: float = 0.05  # damping ratio of that mode, dimensionless
    modal_mass: float = 5.0  # kg
    antialias_hz: float = 20000.0  # Hz, low-pass cut-off
    antialias_order: int = 4
    snr_db: float = 40.0  # signal-to-noise ratio, dB (inf: no noise)
    seed: int = 0

    def validate(self, sample_rate: float) -> None:
        checks = [
            ("path_width", 0 < self.path_width <= 2 * math.pi, "in (0, 2 pi] rad"),
            ("resonance_hz", 0 < self.resonance_hz < sample_rate / 2, f"in (0, {sample_rate / 2:g}) Hz (Nyquist)"),
            ("resonance_damping", 0 < self.resonance_damping < 1, "in (0, 1)"),
            ("modal_mass", self.modal_mass > 0, "> 0 kg"),
            ("antialias_hz", 0 < self.antialias_hz < sample_rate / 2, f"in (0, {sample_rate / 2:g}) Hz"),
            ("antialias_order", 1 <= self.antialias_order <= 12, "1 to 12"),
            ("snr_db", self.snr_db > -40 or math.isinf(self.snr_db), "> -40 dB, or inf for no noise"),
        ]
        for name, ok, allowed in checks:
            value = getattr(self, name)
            if not (ok and (isinstance(value, int) or math.isfinite(value) or name == "snr_db")):
                raise ValueError(f"accelerometer {name} = {value!r}: allowed: {allowed}")


def path_gain(relative_angle: np.ndarray, width: float) -> np.ndarray:
    """Hann window of angular width ``width`` centred at 0 (angles wrapped to (-pi, pi])."""
    d = np.mod(relative_angle + math.pi, 2.0 * math.pi) - math.pi
    return np.where(np.abs(d) < width / 2, 0.5 * (1.0 + np.cos(2.0 * math.pi * d / width)), 0.0)


class VirtualAccelerometer:
    """Housing acceleration (m/s^2) from ring-planet mesh forces and the carrier angle."""

    def __init__(self, spec: AccelerometerSpec, planets: int, sample_rate: float):
        spec.validate(sample_rate)
        self.spec, self.planets, self.fs = spec, planets, float(sample_rate)
        w = 2.0 * math.pi * spec.resonance_hz
        w_warp = 2.0 * self.fs * math.tan(w / (2.0 * self.fs))  # pre-warp: the mode stays at resonance_hz
        b, a = signal.bilinear([1.0 / spec.modal_mass, 0.0, 0.0], [1.0, 2.0 * spec.resonance_damping * w_warp,
                                                                    w_warp ** 2], fs=self.fs)
        self._res = signal.tf2sos(b, a)
        self._aa = signal.butter(spec.antialias_order, spec.antialias_hz, fs=self.fs, output="sos")
        self._zi_res = np.zeros((self._res.shape[0], 2))
        self._zi_aa = np.zeros((self._aa.shape[0], 2))
        self._rng = np.random.default_rng(spec.seed)
        #: running RMS of the noiseless signal (nan until the first noisy batch; stays nan without noise);
        #: an array so that a SensorChain can hold the states of all its sensors side by side (these are
        #: then views into its arrays)
        self._rms = np.full(1, np.nan)
        self.planet_angles = 2.0 * math.pi * np.arange(planets) / planets

    @property
    def noise_gain(self) -> float:
        """Noise amplitude per unit RMS, 10^(-snr_db / 20) (0: no noise); fixed by the spec."""
        return 0.0 if math.isinf(self.spec.snr_db) else 10.0 ** (-self.spec.snr_db / 20.0)

    def force_at_sensor(self, ring_forces: np.ndarray, carrier_angle: np.ndarray) -> np.ndarray:
        """Sum over planets of path gain x ring-planet force (N), per sample."""
        rel = carrier_angle[:, None] + self.planet_angles[None, :] - self.spec.angle
        return np.sum(path_gain(rel, self.spec.path_width) * ring_forces, axis=1)

    def process(self, ring_forces: np.ndarray, carrier_angle: np.ndarray) -> np.ndarray:
        """Acceleration samples (m/s^2) for a batch; filter and noise state carry to the next batch.

        ring_forces: (n, planets) N. The same arithmetic as force_at_sensor followed by
        scipy.signal.sosfilt, compiled.
        """
        return self.process_columns(np.ascontiguousarray(ring_forces), np.arange(self.planets), carrier_angle)

    def draw_noise(self, out: np.ndarray) -> None:
        """Standard normal samples for a batch into out (nothing drawn without noise)."""
        if self.noise_gain > 0.0:
            self._rng.standard_normal(out=out)

    def process_columns(self, forces: np.ndarray, columns: np.ndarray, carrier_angle: np.ndarray) -> np.ndarray:
        """As process, with planet p's ring-mesh force in forces[:, columns[p]] (no copy of the table)."""
        from .kernels import accelerometers, planet_offsets

        columns = np.asarray(columns, dtype=np.int64)
        if len(columns) != self.planets or (len(columns) and not 0 <= columns.min() <= columns.max() < forces.shape[1]):
            raise ValueError(f"columns {columns.tolist()}: allowed: {self.planets} indices into the "
                             f"{forces.shape[1]} columns of forces")
        n = len(carrier_angle)
        out = np.empty((n, 1))
        noise = np.empty((1, n))
        self.draw_noise(noise[0])
        # the running RMS moves by n / fs per batch: about a second's memory, so the noise level does not
        # jump from batch to batch
        accelerometers(forces, columns[None, :],
                       np.ascontiguousarray(carrier_angle, dtype=np.float64)[None, :],
                       planet_offsets(self.planet_angles, self.spec.angle)[None, :], np.array([self.spec.path_width]),
                       self._res[None], self._zi_res[None], self._aa[None], self._zi_aa[None], noise,
                       np.array([self.noise_gain]), self._rms, min(1.0, n / self.fs), out, 0)
        return out[:, 0]
