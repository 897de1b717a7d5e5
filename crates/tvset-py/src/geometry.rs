//! `tvset.Ellipse` (eq 14, SPEC §5) and `tvset.LimitCycle` (eqs 16–20).

use nalgebra::Vector2;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use tvset_core::ellipse::Ellipse as CoreEllipse;
use tvset_core::enclosing::{self, Circle, FitOptions};
use tvset_core::limit_cycle::LimitCycle as CoreLimitCycle;
use tvset_core::Error as CoreError;

use crate::arrays::{
    bools_out, check_results, f64_array, fixed, fmt_shape, integer, opt_real, real, rows_out, F64Array, Rows,
};
use crate::errors::{core, PyTvsetError};

fn v2(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

/// The fit options of the enclosing-ellipse methods; a negative `max_iterations` is reported
/// like `0` (an invalid parameter), not as an integer overflow.
fn fit_options(
    tolerance: Option<&Bound<'_, PyAny>>,
    max_iterations: Option<&Bound<'_, PyAny>>,
    min_half_width: Option<&Bound<'_, PyAny>>,
) -> PyResult<FitOptions> {
    let tolerance = opt_real(tolerance, "tolerance")?.unwrap_or(1e-9);
    let max_iterations = match max_iterations {
        Some(m) if !m.is_none() => {
            let m = integer(m, "max_iterations", "at least 1 iteration")?;
            usize::try_from(m)
                .map_err(|_| CoreError::invalid("max_iterations", m, "at least 1 iteration"))
                .map_err(PyTvsetError)?
        }
        _ => 10_000,
    };
    let min_half_width = opt_real(min_half_width, "min_half_width")?;
    Ok(FitOptions { tolerance, max_iterations, min_half_width })
}

/// An `Ellipse` argument; anything else is a `TypeError` naming `name`.
fn ellipse_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<CoreEllipse> {
    match obj.cast::<Ellipse>() {
        Ok(e) => Ok(e.get().inner),
        Err(_) => Err(crate::arrays::not_a(obj, name, "a tvset.Ellipse")),
    }
}

/// A core error about the grown ellipse's semi-axes (`a`, `b` overflowing to inf) restated
/// as an error about `margin`, the argument that caused it.
fn margin_overflow(e: CoreError, margin: f64) -> CoreError {
    match &e {
        CoreError::NonFinite { name, .. } | CoreError::InvalidParameter { name, .. }
            if matches!(name.as_str(), "a" | "b" | "a, b" | "shapes") =>
        {
            CoreError::invalid(
                "margin",
                format!("{margin:?}"),
                format!("a margin the grown ellipse can hold in float64 ({e})"),
            )
        }
        _ => e,
    }
}

/// An ellipse whose level function and area are computable in float64 for moderate points:
/// `a²`, `b²` normal and finite, `π a b` finite (roughly `1.5e-154 < a, b < 1.3e154`).
/// Anything else would turn every later result into inf or NaN.
fn usable(e: CoreEllipse, what: &str) -> PyResult<CoreEllipse> {
    let ok = |s: f64| (s * s).is_normal() && (s * s).is_finite();
    if ok(e.a()) && ok(e.b()) && e.area().is_finite() && e.center().iter().all(|c| c.is_finite()) {
        return Ok(e);
    }
    Err(PyTvsetError(CoreError::invalid(
        what,
        format!("(a = {:?}, b = {:?}, center = [{:?}, {:?}])", e.a(), e.b(), e.center().x, e.center().y),
        "semi-axes with a², b² and π·a·b normal finite float64 values (about 1.5e-154 < a, b < 1.3e154)",
    ))
    .into())
}

/// An ellipse given by its level function (eq 14 of the paper).
///
/// With ``x̃ = x − x_c``, ``ỹ = y − y_c`` (eq 13)::
///
///     l = ((x̃ cos φ + ỹ sin φ)/a)² + ((−x̃ sin φ + ỹ cos φ)/b)² − 1
///
/// ``l < 0`` inside, ``l = 0`` on the ellipse (eq 15), ``l > 0`` outside. The semi-axis ``a``
/// lies along the direction ``φ``; any ``a, b > 0`` is accepted (the paper calls ``a``
/// semi-major although its own example has ``a < b``).
///
/// Parameters
/// ----------
/// center : array_like, shape (2,)
///     The centre ``(x_c, y_c)``.
/// a, b : float
///     The semi-axes, ``a`` along ``φ`` and ``b`` perpendicular to it; both ``> 0``.
/// phi : float, optional
///     The orientation ``φ`` of the ``a`` axis in radians (default 0).
///
/// Raises
/// ------
/// InvalidParameterError
///     For ``a <= 0``, ``b <= 0`` or a non-finite centre or angle (also a ``ValueError``).
///
/// Examples
/// --------
/// >>> import numpy as np
/// >>> import tvset
/// >>> e = tvset.Ellipse([-15.0, 0.0], 2.0, 4.0, phi=-0.8)
/// >>> e
/// Ellipse(center=[-15.0, 0.0], a=2.0, b=4.0, phi=-0.8)
/// >>> e.level([-15.0, 0.0])
/// -1.0
/// >>> e.level(np.array([[-15.0, 0.0], [0.0, 0.0]])).shape
/// (2,)
/// >>> bool(e.contains([-15.5, 0.5]))
/// True
#[pyclass(frozen, eq, module = "tvset", name = "Ellipse")]
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipse {
    pub(crate) inner: CoreEllipse,
}

#[pymethods]
impl Ellipse {
    #[new]
    #[pyo3(signature = (center, a, b, phi = None), text_signature = "(center, a, b, phi=0.0)")]
    fn new(
        center: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        phi: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let [c] = fixed::<1, 2>(center, "center")?;
        let (a, b) = (real(a, "a")?, real(b, "b")?);
        let phi = opt_real(phi, "phi")?.unwrap_or(0.0);
        Ok(Ellipse { inner: usable(core(CoreEllipse::new(v2(c), a, b, phi))?, "a, b")? })
    }

    /// The centre ``(x_c, y_c)`` as a new ``(2,)`` array.
    #[getter]
    fn center<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = self.inner.center();
        f64_array(py, &[2], vec![c.x, c.y])
    }

    /// The semi-axis along the direction ``phi``.
    #[getter]
    fn a(&self) -> f64 {
        self.inner.a()
    }

    /// The semi-axis perpendicular to ``phi``.
    #[getter]
    fn b(&self) -> f64 {
        self.inner.b()
    }

    /// The orientation ``φ`` (radians) of the ``a`` axis against the horizontal.
    #[getter]
    fn phi(&self) -> f64 {
        self.inner.phi()
    }

    /// The area ``π a b``.
    #[getter]
    fn area(&self) -> f64 {
        self.inner.area()
    }

    /// The level function ``l`` of eq 14 at absolute positions.
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2) or (2,)
    ///     Absolute positions ``(x, y)``.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N,), or float
    ///     ``l`` at each point; a Python float for a single ``(2,)`` point.
    ///
    /// Raises
    /// ------
    /// ValueError
    ///     For a wrong shape; ``InvalidParameterError`` for NaN or infinite coordinates.
    /// TypeError
    ///     For a non-numeric dtype.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> e = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
    /// >>> e.level([[2.0, 0.0], [0.0, 2.0], [0.0, 0.0]]).tolist()
    /// [0.0, 3.0, -1.0]
    fn level<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = Rows::<2>::extract(points, "points")?;
        let e = self.inner;
        let out: Vec<[f64; 1]> = py.detach(|| pts.rows.iter().map(|&p| [e.level(&v2(p))]).collect());
        check_results("points", &pts.rows, &out, "the level")?;
        rows_out(py, pts.single, out)
    }

    /// The gradient ``∇l = 2 Rᵀ D R x̃`` of the level function (eq 14).
    ///
    /// ``R = [[cos φ, sin φ], [−sin φ, cos φ]]``, ``D = diag(1/a², 1/b²)``.
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2) or (2,)
    ///     Absolute positions.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N, 2) or (2,)
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> e = tvset.Ellipse([1.0, 0.0], 2.0, 1.0)
    /// >>> e.gradient([3.0, 0.0]).tolist()
    /// [1.0, 0.0]
    fn gradient<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = Rows::<2>::extract(points, "points")?;
        let e = self.inner;
        let out: Vec<[f64; 2]> = py.detach(|| {
            pts.rows
                .iter()
                .map(|&p| {
                    let g = e.gradient(&v2(p));
                    [g.x, g.y]
                })
                .collect()
        });
        check_results("points", &pts.rows, &out, "the gradient")?;
        rows_out(py, pts.single, out)
    }

    /// Whether points lie strictly inside the ellipse (``l < 0``).
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2) or (2,)
    ///     Absolute positions.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of bool, shape (N,), or bool
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> e = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
    /// >>> e.contains([[0.0, 0.0], [2.0, 0.0], [3.0, 0.0]]).tolist()
    /// [True, False, False]
    /// >>> e.contains([1.0, 0.5])
    /// True
    fn contains<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = Rows::<2>::extract(points, "points")?;
        let e = self.inner;
        let out: Vec<bool> = py.detach(|| pts.rows.iter().map(|&p| e.contains(&v2(p))).collect());
        bools_out(py, pts.single, out)
    }

    /// Whether the closed segment from ``p0`` to ``p1`` passes through the interior ``l < 0``.
    ///
    /// This is the paper's "line-drawing" exit test (Section IV; SPEC §5), decided exactly in
    /// the ellipse's unit-circle frame. A segment that only touches the ellipse (tangent, or
    /// an end point on it) does not pass through; a degenerate segment ``p0 == p1`` is
    /// answered by the point test :meth:`contains`.
    ///
    /// Parameters
    /// ----------
    /// p0, p1 : array_like, shape (2,) or (N, 2)
    ///     The end points; with ``(N, 2)`` arrays, ``N`` segments are tested at once.
    ///
    /// Returns
    /// -------
    /// bool, or numpy.ndarray of bool of shape (N,)
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> e = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
    /// >>> e.segment_hits_interior([-3.0, 0.5], [3.0, 0.5])
    /// True
    /// >>> e.segment_hits_interior([-3.0, 1.0], [3.0, 1.0])  # tangent at (0, 1)
    /// False
    fn segment_hits_interior<'py>(
        &self,
        py: Python<'py>,
        p0: &Bound<'py, PyAny>,
        p1: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let a = Rows::<2>::extract(p0, "p0")?;
        let b = Rows::<2>::extract(p1, "p1")?;
        if a.single != b.single || a.len() != b.len() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "p0 and p1 must have the same shape, (2,) or (N, 2); got {} and {}",
                crate::arrays::fmt_shape(&a.shape()),
                crate::arrays::fmt_shape(&b.shape())
            )));
        }
        let e = self.inner;
        let out: Vec<bool> =
            py.detach(|| a.rows.iter().zip(&b.rows).map(|(&p, &q)| e.segment_hits_interior(&v2(p), &v2(q))).collect());
        bools_out(py, a.single, out)
    }

    /// The minimum-area ellipse enclosing a point set, optionally grown by a margin.
    ///
    /// The fit solves the dual D-optimal design problem (Khachiyan's algorithm with
    /// Todd–Yildirim drop steps, then Newton polishing) to a certified relative area gap
    /// ``area / optimum − 1 <= tolerance``, and finally scales the result about its centre so
    /// that every point has level ``l <= 0`` (eq 14) as computed. With ``margin > 0`` the
    /// ellipse encloses the obstacle grown by the margin, ``conv(points) ⊕ B(margin)`` (every
    /// position within ``margin`` of the obstacle: vehicle radius plus a tracking margin), fitted
    /// directly, which is tighter than :meth:`inflate` of the plain fit.
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2)
    ///     The obstacle's points (laser returns, polygon vertices; only their convex hull
    ///     matters).
    /// margin : float, optional
    ///     The margin ``>= 0`` by which the obstacle is grown (default 0).
    /// tolerance : float, optional
    ///     Bound on the relative area gap, in ``[1e-14, 1)`` (default ``1e-9``).
    /// max_iterations : int, optional
    ///     Bound on the iteration steps, ``>= 1`` (default 10000). If it is reached first, the
    ///     ellipse still contains every point but may be less tight.
    /// min_half_width : float, optional
    ///     For points with no enclosing ellipse of positive area (fewer than 3 distinct
    ///     points, or all on one line: a wall scanned edge-on) and ``margin == 0``: ``None``
    ///     (the default) makes them an error; a half-width ``w > 0`` fits instead the thin
    ///     ellipse along the segment between the extreme points with semi-minor axis ``w``
    ///     (a circle of radius ``w`` for one point), scaled to contain every point.
    ///
    /// Returns
    /// -------
    /// Ellipse
    ///     The enclosing ellipse.
    ///
    /// Raises
    /// ------
    /// InvalidParameterError
    ///     With ``margin == 0`` and no ``min_half_width``: fewer than 3 distinct points, or
    ///     collinear points (no enclosing ellipse of positive area exists); always: a NaN or
    ///     infinite coordinate, a negative or non-finite margin, or invalid options (also a
    ///     ``ValueError``).
    /// ValueError
    ///     For a wrong shape.
    ///
    /// Examples
    /// --------
    /// >>> import math
    /// >>> import tvset
    /// >>> corners = [[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]
    /// >>> e = tvset.Ellipse.enclosing(corners)  # the circumscribed ellipse, area π w h / 2
    /// >>> round(e.area / math.pi, 9)
    /// 4.0
    /// >>> sorted([round(e.a, 9), round(e.b, 9)]) == [round(math.sqrt(2), 9), round(2 * math.sqrt(2), 9)]
    /// True
    /// >>> bool((e.level(corners) <= 0).all())
    /// True
    /// >>> grown = tvset.Ellipse.enclosing(corners, margin=0.5)  # the rectangle grown by 0.5
    /// >>> d = 0.5 / math.sqrt(2)  # 0.5 away from the corner (2, 1), diagonally
    /// >>> bool((grown.level([[2.5, 0.0], [0.0, 1.5], [2.0 + d, 1.0 + d]]) <= 1e-9).all())
    /// True
    /// >>> grown.area > e.area
    /// True
    /// >>> wall = tvset.Ellipse.enclosing([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]], min_half_width=0.2)
    /// >>> bool((wall.level([[0.0, 0.0], [3.0, 0.0]]) <= 1e-9).all()), round(min(wall.a, wall.b), 9)
    /// (True, 0.2)
    #[staticmethod]
    #[pyo3(
        signature = (points, margin = None, tolerance = None, max_iterations = None, min_half_width = None),
        text_signature = "(points, margin=0.0, tolerance=1e-09, max_iterations=10000, min_half_width=None)"
    )]
    fn enclosing(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        margin: Option<&Bound<'_, PyAny>>,
        tolerance: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<&Bound<'_, PyAny>>,
        min_half_width: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let margin = opt_real(margin, "margin")?.unwrap_or(0.0);
        let pts = Rows::<2>::extract(points, "points")?;
        if pts.single {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "points must have shape (N, 2), got {}",
                fmt_shape(&pts.shape())
            )));
        }
        let opts = fit_options(tolerance, max_iterations, min_half_width)?;
        let inner = py.detach(|| {
            let v: Vec<Vector2<f64>> = pts.rows.iter().map(|&p| v2(p)).collect();
            if margin == 0.0 {
                enclosing::enclosing_ellipse(&v, &opts)
            } else {
                enclosing::enclosing_ellipse_with_margin(&v, margin, &opts).map_err(|e| margin_overflow(e, margin))
            }
        });
        Ok(Ellipse { inner: usable(core(inner)?, "points")? })
    }

    /// The minimum-area ellipse enclosing a set of disks.
    ///
    /// Every disk lies in the closed ellipse (decided exactly, not by sampling), and the area
    /// is within a certified relative gap ``tolerance`` of the optimum.
    ///
    /// Parameters
    /// ----------
    /// centers : array_like, shape (N, 2)
    ///     The disks' centres.
    /// radii : array_like, shape (N,)
    ///     The disks' radii, each ``> 0``.
    /// tolerance : float, optional
    ///     Bound on the relative area gap, in ``[1e-14, 1)`` (default ``1e-9``).
    /// max_iterations : int, optional
    ///     Bound on the iteration steps over all rounds, ``>= 1`` (default 10000).
    ///
    /// Returns
    /// -------
    /// Ellipse
    ///     The enclosing ellipse.
    ///
    /// Raises
    /// ------
    /// InvalidParameterError
    ///     For no disks, a radius ``<= 0``, a non-finite value or invalid options (also a
    ///     ``ValueError``).
    /// ValueError
    ///     For wrong shapes (``centers`` and ``radii`` must have the same length ``N``).
    ///
    /// Examples
    /// --------
    /// >>> import numpy as np
    /// >>> import tvset
    /// >>> e = tvset.Ellipse.enclosing_circles([[1.0, 0.0]], [2.0])  # one disk: itself
    /// >>> round(e.a, 9), round(e.b, 9), bool(np.allclose(e.center, [1.0, 0.0], atol=1e-9))
    /// (2.0, 2.0, True)
    /// >>> two = tvset.Ellipse.enclosing_circles([[-3.0, 0.0], [3.0, 0.0]], [1.0, 1.0])
    /// >>> bool(two.level([4.0, 0.0]) <= 0) and bool(two.level([-4.0, 0.0]) <= 0)
    /// True
    #[staticmethod]
    #[pyo3(
        signature = (centers, radii, tolerance = None, max_iterations = None),
        text_signature = "(centers, radii, tolerance=1e-09, max_iterations=10000)"
    )]
    fn enclosing_circles(
        py: Python<'_>,
        centers: &Bound<'_, PyAny>,
        radii: &Bound<'_, PyAny>,
        tolerance: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let c = Rows::<2>::extract(centers, "centers")?;
        if c.single {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "centers must have shape (N, 2), got {}",
                fmt_shape(&c.shape())
            )));
        }
        let r = F64Array::extract(radii, "radii")?;
        if r.shape != [c.len()] {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "radii must have shape (N,) = ({},) to match centers {}, got {}",
                c.len(),
                fmt_shape(&c.shape()),
                fmt_shape(&r.shape)
            )));
        }
        r.check_finite()?;
        if let Some(i) = r.data.iter().position(|&radius| radius <= 0.0) {
            return Err(PyTvsetError(CoreError::invalid(format!("radii[{i}]"), r.data[i], "a radius > 0")).into());
        }
        let opts = fit_options(tolerance, max_iterations, None)?;
        let inner = py.detach(|| {
            let circles: Vec<Circle> =
                c.rows.iter().zip(&r.data).map(|(&p, &radius)| Circle::new(v2(p), radius)).collect();
            enclosing::enclosing_circles(&circles, &opts)
        });
        Ok(Ellipse { inner: usable(core(inner)?, "centers, radii")? })
    }

    /// One ellipse enclosing two ellipses: the fix for overlapping avoidance ellipses.
    ///
    /// The minimum-area ellipse of the union of ``e1`` and ``e2`` within a relative area gap of
    /// ``1e-9``; both lie in the closed result (decided exactly).
    ///
    /// Parameters
    /// ----------
    /// e1, e2 : Ellipse
    ///     The ellipses to merge.
    ///
    /// Returns
    /// -------
    /// Ellipse
    ///     The merged ellipse.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> e1 = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
    /// >>> e2 = tvset.Ellipse([3.0, 0.0], 1.0, 1.0)
    /// >>> m = tvset.Ellipse.merge(e1, e2)
    /// >>> bool((m.level([[-2.0, 0.0], [4.0, 0.0], [0.0, 1.0], [3.0, -1.0]]) <= 1e-9).all())
    /// True
    /// >>> m.area > e1.area + e2.area
    /// True
    /// >>> round(tvset.Ellipse.merge(e1, e1).area / e1.area, 6)  # an ellipse merged with itself
    /// 1.0
    #[staticmethod]
    fn merge(py: Python<'_>, e1: &Bound<'_, PyAny>, e2: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (a, b) = (ellipse_arg(e1, "e1")?, ellipse_arg(e2, "e2")?);
        Ok(Ellipse { inner: usable(core(py.detach(|| enclosing::merge(&a, &b)))?, "e1, e2")? })
    }

    /// An ellipse with the same centre and axis directions containing this one grown by
    /// ``margin`` (every point within ``margin`` of it).
    ///
    /// A closed-form construction: exact for a circle (radius ``r + margin``), close to the
    /// minimum-area ellipse of the grown set otherwise. Note that ``(a + margin, b + margin)``
    /// does not contain the grown ellipse in general.
    ///
    /// Parameters
    /// ----------
    /// margin : float
    ///     The margin ``>= 0``.
    ///
    /// Returns
    /// -------
    /// Ellipse
    ///     The inflated ellipse (equal to this one for ``margin == 0``).
    ///
    /// Raises
    /// ------
    /// InvalidParameterError
    ///     For a negative or non-finite margin (also a ``ValueError``).
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> tvset.Ellipse([1.0, 2.0], 1.5, 1.5).inflate(0.5)
    /// Ellipse(center=[1.0, 2.0], a=2.0, b=2.0, phi=0.0)
    /// >>> grown = tvset.Ellipse([0.0, 0.0], 10.0, 1.0).inflate(1.0)
    /// >>> bool(grown.level([11.0, 0.0]) <= 0) and bool(grown.level([0.0, 2.0]) <= 0)
    /// True
    fn inflate(&self, margin: &Bound<'_, PyAny>) -> PyResult<Self> {
        let margin = real(margin, "margin")?;
        let grown = enclosing::inflate(&self.inner, margin).map_err(|e| margin_overflow(e, margin));
        Ok(Ellipse { inner: usable(core(grown)?, "margin")? })
    }

    fn __repr__(&self) -> String {
        let c = self.inner.center();
        format!(
            "Ellipse(center=[{:?}, {:?}], a={:?}, b={:?}, phi={:?})",
            c.x,
            c.y,
            self.inner.a(),
            self.inner.b(),
            self.inner.phi()
        )
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let e = slf.get().inner;
        let c = e.center();
        let args = PyTuple::new(
            py,
            [
                pyo3::types::PyList::new(py, [c.x, c.y])?.into_any(),
                e.a().into_pyobject(py)?.into_any(),
                e.b().into_pyobject(py)?.into_any(),
                e.phi().into_pyobject(py)?.into_any(),
            ],
        )?;
        Ok((slf.get_type().into_any(), args))
    }
}

