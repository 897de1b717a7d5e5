"""Enclosing ellipses (``Ellipse.enclosing``, ``enclosing_circles``, ``merge``, ``inflate``) and
``python -m tvset fit``, against the installed package.

Containment is checked with the package's own level function and, independently, with the
numpy level of eq 14; optimality against a numpy Todd–Yildirim fit whose duality certificate
brackets the optimal area: ``L(u) <= optimum <= m(u) L(u)`` for any weights ``u`` (see the
certificate in the core's ``enclosing`` module docs, re-derived here in numpy).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import numpy_reference as ref
import tvset
from strategies import ellipse_params, reals

LEVEL_TOL = 1e-9  # containment: every input has level <= this (the fit promises <= 0)
AREA_TOL = 1e-9  # the default relative area gap


# ------------------------------------------------------------------------------------------
# numpy helpers
# ------------------------------------------------------------------------------------------


def shape_matrix(e: tvset.Ellipse) -> np.ndarray:
    """M with l = x̃ᵀ M⁻¹ x̃ − 1: Rᵀ diag(a², b²) R (R of eq 14)."""
    r = ref.rotation(e.phi)
    return r.T @ np.diag([e.a**2, e.b**2]) @ r


def np_level(e: tvset.Ellipse, pts) -> np.ndarray:
    return ref.level(e.center, e.a, e.b, e.phi, pts)


def boundary(center, a, b, phi, n: int = 256) -> np.ndarray:
    """n points on the ellipse (a along phi)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    u = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    return u @ ref.rotation(phi) + np.asarray(center, dtype=float)


def ty_certificate(pts: np.ndarray, eps: float = 1e-10, max_steps: int = 200_000):
    """Todd–Yildirim (Khachiyan with drop steps) on the dual; returns ``(L, m)`` with
    ``L = 2π √det Σ(u)`` a lower bound on the optimal area and ``m L`` the area of an enclosing
    ellipse, so ``L <= optimum <= m L``."""
    p = np.asarray(pts, dtype=float)
    p = p - p.mean(axis=0)  # translation changes nothing, improves rounding
    n = len(p)
    u = np.full(n, 1.0 / n)
    m = math.inf
    sigma = np.eye(2)
    for _ in range(max_steps):
        c = u @ p
        d = p - c
        sigma = d.T @ (u[:, None] * d)
        delta = np.einsum("ij,jk,ik->i", d, np.linalg.inv(sigma), d)
        j = int(np.argmax(delta))
        m = delta[j] / 2.0
        support = np.flatnonzero(u > 0)
        k = int(support[np.argmin(delta[support])])
        up, down = delta[j] / 2.0 - 1.0, 1.0 - delta[k] / 2.0
        if max(up, down) <= eps:
            break
        if up >= down:
            tau = (delta[j] - 2.0) / (3.0 * delta[j])
            u *= 1.0 - tau
            u[j] += tau
        else:
            tau = max((delta[k] - 2.0) / (3.0 * delta[k]), -u[k] / (1.0 - u[k]))
            u *= 1.0 - tau
            u[k] += tau
            u[k] = max(u[k], 0.0)
    lower = 2.0 * math.pi * math.sqrt(np.linalg.det(sigma))
    return lower, m


def well_spread(pts: np.ndarray, ratio: float = 1e-3) -> bool:
    """At least 3 distinct points whose principal spreads differ by less than 1/ratio, the
    smaller above 1e-3 (points spread over ~1e-140 underflow the squared axes)."""
    if len(np.unique(pts, axis=0)) < 3:
        return False
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    return bool(s[1] > 1e-3 and s[1] > ratio * s[0])


point_sets = st.integers(3, 40).flatmap(
    lambda n: hnp.arrays(np.float64, (n, 2), elements=reals(-100, 100))
)


def assert_contains(e: tvset.Ellipse, pts) -> None:
    got = e.level(pts)
    assert np.all(got <= LEVEL_TOL), float(np.max(got))
    # Independently of the package's level function (rounding scaled to the coordinates).
    scale = 1.0 + np.max(np.abs(np.asarray(pts) - e.center)) ** 2 / min(e.a, e.b) ** 2
    assert np.all(np_level(e, pts) <= LEVEL_TOL + 1e-13 * scale)


# ------------------------------------------------------------------------------------------
# Ellipse.enclosing
# ------------------------------------------------------------------------------------------


