"""The kernel's branch-free tests of which meshes are near their bounds give what the branching test gives.

The located step asks, for every mesh, whether it may reach its bound within the step (the prediction) and
whether it ends the step within the switch window (the contact changes). The kernel answers both for all
meshes at once, as bit masks; the branching form below is MODEL.md's distance from the bound, written out
in numpy.
"""

from __future__ import annotations

import numpy as np
import pytest

from gear_dynamics_ros.solver import kernel as k


def _gap_numpy(x, mode, b):
    """Distance of each mesh from leaving its contact mode: b - |x| inside the clearance, mode x - b in contact."""
    with np.errstate(invalid="ignore"):  # 0 inf in the branch np.where drops
        return np.where(mode == 0, b - np.abs(x), mode * x - b)


def _states(seed: int, count: int):
    """Mesh states around the bounds: exactly on them, just inside and outside, and far off (non-finite values
    are test_within_is_the_gap_test_at_and_around_the_bound's)."""
    rng = np.random.default_rng(seed)
    b = 1.0
    for _ in range(count):
        x = rng.choice([-b, b, 0.0, -1.5, 1.5, -0.999999, 0.999999, np.nextafter(b, 2.0)], k.NM)
        x = np.where(rng.random(k.NM) < 0.5, x, rng.normal(0.0, 1.2, k.NM))
        mode = rng.integers(-1, 2, k.NM)
        mx = np.zeros((6, k.NC))
        mx[k.X0, : k.NM] = mx[k.X1, : k.NM] = x
        mx[k.XD0, : k.NM] = mx[k.XD1, : k.NM] = rng.normal(0.0, 0.5, k.NM)
        mx[k.XDD0, : k.NM] = rng.normal(0.0, 0.5, k.NM)
        yield mx, mode, b


def _bits(mask: int, count: int) -> np.ndarray:
    return np.array([(mask >> i) & 1 for i in range(count)], dtype=bool)


@pytest.mark.parametrize("m", [-1, 0, 1])
def test_within_is_the_gap_test_at_and_around_the_bound(m):
    b = 0.7
    xs = [-2.0, -b, np.nextafter(-b, 0.0), -0.3, 0.0, 0.3, np.nextafter(b, 0.0), b, np.nextafter(b, 2.0), 2.0,
          np.inf, -np.inf, np.nan]
    for x in xs:
        for reach in (-0.5, 0.0, 1e-300, 0.2, 1.3, np.inf):
            expected = bool(_gap_numpy(np.float64(x), m, b) <= reach)
            assert k._within(x, m, b, reach) == expected, (x, m, reach)


def test_reach_mask_is_the_prediction_bound_for_every_mesh():
    h = 0.2204
    for mx, mode, b in _states(1, 200):
        reach = (np.abs(mx[k.XD0, : k.NM]) + 0.5 * np.abs(mx[k.XDD0, : k.NM]) * h) * h
        expected = _gap_numpy(mx[k.X0, : k.NM], mode, b) <= reach
        assert np.array_equal(_bits(k._reach_mask(mx, mode, b, h, 0), k.NM), expected)


def test_window_mask_is_the_switch_window_test_for_every_mesh():
    window = 0.05
    for mx, mode, b in _states(2, 200):
        expected = _gap_numpy(mx[k.X1, : k.NM], mode, b) <= np.abs(mx[k.XD1, : k.NM]) * window
        assert np.array_equal(_bits(k._window_mask(mx, mode, b, window, 0), k.NM), expected)


def test_a_mask_from_a_later_mesh_numbers_its_bits_from_there():
    # trains with more meshes than an int64 has bits take them MASK_BITS at a time, from `first`
    first = 5
    window = 0.05
    for mx, mode, b in _states(3, 50):
        expected = _gap_numpy(mx[k.X1, first : k.NM], mode[first:], b) <= np.abs(mx[k.XD1, first : k.NM]) * window
        assert np.array_equal(_bits(k._window_mask(mx, mode, b, window, first), k.NM - first), expected)
