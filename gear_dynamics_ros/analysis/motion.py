"""Motion classification from Poincare points: period-n, quasi-periodic, chaotic.

Every function here takes plain arrays or a :class:`PoincareMap`, never a ROS
message or a file, so the CLI, the analysis node and the tests share them.

Rules (each a named argument with its default):
- period-n: the smallest n <= max_period such that every point repeats after n
  sections to within ``period_tol`` times the attractor size. For a flow the
  size is the spread of the trajectory itself (``scale``: the sampled time
  history's range), so a tiny cloud of section points on a large orbit counts as
  one point; for a map without a trajectory it is the spread of the points.
  ``abs_floor`` keeps the tolerance above round-off;
- otherwise chaotic if the largest Lyapunov exponent exceeds
  ``lyapunov_threshold`` (per unit of the map's time, here per forcing period),
  else quasi-periodic. The 0-1 test for chaos (Gottwald and Melbourne 2009) is
  reported beside it as a cross-check.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np

PERIOD_TOL = 1e-3
ABS_FLOOR = 1e-6
MAX_PERIOD = 32
LYAPUNOV_THRESHOLD = 0.01  # per forcing period


@dataclass
class MotionClass:
    """The verdict and its evidence."""

    label: str  # "period-3", "quasi-periodic", "chaotic"
    period: int  # 0 unless periodic
    distinct_points: int  # distinct Poincare points at the period tolerance (capped at the sample size)
    attractor_size: float  # the scale the period tolerance was relative to
    lyapunov: float  # largest Lyapunov exponent per forcing period (nan if not computed)
    zero_one_k: float  # 0-1 test K (near 0 regular, near 1 chaotic; nan if too few points)

    def as_dict(self) -> dict:
        return asdict(self)


def _as_columns(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    return pts[:, None] if pts.ndim == 1 else pts


def _scale(pts: np.ndarray, scale: float | None, abs_floor: float) -> float:
    size = float(np.max(np.ptp(pts, axis=0))) if len(pts) else 0.0
    return max(size if scale is None else float(scale), abs_floor)


def detect_period(points: np.ndarray, max_period: int = MAX_PERIOD, period_tol: float = PERIOD_TOL,
                  abs_floor: float = ABS_FLOOR, scale: float | None = None) -> int:
    """Smallest n with |p[k+n] - p[k]| <= tol * scale for all k, or 0 if none up to max_period.

    Needs at least 2 n points to call a period n.
    """
    pts = _as_columns(points)
    size = float(np.max(np.ptp(pts, axis=0))) if len(pts) else 0.0
    scale = _scale(pts, scale, abs_floor)
    tol = period_tol * scale
    if len(pts) >= 2 and size <= tol:
        return 1
    for n in range(1, max_period + 1):
        if len(pts) < 2 * n:
            break
        if np.max(np.abs(pts[n:] - pts[:-n])) <= tol:
            return n
    return 0


def distinct_points(points: np.ndarray, period_tol: float = PERIOD_TOL, abs_floor: float = ABS_FLOOR,
                    scale: float | None = None) -> int:
    """Number of clusters of points closer than tol * scale (greedy, in order; at most 257)."""
    pts = _as_columns(points)
    if not len(pts):
        return 0
    scale = _scale(pts, scale, abs_floor)
    tol = period_tol * scale
    centres: list[np.ndarray] = []
    for p in pts:
        if not any(np.max(np.abs(p - c)) <= tol for c in centres):
            centres.append(p)
            if len(centres) > 256:
                break
    return len(centres)


def zero_one_test(series: np.ndarray, n_c: int = 64, seed: int = 0) -> float:
    """Gottwald-Melbourne 0-1 test (correlation method with the oscillatory term removed).

    Returns K in [-1, 1]: near 0 for regular motion, near 1 for chaos. Needs at
    least 100 samples (nan otherwise).
    """
    phi = np.asarray(series, dtype=float)
    n_total = len(phi)
    if n_total < 100 or not np.all(np.isfinite(phi)):
        return float("nan")
    phi = phi - phi.mean()
    if np.ptp(phi) == 0.0:
        return 0.0
    rng = np.random.default_rng(seed)
    n_cut = n_total // 10
    j = np.arange(1, n_total + 1)
    ns = np.arange(1, n_cut + 1)
    ks = []
    for c in rng.uniform(math.pi / 5, 4 * math.pi / 5, n_c):
        p = np.cumsum(phi * np.cos(j * c))
        q = np.cumsum(phi * np.sin(j * c))
        m = np.empty(n_cut)
        for i, n in enumerate(ns):
            dp = p[n:] - p[:-n]
            dq = q[n:] - q[:-n]
            m[i] = np.mean(dp * dp + dq * dq)
        d = m - (phi.mean() ** 2 + np.mean(phi * phi)) * (1 - np.cos(ns * c)) / (1 - np.cos(c))
        if np.std(d) == 0:
            ks.append(0.0)
        else:
            ks.append(float(np.corrcoef(ns, d)[0, 1]))
    return float(np.median(ks))


class PoincareMap(Protocol):
    """What the Lyapunov estimate needs of a system: a state and its section-to-section map."""

    def get_state(self) -> np.ndarray: ...

    def set_state(self, state: np.ndarray) -> None: ...

    def next_section(self) -> np.ndarray:
        """Advance to the next section; return the state vector there."""
        ...


def lyapunov_two_trajectories(ref: PoincareMap, per: PoincareMap, periods: int, d0: float = 1e-7,
                              seed: int = 1) -> float:
    """Largest Lyapunov exponent per section period (Benettin renormalisation).

    ``ref`` and ``per`` are two copies of one system at the same state. ``per``
    is displaced by d0 in a random direction; after every section the
    separation, measured on what next_section() returns, is renormalised to d0
    by scaling the state difference.
    """
    base = ref.get_state()
    rng = np.random.default_rng(seed)
    direction = rng.standard_normal(base.shape)
    direction /= np.linalg.norm(direction)
    per.set_state(base + d0 * direction)
    obs_a, obs_b = ref.next_section(), per.next_section()
    dist = float(np.linalg.norm(obs_b - obs_a))
    total = 0.0
    for _ in range(periods):
        sa, sb = ref.get_state(), per.get_state()
        if not math.isfinite(dist):
            return float("nan")
        if dist == 0.0:
            per.set_state(sa + d0 * direction)
        else:
            per.set_state(sa + (sb - sa) * (d0 / dist))
        obs_a, obs_b = ref.next_section(), per.next_section()
        new = float(np.linalg.norm(obs_b - obs_a))
        if not math.isfinite(new):
            return float("nan")
        total += math.log(max(new, 1e-300) / d0)
        dist = new
    return total / periods


def classify(points: np.ndarray, lyapunov: float = float("nan"), series_for_01: np.ndarray | None = None,
             max_period: int = MAX_PERIOD, period_tol: float = PERIOD_TOL, abs_floor: float = ABS_FLOOR,
             lyapunov_threshold: float = LYAPUNOV_THRESHOLD, scale: float | None = None) -> MotionClass:
    """Classify from Poincare points (n, d) or (n,), with an optional Lyapunov exponent.

    ``scale``: the attractor size the period tolerance is relative to (see the
    module notes); default the spread of the points.

    Without a Lyapunov exponent, an aperiodic set is called chaotic when the 0-1
    test gives K > 0.5, else quasi-periodic.
    """
    pts = _as_columns(points)
    n = detect_period(pts, max_period, period_tol, abs_floor, scale)
    series = pts[:, 0] if series_for_01 is None else np.asarray(series_for_01, dtype=float)
    k = zero_one_test(series) if n == 0 else 0.0
    distinct = n if n else distinct_points(pts, period_tol, abs_floor, scale)
    if n:
        label = f"period-{n}"
    elif math.isfinite(lyapunov):
        label = "chaotic" if lyapunov > lyapunov_threshold else "quasi-periodic"
    else:
        label = "chaotic" if (math.isfinite(k) and k > 0.5) else "quasi-periodic"
    return MotionClass(label, n, distinct, _scale(pts, scale, abs_floor), float(lyapunov), float(k))
