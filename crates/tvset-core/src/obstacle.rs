//! Obstacles and the shared obstacle field.
//!
//! An [`Obstacle`] is an avoidance ellipse (eq 14) together with the limit-cycle field that
//! circulates around it (eqs 16/20). The [`ObstacleField`] holds every obstacle of a scenario;
//! every vehicle sees every obstacle. Avoidance ellipses must not overlap: the supervisor's
//! guarantees rely on a vehicle circulating around one ellipse being outside all others.

use nalgebra::Vector2;

use crate::ellipse::Ellipse;
use crate::error::{Error, Result};
use crate::limit_cycle::LimitCycle;

/// Which way vehicles circulate around an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Rotation {
    /// Counter-clockwise (`ω > 0`), scenario name `"ccw"`.
    #[serde(rename = "ccw")]
    CounterClockwise,
    /// Clockwise (`ω < 0`), scenario name `"cw"`.
    #[serde(rename = "cw")]
    Clockwise,
    /// Chosen by the supervisor at each detection, per vehicle and encounter: the side whose
    /// detour deviates less from the vehicle's nominal path (see
    /// [`crate::supervisor`]), kept for the whole encounter. Scenario name `"auto"`.
    #[serde(rename = "auto")]
    Auto,
}

impl Rotation {
    /// `"ccw"`, `"cw"` or `"auto"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Rotation::CounterClockwise => "ccw",
            Rotation::Clockwise => "cw",
            Rotation::Auto => "auto",
        }
    }
    /// Parses `"ccw"`, `"cw"` or `"auto"`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `direction`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "ccw" => Ok(Rotation::CounterClockwise),
            "cw" => Ok(Rotation::Clockwise),
            "auto" => Ok(Rotation::Auto),
            other => Err(Error::invalid("direction", format!("{other:?}"), "\"ccw\", \"cw\" or \"auto\"")),
        }
    }
}

/// One obstacle: its avoidance ellipse and the limit cycle around it, turning one way or, with
/// [`Rotation::Auto`], either way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// The cycle turning at `ω` as given (for `Auto`: counter-clockwise, `ω = |rate|`).
    cycle: LimitCycle,
    /// The cycle turning the other way, `−ω` (used only when `auto`).
    reverse: LimitCycle,
    auto: bool,
}

impl Obstacle {
    /// An obstacle enclosed by `ellipse`, bypassed at angular rate `omega`
    /// (`> 0` counter-clockwise, `< 0` clockwise).
    ///
    /// # Errors
    /// As [`LimitCycle::new`].
    pub fn new(ellipse: Ellipse, omega: f64) -> Result<Self> {
        let cycle = LimitCycle::new(ellipse, omega)?;
        Ok(Obstacle { cycle, reverse: LimitCycle::new(ellipse, -omega)?, auto: false })
    }

    /// An obstacle bypassed at the angular rate `|rate|` (rad/s) in the direction `rotation`
    /// (for [`Rotation::Auto`], the supervisor chooses per encounter).
    ///
    /// # Errors
    /// As [`LimitCycle::new`]; `rate` must be finite and `> 0`.
    pub fn with_rotation(ellipse: Ellipse, rate: f64, rotation: Rotation) -> Result<Self> {
        crate::error::positive("omega", rate)?;
        match rotation {
            Rotation::CounterClockwise => Obstacle::new(ellipse, rate),
            Rotation::Clockwise => Obstacle::new(ellipse, -rate),
            Rotation::Auto => Ok(Obstacle { auto: true, ..Obstacle::new(ellipse, rate)? }),
        }
    }

    /// The angular rate `ω = 2π v / C` at which the mean speed along the cycle (its perimeter
    /// `C`, [`Ellipse::perimeter`], over the period `2π/ω`) is `speed`. The speed along eq 17
    /// varies around the ellipse between `|ω| min(a, b)` and `|ω| max(a, b)`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `speed` unless it is finite and `> 0`.
    pub fn rate_for_speed(ellipse: &Ellipse, speed: f64) -> Result<f64> {
        crate::error::positive("speed", speed)?;
        Ok(std::f64::consts::TAU * speed / ellipse.perimeter())
    }

    /// The avoidance ellipse.
    #[inline]
    pub fn ellipse(&self) -> &Ellipse {
        self.cycle.ellipse()
    }
    /// The limit cycle around the obstacle (for [`Rotation::Auto`], the counter-clockwise one).
    #[inline]
    pub fn cycle(&self) -> &LimitCycle {
        &self.cycle
    }
    /// The limit cycle as given (`reversed = false`; for [`Rotation::Auto`] the
    /// counter-clockwise one) or turning the other way (`−ω`).
    #[inline]
    pub fn cycle_of(&self, reversed: bool) -> &LimitCycle {
        if reversed {
            &self.reverse
        } else {
            &self.cycle
        }
    }
    /// Whether the supervisor chooses the direction per encounter ([`Rotation::Auto`]).
    #[inline]
    pub fn is_auto(&self) -> bool {
        self.auto
    }
    /// The rotation: `Auto`, or the sign of `ω`.
    pub fn rotation(&self) -> Rotation {
        if self.auto {
            Rotation::Auto
        } else if self.cycle.omega() > 0.0 {
            Rotation::CounterClockwise
        } else {
            Rotation::Clockwise
        }
    }
    /// The same obstacle circulated at `omega` instead (a fixed direction).
    ///
    /// # Errors
    /// As [`LimitCycle::new`].
    pub fn with_omega(&self, omega: f64) -> Result<Self> {
        Obstacle::new(*self.ellipse(), omega)
    }
}

/// Every obstacle of a scenario, with a broad phase for proximity queries.
///
/// The broad phase is a uniform grid over the obstacles' *safety regions* (the level sets
/// `l = k` of the avoidance ellipses, radius `max(a, b)·√(1 + k)` around each centre): a
/// query at a point visits only the obstacles whose safety region's bounding box covers the
/// point's cell, so its cost does not grow with the number of obstacles far away.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleField {
    obstacles: Vec<Obstacle>,
    /// Radius around each centre inside which the safety region lies.
    reach: Vec<f64>,
    pad: f64,
    /// The largest semi-axis of any obstacle (0 for an empty field).
    r_max: f64,
    /// The largest reach (0 for an empty field).
    reach_max: f64,
    grid: Grid,
    /// Each obstacle's centre and `(reach + pad)²`, side by side for
    /// [`ObstacleField::far_from_cell`].
    padded: Vec<(Vector2<f64>, f64)>,
    /// Whether [`ObstacleField::far_from_cell`]'s margin holds with rounding (the padding not
    /// vanishingly small beside the largest reach, the squares normal numbers).
    far_test: bool,
    /// The safety level `k` the field was built for.
    safety_level: f64,
}

/// The broad phase's grid cell of one point, as [`ObstacleField::short_step_cell`] looked it
/// up, kept for a later query at that point ([`ObstacleField::for_each_near_step_in`]) so that
/// it is not looked up twice. An empty one ([`NearCell::default`]) stands also for a cell not
/// looked up: the query then looks it up (an empty cell again, when it was one).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct NearCell {
    /// The cell's obstacles are `items[start..end]` of the grid.
    start: u32,
    end: u32,
}

