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
    # (hypot, not a norm of squares: those underflow below |σ| ≈ 1.6e-162 and would pass a
    # tiny σ off as σ = 0.)
    s = np.hypot(sigma[:, 0], sigma[:, 1])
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


# --------------------------------------------------------------------------- the batch path
# A batch is computed four rows at a time by the simulator's vector path, reading C-contiguous
# float64 input in place; a single row goes through the scalar `FormationController::control`.
# Every row of a batch must equal the single-row call bit for bit, whatever the layout.


def special_rows(n: int, seed: int) -> np.ndarray:
    """(n, 14) rows [state, target, target_rate, feedforward] covering the vector path and the
    rows it hands to the scalar path: on target (σ = 0), tiny σ (|σ| ~ 1e-170, with μ > 0),
    extreme magnitudes (√λ by hypot), exact zeros, consistent and inconsistent references."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(-1, 1, (n, 14)) * 10.0 ** rng.integers(-9, 10, (n, 14))
    r[rng.random((n, 14)) < 0.05] = 0.0
    k = np.arange(n) % 7
    r[k == 0, 4:8] = r[k == 0, 0:4]
    r[k == 1, 0:2] = r[k == 1, 4:6]
    r[k == 1, 2:4] = r[k == 1, 6:8] + np.array([1e-170, -1e-170])
    r[k == 1, 8:10] = [-1.0, 1.0]
    r[k == 2, 0] = 1e120
    r[k == 3, 8:10] = r[k == 3, 6:8]
    r[k == 3, 12:14] = r[k == 3, 10:12]
    return r


def split(r: np.ndarray):
    return r[:, 0:4], r[:, 4:8], r[:, 8:12], r[:, 12:14]


def one_by_one(ctrl, x, p, dp, ue) -> np.ndarray:
    """The scalar path: one single-row call per row (broadcast rows as given)."""
    n = max(len(a) for a in (x, p, dp, ue) if a.ndim == 2)
    pick = lambda a, i: a if a.ndim == 1 else a[i]  # noqa: E731
    return np.array([ctrl.control(pick(x, i), pick(p, i), pick(dp, i), pick(ue, i)) for i in range(n)]).reshape(n, 2)


def assert_bits_equal(got: np.ndarray, want: np.ndarray) -> None:
    assert got.shape == want.shape and got.dtype == np.float64
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), np.argwhere(got != want)[:5]


def layouts(a: np.ndarray):
    """`a` as C-contiguous, Fortran-ordered, strided (every other row of a larger array, and
    columns of a wider one), byte-swapped, misaligned and read-only arrays."""
    n, k = a.shape
    yield "C", np.ascontiguousarray(a)
    yield "F", np.asfortranarray(a)
    big = np.zeros((2 * n, k + 3))
    big[::2, 1 : k + 1] = a
    yield "strided", big[::2, 1 : k + 1]
    yield "byteswapped", a.astype(a.dtype.newbyteorder())
    raw = np.zeros(a.size * 8 + 1, dtype=np.uint8)[1:]
    mis = raw.view(np.float64).reshape(n, k)
    mis[...] = a
    assert not mis.flags.aligned
    yield "misaligned", mis
    ro = a.copy()
    ro.flags.writeable = False
    yield "readonly", ro


@pytest.mark.parametrize("n", [1, 3, 4, 129, 1000])
def test_batch_equals_single_rows_bit_for_bit(n):
    ctrl = tvset.FormationController(0.3, 0.7)
    x, p, dp, ue = split(special_rows(n, seed=n))
    want = one_by_one(ctrl, x, p, dp, ue)
    assert_bits_equal(ctrl.control(x.copy(), p.copy(), dp.copy(), ue.copy()), want)
    for which in range(4):
        args = [np.ascontiguousarray(a) for a in (x, p, dp, ue)]
        for name, arr in layouts(args[which]):
            args[which] = arr
            assert_bits_equal(ctrl.control(*args), want)


def test_batch_float32_and_integer_inputs_equal_their_float64_conversion():
    ctrl = tvset.FormationController()
    rng = np.random.default_rng(3)
    x = rng.integers(-50, 50, (64, 4))
    p = rng.integers(-50, 50, (64, 4)).astype(np.int32)
    dp = rng.uniform(-5, 5, (64, 4)).astype(np.float32)
    ue = rng.uniform(-5, 5, (64, 2)).astype(np.float32)
    x[::9] = p[::9]  # some rows on target
    want = one_by_one(ctrl, *(a.astype(np.float64) for a in (x, p, dp, ue)))
    assert_bits_equal(ctrl.control(x, p, dp, ue), want)
    assert_bits_equal(ctrl.control(x.tolist(), p.tolist(), dp.astype(np.float64), ue.astype(np.float64)), want)


@given(gammas, c0s, st.integers(0, 40), st.integers(0, 15), st.integers(0, 2**32 - 1))
def test_broadcasting_equals_single_rows(gamma, c0, n, mask, seed):
    """Any subset of the arguments given as one (k,) row, the others as (n, k) rows."""
    ctrl = tvset.FormationController(gamma, c0)
    args = list(split(special_rows(max(n, 1), seed)))
    for j in range(4):
        if mask >> j & 1:
            args[j] = args[j][0].copy()
        else:
            args[j] = args[j][:n].copy()
    got = ctrl.control(*args)
    if mask == 15:
        assert got.shape == (2,)
        assert_bits_equal(got[None], one_by_one(ctrl, *(a[None] for a in args)))
    else:
        assert got.shape == (n, 2)
        assert_bits_equal(got, one_by_one(ctrl, *args))


def test_batch_output_is_fresh_and_inputs_untouched():
    ctrl = tvset.FormationController()
    x, p, dp, ue = split(special_rows(50, seed=7))
    args = [np.ascontiguousarray(a) for a in (x, p, dp, ue)]
    before = [a.copy() for a in args]
    u = ctrl.control(*args)
    assert u.flags.c_contiguous and u.flags.writeable and u.flags.owndata
    for a, b in zip(args, before):
        assert_bits_equal(a, b)
    # The same array passed as several arguments is fine (it is only read).
    same = ctrl.control(args[0], args[0], args[0], args[3])
    assert_bits_equal(same, one_by_one(ctrl, args[0], args[0], args[0], args[3]))


def test_batch_non_finite_and_overflow_errors_name_the_place():
    ctrl = tvset.FormationController()
    x, p, dp, ue = (np.ascontiguousarray(a) for a in split(special_rows(300, seed=1)))
    x[:, 0] = np.clip(x[:, 0], -1e6, 1e6)
    p2 = p.copy()
    p2[257, 3] = math.inf
    with pytest.raises(tvset.InvalidParameterError, match=r"target\[257, 3\]"):
        ctrl.control(x, p2, dp, ue)
    x2 = x.copy()
    x2[299, 1] = math.nan
    # Arguments are checked in order: state before target, wherever the values are.
    with pytest.raises(tvset.InvalidParameterError, match=r"state\[299, 1\]"):
        ctrl.control(x2, p2, dp, ue)
    with pytest.raises(tvset.InvalidParameterError, match=r"feedforward\[1\]"):
        ctrl.control(x, p, dp, np.array([0.0, math.nan]))
    big = x.copy()
    # |u| >= c0·|σ| = 0.2 · 5.1e308: beyond float64 (a state of 1e300 is not: see below).
    big[200] = [1.7e308, 0.0, 1.7e308, 0.0]
    with pytest.raises(tvset.InvalidParameterError, match=r"row 200"):
        ctrl.control(big, p, dp, ue)


def test_a_sigma_whose_square_underflows_is_not_taken_for_zero():
    """σ = −3c·(1, 1) with c = 5.4e-255 (|σ|² underflows to 0) against unit rates: μ = 12c and
    gain·σ = ((μ + √λ)/|σ|)·σ/|σ| ≈ −4·(1, 1), so u ≈ (4, 4) (eq 11 by hand; u = u_e = 0 before)."""
    c = 5.37911292e-255
    u = tvset.FormationController(1.0, 1.0).control([0.0] * 4, [c] * 4, [1.0] * 4, [0.0, 0.0])
    np.testing.assert_allclose(u, [4.0, 4.0], rtol=1e-14)


def test_control_is_exactly_homogeneous_up_to_the_top_of_float64():
    """Every input scaled by 2^j gives 2^j u bit for bit, up to j = 1000 (|e| near 1e302):
    eq 11 is homogeneous, and past |e| ~ 1e75 the control is evaluated rescaled (from ~1e154
    the plain formula's V and |σ|² overflow; it used to report a "not finite" control there)."""
    ctrl = tvset.FormationController(0.5, 0.3)
    rng = np.random.default_rng(3)
    x, p, dp = rng.uniform(-10, 10, (3, 300, 4))
    ue = rng.uniform(-10, 10, (300, 2))
    sigma = (x - p)[:, :2] + 2 * (x - p)[:, 2:]
    assert np.min(np.linalg.norm(sigma, axis=1)) > 1e-2  # away from the σ = 0 branches
    u = ctrl.control(x, p, dp, ue)
    assert np.max(np.abs(u)) < 2.0**20
    for j in (60, 200, 509, 600, 800, 1000):
        s = 2.0**j
        assert_bits_equal(ctrl.control(x * s, p * s, dp * s, ue * s), u * s)
        assert_bits_equal(ctrl.control(x[7] * s, p[7] * s, dp[7] * s, ue[7] * s), u[7] * s)


class _FloatList(list):
    pass


class _MyFloat(float):
    pass


@pytest.mark.parametrize("n", [1, 7])
def test_rows_as_lists_and_tuples_equal_arrays_bit_for_bit(n):
    """One row as a list or tuple of Python floats is read directly (not through numpy): the
    same bits as the float64 array, with signed zeros, infinities and NaNs (the control is then
    reported or NaN-free as for the array); lists of ints, mixed items, subclasses and nested
    lists take numpy's conversion, to the same values."""
    ctrl = tvset.FormationController(0.3, 0.7)
    x, p, dp, ue = split(special_rows(n, seed=11 + n))
    for i in range(n):
        rows = [x[i], p[i], dp[i], ue[i]]
        want = ctrl.control(*rows)
        for form in (list, tuple, _FloatList):
            got = ctrl.control(*(form(float(v) for v in r) for r in rows))
            assert_bits_equal(got, want)
        mixed = [[_MyFloat(v) if k % 2 else float(v) for k, v in enumerate(r)] for r in rows]
        assert_bits_equal(ctrl.control(*mixed), want)
    ints = [[1, 2, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0]]
    assert_bits_equal(ctrl.control(*ints), ctrl.control(*(np.array(r, dtype=np.float64) for r in ints)))
    assert_bits_equal(ctrl.control([-0.0, 0.0, -0.0, 0.0], [0.0] * 4, [0.0] * 4, [-0.0, 0.0]), ctrl.control(np.array([-0.0, 0.0, -0.0, 0.0]), np.zeros(4), np.zeros(4), np.array([-0.0, 0.0])))
    with pytest.raises(ValueError, match=r"state\[0\].*nan|non-finite|not finite"):
        ctrl.control([float("nan"), 0.0, 0.0, 0.0], [0.0] * 4, [0.0] * 4, [0.0] * 2)
    with pytest.raises(ValueError, match="shape"):
        ctrl.control([1.0, 2.0, 3.0], [0.0] * 4, [0.0] * 4, [0.0] * 2)
