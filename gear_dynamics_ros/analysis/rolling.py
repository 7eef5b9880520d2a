"""Rolling-window analysis of a live sample stream: Welch spectra, mesh orders, motion class.

No ROS here: :class:`RollingAnalysis` is fed arrays (sample batches and Poincare
events, as decoded from sim_node's messages or read from a file) and answers
:meth:`~RollingAnalysis.spectrum` and :meth:`~RollingAnalysis.motion_input`;
:func:`classify_motion` is :func:`gear_dynamics_ros.analysis.motion.classify`
on that input, so the live verdict is the offline one on the same points.

Windows
    Samples are kept per batch, indexed by their sample number k = t * sample_rate
    (integers; the stream is uniform). A batch whose first k is not the previous
    batch's last k + 1 is a gap: counted, and the windows restart. After every
    :meth:`~RollingAnalysis.reset` (operating-point change, new stream, gap) the
    samples and events of the next ``settle_s`` seconds (plus any speed ramp) are
    discarded, then the windows refill; until they are full the state is
    "settling" and no spectrum or verdict is given. A window therefore never
    spans two operating points.
Spectrum
    One-sided Welch PSD (Hann window, constant detrend, ``welch_length`` samples
    per segment, ``welch_overlap`` fraction of overlap) of the last
    ``spectrum_window_s`` seconds, in 1/Hz of the dimensionless channel
    (xbar^2/Hz; times b_c^2 for m^2/Hz). Peaks are local maxima of the PSD
    (DC excluded), strongest first, also as orders of the stage mesh frequencies.
Motion
    The last ``classify_window`` Poincare values of ``classify_channel``,
    classified with ``scale`` = the range of that channel's samples over the
    same span [t_first, t_last], and no Lyapunov exponent: an aperiodic window
    is "chaotic" when the 0-1 test gives K > 0.5, else "quasi-periodic".
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..model.parameters import ParameterSpec
from ..model.train import mesh_per_sun_turn
from .motion import MAX_PERIOD, MotionClass, classify

SETTLING = "settling"
#: a Poincare event time may lie this many sample intervals beyond a sample and still count as on it
_K_EPS = 1e-6
MAX_CHANNELS = 16


# ---------------------------------------------------------------------- settings


def _setting(name: str, kind: str, default: Any, unit: str, description: str, low: float | None = None,
            high: float | None = None) -> ParameterSpec:
    """One analysis setting (a runtime parameter of analysis_node): default, unit, bounds (inclusive), meaning."""
    allowed = {"str[]": f"1 to {MAX_CHANNELS} distinct channel names of the stream",
               "str": "a channel name of the stream"}.get(kind, "")
    return ParameterSpec(name, kind, unit, description, low=low, high=high, default=default, runtime=True,
                         allowed_text=allowed)


SETTINGS: tuple[ParameterSpec, ...] = (
    _setting("spectrum_channels", "str[]", ("x_r1p1",), "", "channels whose Welch spectrum is published"),
    _setting("welch_length", "int", 8192, "samples",
            "samples per Welch segment (bin width = sample_rate / welch_length; 8192 -> 6.25 Hz at 51.2 kHz); "
            "at most the spectrum window", 16, 1 << 20),
    _setting("welch_overlap", "float", 0.5, "", "overlap of consecutive Welch segments, fraction of a segment",
            0.0, 0.95),
    _setting("spectrum_window_s", "float", 1.0, "s", "simulated time the spectrum is computed over", 0.01, 60.0),
    _setting("spectrum_peaks", "int", 5, "", "dominant peaks per channel reported on /diagnostics", 1, 20),
    _setting("classify_window", "int", 256, "events",
            f"Poincare events classified (the 0-1 test needs 100; period-n up to n = {MAX_PERIOD})", 100, 4096),
    _setting("classify_channel", "str", "x_r1p1", "", "channel whose Poincare values are classified"),
    _setting("settle_s", "float", 0.05, "s",
            "simulated time discarded after an operating-point change (batches in flight and the transient), "
            "before the windows refill", 0.0, 10.0),
)
SETTINGS_BY_NAME = {s.name: s for s in SETTINGS}


@dataclass(frozen=True)
class AnalysisSettings:
    """What the windows hold and how they are analysed (see :data:`SETTINGS` for units and bounds)."""

    spectrum_channels: tuple[str, ...] = ("x_r1p1",)
    welch_length: int = 8192
    welch_overlap: float = 0.5
    spectrum_window_s: float = 1.0
    spectrum_peaks: int = 5
    classify_window: int = 256
    classify_channel: str = "x_r1p1"
    settle_s: float = 0.05

    def replace(self, **changes: Any) -> AnalysisSettings:
        if "spectrum_channels" in changes:
            changes["spectrum_channels"] = tuple(changes["spectrum_channels"])
        return replace(self, **changes)

    @property
    def channels(self) -> tuple[str, ...]:
        """The channels the windows keep: the spectrum channels, then the classify channel."""
        return tuple(dict.fromkeys((*self.spectrum_channels, self.classify_channel)))

    def check(self, channels: Sequence[str] | None = None, sample_rate: float | None = None) -> str | None:
        """The reason these settings are refused, or None. ``channels``, ``sample_rate``: the stream's, if known."""
        for spec in SETTINGS:
            value = getattr(self, spec.name)
            if spec.kind in ("int", "float"):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                        spec.kind == "int" and not isinstance(value, int)):
                    return f"{spec.name} = {value!r}: wrong type; allowed: {spec.allowed()}"
                if not math.isfinite(value) or not spec.low <= value <= spec.high:
                    unit = f" {spec.unit}" if spec.unit else ""
                    return f"{spec.name} = {value!r}{unit}: out of range; allowed: {spec.allowed()}"
        names = list(self.spectrum_channels)
        if not 1 <= len(names) <= MAX_CHANNELS or len(set(names)) != len(names):
            return f"spectrum_channels = {names!r}: allowed: {SETTINGS_BY_NAME['spectrum_channels'].allowed()}"
        for name, value in [("spectrum_channels", c) for c in names] + [("classify_channel", self.classify_channel)]:
            if not isinstance(value, str) or not value:
                return f"{name}: channel {value!r} is not a name; allowed: {SETTINGS_BY_NAME[name].allowed()}"
            if channels is not None and value not in channels:
                return f"{name}: unknown channel {value!r}; allowed: {', '.join(channels)}"
        if sample_rate is not None:
            window = round(self.spectrum_window_s * sample_rate)
            if self.welch_length > window:
                return (f"welch_length = {self.welch_length} samples is longer than the spectrum window "
                        f"({self.spectrum_window_s:g} s = {window} samples at {sample_rate:g} Hz); allowed: "
                        f"welch_length <= {window}, or a longer spectrum_window_s")
        return None


