//! Enclosing ellipses fitted to obstacles: minimum-area ellipses of point sets, polygons,
//! circles, rectangles and ellipses; inflation by a margin; merging two obstacles.
//!
//! # The fit
//!
//! The minimum-area enclosing ellipse (MVEE) of points `p_1 … p_N` is found through its dual,
//! the D-optimal design problem: for weights `u` on the simplex let
//!
//! ```text
//! c(u) = Σ u_i p_i,        Σ(u) = Σ u_i (p_i − c)(p_i − c)ᵀ,        δ_i(u) = (p_i − c)ᵀ Σ⁻¹ (p_i − c).
//! ```
//!
//! **Certificate.** For *every* `u` and every ellipse `{(x − z)ᵀ H (x − z) ≤ 1}` containing the
//! points, `Σ u_i (p_i − z)ᵀ H (p_i − z) ≤ 1` gives `tr(H Σ(u)) ≤ 1` (as
//! `Σ u_i (p_i − z)(p_i − z)ᵀ = Σ(u) + (c − z)(c − z)ᵀ ⪰ Σ(u)`), and the AM–GM inequality on the
//! eigenvalues of `H Σ` gives `det H ≤ 1 / (4 det Σ)`. So every enclosing ellipse has area at least
//!
//! ```text
//! L(u) = π √det(2 Σ(u)) = 2π √det Σ(u).
//! ```
//!
//! Conversely, with `m(u) = maxᵢ δ_i / 2 ≥ 1` (the weighted mean of `δ_i` is 2), the ellipse
//! `{(x − c)ᵀ (2 m Σ)⁻¹ (x − c) ≤ 1}` contains every point and has area `m · L(u)`. Its relative
//! excess over the optimum is therefore at most `m(u) − 1`, the **relative area (duality) gap**,
//! which the iteration drives below [`FitOptions::tolerance`].
//!
//! **Iteration.** On the convex hull (Andrew's monotone chain) of the points, after an affine
//! normalisation (principal axes, unit spread; the MVEE is affine-equivariant, so this changes
//! nothing but the conditioning), in up to four phases that share the iteration bound
//! [`FitOptions::max_iterations`] (each step of each phase counts as one iteration):
//!
//! 1. Khachiyan's algorithm with the Todd–Yildirim drop steps from the Kumar–Yildirim start (at
//!    most 4 extreme points), at most 100 steps: each step moves the weights towards the point of
//!    largest `δ` (`u ← (1 − τ) u + τ e_j`, `τ = (δ_j − 2)/(3 δ_j)`, the exact line search for
//!    `log det Σ`) or away from the support point of smallest `δ` (the same formula, negative
//!    `τ`, clipped so that the weight reaches 0 at most: the drop step). Rectangles, regular
//!    polygons and other symmetric sets finish here.
//! 2. A primal log-barrier path-following Newton method (5 unknowns, `O(hull)` work per step),
//!    which takes the gap to about `1e-9`–`1e-10` in 100–200 steps however many points are
//!    nearly active (where the first-order steps slow to a crawl).
//! 3. A dual active-set Newton polish on the support of the barrier's multipliers (quadratic
//!    once the support is found; skipped for supports over 64 points).
//! 4. Todd–Yildirim again, for whatever budget is left.
//!
//! The gap `m − 1` is the stopping test throughout; the best certified fit of the phases is
//! kept. After [`FitOptions::max_iterations`] steps without reaching the tolerance the ellipse
//! still contains every point and [`EnclosingFit::gap`] reports how far from optimal it may be.
//! Typical counts: a few to a few hundred steps for tens of points, under 1000 for 20 000
//! scattered points, a few thousand for hundreds of points all nearly on one ellipse.
//!
//! **Containment, exactly.** The result is finally scaled about its centre by the largest level
//! `l` of eq 14 over the input (points, or the exact maximum over each circle or ellipse, see
//! [`max_level`]), so that every input has computed level `l ≤ 0` (the brief's bound `1e-12` with
//! room to spare). The reported gap includes this factor, and [`EnclosingFit::converged`] says
//! whether that gap is within the tolerance.
//!
//! **Rounding floor.** The factor is `1 + l` with `l` the rounding of the result: its centre and
//! axes are `f64`s, exact to about `ε |c|` and `ε a` (`ε = 2.2e-16`, `c` the centre, `a ≥ b` the
//! semi-axes), which is `ε (|c| + a) / b` relative to the short semi-axis (the centre, rounded
//! twice, can be off by `√2 ε |c|`, and the factor is twice the relative offset). The certified
//! gap cannot go much below that floor, however tight the fit in the normalised coordinates
//! (there its gap reaches `1e-13`); measured: 0.04 to 0.9 times the floor (a triangle about
//! `1e-5` thick, 388 from the origin: `1.2e-9`; sets 1e-3 across, 100 from the origin:
//! `1e-11`). A tolerance below the floor is not reached: the fit reports `converged: false`
//! and the certified gap. (So can a fit whose normalised gap stops just under the tolerance:
//! the factor takes it over by up to the floor.)
//!
//! # Circles, ellipses and margins
//!
//! A union of circles or ellipses is fitted by an active-set (cutting-plane) loop: fit the MVEE of
//! a few boundary samples of each shape, find for each shape the point of largest level (exactly,
//! [`max_level`]), add those points and refit, until the largest level `L` satisfies
//! `(1 + gap)(1 + L) ≤ 1 + tolerance`. The samples lie in the union, so the sample fit's lower
//! bound `L(u)` is a lower bound for the union too; the scaled ellipse's area over that bound is
//! the reported (certified) gap. The loop converges linearly (the largest violation falls by a
//! factor of 4 to 50 per round); nearly osculating shapes (a disk whose curvature is close to the
//! ellipse's at the contact) converge slowest and can exhaust the iteration bound, in which case
//! [`EnclosingFit::converged`] is `false` and the certified gap (in tests below `1e-6`) is
//! reported; containment is exact either way.
//!
//! The obstacle `P` grown by a margin `r` is the Minkowski sum `P ⊕ B(r)`; for a point set it is
//! `conv(P) ⊕ B(r) = conv(⋃ B(p_i, r))` over the hull vertices, a union of disks, fitted exactly
//! as above ([`enclosing_ellipse_with_margin`]). [`inflate`] instead grows an already fitted ellipse
//! by a closed-form construction; it contains `MVEE(P) ⊕ B(r) ⊇ P ⊕ B(r)` and so is never tighter
//! than the direct fit.
//!
//! # Degenerate input
//!
//! Fewer than 3 distinct points, or points on one line (relative width below `1e-9`, measured as
//! the ratio of the RMS spreads along the principal axes of the hull vertices), have no enclosing
//! ellipse of positive minimal area: by default the fit returns
//! [`Error::InvalidParameter`] naming `points` and saying why; with
//! [`FitOptions::min_half_width`] set to `Some(w)` it returns instead a thin ellipse with the
//! segment between the two extreme points as its major axis and semi-minor axis `w` (a circle of
//! radius `w` for a single point), scaled to contain every point. A non-finite coordinate is
//! [`Error::NonFinite`] naming `points[i]`. A positive margin makes any non-empty point set
//! non-degenerate.
//!
//! ```
//! use nalgebra::Vector2;
//! use tvset_core::enclosing::{enclosing_ellipse, enclosing_ellipse_with_margin, merge, FitOptions};
//!
//! // The corners of a 4 × 2 rectangle: the circumscribed ellipse, semi-axes 4/√2 and 2/√2.
//! let corners = [
//!     Vector2::new(-2.0, -1.0),
//!     Vector2::new(2.0, -1.0),
//!     Vector2::new(2.0, 1.0),
//!     Vector2::new(-2.0, 1.0),
//! ];
//! let opts = FitOptions::default();
//! let e = enclosing_ellipse(&corners, &opts)?;
//! assert!((e.area() - std::f64::consts::PI * 4.0 * 2.0 / 2.0).abs() < 1e-8);
//! assert!(corners.iter().all(|p| e.level(p) <= 1e-12));
//!
//! // Grown by a vehicle radius plus a tracking margin of 0.5 in total.
//! let grown = enclosing_ellipse_with_margin(&corners, 0.5, &opts)?;
//! assert!(grown.level(&Vector2::new(2.5, 0.0)) <= 1e-12);
//!
//! // Merging two avoidance ellipses into one.
//! let other = tvset_core::ellipse::Ellipse::new(Vector2::new(4.0, 0.0), 1.0, 0.5, 0.3)?;
//! let both = merge(&e, &other)?;
//! assert!(tvset_core::enclosing::max_level(&both, &e) <= 0.0);
//! assert!(tvset_core::enclosing::max_level(&both, &other) <= 0.0);
//! # Ok::<(), tvset_core::Error>(())
//! ```

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

use crate::ellipse::Ellipse;
use crate::error::{finite, Error, Result};

/// Relative width (ratio of the RMS spreads along the principal axes) below which a point set
/// counts as collinear.
pub const COLLINEAR_RELATIVE_WIDTH: f64 = 1e-9;