/// The planar vector field whose stable limit cycle is an ellipse (eqs 16–20).
///
/// In coordinates relative to the centre, ``x̃ = x − x_c`` (eq 13)::
///
///     dx̃/dt = f(x̃) = H x̃ − l(x̃) x̃                                   (eqs 16, 20)
///     H = (ω/ab) [[h11, −h12], [h21, −h11]]
///     h11 = (a² − b²) sin φ cos φ,  h12 = a² cos² φ + b² sin² φ,  h21 = b² cos² φ + a² sin² φ
///
/// ``ω > 0`` turns counter-clockwise, ``ω < 0`` clockwise. Along every solution
/// ``dl/dt = −2 l (l + 1)``, so solutions approach the ellipse at rate 2 and never cross it
/// (Lemma 3.1). On the ellipse the motion is eq 17 (eq 18 as printed has a sign error).
///
/// Parameters
/// ----------
/// ellipse : Ellipse
///     The limit cycle.
/// omega : float
///     The angular rate ``ω`` in rad/s, non-zero.
///
/// Raises
/// ------
/// InvalidParameterError
///     For ``omega == 0`` or a non-finite ``omega``.
///
/// Examples
/// --------
/// >>> import numpy as np
/// >>> import tvset
/// >>> cycle = tvset.LimitCycle(tvset.Ellipse([-15.0, 0.0], 2.0, 4.0, -0.8), -0.75)
/// >>> cycle.field([[-10.0, 3.0], [-15.0, 1.0]]).shape
/// (2, 2)
/// >>> cycle.jacobian([-10.0, 3.0]).shape
/// (2, 2)
/// >>> round(cycle.period, 6)
/// 8.37758
#[pyclass(frozen, eq, module = "tvset", name = "LimitCycle")]
#[derive(Debug, Clone, PartialEq)]
pub struct LimitCycle {
    pub(crate) inner: CoreLimitCycle,
}

