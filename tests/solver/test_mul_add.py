"""kernel.mul_add: a b + c rounded once where the CPU has fused multiply-adds, against exact rational arithmetic."""

from __future__ import annotations

import random
from fractions import Fraction
from pathlib import Path

import numba as nb
import pytest

from gear_dynamics_ros.solver.kernel import mul_add


@nb.njit
def _compiled(a, b, c):
    return mul_add(a, b, c)


def _cpu_has_fma() -> bool:
    cpuinfo = Path("/proc/cpuinfo")
    return cpuinfo.exists() and " fma " in f" {cpuinfo.read_text()} ".replace("\n", " ")


def _fused(a: float, b: float, c: float) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))  # exact, then rounded once to nearest


def test_a_product_that_rounds_to_one_is_kept_whole():
    # (1 + 2^-30)(1 - 2^-30) = 1 - 2^-60: the product alone rounds to 1.0, so unfused the result is 0
    a, b, c = 1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0
    assert a * b + c == 0.0
    expected = -(2.0**-60) if _cpu_has_fma() else 0.0
    assert _compiled(a, b, c) == expected


@pytest.mark.skipif(not _cpu_has_fma(), reason="the CPU has no fused multiply-add: mul_add rounds the product")
def test_random_operands_round_once():
    rng = random.Random(7)
    for _ in range(2000):
        a, b, c = (rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-8, 8) for _ in range(3))
        assert _compiled(a, b, c) == _fused(a, b, c), (a, b, c)