@given(point_sets)
def test_fit_contains_every_point_and_is_optimal(pts):
    assume(well_spread(pts))
    e = tvset.Ellipse.enclosing(pts)
    assert isinstance(e, tvset.Ellipse)
    assert_contains(e, pts)
    lower, m = ty_certificate(pts)
    assert e.area >= lower * (1.0 - 1e-10)  # no enclosing ellipse is smaller than L(u)
    assert e.area <= (1.0 + AREA_TOL) * m * lower * (1.0 + 1e-12)


@given(
    reals(0.01, 100),
    reals(0.01, 100),
    reals(-math.pi, math.pi),
    st.tuples(reals(-1e3, 1e3), reals(-1e3, 1e3)),
)
def test_rectangle_corners_give_the_circumscribed_ellipse(w, h, angle, center):
    assume(0.01 <= w / h <= 100)
    hw, hh = w / 2, h / 2
    local = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    corners = local @ ref.rotation(angle) + np.asarray(center)
    e = tvset.Ellipse.enclosing(corners)
    assert_contains(e, corners)
    want_axes = sorted([w / math.sqrt(2), h / math.sqrt(2)])
    np.testing.assert_allclose(sorted([e.a, e.b]), want_axes, rtol=1e-7)
    assert e.area == pytest.approx(math.pi * w * h / 2, rel=2 * AREA_TOL)
    size = max(w, h) + abs(np.asarray(center)).max()
    np.testing.assert_allclose(e.center, center, rtol=0, atol=1e-7 * size)
    # The axes lie along the rectangle's sides.
    r = ref.rotation(angle)
    want = r.T @ np.diag([w * w / 2, h * h / 2]) @ r
    np.testing.assert_allclose(shape_matrix(e), want, rtol=0, atol=1e-6 * max(w, h) ** 2)


@given(
    st.integers(3, 40),
    reals(0.01, 100),
    reals(-math.pi, math.pi),
    st.tuples(reals(-1e3, 1e3), reals(-1e3, 1e3)),
    st.lists(reals(0, 2 * math.pi), max_size=10),
)
@example(k=4, radius=1.5, rot=0.0, center=(0.0, 0.0), extra=[2.0])  # a=1.5000102 at the default tolerance
@example(k=3, radius=1.0, rot=1.5, center=(0.0, 1.0), extra=[0.0, 2.0])  # centre off by 7.8e-6 at the default
def test_points_on_a_circle_give_that_circle(k, radius, rot, center, extra):
    # A regular k-gon (whose enclosing ellipse is its circumcircle) plus more points on it.
    t = np.concatenate([rot + 2 * np.pi * np.arange(k) / k, np.asarray(extra, dtype=float)])
    pts = np.asarray(center) + radius * np.stack([np.cos(t), np.sin(t)], axis=1)
    e = tvset.Ellipse.enclosing(pts)
    assert_contains(e, pts)
    # The fit stops within a relative area gap AREA_TOL of the optimum; near a circle the area is
    # flat in the shape to second order, so the axes are known to about sqrt(AREA_TOL) only.
    assert e.a == pytest.approx(radius, rel=3 * math.sqrt(AREA_TOL))
    assert e.b == pytest.approx(radius, rel=3 * math.sqrt(AREA_TOL))
    assert e.area == pytest.approx(math.pi * radius**2, rel=2 * AREA_TOL)
    # A tight tolerance gives the axes to the same sqrt bound (3e-7 relative at 1e-14, the smallest allowed).
    tight = tvset.Ellipse.enclosing(pts, tolerance=1e-14)
    assert_contains(tight, pts)
    assert tight.a == pytest.approx(radius, rel=3 * math.sqrt(1e-14))
    assert tight.b == pytest.approx(radius, rel=3 * math.sqrt(1e-14))
    # The centre, like the axes, is known to about sqrt(tolerance)·radius: the area is flat to
    # second order in it too (k = 3, radius 1, centre (0, 1), points at 0 and 2 rad besides:
    # off by 7.8e-6 at the default tolerance, where 1e-7 was asserted before).
    scale = abs(np.asarray(center)).max()
    np.testing.assert_allclose(e.center, center, rtol=0, atol=3 * math.sqrt(AREA_TOL) * radius + 1e-9 * scale)
    np.testing.assert_allclose(tight.center, center, rtol=0, atol=3 * math.sqrt(1e-14) * radius + 1e-9 * scale)


