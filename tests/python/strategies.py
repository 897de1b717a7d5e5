"""Hypothesis strategies for the tests: ellipses, points, states."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp


def reals(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def ellipse_params(draw):
    """(center, a, b, phi) with moderate sizes."""
    center = (draw(reals(-50, 50)), draw(reals(-50, 50)))
    a = draw(reals(0.1, 20))
    b = draw(reals(0.1, 20))
    phi = draw(reals(-2 * math.pi, 2 * math.pi))
    return center, a, b, phi


omegas = st.one_of(reals(0.05, 3.0), reals(-3.0, -0.05))


def points(n_max: int = 20, lo: float = -100, hi: float = 100):
    """(N, 2) float64 arrays."""
    return st.integers(0, n_max).flatmap(
        lambda n: hnp.arrays(np.float64, (n, 2), elements=reals(lo, hi))
    )


def rows(width: int, n: int, lo: float = -10, hi: float = 10):
    return hnp.arrays(np.float64, (n, width), elements=reals(lo, hi))