# ---------------------------------------------------------------------- the stream


@dataclass(frozen=True)
class StreamInfo:
    """What the analysis needs of sim_node's stream description."""

    sample_rate: float  # Hz
    channels: tuple[str, ...]  # mesh coordinates, in the order of the batch's x columns
    w_d: float  # rad/s
    parameters: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_description(cls, doc: Mapping[str, Any]) -> StreamInfo:
        """From the JSON document of ``mesh_displacement/description``; ValueError if it lacks a field."""
        try:
            rate = float(doc["sample_rate_hz"])
            columns = list(doc["columns"])
            w_d = float(doc["w_d_rad_s"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"stream description without a usable {err}; expected sample_rate_hz, columns, "
                             "w_d_rad_s") from None
        if not (math.isfinite(rate) and rate > 0 and math.isfinite(w_d) and w_d > 0):
            raise ValueError(f"stream description: sample_rate_hz = {rate!r}, w_d_rad_s = {w_d!r}; allowed: > 0")
        channels = tuple(c for c in columns[1:] if not c.startswith("xdot_"))
        return cls(rate, channels, w_d, dict(doc.get("parameters", {})))

    @property
    def input_speed(self) -> float:
        """Sun-1 speed in rad/s (the accepted value sim_node reports), nan if unknown."""
        try:
            return float(self.parameters["input_speed"])
        except (KeyError, TypeError, ValueError):
            return float("nan")

    def mesh_frequencies(self) -> np.ndarray:
        """Mesh frequency of every stage in Hz at :attr:`input_speed` (nan where unknown)."""
        try:
            return mesh_frequencies_hz(self.parameters, self.w_d, self.input_speed)
        except ValueError:
            return np.full(max(1, len(self.parameters.get("planets", ()))), np.nan)


def mesh_frequencies_hz(parameters: Mapping[str, Any], w_d: float, input_speed: float) -> np.ndarray:
    """Mesh frequency of each stage in Hz: f_m1 = omega_m w_d / (2 pi), f_mn = f_m1 / R_n.

    omega_m = input_speed Z_s1 Z_r1 / ((Z_s1 + Z_r1) w_d) for a sun-1 speed in rad/s;
    R_n is the model's stage frequency ratio (``frequency_ratio_mode`` 'given' or
    'geometric'). ValueError if the parameters are incomplete or invalid.
    """
    from ..model.parameters import SPECS_BY_NAME, ParameterError, validate
    from ..model.train import stage_frequency_ratios

    try:
        p = validate({k: v for k, v in parameters.items() if k in SPECS_BY_NAME})
    except ParameterError as err:
        raise ValueError(f"cannot derive mesh frequencies: {err}") from None
    ratio = mesh_per_sun_turn(p.sun_teeth[0], p.ring_teeth[0])
    omega_m = p.omega_m if not math.isfinite(input_speed) else input_speed * ratio / w_d
    return omega_m * w_d / (2 * math.pi) / stage_frequency_ratios(p)


# ---------------------------------------------------------------------- spectra


def welch_psd(values: np.ndarray, sample_rate: float, length: int, overlap: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD of each column of values (n, c): (frequency in Hz (bins,), PSD in 1/Hz (bins, c)).

    Hann window (periodic, as scipy.signal.get_window gives it), constant detrend,
    ``length`` samples per segment (at most n), round(overlap * length) samples of
    overlap, the full segments from the first sample on, mean of the periodograms:
    scipy.signal.welch's estimate with those settings (the tests compare the two).
    Written out in numpy because scipy's general implementation took 24 ms for the
    node's 1 s window at 51.2 kHz on this machine, a quarter of the analysis node's CPU
    at 2 spectra a second; this takes a few.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    length = min(int(length), len(values))
    noverlap = min(round(overlap * length), length - 1)
    step = length - noverlap
    count = (len(values) - noverlap) // step
    window = _hann(length)
    frequency = np.fft.rfftfreq(length, 1.0 / sample_rate)
    psd = np.zeros((len(frequency), values.shape[1]))
    for i in range(count):  # segment by segment: no (segments x length) copy
        segment = values[i * step : i * step + length]
        spectrum = np.fft.rfft((segment - segment.mean(axis=0)) * window[:, None], axis=0)
        psd += spectrum.real ** 2 + spectrum.imag ** 2
    psd *= 1.0 / (count * sample_rate * float(np.dot(window, window)))
    if length % 2:
        psd[1:] *= 2.0
    else:
        psd[1:-1] *= 2.0
    return frequency, psd


def _hann(n: int) -> np.ndarray:
    """The periodic (DFT-even) Hann window of n samples (one sample: 1, as scipy gives it)."""
    if n == 1:
        return np.ones(1)
    return 0.5 - 0.5 * np.cos(2.0 * math.pi * np.arange(n) / n)


@dataclass(frozen=True)
class Peak:
    frequency_hz: float
    psd: float  # 1/Hz of the dimensionless channel
    order_m1: float  # frequency / stage-1 mesh frequency (nan if unknown)
    order_m2: float  # frequency / stage-2 mesh frequency (nan for a single stage or unknown)


def dominant_peaks(frequency: np.ndarray, psd: np.ndarray, count: int, mesh_hz: Sequence[float] = ()) -> list[Peak]:
    """The ``count`` strongest local maxima of a PSD (DC excluded), strongest first."""
    p = np.asarray(psd, dtype=float)
    if len(p) < 3:
        return []
    inner = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:])) + 1
    if p[-1] > p[-2]:
        inner = np.append(inner, len(p) - 1)
    top = inner[np.argsort(p[inner], kind="stable")[::-1][:count]]
    f_m1 = float(mesh_hz[0]) if len(mesh_hz) > 0 else float("nan")
    f_m2 = float(mesh_hz[1]) if len(mesh_hz) > 1 else float("nan")
    out = []
    for i in top:
        f = float(frequency[i])
        out.append(Peak(f, float(p[i]), f / f_m1 if f_m1 > 0 else float("nan"),
                        f / f_m2 if f_m2 > 0 else float("nan")))
    return out