#[pymethods]
impl LimitCycle {
    #[new]
    fn new(ellipse: &Bound<'_, PyAny>, omega: &Bound<'_, PyAny>) -> PyResult<Self> {
        let ellipse = ellipse_arg(ellipse, "ellipse")?;
        let omega = real(omega, "omega")?;
        let inner = core(CoreLimitCycle::new(ellipse, omega))?;
        if !inner.period().is_finite() || !omega.is_normal() {
            return Err(PyTvsetError(CoreError::invalid(
                "omega",
                format!("{omega:?}"),
                "a rotation rate with a finite period 2π/|ω| (|ω| > 2.3e-308)",
            ))
            .into());
        }
        Ok(LimitCycle { inner })
    }

    /// The ellipse (a new :class:`Ellipse` equal to the one given).
    #[getter]
    fn ellipse(&self) -> Ellipse {
        Ellipse { inner: *self.inner.ellipse() }
    }

    /// The angular rate ``ω`` (rad/s; ``> 0`` counter-clockwise).
    #[getter]
    fn omega(&self) -> f64 {
        self.inner.omega()
    }

    /// The period ``2π/|ω|`` of one revolution on the cycle.
    #[getter]
    fn period(&self) -> f64 {
        self.inner.period()
    }

    /// The matrix ``H`` of eq 20 as a new ``(2, 2)`` array.
    #[getter]
    fn h_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let h = self.inner.h_matrix();
        f64_array(py, &[2, 2], vec![h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)]])
    }

    /// The velocity ``f = H x̃ − l x̃`` of eqs 16/20 at absolute positions.
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2) or (2,)
    ///     Absolute positions.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N, 2) or (2,)
    ///     The velocities.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> cycle = tvset.LimitCycle(tvset.Ellipse([0.0, 0.0], 1.0, 1.0), 1.0)
    /// >>> cycle.field([1.0, 0.0]).tolist()  # on the unit circle: turning counter-clockwise
    /// [0.0, 1.0]
    fn field<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = Rows::<2>::extract(points, "points")?;
        let lc = self.inner;
        let out: Vec<[f64; 2]> = py.detach(|| {
            pts.rows
                .iter()
                .map(|&p| {
                    let f = lc.field(&v2(p));
                    [f.x, f.y]
                })
                .collect()
        });
        check_results("points", &pts.rows, &out, "the field")?;
        rows_out(py, pts.single, out)
    }

    /// The Jacobian ``J = H − l I − x̃ ∇lᵀ`` of the field (eqs 16, 20).
    ///
    /// The acceleration along a solution is ``J f``.
    ///
    /// Parameters
    /// ----------
    /// points : array_like, shape (N, 2) or (2,)
    ///     Absolute positions.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N, 2, 2) or (2, 2)
    ///     ``J[..., i, j] = ∂f_i/∂x_j``.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> cycle = tvset.LimitCycle(tvset.Ellipse([0.0, 0.0], 1.0, 1.0), 1.0)
    /// >>> cycle.jacobian([0.0, 0.0]).tolist()  # at the centre, l = -1
    /// [[1.0, -1.0], [1.0, 1.0]]
    fn jacobian<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = Rows::<2>::extract(points, "points")?;
        let lc = self.inner;
        let rows: Vec<[f64; 4]> = py.detach(|| {
            pts.rows
                .iter()
                .map(|&p| {
                    let j = lc.jacobian(&v2(p));
                    [j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]]
                })
                .collect()
        });
        check_results("points", &pts.rows, &rows, "the Jacobian")?;
        let out: Vec<f64> = rows.into_iter().flatten().collect();
        if pts.single {
            f64_array(py, &[2, 2], out)
        } else {
            f64_array(py, &[pts.len(), 2, 2], out)
        }
    }

    fn __repr__(&self) -> String {
        format!("LimitCycle({}, omega={:?})", self.ellipse().__repr__(), self.inner.omega())
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Ellipse, f64))> {
        let lc = slf.get();
        Ok((slf.get_type().into_any(), (lc.ellipse(), lc.inner.omega())))
    }
}
