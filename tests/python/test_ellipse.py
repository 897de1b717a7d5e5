"""tvset.Ellipse against the numpy reference: level (eq 14), gradient, contains, segments."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import numpy_reference as ref
import tvset
from strategies import ellipse_params, points, reals


def make(params) -> tvset.Ellipse:
    center, a, b, phi = params
    return tvset.Ellipse(center, a, b, phi)


def level_scale(params, pts) -> np.ndarray:
    center, a, b, _ = params
    d = np.asarray(pts) - np.asarray(center)
    return 1.0 + np.sum(d**2, axis=-1) / min(a, b) ** 2


@given(ellipse_params(), points())
def test_level_matches_numpy(params, pts):
    e = make(params)
    got = e.level(pts)
    want = ref.level(*params, pts)
    assert isinstance(got, np.ndarray) and got.shape == (len(pts),) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * level_scale(params, pts).max(initial=1))


@given(ellipse_params(), points())
def test_gradient_matches_numpy(params, pts):
    e = make(params)
    got = e.gradient(pts)
    want = ref.gradient(*params, pts)
    assert got.shape == (len(pts), 2) and got.dtype == np.float64
    center, a, b, _ = params
    scale = (1.0 + np.abs(np.asarray(pts) - center).max(initial=0)) / min(a, b) ** 2
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


@given(ellipse_params(), points(), st.floats(1e-4, 1e-2))
def test_gradient_is_derivative_of_level(params, pts, rel):
    """l is quadratic, so central differences are exact up to rounding."""
    e = make(params)
    _, a, b, _ = params
    h = rel * max(a, b)
    g = e.gradient(pts)
    scale = level_scale(params, pts)
    for k in range(2):
        dx = np.zeros(2)
        dx[k] = h
        fd = (e.level(pts + dx) - e.level(pts - dx)) / (2 * h)
        assert np.all(np.abs(fd - g[:, k]) <= 1e-12 * scale / h + 1e-8 * np.abs(g[:, k]))


@given(ellipse_params(), points())
def test_contains_is_level_negative(params, pts):
    e = make(params)
    got = e.contains(pts)
    assert got.dtype == np.bool_ and got.shape == (len(pts),)
    lv = ref.level(*params, pts)
    clear = np.abs(lv) > 1e-9 * level_scale(params, pts)
    np.testing.assert_array_equal(got[clear], (lv < 0)[clear])
    np.testing.assert_array_equal(got, e.level(pts) < 0)


@given(ellipse_params(), reals(-math.pi, math.pi), reals(0.0, 3.0))
def test_level_along_rays(params, theta, r):
    """Points x̃ = r·(a cos θ', b sin θ') in the ellipse's frame have l = r² − 1 exactly."""
    center, a, b, phi = params
    c, s = math.cos(phi), math.sin(phi)
    u, v = r * a * math.cos(theta), r * b * math.sin(theta)
    p = (center[0] + u * c - v * s, center[1] + u * s + v * c)
    assert make(params).level(p) == pytest.approx(r * r - 1.0, abs=1e-12 * (1 + r * r) * 10)


@given(
    ellipse_params(),
    reals(-1, 1),
    reals(-1, 1),
    reals(-1, 1),
    reals(-1, 1),
    reals(0.1, 4.0),
)
def test_segment_matches_dense_sampling(params, x0, y0, x1, y1, spread):
    center, a, b, phi = params
    r = max(a, b) * spread
    p0 = np.array(center) + r * np.array([x0, y0])
    p1 = np.array(center) + r * np.array([x1, y1])
    # Segments shorter than ~1e-150 of the axes: see test_tiny_segment_inside below.
    length = np.abs(p1 - p0).max()  # (a norm would underflow to 0 here)
    assume(length == 0 or length > 1e-100 * min(a, b))
    e = make(params)
    lo, slack = ref.segment_min_level(*params, p0, p1)
    margin = 1e-6
    # Away from tangency only: the sampled minimum decides the answer unambiguously.
    if lo < -margin:
        expected = True
    elif lo - slack > margin:
        expected = False
    else:
        assume(False)
    assert e.segment_hits_interior(p0, p1) is expected
    assert e.segment_hits_interior(p1, p0) is expected


def test_tiny_segment_inside():
    # |p1 - p0|² underflows to 0: the core falls back on the point test.
    e = tvset.Ellipse([0.0, 0.0], 1.0, 1.0)
    assert e.segment_hits_interior([0.0, 0.0], [0.0, 1.5e-180])


