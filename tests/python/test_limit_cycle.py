"""tvset.LimitCycle against the numpy reference: the field of eqs 16/20 and its Jacobian."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import numpy_reference as ref
import tvset
from strategies import ellipse_params, omegas, points, reals


def make(params, omega) -> tvset.LimitCycle:
    center, a, b, phi = params
    return tvset.LimitCycle(tvset.Ellipse(center, a, b, phi), omega)


def field_scale(params, omega, pts) -> np.ndarray:
    """A bound on the size of the terms of f (for absolute tolerances)."""
    center, a, b, _ = params
    d = np.linalg.norm(np.asarray(pts) - np.asarray(center), axis=-1)
    r = d / min(a, b)
    return (1 + d) * (abs(omega) * max(a, b) / min(a, b) + 1 + r * r)


@given(ellipse_params(), omegas, points())
def test_field_matches_numpy(params, omega, pts):
    got = make(params, omega).field(pts)
    want = ref.field(*params, omega, pts)
    assert got.shape == (len(pts), 2) and got.dtype == np.float64
    tol = 1e-12 * field_scale(params, omega, pts)
    assert np.all(np.abs(got - want) <= tol[:, None])


@given(ellipse_params(), omegas, points())
def test_jacobian_matches_numpy(params, omega, pts):
    got = make(params, omega).jacobian(pts)
    want = ref.jacobian(*params, omega, pts)
    assert got.shape == (len(pts), 2, 2) and got.dtype == np.float64
    center, a, b, _ = params
    d = np.linalg.norm(np.asarray(pts) - np.asarray(center), axis=-1)
    scale = abs(omega) * max(a, b) / min(a, b) + 1 + (1 + d) ** 2 / min(a, b) ** 2
    assert np.all(np.abs(got - want) <= 1e-12 * scale[:, None, None])


@given(ellipse_params(), omegas, points(n_max=8, lo=-30, hi=30))
def test_jacobian_matches_finite_differences(params, omega, pts):
    lc = make(params, omega)
    center, a, b, _ = params
    pts = np.asarray(center) + pts * max(a, b) / 10.0
    j = lc.jacobian(pts)
    h = 1e-5 * max(a, b)
    for k in range(2):
        dx = np.zeros(2)
        dx[k] = h
        fd = (lc.field(pts + dx) - lc.field(pts - dx)) / (2 * h)
        # f is cubic: the central difference is off by h²/6 · f''' plus rounding.
        scale = field_scale(params, omega, pts)[:, None]
        third = 6.0 * (1.0 + np.linalg.norm(pts - center, axis=-1)[:, None]) / min(a, b) ** 2
        assert np.all(np.abs(fd - j[:, :, k]) <= 1e-15 * scale / h * 10 + h * h * third + 1e-7)


@given(ellipse_params(), omegas, reals(-20, 20))
def test_field_on_the_cycle_is_the_derivative_of_eq17(params, omega, t):
    """On the ellipse the motion is eq 17; its derivative is the corrected eq 18."""
    lc = make(params, omega)
    pos, vel = ref.on_cycle(*params, omega, t)
    assert abs(lc.ellipse.level(pos)) < 1e-12
    scale = abs(omega) * max(params[1], params[2]) + 1e-300
    np.testing.assert_allclose(lc.field(pos), vel, rtol=0, atol=1e-11 * scale * (1 + max(map(abs, params[0]))))


@given(ellipse_params(), omegas, points())
def test_level_obeys_the_exact_rate(params, omega, pts):
    """H x̃ is tangent to the level sets and l + 1 is 2-homogeneous: dl/dt = −2 l (l + 1)."""
    lc = make(params, omega)
    e = lc.ellipse
    lv = e.level(pts)
    ldot = np.einsum("ni,ni->n", e.gradient(pts), lc.field(pts))
    scale = field_scale(params, omega, pts) * (1 + np.abs(lv)) * (1 + np.linalg.norm(pts - np.asarray(params[0]), axis=-1)) / min(params[1], params[2]) ** 2
    assert np.all(np.abs(ldot + 2 * lv * (lv + 1)) <= 1e-11 * scale)


@given(ellipse_params(), omegas)
def test_turning_direction_follows_the_sign_of_omega(params, omega):
    lc = make(params, omega)
    pos, _ = ref.on_cycle(*params, omega, 0.3)
    d = pos - np.asarray(params[0])
    f = lc.field(pos)
    cross = d[0] * f[1] - d[1] * f[0]
    assert np.sign(cross) == np.sign(omega)


def test_properties_repr_pickle():
    e = tvset.Ellipse([-15.0, 0.0], 2.0, 4.0, -0.8)
    lc = tvset.LimitCycle(e, -0.75)
    assert lc.omega == -0.75
    assert lc.period == pytest.approx(2 * math.pi / 0.75)
    assert lc.ellipse == e
    np.testing.assert_allclose(lc.h_matrix, ref.h_matrix(2.0, 4.0, -0.8, -0.75), rtol=1e-14)
    assert repr(lc) == "LimitCycle(Ellipse(center=[-15.0, 0.0], a=2.0, b=4.0, phi=-0.8), omega=-0.75)"
    assert pickle.loads(pickle.dumps(lc)) == lc
    assert lc.field([-15.0, 4.0]).shape == (2,)
    assert lc.jacobian([-15.0, 4.0]).shape == (2, 2)
    assert lc.field(np.zeros((0, 2))).shape == (0, 2)
    assert lc.jacobian(np.zeros((0, 2))).shape == (0, 2, 2)


@pytest.mark.parametrize("omega", [0.0, math.nan, math.inf, -math.inf])
def test_invalid_omega(omega):
    e = tvset.Ellipse([0.0, 0.0], 1.0, 2.0)
    with pytest.raises(tvset.InvalidParameterError, match="omega"):
        tvset.LimitCycle(e, omega)


@given(st.sampled_from([1, "x", None, [0.0, 0.0]]))
def test_ellipse_argument_must_be_an_ellipse(bad):
    with pytest.raises(TypeError):
        tvset.LimitCycle(bad, 1.0)