@dataclass(frozen=True)
class Spectrum:
    """One rolling spectrum: rows = bins, one PSD column per channel."""

    frequency: np.ndarray  # Hz, (bins,)
    psd: np.ndarray  # 1/Hz, (bins, channels)
    channels: tuple[str, ...]
    t_first: float  # s, first sample of the window
    t_last: float  # s, last sample
    welch_length: int
    segments: int
    mesh_hz: tuple[float, ...]  # per stage
    peaks: dict[str, list[Peak]]

    @property
    def bin_hz(self) -> float:
        return float(self.frequency[1] - self.frequency[0]) if len(self.frequency) > 1 else float("nan")

    def table(self) -> np.ndarray:
        """(bins, 1 + channels): frequency_hz, then the PSD columns."""
        return np.column_stack((self.frequency, self.psd))


# ---------------------------------------------------------------------- motion


@dataclass(frozen=True)
class MotionInput:
    """A full Poincare window and the scale it is classified with."""

    points: np.ndarray  # (classify_window,) values of the channel at the events
    t: np.ndarray  # (classify_window,) event times, s
    scale: float  # range of the channel's samples over [t[0], t[-1]]
    channel: str
    generation: int  # RollingAnalysis.generation when taken: a result for an older one is stale


@dataclass(frozen=True)
class MotionReport:
    """The verdict published on ``motion`` (label "settling" until the window is full)."""

    label: str
    channel: str
    window: int  # events in the window (while settling: collected so far)
    window_needed: int
    period: int | None = None
    distinct_points: int | None = None
    zero_one_k: float | None = None
    attractor_size: float | None = None
    t_first: float | None = None
    t_last: float | None = None

    @property
    def settling(self) -> bool:
        return self.label == SETTLING

    def as_dict(self) -> dict[str, Any]:
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {
            "label": self.label, "period": self.period, "distinct_points": self.distinct_points,
            "zero_one_k": clean(self.zero_one_k), "attractor_size": clean(self.attractor_size),
            "window": self.window, "t_first": self.t_first, "t_last": self.t_last, "channel": self.channel,
            "window_needed": self.window_needed, "chaos_decided_by": "0-1 test (K > 0.5), no Lyapunov exponent",
        }