impl NearCell {
    /// Whether the cell holds no obstacle (or was not looked up).
    #[inline]
    pub(crate) fn is_empty(&self) -> bool {
        self.start == self.end
    }
}

/// The broad phase's grid has at most this many cells per obstacle ([`Grid::build`]).
const CELLS_PER_OBSTACLE: usize = 64;
/// … and at most this many registrations (an obstacle in each cell its padded reach touches).
const REGISTRATIONS_PER_OBSTACLE: usize = 16;

#[derive(Debug, Clone, PartialEq)]
struct Grid {
    origin: Vector2<f64>,
    /// The cells' side: a power of two, so that a coordinate's cell `(v − origin)/cell` is
    /// `(v − origin)·inv_cell` bit for bit (both are the correctly rounded value of the same
    /// exact quotient, a product by a power of two being exact), which the lookups compute
    /// (a multiplication where a division was on each lookup's chain).
    cell: f64,
    /// `1 / cell`, exact.
    inv_cell: f64,
    nx: usize,
    ny: usize,
    /// `nx` and `ny` as `f64` (exact), for the bounds test of a query.
    nx_f: f64,
    ny_f: f64,
    /// `starts[c]..starts[c+1]` indexes `items` for cell `c`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn empty() -> Self {
        Grid {
            origin: Vector2::zeros(),
            cell: 1.0,
            inv_cell: 1.0,
            nx: 0,
            ny: 0,
            nx_f: 0.0,
            ny_f: 0.0,
            starts: vec![0],
            items: Vec::new(),
        }
    }

    fn build(centers: &[Vector2<f64>], reach: &[f64]) -> Self {
        if centers.is_empty() {
            return Grid::empty();
        }
        let mut lo = Vector2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vector2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut mean_reach = 0.0;
        for (c, &r) in centers.iter().zip(reach) {
            lo = lo.inf(&(c - Vector2::repeat(r)));
            hi = hi.sup(&(c + Vector2::repeat(r)));
            mean_reach += r;
        }
        mean_reach /= reach.len() as f64;
        let span = hi - lo;
        // Cells about twice the typical reach (a power of two), coarsened (doubled) until there
        // are at most `CELLS_PER_OBSTACLE` cells and `REGISTRATIONS_PER_OBSTACLE` registrations per
        // obstacle: memory stays O(m) however the obstacles are spread or sized. (Fine cells
        // keep a dense field's cells mostly empty: in `Scenario::grid(2000, 200)` 59 % of the
        // followers' steps looked up a cell holding an obstacle that was not near them (and
        // took the slow path to find that out) with at most 4 cells per obstacle, 33 % with 64.)
        let n = centers.len();
        let max_cells = (CELLS_PER_OBSTACLE * n) as f64;
        let max_items = REGISTRATIONS_PER_OBSTACLE * n;
        let dims = |cell: f64| (((span.x / cell).ceil() as usize).max(1), ((span.y / cell).ceil() as usize).max(1));
        let range = |c: &Vector2<f64>, r: f64, cell: f64, (nx, ny): (usize, usize)| {
            let x0 = axis_cell(c.x - r, lo.x, cell, nx);
            let x1 = axis_cell(c.x + r, lo.x, cell, nx);
            let y0 = axis_cell(c.y - r, lo.y, cell, ny);
            let y1 = axis_cell(c.y + r, lo.y, cell, ny);
            (x0, x1, y0, y1)
        };
        let registrations = |cell: f64| {
            let d = dims(cell);
            let mut total = 0usize;
            for (c, &r) in centers.iter().zip(reach) {
                let (x0, x1, y0, y1) = range(c, r, cell, d);
                total = total.saturating_add((x1 - x0 + 1).saturating_mul(y1 - y0 + 1));
            }
            total
        };
        // (The power of two nearest that, in ratio, doubled while there are too many: between
        // 0.71 and 1.41 times the size at the start, or at most twice the size at which the
        // bounds first hold.)
        let mut cell = pow2_near((2.0 * mean_reach).max(1e-9));
        while (span.x / cell).ceil() * (span.y / cell).ceil() > max_cells || registrations(cell) > max_items {
            cell *= 2.0;
        }
        let (nx, ny) = dims(cell);
        let mut counts = vec![0u32; nx * ny + 1];
        let range = |c: &Vector2<f64>, r: f64| range(c, r, cell, (nx, ny));
        for (c, &r) in centers.iter().zip(reach) {
            let (x0, x1, y0, y1) = range(c, r);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    counts[iy * nx + ix + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let starts = counts.clone();
        let mut fill = counts;
        let mut items = vec![0u32; *starts.last().unwrap_or(&0) as usize];
        for (j, (c, &r)) in centers.iter().zip(reach).enumerate() {
            let (x0, x1, y0, y1) = range(c, r);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    let k = iy * nx + ix;
                    items[fill[k] as usize] = j as u32;
                    fill[k] += 1;
                }
            }
        }
        Grid { origin: lo, cell, inv_cell: 1.0 / cell, nx, ny, nx_f: nx as f64, ny_f: ny as f64, starts, items }
    }

    /// The obstacles registered in `p`'s cell (none outside the grid).
    #[inline]
    fn cell_items(&self, p: &Vector2<f64>) -> &[u32] {
        self.items_of(self.cell(p))
    }

    /// The cell of `p` (empty outside the grid).
    #[inline]
    fn cell(&self, p: &Vector2<f64>) -> NearCell {
        // (An empty grid has `nx_f = 0`: every point is outside.)
        // (`(p − origin)/cell`, bit for bit: `cell` is a power of two.)
        let fx = (p.x - self.origin.x) * self.inv_cell;
        let fy = (p.y - self.origin.y) * self.inv_cell;
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx_f && fy < self.ny_f) {
            return NearCell::default();
        }
        // `0 <= fx < nx` (and so for `fy`): the signed conversion truncates to the same cell
        // as an unsigned one, with fewer instructions.
        self.cell_at(fy as i64 as usize * self.nx + fx as i64 as usize)
    }

    /// Cell `k` (row-major, `k < nx·ny`).
    #[inline(always)]
    fn cell_at(&self, k: usize) -> NearCell {
        NearCell { start: self.starts[k], end: self.starts[k + 1] }
    }

    /// `cells[i]` the cell of index `idx[i]` where bit `i` of `keep` is set, empty elsewhere.
    #[inline(always)]
    fn fill_cells(&self, idx: &[u64], keep: u32, cells: &mut [NearCell]) {
        for (i, (cell, &k)) in cells.iter_mut().zip(idx).enumerate() {
            *cell = if keep >> i & 1 != 0 { self.cell_at(k as usize) } else { NearCell::default() };
        }
    }

    /// The obstacles registered in `cell`.
    #[inline]
    fn items_of(&self, cell: NearCell) -> &[u32] {
        &self.items[cell.start as usize..cell.end as usize]
    }

    /// The obstacles registered in cell `k` (row-major, `k < nx·ny`).
    #[inline]
    fn items_at(&self, k: usize) -> &[u32] {
        self.items_of(self.cell_at(k))
    }
}

