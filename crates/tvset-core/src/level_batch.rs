//! The minimum levels along many steps at once: [`hermite_min_level`] for [`BATCH`] pairs of a
//! step and an ellipse in one loop over arrays, which the compiler vectorizes, instead of one
//! scalar evaluation each (two divisions, a square root and a division on one dependency chain).
//!
//! Each pair's level is computed with the operations [`hermite_min_level`] performs, in its
//! order (nalgebra's `A·v` of a 2×2 matrix is `a₀₀v₀ + a₀₁v₁` row by row, a dot product of two
//! 2-vectors `a₀b₀ + a₁b₁`, a squared norm `x² + y²`), and its branches become selects of values
//! computed on every path: the same bits, on every instruction set. The chord test that a step
//! whose displacement its end velocities do not explain also takes (SPEC §8) is left to the
//! scalar [`Ellipse::segment_min_level`] for those pairs alone.

use crate::ellipse::{level_of, Ellipse};
use crate::kinematics::Kinematics;
use crate::lanes::Isa;
use crate::obstacle::ObstacleField;
use crate::plan_ahead::{step_ends, PlanAhead};
#[cfg(doc)]
use crate::supervisor::hermite_min_level;
use crate::supervisor::SupervisorParams;
use nalgebra::Vector2;

/// The pairs one [`LevelBatch`] holds.
pub(crate) const BATCH: usize = 24;

/// Up to [`BATCH`] pairs of a step `a → b` and an obstacle's ellipse, each with the slot of the
/// minimum-level array its level is folded into when the batch is flushed
/// ([`LevelBatch::flush`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LevelBatch {
    n: usize,
    /// The ellipse, element by element: centre `x, y`, `cos φ`, `sin φ`, `a`, `b` and `2Q`
    /// row by row (the gradient's matrix, [`Ellipse::gradient`]).
    e: [[f64; BATCH]; 10],
    /// The step: `a`'s position and velocity, then `b`'s.
    s: [[f64; BATCH]; 8],
    /// The obstacle (for the chord test) and the slot of each pair.
    obstacle: [u32; BATCH],
    slot: [usize; BATCH],
    /// The follower whose plan a level below the safety level requests
    /// ([`PlanAhead::request`]), or `u32::MAX`.
    ahead: [u32; BATCH],
}

impl Default for LevelBatch {
    fn default() -> Self {
        LevelBatch {
            n: 0,
            e: [[0.0; BATCH]; 10],
            s: [[0.0; BATCH]; 8],
            obstacle: [0; BATCH],
            slot: [0; BATCH],
            ahead: [u32::MAX; BATCH],
        }
    }
}

impl LevelBatch {
    /// Adds the pair of the step `a → b` and obstacle `j` (ellipse `e`), whose level goes into
    /// `slot`, and below the safety level requests follower `ahead`'s plan onto `j` from `b`
    /// (when given); returns whether the batch is now full (then it must be flushed before the
    /// next push).
    #[inline]
    pub(crate) fn push(
        &mut self,
        j: usize,
        e: &Ellipse,
        a: &Kinematics,
        b: &Kinematics,
        slot: usize,
        ahead: Option<usize>,
    ) -> bool {
        let g = self.n;
        let ([cx, cy, cos, sin, ea, eb], q) = (e.unit_frame(), e.shape_matrix());
        let parts = [cx, cy, cos, sin, ea, eb, 2.0 * q[(0, 0)], 2.0 * q[(0, 1)], 2.0 * q[(1, 0)], 2.0 * q[(1, 1)]];
        for (row, v) in self.e.iter_mut().zip(parts) {
            row[g] = v;
        }
        let step = [a.pos.x, a.pos.y, a.vel.x, a.vel.y, b.pos.x, b.pos.y, b.vel.x, b.vel.y];
        for (row, v) in self.s.iter_mut().zip(step) {
            row[g] = v;
        }
        self.obstacle[g] = j as u32;
        self.slot[g] = slot;
        self.ahead[g] = ahead.and_then(|i| u32::try_from(i).ok()).unwrap_or(u32::MAX);
        self.n = g + 1;
        self.n == BATCH
    }

    /// Computes every held pair's level and folds it into `levels[slot]` (kept where lower, as
    /// the simulator's rows of minimum levels are), in the order the pairs came; a pair whose
    /// level is below the safety level and whose obstacle turns as given (not
    /// [`Rotation::Auto`](crate::obstacle::Rotation)) requests its follower's plan into
    /// `plans`, when given (the detection at the next step judges the obstacle by this level
    /// and plans onto it first, [`crate::plan_ahead`]). Empties the batch.
    #[inline]
    pub(crate) fn flush(
        &mut self,
        params: &SupervisorParams,
        field: &ObstacleField,
        levels: &mut [f64],
        plans: Option<&mut PlanAhead>,
    ) {
        if self.n != 0 {
            self.flush_held(params, field, levels, plans);
        }
    }