def classify_motion(inp: MotionInput, window_needed: int | None = None) -> tuple[MotionReport, MotionClass]:
    """:func:`~gear_dynamics_ros.analysis.motion.classify` of the window (scale = its sample range, no Lyapunov)."""
    result = classify(inp.points, scale=inp.scale)
    n = len(inp.points)
    report = MotionReport(result.label, inp.channel, n, window_needed or n, result.period, result.distinct_points,
                          result.zero_one_k, result.attractor_size, float(inp.t[0]), float(inp.t[-1]))
    return report, result


# ---------------------------------------------------------------------- windows


class SampleWindow:
    """Contiguous samples of a few channels, stored per batch as (first sample index k, values (n, c))."""

    def __init__(self) -> None:
        self._chunks: deque[tuple[int, np.ndarray]] = deque()
        self._count = 0

    def __len__(self) -> int:
        return self._count

    @property
    def start(self) -> int | None:
        """k of the first sample held (None if empty)."""
        return self._chunks[0][0] if self._chunks else None

    @property
    def end(self) -> int | None:
        """k one past the last sample held (None if empty)."""
        return self._chunks[-1][0] + len(self._chunks[-1][1]) if self._chunks else None

    def clear(self) -> None:
        self._chunks.clear()
        self._count = 0

    def append(self, k0: int, values: np.ndarray) -> None:
        if len(values) == 0:
            return
        if self._chunks and k0 != self.end:
            raise ValueError(f"samples from k = {k0} do not continue the window (ends before k = {self.end})")
        self._chunks.append((k0, values))
        self._count += len(values)

    def trim_before(self, k: int) -> None:
        """Drop samples with index < k."""
        while self._chunks and self._chunks[0][0] + len(self._chunks[0][1]) <= k:
            self._count -= len(self._chunks.popleft()[1])
        if self._chunks and self._chunks[0][0] < k:
            k0, v = self._chunks.popleft()
            self._chunks.appendleft((k, v[k - k0:]))
            self._count -= k - k0

    def take(self, k_lo: int, k_hi: int) -> np.ndarray:
        """Values of the samples k_lo <= k < k_hi (clipped to what is held)."""
        parts = []
        for k0, v in self._chunks:
            lo, hi = max(k_lo - k0, 0), min(k_hi - k0, len(v))
            if lo < hi:
                parts.append(v[lo:hi])
        if not parts:
            width = self._chunks[0][1].shape[1] if self._chunks else 0
            return np.empty((0, width))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)


@dataclass
class _Events:
    t: np.ndarray = field(default_factory=lambda: np.empty(0))
    v: np.ndarray = field(default_factory=lambda: np.empty(0))