/// Boundary samples per circle or ellipse that seed the active-set loop.
const SEED_SAMPLES: usize = 16;
/// Bound on the rounds of the active-set loop for circles and ellipses.
const MAX_ROUNDS: usize = 60;

/// Options of the enclosing-ellipse fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Bound on the relative area gap `area / optimum − 1` (see the [module docs](self));
    /// default `1e-9`. Must be finite and in `[1e-14, 1)`. Not reachable below the rounding
    /// floor `ε (|c| + a) / b` of the result (centre `c`, semi-axes `a ≥ b`; module docs): a
    /// thin set far from the origin then ends with [`EnclosingFit::converged`] `false`.
    pub tolerance: f64,
    /// Bound on the total number of Khachiyan/Todd–Yildirim steps (over all rounds of the
    /// active-set loop for circles and ellipses); default `10_000`. Must be at least 1.
    pub max_iterations: usize,
    /// Fallback for degenerate point sets (fewer than 3 distinct points, collinear points):
    /// `None` (the default) makes them an error; `Some(w)` (`w > 0`) fits a thin ellipse of
    /// semi-minor axis `w` along the segment between the extreme points instead.
    pub min_half_width: Option<f64>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { tolerance: 1e-9, max_iterations: 10_000, min_half_width: None }
    }
}

impl FitOptions {
    fn validate(&self) -> Result<()> {
        finite("tolerance", self.tolerance)?;
        if !(1e-14..1.0).contains(&self.tolerance) {
            return Err(Error::invalid("tolerance", self.tolerance, "a relative area gap in [1e-14, 1)"));
        }
        if self.max_iterations == 0 {
            return Err(Error::invalid("max_iterations", 0, "at least 1 iteration"));
        }
        if let Some(w) = self.min_half_width {
            finite("min_half_width", w)?;
            if w <= 0.0 {
                return Err(Error::invalid("min_half_width", w, "a half-width > 0 (or None for an error)"));
            }
        }
        Ok(())
    }
}

/// The result of a fit with its certificate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnclosingFit {
    /// The enclosing ellipse; every input has level `l ≤ 0` in it (as computed).
    pub ellipse: Ellipse,
    /// Certified bound on `area / optimal area − 1` (up to rounding: about `1e-15`, or the
    /// rounding floor of the [module docs](self) for thin sets far from the origin); finite
    /// even where the area itself overflows (`a b > 5.7e307`), computed as a ratio.
    /// `f64::INFINITY` for the degenerate fallback of [`FitOptions::min_half_width`], which has
    /// no optimum.
    pub gap: f64,
    /// Khachiyan/Todd–Yildirim steps taken.
    pub iterations: usize,
    /// Whether the certified [`gap`](Self::gap) is at most [`FitOptions::tolerance`] (reached
    /// within [`FitOptions::max_iterations`]; `false` for the degenerate fallback, and below the
    /// rounding floor of the [module docs](self)). The ellipse contains the input either way.
    pub converged: bool,
}

/// A disk: centre and radius (`> 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// The centre.
    pub center: Vector2<f64>,
    /// The radius, `> 0`.
    pub radius: f64,
}

impl Circle {
    /// The disk of `radius` around `center` (checked when fitted).
    pub fn new(center: Vector2<f64>, radius: f64) -> Self {
        Circle { center, radius }
    }
}

/// A rotated rectangle: centre, full width (along `angle`), full height, angle (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectangle {
    /// The centre.
    pub center: Vector2<f64>,
    /// The full side length along the direction `angle`, `> 0`.
    pub width: f64,
    /// The full side length perpendicular to `angle`, `> 0`.
    pub height: f64,
    /// The direction of the `width` side against the horizontal (radians).
    pub angle: f64,
}

impl Rectangle {
    /// The rectangle of `width × height` around `center`, its `width` side along `angle`.
    pub fn new(center: Vector2<f64>, width: f64, height: f64, angle: f64) -> Self {
        Rectangle { center, width, height, angle }
    }

    /// The four corners, counter-clockwise: `center + R(angle) (±width/2, ±height/2)`.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (s, c) = self.angle.sin_cos();
        let (hw, hh) = (0.5 * self.width, 0.5 * self.height);
        let at = |x: f64, y: f64| self.center + Vector2::new(c * x - s * y, s * x + c * y);
        [at(-hw, -hh), at(hw, -hh), at(hw, hh), at(-hw, hh)]
    }
}

/// One part of an obstacle, for [`fit_shapes`].
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A single point (a laser return, a vertex).
    Point(Vector2<f64>),
    /// A polygon, by its vertices (only their convex hull matters).
    Polygon(Vec<Vector2<f64>>),
    /// A disk.
    Circle(Circle),
    /// A rotated rectangle.
    Rectangle(Rectangle),
    /// A (filled) ellipse.
    Ellipse(Ellipse),
}

// ---------------------------------------------------------------------------------------------
// Public entry points
// ---------------------------------------------------------------------------------------------

/// The minimum-area ellipse enclosing `points`, within a relative area gap of
/// `opts.tolerance` (see the [module docs](self) for the algorithm and certificate).
///
/// Every point has level `l ≤ 0` in the result. If the iteration bound is hit first, the
/// result still contains every point but may be less tight; [`fit_points`] reports the gap.
///
/// # Errors
/// [`Error::NonFinite`] naming `points[i]` for a non-finite coordinate;
/// [`Error::InvalidParameter`] naming `points` for fewer than 3 distinct points or collinear
/// points (unless [`FitOptions::min_half_width`] is set), or naming the option for invalid
/// options.
pub fn enclosing_ellipse(points: &[Vector2<f64>], opts: &FitOptions) -> Result<Ellipse> {
    fit_points(points, opts).map(|f| f.ellipse)
}

/// [`enclosing_ellipse`] with its certificate (gap, iterations, convergence).
///
/// # Errors
/// As [`enclosing_ellipse`].
pub fn fit_points(points: &[Vector2<f64>], opts: &FitOptions) -> Result<EnclosingFit> {
    opts.validate()?;
    check_points("points", points)?;
    fit_point_set("points", points, opts)
}

/// The minimum-area ellipse enclosing a polygon given by its `vertices` (any order, convex or
/// not: an ellipse contains the polygon iff it contains its vertices).
///
/// # Errors
/// As [`enclosing_ellipse`], naming `vertices`.
pub fn enclosing_polygon(vertices: &[Vector2<f64>], opts: &FitOptions) -> Result<Ellipse> {
    opts.validate()?;
    check_points("vertices", vertices)?;
    fit_point_set("vertices", vertices, opts).map(|f| f.ellipse)
}

/// The minimum-area ellipse enclosing the obstacle `conv(points)` grown by `margin`, i.e. the
/// Minkowski sum `conv(points) ⊕ B(margin)` (the set of positions within `margin` of the
/// obstacle).
///
/// The grown set is the convex hull of the disks of radius `margin` around the hull vertices;
/// they are fitted exactly (active-set loop with the exact disk-in-ellipse test of
/// [`max_level`]), so every point within `margin` of the obstacle has level `l ≤ 0` and the area
/// is within `opts.tolerance` of the optimum for the grown set. This is tighter than
/// `inflate(&enclosing_ellipse(points)?, margin)`, which encloses the larger set
/// `MVEE(points) ⊕ B(margin)`. With `margin = 0` this is [`enclosing_ellipse`]; with
/// `margin > 0` degenerate point sets (one point, collinear points) are fine.
///
/// # Errors
/// As [`enclosing_ellipse`]; [`Error::InvalidParameter`] for a negative or non-finite `margin`.
pub fn enclosing_ellipse_with_margin(points: &[Vector2<f64>], margin: f64, opts: &FitOptions) -> Result<Ellipse> {
    fit_shapes_named("points", &points.iter().map(|p| Shape::Point(*p)).collect::<Vec<_>>(), margin, opts)
        .map(|f| f.ellipse)
}

/// The minimum-area ellipse enclosing a set of disks (within `opts.tolerance`, certified; each
/// disk has maximum level `l ≤ 0`, decided exactly by [`max_level`]).
///
/// # Errors
/// [`Error::NonFinite`] / [`Error::InvalidParameter`] naming `circles[i].center` or
/// `circles[i].radius` (radius `> 0`); [`Error::InvalidParameter`] for an empty slice or invalid
/// options.
pub fn enclosing_circles(circles: &[Circle], opts: &FitOptions) -> Result<Ellipse> {
    let shapes: Vec<Shape> = circles.iter().map(|c| Shape::Circle(*c)).collect();
    fit_shapes_named("circles", &shapes, 0.0, opts).map(|f| f.ellipse)
}

/// The minimum-area ellipse enclosing a set of rotated rectangles (their corners). A single
/// rectangle gives its circumscribed ellipse, semi-axes `w/√2` and `h/√2`, area `π w h / 2`.
///
/// # Errors
/// [`Error::NonFinite`] / [`Error::InvalidParameter`] naming `rectangles[i].…` (sides `> 0`),
/// an empty slice, or invalid options.
pub fn enclosing_rectangles(rectangles: &[Rectangle], opts: &FitOptions) -> Result<Ellipse> {
    let shapes: Vec<Shape> = rectangles.iter().map(|r| Shape::Rectangle(*r)).collect();
    fit_shapes_named("rectangles", &shapes, 0.0, opts).map(|f| f.ellipse)
}