    /// [`LevelBatch::flush`] of a batch holding some pair.
    #[inline(never)]
    fn flush_held(
        &mut self,
        params: &SupervisorParams,
        field: &ObstacleField,
        levels: &mut [f64],
        mut plans: Option<&mut PlanAhead>,
    ) {
        let k = params.cfg.safety_level;
        let mut out = [0.0; BATCH];
        self.hermite_levels(params.dt, field, &mut out);
        for (g, &l) in out.iter().enumerate().take(self.n) {
            fold_min(&mut levels[self.slot[g]], l);
            if let Some(p) = plans.as_deref_mut().filter(|_| self.ahead[g] != u32::MAX) {
                let (i, j) = (self.ahead[g], self.obstacle[g] as usize);
                let ends = step_ends(
                    [self.s[0][g], self.s[1][g], self.s[2][g], self.s[3][g]],
                    [self.s[4][g], self.s[5][g], self.s[6][g], self.s[7][g]],
                );
                p.keep_level(i, j, ends, l);
                if l < k && !field.get(j).is_auto() {
                    p.request(field, i as usize, j, Vector2::new(self.s[4][g], self.s[5][g]));
                }
            }
        }
        self.n = 0;
    }

    /// Every held pair's level along its step into `out` ([`hermite_min_level`]'s value, the
    /// chord test included), in the order they came; the batch is left as it is.
    #[inline]
    pub(crate) fn hermite_levels(&self, dt: f64, field: &ObstacleField, out: &mut [f64; BATCH]) {
        let chord = self.levels(crate::lanes::isa(), dt, out);
        let mut rest = chord;
        while rest != 0 {
            let g = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let e = field.get(self.obstacle[g] as usize).ellipse();
            let (pa, pb) = ([self.s[0][g], self.s[1][g]], [self.s[4][g], self.s[5][g]]);
            out[g] = out[g].min(e.segment_min_level(&pa.into(), &pb.into()));
        }
    }

    /// The held pairs.
    #[inline]
    pub(crate) fn held(&self) -> usize {
        self.n
    }

    /// Pair `g`'s slot.
    #[inline]
    pub(crate) fn slot(&self, g: usize) -> usize {
        self.slot[g]
    }

    /// Empties the batch (its pairs dropped).
    #[inline]
    pub(crate) fn clear(&mut self) {
        self.n = 0;
    }

    /// Every pair's cubic minimum into `out` (the held ones meaningful), on the instruction
    /// set `isa` (one that [`Isa::available`] says this processor runs); returns the held
    /// pairs whose chord must be judged too, one bit each.
    #[inline]
    fn levels(&self, isa: Isa, dt: f64, out: &mut [f64; BATCH]) -> u32 {
        assert!(isa.available(), "{isa:?} is not available");
        let chord = match isa {
            // SAFETY: `Avx512` is available (asserted above, and `crate::lanes::isa()` returns
            // it only then): the processor has AVX-512F, the one feature `levels_avx512` is
            // compiled for.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            Isa::Avx512 => unsafe { levels_avx512(self, dt, out) },
            // SAFETY: as above, with AVX2.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            Isa::Avx2 => unsafe { levels_avx2(self, dt, out) },
            _ => levels_of(self, dt, out),
        };
        chord & ((1u64 << self.n) - 1) as u32
    }
}

/// Folds the level `l` into `slot`, kept where lower (a NaN is never kept, and of two equal
/// levels the first stays): the rule of every minimum level the simulator keeps.
#[inline(always)]
pub(crate) fn fold_min(slot: &mut f64, l: f64) {
    if l < *slot {
        *slot = l;
    }
}

/// [`LevelBatch::levels`]' loop.
#[inline(always)]
fn levels_of(batch: &LevelBatch, dt: f64, out: &mut [f64; BATCH]) -> u32 {
    let mut chord = [false; BATCH];
    for g in 0..BATCH {
        let e: [f64; 10] = std::array::from_fn(|k| batch.e[k][g]);
        let s: [f64; 8] = std::array::from_fn(|k| batch.s[k][g]);
        let (l0, d0) = level_and_slope(&e, s[0], s[1], s[2], s[3], dt);
        let (l1, d1) = level_and_slope(&e, s[4], s[5], s[6], s[7], dt);
        out[g] = cubic_min_on_unit(l0, d0, l1, d1);
        // `dp − (dt/2)(v_a + v_b)` against `dp`, as squared norms.
        let (dpx, dpy) = (s[4] - s[0], s[5] - s[1]);
        let h = 0.5 * dt;
        let (rx, ry) = (dpx - h * (s[2] + s[6]), dpy - h * (s[3] + s[7]));
        chord[g] = rx * rx + ry * ry > 0.25 * (dpx * dpx + dpy * dpy);
    }
    chord.iter().enumerate().fold(0, |bits, (g, &c)| bits | u32::from(c) << g)
}

