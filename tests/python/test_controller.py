"""tvset.FormationController against eq 11 with eqs 30-33 written in numpy, and the V̇
identity of SPEC §2."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import numpy_reference as ref
import tvset
from strategies import reals, rows

gammas = reals(1e-3, 1.0)
c0s = reals(1e-3, 10.0)


@st.composite
def batch(draw, consistent: bool):
    """(state, target, target_rate, feedforward) for N followers; a consistent reference has
    ṗ_pos = p_vel and u_e = ṗ_acc, as every reference the simulator builds."""
    n = draw(st.integers(0, 12))
    state = draw(rows(4, n))
    target = draw(rows(4, n))
    rate = draw(rows(4, n))
    ff = draw(rows(2, n))
    if consistent:
        rate[:, :2] = target[:, 2:]
        ff = rate[:, 2:].copy()
    return state, target, rate, ff


def sigma_not_tiny(state, target):
    e = state - target
    sigma = np.stack([e[:, 0] + 2 * e[:, 2], e[:, 1] + 2 * e[:, 3]], axis=1)
    s = np.linalg.norm(sigma, axis=1)
    # |σ| below ~1e-100 is the Rust suite's business (SPEC §8); keep the comparison honest.
    return np.all((s == 0) | (s > 1e-100))


@given(gammas, c0s, batch(consistent=False))
def test_control_matches_numpy_eq11(gamma, c0, data):
    state, target, rate, ff = data
    assume(sigma_not_tiny(state, target))
    ctrl = tvset.FormationController(gamma, c0)
    got = ctrl.control(state, target, rate, ff)
    want, v, sigma, mu, root = ref.control_terms(gamma, c0, state, target, rate, ff)
    assert got.shape == (len(state), 2) and got.dtype == np.float64
    # The gain's sensitivity to rounding in μ is at most 2/|σ|², so the error in u is about
    # ε·(size of μ's terms)/|σ| (plus ε·|u|).
    terms = 1 + np.abs(state).sum(1) ** 2 + np.abs(target).sum(1) ** 2 + np.abs(rate).sum(1) ** 2
    s = np.linalg.norm(sigma, axis=1)
    with np.errstate(divide="ignore"):
        tol = 1e-13 * terms * np.where(s > 0, 1 + 1 / s, 1.0) + 1e-12 * np.abs(want).max(1, initial=0)
    assert np.all(np.abs(got - want) <= tol[:, None])


@given(gammas, c0s, batch(consistent=True))
def test_vdot_identity(gamma, c0, data):
    """Along closed-loop solutions V̇ = −γV − c0|σ|² − √λ ≤ −γV wherever σ ≠ 0 (SPEC §2),
    with σ = [ex + 2evx, ey + 2evy], μ = (2ex + evx)evx + (2ey + evy)evy + γV."""
    state, target, rate, ff = data
    assume(sigma_not_tiny(state, target))
    u = tvset.FormationController(gamma, c0).control(state, target, rate, ff)
    e = state - target
    ex, ey, evx, evy = e.T
    v = ex**2 + ey**2 + evx**2 + evy**2 + ex * evx + ey * evy
    sigma = np.stack([ex + 2 * evx, ey + 2 * evy], axis=1)
    mu = (2 * ex + evx) * evx + (2 * ey + evy) * evy + gamma * v
    s2 = np.sum(sigma**2, axis=1)
    root = np.sqrt(mu**2 + s2**2)
    eta_dot = np.concatenate([state[:, 2:], u], axis=1)
    vdot = np.einsum("ni,ni->n", ref.lyapunov_gradient(e), eta_dot - rate)
    predicted = np.where(s2 > 0, -gamma * v - c0 * s2 - root, mu - gamma * v)
    scale = 1 + np.abs(state).sum(1) ** 2 + np.abs(target).sum(1) ** 2 + np.abs(rate).sum(1) ** 2
    scale = scale * (1 + np.linalg.norm(u, axis=1))
    assert np.all(np.abs(vdot - predicted) <= 1e-12 * scale)
    assert np.all(vdot <= -gamma * v + 1e-12 * scale)


@given(gammas, c0s, rows(4, 1), rows(4, 1), rows(4, 1), rows(2, 1))
def test_single_rows_and_broadcasting(gamma, c0, x, p, dp, ue):
    ctrl = tvset.FormationController(gamma, c0)
    single = ctrl.control(x[0], p[0], dp[0], ue[0])
    assert single.shape == (2,)
    np.testing.assert_array_equal(single, ctrl.control(x, p, dp, ue)[0])
    xs = np.repeat(x, 3, axis=0)
    broadcast = ctrl.control(xs, p[0], dp[0], ue[0])
    assert broadcast.shape == (3, 2)
    np.testing.assert_array_equal(broadcast, np.repeat(single[None], 3, axis=0))


def test_on_target_the_control_is_the_feedforward():
    ctrl = tvset.FormationController()
    p = np.array([1.0, -2.0, 0.5, 0.25])
    np.testing.assert_array_equal(ctrl.control(p, p, [0.5, 0.25, 0.1, 0.2], [0.1, 0.2]), [0.1, 0.2])


def test_gain_stays_finite_for_extreme_sigma():
    ctrl = tvset.FormationController(0.2, 0.2)
    for scale in (1e-150, 1e-100, 1e-20, 1.0, 1e20, 1e100, 1e150):
        state = np.array([0.0, 0.0, scale, -scale])
        target = np.zeros(4)
        u = ctrl.control(state, target, np.zeros(4), np.zeros(2))
        assert np.all(np.isfinite(u)), (scale, u)


def test_properties_repr_pickle_defaults():
    ctrl = tvset.FormationController()
    assert (ctrl.gamma, ctrl.c0) == (0.2, 0.2)
    ctrl = tvset.FormationController(gamma=1.0, c0=0.5)
    assert repr(ctrl) == "FormationController(gamma=1.0, c0=0.5)"
    assert pickle.loads(pickle.dumps(ctrl)) == ctrl
    assert eval(repr(ctrl), {"FormationController": tvset.FormationController}) == ctrl


@pytest.mark.parametrize(
    "gamma, c0",
    [(1.5, 0.2), (0.0, 0.2), (-0.1, 0.2), (math.nan, 0.2), (0.2, 0.0), (0.2, -1.0), (0.2, math.inf)],
)
def test_invalid_gains(gamma, c0):
    with pytest.raises(tvset.InvalidParameterError) as info:
        tvset.FormationController(gamma, c0)
    assert isinstance(info.value, ValueError) and isinstance(info.value, tvset.TvsetError)


def test_shape_errors_name_the_argument():
    ctrl = tvset.FormationController()
    z4, z2 = np.zeros((3, 4)), np.zeros((3, 2))
    with pytest.raises(ValueError, match=r"state must have shape \(N, 4\) or \(4,\), got \(3, 2\)"):
        ctrl.control(z2, z4, z4, z2)
    with pytest.raises(ValueError, match=r"feedforward must have shape \(N, 2\) or \(2,\), got \(3, 4\)"):
        ctrl.control(z4, z4, z4, z4)
    with pytest.raises(ValueError, match="state and target_rate disagree on N"):
        ctrl.control(z4, np.zeros(4), np.zeros((2, 4)), np.zeros(2))
    bad = z4.copy()
    bad[2, 3] = math.nan
    with pytest.raises(tvset.InvalidParameterError, match=r"target\[2, 3\]"):
        ctrl.control(z4, bad, z4, z2)
    assert ctrl.control(np.zeros((0, 4)), np.zeros(4), np.zeros(4), np.zeros(2)).shape == (0, 2)