@given(point_sets, st.tuples(reals(-1e3, 1e3), reals(-1e3, 1e3)), reals(-math.pi, math.pi))
def test_invariant_under_translation_and_rotation(pts, shift, theta):
    assume(well_spread(pts, 1e-2))
    e = tvset.Ellipse.enclosing(pts)
    scale = max(e.a, e.b)
    # Both fits are within 1e-9 of the optimal area; the shape, a minimiser of a smooth strictly
    # convex function, is then determined to about sqrt(1e-9) relative.
    moved = tvset.Ellipse.enclosing(pts + np.asarray(shift))
    assert moved.area == pytest.approx(e.area, rel=3 * AREA_TOL)
    np.testing.assert_allclose(moved.center, e.center + np.asarray(shift), rtol=0, atol=1e-4 * scale)
    np.testing.assert_allclose(shape_matrix(moved), shape_matrix(e), rtol=0, atol=1e-4 * scale**2)
    # Rotating the points by theta (row vectors: p ↦ p R(theta), R of eq 14 transposed).
    r = ref.rotation(theta)
    turned = tvset.Ellipse.enclosing(pts @ r)
    assert turned.area == pytest.approx(e.area, rel=3 * AREA_TOL)
    np.testing.assert_allclose(turned.center, e.center @ r, rtol=0, atol=1e-4 * scale)
    np.testing.assert_allclose(shape_matrix(turned), r.T @ shape_matrix(e) @ r, rtol=0, atol=1e-4 * scale**2)


@given(
    st.integers(1, 25).flatmap(lambda n: hnp.arrays(np.float64, (n, 2), elements=reals(-50, 50))),
    reals(0.05, 5.0),
)
def test_margin_fit_contains_the_grown_obstacle(pts, margin):
    # Any point set works with a margin (one point, collinear points included).
    e = tvset.Ellipse.enclosing(pts, margin=margin)
    t = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    ring = margin * np.stack([np.cos(t), np.sin(t)], axis=1)
    grown = (pts[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    assert_contains(e, grown)
    assert_contains(e, pts)
    if well_spread(pts):
        plain = tvset.Ellipse.enclosing(pts)
        assert e.area > plain.area
        # The direct fit of the grown set is never worse than inflating the plain fit.
        assert e.area <= plain.inflate(margin).area * (1.0 + 2 * AREA_TOL)


def test_margin_zero_is_the_plain_fit_and_on_a_rectangle_is_tight():
    corners = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]])
    assert tvset.Ellipse.enclosing(corners, margin=0.0) == tvset.Ellipse.enclosing(corners)
    e = tvset.Ellipse.enclosing(corners, margin=0.5)
    # It touches the grown set: some point within 0.5 of the rectangle has level ~ 0.
    t = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
    ring = 0.5 * np.stack([np.cos(t), np.sin(t)], axis=1)
    grown = (corners[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    assert -1e-4 < float(np.max(e.level(grown))) <= LEVEL_TOL


def test_options_are_passed_through():
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(200, 2)) * [3.0, 1.0]
    tight = tvset.Ellipse.enclosing(pts)
    loose = tvset.Ellipse.enclosing(pts, tolerance=0.5, max_iterations=1)
    assert_contains(loose, pts)  # containment holds whatever the budget
    assert loose.area >= tight.area * (1.0 - 2 * AREA_TOL)
    bad_options = [{"tolerance": t} for t in (0.0, 1.0, math.nan)] + [{"max_iterations": k} for k in (0, -3)]
    for kwargs in bad_options:
        with pytest.raises(tvset.InvalidParameterError):
            tvset.Ellipse.enclosing(pts, **kwargs)


def test_accepts_any_array_like():
    corners = [[-2, -1], [2, -1], [2, 1], [-2, 1]]
    want = tvset.Ellipse.enclosing(np.asarray(corners, dtype=np.float64))
    assert tvset.Ellipse.enclosing(corners) == want
    assert tvset.Ellipse.enclosing(np.asarray(corners, dtype=np.float32)) == want
    assert tvset.Ellipse.enclosing(tuple(map(tuple, corners))) == want
    wide = np.zeros((4, 4))
    wide[:, ::2] = corners
    assert tvset.Ellipse.enclosing(wide[:, ::2]) == want  # non-contiguous


@pytest.mark.parametrize(
    "pts, match",
    [
        ([[0.0, 0.0], [1.0, 1.0]], "points"),
        ([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]], "points"),
        ([[0.0, 0.0], [1.0, 0.5], [2.0, 1.0], [3.0, 1.5]], "points"),  # collinear
        ([[0.0, 0.0], [1.0, math.nan], [0.0, 1.0]], r"points\[1, 1\]"),
        ([[0.0, 0.0], [1.0, 0.0], [math.inf, 1.0]], r"points\[2, 0\]"),
        (np.zeros((0, 2)), "points"),
    ],
)
def test_degenerate_input_is_an_invalid_parameter_error(pts, match):
    with pytest.raises(tvset.InvalidParameterError, match=match) as info:
        tvset.Ellipse.enclosing(pts)
    assert isinstance(info.value, ValueError) and isinstance(info.value, tvset.TvsetError)


