"""Angles of the served instrument: readings in [0, 2 pi) and signed differences in [-pi, pi), on
Python floats (every request wraps a few; numpy scalars would cost more than the arithmetic)."""

from __future__ import annotations

import math

__all__ = ["TWO_PI", "wrap", "wrap_pm"]

TWO_PI = 2.0 * math.pi


def wrap(x: float) -> float:
    """An angle in [0, 2 pi)."""
    r = math.fmod(x, TWO_PI)
    if r < 0.0:
        r += TWO_PI
    return 0.0 if r >= TWO_PI else r


def wrap_pm(x: float) -> float:
    """An angle difference in [-pi, pi)."""
    return wrap(x + math.pi) - math.pi
