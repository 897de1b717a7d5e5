//! The cycle solutions of transitions in, integrated ahead for many followers at a time.
//!
//! A follower that detects an obstacle plans its transition in ([`Supervisor::supervise`]):
//! first of all it integrates the obstacle's cycle ODE (eq 34) by RK4 from its position for
//! `T_in/dt` steps, one dependency chain of four field evaluations (each through two
//! divisions) per step, most of a plan's cost. Where many followers meet obstacles at once,
//! those chains run one after the other.
//!
//! The detection at a step's start judges each nearby obstacle by the minimum level along the
//! step just taken, the value the simulator's metrics computed at that step's end
//! ([`crate::level_batch`]). So the end of a step already knows which followers will detect
//! which obstacle at the next: there each such follower's first plan is requested
//! ([`PlanAhead::request`]), [`W`] requests are integrated together in one loop over
//! lanes that the compiler vectorizes ([`PlanAhead::integrate`]: lane by lane, the
//! implementation of [`rk4_cycle_step`] itself, `crate::limit_cycle::rk4_step_of`, so the same
//! bits on every instruction set), and the states at every length the plan tries are kept,
//! keyed by follower, obstacle and start ([`PlanAhead::of`]). The switching rules then take them instead of integrating
//! ([`PlannedEnds`]); a request that no plan uses costs one lane of one loop, a plan that
//! finds nothing kept integrates as before.

use nalgebra::Vector2;

use crate::kinematics::Kinematics;
use crate::lanes::Isa;
use crate::limit_cycle::rk4_step_of;
use crate::obstacle::ObstacleField;
#[cfg(doc)]
use crate::supervisor::{hermite_min_level, rk4_cycle_step, Supervisor};
use crate::supervisor::{plan_lengths, PlannedEnds};

/// The requests integrated together.
pub(crate) const W: usize = 24;
/// The lengths kept per plan: a `T_in` of up to 2⁸ steps or so (`T_in/dt`, then halving down
/// to 2: 7 for the default 100 steps). Plans with more are not integrated ahead.
const LENGTHS: usize = 8;
/// The plans kept from one step for the next: the requests of a step beyond it are not
/// integrated ahead (their plans integrate as before).
const KEPT: usize = 144;
/// The levels kept from one step for the next ([`PlanAhead::keep_level`]): beyond them the
/// detection computes its own.
const LEVELS: usize = 2048;
/// How far past the last level read the next is looked for ([`PlanAhead::step_level`]): the
/// levels come in the order their followers were stepped, the detection asks in the order of
/// the followers, so the one asked for is usually the next; past this many it is computed.
const LEVEL_WINDOW: usize = 8;

/// The minimum level along one follower's step and one obstacle ([`PlanAhead::keep_level`]).
#[derive(Debug, Clone, Copy)]
struct StepLevel {
    follower: u32,
    obstacle: u32,
    /// The step's start and end positions and velocities, bit for bit: everything the level
    /// is a function of besides the obstacle and `dt` ([`StepEnds`]).
    ends: StepEnds,
    level: f64,
}

/// A step's start `a` and end `b`, positions and velocities by bits: `a.pos`, `a.vel`, `b.pos`,
/// `b.vel`.
pub(crate) type StepEnds = [u64; 8];

/// The [`StepEnds`] of `a → b`.
#[inline]
pub(crate) fn step_ends(a: [f64; 4], b: [f64; 4]) -> StepEnds {
    let mut e = [0; 8];
    for (e, v) in e.iter_mut().zip(a.into_iter().chain(b)) {
        *e = v.to_bits();
    }
    e
}

/// One plan's cycle solution integrated ahead.
#[derive(Debug, Clone, Copy)]
struct Kept {
    /// Follower and obstacle.
    follower: u32,
    obstacle: u32,
    /// The start, bit for bit.
    z0: [u64; 2],
    ends: [(usize, Vector2<f64>); LENGTHS],
}

