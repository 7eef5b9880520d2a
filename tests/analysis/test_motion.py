"""The classifier and the Lyapunov estimate on systems with known answers, and on the gear model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_dynamics_ros.analysis.motion import (
    classify,
    detect_period,
    lyapunov_two_trajectories,
    zero_one_test,
)
from gear_dynamics_ros.analysis.sections import DuffingMap, LogisticMap


@pytest.mark.parametrize("r, period", [(3.2, 2), (3.5, 4), (3.83, 3), (3.5441, 8)])
def test_logistic_periodic_windows(r, period):
    m = LogisticMap(r)
    pts = m.points(3000, 400)
    lam = lyapunov_two_trajectories(m, LogisticMap(r), 2000)
    result = classify(pts, lam)
    assert result.label == f"period-{period}", result
    assert lam < 0


def test_logistic_r4_lyapunov_is_ln2_and_chaotic():
    m = LogisticMap(4.0)
    pts = m.points(100, 2000)
    lam = lyapunov_two_trajectories(m, LogisticMap(4.0), 20000)
    assert lam == pytest.approx(math.log(2.0), abs=0.02)
    result = classify(pts, lam)
    assert result.label == "chaotic"
    assert result.zero_one_k > 0.8  # the second indicator agrees


@pytest.mark.parametrize("gamma, label", [(0.20, "period-1"), (0.28, "period-2"), (0.29, "period-4"),
                                          (0.37, "period-5"), (0.50, "chaotic"), (0.65, "period-2")])
def test_duffing_double_well(gamma, label):
    """x'' + 0.3 x' - x + x^3 = gamma cos 1.2 t: the textbook sequence of periods and chaos."""
    m = DuffingMap(gamma)
    pts = m.points(300, 400)
    twin = DuffingMap(gamma)
    twin.set_state(m.get_state())
    lam = lyapunov_two_trajectories(m, twin, 400)
    result = classify(pts, lam)
    assert result.label == label, result
    assert (lam > 0.05) == (label == "chaotic")


def test_zero_one_test_separates_regular_and_chaotic():
    regular = np.sin(0.7 * np.arange(2000)) + 0.5 * np.sin(0.7 * math.sqrt(2) * np.arange(2000))
    m = LogisticMap(3.9)
    chaotic = m.points(100, 2000)[:, 0]
    assert zero_one_test(regular) < 0.2
    assert zero_one_test(chaotic) > 0.8


def test_period_detection_uses_the_given_scale():
    """A tiny cloud on a large orbit is one point; on its own scale it is not periodic."""
    rng = np.random.default_rng(3)
    cloud = -0.08 + 1e-4 * rng.standard_normal(200)
    assert detect_period(cloud, scale=3.0) == 1
    assert detect_period(cloud) == 0
    assert classify(cloud, lyapunov=-0.02, scale=3.0).label == "period-1"
    assert classify(cloud, lyapunov=-0.02).label == "quasi-periodic"


def test_period_32_is_found_and_33_is_not():
    base = np.random.default_rng(4).uniform(-1, 1, 32)
    assert detect_period(np.tile(base, 4)) == 32
    base33 = np.random.default_rng(5).uniform(-1, 1, 33)
    assert detect_period(np.tile(base33, 4)) == 0