/// [`ObstacleField::short_step_cells`] in AVX-512F registers, eight lanes at a time (every
/// lane of a register that holds one asked for; the result is masked by `lanes` afterwards):
/// the same operations
/// on each lane (`vsubpd`, `vmulpd`, `vaddpd` and ordered comparisons, correctly
/// rounded as the scalars'), the cell's index truncated to `i32` where the lane lies inside
/// the grid (`0 <= fx < nx`, where that truncation is `fx as i64`'s), and the cell's range
/// loaded where the lane also steps short (none elsewhere). Falls back on the lane-by-lane
/// queries for a grid of `2³¹` cells or more, or `N` not a multiple of eight.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn short_step_cells_avx512<const N: usize>(
    field: &ObstacleField,
    a: [&[f64; N]; 2],
    b: [&[f64; N]; 2],
    lanes: u32,
    cells: &mut [NearCell; N],
) -> u32 {
    use core::arch::x86_64::{
        _mm512_add_epi64, _mm512_add_pd, _mm512_cmp_pd_mask, _mm512_cvtepi32_epi64, _mm512_cvttpd_epi32,
        _mm512_loadu_pd, _mm512_mul_epu32, _mm512_mul_pd, _mm512_set1_epi64, _mm512_set1_pd, _mm512_storeu_si512,
        _mm512_sub_pd, _CMP_GE_OQ, _CMP_LE_OQ, _CMP_LT_OQ,
    };
    let g = &field.grid;
    const { assert!(N <= 32, "the result holds a bit per lane") };
    // (`starts` has a start per cell and one past the last.)
    if !N.is_multiple_of(8) || g.starts.len() < 2 || g.starts.len() - 1 > i32::MAX as usize {
        return field.short_step_cells_of(a, b, lanes, cells);
    }
    let mut short = 0;
    let (ox, oy, inv) = (_mm512_set1_pd(g.origin.x), _mm512_set1_pd(g.origin.y), _mm512_set1_pd(g.inv_cell));
    let (nx_f, ny_f, zero) = (_mm512_set1_pd(g.nx_f), _mm512_set1_pd(g.ny_f), _mm512_set1_pd(0.0));
    let (nine, pad2) = (_mm512_set1_pd(9.0), _mm512_set1_pd(field.pad * field.pad));
    let nx = _mm512_set1_epi64(g.nx as i64);
    for o in (0..N).step_by(8) {
        if lanes >> o & 0xff == 0 {
            continue;
        }
        // SAFETY: `o + 8 <= N` (`N` a multiple of 8): eight `f64` inside each array.
        #[allow(unsafe_code)]
        let [ax, ay, bx, by] = unsafe { [a[0], a[1], b[0], b[1]].map(|v| _mm512_loadu_pd(v.as_ptr().add(o))) };
        let (dx, dy) = (_mm512_sub_pd(bx, ax), _mm512_sub_pd(by, ay));
        let n2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
        let is_short = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(_mm512_mul_pd(nine, n2), pad2);
        let fx = _mm512_mul_pd(_mm512_sub_pd(ax, ox), inv);
        let fy = _mm512_mul_pd(_mm512_sub_pd(ay, oy), inv);
        let inside = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(fx, zero)
            & _mm512_cmp_pd_mask::<_CMP_GE_OQ>(fy, zero)
            & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(fx, nx_f)
            & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(fy, ny_f);
        // Inside the grid `0 <= fx < nx <= i32::MAX` (so for `fy`): truncated exactly; the cell
        // `fy·nx + fx < nx·ny` (the product of two values below 2³¹ in 64 bits).
        let (ix, iy) = (_mm512_cvtepi32_epi64(_mm512_cvttpd_epi32(fx)), _mm512_cvtepi32_epi64(_mm512_cvttpd_epi32(fy)));
        let k = _mm512_add_epi64(_mm512_mul_epu32(iy, nx), ix);
        let keep = inside & is_short;
        let mut idx = [0u64; 8];
        // SAFETY: eight `u64` stored into an array of eight.
        #[allow(unsafe_code)]
        unsafe {
            _mm512_storeu_si512(idx.as_mut_ptr().cast(), k)
        };
        // (Plain loads of the kept lanes' ranges: on a Zen 5 the function took twice as long
        // with two gathers of them.)
        g.fill_cells(&idx, u32::from(keep), &mut cells[o..o + 8]);
        short |= u32::from(is_short) << o;
    }
    short & lanes
}

/// [`short_step_cells_avx512`] in AVX2 registers, four lanes at a time (the same operations,
/// comparisons and truncation; the masks from the comparisons' sign bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn short_step_cells_avx2<const N: usize>(
    field: &ObstacleField,
    a: [&[f64; N]; 2],
    b: [&[f64; N]; 2],
    lanes: u32,
    cells: &mut [NearCell; N],
) -> u32 {
    use core::arch::x86_64::{
        _mm256_add_epi64, _mm256_add_pd, _mm256_cmp_pd, _mm256_cvtepi32_epi64, _mm256_cvttpd_epi32, _mm256_loadu_pd,
        _mm256_movemask_pd, _mm256_mul_epu32, _mm256_mul_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_storeu_si256,
        _mm256_sub_pd, _CMP_GE_OQ, _CMP_LE_OQ, _CMP_LT_OQ,
    };
    let g = &field.grid;
    const { assert!(N <= 32, "the result holds a bit per lane") };
    if !N.is_multiple_of(4) || g.starts.len() < 2 || g.starts.len() - 1 > i32::MAX as usize {
        return field.short_step_cells_of(a, b, lanes, cells);
    }
    let mut short = 0;
    let (ox, oy, inv) = (_mm256_set1_pd(g.origin.x), _mm256_set1_pd(g.origin.y), _mm256_set1_pd(g.inv_cell));
    let (nx_f, ny_f, zero) = (_mm256_set1_pd(g.nx_f), _mm256_set1_pd(g.ny_f), _mm256_set1_pd(0.0));
    let (nine, pad2) = (_mm256_set1_pd(9.0), _mm256_set1_pd(field.pad * field.pad));
    let nx = _mm256_set1_epi64x(g.nx as i64);
    let bits = |m| _mm256_movemask_pd(m) as u32;
    for o in (0..N).step_by(4) {
        if lanes >> o & 0xf == 0 {
            continue;
        }
        // SAFETY: `o + 4 <= N` (`N` a multiple of 4): four `f64` inside each array.
        #[allow(unsafe_code)]
        let [ax, ay, bx, by] = unsafe { [a[0], a[1], b[0], b[1]].map(|v| _mm256_loadu_pd(v.as_ptr().add(o))) };
        let (dx, dy) = (_mm256_sub_pd(bx, ax), _mm256_sub_pd(by, ay));
        let n2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
        let is_short = bits(_mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_mul_pd(nine, n2), pad2));
        let fx = _mm256_mul_pd(_mm256_sub_pd(ax, ox), inv);
        let fy = _mm256_mul_pd(_mm256_sub_pd(ay, oy), inv);
        let inside = bits(_mm256_cmp_pd::<_CMP_GE_OQ>(fx, zero))
            & bits(_mm256_cmp_pd::<_CMP_GE_OQ>(fy, zero))
            & bits(_mm256_cmp_pd::<_CMP_LT_OQ>(fx, nx_f))
            & bits(_mm256_cmp_pd::<_CMP_LT_OQ>(fy, ny_f));
        // (As in `short_step_cells_avx512`: exact inside the grid.)
        let (ix, iy) = (_mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(fx)), _mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(fy)));
        let k = _mm256_add_epi64(_mm256_mul_epu32(iy, nx), ix);
        let keep = inside & is_short;
        let mut idx = [0u64; 4];
        // SAFETY: four `u64` stored into an array of four.
        #[allow(unsafe_code)]
        unsafe {
            _mm256_storeu_si256(idx.as_mut_ptr().cast(), k)
        };
        g.fill_cells(&idx, keep, &mut cells[o..o + 4]);
        short |= is_short << o;
    }
    short & lanes
}