/// Requests for plans' cycle solutions and the solutions kept ([`crate::plan_ahead`]): a
/// step's requests are integrated into one list, which the next step's switching rules read
/// ([`PlanAhead::end_step`] turns the lists). All plans share the simulation's `dt` and
/// `T_in/dt` steps (`n0`).
#[derive(Debug, Clone)]
pub(crate) struct PlanAhead {
    dt: f64,
    /// The lengths tried, longest first (`len` of them).
    lengths: [usize; LENGTHS],
    len: usize,
    /// Pending requests: follower, obstacle, start, and the obstacle's cycle element by
    /// element: centre `x, y`, `cos φ`, `sin φ`, `a`, `b`, `H` row by row.
    n: usize,
    follower: [u32; W],
    obstacle: [u32; W],
    z: [[f64; W]; 2],
    cycle: [[f64; W]; 10],
    /// The plans of this step's requests (`kept[1 - read]`, `held[1 - read]` of them) and
    /// those of the previous step's, which this step reads (`kept[read]`).
    kept: [[Kept; KEPT]; 2],
    held: [usize; 2],
    read: usize,
    /// Where the last plan read was found (the next one is usually the one after it: plans are
    /// read in the order of their followers, mostly that of their requests).
    cursor: std::cell::Cell<usize>,
    /// The levels along this step of the followers that may detect at the next
    /// (`levels[1 - read]`), and the previous step's, which this step's detection reads
    /// (`levels[read]`), each at most [`LEVELS`] (allocated once); where the last one read was
    /// found. (A list older than the previous step's, where steps ran in parallel in between,
    /// answers only for a step with the same ends: the same level.)
    levels: [Vec<StepLevel>; 2],
    level_cursor: std::cell::Cell<usize>,
    /// Plans taken from the kept ones ([`PlannedEnds::ends`] answered), for the tests.
    pub(crate) hits: u64,
    /// Requests made, for the tests.
    pub(crate) requests: u64,
    /// Levels asked for ([`PlannedEnds::step_level`]) and answered, for the tests.
    pub(crate) level_asks: std::cell::Cell<u64>,
    pub(crate) level_hits: std::cell::Cell<u64>,
}

impl PlanAhead {
    /// For plans of `n0` steps of `dt` first; `None` when they try more lengths than are kept.
    pub(crate) fn new(dt: f64, n0: usize) -> Option<Self> {
        let mut lengths = [0; LENGTHS];
        let len = plan_lengths(n0, &mut lengths);
        let none = Kept { follower: u32::MAX, obstacle: u32::MAX, z0: [0; 2], ends: [(0, Vector2::zeros()); LENGTHS] };
        (len <= LENGTHS).then_some(PlanAhead {
            dt,
            lengths,
            len,
            n: 0,
            follower: [0; W],
            obstacle: [0; W],
            z: [[0.0; W]; 2],
            cycle: [[0.0; W]; 10],
            kept: [[none; KEPT]; 2],
            held: [0; 2],
            read: 0,
            cursor: Default::default(),
            levels: [Vec::with_capacity(LEVELS), Vec::with_capacity(LEVELS)],
            level_cursor: Default::default(),
            hits: 0,
            requests: 0,
            level_asks: Default::default(),
            level_hits: Default::default(),
        })
    }

    /// Requests follower `i`'s plan onto obstacle `j`'s cycle (as given, not reversed) from
    /// `z0`, for the next step; integrates the pending requests once [`W`] are held.
    #[inline]
    pub(crate) fn request(&mut self, field: &ObstacleField, i: usize, j: usize, z0: Vector2<f64>) {
        let (Ok(i), Ok(j32)) = (u32::try_from(i), u32::try_from(j)) else { return };
        if self.held[1 - self.read] + self.n >= KEPT || !z0.iter().all(|v| v.is_finite()) {
            return;
        }
        let g = self.n;
        self.requests += 1;
        for (row, v) in self.cycle.iter_mut().zip(field.get(j).cycle_of(false).field_parts()) {
            row[g] = v;
        }
        (self.z[0][g], self.z[1][g]) = (z0.x, z0.y);
        (self.follower[g], self.obstacle[g]) = (i, j32);
        self.n = g + 1;
        if self.n == W {
            self.integrate();
        }
    }