def test_degenerate_input_error_names_the_option_python_has():
    line = [[0.0, 0.0], [1.0, 0.5], [2.0, 1.0], [3.0, 1.5]]
    with pytest.raises(tvset.InvalidParameterError, match="min_half_width option") as info:
        tvset.Ellipse.enclosing(line)
    assert "FitOptions" not in str(info.value)


@given(
    st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=8),
    st.floats(-math.pi, math.pi),
    st.floats(1e-3, 2.0),
    st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
)
def test_min_half_width_fits_collinear_points_by_a_thin_ellipse(ts, angle, w, center):
    # Points on one line (a wall scanned edge-on; one point): with min_half_width every point is
    # in the ellipse, which has the segment between the extreme points as an axis and the
    # half-width w across it (area pi * span/2 * w), or for one point is the circle of radius w.
    span = max(ts) - min(ts)
    assume(span == 0.0 or span > 1e-6)
    d = np.array([math.cos(angle), math.sin(angle)])
    pts = np.array(center) + np.outer(ts, d)
    e = tvset.Ellipse.enclosing(pts, min_half_width=w)
    assert (e.level(pts) <= 1e-9).all()
    along = span / 2 if span > 0.0 else w
    assert sorted([e.a, e.b]) == pytest.approx(sorted([along, w]), rel=1e-6)
    assert e.area == pytest.approx(math.pi * along * w, rel=1e-6)


def test_min_half_width_must_be_positive():
    for bad in (-1.0, 0.0, math.nan, math.inf):
        with pytest.raises(tvset.InvalidParameterError, match="min_half_width"):
            tvset.Ellipse.enclosing([[0.0, 0.0], [1.0, 0.0]], min_half_width=bad)