@given(ellipse_params(), points(n_max=10))
def test_segment_batches_agree_with_single_calls(params, pts):
    e = make(params)
    p0 = pts
    p1 = pts[::-1] * 0.5
    batch = e.segment_hits_interior(p0, p1)
    assert batch.dtype == np.bool_ and batch.shape == (len(pts),)
    for i in range(len(pts)):
        assert batch[i] == e.segment_hits_interior(p0[i], p1[i])


@given(ellipse_params(), reals(-math.pi, math.pi))
def test_tangent_segments_and_end_points_do_not_pass(params, theta):
    center, a, b, phi = params
    e = make(params)
    c, s = math.cos(phi), math.sin(phi)

    def to_abs(u, v):
        return np.array([center[0] + a * u * c - b * v * s, center[1] + a * u * s + b * v * c])

    # A point of the unit circle and its tangent, mapped to the ellipse.
    u, v = math.cos(theta), math.sin(theta)
    t = np.array([-v, u])
    on = to_abs(u, v)
    tangent0 = to_abs(u + 2 * t[0], v + 2 * t[1])
    tangent1 = to_abs(u - 2 * t[0], v - 2 * t[1])
    outward = to_abs(3 * u, 3 * v)
    inward = to_abs(0.5 * u, 0.5 * v)
    # A tangent line is only tangent up to rounding; nudge it outwards a little.
    nudge = to_abs(1e-6 * u, 1e-6 * v) - np.array(center)
    assert not e.segment_hits_interior(tangent0 + nudge, tangent1 + nudge)
    # The end point on the ellipse, pointing outwards: only touches (up to rounding, so the
    # end point is moved a hair outwards too).
    assert not e.segment_hits_interior(on + nudge, outward)
    assert e.segment_hits_interior(on, inward)
    assert e.segment_hits_interior(outward, to_abs(-3 * u, -3 * v))


@given(ellipse_params(), st.tuples(reals(-100, 100), reals(-100, 100)))
def test_degenerate_segment_is_the_point_test(params, p):
    e = make(params)
    assert e.segment_hits_interior(p, p) == e.contains(p)


def test_single_point_returns_python_scalars():
    e = tvset.Ellipse([1.0, 2.0], 2.0, 1.0, 0.3)
    assert type(e.level([1.0, 2.0])) is float
    assert e.level([1.0, 2.0]) == -1.0
    assert type(e.contains([1.0, 2.0])) is bool
    assert type(e.segment_hits_interior([0.0, 0.0], [5.0, 5.0])) is bool
    g = e.gradient([3.0, 2.0])
    assert g.shape == (2,) and g.dtype == np.float64


def test_properties_repr_equality_pickle():
    e = tvset.Ellipse((-15, 0), 2, 4, phi=-0.8)
    np.testing.assert_array_equal(e.center, [-15.0, 0.0])
    assert e.center.dtype == np.float64
    assert (e.a, e.b, e.phi) == (2.0, 4.0, -0.8)
    assert e.area == pytest.approx(math.pi * 8.0)
    assert repr(e) == "Ellipse(center=[-15.0, 0.0], a=2.0, b=4.0, phi=-0.8)"
    assert eval(repr(e), {"Ellipse": tvset.Ellipse}) == e
    assert pickle.loads(pickle.dumps(e)) == e
    assert e != tvset.Ellipse((-15, 0), 2, 4, phi=-0.7)
    assert tvset.Ellipse([0, 0], 1, 2).phi == 0.0
    # The centre property is a copy: changing it does not change the ellipse.
    c = e.center
    c[0] = 99.0
    assert e.center[0] == -15.0


@pytest.mark.parametrize(
    "args",
    [
        ([0, 0], 0.0, 1.0),
        ([0, 0], -1.0, 1.0),
        ([0, 0], 1.0, 0.0),
        ([0, 0], math.nan, 1.0),
        ([0, 0], 1.0, math.inf),
        ([0, math.nan], 1.0, 1.0),
        ([0, 0], 1.0, 1.0, math.nan),
    ],
)
def test_invalid_parameters(args):
    with pytest.raises(tvset.InvalidParameterError) as info:
        tvset.Ellipse(*args)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, tvset.TvsetError)


def test_error_names_the_parameter():
    with pytest.raises(tvset.InvalidParameterError, match="`a` = -3"):
        tvset.Ellipse([0, 0], -3.0, 1.0)
    with pytest.raises(tvset.InvalidParameterError, match=r"center\[1\]"):
        tvset.Ellipse([0, math.inf], 1.0, 1.0)
    with pytest.raises(ValueError, match=r"center must have shape \(2,\), got \(3,\)"):
        tvset.Ellipse([0, 0, 0], 1.0, 1.0)
