"""The rolling analysis (gear_dynamics_ros.analysis.rolling) on synthetic streams: no ROS, no processes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from gear_dynamics_ros.analysis.motion import classify
from gear_dynamics_ros.analysis.rolling import (
    SETTLING,
    AnalysisSettings,
    MotionInput,
    MotionReport,
    RollingAnalysis,
    SampleWindow,
    StreamInfo,
    classify_motion,
    dominant_peaks,
    mesh_frequencies_hz,
    welch_psd,
)
from gear_dynamics_ros.analysis.sections import LogisticMap
from gear_dynamics_ros.model.parameters import default_preset_path, read_parameter_file
from gear_dynamics_ros.model.train import channel_names

RATE = 51200.0
BATCH = 512
W_D = 33848.918
CHANNELS = tuple(channel_names([3, 4]))
R1P1 = CHANNELS.index("x_r1p1")
S1P1 = CHANNELS.index("x_s1p1")


def stream(speed: float = 1000.0, preset: str = "paper", **extra) -> StreamInfo:
    params = read_parameter_file(default_preset_path(preset))
    params.update(input_speed=speed, **extra)
    return StreamInfo(RATE, CHANNELS, W_D, params)


def mesh_hz(speed: float) -> float:
    return speed * 14 * 64 / (14 + 64) / (2 * math.pi)


class Feeder:
    """Batches of 512 samples (t = k / RATE) with a signal on x_r1p1 and x_s1p1, and events every `every` samples."""

    def __init__(self, analysis: RollingAnalysis, signal, events=None, every: int = 9, start: int = 0):
        self.analysis, self.signal, self.events, self.every, self.k = analysis, signal, events, every, start
        self.event_index = 0
        self.sent_t: list[np.ndarray] = []
        self.sent_x: list[np.ndarray] = []
        self.event_t: list[float] = []
        self.event_v: list[float] = []

    def batches(self, n: int, skip: int = 0) -> None:
        for _ in range(n):
            self.k += skip
            skip = 0
            k = np.arange(self.k, self.k + BATCH)
            t = k / RATE
            x = np.zeros((BATCH, len(CHANNELS)))
            x[:, R1P1] = self.signal(t)
            x[:, S1P1] = 0.1 * np.cos(2 * math.pi * 700.0 * t)
            self.sent_t.append(t)
            self.sent_x.append(x[:, R1P1])
            self.analysis.add_batch(t, x)
            if self.events is not None:
                # events between samples, a quarter interval after every `every`-th sample
                ks = k[(k % self.every) == 0]
                te = (ks + 0.25) / RATE
                xe = np.zeros((len(te), len(CHANNELS)))
                values = [self.events(self.event_index + i) for i in range(len(te))]
                self.event_index += len(te)
                xe[:, R1P1] = values
                self.event_t.extend(te)
                self.event_v.extend(values)
                self.analysis.add_events(te, xe)
            self.k += BATCH


def test_welch_psd_is_scipys_and_finds_a_sine():
    rng = np.random.default_rng(1)
    t = np.arange(int(RATE)) / RATE
    x = 0.3 * np.sin(2 * math.pi * 1828.2 * t) + 0.01 * rng.standard_normal(len(t))
    f, p = welch_psd(x, RATE, 8192, 0.5)
    f_ref, p_ref = welch(x, fs=RATE, window="hann", nperseg=8192, noverlap=4096, detrend="constant")
    np.testing.assert_array_equal(f, f_ref)
    np.testing.assert_allclose(p[:, 0], p_ref, rtol=1e-12)
    assert f[1] == pytest.approx(6.25)
    assert abs(f[np.argmax(p[:, 0])] - 1828.2) <= 6.25
    # one-sided density: its integral is the variance (1/Hz of the dimensionless channel)
    assert np.sum(p[:, 0]) * f[1] == pytest.approx(np.var(x), rel=0.02)


@pytest.mark.parametrize("n, length, overlap, columns", [(51200, 8192, 0.5, 1), (51200, 4096, 0.0, 3),
                                                       (10001, 1023, 0.95, 2), (700, 8192, 0.5, 1),
                                                       (9000, 2048, 0.25, 1), (257, 256, 0.9, 2), (50, 1, 0.0, 1)])
def test_welch_psd_equals_scipy_welch(n, length, overlap, columns):
    """welch_psd is written out in numpy; scipy.signal.welch with the same settings is the reference (odd and
    even lengths, a window longer than the data, overlaps from 0 to 0.95, several columns)."""
    x = np.random.default_rng(n + length).standard_normal((n, columns)) * np.arange(1, columns + 1)
    f, p = welch_psd(x, RATE, length, overlap)
    nperseg = min(length, n)
    f_ref, p_ref = welch(x, fs=RATE, window="hann", nperseg=nperseg, noverlap=min(round(overlap * nperseg),
                                                                                      nperseg - 1),
                         detrend="constant", axis=0)
    np.testing.assert_allclose(f, f_ref, rtol=1e-15)
    np.testing.assert_allclose(p, p_ref, rtol=1e-10, atol=1e-16 * np.max(p_ref))


def test_dominant_peaks_strongest_first_with_orders():
    t = np.arange(int(RATE)) / RATE
    x = np.sin(2 * math.pi * 1000.0 * t) + 0.3 * np.sin(2 * math.pi * 2000.0 * t) + 0.1 * np.sin(2 * math.pi * 175.0 * t)
    f, p = welch_psd(x, RATE, 8192, 0.5)
    peaks = dominant_peaks(f, p[:, 0], 3, (1000.0, 1000.0 / 5.571))
    assert [round(pk.frequency_hz / 6.25) * 6.25 for pk in peaks] == pytest.approx([1000.0, 2000.0, 175.0], abs=6.25)
    assert peaks[0].psd > peaks[1].psd > peaks[2].psd
    assert peaks[0].order_m1 == pytest.approx(1.0, abs=0.01)
    assert peaks[1].order_m1 == pytest.approx(2.0, abs=0.01)
    assert peaks[0].order_m2 == pytest.approx(5.571, abs=0.05)
    assert all(pk.frequency_hz > 0 for pk in dominant_peaks(f, p[:, 0], 50))  # DC is never a peak
    assert math.isnan(dominant_peaks(f, p[:, 0], 1)[0].order_m2)  # no stage-2 frequency given


@pytest.mark.parametrize("preset, ratio", [("paper", 5.571), ("physical", 64 * (17 + 59) / (17 * 59))])
def test_mesh_frequencies_follow_speed_and_ratio_mode(preset, ratio):
    info = stream(1000.0, preset)
    f = mesh_frequencies_hz(info.parameters, W_D, 1000.0)
    assert f[0] == pytest.approx(mesh_hz(1000.0), rel=1e-12)  # f_m1 = omega_m w_d / (2 pi)
    assert f[1] == pytest.approx(f[0] / ratio, rel=1e-12)
    np.testing.assert_allclose(info.mesh_frequencies(), f)
    # without a speed, the description's omega_m
    f_omega = mesh_frequencies_hz(info.parameters, W_D, float("nan"))
    assert f_omega[0] == pytest.approx(info.parameters["omega_m"] * W_D / (2 * math.pi))
    with pytest.raises(ValueError, match="cannot derive"):
        mesh_frequencies_hz({"xi": 0.1}, W_D, 1000.0)


def test_stream_info_from_description():
    from gear_dynamics_ros.nodes import messages

    doc = messages.stream_description(CHANNELS, RATE, W_D, 5e-6, {"xi": 0.1, "input_speed": 800.0})
    info = StreamInfo.from_description(doc)
    assert info.channels == CHANNELS and info.sample_rate == RATE and info.input_speed == 800.0
    with pytest.raises(ValueError, match="sample_rate_hz"):
        StreamInfo.from_description({"columns": []})


def test_settings_are_checked_with_reasons():
    ok = AnalysisSettings()
    assert ok.check(CHANNELS, RATE) is None
    reason = ok.replace(spectrum_channels=["x_r1p1", "x_nope"]).check(CHANNELS, RATE)
    assert "unknown channel 'x_nope'" in reason and "allowed: x_s1p1, x_s1p2" in reason and "x_c1s2" in reason
    assert "classify_channel" in ok.replace(classify_channel="x_r9p9").check(CHANNELS)
    assert ok.replace(classify_channel="x_r9p9").check() is None  # no stream yet: any name
    reason = ok.replace(welch_length=65536).check(CHANNELS, RATE)
    assert "longer than the spectrum window" in reason and "51200" in reason
    assert ok.replace(welch_length=65536, spectrum_window_s=2.0).check(CHANNELS, RATE) is None
    assert "out of range" in ok.replace(welch_overlap=0.99).check()
    assert "[100, 4096]" in ok.replace(classify_window=5000).check()
    assert "wrong type" in ok.replace(welch_length=8192.0).check()
    assert "spectrum_channels" in ok.replace(spectrum_channels=[]).check()
    assert "spectrum_channels" in ok.replace(spectrum_channels=["x_r1p1", "x_r1p1"]).check()


def test_sample_window_trims_and_takes_across_chunks():
    w = SampleWindow()
    for k0 in range(0, 50, 10):
        w.append(k0, np.arange(k0, k0 + 10, dtype=float)[:, None])
    assert (w.start, w.end, len(w)) == (0, 50, 50)
    np.testing.assert_array_equal(w.take(7, 23)[:, 0], np.arange(7, 23))
    w.trim_before(15)
    assert (w.start, len(w)) == (15, 35)
    np.testing.assert_array_equal(w.take(0, 100)[:, 0], np.arange(15, 50))
    with pytest.raises(ValueError, match="do not continue"):
        w.append(60, np.zeros((3, 1)))


def test_spectrum_settles_then_peaks_at_the_mesh_frequency():
    speed = 1000.0
    a = RollingAnalysis()
    a.set_stream(stream(speed))
    assert a.state == "waiting"
    f0 = mesh_hz(speed)
    feed = Feeder(a, lambda t: 0.5 * np.sin(2 * math.pi * f0 * t) + 0.05 * np.sin(2 * math.pi * 3 * f0 * t))
    feed.batches(50)
    assert a.spectrum() is None and a.state == SETTLING
    settle = math.ceil(a.settings.settle_s * RATE / BATCH)
    feed.batches(100 + settle - 50)
    s = a.spectrum()
    assert s is not None and s.channels == ("x_r1p1",)
    assert s.table().shape == (8192 // 2 + 1, 2)
    assert s.t_last == pytest.approx((feed.k - 1) / RATE) and s.t_last - s.t_first == pytest.approx(1.0 - 1 / RATE)
    assert s.segments == 11 and s.bin_hz == pytest.approx(6.25)
    top = s.peaks["x_r1p1"][0]
    assert abs(top.frequency_hz - f0) <= s.bin_hz and top.order_m1 == pytest.approx(1.0, abs=s.bin_hz / f0)
    assert s.peaks["x_r1p1"][1].order_m1 == pytest.approx(3.0, abs=3 * s.bin_hz / f0)
    assert len(s.peaks["x_r1p1"]) == 5
    # the settle span was discarded: the window starts settle_s after the first sample
    assert s.t_first >= a.settings.settle_s


def test_gap_and_operating_point_change_restart_the_windows():
    a = RollingAnalysis(AnalysisSettings(spectrum_window_s=0.1, welch_length=1024, settle_s=0.0))
    a.set_stream(stream())
    feed = Feeder(a, lambda t: np.sin(2 * math.pi * 1000.0 * t))
    feed.batches(12)
    assert a.spectrum() is not None
    resets = a.resets
    feed.batches(1, skip=512)  # one batch lost
    assert a.gaps == 1 and a.missing_samples == 512 and a.resets == resets + 1
    assert "512 samples missing" in a.last_reset and a.spectrum() is None
    feed.batches(9)
    assert a.spectrum() is not None and a.spectrum().t_first >= (feed.k - 10 * BATCH) / RATE
    a.reset("speed message 600.0 rad/s")
    assert a.spectrum() is None and a.state == SETTLING and a.last_reset.startswith("speed")
    feed.batches(10)
    assert a.spectrum() is not None


def test_settle_discards_in_flight_batches_and_the_ramp():
    a = RollingAnalysis(AnalysisSettings(spectrum_window_s=0.1, welch_length=1024, settle_s=0.05))
    a.set_stream(stream(1000.0, speed_ramp_limit=0.0))
    feed = Feeder(a, lambda t: np.sin(2 * math.pi * 1000.0 * t))
    feed.batches(20)
    k_change = feed.k
    # a new description at 1100 rad/s with a ramp of 1000 rad/s^2: 0.1 s ramp + 0.05 s settle
    a.set_stream(stream(1100.0, speed_ramp_limit=1000.0))
    assert a.mesh_hz[0] == pytest.approx(mesh_hz(1100.0))
    feed.batches(30)
    s = a.spectrum()
    assert s is None or s.t_first >= (k_change / RATE) + 0.15 - 1e-9
    feed.batches(10)
    s = a.spectrum()
    assert s is not None and s.t_first >= k_change / RATE + 0.15 - 1e-9


@pytest.mark.parametrize("kind, label", [("period-2", "period-2"), ("chaotic", "chaotic"),
                                         ("quasi-periodic", "quasi-periodic")])
def test_motion_window_agrees_with_the_offline_classifier(kind, label):
    logistic = LogisticMap(4.0).points(10, 5000)[:, 0]
    series = {
        "period-2": lambda i: 0.3 if i % 2 else -0.2,
        "chaotic": lambda i: logistic[i % len(logistic)],
        "quasi-periodic": lambda i: 0.4 * math.sin(2 * math.pi * (math.sqrt(5) - 1) / 2 * i),
    }[kind]
    a = RollingAnalysis(AnalysisSettings(classify_window=256, spectrum_window_s=0.05, welch_length=256,
                                         settle_s=0.01))
    a.set_stream(stream())
    feed = Feeder(a, lambda t: 2.0 * np.sin(2 * math.pi * 300.0 * t), events=series, every=9)
    feed.batches(2)
    report = a.motion_input()
    assert isinstance(report, MotionReport) and report.label == SETTLING and report.window < 256
    assert report.as_dict()["window_needed"] == 256
    feed.batches(8)
    inp = a.motion_input()
    assert isinstance(inp, MotionInput) and len(inp.points) == 256
    # the window: the last 256 events received, all after the settle span
    np.testing.assert_array_equal(inp.t, np.array(feed.event_t)[-256:])
    np.testing.assert_array_equal(inp.points, np.array(feed.event_v)[-256:])
    assert inp.t[0] >= 0.01
    # the scale: the range of the channel's samples over [t_first, t_last]
    t, x = np.concatenate(feed.sent_t), np.concatenate(feed.sent_x)
    inside = (t >= inp.t[0]) & (t <= inp.t[-1])
    assert inp.scale == np.ptp(x[inside])
    report, result = classify_motion(inp, 256)
    offline = classify(np.array(feed.event_v)[-256:], scale=float(np.ptp(x[inside])))
    assert report.label == offline.label == label
    assert result == offline or (math.isnan(result.zero_one_k) and math.isnan(offline.zero_one_k))
    doc = report.as_dict()
    assert doc["label"] == label and doc["window"] == 256 and doc["t_first"] == inp.t[0]
    assert doc["attractor_size"] == pytest.approx(inp.scale)
    assert set(doc) >= {"label", "period", "distinct_points", "zero_one_k", "attractor_size", "window", "t_first",
                        "t_last"}


def test_channel_change_restarts_and_unknown_channels_are_reported():
    a = RollingAnalysis()
    a.set_stream(stream())
    generation = a.generation
    a.configure(a.settings.replace(welch_length=4096))  # same channels: the windows stay
    assert a.generation == generation
    a.configure(a.settings.replace(spectrum_channels=["x_s1p1"]))
    assert a.generation == generation + 1 and a.settings.channels == ("x_s1p1", "x_r1p1")
    a.configure(a.settings.replace(classify_channel="x_r7p1"))
    assert "x_r7p1" in a.channel_error and "allowed: x_s1p1" in a.channel_error
    assert a.spectrum() is None and a.motion_input().label == SETTLING
