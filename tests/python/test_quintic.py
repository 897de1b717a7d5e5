"""tvset.Quintic against a numpy solve of eq 35's 6x6 boundary-value system."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import numpy_reference as ref
import tvset
from strategies import reals, rows


def boundary():
    return rows(2, 3, lo=-10, hi=10)


@given(reals(-50, 50), reals(0.05, 20), boundary(), boundary())
def test_boundary_conditions(t0, duration, start, end):
    t1 = t0 + duration
    q = tvset.Quintic(t0, t1, start, end)
    scale = 1 + np.abs(start).max() + np.abs(end).max()
    for t, want in ((t0, start), (t1, end)):
        pos, vel, acc = q.eval(t)
        tol = 1e-9 * scale * np.array([1 + duration**2, 1 + duration, 1]) * (1 + 1 / duration**2)
        for k, got in enumerate((pos, vel, acc)):
            assert got.shape == (2,)
            assert np.all(np.abs(got - want[k]) <= tol[k]), (k, got, want[k])


@given(
    reals(-50, 50),
    reals(0.05, 20),
    boundary(),
    boundary(),
    st.lists(reals(-0.5, 1.5), min_size=0, max_size=15),
)
def test_matches_numpy_linear_solve(t0, duration, start, end, taus):
    t1 = t0 + duration
    q = tvset.Quintic(t0, t1, start, end)
    coeffs = ref.quintic_coefficients(t0, t1, start, end)
    t = t0 + duration * np.asarray(taus, dtype=float)
    pos, vel, acc = q.eval(t)
    want = ref.quintic_eval(t0, t1, coeffs, t)
    scale = (1 + np.abs(coeffs).max()) * 1e-10
    for k, (got, w) in enumerate(zip((pos, vel, acc), want)):
        assert got.shape == (len(t), 2) and got.dtype == np.float64
        assert np.all(np.abs(got - w) <= scale / duration**k), k
    # The coefficients of eq 35 in Δt: a_k = b_k / T^k.
    a = q.coefficients
    assert a.shape == (6, 2)
    np.testing.assert_allclose(
        a * duration ** np.arange(6)[:, None], coeffs, rtol=0, atol=scale
    )


@given(reals(0.1, 5), boundary(), boundary())
def test_derivatives_are_consistent(duration, start, end):
    """vel and acc are the derivatives of pos and vel (central differences)."""
    q = tvset.Quintic(0.0, duration, start, end)
    t = np.linspace(0.1, 0.9, 7) * duration
    h = 1e-5 * duration
    pos_p, vel_p, _ = q.eval(t + h)
    pos_m, vel_m, _ = q.eval(t - h)
    _, vel, acc = q.eval(t)
    coeffs = ref.quintic_coefficients(0.0, duration, start, end)
    scale = 1 + np.abs(coeffs).max()
    np.testing.assert_allclose((pos_p - pos_m) / (2 * h), vel, rtol=0, atol=1e-6 * scale / duration)
    np.testing.assert_allclose((vel_p - vel_m) / (2 * h), acc, rtol=0, atol=1e-6 * scale / duration**2)


def test_scalar_and_array_times():
    start = np.zeros((3, 2))
    end = np.array([[1.0, 2.0], [0.0, 0.0], [0.0, 0.0]])
    q = tvset.Quintic(1.0, 3.0, start, end)
    for t in (2.0, 2, np.float32(2.0), np.array(2.0)):
        pos, vel, acc = q.eval(t)
        assert pos.shape == vel.shape == acc.shape == (2,)
        np.testing.assert_allclose(pos, [0.5, 1.0], atol=1e-15)
    pos, vel, acc = q.eval([1.0, 2.0, 3.0])
    assert pos.shape == (3, 2)
    np.testing.assert_allclose(pos[-1], [1.0, 2.0], atol=1e-14)
    pos, vel, acc = q.eval(np.zeros(0))
    assert pos.shape == vel.shape == acc.shape == (0, 2)
    assert isinstance(q.eval(2.0), tuple)


def test_properties_repr_pickle():
    start = [[0, 1], [2, 3], [4, 5]]
    end = [[6, 7], [8, 9], [10, 11]]
    q = tvset.Quintic(0.5, 2.5, start, end)
    assert (q.t0, q.t1, q.duration) == (0.5, 2.5, 2.0)
    np.testing.assert_array_equal(q.start, start)
    np.testing.assert_array_equal(q.end, end)
    assert repr(q).startswith("Quintic(t0=0.5, t1=2.5, start=[[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]")
    assert eval(repr(q), {"Quintic": tvset.Quintic}) == q
    assert pickle.loads(pickle.dumps(q)) == q


@pytest.mark.parametrize("t0, t1", [(1.0, 1.0), (1.0, 0.5), (math.nan, 1.0), (0.0, math.inf)])
def test_invalid_times(t0, t1):
    with pytest.raises(tvset.InvalidParameterError):
        tvset.Quintic(t0, t1, np.zeros((3, 2)), np.zeros((3, 2)))


def test_invalid_boundary_data():
    good = np.zeros((3, 2))
    bad = good.copy()
    bad[1, 0] = math.nan
    with pytest.raises(tvset.InvalidParameterError, match=r"start\[1, 0\]"):
        tvset.Quintic(0.0, 1.0, bad, good)
    with pytest.raises(tvset.InvalidParameterError, match=r"end\[1, 0\]"):
        tvset.Quintic(0.0, 1.0, good, bad)
    with pytest.raises(ValueError, match=r"start must have shape \(3, 2\), got \(2, 3\)"):
        tvset.Quintic(0.0, 1.0, np.zeros((2, 3)), good)
    with pytest.raises(ValueError, match=r"end must have shape \(3, 2\), got \(6,\)"):
        tvset.Quintic(0.0, 1.0, good, np.zeros(6))
    q = tvset.Quintic(0.0, 1.0, good, good)
    with pytest.raises(ValueError, match=r"t must be a scalar or have shape \(N,\), got \(2, 2\)"):
        q.eval(np.zeros((2, 2)))
    with pytest.raises(tvset.InvalidParameterError, match=r"t\[1\]"):
        q.eval([0.0, math.inf])
    with pytest.raises(TypeError):
        q.eval("soon")