/// The minimum-area ellipse enclosing a set of (filled) ellipses, certified as for circles.
///
/// # Errors
/// [`Error::InvalidParameter`] for an empty slice or invalid options.
pub fn enclosing_ellipses(ellipses: &[Ellipse], opts: &FitOptions) -> Result<Ellipse> {
    let shapes: Vec<Shape> = ellipses.iter().map(|e| Shape::Ellipse(*e)).collect();
    fit_shapes_named("ellipses", &shapes, 0.0, opts).map(|f| f.ellipse)
}

/// One ellipse enclosing both `e1` and `e2` (the fix for overlapping avoidance ellipses): the
/// minimum-area ellipse of their union within the default tolerance `1e-9`, with
/// `max_level(&merged, e1) ≤ 0` and `max_level(&merged, e2) ≤ 0` exactly (as computed).
///
/// # Errors
/// None in practice (the inputs are valid ellipses); the `Result` carries the fit's errors.
pub fn merge(e1: &Ellipse, e2: &Ellipse) -> Result<Ellipse> {
    enclosing_ellipses(&[*e1, *e2], &FitOptions::default())
}

/// The general fit: the minimum-area ellipse enclosing the union of `shapes`, each grown by
/// `margin ≥ 0`, with its certificate.
///
/// Points, polygons and rectangles grown by the margin are the convex hull of disks of radius
/// `margin` around their vertices, and circles grow to radius `radius + margin`: these are
/// fitted exactly. An [`Shape::Ellipse`] grown by a margin is replaced by [`inflate`]`(e,
/// margin)`, which contains it, so the fit contains the grown obstacle but its gap is measured
/// against the (slightly larger) inflated ellipses.
///
/// # Errors
/// [`Error::NonFinite`] / [`Error::InvalidParameter`] naming `shapes[i]…` or `margin`;
/// [`Error::InvalidParameter`] naming `shapes` for an empty or degenerate set (see the
/// [module docs](self)) or for invalid options.
pub fn fit_shapes(shapes: &[Shape], margin: f64, opts: &FitOptions) -> Result<EnclosingFit> {
    fit_shapes_named("shapes", shapes, margin, opts)
}

/// An ellipse with the same centre and axes directions that contains `ellipse ⊕ B(margin)`,
/// every point within `margin` of the ellipse (`margin ≥ 0`).
///
/// **Construction.** Write an ellipse as `E(M) = {x : xᵀ M⁻¹ x ≤ 1}` (centred), with support
/// function `h(n) = √(nᵀ M n)`. For any `p > 0`,
/// `E(M₁) ⊕ E(M₂) ⊆ E((1 + 1/p) M₁ + (1 + p) M₂)`, because
/// `(h₁ + h₂)² = h₁² + 2 h₁ h₂ + h₂² ≤ (1 + 1/p) h₁² + (1 + p) h₂²` (AM–GM,
/// `2 h₁ h₂ ≤ h₁²/p + p h₂²`), and a convex body whose support function dominates another's
/// contains it. With `M₁ = diag(a², b²)` (in the axes frame), `M₂ = margin² I` and `p = t/margin`
/// the result has semi-axes
///
/// ```text
/// a' = √((1 + r/t) a² + r (t + r)),     b' = √((1 + r/t) b² + r (t + r)),     r = margin,
/// ```
///
/// for any `t > 0`; `det = a'² b'²` is convex in `p` (a sum of `(1 + 1/p)²`, `(2 + p + 1/p)`
/// and `(1 + p)²` with positive weights) and decreasing for `t < min(a, b)`, increasing for
/// `t > max(a, b)`, so the smallest member is found by golden-section search on
/// `t ∈ [min(a, b), max(a, b)]`. For a circle (`a = b`) this gives `a' = a + r`, exact. In general
/// it is not the minimum-area ellipse of `E ⊕ B(r)` but close to it.
///
/// Note that the tempting `(a + r, b + r)` does **not** contain `E ⊕ B(r)` in general: for
/// `a = 10, b = 1, r = 1` its support in the direction 45° is `√62.5 ≈ 7.91`, that of the grown
/// set `√50.5 + 1 ≈ 8.11`.
///
/// # Errors
/// [`Error::NonFinite`] / [`Error::InvalidParameter`] for a non-finite or negative `margin`.
pub fn inflate(ellipse: &Ellipse, margin: f64) -> Result<Ellipse> {
    finite("margin", margin)?;
    if margin < 0.0 {
        return Err(Error::invalid("margin", margin, "a margin >= 0"));
    }
    if margin == 0.0 {
        return Ok(*ellipse);
    }
    let (a, b, r) = (ellipse.a(), ellipse.b(), margin);
    let axes = |t: f64| {
        let k = 1.0 + r / t;
        let e = r * (t + r);
        ((k * a * a + e).sqrt(), (k * b * b + e).sqrt())
    };
    let det = |t: f64| {
        let (x, y) = axes(t);
        x * y
    };
    let (mut lo, mut hi) = (a.min(b), a.max(b));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut m1, mut m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (det(m1), det(m2));
    for _ in 0..200 {
        if hi - lo <= 1e-15 * hi {
            break;
        }
        if f1 <= f2 {
            hi = m2;
            m2 = m1;
            f2 = f1;
            m1 = hi - g * (hi - lo);
            f1 = det(m1);
        } else {
            lo = m1;
            m1 = m2;
            f1 = f2;
            m2 = lo + g * (hi - lo);
            f2 = det(m2);
        }
    }
    let (ai, bi) = axes(0.5 * (lo + hi));
    Ellipse::new(ellipse.center(), ai, bi, ellipse.phi())
}

/// The largest level `l` of `outer` (eq 14) over the filled ellipse `inner`: `≤ 0` iff `inner`
/// lies in the closed `outer`.
///
/// Exact up to rounding: with `inner = {c + G u : |u| ≤ 1}` and `outer`'s unit-circle map
/// `x ↦ W (x − c_o)`, the level is `|w₀ + B u|² − 1` (`w₀ = W (c − c_o)`, `B = W G`), a convex
/// quadratic in `u` whose maximum over the unit disk lies on the circle and solves the
/// trust-region equations `(λ I − BᵀB) u = Bᵀ w₀`, `|u| = 1`, `λ ≥ λ_max(BᵀB)`; `λ` is the unique
/// root of the secular equation on `(λ_max, λ_max + |Bᵀ w₀|]`, found by bisection (the "hard
/// case" included).
pub fn max_level(outer: &Ellipse, inner: &Ellipse) -> f64 {
    max_level_over(outer, &inner.center(), &unit_map(inner)).0
}

// ---------------------------------------------------------------------------------------------
// Validation and dispatch
// ---------------------------------------------------------------------------------------------

fn check_points(name: &str, points: &[Vector2<f64>]) -> Result<()> {
    for (i, p) in points.iter().enumerate() {
        for v in [p.x, p.y] {
            if !v.is_finite() {
                return Err(Error::NonFinite { name: format!("{name}[{i}]"), value: v });
            }
        }
    }
    Ok(())
}

fn check_vec(name: &str, v: &Vector2<f64>) -> Result<()> {
    finite(&format!("{name}[0]"), v.x)?;
    finite(&format!("{name}[1]"), v.y)?;
    Ok(())
}

fn check_positive(name: &str, v: f64) -> Result<()> {
    finite(name, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(name, v, "a finite number > 0"))
    }
}

fn fit_shapes_named(name: &str, shapes: &[Shape], margin: f64, opts: &FitOptions) -> Result<EnclosingFit> {
    opts.validate()?;
    finite("margin", margin)?;
    if margin < 0.0 {
        return Err(Error::invalid("margin", margin, "a margin >= 0"));
    }
    if shapes.is_empty() {
        return Err(Error::invalid(name, "[] (empty)", "at least one point or shape to enclose"));
    }
    let mut points: Vec<Vector2<f64>> = Vec::new();
    let mut ellipses: Vec<Ellipse> = Vec::new();
    for (i, s) in shapes.iter().enumerate() {
        match s {
            Shape::Point(p) => {
                check_vec(&format!("{name}[{i}]"), p)?;
                points.push(*p);
            }
            Shape::Polygon(v) => {
                if v.is_empty() {
                    return Err(Error::invalid(format!("{name}[{i}]"), "[] (empty)", "a polygon with vertices"));
                }
                check_points(&format!("{name}[{i}]"), v)?;
                points.extend_from_slice(v);
            }
            Shape::Circle(c) => {
                check_vec(&format!("{name}[{i}].center"), &c.center)?;
                check_positive(&format!("{name}[{i}].radius"), c.radius)?;
                ellipses.push(Ellipse::new(c.center, c.radius + margin, c.radius + margin, 0.0)?);
            }
            Shape::Rectangle(r) => {
                check_vec(&format!("{name}[{i}].center"), &r.center)?;
                check_positive(&format!("{name}[{i}].width"), r.width)?;
                check_positive(&format!("{name}[{i}].height"), r.height)?;
                finite(&format!("{name}[{i}].angle"), r.angle)?;
                points.extend_from_slice(&r.corners());
            }
            Shape::Ellipse(e) => ellipses.push(inflate(e, margin)?),
        }
    }
    if margin > 0.0 {
        // conv(P) ⊕ B(r) = conv of the disks around the hull vertices of P.
        for p in convex_hull(&points) {
            ellipses.push(Ellipse::new(p, margin, margin, 0.0)?);
        }
        points.clear();
    }
    if ellipses.is_empty() {
        return fit_point_set(name, &points, opts);
    }
    fit_union(&points, &ellipses, opts)
}