/// The power of two nearest `x > 0` in ratio (`2^round(log₂ x)`), within the normal range.
fn pow2_near(x: f64) -> f64 {
    2f64.powi((x.log2().round() as i32).clamp(-1022, 1023))
}

/// The cell index along one axis of the coordinate `v` (grid origin `origin`, cell size
/// `cell`, `n` cells), clamped to `0..n` (`0` when `n = 0`): the rule by which
/// [`Grid::build`] registers each obstacle, so a query that finds an obstacle's centre cell
/// with it finds a cell the obstacle is registered in (monotone in `v`: the centre's cell lies
/// between those of its extent's ends).
#[inline]
fn axis_cell(v: f64, origin: f64, cell: f64, n: usize) -> usize {
    (((v - origin) / cell).floor().max(0.0) as usize).min(n.max(1) - 1)
}

impl ObstacleField {
    /// An empty field.
    pub fn empty() -> Self {
        ObstacleField {
            obstacles: Vec::new(),
            reach: Vec::new(),
            pad: f64::INFINITY,
            r_max: 0.0,
            reach_max: 0.0,
            grid: Grid::empty(),
            padded: Vec::new(),
            far_test: false,
            safety_level: 0.0,
        }
    }

    /// Builds the field for safety level `k` (the supervisor's detection level).
    ///
    /// # Errors
    /// [`Error::OverlappingObstacles`] naming both obstacles when two avoidance ellipses overlap;
    /// [`Error::InvalidParameter`] for `k <= 0`.
    pub fn new(obstacles: Vec<Obstacle>, safety_level: f64) -> Result<Self> {
        crate::error::positive("avoidance.safety_level", safety_level)?;
        Self::check_overlaps(&obstacles)?;
        let s = (1.0 + safety_level).sqrt();
        let reach: Vec<f64> = obstacles.iter().map(|o| o.ellipse().bounding_radius() * s * (1.0 + 1e-9)).collect();
        let centers: Vec<Vector2<f64>> = obstacles.iter().map(|o| o.ellipse().center()).collect();
        // Register each obstacle with half its reach of padding, so that short segments (a step,
        // a sample interval of a plan) can be queried at one end.
        let pad = reach.iter().copied().fold(f64::INFINITY, f64::min) * 0.5;
        let padded: Vec<f64> = reach.iter().map(|r| r + pad).collect();
        let grid = Grid::build(&centers, &padded);
        let r_max = obstacles.iter().map(|o| o.ellipse().bounding_radius()).fold(0.0, f64::max);
        let reach_max = reach.iter().copied().fold(0.0, f64::max);
        let padded = centers.iter().zip(&padded).map(|(c, r)| (*c, r * r)).collect();
        // (`far_from_cell`'s margin, pad/3, against rounding errors of a few ulps of
        // `reach + pad`; its squares of distances and radii neither underflow nor overflow.)
        let far_test = pad >= 1e-9 * reach_max && pad >= 1e-100 && reach_max <= 1e100;
        Ok(ObstacleField { obstacles, reach, pad, r_max, reach_max, grid, padded, far_test, safety_level })
    }

    /// The safety level `k` the field was built for ([`ObstacleField::new`]; 0 for
    /// [`ObstacleField::empty`], which serves any): its broad phase covers the safety regions
    /// `l < k`, so a simulation's supervisor must detect with the same `k`
    /// ([`crate::sim::Model::check_safety_level`]).
    pub fn safety_level(&self) -> f64 {
        self.safety_level
    }

    /// Rejects overlapping avoidance ellipses (pairs whose bounding discs meet are tested
    /// exactly with [`Ellipse::overlaps`]; candidates come from a sort along x).
    fn check_overlaps(obstacles: &[Obstacle]) -> Result<()> {
        let mut order: Vec<usize> = (0..obstacles.len()).collect();
        let key = |i: usize| obstacles[i].ellipse().center().x - obstacles[i].ellipse().bounding_radius();
        order.sort_by(|&i, &j| key(i).total_cmp(&key(j)));
        for (n, &i) in order.iter().enumerate() {
            let ei = obstacles[i].ellipse();
            let right = ei.center().x + ei.bounding_radius();
            for &j in &order[n + 1..] {
                let ej = obstacles[j].ellipse();
                if ej.center().x - ej.bounding_radius() > right {
                    break;
                }
                if ei.overlaps(ej) {
                    let (first, second) = if i < j { (i, j) } else { (j, i) };
                    return Err(Error::OverlappingObstacles { first, second });
                }
            }
        }
        Ok(())
    }