    /// Integrates the pending requests (their lanes of one loop) and keeps their solutions
    /// for the next step.
    #[inline(never)]
    pub(crate) fn integrate(&mut self) {
        if self.n == 0 {
            return;
        }
        let mut out = [[[0.0; W]; 2]; LENGTHS];
        // The lengths, shortest first.
        let mut marks = [0; LENGTHS];
        for (k, m) in marks.iter_mut().enumerate().take(self.len) {
            *m = self.lengths[self.len - 1 - k];
        }
        integrate_in(crate::lanes::isa(), &self.cycle, &self.z, self.dt, &marks[..self.len], &mut out);
        let w = 1 - self.read;
        for g in 0..self.n {
            let kept = &mut self.kept[w][self.held[w] + g];
            (kept.follower, kept.obstacle) = (self.follower[g], self.obstacle[g]);
            kept.z0 = [self.z[0][g].to_bits(), self.z[1][g].to_bits()];
            for (k, e) in kept.ends.iter_mut().enumerate().take(self.len) {
                // `ends` longest first; `out` shortest first.
                let o = &out[self.len - 1 - k];
                *e = (self.lengths[k], Vector2::new(o[0][g], o[1][g]));
            }
        }
        self.held[w] += self.n;
        self.n = 0;
    }

    /// At a step's end: integrates what is pending, and makes this step's plans the ones the
    /// next step reads.
    #[inline]
    pub(crate) fn end_step(&mut self) {
        self.integrate();
        self.held[self.read] = 0;
        self.levels[self.read].clear();
        self.read = 1 - self.read;
        self.cursor.set(0);
        self.level_cursor.set(0);
    }

    /// Keeps follower `i`'s level `level` along its step (`ends`, [`step_ends`]) and obstacle
    /// `j` (as [`crate::level_batch`] computed it, [`hermite_min_level`]'s value) for its
    /// detection at the next step ([`PlannedEnds::step_level`]).
    #[inline]
    pub(crate) fn keep_level(&mut self, i: u32, j: usize, ends: StepEnds, level: f64) {
        let (list, Ok(j)) = (&mut self.levels[1 - self.read], u32::try_from(j)) else { return };
        if list.len() < LEVELS {
            list.push(StepLevel { follower: i, obstacle: j, ends, level });
        }
    }

    /// The level kept for follower `i` and obstacle `j` along the step `ends`, in this step's
    /// list, looked for among the [`LEVEL_WINDOW`] after the last one read.
    #[inline]
    fn step_level(&self, i: u32, j: u32, ends: &StepEnds) -> Option<f64> {
        let list = &self.levels[self.read];
        let start = self.level_cursor.get().min(list.len());
        self.level_asks.set(self.level_asks.get() + 1);
        let k = (start..list.len().min(start + LEVEL_WINDOW))
            .find(|&k| list[k].follower == i && list[k].obstacle == j && list[k].ends == *ends)?;
        self.level_cursor.set(k + 1);
        self.level_hits.set(self.level_hits.get() + 1);
        Some(list[k].level)
    }

    /// Follower `i`'s view of the plans kept ([`PlannedEnds`]).
    #[inline]
    pub(crate) fn of(&self, i: usize) -> FollowerPlans<'_> {
        FollowerPlans { ahead: self, follower: u32::try_from(i).unwrap_or(u32::MAX), hits: Default::default() }
    }

    /// The plan kept for follower `i` onto obstacle `j` from `z0`, in this step's list.
    #[inline]
    fn find(&self, i: u32, j: u32, z0: &Vector2<f64>) -> Option<&Kept> {
        let list = &self.kept[self.read][..self.held[self.read]];
        let z0 = [z0.x.to_bits(), z0.y.to_bits()];
        let start = self.cursor.get().min(list.len());
        let (after, before) = (start..list.len(), 0..start);
        let k = after.chain(before).find(|&k| list[k].follower == i && list[k].obstacle == j && list[k].z0 == z0)?;
        self.cursor.set(k + 1);
        Some(&list[k])
    }
}