// ---------------------------------------------------------------------------------------------
// Point sets
// ---------------------------------------------------------------------------------------------

fn fit_point_set(name: &str, points: &[Vector2<f64>], opts: &FitOptions) -> Result<EnclosingFit> {
    let hull = convex_hull(points);
    let fit = match hull.len() {
        0 => return Err(Error::invalid(name, "[] (empty)", "at least 3 distinct points not all on one line")),
        // Two hull vertices: two distinct points, or more points on one segment.
        2 if points.iter().any(|p| *p != hull[0] && *p != hull[1]) => Err(Degenerate::Collinear(0.0)),
        1 | 2 => Err(Degenerate::Few(hull.len())),
        _ => mvee(&hull, opts.tolerance, opts.max_iterations),
    };
    let fit = match fit {
        Ok(f) => f,
        Err(d) => {
            let Some(w) = opts.min_half_width else {
                return Err(match d {
                    Degenerate::Few(k) => Error::invalid(
                        name,
                        format!("{} point(s), {k} distinct", points.len()),
                        "at least 3 distinct points not all on one line \
                         (or the min_half_width option for a thin-ellipse fallback)",
                    ),
                    Degenerate::Collinear(rw) => Error::invalid(
                        name,
                        format!("{} points on one line (relative width {rw:.3e})", points.len()),
                        format!(
                            "points not all on one line (relative width >= {COLLINEAR_RELATIVE_WIDTH:e}; \
                             or the min_half_width option for a thin-ellipse fallback)"
                        ),
                    ),
                });
            };
            let e = thin_fallback(&hull, w)?;
            let e = scale_to_contain(e, |e| max_point_level(e, points))?;
            return Ok(EnclosingFit { ellipse: e, gap: f64::INFINITY, iterations: 0, converged: false });
        }
    };
    // An ellipse outside `Ellipse`'s range (semi-axes of about 1e-154 to 1e154: points spread
    // over less, or more) is an error about the points, not about an internal semi-axis.
    let unrepresentable = |e: Error| {
        Error::invalid(
            name,
            format!("{} points whose enclosing ellipse is not representable ({e})", points.len()),
            "points spread over about 1e-150 to 1e150",
        )
    };
    let e = ellipse_from_cov(&fit.center, &fit.cov, fit.sqrt_det_cov).map_err(unrepresentable)?;
    let e = scale_to_contain(e, |e| max_point_level(e, points)).map_err(unrepresentable)?;
    let gap = fit.area_ratio(&e) - 1.0;
    // The normalised fit's own flag does not see the containment factor (the rounding floor of
    // `FitOptions::tolerance`): the certified gap decides.
    Ok(EnclosingFit { ellipse: e, gap, iterations: fit.iterations, converged: gap <= opts.tolerance })
}

fn thin_fallback(hull: &[Vector2<f64>], w: f64) -> Result<Ellipse> {
    // The two hull vertices farthest apart span the major axis.
    let (mut p, mut q, mut best) = (hull[0], hull[0], -1.0);
    for (i, a) in hull.iter().enumerate() {
        for b in &hull[i..] {
            let d = (b - a).norm_squared();
            if d > best {
                (p, q, best) = (*a, *b, d);
            }
        }
    }
    let d = q - p;
    let half = 0.5 * d.norm();
    if half == 0.0 {
        return Ellipse::new(p, w, w, 0.0);
    }
    Ellipse::new(p + 0.5 * d, half, w, d.y.atan2(d.x))
}

fn max_point_level(e: &Ellipse, points: &[Vector2<f64>]) -> f64 {
    points.iter().map(|p| e.level(p)).fold(f64::NEG_INFINITY, f64::max)
}

/// Scales `e` about its centre so that `worst(e)` (the largest level over the input) is `≤ 0`
/// and, up to a few ulps, `= 0`.
fn scale_to_contain(e: Ellipse, worst: impl Fn(&Ellipse) -> f64) -> Result<Ellipse> {
    let l = worst(&e);
    if !l.is_finite() || l <= -1.0 {
        // Everything at the centre, or garbage: only grow.
        return Ok(e);
    }
    let mut k = 1.0 + l;
    let mut out = e.level_set(k - 1.0)?;
    let mut bump = 2.0 * f64::EPSILON;
    for _ in 0..60 {
        let l = worst(&out);
        if l <= 0.0 {
            return Ok(out);
        }
        k *= 1.0 + l + bump;
        bump *= 2.0;
        out = e.level_set(k - 1.0)?;
    }
    Ok(out)
}

/// Andrew's monotone chain: the convex hull, counter-clockwise, without collinear or repeated
/// points (1 point for a single distinct point, 2 for collinear points).
fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    // `+ 0.0` turns −0.0 into 0.0: `total_cmp` sorts them apart, and the same point twice (not
    // adjacent after the sort, so not deduplicated) made the chain drop a real vertex.
    let mut pts: Vec<Vector2<f64>> = points.iter().map(|p| p.map(|v| v + 0.0)).collect();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() <= 2 {
        return pts;
    }
    let cross =
        |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * pts.len());
    for p in &pts {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    let lower = hull.len() + 1;
    for p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    hull.pop();
    hull
}

enum Degenerate {
    Few(usize),
    Collinear(f64),
}

#[derive(Clone, Copy)]
struct Mvee {
    center: Vector2<f64>,
    /// `M` with the ellipse `{(x − c)ᵀ M⁻¹ (x − c) ≤ 1}` containing the points.
    cov: Matrix2<f64>,
    /// `√det M`, computed from its factors (`det M` itself overflows where the product of
    /// the points' spreads along their principal axes exceeds about 1e154).
    sqrt_det_cov: f64,
    /// The lower bound `L(u)` on the area of every enclosing ellipse in the normalised
    /// coordinates; `L(u) · det T⁻¹` in the input's (see [`Mvee::area_ratio`]).
    lower_area: f64,
    /// `det T⁻¹` of the normalisation.
    det_t_inv: f64,
    iterations: usize,
    converged: bool,
}

impl Mvee {
    /// `area(e) / (L(u) · det T⁻¹)`, the ratio whose excess over 1 is the certified gap (module
    /// docs). Both areas exceed `f64::MAX` where `a b > f64::MAX / π ≈ 5.7e307` (semi-axes up to
    /// 1.3e154 are representable): there both are taken `2¹⁰²⁴` times smaller first. Powers of
    /// two scale exactly, so the ratio is the plain one, bit for bit, wherever that is finite.
    fn area_ratio(&self, e: &Ellipse) -> f64 {
        let (area, lower) = (e.area(), self.lower_area * self.det_t_inv);
        if area.is_finite() && lower.is_finite() {
            return area / lower;
        }
        let s = 2f64.powi(-512);
        PI * (e.a() * s) * (e.b() * s) / (self.lower_area * (self.det_t_inv * s * s))
    }
}