/// The level `l` of eq 14 at `(x, y)` ([`Ellipse::level`]: through the unit-circle frame) and
/// its rate over a step, `∇l·v dt` ([`Ellipse::gradient`]), for the ellipse `e` of a
/// [`LevelBatch`].
#[inline(always)]
fn level_and_slope(e: &[f64; 10], x: f64, y: f64, vx: f64, vy: f64, dt: f64) -> (f64, f64) {
    let [cx, cy, cos, sin, a, b, q00, q01, q10, q11] = *e;
    let l = level_of(&[cx, cy, cos, sin, a, b], x, y);
    let (dx, dy) = (x - cx, y - cy);
    let (gx, gy) = (q00 * dx + q01 * dy, q10 * dx + q11 * dy);
    (l, (gx * vx + gy * vy) * dt)
}

/// [`crate::supervisor::cubic_min_on_unit`] without a branch: every path's value, then the one
/// the scalar function's branches would return.
#[inline(always)]
fn cubic_min_on_unit(y0: f64, d0: f64, y1: f64, d1: f64) -> f64 {
    let m = y0.min(y1);
    let early = d0 >= 0.0 && d1 <= 0.0;
    let b = 3.0 * (y1 - y0) - 2.0 * d0 - d1;
    let c = 2.0 * (y0 - y1) + d0 + d1;
    let eval = |s: f64| y0 + s * (d0 + s * (b + s * c));
    let (qa, qb, qc) = (3.0 * c, 2.0 * b, d0);
    let inside = |s: f64| s > 0.0 && s < 1.0;
    // `c` vanishing: the one root of the linear `c'`.
    let s_lin = -qc / qb;
    let linear = if qb != 0.0 && inside(s_lin) { m.min(eval(s_lin)) } else { m };
    // Otherwise both roots of the quadratic.
    let disc = qb * qb - 4.0 * qa * qc;
    let q = -0.5 * (qb + qb.signum() * disc.sqrt());
    let s1 = if q != 0.0 { qc / q } else { f64::NAN };
    let s2 = q / qa;
    let m1 = if inside(s1) { m.min(eval(s1)) } else { m };
    let m2 = if inside(s2) { m1.min(eval(s2)) } else { m1 };
    let quadratic = if disc < 0.0 { m } else { m2 };
    if early {
        m
    } else if qa.abs() < 1e-300 {
        linear
    } else {
        quadratic
    }
}

/// [`levels_of`] compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn levels_avx512(batch: &LevelBatch, dt: f64, out: &mut [f64; BATCH]) -> u32 {
    levels_of(batch, dt, out)
}