/// One follower's plans kept by [`PlanAhead`], for its switching rules.
pub(crate) struct FollowerPlans<'a> {
    ahead: &'a PlanAhead,
    follower: u32,
    /// Plans answered.
    hits: std::cell::Cell<u64>,
}

impl PlannedEnds for FollowerPlans<'_> {
    #[inline]
    fn ends(&self, j: usize, reversed: bool, z0: &Vector2<f64>) -> Option<&[(usize, Vector2<f64>)]> {
        if reversed || self.follower == u32::MAX {
            return None;
        }
        let kept = self.ahead.find(self.follower, u32::try_from(j).ok()?, z0)?;
        self.hits.set(self.hits.get() + 1);
        Some(&kept.ends[..self.ahead.len])
    }

    #[inline]
    fn step_level(&self, j: usize, a: &Kinematics, b: &Kinematics) -> Option<f64> {
        let ends = step_ends([a.pos.x, a.pos.y, a.vel.x, a.vel.y], [b.pos.x, b.pos.y, b.vel.x, b.vel.y]);
        self.ahead.step_level(self.follower, u32::try_from(j).ok()?, &ends)
    }
}

impl FollowerPlans<'_> {
    /// The plans answered from the kept ones.
    #[inline]
    pub(crate) fn hits(&self) -> u64 {
        self.hits.get()
    }
}

/// [`PlanAhead::integrate`]'s loop on the instruction set `isa` (one [`Isa::available`]
/// says this processor runs): every lane's RK4 solution of its cycle from `z`, the state after
/// `marks[k]` steps (ascending) into `out[k]`.
fn integrate_in(
    isa: Isa,
    cycle: &[[f64; W]; 10],
    z: &[[f64; W]; 2],
    dt: f64,
    marks: &[usize],
    out: &mut [[[f64; W]; 2]; LENGTHS],
) {
    assert!(isa.available(), "{isa:?} is not available");
    match isa {
        // SAFETY: `Avx512` is available (asserted above): the processor has AVX-512F, the one
        // feature `integrate_avx512` is compiled for.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx512 => unsafe { integrate_avx512(cycle, z, dt, marks, out) },
        // SAFETY: as above, with AVX2.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx2 => unsafe { integrate_avx2(cycle, z, dt, marks, out) },
        _ => integrate_lanes(cycle, z, dt, marks, out),
    }
}

/// [`integrate_in`]'s loop: steps of every lane at once.
#[inline(always)]
fn integrate_lanes(
    cycle: &[[f64; W]; 10],
    z: &[[f64; W]; 2],
    dt: f64,
    marks: &[usize],
    out: &mut [[[f64; W]; 2]; LENGTHS],
) {
    let (mut x, mut y) = (z[0], z[1]);
    let mut done = 0;
    for (k, &mark) in marks.iter().enumerate() {
        while done < mark {
            for g in 0..W {
                let c: [f64; 10] = std::array::from_fn(|r| cycle[r][g]);
                (x[g], y[g]) = rk4_step_of(&c, x[g], y[g], dt);
            }
            done += 1;
        }
        out[k] = [x, y];
    }
}

/// [`integrate_lanes`] compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn integrate_avx512(
    cycle: &[[f64; W]; 10],
    z: &[[f64; W]; 2],
    dt: f64,
    marks: &[usize],
    out: &mut [[[f64; W]; 2]; LENGTHS],
) {
    integrate_lanes(cycle, z, dt, marks, out)
}