/// Khachiyan / Todd–Yildirim with drop steps and Kumar–Yildirim start on the (hull) points.
fn mvee(pts: &[Vector2<f64>], tol: f64, max_iter: usize) -> std::result::Result<Mvee, Degenerate> {
    let n = pts.len();
    let inv_n = 1.0 / n as f64;
    // The mean about the first point: differences of nearby coordinates are exact (Sterbenz),
    // so a small set far from the origin (a few ulps across at 1e10) keeps its shape, where
    // the rounding of a plain mean would add a spurious spread across a thin set and let a
    // numerically collinear one through the collinearity test below.
    let p0 = pts[0];
    let mean_d = pts.iter().fold(Vector2::zeros(), |s, p| s + (p - p0)) * inv_n;
    let mean = p0 + mean_d;
    let mut q: Vec<Vector2<f64>> = pts.iter().map(|p| (p - p0) - mean_d).collect();
    // Affine normalisation q = T (p − mean): twice, rotate to the principal axes and scale each
    // axis to unit RMS spread. `t_inv = T⁻¹`, `det_t_inv = det T⁻¹ > 0` from its factors.
    let mut t_inv = Matrix2::identity();
    let mut det_t_inv = 1.0;
    for pass in 0..2 {
        let mut c = Matrix2::zeros();
        for v in &q {
            c += v * v.transpose();
        }
        let theta = 0.5 * (2.0 * c[(0, 1)]).atan2(c[(0, 0)] - c[(1, 1)]);
        let (s, co) = theta.sin_cos();
        let rot = Matrix2::new(co, s, -s, co);
        let (mut sx, mut sy) = (0.0, 0.0);
        for v in q.iter_mut() {
            *v = rot * *v;
            sx += v.x * v.x;
            sy += v.y * v.y;
        }
        let (sx, sy) = ((sx * inv_n).sqrt(), (sy * inv_n).sqrt());
        let rel = sy.min(sx) / sx.max(sy);
        if pass == 0 && (rel.is_nan() || rel < COLLINEAR_RELATIVE_WIDTH) {
            return Err(Degenerate::Collinear(if rel.is_finite() { rel } else { 0.0 }));
        }
        for v in q.iter_mut() {
            *v = Vector2::new(v.x / sx, v.y / sy);
        }
        t_inv *= rot.transpose() * Matrix2::new(sx, 0.0, 0.0, sy);
        det_t_inv *= sx * sy;
    }

    // Kumar–Yildirim start: the extreme points along x, then along the normal of their chord.
    let mut u = vec![0.0; n];
    let argext = |dir: Vector2<f64>| {
        let (mut imin, mut imax) = (0, 0);
        for (i, v) in q.iter().enumerate() {
            if v.dot(&dir) < q[imin].dot(&dir) {
                imin = i;
            }
            if v.dot(&dir) > q[imax].dot(&dir) {
                imax = i;
            }
        }
        (imin, imax)
    };
    let (i0, i1) = argext(Vector2::x());
    let chord = q[i1] - q[i0];
    let (i2, i3) = argext(Vector2::new(-chord.y, chord.x));
    for i in [i0, i1, i2, i3] {
        u[i] = 1.0;
    }
    let support: f64 = u.iter().sum();
    u.iter_mut().for_each(|w| *w /= support);
    if weighted_moments(&q, &u).1.determinant() <= 1e-12 {
        u.iter_mut().for_each(|w| *w = inv_n);
    }

    let mut delta = vec![0.0; n];
    let mut phase = todd_yildirim(&q, &mut u, &mut delta, tol, max_iter.min(TY_FIRST_STEPS));
    if phase.det_cov.is_nan() {
        return Err(Degenerate::Collinear(0.0));
    }
    if !phase.converged && phase.steps < max_iter {
        if let Some((b, w)) = barrier_newton(&q, &phase, tol, max_iter - phase.steps) {
            let steps = phase.steps + b.steps;
            if b.gap < phase.gap {
                phase = b;
                // Polish from the barrier's multiplier estimates (tiny weights dropped).
                let wmax = w.iter().cloned().fold(0.0, f64::max);
                u.iter_mut().zip(&w).for_each(|(ui, wi)| *ui = if *wi > 1e-9 * wmax { *wi } else { 0.0 });
                let total: f64 = u.iter().sum();
                u.iter_mut().for_each(|ui| *ui /= total);
            }
            phase.steps = steps;
        }
        // Then the dual Newton polish and Todd–Yildirim again, sharing what is left of the budget.
        type Refine = fn(&[Vector2<f64>], &mut [f64], &mut [f64], f64, usize) -> Phase;
        for refine in [dual_newton as Refine, todd_yildirim] {
            if phase.converged || phase.steps >= max_iter {
                break;
            }
            let more = refine(&q, &mut u, &mut delta, tol, max_iter - phase.steps);
            let steps = phase.steps + more.steps;
            if more.gap < phase.gap {
                phase = more;
            }
            phase.steps = steps;
        }
    }
    // A numerically singular normalised set (what rounding leaves of a collinear one) has no
    // positive `det M`: collinear, not a NaN ellipse.
    if !(phase.det_cov > 0.0 && phase.det_cov.is_finite()) {
        return Err(Degenerate::Collinear(0.0));
    }
    Ok(Mvee {
        center: mean + t_inv * phase.center,
        cov: t_inv * phase.cov * t_inv.transpose(),
        sqrt_det_cov: det_t_inv * phase.det_cov.sqrt(),
        lower_area: phase.lower_area,
        det_t_inv,
        iterations: phase.steps,
        converged: phase.converged,
    })
}

/// Newton steps allowed per centring of the barrier phase.
const CENTRING_STEPS: usize = 60;

/// Steps of the Todd–Yildirim phase before the barrier-Newton phase takes over.
const TY_FIRST_STEPS: usize = 100;

/// A fit in the normalised coordinates.
struct Phase {
    center: Vector2<f64>,
    /// `M` of the containing ellipse `{(x − c)ᵀ M⁻¹ (x − c) ≤ 1}`.
    cov: Matrix2<f64>,
    det_cov: f64,
    /// The lower bound `L(u)`.
    lower_area: f64,
    /// `π √det M / L(u) − 1`.
    gap: f64,
    steps: usize,
    converged: bool,
}

/// The Khachiyan / Todd–Yildirim iteration from the weights `u` (updated in place).
fn todd_yildirim(q: &[Vector2<f64>], u: &mut [f64], delta: &mut [f64], tol: f64, max_steps: usize) -> Phase {
    let mut steps = 0;
    loop {
        let (c, sigma) = weighted_moments(q, u);
        let det = sigma.determinant();
        if !(det > 0.0 && det.is_finite()) {
            // Singular moments (a numerically collinear set): no step is defined; the caller
            // sees `det_cov` NaN and reports the set as collinear.
            let nan = f64::NAN;
            return Phase { center: c, cov: sigma, det_cov: nan, lower_area: nan, gap: nan, steps, converged: false };
        }
        let inv = Matrix2::new(sigma[(1, 1)], -sigma[(0, 1)], -sigma[(1, 0)], sigma[(0, 0)]) / det;
        let (mut j, mut k) = (0, usize::MAX);
        for (i, v) in q.iter().enumerate() {
            let d = v - c;
            delta[i] = d.dot(&(inv * d));
            if delta[i] > delta[j] {
                j = i;
            }
            if u[i] > 0.0 && (k == usize::MAX || delta[i] < delta[k]) {
                k = i;
            }
        }
        let m = 0.5 * delta[j];
        let converged = m - 1.0 <= tol;
        if converged || steps >= max_steps {
            return Phase {
                center: c,
                cov: sigma * (2.0 * m),
                det_cov: 4.0 * m * m * det,
                lower_area: 2.0 * PI * det.sqrt(),
                gap: m - 1.0,
                steps,
                converged,
            };
        }
        steps += 1;
        let (up, down) = (delta[j] - 2.0, 2.0 - delta[k]);
        if up >= down {
            let tau = up / (3.0 * delta[j]);
            u.iter_mut().for_each(|w| *w *= 1.0 - tau);
            u[j] += tau;
        } else {
            let limit = -u[k] / (1.0 - u[k]);
            let tau = if delta[k] > 0.0 { ((delta[k] - 2.0) / (3.0 * delta[k])).max(limit) } else { limit };
            u.iter_mut().for_each(|w| *w *= 1.0 - tau);
            if tau == limit {
                u[k] = 0.0;
            } else {
                u[k] += tau;
            }
        }
        let total: f64 = u.iter().sum();
        u.iter_mut().for_each(|w| *w /= total);
    }
}

/// Largest support for the dual Newton polish (its linear systems are dense in the support).
const NEWTON_MAX_SUPPORT: usize = 64;