/// [`levels_of`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn levels_avx2(batch: &LevelBatch, dt: f64, out: &mut [f64; BATCH]) -> u32 {
    levels_of(batch, dt, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::Obstacle;
    use crate::supervisor::hermite_min_level;
    use nalgebra::Vector2;

    /// Every held pair's level, on every instruction set this processor has, is
    /// [`hermite_min_level`]'s to the bit (`to_bits`, so `−0` and `+0` differ), folded into its
    /// slot: random steps near random ellipses, among them the cases of each branch — motions
    /// leaving the ellipse (`d0 ≥ 0 ≥ d1`), steps whose displacement their velocities do not
    /// explain (the chord test), zero velocities, non-finite values — in full and partial
    /// batches. Fails when a select takes the wrong path or an operation is reordered.
    #[test]
    fn batch_levels_are_hermite_min_level_bit_for_bit() {
        let mut uniform = crate::lcg::uniform_in(0x2545_f491_4f6c_dd1d_u64);
        let ellipses: Vec<Ellipse> = (0..8)
            .map(|i| {
                let c = Vector2::new(5.0 * i as f64, uniform(-1.0, 1.0));
                Ellipse::new(c, uniform(0.3, 2.0), uniform(0.2, 1.5), uniform(-3.2, 3.2)).unwrap()
            })
            .collect();
        let field =
            ObstacleField::new(ellipses.iter().map(|&e| Obstacle::new(e, 0.5).unwrap()).collect(), 1.0).unwrap();
        let isas: Vec<Isa> = [Isa::Baseline, Isa::Avx2, Isa::Avx512].into_iter().filter(|i| i.available()).collect();
        let (mut chords, mut leaving, mut total) = (0, 0, 0);
        for round in 0..3000 {
            let dt = [0.01, 0.05, 0.2][round % 3];
            // The full batch, and every tenth round a partial one.
            let n = if round % 10 == 0 { 1 + round / 10 % BATCH } else { BATCH };
            let mut batch = LevelBatch::default();
            let mut want = [f64::INFINITY; BATCH];
            for (g, want) in want.iter_mut().enumerate().take(n) {
                let j = (uniform(0.0, 8.0) as usize).min(7);
                let e = &ellipses[j];
                let w = uniform(-3.2, 3.2);
                let r = (1.0 + uniform(-0.3, 1.5)).sqrt();
                let pa = e.from_unit(&Vector2::new(r * w.cos(), r * w.sin()));
                let va = Vector2::new(uniform(-5.0, 5.0), uniform(-5.0, 5.0));
                let mut a = Kinematics::new(pa, va, Vector2::zeros());
                let mut b = Kinematics::new(pa + va * dt, va, Vector2::zeros());
                let kind = uniform(0.0, 1.0);
                if kind < 0.15 {
                    // A jump: the displacement is not the velocities'.
                    b.pos += Vector2::new(uniform(-2.0, 2.0), uniform(-2.0, 2.0));
                } else if kind < 0.3 {
                    b.vel += Vector2::new(uniform(-20.0, 20.0), uniform(-20.0, 20.0));
                } else if kind < 0.35 {
                    (a.vel, b.vel, b.pos) = (Vector2::zeros(), Vector2::zeros(), pa);
                } else if kind < 0.38 {
                    a.pos.x = [f64::NAN, f64::INFINITY, -0.0][(uniform(0.0, 3.0) as usize).min(2)];
                } else if kind < 0.45 {
                    // Leaving: along the ellipse's normal at both ends.
                    a.vel = e.gradient(&a.pos);
                    b.pos = a.pos + a.vel * dt;
                    b.vel = e.gradient(&b.pos);
                }
                let d0 = e.gradient(&a.pos).dot(&a.vel) * dt;
                let d1 = e.gradient(&b.pos).dot(&b.vel) * dt;
                leaving += usize::from(d0 >= 0.0 && d1 <= 0.0);
                *want = want.min(hermite_min_level(e, &a, &b, dt));
                // (Into its own slot; the fold keeps the lower, from +inf.)
                assert_eq!(batch.push(j, e, &a, &b, g, None), g + 1 == BATCH);
            }
            for &isa in &isas {
                let mut out = [0.0; BATCH];
                chords += batch.levels(isa, dt, &mut out).count_ones();
                for (g, &cubic) in out.iter().enumerate().take(n) {
                    let mut l = cubic;
                    let e = field.get(batch.obstacle[g] as usize).ellipse();
                    let residual = {
                        let s = |k: usize| batch.s[k][g];
                        let (dpx, dpy) = (s(4) - s(0), s(5) - s(1));
                        let (rx, ry) = (dpx - 0.5 * dt * (s(2) + s(6)), dpy - 0.5 * dt * (s(3) + s(7)));
                        rx * rx + ry * ry > 0.25 * (dpx * dpx + dpy * dpy)
                    };
                    if residual {
                        l = l.min(e.segment_min_level(
                            &Vector2::new(batch.s[0][g], batch.s[1][g]),
                            &Vector2::new(batch.s[4][g], batch.s[5][g]),
                        ));
                    }
                    let w = hermite_min_level(e, &kin(&batch, g, 0), &kin(&batch, g, 4), dt);
                    assert_eq!(l.to_bits(), w.to_bits(), "{isa:?}, round {round}, pair {g}: {l} against {w}");
                }
            }
            let mut levels = [f64::INFINITY; BATCH];
            let mut b = batch;
            b.flush(&SupervisorParams::new(Default::default(), dt).unwrap(), &field, &mut levels, None);
            assert_eq!(b.held(), 0);
            for g in 0..BATCH {
                assert_eq!(levels[g].to_bits(), want[g].to_bits(), "flushed, round {round}, slot {g}");
            }
            total += n;
        }
        assert!(chords > 5000 && leaving > 3000 && total > 60_000, "{chords} {leaving} {total}");
    }

    /// Pair `g`'s kinematics from `batch.s[k..k + 4]` (no acceleration: the level does not
    /// read it).
    fn kin(batch: &LevelBatch, g: usize, k: usize) -> Kinematics {
        let s = |i: usize| batch.s[k + i][g];
        Kinematics::new(Vector2::new(s(0), s(1)), Vector2::new(s(2), s(3)), Vector2::zeros())
    }
}