/// [`integrate_lanes`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn integrate_avx2(
    cycle: &[[f64; W]; 10],
    z: &[[f64; W]; 2],
    dt: f64,
    marks: &[usize],
    out: &mut [[[f64; W]; 2]; LENGTHS],
) {
    integrate_lanes(cycle, z, dt, marks, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ellipse::Ellipse;
    use crate::obstacle::Obstacle;
    use crate::supervisor::CycleEnds;

    /// Every lane's states, on every instruction set this processor has, are
    /// [`CycleEnds::new`]'s (RK4 steps of [`rk4_cycle_step`]) to the bit, at every length,
    /// for random cycles, starts and step sizes, among them starts far outside where RK4 runs
    /// off; and a kept plan is found only by its own follower, obstacle, direction and start.
    #[test]
    fn integrated_ahead_is_cycle_ends_bit_for_bit() {
        let mut uniform = crate::lcg::uniform_in(0x6a09_e667_f3bc_c909_u64);
        let obstacles: Vec<Obstacle> = (0..6)
            .map(|i| {
                let e = Ellipse::new(
                    Vector2::new(6.0 * i as f64, uniform(-1.0, 1.0)),
                    uniform(0.3, 2.0),
                    uniform(0.2, 1.5),
                    uniform(-3.2, 3.2),
                )
                .unwrap();
                Obstacle::new(e, uniform(0.2, 3.0) * if i % 2 == 0 { 1.0 } else { -1.0 }).unwrap()
            })
            .collect();
        let field = ObstacleField::new(obstacles, 1.0).unwrap();
        let isas: Vec<Isa> = [Isa::Baseline, Isa::Avx2, Isa::Avx512].into_iter().filter(|i| i.available()).collect();
        for round in 0..60 {
            let dt = [0.01, 0.02, 0.05][round % 3];
            let n0 = [100, 37, 2, 200][round % 4];
            let mut ahead = PlanAhead::new(dt, n0).unwrap();
            let mut wanted = Vec::new();
            for g in 0..W {
                let j = (uniform(0.0, 6.0) as usize).min(5);
                let e = *field.get(j).ellipse();
                let w = uniform(-3.2, 3.2);
                let r = (1.0 + uniform(0.0, if g == 0 { 300.0 } else { 3.0 })).sqrt();
                let z0 = e.from_unit(&Vector2::new(r * w.cos(), r * w.sin()));
                let want = CycleEnds::new(field.get(j).cycle_of(false), z0, dt, n0);
                wanted.push((10 * round + g, j, z0, want.ends().to_vec()));
                ahead.request(&field, 10 * round + g, j, z0);
            }
            // (Integrated when the 24th came; read at the next step.)
            assert_eq!(ahead.n, 0);
            assert!(ahead.of(wanted[0].0).ends(wanted[0].1, false, &wanted[0].2).is_none());
            ahead.end_step();
            for &isa in &isas {
                let mut out = [[[0.0; W]; 2]; LENGTHS];
                let mut marks = [0; LENGTHS];
                for (k, m) in marks.iter_mut().enumerate().take(ahead.len) {
                    *m = ahead.lengths[ahead.len - 1 - k];
                }
                let z = [std::array::from_fn(|g| wanted[g].2.x), std::array::from_fn(|g| wanted[g].2.y)];
                let cycle: [[f64; W]; 10] = std::array::from_fn(|r| std::array::from_fn(|g| ahead.cycle[r][g]));
                integrate_in(isa, &cycle, &z, dt, &marks[..ahead.len], &mut out);
                for (g, (_, _, _, want)) in wanted.iter().enumerate() {
                    for (k, &(n, zn)) in want.iter().enumerate() {
                        let o = &out[ahead.len - 1 - k];
                        assert_eq!(n, ahead.lengths[k]);
                        assert_eq!(
                            [o[0][g].to_bits(), o[1][g].to_bits()],
                            [zn.x.to_bits(), zn.y.to_bits()],
                            "{isa:?} lane {g} length {n}"
                        );
                    }
                }
            }
            for (i, j, z0, want) in wanted.iter().rev() {
                let view = ahead.of(*i);
                let got = view.ends(*j, false, z0).expect("kept");
                assert_eq!(format!("{got:?}"), format!("{want:?}"));
                assert!(view.ends(*j, true, z0).is_none());
                assert!(view.ends(*j, false, &(z0 + Vector2::new(1e-12, 0.0))).is_none());
                assert!(view.ends((*j + 1) % 6, false, z0).is_none());
                assert!(ahead.of(i + 1).ends(*j, false, z0).is_none());
            }
            // The next step reads the plans of this one's requests: none.
            ahead.end_step();
            assert!(wanted.iter().all(|(i, j, z0, _)| ahead.of(*i).ends(*j, false, z0).is_none()));
        }
        assert!(PlanAhead::new(0.01, 1000).is_none());
    }
}