/// The dual active-set Newton polish: Newton steps for `max log det Σ(u)` on the support of `u`
/// (plus the most violated point), with the Hessian `−K`, `K_ij = (1 + d_iᵀ Σ⁻¹ d_j)²`
/// (regularised), the step clipped at the simplex boundary (dropping weights that reach 0) and
/// backtracked until `log det Σ` increases. Converges quadratically once the support is
/// identified; hands back (not converged) when the support is too large or no step helps.
fn dual_newton(q: &[Vector2<f64>], u: &mut [f64], delta: &mut [f64], tol: f64, max_steps: usize) -> Phase {
    let mut steps = 0;
    let mut idx: Vec<usize> = Vec::new();
    let mut cand = vec![0.0; u.len()];
    loop {
        let (c, sigma) = weighted_moments(q, u);
        let det = sigma.determinant();
        let inv = Matrix2::new(sigma[(1, 1)], -sigma[(0, 1)], -sigma[(1, 0)], sigma[(0, 0)]) / det;
        let mut j = 0;
        for (i, v) in q.iter().enumerate() {
            let d = v - c;
            delta[i] = d.dot(&(inv * d));
            if delta[i] > delta[j] {
                j = i;
            }
        }
        let m = 0.5 * delta[j];
        let converged = m - 1.0 <= tol;
        let phase = |steps| Phase {
            center: c,
            cov: sigma * (2.0 * m),
            det_cov: 4.0 * m * m * det,
            lower_area: 2.0 * PI * det.sqrt(),
            gap: m - 1.0,
            steps,
            converged,
        };
        if converged || steps >= max_steps {
            return phase(steps);
        }
        idx.clear();
        idx.extend((0..q.len()).filter(|&i| u[i] > 0.0 || i == j));
        let k = idx.len();
        if k > NEWTON_MAX_SUPPORT {
            return phase(steps);
        }
        steps += 1;
        let mut kkt = nalgebra::DMatrix::<f64>::zeros(k + 1, k + 1);
        let mut rhs = nalgebra::DVector::<f64>::zeros(k + 1);
        let mut diag_max: f64 = 0.0;
        for (a, &ia) in idx.iter().enumerate() {
            let da = q[ia] - c;
            for (b, &ib) in idx.iter().enumerate() {
                let kab = (1.0 + da.dot(&(inv * (q[ib] - c)))).powi(2);
                kkt[(a, b)] = kab;
            }
            diag_max = diag_max.max(kkt[(a, a)]);
            kkt[(a, k)] = 1.0;
            kkt[(k, a)] = 1.0;
            rhs[a] = 1.0 + delta[ia];
        }
        for a in 0..k {
            kkt[(a, a)] += 1e-10 * diag_max;
        }
        let Some(sol) = kkt.lu().solve(&rhs) else { return phase(steps) };
        let mut alpha: f64 = 1.0;
        for (a, &ia) in idx.iter().enumerate() {
            if sol[a] < 0.0 {
                alpha = alpha.min(u[ia] / -sol[a]);
            }
        }
        let f0 = det.ln();
        let mut accepted = false;
        for _ in 0..40 {
            cand.copy_from_slice(u);
            for (a, &ia) in idx.iter().enumerate() {
                let w = u[ia] + alpha * sol[a];
                cand[ia] = if w > 1e-15 { w } else { 0.0 };
            }
            let total: f64 = cand.iter().sum();
            cand.iter_mut().for_each(|w| *w /= total);
            let f1 = weighted_moments(q, &cand).1.determinant().ln();
            if f1 > f0 {
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        if !accepted {
            return phase(steps);
        }
        u.copy_from_slice(&cand);
    }
}

type V5 = SVector<f64, 5>;
type M5 = SMatrix<f64, 5, 5>;

/// The primal log-barrier (path-following Newton) phase, started from a Todd–Yildirim fit.
///
/// The ellipse is `{x : |A x − b| ≤ 1}` with `A ≻ 0` symmetric (3 parameters) and `b` (2):
/// its area is `π / det A` and each constraint `|A q_i − b|² ≤ 1` is convex, so
/// `t (−log det A) − Σ log(1 − |A q_i − b|²)` is convex and self-concordant; Newton steps with
/// backtracking centre it for `t = N, 8N, 64N, …`. At each centre the multiplier estimates
/// `u_i ∝ 1/(1 − |A q_i − b|²)` give the lower bound `L(u)` of the module docs, and the ellipse
/// (shrunk to touch the points) the upper bound; the phase stops when their ratio is within the
/// tolerance.
fn barrier_newton(q: &[Vector2<f64>], start: &Phase, tol: f64, max_steps: usize) -> Option<(Phase, Vec<f64>)> {
    // Start: the containing ellipse of the first phase, grown by 0.1 % (strictly feasible).
    let root = sqrtm(&start.cov.try_inverse()?)? / 1.001;
    let bvec = root * start.center;
    let mut z = V5::new(root[(0, 0)], root[(0, 1)], root[(1, 1)], bvec.x, bvec.y);
    let basis = [Matrix2::new(1.0, 0.0, 0.0, 0.0), Matrix2::new(0.0, 1.0, 1.0, 0.0), Matrix2::new(0.0, 0.0, 0.0, 1.0)];
    let split = |z: &V5| (Matrix2::new(z[0], z[1], z[1], z[2]), Vector2::new(z[3], z[4]));
    let objective = |z: &V5, t: f64| -> Option<f64> {
        let (a, b) = split(z);
        let det = a.determinant();
        if !(a[(0, 0)] > 0.0 && det > 0.0) {
            return None;
        }
        let mut f = -t * det.ln();
        for p in q {
            let s = 1.0 - (a * p - b).norm_squared();
            if s.is_nan() || s <= 0.0 {
                return None;
            }
            f -= s.ln();
        }
        Some(f)
    };
    let mut t = q.len() as f64;
    let mut steps = 0;
    let mut best: Option<(Phase, Vec<f64>)> = None;
    let mut u = vec![0.0; q.len()];
    for _outer in 0..64 {
        // Centre for this t.
        let mut centred = false;
        for _ in 0..CENTRING_STEPS {
            if steps >= max_steps {
                break;
            }
            let (a, b) = split(&z);
            let ainv = a.try_inverse()?;
            let mut g = V5::zeros();
            let mut h = M5::zeros();
            for k in 0..3 {
                let ak = ainv * basis[k];
                g[k] = -t * ak.trace();
                for l in 0..3 {
                    h[(k, l)] = t * (ak * ainv * basis[l]).trace();
                }
            }
            for p in q {
                let y = a * p - b;
                let s = 1.0 - y.norm_squared();
                let jac = SMatrix::<f64, 2, 5>::new(p.x, p.y, 0.0, -1.0, 0.0, 0.0, p.x, p.y, 0.0, -1.0);
                let jy = jac.transpose() * y;
                g += jy * (2.0 / s);
                h += jac.transpose() * jac * (2.0 / s) + jy * jy.transpose() * (4.0 / (s * s));
            }
            let dz = -(h.cholesky()?.solve(&g));
            let lam2 = -g.dot(&dz);
            if lam2.is_nan() || lam2 <= 1e-14 {
                centred = true;
                break;
            }
            steps += 1;
            let f0 = objective(&z, t)?;
            let mut alpha = 1.0;
            let mut moved = false;
            for _ in 0..60 {
                let cand = z + dz * alpha;
                if let Some(f) = objective(&cand, t) {
                    if f <= f0 - 0.25 * alpha * lam2 {
                        z = cand;
                        moved = true;
                        break;
                    }
                }
                alpha *= 0.5;
            }
            if !moved {
                break;
            }
            if lam2 < 1e-10 {
                centred = true;
                break;
            }
        }
        // Certificate at this centre.
        let (a, b) = split(&z);
        let mut smax: f64 = 0.0;
        for (p, w) in q.iter().zip(u.iter_mut()) {
            let r2 = (a * p - b).norm_squared();
            smax = smax.max(r2);
            *w = 1.0 / (1.0 - r2);
        }
        let total: f64 = u.iter().sum();
        u.iter_mut().for_each(|w| *w /= total);
        let (_, sigma) = weighted_moments(q, &u);
        let lower = 2.0 * PI * sigma.determinant().sqrt();
        let det_a = a.determinant();
        let ainv = a.try_inverse()?;
        let cov = ainv * ainv * smax;
        let det_cov = smax * smax / (det_a * det_a);
        let gap = PI * det_cov.sqrt() / lower - 1.0;
        if lower > 0.0 && gap.is_finite() && best.as_ref().is_none_or(|bst| gap < bst.0.gap) {
            best = Some((
                Phase { center: ainv * b, cov, det_cov, lower_area: lower, gap, steps, converged: gap <= tol },
                u.clone(),
            ));
        }
        // Stop at convergence, at the budget, or when rounding stalls the centring (|y| ≈ 1
        // to within ~1e-12 at large t); the Todd–Yildirim polish takes over from there.
        let best_gap = best.as_ref().map_or(f64::INFINITY, |b| b.0.gap);
        if best.as_ref().is_some_and(|b| b.0.converged) || steps >= max_steps || (!centred && best_gap < 1e-7) {
            break;
        }
        t *= 8.0;
    }
    best.map(|(mut b, w)| {
        b.steps = steps;
        (b, w)
    })
}

/// The symmetric square root of a 2×2 symmetric positive definite matrix:
/// `√M = (M + √det M · I) / √(tr M + 2 √det M)`.
fn sqrtm(m: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let det = m.determinant();
    if !(det > 0.0 && m[(0, 0)] > 0.0) {
        return None;
    }
    let sd = det.sqrt();
    let r = (m + Matrix2::identity() * sd) / (m.trace() + 2.0 * sd).sqrt();
    Some(0.5 * (r + r.transpose()))
}

fn weighted_moments(q: &[Vector2<f64>], u: &[f64]) -> (Vector2<f64>, Matrix2<f64>) {
    let mut c = Vector2::zeros();
    for (v, w) in q.iter().zip(u) {
        if *w > 0.0 {
            c += *w * v;
        }
    }
    let mut s = Matrix2::zeros();
    for (v, w) in q.iter().zip(u) {
        if *w > 0.0 {
            let d = v - c;
            s += *w * d * d.transpose();
        }
    }
    (c, s)
}

/// The ellipse `{(x − c)ᵀ M⁻¹ (x − c) ≤ 1}`: closed-form 2×2 eigen-decomposition of `M`, the
/// small semi-axis as `√det M / √λ_max` (no cancellation, and no overflow of `det M`: the
/// caller gives `√det M`).
fn ellipse_from_cov(center: &Vector2<f64>, m: &Matrix2<f64>, sqrt_det: f64) -> Result<Ellipse> {
    let (p, r, q) = (m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]);
    let big = 0.5 * (p + q + (p - q).hypot(2.0 * r));
    let a = big.sqrt();
    let phi = 0.5 * (2.0 * r).atan2(p - q);
    Ellipse::new(*center, a, sqrt_det / a, phi)
}

// ---------------------------------------------------------------------------------------------
// Unions of circles and ellipses
// ---------------------------------------------------------------------------------------------

/// `G` with `e = {c + G u : |u| ≤ 1}`.
fn unit_map(e: &Ellipse) -> Matrix2<f64> {
    let (c, s) = e.cos_sin();
    Matrix2::new(e.a() * c, -e.b() * s, e.a() * s, e.b() * c)
}

/// The largest level of `outer` over `{c + G u : |u| ≤ 1}` and the point attaining it.
/// (The third value is the angle `θ` of the maximiser `u = (cos θ, sin θ)`.)
fn max_level_over(outer: &Ellipse, c: &Vector2<f64>, g: &Matrix2<f64>) -> (f64, Vector2<f64>, f64) {
    let (co, so) = outer.cos_sin();
    let w = Matrix2::new(co / outer.a(), so / outer.a(), -so / outer.b(), co / outer.b());
    let w0 = outer.to_unit(c);
    let b = w * g;
    let p = b.transpose() * b;
    let gv = b.transpose() * w0;
    let theta = 0.5 * (2.0 * p[(0, 1)]).atan2(p[(0, 0)] - p[(1, 1)]);
    let (s, cs) = theta.sin_cos();
    let (v1, v2) = (Vector2::new(cs, s), Vector2::new(-s, cs));
    let (p1, p2) = (v1.dot(&(p * v1)), v2.dot(&(p * v2)));
    let (v1, v2, p1, p2) = if p1 >= p2 { (v1, v2, p1, p2) } else { (v2, -v1, p2, p1) };
    let (g1, g2) = (v1.dot(&gv), v2.dot(&gv));
    let value = |u: &Vector2<f64>| (w0 + b * u).norm_squared() - 1.0;
    let mut best = (value(&v1), v1);
    let mut consider = |u: Vector2<f64>| {
        let n = u.norm();
        if n > 0.0 && n.is_finite() {
            let u = u / n;
            let v = value(&u);
            if v > best.0 {
                best = (v, u);
            }
        }
    };
    consider(-v1);
    let gn = g1.hypot(g2);
    if gn > 0.0 {
        let secular = |lam: f64| (g1 / (lam - p1)).powi(2) + (g2 / (lam - p2)).powi(2) - 1.0;
        let (mut lo, mut hi) = (p1, p1 + gn);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if secular(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let lam = hi;
        let u2 = g2 / (lam - p2);
        let u1 = g1 / (lam - p1);
        consider(u1 * v1 + u2 * v2);
        if u2.abs() <= 1.0 {
            let u1h = (1.0 - u2 * u2).sqrt();
            consider(u1h.copysign(if g1 == 0.0 { 1.0 } else { g1 }) * v1 + u2 * v2);
        }
    }
    (best.0, c + g * best.1, best.1.y.atan2(best.1.x))
}

fn max_shape_level(e: &Ellipse, points: &[Vector2<f64>], shapes: &[(Vector2<f64>, Matrix2<f64>)]) -> f64 {
    let lp = max_point_level(e, points);
    shapes.iter().map(|(c, g)| max_level_over(e, c, g).0).fold(lp, f64::max)
}

/// The angles `θ` of the local maxima (outside `e`) of `e`'s level along
/// `{c + G (cos θ, sin θ)}`, found on [`LOCAL_SAMPLES`] samples and refined by golden-section
/// search.
fn local_maxima(e: &Ellipse, c: &Vector2<f64>, g: &Matrix2<f64>, out: &mut Vec<f64>) {
    let at = |t: f64| c + g * Vector2::new(t.cos(), t.sin());
    let f = |t: f64| e.level(&at(t));
    let h = TAU / LOCAL_SAMPLES as f64;
    let vals: [f64; LOCAL_SAMPLES] = std::array::from_fn(|i| f(h * i as f64));
    let gr = 0.5 * (5f64.sqrt() - 1.0);
    for i in 0..LOCAL_SAMPLES {
        let (prev, next) = (vals[(i + LOCAL_SAMPLES - 1) % LOCAL_SAMPLES], vals[(i + 1) % LOCAL_SAMPLES]);
        if !(vals[i] > prev && vals[i] >= next) {
            continue;
        }
        let (mut lo, mut hi) = (h * (i as f64 - 1.0), h * (i as f64 + 1.0));
        let (mut m1, mut m2) = (hi - gr * (hi - lo), lo + gr * (hi - lo));
        let (mut f1, mut f2) = (f(m1), f(m2));
        for _ in 0..80 {
            if f1 >= f2 {
                hi = m2;
                (m2, f2) = (m1, f1);
                m1 = hi - gr * (hi - lo);
                f1 = f(m1);
            } else {
                lo = m1;
                (m1, f1) = (m2, f2);
                m2 = lo + gr * (hi - lo);
                f2 = f(m2);
            }
        }
        let t = 0.5 * (lo + hi);
        if f(t) > 0.0 {
            out.push(t);
        }
    }
}

/// Samples per boundary in the search for local maxima of the level.
const LOCAL_SAMPLES: usize = 64;

fn fit_union(points: &[Vector2<f64>], ellipses: &[Ellipse], opts: &FitOptions) -> Result<EnclosingFit> {
    let shapes: Vec<(Vector2<f64>, Matrix2<f64>)> = ellipses.iter().map(|e| (e.center(), unit_map(e))).collect();
    // Boundary samples by (shape, angle); they only accumulate, so the fits grow monotonically.
    let mut samples: Vec<(usize, f64)> = Vec::new();
    for j in 0..shapes.len() {
        for i in 0..SEED_SAMPLES {
            samples.push((j, TAU * i as f64 / SEED_SAMPLES as f64));
        }
    }
    let point_hull = convex_hull(points);
    let at = |(j, t): (usize, f64)| shapes[j].0 + shapes[j].1 * Vector2::new(t.cos(), t.sin());
    let inner_tol = 0.5 * opts.tolerance;
    let mut iterations = 0;
    let mut last: Option<(Ellipse, Mvee, f64)> = None;
    let mut found: Vec<f64> = Vec::new();
    let mut prev_worst = 1e-1;
    let mut cloud: Vec<Vector2<f64>> = Vec::new();
    for _ in 0..MAX_ROUNDS {
        cloud.clear();
        cloud.extend_from_slice(&point_hull);
        cloud.extend(samples.iter().map(|s| at(*s)));
        let hull = convex_hull(&cloud);
        if hull.len() < 3 {
            break;
        }
        // At most half of what is left per round (or all of it below `ROUND_MIN_ITERATIONS`): a
        // round whose fit stalls short of its tolerance (clustered contact samples: the barrier
        // phase's floor can sit near 5e-8) must not take the whole budget, so that later rounds
        // still add contacts and lower the largest violation, which the certified gap carries.
        let left = opts.max_iterations.saturating_sub(iterations);
        let budget = left.min(ROUND_MIN_ITERATIONS).max(left / 2).max(1);
        // Early rounds need no more accuracy than the violation they are about to fix.
        let round_tol = inner_tol.max(1e-2 * prev_worst).min(1e-3);
        let Ok(fit) = mvee(&hull, round_tol, budget) else { break };
        iterations += fit.iterations;
        let e = ellipse_from_cov(&fit.center, &fit.cov, fit.sqrt_det_cov)?;
        let inner_gap = fit.area_ratio(&e);
        let mut worst = max_point_level(&e, points);
        let mut added = 0;
        for (j, (c, g)) in shapes.iter().enumerate() {
            let (l, _, theta) = max_level_over(&e, c, g);
            worst = worst.max(l);
            if l > 0.0 {
                found.clear();
                found.push(theta);
                local_maxima(&e, c, g, &mut found);
                for &t in found.iter() {
                    if samples.iter().all(|&(k, s)| k != j || angle_distance(s, t) > DUPLICATE_ANGLE) {
                        samples.push((j, t));
                        added += 1;
                    }
                }
            }
        }
        // Keep the best certified round (a failed last round must not spoil an earlier one).
        let certified = inner_gap * (1.0 + worst.max(0.0));
        if last.as_ref().is_none_or(|&(_, _, c)| certified < c) {
            last = Some((e, fit, certified));
        }
        prev_worst = worst.max(0.0);
        if inner_gap * (1.0 + worst) <= 1.0 + opts.tolerance && fit.converged {
            break;
        }
        // A stalled round (its fit short of its tolerance) still locates the contacts: go on
        // while it added some. With nothing added the next round sees the same hull: that helps
        // only when this round's tolerance was looser than the final one (every shape already
        // inside the early, loose fit: that fit must still be tightened, not returned).
        let tighter = fit.converged && round_tol > inner_tol;
        if iterations >= opts.max_iterations || (added == 0 && !tighter) {
            break;
        }
    }
    let Some((e, fit, _)) = last else {
        return Err(Error::invalid("shapes", "a degenerate set", "shapes whose union has positive area"));
    };
    let e = scale_to_contain(e, |e| max_shape_level(e, points, &shapes))?;
    let gap = fit.area_ratio(&e) - 1.0;
    Ok(EnclosingFit { ellipse: e, gap, iterations, converged: gap <= opts.tolerance })
}

/// The fewest iterations a round of [`fit_union`] may take while the bound lasts (its cap is
/// half of what is left of [`FitOptions::max_iterations`]).
const ROUND_MIN_ITERATIONS: usize = 500;

/// A new contact estimate this close (radians) to a sample of its shape is not added.
const DUPLICATE_ANGLE: f64 = 1e-9;

fn angle_distance(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn expect_points_error(r: Result<Ellipse>, needle: &str) {
        match r {
            Err(Error::InvalidParameter { name, value, expected }) => {
                assert_eq!(name, "points");
                let msg = format!("{value} {expected}");
                assert!(msg.contains(needle), "{msg}");
            }
            other => panic!("expected InvalidParameter on points, got {other:?}"),
        }
    }

    #[test]
    fn too_few_points() {
        let o = FitOptions::default();
        expect_points_error(enclosing_ellipse(&[], &o), "3 distinct");
        expect_points_error(enclosing_ellipse(&[v(1.0, 2.0)], &o), "1 distinct");
        expect_points_error(enclosing_ellipse(&[v(1.0, 2.0), v(1.0, 2.0), v(1.0, 2.0)], &o), "1 distinct");
        // Four points on a segment: reported as collinear, not as "2 distinct".
        let line = [v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0), v(3.0, 0.0)];
        expect_points_error(enclosing_ellipse(&line, &o), "on one line");
        expect_points_error(enclosing_ellipse(&[v(1.0, 2.0), v(3.0, 2.0), v(1.0, 2.0)], &o), "2 distinct");
    }

    #[test]
    fn collinear_points() {
        let o = FitOptions::default();
        let line: Vec<_> = (0..10).map(|i| v(i as f64, 2.0 * i as f64 + 1.0)).collect();
        expect_points_error(enclosing_ellipse(&line, &o), "one line");
        // Collinear up to rounding: a hull of 3 points with a negligible width.
        let almost = [v(0.0, 0.0), v(1.0, 1e-14), v(2.0, 0.0)];
        expect_points_error(enclosing_ellipse(&almost, &o), "one line");
        // Thin but genuine: fine.
        let thin = [v(0.0, 0.0), v(1.0, 1e-6), v(2.0, 0.0)];
        let e = enclosing_ellipse(&thin, &o).unwrap();
        assert!(thin.iter().all(|p| e.level(p) <= 0.0));
    }

    #[test]
    fn non_finite_points() {
        let o = FitOptions::default();
        let r = enclosing_ellipse(&[v(0.0, 0.0), v(f64::NAN, 1.0), v(1.0, 0.0)], &o);
        assert!(matches!(r, Err(Error::NonFinite { ref name, .. }) if name == "points[1]"), "{r:?}");
        let r = enclosing_ellipse(&[v(0.0, 0.0), v(1.0, 1.0), v(1.0, f64::INFINITY)], &o);
        assert!(matches!(r, Err(Error::NonFinite { ref name, .. }) if name == "points[2]"), "{r:?}");
    }

    #[test]
    fn bad_options_and_shapes() {
        let pts = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let bad = |o: FitOptions, name: &str| {
            let e = enclosing_ellipse(&pts, &o).unwrap_err();
            assert!(e.to_string().contains(name), "{e}");
        };
        bad(FitOptions { tolerance: 0.0, ..Default::default() }, "tolerance");
        bad(FitOptions { tolerance: f64::NAN, ..Default::default() }, "tolerance");
        bad(FitOptions { max_iterations: 0, ..Default::default() }, "max_iterations");
        bad(FitOptions { min_half_width: Some(-1.0), ..Default::default() }, "min_half_width");
        let o = FitOptions::default();
        assert!(enclosing_ellipse_with_margin(&pts, -1.0, &o).unwrap_err().to_string().contains("margin"));
        assert!(enclosing_circles(&[], &o).unwrap_err().to_string().contains("circles"));
        let e = enclosing_circles(&[Circle::new(v(0.0, 0.0), 0.0)], &o).unwrap_err();
        assert!(e.to_string().contains("circles[0].radius"), "{e}");
        let e = enclosing_rectangles(&[Rectangle::new(v(0.0, 0.0), 1.0, -1.0, 0.0)], &o).unwrap_err();
        assert!(e.to_string().contains("rectangles[0].height"), "{e}");
        let e = inflate(&Ellipse::new(v(0.0, 0.0), 1.0, 1.0, 0.0).unwrap(), f64::NAN).unwrap_err();
        assert!(e.to_string().contains("margin"), "{e}");
    }

    #[test]
    fn thin_fallback_when_asked() {
        let o = FitOptions { min_half_width: Some(0.25), ..Default::default() };
        let one = fit_points(&[v(1.0, 2.0)], &o).unwrap();
        assert_eq!((one.ellipse.a(), one.ellipse.b()), (0.25, 0.25));
        assert!(!one.converged && one.gap.is_infinite());
        let line: Vec<_> = (0..5).map(|i| v(i as f64, i as f64)).collect();
        let e = enclosing_ellipse(&line, &o).unwrap();
        assert!(line.iter().all(|p| e.level(p) <= 0.0));
        assert!((e.a() - 2.0 * 2f64.sqrt()).abs() < 1e-12 && (e.b() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn margin_makes_degenerate_sets_fine() {
        let o = FitOptions::default();
        let e = enclosing_ellipse_with_margin(&[v(1.0, 2.0)], 0.5, &o).unwrap();
        assert!((e.a() - 0.5).abs() < 1e-6 && (e.b() - 0.5).abs() < 1e-6, "{e:?}");
        let e = enclosing_ellipse_with_margin(&[v(0.0, 0.0), v(4.0, 0.0)], 1.0, &o).unwrap();
        for i in 0..360 {
            let t = TAU * i as f64 / 360.0;
            for c in [v(0.0, 0.0), v(4.0, 0.0)] {
                assert!(e.level(&(c + v(t.cos(), t.sin()))) <= 1e-12);
            }
        }
    }

    #[test]
    fn naive_inflation_fails_but_inflate_contains() {
        let e = Ellipse::new(v(0.0, 0.0), 10.0, 1.0, 0.0).unwrap();
        let naive = Ellipse::new(v(0.0, 0.0), 11.0, 2.0, 0.0).unwrap();
        let good = inflate(&e, 1.0).unwrap();
        let mut naive_worst = f64::NEG_INFINITY;
        for i in 0..3600 {
            let t = TAU * i as f64 / 3600.0;
            let x = e.from_unit(&v(t.cos(), t.sin()));
            let n = e.gradient(&x).normalize();
            let y = x + n;
            naive_worst = naive_worst.max(naive.level(&y));
            assert!(good.level(&y) <= 1e-12);
        }
        assert!(naive_worst > 0.01, "{naive_worst}");
        let c = inflate(&Ellipse::new(v(1.0, 1.0), 2.0, 2.0, 0.3).unwrap(), 0.5).unwrap();
        assert!((c.a() - 2.5).abs() < 1e-12 && (c.b() - 2.5).abs() < 1e-12);
    }

    #[test]
    fn max_level_is_exact() {
        let outer = Ellipse::new(v(0.5, -0.2), 3.0, 1.5, 0.4).unwrap();
        for (inner, brute_n) in [
            (Ellipse::new(v(1.0, 0.3), 1.0, 0.4, -1.1).unwrap(), 200_000),
            (Ellipse::new(v(0.5, -0.2), 0.7, 0.7, 0.0).unwrap(), 200_000),
            (Ellipse::new(v(4.0, 2.0), 0.1, 2.0, 2.0).unwrap(), 200_000),
        ] {
            let exact = max_level(&outer, &inner);
            let brute = (0..brute_n)
                .map(|i| {
                    let t = TAU * i as f64 / brute_n as f64;
                    outer.level(&inner.from_unit(&v(t.cos(), t.sin())))
                })
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(exact >= brute - 1e-13 && exact - brute < 1e-8, "{exact} vs {brute}");
        }
        // Concentric circles: the hard case of the trust-region problem (g = 0).
        let o = Ellipse::new(v(0.0, 0.0), 2.0, 2.0, 0.0).unwrap();
        let i = Ellipse::new(v(0.0, 0.0), 1.0, 0.5, 0.7).unwrap();
        assert!((max_level(&o, &i) - (0.25 - 1.0)).abs() < 1e-15);
    }

    #[test]
    fn hull_removes_interior_and_collinear() {
        let pts = [v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0), v(2.0, 2.0), v(0.0, 2.0), v(1.0, 1.0), v(0.0, 1.0)];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4, "{h:?}");
    }
}