def test_bad_margin_and_shape():
    corners = [[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]
    for margin in (-0.1, math.nan, math.inf):
        with pytest.raises(tvset.InvalidParameterError, match="margin"):
            tvset.Ellipse.enclosing(corners, margin=margin)
    for bad in ([0.0, 1.0], np.zeros((3, 3)), np.zeros((2, 3, 2))):
        with pytest.raises(ValueError, match="points"):
            tvset.Ellipse.enclosing(bad)
    with pytest.raises(TypeError):
        tvset.Ellipse.enclosing([["a", "b"], ["c", "d"], ["e", "f"]])


# ------------------------------------------------------------------------------------------
# merge, inflate, enclosing_circles
# ------------------------------------------------------------------------------------------


def make(params) -> tvset.Ellipse:
    center, a, b, phi = params
    return tvset.Ellipse(center, a, b, phi)


@given(ellipse_params(), ellipse_params())
def test_merge_contains_both_ellipses(p1, p2):
    e1, e2 = make(p1), make(p2)
    m = tvset.Ellipse.merge(e1, e2)
    for p in (p1, p2):
        assert_contains(m, boundary(*p))
    assert m.area >= max(e1.area, e2.area) * (1.0 - 1e-12)
    # Never below the dual lower bound of boundary samples (which lie in the union).
    samples = np.concatenate([boundary(*p1), boundary(*p2)])
    lower, _ = ty_certificate(samples, eps=1e-6, max_steps=5000)
    assert m.area >= lower * (1.0 - 1e-9)


def test_merge_of_an_ellipse_with_itself_or_a_contained_one_is_that_ellipse():
    e = tvset.Ellipse([1.0, -2.0], 3.0, 1.0, 0.4)
    inside = tvset.Ellipse([1.5, -2.0], 0.5, 0.2, -1.0)
    for other in (e, inside):
        m = tvset.Ellipse.merge(e, other)
        assert m.area == pytest.approx(e.area, rel=2 * AREA_TOL)
        np.testing.assert_allclose(shape_matrix(m), shape_matrix(e), atol=1e-4)
        np.testing.assert_allclose(m.center, e.center, atol=1e-4)
    with pytest.raises(TypeError):
        tvset.Ellipse.merge(e, "not an ellipse")  # type: ignore[arg-type]


@given(ellipse_params(), reals(0.0, 10.0))
def test_inflate_contains_the_grown_ellipse(params, margin):
    e = make(params)
    grown = e.inflate(margin)
    assert grown.phi == e.phi
    np.testing.assert_array_equal(grown.center, e.center)
    # Points at distance `margin` along the outward normals of the boundary.
    pts = boundary(*params, n=512)
    normals = e.gradient(pts)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert_contains(grown, pts + margin * normals)


def test_inflate_circle_is_exact_and_errors():
    assert tvset.Ellipse([1.0, 2.0], 1.5, 1.5).inflate(0.5) == tvset.Ellipse([1.0, 2.0], 2.0, 2.0)
    e = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
    assert e.inflate(0.0) == e
    for margin in (-1.0, math.nan):
        with pytest.raises(tvset.InvalidParameterError, match="margin"):
            e.inflate(margin)


@given(
    st.integers(1, 8).flatmap(
        lambda n: st.tuples(
            hnp.arrays(np.float64, (n, 2), elements=reals(-20, 20)),
            hnp.arrays(np.float64, (n,), elements=reals(0.1, 5)),
        )
    )
)
def test_enclosing_circles_contains_every_disk(disks):
    centers, radii = disks
    e = tvset.Ellipse.enclosing_circles(centers, radii)
    t = np.linspace(0.0, 2.0 * np.pi, 128, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    pts = (centers[:, None, :] + radii[:, None, None] * ring[None, :, :]).reshape(-1, 2)
    assert_contains(e, pts)
    lower, _ = ty_certificate(pts, eps=1e-6, max_steps=5000)
    assert e.area >= lower * (1.0 - 1e-9)


def test_enclosing_circles_known_cases_and_errors():
    e = tvset.Ellipse.enclosing_circles([[3.0, -1.0]], [2.0])
    assert (e.a, e.b) == (pytest.approx(2.0, rel=1e-9), pytest.approx(2.0, rel=1e-9))
    np.testing.assert_allclose(e.center, [3.0, -1.0], atol=1e-9)
    # Equal disks: the same as the margin fit of their centres.
    centers = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    a = tvset.Ellipse.enclosing_circles(centers, [0.5, 0.5, 0.5])
    b = tvset.Ellipse.enclosing(centers, margin=0.5)
    assert a.area == pytest.approx(b.area, rel=3 * AREA_TOL)
    with pytest.raises(ValueError, match="radii"):
        tvset.Ellipse.enclosing_circles(centers, [1.0, 1.0])
    with pytest.raises(ValueError, match="radii"):
        tvset.Ellipse.enclosing_circles(centers, 1.0)
    with pytest.raises(ValueError, match="centers"):
        tvset.Ellipse.enclosing_circles([0.0, 0.0], [1.0])
    with pytest.raises(tvset.InvalidParameterError, match="radius"):
        tvset.Ellipse.enclosing_circles(centers, [1.0, 0.0, 1.0])
    with pytest.raises(tvset.InvalidParameterError, match=r"radii\[1\]"):
        tvset.Ellipse.enclosing_circles(centers, [1.0, math.nan, 1.0])
    with pytest.raises(tvset.InvalidParameterError):
        tvset.Ellipse.enclosing_circles(np.zeros((0, 2)), np.zeros(0))


def test_docstring_examples_run():
    # doctest.testmod(tvset) skips static methods of the extension classes: run them here.
    import doctest

    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    attempted = 0
    for name in ("enclosing", "enclosing_circles", "merge", "inflate"):
        method = getattr(tvset.Ellipse, name)
        doc = method.__doc__
        assert doc and "Parameters" in doc and "Returns" in doc and "Examples" in doc, name
        for test in finder.find(method, name, module=False, globs={}):
            result = runner.run(test)
            assert result.failed == 0, name
            attempted += result.attempted
    assert attempted >= 15


# ------------------------------------------------------------------------------------------
# python -m tvset fit
# ------------------------------------------------------------------------------------------


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "tvset", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


def parse_text(out: str) -> dict:
    fields = {}
    for line in out.strip().splitlines():
        key, value = line.split(":", 1)
        fields[key.strip()] = json.loads(value)
    return fields


@pytest.mark.parametrize("header", ["", "x,y\n"])
def test_cli_fit_prints_the_ellipse(tmp_path, header):
    corners = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]) + [10.0, 5.0]
    path = tmp_path / "points.csv"
    path.write_text(header + "\n".join(f"{x},{y}" for x, y in corners) + "\n")
    r = run_cli("fit", path)
    assert r.returncode == 0, r.stderr
    fields = parse_text(r.stdout)
    assert set(fields) == {"center", "a", "b", "phi", "area"}
    want = tvset.Ellipse.enclosing(corners)
    assert tvset.Ellipse(fields["center"], fields["a"], fields["b"], fields["phi"]) == want
    assert fields["area"] == want.area
    assert fields["area"] == pytest.approx(math.pi * 4 * 2 / 2, rel=2 * AREA_TOL)