    /// Checks that classical RK4 steps of `dt` keep every obstacle's cycle solutions on its
    /// ellipse ([`LimitCycle::rk4_settles_inside`]): a cycle turning more than 0.38–0.73 rad per
    /// step (`dt` from 0.002 to 0.07) is drawn by RK4 deep into the ellipse
    /// ([`crate::limit_cycle::RK4_CYCLE_TOLERANCE`]), toward its centre, and the vehicles that
    /// go round it with it. (Both directions of an `auto` obstacle turn at the same `|ω|`.)
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `obstacles[j].omega` (the rate, given or derived from
    /// the obstacle's `speed`), with `ω dt` and the level the solutions settle at.
    pub fn check_rk4_cycles(&self, dt: f64) -> Result<()> {
        for (j, o) in self.obstacles.iter().enumerate() {
            if let Some(level) = o.cycle().rk4_settles_inside(dt) {
                let omega = o.cycle().omega();
                return Err(Error::invalid(
                    format!("obstacles[{j}].omega"),
                    omega,
                    format!(
                        "a rate that RK4 steps of dt = {dt} keep on the ellipse: ω·dt = {:.3} rad per step draws \
                         its cycle solutions inside, to level {level:.3e} (use a smaller dt or a slower obstacle)",
                        (omega * dt).abs()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The obstacles.
    #[inline]
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    /// Number of obstacles.
    #[inline]
    pub fn len(&self) -> usize {
        self.obstacles.len()
    }
    /// Whether there are no obstacles.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty()
    }
    /// Obstacle `j`.
    #[inline]
    pub fn get(&self, j: usize) -> &Obstacle {
        &self.obstacles[j]
    }

    /// Calls `f(j, obstacle)` for every obstacle whose safety region comes within `extra` of `p`
    /// (a superset; it never misses one). No allocation. Queries with `extra` up to the grid's
    /// padding ([`ObstacleField::pad`]) visit one cell; larger ones visit every obstacle.
    #[inline]
    pub fn for_each_near(&self, p: &Vector2<f64>, extra: f64, mut f: impl FnMut(usize, &Obstacle)) {
        if extra <= self.pad {
            for &j in self.grid.cell_items(p) {
                let j = j as usize;
                let r = self.reach[j] + extra;
                if (p - self.obstacles[j].ellipse().center()).norm_squared() <= r * r {
                    f(j, &self.obstacles[j]);
                }
            }
        } else {
            for (j, o) in self.obstacles.iter().enumerate() {
                let r = self.reach[j] + extra;
                if (p - o.ellipse().center()).norm_squared() <= r * r {
                    f(j, o);
                }
            }
        }
    }

    /// Whether [`ObstacleField::for_each_near`] would visit any obstacle for `p` and `extra`.
    #[inline]
    pub fn any_near(&self, p: &Vector2<f64>, extra: f64) -> bool {
        let mut any = false;
        self.for_each_near(p, extra, |_, _| any = true);
        any
    }

    /// Whether [`ObstacleField::for_each_near_step`] for the step `a → b` (with
    /// `len = |b − a|`) would visit no obstacle and return `false`, from one cell lookup: the
    /// step is short (`9·len² <= pad²`) and `a`'s cell holds no obstacle. `false` means only
    /// that the full query is needed.
    ///
    /// The length is compared squared (no square root on the idle followers' path), so at the
    /// last bit it may call a step short that [`ObstacleField::for_each_near_step`] does not;
    /// the answer holds regardless: an obstacle within `reach + len` of `a` or `b` comes within
    /// `reach + 2·len <= reach + (2/3)·pad` of `a`, well inside the `reach + pad` with which it
    /// is registered in every cell it touches, so `a`'s cell would hold it.
    #[inline]
    pub fn step_is_clear(&self, a: &Vector2<f64>, b: &Vector2<f64>) -> bool {
        self.short_step_cell(a, b).is_some_and(|c| c.is_empty())
    }

    /// [`ObstacleField::step_is_clear`] in two halves: `a`'s cell when the step is short
    /// (`9·|b − a|² <= pad²`), `None` when it is not; the step is clear when that cell is
    /// empty. The cell serves the step's [`ObstacleField::for_each_near_step_in`].
    #[inline]
    pub(crate) fn short_step_cell(&self, a: &Vector2<f64>, b: &Vector2<f64>) -> Option<NearCell> {
        (9.0 * (b - a).norm_squared() <= self.pad * self.pad).then(|| self.grid.cell(a))
    }

    /// [`ObstacleField::short_step_cell`] for the steps `(a[0][l], a[1][l]) → (b[0][l],
    /// b[1][l])` of a pack's lanes `l` in `lanes` (bit `l`): bit `l` of the result is set where
    /// that step is short, and `cells[l]` is then its start's cell (empty where it is not;
    /// the other lanes' cells are left as they are or looked up too). The same cells as the
    /// lane-by-lane query's, computed for every lane at once with AVX-512 or AVX2 where the
    /// processor has it (one pack's lookups there cost about as much as a few lanes' one at a
    /// time), else lane by lane.
    #[inline]
    pub(crate) fn short_step_cells<const N: usize>(
        &self,
        a: [&[f64; N]; 2],
        b: [&[f64; N]; 2],
        lanes: u32,
        cells: &mut [NearCell; N],
    ) -> u32 {
        if lanes.count_ones() <= 2 {
            // (A register's worth of work for two lanes costs more than their lookups: the
            // paper preset's pack of two took 4.8 M instructions of an 86 M run in it.)
            return self.short_step_cells_of(a, b, lanes, cells);
        }
        match crate::lanes::isa() {
            // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
            // feature `short_step_cells_avx512` is compiled for.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            crate::lanes::Isa::Avx512 => unsafe { short_step_cells_avx512(self, a, b, lanes, cells) },
            // SAFETY: as above, with AVX2.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            crate::lanes::Isa::Avx2 => unsafe { short_step_cells_avx2(self, a, b, lanes, cells) },
            _ => self.short_step_cells_of(a, b, lanes, cells),
        }
    }

    /// [`ObstacleField::short_step_cells`] lane by lane.
    #[inline]
    fn short_step_cells_of<const N: usize>(
        &self,
        a: [&[f64; N]; 2],
        b: [&[f64; N]; 2],
        lanes: u32,
        cells: &mut [NearCell; N],
    ) -> u32 {
        let (mut short, mut rest) = (0, lanes);
        while rest != 0 {
            let l = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let (p, q) = (Vector2::new(a[0][l], a[1][l]), Vector2::new(b[0][l], b[1][l]));
            if let Some(cell) = self.short_step_cell(&p, &q) {
                cells[l] = cell;
                short |= 1 << l;
            } else {
                cells[l] = NearCell::default();
            }
        }
        short
    }

    /// Whether the short step `a → b` whose start's cell is `cell` (from
    /// [`ObstacleField::short_step_cell`], which returns a cell only when `9·|b − a|² <= pad²`)
    /// is far from every obstacle registered there: `a` farther than `reach + pad` from each
    /// one's centre (squared, no square root). [`ObstacleField::for_each_near_step_in`] over
    /// that step then visits no obstacle and returns `false`. Its disc tests are those of
    /// `a` and `b` with `reach + len`, and `|b − c| >= |a − c| − len > reach + pad − len >=
    /// reach + 2·len`, with a margin of `pad/3` at the least. On `a`'s side the test needs no
    /// margin: the full query computes the same `|a − c|²` and compares it with
    /// `(reach + len)² <= (reach + pad)²` (rounding is monotone, `len <= pad`). On `b`'s side
    /// each computed square is within a few ulps of its true value, relatively (the difference
    /// of two `f64` is correctly rounded), which the margin covers while `pad` is not
    /// vanishingly small beside the largest reach (`far_test`: else this returns `false` and
    /// the full query decides).
    /// A NaN position is never far.
    #[inline]
    pub(crate) fn far_from_cell(&self, cell: NearCell, a: &Vector2<f64>) -> bool {
        self.far_test
            && self.grid.items_of(cell).iter().all(|&j| {
                let (c, r2) = self.padded[j as usize];
                (a - c).norm_squared() > r2
            })
    }

    /// Whether a step of length `len` takes its candidates from its start's cell (`3·len <=
    /// pad`: every obstacle near its end is then within `2·len < pad` of its start), the rule
    /// of [`ObstacleField::for_each_near_step`] (and, squared, of
    /// [`ObstacleField::step_is_clear`]).
    #[inline]
    fn cell_suffices(&self, len: f64) -> bool {
        3.0 * len <= self.pad
    }

    /// Both broad-phase queries of one step `a → b` of length `len = |b − a|`, from one cell:
    /// calls `f(j, obstacle)` for exactly the obstacles that `for_each_near(a, len, …)` visits
    /// and returns whether `for_each_near(b, len, …)` would visit any ([`any_near`]). Both are
    /// the same disc tests; the candidates come from `a`'s cell while `3·len <= pad` (every
    /// obstacle near `b` is then within `2·len < pad` of `a`), else from every obstacle.
    ///
    /// [`for_each_near`]: ObstacleField::for_each_near
    /// [`any_near`]: ObstacleField::any_near
    #[inline]
    pub fn for_each_near_step(
        &self,
        a: &Vector2<f64>,
        b: &Vector2<f64>,
        len: f64,
        f: impl FnMut(usize, &Obstacle),
    ) -> bool {
        self.for_each_near_step_in(NearCell::default(), a, b, len, f)
    }

    /// [`ObstacleField::for_each_near_step`] with `a`'s cell from
    /// [`ObstacleField::short_step_cell`] (or empty, [`NearCell`]): the same answer, without
    /// looking a non-empty cell up again.
    #[inline]
    pub(crate) fn for_each_near_step_in(
        &self,
        cell: NearCell,
        a: &Vector2<f64>,
        b: &Vector2<f64>,
        len: f64,
        mut f: impl FnMut(usize, &Obstacle),
    ) -> bool {
        let mut near_b = false;
        // One loop over the candidates, `i`-th of `a`'s cell or of every obstacle: one copy of
        // its body, inlined (two loops calling one closure, or an iterator chain, cost more).
        let use_cell = self.cell_suffices(len);
        let cell = if !use_cell {
            &[]
        } else if cell.is_empty() {
            self.grid.cell_items(a)
        } else {
            self.grid.items_of(cell)
        };
        let n = if use_cell { cell.len() } else { self.obstacles.len() };
        #[allow(clippy::needless_range_loop)]
        for i in 0..n {
            let j = if use_cell { cell[i] as usize } else { i };
            let o = &self.obstacles[j];
            let c = o.ellipse().center();
            let r = self.reach[j] + len;
            if (a - c).norm_squared() <= r * r {
                f(j, o);
            }
            near_b |= (b - c).norm_squared() <= r * r;
        }
        near_b
    }

    /// Whether [`ObstacleField::for_each_near_step_in`] over the step `a → b` of length `len`
    /// from `cell` visits no obstacle and returns `false`: that query itself, its answer
    /// discarded (the same disc tests, bit for bit).
    #[inline]
    pub(crate) fn step_misses_cell(&self, cell: NearCell, a: &Vector2<f64>, b: &Vector2<f64>, len: f64) -> bool {
        let mut visited = false;
        let near_b = self.for_each_near_step_in(cell, a, b, len, |_, _| visited = true);
        !visited && !near_b
    }

    /// The distance by which every obstacle's registration in the grid exceeds its safety
    /// region: queries with `extra <= pad` are answered from one cell.
    #[inline]
    pub fn pad(&self) -> f64 {
        self.pad
    }

    /// Radius around obstacle `j`'s centre that contains its safety region.
    #[inline]
    pub fn reach(&self, j: usize) -> f64 {
        self.reach[j]
    }

    /// The lowest level `min_j l_j(p)` (eq 14) of every obstacle at `p`, and the first obstacle
    /// (lowest index) that `p` lies inside or on (`l_j(p) <= 0`), with its level: the same
    /// values, bit for bit, as evaluating [`Ellipse::level`] for every obstacle in index order,
    /// in time that grows with the obstacles near `p`, not with all of them.
    ///
    /// The grid's cells are searched in rings around `p`'s cell. Every obstacle is registered
    /// in the cell of its centre, and an obstacle whose centre is `d` from `p` has
    /// `l_j(p) >= (d / r)² − 1` (`r` the largest semi-axis of any obstacle: `|u| >= d/r` in the
    /// unit frame of eq 14). After ring `n`, every centre not yet seen is at least `n` cells
    /// away; the search stops one ring later than that bound allows (slack for rounding in the
    /// cell indices) once it exceeds both the lowest level found and 0 (so that no obstacle
    /// with `l <= 0` is missed). Small fields, and points that are not finite or are
    /// astronomically far from the grid, are scanned in full. An empty field gives
    /// `(+∞, None)`.
    pub fn lowest_level(&self, p: &Vector2<f64>) -> LowestLevel {
        self.lowest_level_below(p, f64::INFINITY)
    }

    /// [`ObstacleField::lowest_level`] where it is below `cap`: the same first obstacle
    /// containing `p`, and a level whose `min(cap, ·)` is the lowest level's, bit for bit (the
    /// search stops once every obstacle not yet seen is at a level above `cap`, so a level of
    /// `cap` or more may be that of a nearer one than the lowest). The simulator's rows of
    /// minimum levels start at the safety level, which caps them.
    pub fn lowest_level_below(&self, p: &Vector2<f64>, cap: f64) -> LowestLevel {
        let mut out = LowestLevel { level: f64::INFINITY, first_inside: None };
        let g = &self.grid;
        let fx = ((p.x - g.origin.x) / g.cell).floor();
        let fy = ((p.y - g.origin.y) / g.cell).floor();
        if self.obstacles.len() <= 16 || !(fx.abs() < 1e15 && fy.abs() < 1e15) {
            for j in 0..self.obstacles.len() {
                self.fold_lowest(j, p, &mut out);
            }
            return out;
        }
        let (ix, iy, nx, ny) = (fx as i64, fy as i64, g.nx as i64, g.ny as i64);
        // Rings below `first` hold no cell of the grid; past `last` none either.
        let gap = |i: i64, n: i64| if i < 0 { -i } else { (i - (n - 1)).max(0) };
        let first = gap(ix, nx).max(gap(iy, ny));
        let last = ix.max(nx - 1 - ix).max(iy).max(ny - 1 - iy);
        let cell = |cx: i64, cy: i64, out: &mut LowestLevel| {
            if (0..nx).contains(&cx) && (0..ny).contains(&cy) {
                for &j in g.items_at((cy * nx + cx) as usize) {
                    self.fold_lowest(j as usize, p, out);
                }
            }
        };
        for n in first..=last {
            if n == 0 {
                cell(ix, iy, &mut out);
            } else {
                for cx in (ix - n).max(0)..=(ix + n).min(nx - 1) {
                    cell(cx, iy - n, &mut out);
                    cell(cx, iy + n, &mut out);
                }
                for cy in (iy - n + 1).max(0)..=(iy + n - 1).min(ny - 1) {
                    cell(ix - n, cy, &mut out);
                    cell(ix + n, cy, &mut out);
                }
            }
            let d = (n - 1).max(0) as f64 * g.cell;
            let bound = (d / self.r_max) * (d / self.r_max) - 1.0;
            if bound > out.level.min(cap).max(0.0) {
                break;
            }
        }
        out
    }

    /// Whether an obstacle other than `j` comes within `extra` of `p`: whether
    /// [`ObstacleField::for_each_near`]`(p, extra, …)` would visit one (the same disc test),
    /// from the grid even when `extra` exceeds the padding. Such an obstacle's centre lies in
    /// the box `p ± (r + extra)` (`r` the largest reach; the box is widened by 10⁻⁹ relative for
    /// rounding), and each obstacle is looked at once, in the cell of its centre; a box of as
    /// many cells as there are obstacles is scanned in full instead.
    pub fn any_other_near(&self, p: &Vector2<f64>, extra: f64, j: usize) -> bool {
        let near = |k: usize| {
            let r = self.reach[k] + extra;
            k != j && (p - self.obstacles[k].ellipse().center()).norm_squared() <= r * r
        };
        if extra <= self.pad {
            return self.grid.cell_items(p).iter().any(|&k| near(k as usize));
        }
        let g = &self.grid;
        let span = (self.reach_max + extra) * (1.0 + 1e-9);
        if !(span.is_finite() && p.x.is_finite() && p.y.is_finite()) {
            return (0..self.obstacles.len()).any(near);
        }
        let ix = |v: f64| axis_cell(v, g.origin.x, g.cell, g.nx);
        let iy = |v: f64| axis_cell(v, g.origin.y, g.cell, g.ny);
        let (x0, x1, y0, y1) = (ix(p.x - span), ix(p.x + span), iy(p.y - span), iy(p.y + span));
        if (x1 - x0 + 1).saturating_mul(y1 - y0 + 1) >= self.obstacles.len() {
            return (0..self.obstacles.len()).any(near);
        }
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let k = cy * g.nx + cx;
                for &o in g.items_at(k) {
                    let c = self.obstacles[o as usize].ellipse().center();
                    let home = iy(c.y) * g.nx + ix(c.x);
                    if home == k && near(o as usize) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Folds obstacle `j`'s level at `p` into `out` ([`ObstacleField::lowest_level`]).
    #[inline]
    fn fold_lowest(&self, j: usize, p: &Vector2<f64>, out: &mut LowestLevel) {
        let l = self.obstacles[j].ellipse().level(p);
        if l < out.level {
            out.level = l;
        }
        if l <= 0.0 && out.first_inside.is_none_or(|(k, _)| j < k) {
            out.first_inside = Some((j, l));
        }
    }
}

/// What [`ObstacleField::lowest_level`] finds at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowestLevel {
    /// `min_j l_j(p)` over every obstacle (`+∞` when there are none).
    pub level: f64,
    /// The lowest-indexed obstacle with `l_j(p) <= 0` and its level, if any.
    pub first_inside: Option<(usize, f64)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lcg::uniform;

    /// The grid stays within its memory bounds (at most 64 cells and 16 registrations per
    /// obstacle) for layouts that would break a grid sized by the reach alone: a huge span
    /// with tiny obstacles, discs far larger than their spacing, mixed sizes, one obstacle.
    /// Every obstacle is still registered in the cell of its centre.
    #[test]
    fn grid_memory_is_bounded_per_obstacle() {
        let line = |n: usize, spacing: f64, reach: f64| {
            let c: Vec<Vector2<f64>> = (0..n).map(|i| Vector2::new(i as f64 * spacing, 0.0)).collect();
            (c, vec![reach; n])
        };
        let mut layouts = vec![
            line(1, 1.0, 0.5),
            line(2, 1e12, 1.0),
            line(1000, 1.0, 1000.0),
            line(1000, 1e6, 1e-3),
            line(50, 0.5, 3.0),
        ];
        let mixed: Vec<Vector2<f64>> =
            (0..400).map(|i| Vector2::new((i % 20) as f64 * 7.0, (i / 20) as f64 * 5.0 + (i as f64).sin())).collect();
        let reach: Vec<f64> = (0..400).map(|i| if i % 37 == 0 { 60.0 } else { 0.4 + 0.1 * (i % 5) as f64 }).collect();
        layouts.push((mixed, reach));
        for (n, (centers, reach)) in layouts.iter().enumerate() {
            let g = Grid::build(centers, reach);
            let m = centers.len();
            assert!(g.nx * g.ny <= CELLS_PER_OBSTACLE * m, "layout {n}: {} x {} cells for {m} obstacles", g.nx, g.ny);
            assert!(g.items.len() <= REGISTRATIONS_PER_OBSTACLE * m, "layout {n}: {} registrations", g.items.len());
            for (j, c) in centers.iter().enumerate() {
                assert!(g.cell_items(c).contains(&(j as u32)), "layout {n}: obstacle {j} not in its centre's cell");
            }
            grid_cells_divide_by_multiplying(&g, &format!("layout {n}"));
        }
        for (n, size) in [1e-300, 1e-9, 0.37, 3.0, 1e5, 1e150, 1e300].into_iter().enumerate() {
            let (centers, reach) = line(30, size, size / 3.0);
            grid_cells_divide_by_multiplying(&Grid::build(&centers, &reach), &format!("size {size:e} ({n})"));
        }
    }

    /// The grid's cell is a power of two, and so `(v − origin)·inv_cell`, which the lookups
    /// compute, is `(v − origin)/cell` bit for bit: at random offsets from tiny to huge (and
    /// subnormal quotients), and on and either side of cell boundaries.
    fn grid_cells_divide_by_multiplying(g: &Grid, what: &str) {
        let mantissa = g.cell.to_bits() & ((1 << 52) - 1);
        assert!(g.cell.is_normal() && mantissa == 0, "{what}: cell {:e} is not a power of two", g.cell);
        assert_eq!(g.inv_cell, 1.0 / g.cell, "{what}");
        let mut next = uniform(0x9e37);
        for k in 0..2000 {
            let d = match k % 4 {
                0 => (next() - 0.5) * g.cell * 1e3,
                1 => (next() - 0.5) * g.cell * 1e-300,
                2 => ((k / 4) as f64 - 200.0) * g.cell,
                _ => f64::from_bits((((k / 4) as f64 - 200.0) * g.cell).to_bits().wrapping_add(1)),
            };
            assert_eq!((d * g.inv_cell).to_bits(), (d / g.cell).to_bits(), "{what}: offset {d:e}");
        }
    }

    /// A short step whose start [`ObstacleField::far_from_cell`] calls far from its cell's
    /// obstacles is one for which the full step query visits none and finds none near its
    /// end; and the test is not vacuous: it calls many steps in non-empty cells far.
    #[test]
    fn far_from_cell_implies_an_empty_step_query() {
        let mut obstacles = Vec::new();
        for i in 0..8 {
            for k in 0..5 {
                let c = Vector2::new(5.0 * i as f64, 6.0 * k as f64 + 0.4 * i as f64);
                let a = if (i + k) % 3 == 0 { 2.2 } else { 0.5 + 0.1 * k as f64 };
                obstacles.push(Obstacle::new(Ellipse::new(c, a, 0.4, 0.7 * i as f64).unwrap(), 0.5).unwrap());
            }
        }
        let field = ObstacleField::new(obstacles, 1.0).unwrap();
        assert!(field.far_test);
        let mut next = uniform(11);
        let (mut far, mut looked_up) = (0, 0);
        for n in 0..50_000 {
            let a = Vector2::new(-5.0 + 50.0 * next(), -5.0 + 40.0 * next());
            // Steps up to the longest short one (`3·len = pad`), half of them at its limit.
            let dir = Vector2::new(next() - 0.5, next() - 0.5).normalize();
            let len = field.pad() / 3.0 * if n % 2 == 0 { 1.0 } else { next() };
            let b = a + len * dir;
            let Some(cell) = field.short_step_cell(&a, &b) else { continue };
            if cell.is_empty() {
                continue;
            }
            looked_up += 1;
            if field.far_from_cell(cell, &a) {
                far += 1;
                let len = (b - a).norm();
                let mut visited = 0;
                let near_b = field.for_each_near_step(&a, &b, len, |_, _| visited += 1);
                assert!(visited == 0 && !near_b, "step {n}: {a:?} -> {b:?} visits {visited}, near_b {near_b}");
            }
        }
        assert!(far > looked_up / 4, "only {far} of {looked_up} steps in non-empty cells called far");
    }

    /// Every path of [`ObstacleField::short_step_cells`] this processor runs (lane by lane,
    /// AVX2, AVX-512), whatever `TVSET_SIMD` says: its name, cells and bits.
    #[allow(clippy::type_complexity)]
    fn paths(
        field: &ObstacleField,
        a: [&[f64; 24]; 2],
        b: [&[f64; 24]; 2],
        lanes: u32,
    ) -> Vec<(&'static str, [NearCell; 24], u32)> {
        let mut out = Vec::new();
        let mut cells = [NearCell::default(); 24];
        let short = field.short_step_cells_of(a, b, lanes, &mut cells);
        out.push(("lane by lane", cells, short));
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut cells = [NearCell::default(); 24];
                // SAFETY: AVX2 is detected.
                #[allow(unsafe_code)]
                let short = unsafe { short_step_cells_avx2(field, a, b, lanes, &mut cells) };
                out.push(("AVX2", cells, short));
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                let mut cells = [NearCell::default(); 24];
                // SAFETY: AVX-512F is detected.
                #[allow(unsafe_code)]
                let short = unsafe { short_step_cells_avx512(field, a, b, lanes, &mut cells) };
                out.push(("AVX-512", cells, short));
            }
        }
        out
    }

    /// A pack's cell lookups ([`ObstacleField::short_step_cells`], vectorized on AVX-512) are
    /// the lane-by-lane ones ([`ObstacleField::short_step_cell`]) for every lane asked for: inside and
    /// outside the grid, on cell boundaries, steps either side of the short limit, NaN and
    /// infinite positions; on every instruction set this machine has ([`paths`]).
    #[test]
    fn pack_cell_lookups_are_the_lane_by_lane_ones() {
        let mut obstacles = Vec::new();
        for i in 0..7 {
            for k in 0..4 {
                let c = Vector2::new(4.5 * i as f64, 5.0 * k as f64 + 0.3 * i as f64);
                obstacles.push(Obstacle::new(Ellipse::new(c, 0.8, 0.5, 0.4 * k as f64).unwrap(), 0.5).unwrap());
            }
        }
        let field = ObstacleField::new(obstacles, 1.0).unwrap();
        let g = &field.grid;
        let mut next = uniform(5);
        let (mut kept, mut non_empty) = (0, 0);
        for n in 0..4000 {
            let (mut a, mut b) = ([[0.0; 24]; 2], [[0.0; 24]; 2]);
            for l in 0..24 {
                let r = next();
                let p = match l % 6 {
                    // On a cell boundary (and one cell beyond the grid's edge).
                    0 => Vector2::new(
                        g.origin.x + g.cell * (next() * (g.nx + 2) as f64).floor() - g.cell,
                        g.origin.y + g.cell * (next() * (g.ny + 2) as f64).floor(),
                    ),
                    1 if r < 0.1 => Vector2::new(f64::NAN, 1.0),
                    1 if r < 0.2 => Vector2::new(f64::INFINITY, -f64::INFINITY),
                    _ => Vector2::new(-8.0 + 45.0 * next(), -8.0 + 32.0 * next()),
                };
                let len = field.pad() / 3.0 * (0.9 + 0.2 * next());
                let q = p + len * Vector2::new(next() - 0.5, next() - 0.5).normalize();
                (a[0][l], a[1][l], b[0][l], b[1][l]) = (p.x, p.y, q.x, q.y);
            }
            // Every lane, or some of them.
            let lanes = if n % 2 == 0 { u32::MAX >> 8 } else { (next() * (1u64 << 24) as f64) as u32 };
            for (path, cells, short) in paths(&field, [&a[0], &a[1]], [&b[0], &b[1]], lanes) {
                assert_eq!(short & !lanes, 0, "{path}, pack {n}: bits outside the lanes asked for");
                for l in (0..24).filter(|l| lanes >> l & 1 != 0) {
                    let (p, q) = (Vector2::new(a[0][l], a[1][l]), Vector2::new(b[0][l], b[1][l]));
                    let one = field.short_step_cell(&p, &q);
                    assert_eq!(short >> l & 1 != 0, one.is_some(), "{path}, pack {n}, lane {l}: {p:?} -> {q:?}");
                    let want = one.unwrap_or_default();
                    let got = cells[l];
                    assert_eq!((got.start, got.end), (want.start, want.end), "{path}, pack {n}, lane {l}: {p:?}");
                    kept += usize::from(one.is_some());
                    non_empty += usize::from(!want.is_empty());
                }
            }
        }
        assert!(kept > 15_000 && non_empty > 3_000, "{kept} short steps, {non_empty} in non-empty cells");
    }

    #[test]
    fn step_query_matches_the_two_point_queries() {
        let mut obstacles = Vec::new();
        for i in 0..6 {
            for k in 0..6 {
                let c = Vector2::new(6.0 * i as f64, 7.0 * k as f64 + 0.5 * i as f64);
                obstacles.push(
                    Obstacle::new(Ellipse::new(c, 1.0 + 0.1 * k as f64, 0.6, 0.3 * i as f64).unwrap(), 0.5).unwrap(),
                );
            }
        }
        let field = ObstacleField::new(obstacles, 1.0).unwrap();
        let mut next = uniform(7);
        for n in 0..20_000 {
            let a = Vector2::new(-5.0 + 45.0 * next(), -5.0 + 50.0 * next());
            // Steps from tiny to longer than the grid's padding.
            let step = 10f64.powf(-3.0 + 4.0 * next());
            let b = a + step * Vector2::new(next() - 0.5, next() - 0.5);
            let len = (b - a).norm();
            let (mut one, mut two) = (Vec::new(), Vec::new());
            let near_b = field.for_each_near_step(&a, &b, len, |j, _| one.push(j));
            field.for_each_near(&a, len, |j, _| two.push(j));
            one.sort_unstable();
            two.sort_unstable();
            assert_eq!(one, two, "step {n}");
            assert_eq!(near_b, field.any_near(&b, len), "step {n}");
        }
    }
}