class RollingAnalysis:
    """Rolling windows over one stream; fed batches and events, reset on operating-point changes."""

    def __init__(self, settings: AnalysisSettings | None = None) -> None:
        self._settings = settings or AnalysisSettings()
        self.stream: StreamInfo | None = None
        self.mesh_hz: tuple[float, ...] = ()
        self._samples = SampleWindow()
        self._events = _Events()
        self._columns: list[int] = []  # stream coordinate index of each window column
        self._cut: int | None = None  # samples (and events) before this k are discarded
        self._settle_pending = 0  # samples to settle once the first batch after a reset gives the cut
        self._last_end: int | None = None  # k one past the last sample received (gap detection)
        self.generation = 0
        self.resets = 0
        self.last_reset = "none"
        self.gaps = 0
        self.missing_samples = 0
        self.batches = 0
        self.events_received = 0
        self.channel_error: str | None = None

    # -- configuration

    @property
    def settings(self) -> AnalysisSettings:
        return self._settings

    def configure(self, settings: AnalysisSettings) -> None:
        """New settings; the windows restart only if the channels they hold change."""
        old, self._settings = self._settings, settings
        if settings.channels != old.channels:
            self._bind_columns()
            self.reset(f"channels changed to {list(settings.channels)}", settle=False)

    def set_stream(self, info: StreamInfo, reason: str = "new stream description") -> None:
        """A (new) stream description: the windows restart (settling includes any speed ramp to the new speed)."""
        ramp_s = 0.0
        if self.stream is not None:
            limit = float(info.parameters.get("speed_ramp_limit", 0.0) or 0.0)
            old, new = self.stream.input_speed, info.input_speed
            if limit > 0 and math.isfinite(old) and math.isfinite(new):
                ramp_s = abs(new - old) / limit
        if self.stream is not None and info.sample_rate != self.stream.sample_rate:
            self._last_end = None
        self.stream = info
        self.mesh_hz = tuple(float(f) for f in info.mesh_frequencies())
        self._bind_columns()
        self.reset(reason, extra_s=ramp_s)

    def _bind_columns(self) -> None:
        self.channel_error = None
        self._columns = []
        if self.stream is None:
            return
        missing = [c for c in self._settings.channels if c not in self.stream.channels]
        if missing:
            self.channel_error = (f"channel(s) {', '.join(missing)} not in the stream; "
                                  f"allowed: {', '.join(self.stream.channels)}")
            return
        self._columns = [self.stream.channels.index(c) for c in self._settings.channels]

    def reset(self, reason: str, extra_s: float = 0.0, settle: bool = True) -> None:
        """Empty the windows; discard the next settle_s (+ extra_s) seconds of samples and events."""
        self._samples.clear()
        self._events = _Events()
        self.generation += 1
        self.resets += 1
        self.last_reset = reason
        rate = self.stream.sample_rate if self.stream else 0.0
        settle_n = math.ceil(((self._settings.settle_s if settle else 0.0) + extra_s) * rate)
        if self._last_end is None:
            self._cut, self._settle_pending = None, settle_n
        else:
            self._cut, self._settle_pending = self._last_end + settle_n, 0

    # -- data

    def add_batch(self, t: np.ndarray, x: np.ndarray) -> str | None:
        """A batch of samples: t in s (n,), x (n, coordinates). Returns a description of a gap before it, or None."""
        if self.stream is None or len(t) == 0:
            return None
        rate = self.stream.sample_rate
        k0 = round(float(t[0]) * rate)
        n = len(t)
        self.batches += 1
        gap = None
        k_last = round(float(t[-1]) * rate)
        if self._last_end is not None and k0 != self._last_end:
            missing = k0 - self._last_end
            self.gaps += 1
            self.missing_samples += max(missing, 0)
            gap = (f"t = {t[0]:.6f} s: {missing} samples missing" if missing > 0
                   else f"t = {t[0]:.6f} s: time went back by {-missing} samples")
            self._last_end = None
            self.reset("gap in mesh_displacement at " + gap)
        if k_last - k0 != n - 1:  # not uniform inside the batch: keep nothing of it
            self.gaps += 1
            gap = f"t = {t[0]:.6f} s: {n} samples span {k_last - k0 + 1} sample intervals"
            self._last_end = None
            self.reset("non-uniform batch at " + gap)
            return gap
        self._last_end = k0 + n
        if self._cut is None:
            self._cut = k0 + self._settle_pending
        if not self._columns:
            return gap
        lo = max(self._cut - k0, 0)
        if lo < n:
            self._samples.append(k0 + lo, np.array(x[lo:, self._columns], dtype=float))
        self._trim()
        return gap

    def add_events(self, t: np.ndarray, x: np.ndarray) -> None:
        """Poincare events: t in s (m,), x (m, coordinates)."""
        if self.stream is None or len(t) == 0 or not self._columns or self._cut is None:
            return
        self.events_received += len(t)
        keep = np.asarray(t) * self.stream.sample_rate >= self._cut - _K_EPS
        if not keep.any():
            return
        col = self.stream.channels.index(self._settings.classify_channel)
        need = self._settings.classify_window
        t_new, v_new = np.asarray(t, dtype=float)[keep], np.asarray(x, dtype=float)[keep, col]
        # 2x the window: events may arrive before their samples; the newest usable ones are picked later
        self._events.t = np.concatenate((self._events.t, t_new))[-2 * need:]
        self._events.v = np.concatenate((self._events.v, v_new))[-2 * need:]
        self._trim()

    def _trim(self) -> None:
        end = self._samples.end
        if end is None or self.stream is None:
            return
        keep_from = end - self._spectrum_samples()
        usable = self._usable_events()
        if len(usable):
            keep_from = min(keep_from, math.floor(self._events.t[usable[0]] * self.stream.sample_rate + _K_EPS))
        self._samples.trim_before(keep_from)

    def _spectrum_samples(self) -> int:
        return max(1, round(self._settings.spectrum_window_s * self.stream.sample_rate)) if self.stream else 0

    def _usable_events(self) -> np.ndarray:
        """Indices of the newest classify_window events whose samples have all arrived."""
        end = self._samples.end
        if end is None or self.stream is None:
            return np.empty(0, dtype=int)
        ok = np.flatnonzero(self._events.t * self.stream.sample_rate <= end - 1 + _K_EPS)
        return ok[-self._settings.classify_window:]

    # -- results

    @property
    def state(self) -> str:
        """'waiting' (no stream or no samples yet), 'settling' or 'ready' (both windows full)."""
        if self.stream is None or self._cut is None:
            return "waiting"
        if self.spectrum_fill() >= 1.0 and len(self._usable_events()) >= self._settings.classify_window:
            return "ready"
        return SETTLING

    def spectrum_fill(self) -> float:
        """Fraction of the spectrum window held."""
        need = self._spectrum_samples()
        return min(len(self._samples) / need, 1.0) if need else 0.0

    def spectrum(self) -> Spectrum | None:
        """The Welch spectrum of the last spectrum_window_s, or None while the window is not full."""
        s = self._settings
        need = self._spectrum_samples()
        if not self._columns or self.stream is None or len(self._samples) < need:
            return None
        end = self._samples.end
        block = self._samples.take(end - need, end)
        cols = [s.channels.index(c) for c in s.spectrum_channels]
        length = min(s.welch_length, need)
        f, p = welch_psd(block[:, cols], self.stream.sample_rate, length, s.welch_overlap)
        step = length - min(round(s.welch_overlap * length), length - 1)
        segments = (need - length) // step + 1
        peaks = {c: dominant_peaks(f, p[:, i], s.spectrum_peaks, self.mesh_hz) for i, c in enumerate(s.spectrum_channels)}
        rate = self.stream.sample_rate
        return Spectrum(f, p, s.spectrum_channels, (end - need) / rate, (end - 1) / rate, length, segments,
                        self.mesh_hz, peaks)

    def motion_input(self) -> MotionInput | MotionReport:
        """The full Poincare window with its scale, or a 'settling' report while it is not full."""
        s = self._settings
        usable = self._usable_events()
        if not self._columns or len(usable) < s.classify_window:
            return MotionReport(SETTLING, s.classify_channel, len(usable), s.classify_window)
        rate = self.stream.sample_rate
        t, v = self._events.t[usable], self._events.v[usable]
        k_lo = math.ceil(t[0] * rate - _K_EPS)
        k_hi = math.floor(t[-1] * rate + _K_EPS) + 1
        col = s.channels.index(s.classify_channel)
        span = self._samples.take(k_lo, k_hi)[:, col]
        scale = float(np.ptp(span)) if len(span) else 0.0
        return MotionInput(v.copy(), t.copy(), scale, s.classify_channel, self.generation)