def test_cli_fit_json_is_an_obstacle_entry(tmp_path):
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 2 * np.pi, 30)
    pts = np.stack([-15 + 1.5 * np.cos(t), 2.5 * np.sin(t)], axis=1)
    path = tmp_path / "scan.csv"
    np.savetxt(path, pts, delimiter=",", header="x,y", comments="")
    r = run_cli("fit", path, "--margin", "0.3", "--json", "--omega", "-0.75")
    assert r.returncode == 0, r.stderr
    entry = json.loads(r.stdout)
    assert set(entry) == {"center", "a", "b", "phi", "omega"} and entry["omega"] == -0.75
    e = tvset.Ellipse(entry["center"], entry["a"], entry["b"], entry["phi"])
    assert e == tvset.Ellipse.enclosing(pts, margin=0.3)
    # It drops into a scenario's obstacle list as it is.
    data = tvset.Scenario.paper().to_dict()
    data["obstacles"] = [entry]
    scenario = tvset.Scenario.from_dict(data)
    [got] = scenario.ellipses
    # (within an ulp or two: the scenario parser's float parsing need not round-trip exactly)
    np.testing.assert_allclose(
        [*got.center, got.a, got.b, got.phi], [*e.center, e.a, e.b, e.phi], rtol=1e-14, atol=1e-15
    )
    # The default omega placeholder.
    r = run_cli("fit", path, "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["omega"] == -0.5


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "No such file"),
        ("", "no points"),
        ("x,y\n", "no points"),
        ("0,0\n1,1\n", "points"),
        ("0,0\n1,1\n2,2\n3,3\n", "points"),
        ("0,0\n1,nan\n0,1\n", "points"),
        ("0,0,0\n1,0,0\n0,1,0\n", "2 columns"),
        ("0,0\n1,0\nfoo,1\n", ""),
    ],
)
def test_cli_fit_bad_input_exits_1_with_one_line(tmp_path, content, match):
    path = tmp_path / "points.csv"
    if content is not None:
        path.write_text(content)
    r = run_cli("fit", path)
    assert r.returncode == 1
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tvset fit: error: "), r.stderr
    assert match in lines[0]


def test_cli_fit_min_half_width_fits_a_wall(tmp_path):
    # Points on one line (a wall scanned edge-on) fail without the option, which the error
    # names, and give the thin ellipse of the Python call with it.
    path = tmp_path / "wall.csv"
    wall = [[0.0, 1.0], [2.0, 2.0], [4.0, 3.0]]
    path.write_text("\n".join(f"{x},{y}" for x, y in wall) + "\n")
    r = run_cli("fit", path)
    assert r.returncode == 1 and "min_half_width" in r.stderr
    r = run_cli("fit", path, "--min-half-width", "0.25")
    assert r.returncode == 0, r.stderr
    fields = parse_text(r.stdout)
    got = tvset.Ellipse(fields["center"], fields["a"], fields["b"], fields["phi"])
    assert got == tvset.Ellipse.enclosing(wall, min_half_width=0.25)
    r = run_cli("fit", path, "--min-half-width", "-1")
    assert r.returncode == 1 and "min_half_width" in r.stderr


def test_cli_fit_bad_omega_and_usage(tmp_path):
    path = tmp_path / "points.csv"
    path.write_text("0,0\n1,0\n0,1\n")
    r = run_cli("fit", path, "--json", "--omega", "0")
    assert r.returncode == 1 and "omega" in r.stderr
    assert run_cli("fit").returncode == 2
    assert run_cli("fit", path, "--margin", "abc").returncode == 2
    assert "fit" in run_cli("--help").stdout
