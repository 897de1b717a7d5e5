//! The simulator: fixed-step RK4 over the followers' states and the limit-cycle states of
//! their references, the leader's reference planned ahead, switching checked every step.
//!
//! # How a step works
//!
//! The leader is virtual: its reference does not depend on the followers, so it is planned
//! ahead into a ring buffer that holds, for each step, its kinematics at the four RK4 stages
//! (and its mode and events). A follower's formation target at any stage is then the leader's
//! stage kinematics plus its offset (eq 28), and its virtual future — read by the switching
//! rules (detection, the guarded exit test) — comes from the same buffer. A step plans only as
//! far as it reads: through its own end while every follower is idle, `lookahead` seconds
//! ahead when a follower runs its switching rules. Where the leader's reference cannot be
//! planned (it leaves the finite range, [`DIVERGENCE_LIMIT`]), the run stops at the first step
//! that needs that plan, with the error naming the failing step's time; a run that ends first
//! completes.
//!
//! At step `n` (time `tₙ = n·dt`), for each follower: the [`Supervisor`] runs the switching
//! rules at `tₙ`; then one classical RK4 step integrates `η̇ = [ẋ, ẏ, u]` with `u` from eq 11
//! ([`FormationController`]) jointly with the reference's own ODE state (the limit-cycle
//! solution, eq 34) when it has one. The minimum level of every nearby obstacle over the step
//! is taken on the step's cubic interpolant (SPEC §8), the control energy with RK4's weights.
//!
//! Most followers, most of the time, are *idle*: nominal, with no obstacle within the broad
//! phase's reach, so the switching rules would do nothing ([`Supervisor::is_quiescent`],
//! [`ObstacleField::any_near`]). Their step skips the supervisor and integrates them 24 at
//! a time from a compact structure of arrays, in a loop without branches over SIMD vectors
//! (AVX-512F, AVX2 or the portable path, chosen at run time: [`crate::lanes`]). The followers
//! going round an obstacle on a reference of their own join their pack's vector step (a pack
//! of at most two) or are gathered from many packs into dense ones stepped the same way
//! (in a step that records nothing); every other follower (and any lane whose
//! control leaves eq 11's fast path, or that diverges) is stepped one at a time. Both do the
//! same arithmetic in the same order, so
//! the results are the same bit for bit as stepping every follower through the supervisor.
//!
//! [`Simulation::step`] performs no heap allocation, in any mode and across switches: every
//! buffer is sized when the simulation is built (the event log's capacity grows only past
//! `8·(q+1) + 256` events).
//!
//! ```
//! use tvset_core::scenario::Scenario;
//! use tvset_core::sim::{simulate, SimOptions};
//!
//! let scenario = Scenario::paper();
//! let result = simulate(&scenario, &SimOptions { t_end: 10.0, dt: 0.01, ..Default::default() })?;
//! assert_eq!(result.t.len(), 1001);
//! // No vehicle entered any avoidance ellipse.
//! assert!(result.metrics.min_level.iter().all(|&l| l >= -1e-6));
//! # Ok::<(), tvset_core::Error>(())
//! ```

use nalgebra::{Vector2, Vector4};

use crate::control::{FormationController, LaneVector, Lanes, LANES};
use crate::error::{positive, Error, Result, VehicleId};
use crate::kinematics::Kinematics;
use crate::lanes::Isa;
use crate::level_batch::{fold_min, LevelBatch};
use crate::limit_cycle::{CycleParts, LimitCycle};
use crate::obstacle::{NearCell, ObstacleField};
use crate::path::{LeaderPath, Path};
use crate::plan_ahead::PlanAhead;
use crate::supervisor::{
    blend, hermite_min_level, AvoidanceConfig, Event, EventKind, ModeKind, PlannedEnds, Policy, Reference, Role,
    Supervisor, SupervisorParams, VirtualFuture,
};

/// Above this magnitude a state or control counts as diverged.
pub const DIVERGENCE_LIMIT: f64 = 1e100;

/// The first component of a follower's state that is not finite or exceeds
/// [`DIVERGENCE_LIMIT`], named as a divergence names it, with its value.
#[inline]
fn state_divergence(x: &Vector4<f64>) -> Option<(&'static str, f64)> {
    const NAMES: [&str; 4] = ["state[0] (x)", "state[1] (y)", "state[2] (vx)", "state[3] (vy)"];
    x.iter().position(|v| !v.is_finite() || v.abs() > DIVERGENCE_LIMIT).map(|k| (NAMES[k], x[k]))
}

/// A validated system to simulate: the leader's path, the followers, the controller, the
/// obstacles and the supervisor's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The leader's nominal path.
    pub path: LeaderPath,
    /// Each follower's formation offset `(l_x, l_y)` from the leader (eq 28).
    pub offsets: Vec<Vector2<f64>>,
    /// Each follower's initial state `[x, y, ẋ, ẏ]`.
    pub initial_states: Vec<Vector4<f64>>,
    /// The formation controller (eq 11 with eqs 30–33).
    pub controller: FormationController,
    /// The shared obstacle field.
    pub obstacles: ObstacleField,
    /// The supervisor's configuration.
    pub avoidance: AvoidanceConfig,
}

impl Model {
    /// Checks that the obstacle field was built for the supervisor's safety level, exactly (its
    /// broad phase covers the safety regions of that `k`: with a smaller one, detection would
    /// miss or mistime obstacles, silently; a larger one is refused too: its reaches are those of
    /// its own level, and no run is checked to come out the same with another).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `avoidance.safety_level` and both values.
    pub fn check_safety_level(&self) -> Result<()> {
        let (k, field_k) = (self.avoidance.safety_level, self.obstacles.safety_level());
        // (A level that is no level at all is named as such first.)
        crate::error::positive("avoidance.safety_level", k)?;
        // (A field without obstacles serves any level.)
        if !self.obstacles.is_empty() && k.to_bits() != field_k.to_bits() {
            return Err(Error::invalid(
                "avoidance.safety_level",
                crate::error::num(k),
                format!(
                    "the safety level the obstacle field was built with, {} (ObstacleField::new(obstacles, k))",
                    crate::error::num(field_k)
                ),
            ));
        }
        Ok(())
    }
}

/// Run options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// End time. Default 80. The run takes `n = round(t_end / dt)` steps and ends at `n·dt`
    /// (within `dt/2` of `t_end` when it is not a multiple of `dt`).
    pub t_end: f64,
    /// Step. Default 0.01. The guarded policy's guarantees are tested for steps of 0.005 to
    /// 0.02 (`tests/random_scenarios.rs`) and hold on the paper preset up to 0.06; coarser
    /// steps are too coarse for the detection band (on the paper preset from 0.07 the leader
    /// still orbits at t = 80 and a follower is blocked; from about 0.15 the minimum level
    /// drops below −1e-6). Large gains need small steps: RK4 of the closed loop goes unstable
    /// as `c0·dt` grows (every one of the 53 divergences of a stress search of 4,974 runs,
    /// `docs/stress_search/`, had `c0·dt ≥ 1.4`), which a run reports as
    /// [`Error::Diverged`] naming the follower and the time.
    pub dt: f64,
    /// Record every `record_every`-th step (and the last); 0 records nothing (memory stays
    /// `O(q)`). Default 1. At least the number of steps records the first and the last
    /// only: the final states of a sweep at almost no cost.
    pub record_every: usize,
    /// Step the followers in parallel (rayon), from [`PARALLEL_MIN_FOLLOWERS`] followers on
    /// and when the loop runs on a rayon thread ([`Simulation::run`] and
    /// [`Simulation::step_to_end`] see to that). Results are bit-identical either way.
    /// Default false.
    pub parallel: bool,
    /// Override the scenario's policy.
    pub policy: Option<Policy>,
    /// What [`Metrics::min_level`] keeps: per vehicle and obstacle, or per vehicle only.
    /// Default [`PairLevels::Auto`].
    pub pair_levels: PairLevels,
}

/// What [`Metrics::min_level`] keeps ([`SimOptions::pair_levels`]).
///
/// The minimum level of every vehicle and obstacle is a `(q + 1) × m` table: 800 MB for
/// 100,000 followers among 1,000 obstacles. Per vehicle only (the minimum over every
/// obstacle), memory stays `O(q)`. Both are computed from the same step minima, so the
/// per-vehicle figure is the row minimum of the table bit for bit, and a safety check such as
/// `min_level.iter().all(|&l| l >= -1e-6)` means the same either way.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairLevels {
    /// Per vehicle and obstacle while the table has at most [`PAIR_LEVELS_AUTO_MAX`] entries,
    /// else per vehicle only.
    #[default]
    Auto,
    /// Per vehicle and obstacle, whatever the size.
    All,
    /// Per vehicle only: the minimum over every obstacle.
    PerVehicle,
}

/// With [`PairLevels::Auto`], the largest `(q + 1)·m` kept per vehicle and obstacle
/// (2²⁰ entries, 8 MiB).
pub const PAIR_LEVELS_AUTO_MAX: usize = 1 << 20;

impl PairLevels {
    /// Whether a run of `q` followers among `m` obstacles keeps a level per vehicle and
    /// obstacle.
    pub fn per_pair(self, q: usize, m: usize) -> bool {
        match self {
            PairLevels::All => true,
            PairLevels::PerVehicle => false,
            PairLevels::Auto => q.saturating_add(1).saturating_mul(m) <= PAIR_LEVELS_AUTO_MAX,
        }
    }

    /// The name used in scenario files and by Python (`"auto"`, `"all"`, `"per_vehicle"`).
    pub fn as_str(self) -> &'static str {
        match self {
            PairLevels::Auto => "auto",
            PairLevels::All => "all",
            PairLevels::PerVehicle => "per_vehicle",
        }
    }

    /// Parses [`PairLevels::as_str`]'s names.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `pair_levels` and the value.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(PairLevels::Auto),
            "all" => Ok(PairLevels::All),
            "per_vehicle" => Ok(PairLevels::PerVehicle),
            other => Err(Error::invalid("pair_levels", format!("{other:?}"), "\"auto\", \"all\" or \"per_vehicle\"")),
        }
    }
}

impl SimOptions {
    /// The steps a run with these options takes, `n = round(t_end / dt)`, and the times it
    /// records (the length of [`SimResult::t`]: every `record_every`-th step and the last, none
    /// with `record_every = 0`). `None` for options [`Simulation::new`] refuses (`dt` not a
    /// finite number > 0, `t_end` negative or not finite, more than 1e12 steps).
    pub fn steps_and_records(&self) -> Option<(u64, u64)> {
        let (t_end, dt) = (self.t_end, self.dt);
        if !(t_end.is_finite() && t_end >= 0.0 && dt.is_finite() && dt > 0.0) {
            return None;
        }
        let steps = (t_end / dt).round();
        if steps > 1e12 {
            return None;
        }
        let n = steps as u64;
        let every = self.record_every as u64;
        let records = match n.checked_div(every) {
            None => 0,
            Some(full) => full + 1 + u64::from(!n.is_multiple_of(every)),
        };
        Some((n, records))
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            t_end: 80.0,
            dt: 0.01,
            record_every: 1,
            parallel: false,
            policy: None,
            pair_levels: PairLevels::Auto,
        }
    }
}

/// Run metrics.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    /// `min(k, l_min)`, `l_min` the minimum level `l` over every integration step and `k` the
    /// safety level ([`AvoidanceConfig::safety_level`], where detection acts), row-major
    /// `(q + 1) × c`: row 0 the leader, then each follower; `c = m` columns, one per obstacle,
    /// or `c = 1`, the minimum over every obstacle ([`Metrics::min_level_columns`],
    /// [`SimOptions::pair_levels`]).
    ///
    /// Below `k` the value is exact: each step that starts within the broad phase's reach of
    /// an obstacle (the bounding disc of its safety region `l ≤ k`, widened by the step's
    /// length) is judged on the cubic interpolant of `l` over the step
    /// ([`hermite_min_level`]); every other step starts farther than its own length from that
    /// disc, at levels above `k`, so it does not lower `min(k, ·)`. A value of exactly `k`
    /// means "never below the safety level": how far above it a vehicle stayed is not tracked
    /// (the recorded trajectory gives it).
    pub min_level: Vec<f64>,
    /// The columns of [`Metrics::min_level`]: `m` (per obstacle) or `1` (per vehicle only;
    /// `0` without obstacles).
    pub min_level_columns: usize,
    /// Peak `|u|` per follower, over every step.
    pub peak_control: Vec<f64>,
    /// `∫ |u|² dt` per follower (RK4 weights).
    pub control_energy: Vec<f64>,
    /// Mode switches per vehicle (`q + 1`, leader first).
    pub switches: Vec<u32>,
    /// Whether each vehicle was reported blocked (`q + 1`, leader first).
    pub blocked: Vec<bool>,
    /// The formation error `maxᵢ |ηᵢ − pᵢ|` at `t_end`, `pᵢ` the formation target of eq 28
    /// around the leader's reference (its avoidance manoeuvres included).
    pub final_formation_error: f64,
}

impl Metrics {
    /// The minimum level of vehicle row `v` (0 the leader, `i + 1` follower `i`) over every
    /// obstacle and step (`+∞` without obstacles).
    ///
    /// # Panics
    /// If `v > q` (no such vehicle).
    #[track_caller]
    pub fn vehicle_min_level(&self, v: usize) -> f64 {
        let rows = self.switches.len();
        assert!(
            v < rows,
            "vehicle row {v} out of range: {rows} vehicles (the leader and {} followers)",
            rows.saturating_sub(1)
        );
        let c = self.min_level_columns;
        self.min_level[v * c..(v + 1) * c].iter().fold(f64::INFINITY, |a, &l| a.min(l))
    }

    /// The minimum level of vehicle row `v` and obstacle `j`, when kept per obstacle.
    pub fn pair_min_level(&self, v: usize, j: usize, m: usize) -> Option<f64> {
        (self.min_level_columns == m && j < m).then(|| self.min_level[v * m + j])
    }
}

/// The result of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimResult {
    /// Number of followers.
    pub q: usize,
    /// Number of obstacles.
    pub m: usize,
    /// Step.
    pub dt: f64,
    /// Policy used.
    pub policy: Policy,
    /// Recorded times `(n,)`.
    pub t: Vec<f64>,
    /// Follower states, `(n, q, 4)` row-major.
    pub states: Vec<f64>,
    /// Leader reference `(n, 6)`: x, y, ẋ, ẏ, ẍ, ÿ.
    pub leader: Vec<f64>,
    /// Controls applied at the recorded times, `(n, q, 2)`.
    pub controls: Vec<f64>,
    /// Mode codes ([`ModeKind`] as `u8`), `(n, q + 1)`, leader first.
    pub modes: Vec<u8>,
    /// The obstacle of each vehicle's current encounter, −1 in nominal mode, `(n, q + 1)`.
    pub mode_obstacles: Vec<i32>,
    /// Formation error `maxᵢ |ηᵢ − pᵢ|` at the recorded times `(n,)`, as
    /// [`Metrics::final_formation_error`].
    pub formation_error: Vec<f64>,
    /// The event log, in time order.
    pub events: Vec<Event>,
    /// Metrics.
    pub metrics: Metrics,
}

/// The leader's kinematics at the four RK4 stages of one step, with its mode and events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LeaderStep {
    pub(crate) stages: [Kinematics; 4],
    pub(crate) mode: ModeKind,
    pub(crate) obstacle: i32,
    pub(crate) events: [(EventKind, usize); 3],
    pub(crate) n_events: u8,
    /// The leader's mode switches up to this step, and whether it has been reported blocked:
    /// its metrics as of this step (the supervisor itself is planned ahead, past the end).
    pub(crate) switches: u32,
    pub(crate) blocked: bool,
}

impl LeaderStep {
    /// The formation target of eq 28 at RK4 stage `k` of this step: the leader's stage
    /// kinematics with the follower's `offset` added to the position.
    #[inline]
    pub(crate) fn target(&self, k: usize, offset: Vector2<f64>) -> Kinematics {
        let st = self.stages[k];
        Kinematics { pos: st.pos + offset, ..st }
    }
}

impl Default for LeaderStep {
    fn default() -> Self {
        LeaderStep {
            stages: [Kinematics::default(); 4],
            mode: ModeKind::Nominal,
            obstacle: -1,
            events: [(EventKind::Detected, 0); 3],
            n_events: 0,
            switches: 0,
            blocked: false,
        }
    }
}

/// The leader's nominal path as a [`VirtualFuture`].
struct PathFuture<'a> {
    path: &'a LeaderPath,
    t: f64,
    dt: f64,
}

impl VirtualFuture for PathFuture<'_> {
    #[inline]
    fn at_step(&self, k: usize) -> Kinematics {
        self.path.sample(self.t + k as f64 * self.dt)
    }
}

/// The leader's planned steps, step `m` in slot `m mod len()`. The slots are filled as the steps
/// are planned (a run that plans fewer than `len()` steps touches only theirs; a short run
/// once initialised every slot, ≈ 150 KB at the default look-ahead), then overwritten in turn.
/// Indexing a slot not yet filled panics: only planned steps are read.
#[derive(Debug)]
pub(crate) struct Ring {
    slots: Vec<LeaderStep>,
    len: usize,
}

/// A clone has room for every slot, as the original (a derived clone would have room only for
/// those filled, and fill the others by reallocating: inside a step).
impl Clone for Ring {
    fn clone(&self) -> Self {
        let mut slots = Vec::with_capacity(self.len);
        slots.extend_from_slice(&self.slots);
        Ring { slots, len: self.len }
    }
}

impl Ring {
    /// A ring of `len` slots, none filled.
    fn new(len: usize) -> Self {
        Ring { slots: Vec::with_capacity(len), len }
    }

    /// The number of slots.
    #[inline]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The slot of step `m`: `m mod len()`.
    #[inline]
    pub(crate) fn slot(&self, m: u64) -> usize {
        (m % self.len as u64) as usize
    }

    /// Step `m` (planned, its slot not yet overwritten).
    #[inline]
    pub(crate) fn at(&self, m: u64) -> &LeaderStep {
        &self.slots[self.slot(m)]
    }

    /// Slot `idx`, to be filled with step `m` (`idx = m mod len()`, and every earlier step
    /// filled its slot).
    #[inline]
    fn fill(&mut self, idx: usize) -> &mut LeaderStep {
        if idx == self.slots.len() {
            self.slots.push(LeaderStep::default());
        }
        &mut self.slots[idx]
    }
}

impl std::ops::Index<usize> for Ring {
    type Output = LeaderStep;
    #[inline]
    fn index(&self, idx: usize) -> &LeaderStep {
        &self.slots[idx]
    }
}

/// A follower's formation target read from the leader's ring buffer.
pub(crate) struct FormationFuture<'a> {
    pub(crate) ring: &'a Ring,
    pub(crate) base: u64,
    pub(crate) offset: Vector2<f64>,
    /// The leader's steps planned so far ([`Leader::next`]): the only ones read (checked in
    /// debug builds; a step switching rules run at has the leader planned `horizon` ahead).
    pub(crate) planned: u64,
}

impl VirtualFuture for FormationFuture<'_> {
    #[inline]
    fn at_step(&self, k: usize) -> Kinematics {
        let m = self.base + k as u64;
        debug_assert!(m < self.planned, "the leader's step {m} read, {} planned", self.planned);
        self.ring.at(m).target(0, self.offset)
    }
}

/// The virtual leader: its reference planned ahead into a ring of steps.
#[derive(Debug, Clone)]
pub(crate) struct Leader {
    path: LeaderPath,
    sup: Supervisor,
    pub(crate) ring: Ring,
    pub(crate) next: u64,
    /// The last path sample taken at a step's end `t + dt`, with its time: the sample at the
    /// start of the next step whenever `(m + 1)·dt` is the same `f64` as `m·dt + dt` (the same
    /// argument, so the same result bit for bit).
    end: Option<(f64, Kinematics)>,
    /// The path's samples taken ahead during the followers' step ([`PathAhead`]), at the
    /// middle and the end of step `next` (the next one planned), with their times (NaN before
    /// the first: a step's times are finite, `dt` being finite and positive, so it matches
    /// none). A sample is the path's at its time whenever it was taken, so a slot needs no
    /// clearing: a time that matches it is served from it.
    ahead: [(f64, Kinematics); 2],
}

/// The leader's path sampled ahead, at the middle and the end of the next step it will plan,
/// from inside the followers' vector step ([`nominal_step`]): between its RK4 stages, where
/// the processor would otherwise wait on eq 11's square root and division (the paper
/// preset's formation is one dependency chain), so that the path's `sin_cos` runs in their
/// shadow. The leader's planning in [`Simulation::advance`] (`Leader::plan::<true>`) takes a
/// sample only when its time is the one it needs, bit for bit (the same call with the same
/// argument: the same result); [`Leader::generate`] (blocks, the start, [`crate::onboard`])
/// samples the path itself.
pub(crate) struct PathAhead<'a> {
    path: &'a LeaderPath,
    slots: &'a mut [(f64, Kinematics); 2],
    times: [f64; 2],
}

impl PathAhead<'_> {
    /// Takes sample `k` (0: the middle, 1: the end) unless it is there.
    #[inline(always)]
    fn fill(&mut self, k: usize) {
        let t = self.times[k];
        if self.slots[k].0.to_bits() != t.to_bits() {
            self.slots[k] = (t, self.path.sample(t));
        }
    }
}

impl Leader {
    /// A leader on `path` with a ring of `ring_len` steps, planned through step `through`
    /// (the first `through + 1` steps).
    pub(crate) fn new(
        path: LeaderPath,
        ring_len: usize,
        through: usize,
        params: &SupervisorParams,
        field: &ObstacleField,
    ) -> Result<Self> {
        let mut leader = Leader {
            path,
            sup: Supervisor::new(),
            ring: Ring::new(ring_len),
            next: 0,
            end: None,
            ahead: [(f64::NAN, Kinematics::default()); 2],
        };
        for _ in 0..=through {
            leader.generate(params, field)?;
        }
        Ok(leader)
    }

    /// The reference's kinematics at `t`; `nominal_now()` is the path at `t` (called at most
    /// once, and only when the reference needs it).
    fn kinematics_now(&self, t: f64, field: &ObstacleField, nominal_now: impl FnOnce() -> Kinematics) -> Kinematics {
        match self.sup.reference(field) {
            Reference::Nominal => nominal_now(),
            Reference::Quintic(q) => q.eval(t),
            Reference::Cycle { z, cycle } => {
                let (f, a) = cycle.velocity_and_acceleration(&z);
                Kinematics::new(z, f, a)
            }
            Reference::Blend { z, cycle, t0, duration } => {
                let (f, a) = cycle.velocity_and_acceleration(&z);
                blend(&Kinematics::new(z, f, a), &nominal_now(), (t - t0) / duration, duration)
            }
        }
    }

    /// Plans step `self.next` into the ring.
    pub(crate) fn generate(&mut self, params: &SupervisorParams, field: &ObstacleField) -> Result<()> {
        self.plan::<false>(params, field)
    }

    /// [`Leader::generate`], with `AHEAD` taking the path's samples taken ahead where their
    /// times match ([`PathAhead`]; a step taken alone samples them for the next).
    #[inline]
    fn plan<const AHEAD: bool>(&mut self, params: &SupervisorParams, field: &ObstacleField) -> Result<()> {
        let m = self.next;
        let dt = params.dt;
        let t = m as f64 * dt;
        // The path is sampled at most once at each of `t`, `t + dt/2` (stages 2 and 3 share it)
        // and `t + dt`, and only when the reference asks for it (a sinusoid's `sin_cos` was a
        // tenth of the paper preset's run time when sampled five times per step); the sample
        // at `t` is the last step's at its end when that was taken at the same time.
        let path = &self.path;
        let h2 = 0.5 * dt;
        let mut at_t = self.end.filter(|e| e.0.to_bits() == t.to_bits()).map(|e| e.1);
        let mut at_mid = None;
        let now = self.kinematics_now(t, field, || *at_t.get_or_insert_with(|| path.sample(t)));
        if !reference_ok(&now) {
            return Err(diverged(t, VehicleId::Leader, "reference", &now));
        }
        let Leader { path, sup, ring, next, end, ahead } = self;
        // A sample taken ahead where its time is `t`, else the path's at `t`.
        let sample =
            |k: usize, t: f64| if AHEAD && ahead[k].0.to_bits() == t.to_bits() { ahead[k].1 } else { path.sample(t) };
        // `m % len` and, one slot back (wrapping), `(m − 1) % len`: one division, not two.
        let (len, idx) = (ring.len(), ring.slot(m));
        // The kinematics at the start of the last step (the ring still holds it).
        let prev = (m > 0).then(|| ring[if idx == 0 { len - 1 } else { idx - 1 }].stages[0]);
        let step = ring.fill(idx);
        step.n_events = 0;
        // Skipped where it can do nothing, as for an idle follower.
        if !supervision_is_idle(sup, field, prev.as_ref(), &now.pos) {
            let fut = PathFuture { path, t, dt };
            let mut emit = |k: EventKind, j: usize| {
                if (step.n_events as usize) < step.events.len() {
                    step.events[step.n_events as usize] = (k, j);
                    step.n_events += 1;
                }
            };
            sup.supervise(params, field, Role::Leader, m, t, &now, prev.as_ref(), &fut, &mut emit);
        }
        let (stages, z_next) = reference_stages(&sup.reference(field), t, dt, |k| match k {
            0 => *at_t.get_or_insert_with(|| path.sample(t)),
            1 | 2 => *at_mid.get_or_insert_with(|| sample(0, t + h2)),
            _ => {
                let t1 = t + dt;
                let s = sample(1, t1);
                *end = Some((t1, s));
                s
            }
        });
        if let Some(z) = z_next {
            sup.set_cycle_state(z);
        }
        step.stages = stages;
        step.mode = sup.mode();
        step.obstacle = sup.obstacle().map_or(-1, |j| j as i32);
        step.switches = sup.switches();
        step.blocked = sup.blocked();
        *next += 1;
        Ok(())
    }
}

/// Followers per [`Pack`]: three AVX-512 registers' worth, the three dependency chains of
/// [`nominal_step_avx512`].
const W: usize = 24;

/// One bit per lane of a [`Pack`].
type LaneBits = u32;

/// What every step reads and writes of `W` followers, as a structure of arrays (lane `l` of
/// pack `p` is follower `W·p + l`), so that the loop of [`nominal_step`] over a pack's lanes
/// compiles to vector instructions. Lanes past the last follower are padding, never read back.
#[derive(Debug, Clone, Copy, Default)]
struct Pack {
    /// The states `[x, y, ẋ, ẏ]`.
    x: [[f64; W]; 4],
    /// The formation offsets `(l_x, l_y)` (eq 28).
    off: [[f64; W]; 2],
    /// Acceleration estimates at the current time (the stage-4 control of the last step).
    acc: [[f64; W]; 2],
    /// Peak `|u|²` (its square root is taken once, at the end: `√` is monotone and correctly
    /// rounded, so `√max = max √` bit for bit).
    peak_sq: [f64; W],
    /// `∫ |u|² dt` so far.
    energy: [f64; W],
    /// Lanes (bit `l`) whose supervisor must run at the next step: not nominal, latched on a
    /// cleared obstacle, near an obstacle, or diverged. The others are *idle*:
    /// [`Supervisor::supervise`] would do nothing for them ([`Supervisor::is_quiescent`] and no
    /// obstacle within the broad phase's reach), so the step skips it and integrates them
    /// toward their nominal targets in [`nominal_step`].
    busy: LaneBits,
    /// Lanes stepped one at a time (or gathered, [`Gather`]) at the last step: only they can
    /// have events or a divergence to report.
    slow: LaneBits,
}

/// What only a busy follower touches.
#[derive(Debug, Clone, Copy)]
struct Cold {
    /// Kinematics at the start of the last step (set whenever the follower is busy at the
    /// step that follows, the only time [`Supervisor::supervise`] reads it).
    prev: Option<Kinematics>,
    sup: Supervisor,
    events: [(EventKind, usize); 4],
    n_events: u8,
    diverged: Option<(f64, &'static str, f64)>,
}

/// One follower's lane of its [`Pack`], gathered for the one-at-a-time path.
#[derive(Debug, Clone, Copy)]
struct Lane {
    offset: Vector2<f64>,
    x: Vector4<f64>,
    acc: Vector2<f64>,
    peak_sq: f64,
    energy: f64,
}

impl Pack {
    #[inline]
    fn lane(&self, l: usize) -> Lane {
        Lane {
            offset: Vector2::new(self.off[0][l], self.off[1][l]),
            x: Vector4::new(self.x[0][l], self.x[1][l], self.x[2][l], self.x[3][l]),
            acc: Vector2::new(self.acc[0][l], self.acc[1][l]),
            peak_sq: self.peak_sq[l],
            energy: self.energy[l],
        }
    }

    #[inline]
    fn set_lane(&mut self, l: usize, f: &Lane) {
        for k in 0..4 {
            self.x[k][l] = f.x[k];
        }
        self.off[0][l] = f.offset.x;
        self.off[1][l] = f.offset.y;
        self.acc[0][l] = f.acc.x;
        self.acc[1][l] = f.acc.y;
        self.peak_sq[l] = f.peak_sq;
        self.energy[l] = f.energy;
    }
}

/// Everything a follower's step reads.
struct StepContext<'a> {
    params: &'a SupervisorParams,
    field: &'a ObstacleField,
    controller: &'a FormationController,
    ring: &'a Ring,
    /// The leader's steps planned ([`Leader::next`]).
    planned: u64,
    /// The leader's step `n` (`ring[n % ring.len()]`, looked up once per step).
    ls: &'a LeaderStep,
    n: u64,
    t: f64,
    integrate: bool,
}

/// Where a block of followers' share of one recorded row of the recording buffers goes.
enum Rows<'a> {
    /// Appended follower by follower, in index order (the one block of a sequential step, which
    /// records every follower once, in order): the buffers grow by one row without a zeroing
    /// pass.
    Push { states: &'a mut Vec<f64>, controls: &'a mut Vec<f64>, modes: &'a mut Vec<u8>, obstacles: &'a mut Vec<i32> },
    /// Written into the block's slots of a row already in the buffers (parallel stepping, and
    /// a block of steps of several packs: [`BlockRows`]).
    Slots { states: &'a mut [f64], controls: &'a mut [f64], modes: &'a mut [u8], obstacles: &'a mut [i32] },
}

/// The recording slots of follower `i` of a block at one recorded time.
struct RecordSlots<'b, 'a> {
    rows: &'b mut Rows<'a>,
    i: usize,
    error: &'b mut f64,
}

impl RecordSlots<'_, '_> {
    #[inline(always)]
    fn write(self, mode: ModeKind, obstacle: Option<usize>, x: &Vector4<f64>, u: &Vector2<f64>, nominal: &Kinematics) {
        let obstacle = obstacle.map_or(-1, |j| j as i32);
        match self.rows {
            Rows::Push { states, controls, modes, obstacles } => {
                states.extend_from_slice(x.as_slice());
                controls.extend_from_slice(u.as_slice());
                modes.push(mode as u8);
                obstacles.push(obstacle);
            }
            Rows::Slots { states, controls, modes, obstacles } => {
                let i = self.i;
                states[4 * i..4 * i + 4].copy_from_slice(x.as_slice());
                controls[2 * i..2 * i + 2].copy_from_slice(u.as_slice());
                modes[i] = mode as u8;
                obstacles[i] = obstacle;
            }
        }
        *self.error = (x - Vector4::new(nominal.pos.x, nominal.pos.y, nominal.vel.x, nominal.vel.y)).norm();
    }

    /// [`RecordSlots::write`] for an idle lane of `pack` stepped by the vector step: nominal,
    /// no obstacle, state `x`, control `u`, its target the leader's first stage `st` moved by
    /// lane `l`'s offset.
    #[inline(always)]
    fn write_nominal(self, pack: &Pack, l: usize, x: &Vector4<f64>, u: &Vector2<f64>, st: &Kinematics) {
        let nominal = Kinematics { pos: st.pos + Vector2::new(pack.off[0][l], pack.off[1][l]), ..*st };
        self.write(ModeKind::Nominal, None, x, u, &nominal);
    }
}

/// The formation error of a recorded step, `maxᵢ |ηᵢ − pᵢ|`, from each follower's
/// (written by [`RecordSlots::write`]), reduced in index order.
#[inline]
fn formation_error(errors: &[f64]) -> f64 {
    errors.iter().fold(0.0f64, |acc, &e| acc.max(e))
}

/// The recording slots of a contiguous block of followers at one recorded time.
struct RecBlock<'a> {
    rows: Rows<'a>,
    /// Each follower's formation error (reduced in index order by the caller).
    errors: &'a mut [f64],
}

impl<'a> RecBlock<'a> {
    /// Splits after `k` followers (parallel stepping, whose blocks write [`Rows::Slots`]).
    #[cfg(feature = "parallel")]
    fn split_at(self, k: usize) -> (Self, Self) {
        let Rows::Slots { states, controls, modes, obstacles } = self.rows else {
            unreachable!("only a parallel step splits its block, and it records into slots")
        };
        let (s0, s1) = states.split_at_mut(4 * k);
        let (c0, c1) = controls.split_at_mut(2 * k);
        let (m0, m1) = modes.split_at_mut(k);
        let (o0, o1) = obstacles.split_at_mut(k);
        let (e0, e1) = self.errors.split_at_mut(k);
        (
            RecBlock { rows: Rows::Slots { states: s0, controls: c0, modes: m0, obstacles: o0 }, errors: e0 },
            RecBlock { rows: Rows::Slots { states: s1, controls: c1, modes: m1, obstacles: o1 }, errors: e1 },
        )
    }

    fn slots(&mut self, i: usize) -> RecordSlots<'_, 'a> {
        RecordSlots { rows: &mut self.rows, i, error: &mut self.errors[i] }
    }
}

/// A contiguous block of followers (whole packs) with their rows of the minimum-level metric
/// (`m` per follower) and, at a recorded step, their recording slots: the unit of work that
/// [`run_followers`] splits between threads.
struct Block<'a> {
    packs: &'a mut [Pack],
    cold: &'a mut [Cold],
    min_level: &'a mut [f64],
    rec: Option<RecBlock<'a>>,
}

impl Block<'_> {
    /// Splits after `k` packs (for parallel stepping).
    #[cfg(feature = "parallel")]
    fn split_at(self, k: usize, m: usize) -> (Self, Self) {
        let n = (k * W).min(self.cold.len());
        let (p0, p1) = self.packs.split_at_mut(k);
        let (c0, c1) = self.cold.split_at_mut(n);
        let (l0, l1) = self.min_level.split_at_mut(n * m);
        let (r0, r1) = match self.rec {
            Some(r) => {
                let (a, b) = r.split_at(n);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        (Block { packs: p0, cold: c0, min_level: l0, rec: r0 }, Block { packs: p1, cold: c1, min_level: l1, rec: r1 })
    }
}

#[inline]
fn reference_terms(kin: &Kinematics) -> (Vector4<f64>, Vector4<f64>, Vector2<f64>) {
    (
        Vector4::new(kin.pos.x, kin.pos.y, kin.vel.x, kin.vel.y),
        Vector4::new(kin.vel.x, kin.vel.y, kin.acc.x, kin.acc.y),
        kin.acc,
    )
}

/// The control of eq 11 for state `x` tracking the reference kinematics `kin`.
#[inline(always)]
pub(crate) fn control_for(ctrl: &FormationController, x: &Vector4<f64>, kin: &Kinematics) -> Vector2<f64> {
    let (p, pd, ue) = reference_terms(kin);
    ctrl.control(x, &p, &pd, &ue)
}

/// The double integrator's `η̇ = [ẋ, ẏ, u]`.
#[inline(always)]
fn deriv(x: &Vector4<f64>, u: &Vector2<f64>) -> Vector4<f64> {
    Vector4::new(x[2], x[3], u.x, u.y)
}

/// The four stage controls of one classical RK4 step of the double integrator from `x1`
/// under eq 11 tracking the stage references `kins` ([`reference_stages`]), and the stage
/// slopes `k = [ẋ, ẏ, u]`: the simulator's step ([`Lane::integrate`]) and the onboard
/// controller's mean hold ([`crate::onboard::Hold::Mean`]).
#[inline(always)]
pub(crate) fn rk4_stages(
    ctrl: &FormationController,
    x1: &Vector4<f64>,
    kins: &[Kinematics; 4],
    dt: f64,
) -> ([Vector2<f64>; 4], [Vector4<f64>; 4]) {
    let h2 = 0.5 * dt;
    let u1 = control_for(ctrl, x1, &kins[0]);
    let k1 = deriv(x1, &u1);
    let x2 = x1 + h2 * k1;
    let u2 = control_for(ctrl, &x2, &kins[1]);
    let k2 = deriv(&x2, &u2);
    let x3 = x1 + h2 * k2;
    let u3 = control_for(ctrl, &x3, &kins[2]);
    let k3 = deriv(&x3, &u3);
    let x4 = x1 + dt * k3;
    let u4 = control_for(ctrl, &x4, &kins[3]);
    let k4 = deriv(&x4, &u4);
    ([u1, u2, u3, u4], [k1, k2, k3, k4])
}

/// Whether [`Supervisor::supervise`] can do nothing for a vehicle at `pos` whose kinematics
/// one step earlier were `prev`, so that a caller may skip it: the supervisor is quiescent
/// ([`Supervisor::is_quiescent`]) and its detection query (the broad phase at `pos` with the
/// last step's length, which [`ObstacleField::step_is_clear`] over that step answers from one
/// cell) would visit no obstacle. With no last step only an empty field qualifies.
#[inline]
pub(crate) fn supervision_is_idle(
    sup: &Supervisor,
    field: &ObstacleField,
    prev: Option<&Kinematics>,
    pos: &Vector2<f64>,
) -> bool {
    sup.is_quiescent() && (field.is_empty() || prev.is_some_and(|p| field.step_is_clear(&p.pos, pos)))
}

impl Lane {
    /// The formation target (eq 28) at RK4 stage `k` of the current step.
    #[inline]
    fn nominal(&self, ls: &LeaderStep, k: usize) -> Kinematics {
        ls.target(k, self.offset)
    }

    /// Runs the switching rules at the start of the step.
    #[inline]
    fn supervise(&self, c: &mut Cold, cx: &StepContext<'_>) {
        self.supervise_planned(c, cx, &());
    }

    /// [`Lane::supervise`] with the plans integrated ahead for this follower.
    #[inline]
    fn supervise_planned(&self, c: &mut Cold, cx: &StepContext<'_>, planned: &impl PlannedEnds) {
        let now = Kinematics::new(Vector2::new(self.x[0], self.x[1]), Vector2::new(self.x[2], self.x[3]), self.acc);
        c.n_events = 0;
        let fut = FormationFuture { ring: cx.ring, base: cx.n, offset: self.offset, planned: cx.planned };
        let events = &mut c.events;
        let n_events = &mut c.n_events;
        let mut emit = |k: EventKind, j: usize| {
            if (*n_events as usize) < events.len() {
                events[*n_events as usize] = (k, j);
                *n_events += 1;
            }
        };
        c.sup.supervise_planned(
            cx.params,
            cx.field,
            Role::Follower,
            cx.n,
            cx.t,
            &now,
            c.prev.as_ref(),
            &fut,
            &mut emit,
            planned,
        );
    }

    /// The final record: the switching rules (when `busy`) and the control at the current
    /// time, no step.
    fn record_final(&self, c: &mut Cold, cx: &StepContext<'_>, busy: bool, rec: Option<RecordSlots<'_, '_>>) {
        if busy {
            self.supervise(c, cx);
        }
        let reference = c.sup.reference(cx.field);
        let (ls, t) = (cx.ls, cx.t);
        let kin1 = match reference {
            Reference::Nominal => self.nominal(ls, 0),
            Reference::Quintic(q) => q.eval(t),
            _ => reference_stages(&reference, t, cx.params.dt, |k| self.nominal(ls, k)).0[0],
        };
        let x1 = self.x;
        let u1 = control_for(cx.controller, &x1, &kin1);
        if let Some(r) = rec {
            r.write(c.sup.mode(), c.sup.obstacle(), &x1, &u1, &self.nominal(ls, 0));
        }
    }

    /// One integrated step of this idle follower alone (its switching rules would do nothing;
    /// a busy follower's run before the step, [`supervise_busy`]): the RK4 step toward its
    /// reference, recording, metrics ([`Lane::integrate`]), no events. Returns whether the
    /// follower is busy at the next step.
    fn step_idle(
        &mut self,
        c: &mut Cold,
        cx: &StepContext<'_>,
        rec: Option<RecordSlots<'_, '_>>,
        lv: &mut Levels<'_>,
        i: usize,
    ) -> bool {
        c.n_events = 0;
        self.integrate(c, cx, rec, lv, i)
    }

    /// The RK4 step toward the reference the supervisor has set, recording, metrics.
    #[inline]
    fn integrate(
        &mut self,
        c: &mut Cold,
        cx: &StepContext<'_>,
        rec: Option<RecordSlots<'_, '_>>,
        lv: &mut Levels<'_>,
        i: usize,
    ) -> bool {
        let dt = cx.params.dt;
        let ls = cx.ls;
        let reference = c.sup.reference(cx.field);
        let (kins, z_next) = reference_stages(&reference, cx.t, dt, |s| self.nominal(ls, s));
        let x1 = self.x;
        let (us, [k1, k2, k3, k4]) = rk4_stages(cx.controller, &x1, &kins, dt);
        let x_new = x1 + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        if let Some(r) = rec {
            r.write(c.sup.mode(), c.sup.obstacle(), &x1, &us[0], &self.nominal(ls, 0));
        }
        self.complete(c, cx, &x1, &us, x_new, z_next, lv, i)
    }

    /// The rest of the step of a busy follower whose lane of the pack's
    /// [`nominal_step`] is exact (`out.ok`), on its nominal target ([`Reference::Nominal`]) or
    /// on the reference of its own that the step was given ([`LaneTargets`]): that step is the
    /// one [`Lane::integrate`] would compute, the same operations in the same order, so it is
    /// taken as it is, with the recording and the closing of [`Lane::complete`]: the next
    /// cycle state `z_next` of [`reference_stages`], and no divergence, the lane being exact.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn integrate_exact(
        &mut self,
        c: &mut Cold,
        cx: &StepContext<'_>,
        out: &NominalStep,
        l: usize,
        z_next: Option<Vector2<f64>>,
        rec: Option<RecordSlots<'_, '_>>,
        lv: &mut Levels<'_>,
        i: usize,
        along: Option<(f64, NearCell)>,
    ) -> bool {
        if let Some(z) = z_next {
            c.sup.set_cycle_state(z);
        }
        let x1 = self.x;
        let u1 = Vector2::new(out.u1[0][l], out.u1[1][l]);
        let u4 = Vector2::new(out.u4[0][l], out.u4[1][l]);
        if let Some(r) = rec {
            r.write(c.sup.mode(), c.sup.obstacle(), &x1, &u1, &self.nominal(cx.ls, 0));
        }
        let x_new = Vector4::new(out.x[0][l], out.x[1][l], out.x[2][l], out.x[3][l]);
        self.peak_sq = out.peak_sq[l];
        self.energy = out.energy[l];
        self.acc = u4;
        self.close(c, cx, &x1, &u1, x_new, &u4, lv, i, along)
    }

    /// Closes an integrated step from `x1` to `x_new` with stage controls `us`: the cycle
    /// state, the metrics, the divergence check and the minimum levels over the step. Returns
    /// whether the follower is busy at the next step.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn complete(
        &mut self,
        c: &mut Cold,
        cx: &StepContext<'_>,
        x1: &Vector4<f64>,
        us: &[Vector2<f64>; 4],
        x_new: Vector4<f64>,
        z_next: Option<Vector2<f64>>,
        lv: &mut Levels<'_>,
        i: usize,
    ) -> bool {
        let dt = cx.params.dt;
        let t = cx.t;
        let [u1, u2, u3, u4] = *us;
        if let Some(z) = z_next {
            c.sup.set_cycle_state(z);
        }
        self.peak_sq = self.peak_sq.max(u1.norm_squared());
        self.energy +=
            (dt / 6.0) * (u1.norm_squared() + 2.0 * u2.norm_squared() + 2.0 * u3.norm_squared() + u4.norm_squared());
        self.acc = u4;
        // Divergence: report the first offending component.
        if let Some((name, v)) = state_divergence(&x_new) {
            c.diverged = Some((t + dt, name, v));
            return true;
        }
        for v in us.iter().flat_map(|u| u.iter()) {
            if !v.is_finite() {
                c.diverged = Some((t, "control", *v));
                return true;
            }
        }
        self.close(c, cx, x1, &u1, x_new, &u4, lv, i, None)
    }

    /// The end of every integrated step from `x1` (control `u1`) to `x_new` (`u4`): the
    /// minimum levels over the step, the kinematics kept for the next step's detection, the
    /// new state. Returns whether the follower is busy at the next step.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn close(
        &mut self,
        c: &mut Cold,
        cx: &StepContext<'_>,
        x1: &Vector4<f64>,
        u1: &Vector2<f64>,
        x_new: Vector4<f64>,
        u4: &Vector2<f64>,
        lv: &mut Levels<'_>,
        i: usize,
        along: Option<(f64, NearCell)>,
    ) -> bool {
        let a = Kinematics::new(Vector2::new(x1[0], x1[1]), Vector2::new(x1[2], x1[3]), *u1);
        let b = Kinematics::new(Vector2::new(x_new[0], x_new[1]), Vector2::new(x_new[2], x_new[3]), *u4);
        let busy = !cx.field.is_empty() && {
            let (len, cell) = along.unwrap_or_else(|| ((b.pos - a.pos).norm(), NearCell::default()));
            level_along(cx, cell, &a, &b, len, lv, i, &c.sup)
        };
        c.prev = Some(a);
        self.x = x_new;
        busy || c.diverged.is_some() || !c.sup.is_quiescent()
    }
}

/// The length `|b − a|` of each lane's step from `a` to `b` (positions lane by lane), as
/// [`level_along`] takes it: nalgebra's `(b − a).norm()`, `√(dx² + dy²)`, for all lanes in one
/// loop (the square root off each lane's chain of dependencies).
#[inline(always)]
fn step_lengths(a: [&[f64; W]; 2], b: [&[f64; W]; 2]) -> [f64; W] {
    std::array::from_fn(|l| step_length(a[0][l], a[1][l], b[0][l], b[1][l]))
}

/// Lane `l`'s step length from `a` to `b` (positions lane by lane, [`step_length`]): in a
/// `wide` pack from all its lanes' lengths, computed into `lens` at the first lane that needs
/// one ([`step_lengths`]); in a narrow one on its own (a pack's square roots cost more than
/// its few lanes').
#[inline(always)]
fn lane_length(lens: &mut Option<[f64; W]>, wide: bool, a: [&[f64; W]; 2], b: [&[f64; W]; 2], l: usize) -> f64 {
    if wide {
        lens.get_or_insert_with(|| step_lengths(a, b))[l]
    } else {
        step_length(a[0][l], a[1][l], b[0][l], b[1][l])
    }
}

/// One step's length `|b − a|` from `a = (ax, ay)` to `b = (bx, by)`, as nalgebra's
/// `(b − a).norm()` computes it: `√(dx² + dy²)` ([`step_lengths`] lane by lane).
#[inline(always)]
fn step_length(ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    (dx * dx + dy * dy).sqrt()
}

/// The minimum level of every nearby obstacle over follower `i`'s step `a → b` (to be folded
/// into its row of `lv`, [`Levels`]), and whether the broad phase finds an obstacle near `b`
/// within the step's length: the query [`Supervisor::supervise`]'s detection makes at the next
/// step. `cell` is the broad phase's cell of `a.pos` when the caller has looked it up, else
/// empty ([`NearCell`]); `len` is the step's length `(b.pos − a.pos).norm()`.
///
/// `sup`: the follower's supervisor. Where its switching rules may detect an obstacle at the
/// next step ([`Supervisor::may_detect`]), the levels that will be detected (below the safety
/// level) request the plan's cycle solution ([`PlanAhead::request`]).
#[allow(clippy::too_many_arguments)]
#[inline]
fn level_along(
    cx: &StepContext<'_>,
    cell: NearCell,
    a: &Kinematics,
    b: &Kinematics,
    len: f64,
    lv: &mut Levels<'_>,
    i: usize,
    sup: &Supervisor,
) -> bool {
    let dt = cx.params.dt;
    let (m, row) = (lv.m, i * lv.m);
    if lv.direct {
        let row = &mut lv.levels[row..row + m];
        return cx.field.for_each_near_step_in(cell, &a.pos, &b.pos, len, |j, obs| {
            fold_level(row, j, hermite_min_level(obs.ellipse(), a, b, dt));
        });
    }
    let ahead = (lv.plans.is_some() && sup.may_detect(cx.params.cfg.policy == Policy::Guarded)).then_some(i);
    cx.field.for_each_near_step_in(cell, &a.pos, &b.pos, len, |j, obs| {
        // (Into the slot `fold_level` folds into.)
        if lv.batch.push(j, obs.ellipse(), a, b, row + level_column(m, j), ahead) {
            lv.batch.flush(cx.params, cx.field, lv.levels, lv.plans.as_deref_mut());
        }
    })
}

/// Folds the level `l` of obstacle `j` into a vehicle's row of [`Metrics::min_level`]
/// ([`level_column`], [`fold_min`]).
#[inline]
fn fold_level(row: &mut [f64], j: usize, l: f64) {
    fold_min(&mut row[level_column(row.len(), j)], l);
}

/// The column of obstacle `j` in a row of `m` columns of [`Metrics::min_level`]: `j` when the
/// row has one per obstacle, its only column otherwise.
#[inline]
fn level_column(m: usize, j: usize) -> usize {
    if m > 1 {
        j
    } else {
        0
    }
}

/// [`NominalStep::copy_live_into`] of a full pack: its results into the pack, a row (one
/// quantity of all [`W`] lanes, 192 bytes) at a time, which the compiler copies with the
/// instruction set's widest registers in line where it may (a libc `memcpy` call per array
/// was 3 % of a step among 1,000 obstacles).
#[inline(always)]
fn copy_rows(out: &NominalStep, pack: &mut Pack) {
    for (to, from) in pack.x.iter_mut().zip(&out.x) {
        *to = *from;
    }
    for (to, from) in pack.acc.iter_mut().zip(&out.u4) {
        *to = *from;
    }
    pack.peak_sq = out.peak_sq;
    pack.energy = out.energy;
}

/// [`copy_rows`] compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn copy_rows_avx512(out: &NominalStep, pack: &mut Pack) {
    copy_rows(out, pack)
}

/// [`copy_rows`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn copy_rows_avx2(out: &NominalStep, pack: &mut Pack) {
    copy_rows(out, pack)
}

/// Each lane's own stage targets for [`nominal_step`], where some lane of the pack tracks a
/// reference of its own (a cycle, a quintic, a blend: [`reference_stages`]) rather than its
/// nominal formation target: in a pack of at most [`PER_LANE_MAX`] lanes the vector step then
/// takes that lane too, its RK4 step beside the others' instead of after them, one at a time.
/// A lane's target at stage `k` is
/// `stages[k][0..2] + off` for the position and `stages[k][2..6]` for the velocity and the
/// acceleration, as [`nominal_step`] forms the nominal one from the leader's stage and the
/// formation offset (the same addition, so the same bits). A lane with a reference of its own
/// has `off = −0`, which adds nothing to any `f64` (−0 included).
///
/// `N` is the number of lanes held: [`PER_LANE_MAX`] for a pack's own step (a wider vector's
/// load of them would panic, never read past them), [`W`] for the dense pack of
/// [`Gather`].
#[derive(Debug, Clone, Copy)]
struct LaneTargets<const N: usize = PER_LANE_MAX> {
    /// `[x, y, ẋ, ẏ, ẍ, ÿ]` of each RK4 stage, lane by lane.
    stages: [[[f64; N]; 6]; 4],
    /// The offset added to the stage's position.
    off: [[f64; N]; 2],
    /// The next cycle state ([`reference_stages`]) of a lane given its own targets: set for
    /// every such lane, read for no other.
    z_next: [Option<Vector2<f64>>; N],
}

impl<const N: usize> Default for LaneTargets<N> {
    fn default() -> Self {
        LaneTargets { stages: [[[0.0; N]; 6]; 4], off: [[0.0; N]; 2], z_next: [None; N] }
    }
}

impl<const N: usize> LaneTargets<N> {
    /// Lane `l`'s nominal targets: the leader's stages `ls`, the formation offset `off`.
    #[inline]
    fn set_nominal(&mut self, l: usize, ls: &LeaderStep, off: (f64, f64)) {
        self.set(l, &ls.stages, off);
    }

    /// Lane `l`'s targets: `kins` at the four stages, `off` added to their positions.
    #[inline]
    fn set(&mut self, l: usize, kins: &[Kinematics; 4], off: (f64, f64)) {
        for (st, k) in self.stages.iter_mut().zip(kins) {
            for (a, v) in st.iter_mut().zip([k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y]) {
                a[l] = v;
            }
        }
        self.off[0][l] = off.0;
        self.off[1][l] = off.1;
    }
}

/// The largest pack whose lanes on references of their own join its vector step
/// ([`LaneTargets`]): one `f64x2`, a single dependency chain, which the scalar step of such a
/// lane after it would double. A fuller pack gives such lanes to [`Gather`] (or, in a step
/// that records, steps them one at a time after its vector step). Measured on a Zen 5 EPYC
/// with AVX-512, side by side against the scalar steps: the paper preset's pack of two 5–9 %
/// faster with the joined step; a pack of ten (the loop form, q = 10 among 10 obstacles)
/// 15 % slower (9.4 against 8.2 ms), and packs of 24 (q = 10,000 among 1,000 obstacles, the
/// AVX-512 form) 5–9 % slower (114–116 against 106–109 ms), with every lane of the pack given
/// targets.
const PER_LANE_MAX: usize = 2;

// Only the vector form takes extras (`nominal_step_vectors`; the loop form for 3–16 lanes
// ignores them): a larger bound would step a given lane toward its nominal target.
const _: () = assert!(PER_LANE_MAX <= 2);

/// What a pack's vector step ([`nominal_step`]) may be given besides the leader's stages,
/// with its `X`: its lanes' own targets, and the leader's path to sample in its shadow.
struct Extras<'a, 'b, const N: usize = PER_LANE_MAX> {
    targets: Option<&'a LaneTargets<N>>,
    ahead: Option<&'a mut PathAhead<'b>>,
}

/// [`step_pack`]'s scratch: the vector step's results, its lanes' own targets, the
/// avoiding followers of wide packs gathered for a dense step, and the pairs of steps and
/// obstacles whose minimum levels are computed together.
#[derive(Debug, Clone, Default)]
struct Scratch {
    step: NominalStep,
    targets: LaneTargets,
    /// Built with the scratch where lanes may be gathered ([`Scratch::new`]: a step
    /// allocates nothing; without one, the lanes are stepped one at a time, the same bits).
    /// (Boxed: 24 KB that every move of the simulation copied, a run of a few steps at that.)
    gather: Option<Box<Gather>>,
    levels: LevelBatch,
    /// The cycle solutions of the next step's transitions in, integrated ahead
    /// ([`crate::plan_ahead`]): only in the scratch kept from step to step (sequential
    /// stepping), where the next step finds them. (Boxed: 60 KB that a move of the
    /// simulation would copy.)
    plans: Option<Box<PlanAhead>>,
}

impl Scratch {
    /// A scratch, with a [`Gather`] where `gathers`: a formation of wide packs (more than
    /// [`PER_LANE_MAX`] followers) among obstacles, the only one whose steps gather lanes.
    fn new(gathers: bool) -> Self {
        Scratch { gather: gathers.then(|| Box::new(Gather::new())), ..Scratch::default() }
    }
}

/// Where [`level_along`] puts a step's minimum levels: into `levels` (a block's rows of
/// [`Metrics::min_level`], `m` columns each), each row's in the order they come. In a wide
/// pack the pairs of the step and each nearby obstacle go into `batch`, whose levels are
/// folded when it is full and when the block's step ends ([`LevelBatch::flush`]); in a pack of
/// at most [`PER_LANE_MAX`] lanes (`direct`: the paper's preset, a few pairs a step, fewer
/// than fill a vector) each level is computed and folded at once.
struct Levels<'r> {
    batch: &'r mut LevelBatch,
    levels: &'r mut [f64],
    m: usize,
    direct: bool,
    /// Where the levels of followers that may detect at the next step request their plans.
    plans: Option<&'r mut PlanAhead>,
}

impl<'r> Levels<'r> {
    /// Into `batch` (not `direct`), the plans requested into `plans` where there are any.
    #[inline]
    fn batched(
        batch: &'r mut LevelBatch,
        levels: &'r mut [f64],
        m: usize,
        plans: &'r mut Option<Box<PlanAhead>>,
    ) -> Self {
        Levels { batch, levels, m, direct: false, plans: plans.as_deref_mut() }
    }
}

/// One dense pack of [`Gather`]: lanes gathered from many packs, their references' stage
/// kinematics, and their vector step's results.
#[derive(Debug, Clone, Copy)]
struct GatherPack {
    /// The lanes' states, acceleration estimates, metrics and formation offsets at the step's
    /// start (their `busy` and `slow` bits unused).
    pack: Pack,
    /// Their references' kinematics at the four RK4 stages, offsets −0 ([`LaneTargets`]);
    /// those of the lanes in `cycle.lanes` are filled in just before the step.
    targets: LaneTargets<W>,
    /// The lanes on a limit cycle, whose stages are computed together ([`CycleLanes`]).
    cycle: CycleLanes,
    out: NominalStep,
}

/// The lanes of a [`GatherPack`] on the reference of a limit cycle ([`Reference::Cycle`]),
/// with each one's cycle state and its cycle's numbers ([`CycleParts`]: centre, `Q`, `H`)
/// element by element, so that their stage kinematics ([`reference_stages`]) are computed in
/// one loop over the lanes, which the compiler vectorizes ([`CycleLanes::fill_stages`]).
#[derive(Debug, Clone, Copy, Default)]
struct CycleLanes {
    lanes: LaneBits,
    z: [[f64; W]; 2],
    c: [[f64; W]; 2],
    /// `Q` row by row: `q₀₀, q₀₁, q₁₀, q₁₁`.
    q: [[f64; W]; 4],
    /// `H` row by row.
    h: [[f64; W]; 4],
}

impl CycleLanes {
    /// Lane `g` on the cycle `cycle` from state `z`.
    #[inline]
    fn set(&mut self, g: usize, z: Vector2<f64>, cycle: &LimitCycle) {
        let parts = CycleParts::of(cycle);
        (self.z[0][g], self.z[1][g]) = (z.x, z.y);
        for (a, v) in self.c.iter_mut().zip(parts.c) {
            a[g] = v;
        }
        for ((qi, hi), (q, h)) in self.q.iter_mut().zip(&mut self.h).zip(parts.q.into_iter().zip(parts.h)) {
            (qi[g], hi[g]) = (q, h);
        }
        self.lanes |= 1 << g;
    }

    /// Lane `g`'s cycle.
    #[inline(always)]
    fn parts(&self, g: usize) -> CycleParts {
        CycleParts {
            c: [self.c[0][g], self.c[1][g]],
            q: [self.q[0][g], self.q[1][g], self.q[2][g], self.q[3][g]],
            h: [self.h[0][g], self.h[1][g], self.h[2][g], self.h[3][g]],
        }
    }

    /// The stage kinematics and next cycle state of every lane in `self.lanes` into `targets`
    /// (`stages`, `z_next`), on the instruction set of [`crate::lanes::isa`].
    #[inline(never)]
    fn fill_stages(&mut self, dt: f64, targets: &mut LaneTargets<W>) {
        match crate::lanes::isa() {
            // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
            // feature `cycle_stages_avx512` is compiled for.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            Isa::Avx512 => unsafe { cycle_stages_avx512(self, dt, targets) },
            // SAFETY: as above, with AVX2.
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            Isa::Avx2 => unsafe { cycle_stages_avx2(self, dt, targets) },
            _ => cycle_stages(self, dt, targets),
        }
        self.lanes = 0;
    }
}

/// [`CycleLanes::fill_stages`]'s loop: every lane's [`CycleParts::rk4_stages`] (what
/// [`reference_stages`] computes for [`Reference::Cycle`]), the result kept where the lane is
/// in `lanes` (a select, no branch).
#[inline(always)]
fn cycle_stages(cy: &CycleLanes, dt: f64, targets: &mut LaneTargets<W>) {
    for g in 0..W {
        let keep = cy.lanes >> g & 1 != 0;
        let (stages, z_next) = cy.parts(g).rk4_stages([cy.z[0][g], cy.z[1][g]], dt);
        for (st, c) in targets.stages.iter_mut().zip(stages) {
            for (a, v) in st.iter_mut().zip(c) {
                a[g] = if keep { v } else { a[g] };
            }
        }
        if keep {
            targets.z_next[g] = Some(Vector2::new(z_next[0], z_next[1]));
        }
    }
}

/// [`cycle_stages`] compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn cycle_stages_avx512(cy: &CycleLanes, dt: f64, targets: &mut LaneTargets<W>) {
    cycle_stages(cy, dt, targets)
}

/// [`cycle_stages`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cycle_stages_avx2(cy: &CycleLanes, dt: f64, targets: &mut LaneTargets<W>) {
    cycle_stages(cy, dt, targets)
}

/// The followers of a step's wide packs (more than [`PER_LANE_MAX`] lanes) that the supervisor
/// sets on a reference of their own (a cycle, a quintic, a blend), gathered out of their packs
/// so that [`W`] of them take one vector step together ([`nominal_step_vectors`] with each
/// lane's own targets) instead of one scalar RK4 step each ([`Lane::integrate`]) after their
/// packs' steps: in a pack of 24 with one or two such lanes, their step is a second, scalar
/// latency chain after the pack's, and giving the whole pack per-lane targets instead cost
/// more than it saved (`PER_LANE_MAX`). A lane's step is the same operations in the same
/// order either way (the vector step toward its own targets is [`Lane::integrate`]'s,
/// [`Lane::integrate_exact`]), so results do not depend on which packs its step shares.
///
/// Two dense packs form a ring of `2·W` slots (`start` the first held, `n` held): a pack's
/// step adds at most `W` lanes, and [`run_sequential`] steps the oldest dense pack whenever
/// `W` are held. Only steps that record nothing gather (a recorded step appends each
/// follower's row in index order as it goes).
#[derive(Debug, Clone, Copy)]
struct Gather {
    start: usize,
    n: usize,
    /// Lanes gathered so far, in every step (for the tests).
    pushed: u64,
    /// Slot `s`'s follower: its pack in the block and its lane there.
    from: [(u32, u8); 2 * W],
    halves: [GatherPack; 2],
}

impl Gather {
    fn new() -> Self {
        let targets = LaneTargets::<W> { off: [[-0.0; W]; 2], ..Default::default() };
        let half =
            GatherPack { pack: Pack::default(), targets, cycle: CycleLanes::default(), out: NominalStep::default() };
        Gather { start: 0, n: 0, pushed: 0, from: [(0, 0); 2 * W], halves: [half; 2] }
    }

    /// Adds follower `f` (lane `l` of pack `p`) on `reference` (its own, not nominal), with
    /// its reference's stage kinematics and next cycle state ([`reference_stages`]), computed
    /// here. (A follower on a limit cycle goes in by [`Gather::push_cycle`] instead, whose
    /// stages are computed with the other cycle lanes' just before the step, [`CycleLanes`]:
    /// the same bits.) At most `2·W` are held.
    #[inline]
    fn push(&mut self, p: usize, l: usize, f: &Lane, reference: &Reference, cx: &StepContext<'_>) {
        let (h, g) = self.slot_for(p, l, f);
        let (kins, z) = reference_stages(reference, cx.t, cx.params.dt, |k| f.nominal(cx.ls, k));
        h.targets.set(g, &kins, (-0.0, -0.0));
        h.targets.z_next[g] = z;
    }

    /// [`Gather::push`] of a lane on a limit cycle ([`Reference::Cycle`]: cycle state `z`).
    #[inline]
    fn push_cycle(&mut self, p: usize, l: usize, f: &Lane, z: Vector2<f64>, cycle: &LimitCycle) {
        let (h, g) = self.slot_for(p, l, f);
        h.cycle.set(g, z, cycle);
    }

    /// The next slot, given to lane `l` of pack `p` (state `f`): its dense pack and lane.
    #[inline]
    fn slot_for(&mut self, p: usize, l: usize, f: &Lane) -> (&mut GatherPack, usize) {
        debug_assert!(self.n < 2 * W);
        let s = (self.start + self.n) % (2 * W);
        self.from[s] = (p as u32, l as u8);
        self.n += 1;
        self.pushed += 1;
        let (h, g) = (&mut self.halves[s / W], s % W);
        h.pack.set_lane(g, f);
        (h, g)
    }

    /// Steps the oldest dense pack (its first `min(n, W)` lanes) and completes each of its
    /// followers' steps into its own pack, cold record and row of minimum levels, as
    /// [`step_pack`] would have.
    fn step_oldest(&mut self, packs: &mut [Pack], cold: &mut [Cold], lv: &mut Levels<'_>, cx: &StepContext<'_>) {
        let k = self.n.min(W);
        let half = &mut self.halves[self.start / W];
        if half.cycle.lanes != 0 {
            half.cycle.fill_stages(cx.params.dt, &mut half.targets);
        }
        gathered_step(half, k, cx);
        let (a, b) = ([&half.pack.x[0], &half.pack.x[1]], [&half.out.x[0], &half.out.x[1]]);
        let lens = step_lengths(a, b);
        // Their cells for [`level_along`], looked up together.
        let mut cells = [NearCell::default(); W];
        if !cx.field.is_empty() {
            cx.field.short_step_cells(a, b, half.out.ok & ((1u64 << k) - 1) as LaneBits, &mut cells);
        }
        for (g, &len) in lens.iter().enumerate().take(k) {
            let (p, l) = self.from[self.start + g];
            let (p, l) = (p as usize, l as usize);
            let i = p * W + l;
            let c = &mut cold[i];
            let mut f = half.pack.lane(g);
            let b = if half.out.ok >> g & 1 != 0 {
                f.integrate_exact(c, cx, &half.out, g, half.targets.z_next[g], None, lv, i, Some((len, cells[g])))
            } else {
                // (Not on the controller's fast path, or diverged: the scalar step handles both.)
                f.integrate(c, cx, None, lv, i)
            };
            packs[p].set_lane(l, &f);
            packs[p].busy |= LaneBits::from(b) << l;
        }
        self.start = (self.start + W) % (2 * W);
        self.n -= k;
    }
}

/// The vector step of `k` gathered lanes toward their own targets ([`Gather`]).
#[inline(never)]
fn gathered_step(half: &mut GatherPack, k: usize, cx: &StepContext<'_>) {
    match crate::lanes::isa() {
        // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
        // feature `gathered_step_avx512` is compiled for.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx512 => unsafe { gathered_step_avx512(half, k, cx) },
        // SAFETY: as above, with AVX2.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx2 => unsafe { gathered_step_avx2(half, k, cx) },
        _ => gathered_step_lanes(half, k, cx),
    }
}

/// [`gathered_step`] in vectors `L`, `C` chains ([`nominal_step_vectors`] with each lane's
/// own targets).
#[inline(always)]
fn gathered_step_in<L: LaneVector, const C: usize>(half: &mut GatherPack, k: usize, cx: &StepContext<'_>) {
    let GatherPack { pack, targets, out, .. } = half;
    let mut extras = Extras { targets: Some(&*targets), ahead: None };
    let (ls, ctrl, dt) = (cx.ls, cx.controller, cx.params.dt);
    nominal_step_vectors::<L, C, false, true, W>(pack, k, ls, Some(&mut extras), ctrl, dt, out)
}

/// [`gathered_step`] in [`Lanes`]: one chain up to four lanes, two beyond.
#[inline(always)]
fn gathered_step_lanes(half: &mut GatherPack, k: usize, cx: &StepContext<'_>) {
    if k <= LANES {
        gathered_step_in::<Lanes, 1>(half, k, cx)
    } else {
        gathered_step_in::<Lanes, 2>(half, k, cx)
    }
}

/// [`gathered_step`] in AVX-512 registers: one chain of eight lanes, two or three.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn gathered_step_avx512(half: &mut GatherPack, k: usize, cx: &StepContext<'_>) {
    use crate::zmm::Zmm;
    match k {
        ..=8 => gathered_step_in::<Zmm, 1>(half, k, cx),
        9..=16 => gathered_step_in::<Zmm, 2>(half, k, cx),
        _ => gathered_step_in::<Zmm, 3>(half, k, cx),
    }
}

/// [`gathered_step`] with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gathered_step_avx2(half: &mut GatherPack, k: usize, cx: &StepContext<'_>) {
    gathered_step_lanes(half, k, cx)
}

/// What [`nominal_step`] computes for each lane of a pack.
#[derive(Debug, Clone, Copy, Default)]
struct NominalStep {
    /// The state after the step.
    x: [[f64; W]; 4],
    /// The stage-1 control (the control at the step's start).
    u1: [[f64; W]; 2],
    /// The stage-4 control (the acceleration estimate at the step's end).
    u4: [[f64; W]; 2],
    peak_sq: [f64; W],
    energy: [f64; W],
    /// Lanes (bit `l`) whose step is exact and good: every control on
    /// [`FormationController::control`]'s fast path, nothing diverged. The others are
    /// stepped again one at a time, which handles both.
    ok: LaneBits,
}

impl NominalStep {
    /// Lane `l` of a follower stepped one at a time: its state, acceleration estimate and
    /// metrics after the step (the lane of [`Pack`] that [`NominalStep::copy_live_into`]
    /// writes; its offset does not change).
    #[inline]
    fn set_lane(&mut self, l: usize, f: &Lane) {
        for k in 0..4 {
            self.x[k][l] = f.x[k];
        }
        self.u4[0][l] = f.acc.x;
        self.u4[1][l] = f.acc.y;
        self.peak_sq[l] = f.peak_sq;
        self.energy[l] = f.energy;
    }

    /// The first `live` lanes' state, acceleration estimate (`u4`) and metrics into `pack`:
    /// whole arrays for a full pack, lane by lane for a short one (the paper preset's pack of
    /// two: a copy of every array cost about 2 M instructions per run more, one slice per
    /// array 0.9 M).
    #[inline]
    fn copy_live_into(&self, pack: &mut Pack, live: usize) {
        if live == W {
            match crate::lanes::isa() {
                // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
                // feature `copy_rows_avx512` is compiled for.
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                Isa::Avx512 => unsafe { copy_rows_avx512(self, pack) },
                // SAFETY: as above, with AVX2.
                #[cfg(target_arch = "x86_64")]
                #[allow(unsafe_code)]
                Isa::Avx2 => unsafe { copy_rows_avx2(self, pack) },
                _ => copy_rows(self, pack),
            }
        } else {
            for l in 0..live.min(W) {
                for k in 0..4 {
                    pack.x[k][l] = self.x[k][l];
                }
                pack.acc[0][l] = self.u4[0][l];
                pack.acc[1][l] = self.u4[1][l];
                pack.peak_sq[l] = self.peak_sq[l];
                pack.energy[l] = self.energy[l];
            }
        }
    }
}

/// [`nominal_step`] in vectors `L` of [`LaneVector::N`] lanes, `C` vectors (independent
/// dependency chains) per pass: the first `n` lanes (rounded up to a multiple of `C·N`),
/// `C·N` at a time ([`FormationController::control_lanes`]). Each RK4 stage runs chain after
/// chain, so that in program order one chain's square root and division are followed by the
/// other chains' work, which the processor overlaps with them. With `IN_PLACE` the exact
/// lanes' results (state, acceleration estimate, peak, energy) go straight into `pack`, the
/// other lanes left as they were ([`nominal_step_in_place`]); `out` has only `ok` and scratch.
/// With `X`, each lane given its own targets (`extras.targets`) is stepped toward them, and
/// the leader's path is sampled between stages 1–2 and 2–3 (`extras.ahead`); without, the
/// step is compiled as if neither existed.
#[inline(always)]
fn nominal_step_vectors<L: LaneVector, const C: usize, const IN_PLACE: bool, const X: bool, const N: usize>(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    extras: Option<&mut Extras<'_, '_, N>>,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    // Nested functions, not closures: on the AVX-512 path (`crate::zmm`) every function between
    // the intrinsics and `nominal_step_avx512` must inline, and closures here did not.
    #[inline(always)]
    fn splat6<L: LaneVector>(s: [f64; 6]) -> [L; 6] {
        [L::splat(s[0]), L::splat(s[1]), L::splat(s[2]), L::splat(s[3]), L::splat(s[4]), L::splat(s[5])]
    }
    /// One stage for every chain: its control, the RK4 slope `k = [ẋ, ẏ, u_x, u_y]`, and the
    /// chain's flag folded into `ok`.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn stage_all<L: LaneVector, const C: usize>(
        ctrl: &FormationController,
        s: [&[L; 6]; C],
        x: &[[L; 4]; C],
        off: &[[L; 2]; C],
        ok: &mut [L::Mask; C],
    ) -> ([[L; 2]; C], [[L; 4]; C]) {
        let z = L::splat(0.0);
        let (mut u, mut k) = ([[z; 2]; C], [[z; 4]; C]);
        for c in 0..C {
            let ([ox, oy], s) = (off[c], s[c]);
            let p = [s[0] + ox, s[1] + oy, s[2], s[3]];
            let (uc, okc) = ctrl.control_lanes_consistent(x[c], p, [s[4], s[5]]);
            (u[c], ok[c]) = (uc, ok[c] & okc);
            k[c] = [x[c][2], x[c][3], uc[0], uc[1]];
        }
        (u, k)
    }
    /// `x1 + h·k` for every chain.
    #[inline(always)]
    fn advance_all<L: LaneVector, const C: usize>(x1: &[[L; 4]; C], h: L, k: &[[L; 4]; C]) -> [[L; 4]; C] {
        let mut x = *x1;
        for c in 0..C {
            for i in 0..4 {
                x[c][i] = x1[c][i] + h * k[c][i];
            }
        }
        x
    }
    #[inline(always)]
    fn sq<L: LaneVector>(u: [L; 2]) -> L {
        u[0] * u[0] + u[1] * u[1]
    }
    /// Each chain's stage targets: the leader's `shared`, or with `per_lane` the chain's own.
    #[inline(always)]
    fn chains<'a, L: LaneVector, const C: usize>(
        shared: &'a [L; 6],
        own: &'a [[L; 6]; C],
        per_lane: bool,
    ) -> [&'a [L; 6]; C] {
        let mut r = [shared; C];
        if per_lane {
            for (r, o) in r.iter_mut().zip(own) {
                *r = o;
            }
        }
        r
    }
    // Without the extras (`X`), the step is compiled as if there were none.
    let (targets, mut ahead) = match extras {
        Some(e) if X => (e.targets, e.ahead.as_deref_mut()),
        _ => (None, None),
    };
    let v = L::N;
    let (h2, dtv, c6) = (L::splat(0.5 * dt), L::splat(dt), L::splat(dt / 6.0));
    let two = L::splat(2.0);
    let [s0, s1, s2, s3] = ls.stages.map(|s| [s.pos.x, s.pos.y, s.vel.x, s.vel.y, s.acc.x, s.acc.y]);
    let st = [splat6::<L>(s0), splat6(s1), splat6(s2), splat6(s3)];
    let lim = DIVERGENCE_LIMIT;
    let z = L::splat(0.0);
    let all = z.le(0.0);
    let mut ok: LaneBits = 0;
    for g in 0..n.div_ceil(C * v).min(W / (C * v)) {
        let o = C * v * g;
        let (mut off, mut x1) = ([[z; 2]; C], [[z; 4]; C]);
        // Each lane's own stage targets, where it has them (`targets`).
        let mut own = [[[z; 6]; C]; 4];
        for c in 0..C {
            let oc = o + c * v;
            off[c] = match targets {
                None => [L::load(&pack.off[0][oc..]), L::load(&pack.off[1][oc..])],
                Some(t) => {
                    for (sk, tk) in own.iter_mut().zip(&t.stages) {
                        for (s, a) in sk[c].iter_mut().zip(tk) {
                            *s = L::load(&a[oc..]);
                        }
                    }
                    [L::load(&t.off[0][oc..]), L::load(&t.off[1][oc..])]
                }
            };
            for (x, a) in x1[c].iter_mut().zip(&pack.x) {
                *x = L::load(&a[oc..]);
            }
        }
        let mut good = [all; C];
        // The sums `k1 + 2·k2 + 2·k3 + k4` (RK4's slopes) and `|u1|² + 2·|u2|² + 2·|u3|² + |u4|²`
        // are accumulated stage by stage (the same operations in the same order), so that few
        // values stay live across the stages.
        let (u1, k1) = stage_all(ctrl, chains(&st[0], &own[0], targets.is_some()), &x1, &off, &mut good);
        if let Some(a) = ahead.as_deref_mut() {
            a.fill(0);
        }
        let (mut acc, mut en) = (k1, [z; C]);
        for c in 0..C {
            let oc = o + c * v;
            en[c] = sq(u1[c]);
            // In a good lane both are finite and not −0, where `maxpd` is `f64::max`.
            L::load(&pack.peak_sq[oc..]).fast_max(en[c]).store(&mut out.peak_sq[oc..]);
            if !IN_PLACE {
                u1[c][0].store(&mut out.u1[0][oc..]);
                u1[c][1].store(&mut out.u1[1][oc..]);
            }
        }
        let (u2, k2) =
            stage_all(ctrl, chains(&st[1], &own[1], targets.is_some()), &advance_all(&x1, h2, &k1), &off, &mut good);
        if let Some(a) = ahead.as_deref_mut() {
            a.fill(1);
        }
        for c in 0..C {
            for i in 0..4 {
                acc[c][i] = acc[c][i] + two * k2[c][i];
            }
            en[c] = en[c] + two * sq(u2[c]);
        }
        let (u3, k3) =
            stage_all(ctrl, chains(&st[2], &own[2], targets.is_some()), &advance_all(&x1, h2, &k2), &off, &mut good);
        for c in 0..C {
            for i in 0..4 {
                acc[c][i] = acc[c][i] + two * k3[c][i];
            }
            en[c] = en[c] + two * sq(u3[c]);
        }
        let (u4, k4) =
            stage_all(ctrl, chains(&st[3], &own[3], targets.is_some()), &advance_all(&x1, dtv, &k3), &off, &mut good);
        for c in 0..C {
            let oc = o + c * v;
            let mut g = good[c];
            let mut xn = [z; 4];
            for i in 0..4 {
                xn[i] = x1[c][i] + c6 * (acc[c][i] + k4[c][i]);
                // (A non-finite control makes the velocity it is integrated into non-finite.)
                g = g & xn[i].abs().le(lim);
            }
            let energy = L::load(&pack.energy[oc..]) + c6 * (en[c] + sq(u4[c]));
            if IN_PLACE {
                for (x, a) in xn.iter().zip(&mut pack.x) {
                    x.store_where(g, &mut a[oc..]);
                }
                L::load(&out.peak_sq[oc..]).store_where(g, &mut pack.peak_sq[oc..]);
                energy.store_where(g, &mut pack.energy[oc..]);
                u4[c][0].store_where(g, &mut pack.acc[0][oc..]);
                u4[c][1].store_where(g, &mut pack.acc[1][oc..]);
            } else {
                for (x, a) in xn.iter().zip(&mut out.x) {
                    x.store(&mut a[oc..]);
                }
                energy.store(&mut out.energy[oc..]);
                u4[c][0].store(&mut out.u4[0][oc..]);
                u4[c][1].store(&mut out.u4[1][oc..]);
            }
            ok |= (L::bitmask(g) as LaneBits) << oc;
        }
    }
    out.ok = ok;
}

/// [`nominal_step_vectors`] in [`Lanes`] (two SSE2 registers on a baseline x86-64: two
/// interleaved chains), or for at most two lanes in one `f64x2` (a [`Lanes`] would step a
/// second register of padding).
#[inline(never)]
fn nominal_step_portable<const X: bool>(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    extras: Option<&mut Extras<'_, '_>>,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    if n <= 2 {
        return nominal_step_vectors::<wide::f64x2, 1, false, X, PER_LANE_MAX>(pack, n, ls, extras, ctrl, dt, out);
    }
    // (A pack this wide is given no extras: `PER_LANE_MAX`.)
    nominal_step_vectors::<Lanes, 1, false, false, PER_LANE_MAX>(pack, n, ls, None, ctrl, dt, out)
}

/// One RK4 step of the first `n` lanes of `pack` (rounded up to a multiple of the vector width)
/// toward their nominal formation targets (eq 28: the leader's stage kinematics plus the
/// offset), or with `X` toward the lanes' own targets where `extras` has them
/// ([`LaneTargets`]), with eq 11's control at each stage
/// ([`FormationController::control_lanes`]): every operation that [`Lane::integrate`] performs
/// for a follower on that reference, in the same order, so the results are the same bit for
/// bit, on whichever instruction set [`crate::lanes::isa`] picks. With `X` the step also
/// samples the leader's path ahead (`extras.ahead`, [`PathAhead`]). Only a pack of at most
/// [`PER_LANE_MAX`] lanes is given extras (the loop form for wider packs ignores them).
#[inline(never)]
fn nominal_step<const X: bool>(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    extras: Option<&mut Extras<'_, '_>>,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    // Only a pack of at most two lanes is given its lanes' own targets or samples the path
    // ahead (`PER_LANE_MAX`, `step_pack`).
    debug_assert!(!X || n <= PER_LANE_MAX);
    if n > 2 && n <= LANES {
        // One portable vector already holds every lane in two interleaved chains; a wider
        // register would only add a longer dependency chain or wider lanes of padding (and on
        // AVX-512, a lower clock for the scalar work around it: the paper preset ran 10–20 %
        // slower with it, side by side).
        return nominal_step_portable::<X>(pack, n, ls, extras, ctrl, dt, out);
    }
    match crate::lanes::isa() {
        // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
        // feature `nominal_step_avx512` is compiled for.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx512 => unsafe { nominal_step_avx512::<X>(pack, n, ls, extras, ctrl, dt, out) },
        // SAFETY: as above, with AVX2.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Isa::Avx2 => unsafe { nominal_step_avx2::<X>(pack, n, ls, extras, ctrl, dt, out) },
        _ => nominal_step_portable::<X>(pack, n, ls, extras, ctrl, dt, out),
    }
}

/// [`nominal_step`] in eight AVX-512 lanes; at most two lanes in one `f64x2` (VEX-encoded
/// here: no register copies for SSE2's two-operand forms).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn nominal_step_avx512<const X: bool>(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    extras: Option<&mut Extras<'_, '_>>,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    if n <= 2 {
        return nominal_step_vectors::<wide::f64x2, 1, false, X, PER_LANE_MAX>(pack, n, ls, extras, ctrl, dt, out);
    }
    if n > 16 {
        // (A pack this wide is given no extras: `PER_LANE_MAX`.)
        return nominal_step_vectors::<crate::zmm::Zmm, 3, false, false, PER_LANE_MAX>(
            pack, n, ls, None, ctrl, dt, out,
        );
    }
    nominal_step_loop::<8>(pack, n, ls, ctrl, dt, out)
}

/// [`nominal_step`] for a pack whose every lane is idle, with no obstacle and nothing to
/// record, on AVX-512 with more than 16 live lanes: the exact lanes' results are written
/// straight into `pack` (masked stores), the others left as they were, and `out.ok` says
/// which. Returns whether it ran (elsewhere the caller takes [`nominal_step`] and copies the
/// results from `out`: at q = 10,000 those copies took 8 % of the step's time on AVX-512).
#[inline(never)]
fn nominal_step_in_place(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if n > 16 && crate::lanes::isa() == Isa::Avx512 {
        // SAFETY: `isa()` returns `Avx512` only where the processor has AVX-512F, the one
        // feature `nominal_step_avx512_in_place` is compiled for.
        #[allow(unsafe_code)]
        unsafe {
            nominal_step_avx512_in_place(pack, ls, ctrl, dt, out)
        };
        return true;
    }
    let _ = (pack, n, ls, ctrl, dt, out);
    false
}

/// [`nominal_step_in_place`]'s step: three AVX-512 registers per pass, as
/// [`nominal_step_avx512`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn nominal_step_avx512_in_place(
    pack: &mut Pack,
    ls: &LeaderStep,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    nominal_step_vectors::<crate::zmm::Zmm, 3, true, false, PER_LANE_MAX>(pack, W, ls, None, ctrl, dt, out)
}

/// [`nominal_step`] in four AVX2 lanes; at most two lanes as in [`nominal_step_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn nominal_step_avx2<const X: bool>(
    pack: &mut Pack,
    n: usize,
    ls: &LeaderStep,
    extras: Option<&mut Extras<'_, '_>>,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    if n <= 2 {
        return nominal_step_vectors::<wide::f64x2, 1, false, X, PER_LANE_MAX>(pack, n, ls, extras, ctrl, dt, out);
    }
    nominal_step_loop::<4>(pack, n, ls, ctrl, dt, out)
}

/// [`nominal_step`] as a loop over a pack's lanes, each iteration one follower's step in
/// scalars ([`FormationController::control_lane_consistent`]), which the compiler vectorizes `VW` lanes
/// per register (the instruction set of the function it is inlined into: the AVX2 and AVX-512
/// paths). The first `n` lanes are covered by one register's worth, two, or (AVX2) the whole
/// pack, in two interleaved chains where there are two registers' worth or more.
#[inline(always)]
fn nominal_step_loop<const VW: usize>(
    pack: &Pack,
    n: usize,
    ls: &LeaderStep,
    ctrl: &FormationController,
    dt: f64,
    out: &mut NominalStep,
) {
    let st = ls.stages.map(|s| [s.pos.x, s.pos.y, s.vel.x, s.vel.y, s.acc.x, s.acc.y]);
    #[inline(always)]
    fn stage(ctrl: &FormationController, s: &[f64; 6], x: [f64; 4], ox: f64, oy: f64) -> ([f64; 2], bool) {
        ctrl.control_lane_consistent(x, [s[0] + ox, s[1] + oy, s[2], s[3]], [s[4], s[5]])
    }
    #[inline(always)]
    fn step(x: &[f64; 4], h: f64, k: &[f64; 4]) -> [f64; 4] {
        [x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3]]
    }
    /// One stage for every chain: its control and the RK4 slope `k = [ẋ, ẏ, u_x, u_y]`.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn stage_all<const C: usize>(
        ctrl: &FormationController,
        s: &[f64; 6],
        x: [[f64; 4]; C],
        off: &[(f64, f64); C],
        ok: &mut [bool; C],
    ) -> ([[f64; 2]; C], [[f64; 4]; C]) {
        let mut u = [[0.0; 2]; C];
        let mut k = [[0.0; 4]; C];
        for c in 0..C {
            let (uc, okc) = stage(ctrl, s, x[c], off[c].0, off[c].1);
            (u[c], ok[c]) = (uc, ok[c] & okc);
            k[c] = [x[c][2], x[c][3], uc[0], uc[1]];
        }
        (u, k)
    }
    /// `x1 + h·k` for every chain.
    #[inline(always)]
    fn advance_all<const C: usize>(x1: &[[f64; 4]; C], h: f64, k: &[[f64; 4]; C]) -> [[f64; 4]; C] {
        let mut x = [[0.0; 4]; C];
        for c in 0..C {
            x[c] = step(&x1[c], h, &k[c]);
        }
        x
    }
    /// Lanes `ls` (`C` independent chains), stage by stage in turn, so that the instructions
    /// of the chains interleave and the processor overlaps one chain's square root and
    /// division with the others' work.
    #[inline(always)]
    fn lanes<const C: usize>(
        pack: &Pack,
        ls: [usize; C],
        st: &[[f64; 6]; 4],
        ctrl: &FormationController,
        dt: f64,
        out: &mut NominalStep,
        good: &mut [bool; W],
    ) {
        let (h2, c6) = (0.5 * dt, dt / 6.0);
        let lim = DIVERGENCE_LIMIT;
        let mut off = [(0.0, 0.0); C];
        let mut x1 = [[0.0; 4]; C];
        for c in 0..C {
            let l = ls[c];
            off[c] = (pack.off[0][l], pack.off[1][l]);
            x1[c] = [pack.x[0][l], pack.x[1][l], pack.x[2][l], pack.x[3][l]];
        }
        let mut ok = [true; C];
        let (u1, k1) = stage_all(ctrl, &st[0], x1, &off, &mut ok);
        let (u2, k2) = stage_all(ctrl, &st[1], advance_all(&x1, h2, &k1), &off, &mut ok);
        let (u3, k3) = stage_all(ctrl, &st[2], advance_all(&x1, h2, &k2), &off, &mut ok);
        let (u4, k4) = stage_all(ctrl, &st[3], advance_all(&x1, dt, &k3), &off, &mut ok);
        for c in 0..C {
            let l = ls[c];
            let (k1, k2, k3, k4) = (k1[c], k2[c], k3[c], k4[c]);
            let mut g = ok[c];
            for i in 0..4 {
                let xn = x1[c][i] + c6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                out.x[i][l] = xn;
                // (A non-finite control makes the velocity it is integrated into non-finite.)
                g &= xn.abs() <= lim;
            }
            let (u1, u2, u3, u4) = (u1[c], u2[c], u3[c], u4[c]);
            let (n1, n2) = (u1[0] * u1[0] + u1[1] * u1[1], u2[0] * u2[0] + u2[1] * u2[1]);
            let (n3, n4) = (u3[0] * u3[0] + u3[1] * u3[1], u4[0] * u4[0] + u4[1] * u4[1]);
            // In a good lane both are finite and not −0, where `maxpd` is `f64::max`.
            let p = pack.peak_sq[l];
            out.peak_sq[l] = if p > n1 { p } else { n1 };
            out.energy[l] = pack.energy[l] + c6 * (n1 + 2.0 * n2 + 2.0 * n3 + n4);
            out.u1[0][l] = u1[0];
            out.u1[1][l] = u1[1];
            out.u4[0][l] = u4[0];
            out.u4[1][l] = u4[1];
            good[l] = g;
        }
    }
    let mut good = [false; W];
    // Two lanes per iteration, a register's worth (or half the pack) apart: two independent
    // chains, stage by stage in turn (AVX-512, q = 10,000: 37 M follower-steps/s against 27 M
    // for one chain over the pack, side by side).
    if n <= VW {
        for l in 0..VW {
            lanes(pack, [l], &st, ctrl, dt, out, &mut good);
        }
    } else if n <= 2 * VW {
        for l in 0..VW {
            lanes(pack, [l, l + VW], &st, ctrl, dt, out, &mut good);
        }
    } else {
        for l in 0..W / 2 {
            lanes(pack, [l, l + W / 2], &st, ctrl, dt, out, &mut good);
        }
    }
    let mut ok: LaneBits = 0;
    for (l, g) in good.into_iter().enumerate() {
        ok |= LaneBits::from(g) << l;
    }
    out.ok = ok;
}

/// The switching rules of a pack's busy lanes (`busy`, among the first `live`), run before
/// its vector step. Returns the lanes the supervisor sets on a reference of their own; with
/// `targets`, they get that reference's stages there (and their next cycle state in
/// `targets.z_next`), the others their nominal targets when any lane has its own.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn supervise_busy(
    pack: &Pack,
    cold: &mut [Cold],
    cx: &StepContext<'_>,
    busy: LaneBits,
    live: usize,
    mut targets: Option<&mut LaneTargets>,
    mut plans: Option<&mut PlanAhead>,
    base: usize,
) -> LaneBits {
    let (ls, dt) = (cx.ls, cx.params.dt);
    let mut own: LaneBits = 0;
    let mut rest = busy;
    while rest != 0 {
        let l = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let (c, f) = (&mut cold[l], pack.lane(l));
        match plans.as_deref_mut() {
            Some(p) => {
                let view = p.of(base + l);
                f.supervise_planned(c, cx, &view);
                let hits = view.hits();
                p.hits += hits;
            }
            None => f.supervise(c, cx),
        }
        if !c.sup.tracks_own_reference() {
            continue;
        }
        own |= 1 << l;
        if let Some(targets) = targets.as_deref_mut() {
            let reference = c.sup.reference(cx.field);
            let (kins, z) = reference_stages(&reference, cx.t, dt, |k| f.nominal(ls, k));
            targets.set(l, &kins, (-0.0, -0.0));
            targets.z_next[l] = z;
        }
    }
    if let Some(targets) = targets.filter(|_| own != 0) {
        // Every other lane on its nominal target.
        for l in 0..live {
            if own >> l & 1 == 0 {
                targets.set_nominal(l, ls, (pack.off[0][l], pack.off[1][l]));
            }
        }
    }
    own
}

/// Steps every follower of one pack: the idle lanes from [`nominal_step`], the busy ones
/// after their switching rules ([`supervise_busy`]) from it too where their reference is
/// nominal or given to it ([`LaneTargets`]); in a wider pack, a step that records nothing
/// gives the lanes on references of their own to `scratch.gather` where it has one ([`Gather`]: their results
/// and busy bits go into the pack when that steps them, before the step ends); the others
/// (and any lane the vector step could not take exactly) one at a time ([`Lane::integrate`],
/// [`Lane::step_idle`]). `scratch` holds what every lane the step reads, [`nominal_step`]
/// writes first. With `EXTRAS` the step may
/// give lanes their own targets and sample the leader's path ahead (`ahead`, [`PathAhead`],
/// for a pack of at most two lanes); without, it is compiled without either (the blocks of
/// [`Simulation::advance_block`], whose packs have no busy lane at a step's start).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_pack<const EXTRAS: bool>(
    pack: &mut Pack,
    cold: &mut [Cold],
    cx: &StepContext<'_>,
    rec: &mut Option<RecBlock<'_>>,
    base: usize,
    min_level: &mut [f64],
    m: usize,
    scratch: &mut Scratch,
    ahead: Option<&mut PathAhead<'_>>,
) {
    let Scratch { step: out, targets, gather, levels: batch, plans } = scratch;
    let live = cold.len().min(W);
    let ls = cx.ls;
    let dt = cx.params.dt;
    let busy = pack.busy;
    let all = ((1u64 << live) - 1) as LaneBits;
    let idle = busy & all != all;
    // The busy lanes' switching rules first (they read only the state at the step's start):
    // in a pack of at most `PER_LANE_MAX` lanes, and with `EXTRAS` (not in a block of steps,
    // whose packs have no busy lane), a lane the supervisor sets on a reference of its own
    // (`own`) joins the vector step with that reference's stages ([`LaneTargets`]); in a
    // larger pack such lanes are gathered with others ([`Gather`]) or, in a recorded step,
    // stepped one at a time after it.
    let per_lane = EXTRAS && live <= PER_LANE_MAX;
    let own = match busy & all {
        0 => 0,
        b => supervise_busy(pack, cold, cx, b, live, per_lane.then_some(&mut *targets), plans.as_deref_mut(), base),
    };
    let mut lv = Levels { batch, levels: min_level, m, direct: live <= PER_LANE_MAX, plans: plans.as_deref_mut() };
    let vec_own = if per_lane { own } else { 0 };
    // (Gathered only where the step records nothing: a recorded step appends each
    // follower's row in index order.)
    let gathers = EXTRAS && !per_lane && own != 0 && rec.is_none() && gather.is_some();
    // Idle lanes whose step meets no obstacle's reach (`ObstacleField::step_is_clear`: the
    // broad phase would visit nothing, so there is no level to fold and the lane stays idle).
    let mut clear: LaneBits = 0;
    // The cells that test looked up, for the other idle lanes' [`level_along`] (and, in a wide
    // pack, for the busy lanes stepped by the vector step).
    let mut cells = [NearCell::default(); W];
    // The exact lanes' step lengths, for their levels ([`level_along`]), at the first that
    // needs them (in a wide pack; a narrow one's lanes take theirs one by one).
    let mut lens: Option<[f64; W]> = None;
    // The vector step serves the idle lanes, the busy ones that the supervisor leaves on
    // their nominal target (near an obstacle, not avoiding it) and those given a reference of
    // their own (`targets`): it runs unless every lane has its own and was not given it.
    // Every lane idle, no obstacle, nothing to record: where it can, the vector step writes
    // the exact lanes' results into the pack itself.
    let in_place = busy & all == 0
        && rec.is_none()
        && cx.field.is_empty()
        && nominal_step_in_place(pack, live, ls, cx.controller, dt, out);
    // The leader's path is sampled in the shadow of the same packs: one dependency chain
    // ([`PathAhead`]; a wider step has chains enough to overlap).
    let ahead = if per_lane { ahead } else { None };
    if !in_place {
        if vec_own != 0 || ahead.is_some() {
            let mut extras = Extras { targets: (vec_own != 0).then_some(&*targets), ahead };
            nominal_step::<true>(pack, live, ls, Some(&mut extras), cx.controller, dt, out);
        } else if own == all {
            out.ok = 0;
        } else {
            nominal_step::<false>(pack, live, ls, None, cx.controller, dt, out);
        }
    }
    if idle {
        if cx.field.is_empty() {
            clear = all;
        } else {
            // (The busy lanes that the vector step took toward their own reference.)
            let busy_exact = busy & !(own & !vec_own);
            let todo = out.ok & (!busy | busy_exact) & all;
            let short = cx.field.short_step_cells([&pack.x[0], &pack.x[1]], [&out.x[0], &out.x[1]], todo, &mut cells);
            let mut rest = short & !busy;
            while rest != 0 {
                let l = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                let cell = cells[l];
                // (A step far from its cell's obstacles meets none of them either.)
                let far = cell.is_empty() || cx.field.far_from_cell(cell, &Vector2::new(pack.x[0][l], pack.x[1][l]));
                clear |= LaneBits::from(far) << l;
            }
            // The other short steps with their lengths: those that the broad phase of
            // [`level_along`] would find clear (`ObstacleField::step_misses_cell`, the same disc
            // tests) are clear too. (Most of them: an approaching follower is within its
            // obstacle's padded reach for a few dozen steps before it is within its reach.)
            // (Each lane's length as `step_lengths` computes it: a few lanes' square roots cost
            // less than the pack's.)
            let mut rest = short & !busy & !clear;
            while rest != 0 {
                let l = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                let a = Vector2::new(pack.x[0][l], pack.x[1][l]);
                let b = Vector2::new(out.x[0][l], out.x[1][l]);
                let len = step_length(a.x, a.y, b.x, b.y);
                clear |= LaneBits::from(cx.field.step_misses_cell(cells[l], &a, &b, len)) << l;
            }
        }
    }
    // Lanes idle, exact and clear: their step is complete in `out`.
    let fast = out.ok & clear & !busy & all;
    if fast == all {
        // Every lane: their rows in index order, as the loop below writes them, then the
        // results go in with one pass over the pack (they are there already after an
        // in-place step).
        if let Some(r) = rec.as_mut() {
            for l in 0..live {
                let x1 = Vector4::new(pack.x[0][l], pack.x[1][l], pack.x[2][l], pack.x[3][l]);
                let u1 = Vector2::new(out.u1[0][l], out.u1[1][l]);
                r.slots(base + l).write_nominal(pack, l, &x1, &u1, &ls.stages[0]);
            }
        }
        if !in_place {
            out.copy_live_into(pack, live);
        }
        pack.busy = 0;
        pack.slow = 0;
        return;
    }
    // (With a row to write, every lane goes through the loop, in order.)
    let fast = if rec.is_none() { fast } else { 0 };
    let (mut next_busy, mut slow): (LaneBits, LaneBits) = (0, 0);
    // The other live lanes, in order (a loop over set bits: most lanes are fast).
    let mut rest = all & !fast;
    while rest != 0 {
        let l = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let c = &mut cold[l];
        let i = base + l;
        let slots = rec.as_mut().map(|r| r.slots(i));
        let was_busy = busy >> l & 1 != 0;
        let exact = out.ok >> l & 1 != 0;
        let b = if was_busy || !exact {
            slow |= 1 << l;
            let mut f = pack.lane(l);
            // (A busy lane's switching rules ran above. The vector step took it toward its
            // reference unless that is its own and it was not given it.)
            let (mine, given) = (own >> l & 1 != 0, vec_own >> l & 1 != 0);
            let b = if was_busy && exact && mine == given {
                let along = Some((
                    lane_length(&mut lens, !lv.direct, [&pack.x[0], &pack.x[1]], [&out.x[0], &out.x[1]], l),
                    cells[l],
                ));
                let z_next = if given { targets.z_next[l] } else { None };
                f.integrate_exact(c, cx, out, l, z_next, slots, &mut lv, i, along)
            } else if let Some(g) = gather.as_deref_mut().filter(|_| mine && gathers) {
                // Stepped with the gathered lanes (its results go into the pack then, over
                // those of `out` copied below; its busy bit too).
                match c.sup.cycle_reference(cx.field) {
                    Some((z, cycle)) => g.push_cycle(base / W, l, &f, z, cycle),
                    None => g.push(base / W, l, &f, &c.sup.reference(cx.field), cx),
                }
                continue;
            } else if was_busy {
                f.integrate(c, cx, slots, &mut lv, i)
            } else {
                f.step_idle(c, cx, slots, &mut lv, i)
            };
            // (After an in-place step, `out` holds no lane's results: this one goes into the
            // pack, whose other lanes are complete.)
            if in_place {
                pack.set_lane(l, &f);
            } else {
                out.set_lane(l, &f);
            }
            b
        } else {
            let x1 = Vector4::new(pack.x[0][l], pack.x[1][l], pack.x[2][l], pack.x[3][l]);
            let u1 = Vector2::new(out.u1[0][l], out.u1[1][l]);
            let u4 = Vector2::new(out.u4[0][l], out.u4[1][l]);
            if let Some(r) = slots {
                r.write_nominal(pack, l, &x1, &u1, &ls.stages[0]);
            }
            // (Its step is complete in `out`, which goes into the pack below.)
            if clear >> l & 1 != 0 {
                false
            } else {
                let a = Kinematics::new(Vector2::new(x1[0], x1[1]), Vector2::new(x1[2], x1[3]), u1);
                let xn = Vector2::new(out.x[0][l], out.x[1][l]);
                let b = Kinematics::new(xn, Vector2::new(out.x[2][l], out.x[3][l]), u4);
                let len = lane_length(&mut lens, !lv.direct, [&pack.x[0], &pack.x[1]], [&out.x[0], &out.x[1]], l);
                let near = level_along(cx, cells[l], &a, &b, len, &mut lv, i, &c.sup);
                if near {
                    c.prev = Some(a);
                }
                near
            }
        };
        next_busy |= LaneBits::from(b) << l;
    }
    // Every live lane's step is now complete in `out` (the fast and exact idle lanes from
    // `nominal_step`, the others written there above), except the gathered ones', whose
    // results go into the pack over these when `Gather` steps them: one copy into the pack. (Before, the
    // fast lanes went in by a masked pass and the others lane by lane: 3.5 % of a step of
    // q = 10,000 followers among 1,000 obstacles in that pass alone.) After an in-place step
    // the exact lanes' results are in the pack already and the others were written there.
    if !in_place {
        out.copy_live_into(pack, live);
    }
    pack.busy = next_busy;
    pack.slow = slow;
}

/// The final record of every follower of one pack (no step).
fn record_pack(pack: &mut Pack, cold: &mut [Cold], cx: &StepContext<'_>, rec: &mut Option<RecBlock<'_>>, base: usize) {
    let busy = pack.busy;
    for (l, c) in cold.iter_mut().enumerate() {
        let was_busy = busy >> l & 1 != 0;
        if !was_busy {
            c.n_events = 0;
        }
        pack.lane(l).record_final(c, cx, was_busy, rec.as_mut().map(|r| r.slots(base + l)));
    }
    pack.slow = busy;
}

/// The reference's kinematics at the four RK4 stages of the step `[t, t + dt]` (times `t`,
/// `t + dt/2`, `t + dt/2`, `t + dt`), and the reference's ODE state after the step when it has
/// one. `nominal(k)` gives the nominal reference at stage `k`.
#[inline]
pub(crate) fn reference_stages(
    reference: &Reference,
    t: f64,
    dt: f64,
    mut nominal: impl FnMut(usize) -> Kinematics,
) -> ([Kinematics; 4], Option<Vector2<f64>>) {
    let h2 = 0.5 * dt;
    let times = [t, t + h2, t + h2, t + dt];
    match *reference {
        Reference::Nominal => ([nominal(0), nominal(1), nominal(2), nominal(3)], None),
        Reference::Quintic(q) => {
            let mid = q.eval(t + h2);
            ([q.eval(t), mid, mid, q.eval(t + dt)], None)
        }
        Reference::Cycle { z, cycle } | Reference::Blend { z, cycle, .. } => {
            let (st, z_next) = CycleParts::of(&cycle).rk4_stages([z.x, z.y], dt);
            let mut stages = st
                .map(|k| Kinematics::new(Vector2::new(k[0], k[1]), Vector2::new(k[2], k[3]), Vector2::new(k[4], k[5])));
            let z_next = Vector2::new(z_next[0], z_next[1]);
            if let Reference::Blend { t0, duration, .. } = *reference {
                for (k, st) in stages.iter_mut().enumerate() {
                    *st = blend(st, &nominal(k), (times[k] - t0) / duration, duration);
                }
            }
            (stages, Some(z_next))
        }
    }
}

/// The size of one recording buffer: `n_records × per_record` values (for the error message:
/// the run's `t_end / dt` in steps and its `record_every`).
struct RecordingSize {
    n_records: usize,
    per_record: usize,
    steps: f64,
    record_every: usize,
}

impl RecordingSize {
    /// An empty buffer with this capacity (the run appends its rows), allocated fallibly.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `t_end / dt` when the size overflows or the
    /// allocation fails.
    fn buffer<T>(&self, mut v: Vec<T>) -> Result<Vec<T>> {
        let too_big = || {
            Error::invalid(
                "t_end / dt",
                crate::error::num(self.steps),
                format!(
                    "a recording that fits in memory ({} records of {} values with record_every = {}; \
                     raise record_every, or set it to 0 to record nothing)",
                    self.n_records, self.per_record, self.record_every
                ),
            )
        };
        let len = self.n_records.checked_mul(self.per_record).ok_or_else(too_big)?;
        // (`v` is empty, so this asks for `len` in all: none when its capacity suffices.)
        v.clear();
        if v.capacity() < len {
            // Too small: a new buffer (a reallocation would copy what it held for nothing, in
            // pages already mapped), advised for huge pages before its first write.
            v = Vec::new();
            v.try_reserve_exact(len).map_err(|_| too_big())?;
            advise_huge_pages(&v);
        }
        Ok(v)
    }
}

/// `len` default values (zeros) in a new buffer, on transparent huge pages where it is large
/// enough and the kernel offers them (as the recording's own buffers): for arrays that gather
/// recordings, such as a batch's runs stacked (the Python binding's `simulate_many(...,
/// stack=True)`).
pub fn zeroed_recording<T: Clone + Default>(len: usize) -> Vec<T> {
    // (Zeros from the allocator: a large buffer is fresh memory, untouched until written.)
    let v = vec![T::default(); len];
    advise_huge_pages(&v);
    v
}

/// Buffers of at least this many bytes are backed by huge pages where the kernel offers them
/// ([`advise_huge_pages`]; numpy's threshold for its arrays).
const HUGE_PAGE_MIN_BYTES: usize = 4 << 20;

/// Asks the kernel to back a new recording buffer of [`HUGE_PAGE_MIN_BYTES`] or more with
/// transparent huge pages (Linux `madvise(MADV_HUGEPAGE)`, as numpy does for its large
/// arrays), before anything is written to it: its first writes then fault 2 MiB at a time
/// instead of a page. A recording of 96 MB (q = 1,000 for 2,000 records) took 24,000 faults,
/// about 2 µs each on a virtual machine, most of its run. Advice only: the contents, and
/// whether the kernel heeds it (`/sys/kernel/mm/transparent_hugepage/enabled`), are as
/// before; the results are the same bits either way. (As with numpy, the advice stays on the
/// address range once the buffer is freed: where the allocator serves it from its heap rather
/// than a mapping of its own, later allocations there may get huge pages too.)
fn advise_huge_pages<T>(v: &Vec<T>) {
    let bytes = v.capacity().saturating_mul(std::mem::size_of::<T>());
    #[cfg(target_os = "linux")]
    if bytes >= HUGE_PAGE_MIN_BYTES {
        // SAFETY: `sysconf` only reads a configuration value.
        #[allow(unsafe_code)]
        let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).unwrap_or(0);
        if !page.is_power_of_two() {
            return;
        }
        let start = (v.as_ptr() as usize).next_multiple_of(page);
        let end = (v.as_ptr() as usize + bytes) & !(page - 1);
        if end > start {
            // SAFETY: `[start, end)` lies inside `v`'s allocation (its ends rounded inwards
            // to pages), which `v` owns; `MADV_HUGEPAGE` is advice on how to back those pages
            // and changes neither their contents nor their validity. Its result is ignored:
            // a kernel without THP refuses it, and the buffer is as usable either way.
            #[allow(unsafe_code)]
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = bytes;
}

/// The recording buffers of a run ([`SimResult`]'s per-record vectors), to be reused by the
/// next: [`SimResult::into_buffers`] takes them from a result, [`Simulation::with_buffers`]
/// (and [`simulate_with_buffers`]) records into them. Their contents do not matter (they are
/// cleared); where a buffer's capacity suffices, the run allocates nothing for it, and its
/// memory is already mapped: a loop of runs that recycles them takes no page faults for its
/// recording (through Python, about a quarter of the paper preset's recorded run).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordBuffers {
    /// For [`SimResult::t`].
    pub t: Vec<f64>,
    /// For [`SimResult::states`].
    pub states: Vec<f64>,
    /// For [`SimResult::leader`].
    pub leader: Vec<f64>,
    /// For [`SimResult::controls`].
    pub controls: Vec<f64>,
    /// For [`SimResult::modes`].
    pub modes: Vec<u8>,
    /// For [`SimResult::mode_obstacles`].
    pub mode_obstacles: Vec<i32>,
    /// For [`SimResult::formation_error`].
    pub formation_error: Vec<f64>,
}

impl RecordBuffers {
    /// The lengths `[t, states, leader, controls, modes, mode_obstacles, formation_error]`
    /// of a run of `q` followers that records `n_records` times
    /// ([`SimOptions::steps_and_records`]), `None` where one overflows `usize`.
    pub fn lengths(q: usize, n_records: usize) -> Option<[usize; 7]> {
        let per = |k: usize| n_records.checked_mul(k);
        Some([
            per(1)?,
            per(q.checked_mul(4)?)?,
            per(6)?,
            per(q.checked_mul(2)?)?,
            per(q.checked_add(1)?)?,
            per(q + 1)?,
            per(1)?,
        ])
    }
}

impl SimResult {
    /// The recording buffers of this result, for the next run to reuse
    /// ([`Simulation::with_buffers`]).
    pub fn into_buffers(mut self) -> RecordBuffers {
        self.take_buffers()
    }

    /// Keeps the first `rows` records of every recorded vector (those beyond them were written
    /// past a divergence, or are a buffer's spare rows).
    fn truncate_records(&mut self, rows: usize) {
        let q = self.q;
        self.t.truncate(rows);
        self.leader.truncate(rows * 6);
        self.states.truncate(rows * 4 * q);
        self.controls.truncate(rows * 2 * q);
        self.modes.truncate(rows * (q + 1));
        self.mode_obstacles.truncate(rows * (q + 1));
        self.formation_error.truncate(rows);
    }

    /// Moves the recording out of this result ([`SimResult::into_buffers`]), leaving its seven
    /// recorded vectors empty and the rest (events, metrics) in place: for a caller that
    /// copied the rows elsewhere (a batch stacking its runs) and keeps the rest.
    pub fn take_buffers(&mut self) -> RecordBuffers {
        use std::mem::take;
        RecordBuffers {
            t: take(&mut self.t),
            states: take(&mut self.states),
            leader: take(&mut self.leader),
            controls: take(&mut self.controls),
            modes: take(&mut self.modes),
            mode_obstacles: take(&mut self.mode_obstacles),
            formation_error: take(&mut self.formation_error),
        }
    }
}

/// Whether the leader's reference `k` is finite and within [`DIVERGENCE_LIMIT`].
#[inline]
pub(crate) fn reference_ok(k: &Kinematics) -> bool {
    k.pos.iter().chain(k.vel.iter()).chain(k.acc.iter()).all(|v| v.abs() <= DIVERGENCE_LIMIT)
}

pub(crate) fn diverged(t: f64, vehicle: VehicleId, quantity: &str, k: &Kinematics) -> Error {
    let value = k
        .pos
        .iter()
        .chain(k.vel.iter())
        .chain(k.acc.iter())
        .copied()
        .find(|v| v.is_nan() || v.abs() > DIVERGENCE_LIMIT)
        .unwrap_or(f64::NAN);
    Error::Diverged { t, vehicle, quantity: quantity.to_string(), value }
}

/// A simulation in progress. Build it with [`Simulation::new`], advance it with
/// [`Simulation::step`] (allocation-free) or run it to the end with [`Simulation::run`].
///
/// It is `Send` (move it to another thread, or share it behind a `Mutex`) but not `Sync`: the
/// plans it integrates ahead are cached in cells, so `&Simulation` is not shared across
/// threads (an `RwLock` of one does not compile).
#[derive(Debug, Clone)]
pub struct Simulation {
    params: SupervisorParams,
    controller: FormationController,
    field: ObstacleField,
    leader: Leader,
    /// The followers' hot state, [`W`] per pack.
    packs: Vec<Pack>,
    /// The followers' supervisors and what only a busy follower touches.
    cold: Vec<Cold>,
    n: u64,
    n_steps: u64,
    record_every: u64,
    parallel: bool,
    result: SimResult,
    n_records: usize,
    /// Scratch: each follower's formation error at a recorded step (reduced in index order).
    errors: Vec<f64>,
    /// Scratch of the sequential step ([`step_pack`]'s `scratch`), kept from step to step
    /// rather than zeroed at each.
    scratch: Scratch,
    /// The parallel step's, one per thread.
    #[cfg(feature = "parallel")]
    threads: ThreadScratch,
    /// The divergence that stopped the run, if one did: every later [`Simulation::step`],
    /// [`Simulation::step_to_end`] and [`Simulation::finish`] returns it again, recording
    /// nothing more (a retry recorded the failed step's row again, and grew the recording).
    failed: Option<Error>,
}

/// The scratch of parallel stepping's leaves ([`run_parallel`], [`run_block_parallel`]), kept
/// from step to step as the sequential step's is: one per thread of the pool the simulation
/// was built on, taken by the leaf that thread runs (a thread runs one leaf at a time: it
/// steals work only while it waits in `rayon::join`, between leaves). A leaf on a thread
/// beyond them (a simulation stepped on a larger pool) steps with a fresh one, as every leaf
/// did before: 40 leaves of a step of 10,000 followers among 1,000 obstacles zeroed a
/// gathering scratch each (about 27 KB), and the step on two threads took longer than on one.
/// Scratch holds no result from one step to the next, so which leaf uses which does not
/// change a bit.
#[cfg(feature = "parallel")]
#[derive(Debug, Default)]
struct ThreadScratch(Vec<std::sync::Mutex<Scratch>>, bool);

#[cfg(feature = "parallel")]
impl ThreadScratch {
    /// One for each thread of the current pool (the global one outside every pool), each
    /// with a [`Gather`] where `gathers` ([`Scratch::new`]).
    fn for_pool(gathers: bool) -> Self {
        let n = rayon::current_num_threads();
        ThreadScratch((0..n).map(|_| std::sync::Mutex::new(Scratch::new(gathers))).collect(), gathers)
    }

    /// Runs `f` with the current thread's scratch (a fresh one where it has none).
    #[inline]
    fn with<R>(&self, f: impl FnOnce(&mut Scratch) -> R) -> R {
        match rayon::current_thread_index().and_then(|t| self.0.get(t)).and_then(|s| s.try_lock().ok()) {
            Some(mut s) => f(&mut s),
            None => f(&mut Scratch::default()),
        }
    }
}

#[cfg(feature = "parallel")]
impl Clone for ThreadScratch {
    /// As many, fresh.
    fn clone(&self) -> Self {
        ThreadScratch((0..self.0.len()).map(|_| std::sync::Mutex::new(Scratch::new(self.1))).collect(), self.1)
    }
}

impl Simulation {
    /// Builds a simulation of `model` with `options`.
    ///
    /// The run options are `options`, not the scenario's own `simulation` section: pass
    /// [`crate::scenario::Scenario`]`::simulation.options()` for those.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `dt` or `t_end`; [`Error::InvalidParameter`] for
    /// `dt <= 0`, `t_end < 0`, no followers, an obstacle field built for another safety level
    /// than `model.avoidance`'s ([`Model::check_safety_level`]), or an obstacle turning so fast
    /// for this `dt` that RK4 would draw its cycle's solutions inside its ellipse
    /// (`obstacles[j].omega`, [`ObstacleField::check_rk4_cycles`]);
    /// [`Error::StartsInsideObstacle`] for a vehicle that starts inside (or on) an avoidance
    /// ellipse; [`Error::Diverged`] at `t = 0` for a start beyond the simulator's range
    /// ([`DIVERGENCE_LIMIT`]: the leader's reference, a follower's state or formation target).
    pub fn new(model: &Model, options: &SimOptions) -> Result<Self> {
        Self::with_buffers(model, options, RecordBuffers::default())
    }

    /// [`Simulation::new`], recording into `buffers` (a past result's,
    /// [`SimResult::into_buffers`]): the same run, bit for bit, without allocating (or
    /// page-faulting) the recording where the buffers' capacities suffice.
    ///
    /// # Errors
    /// As [`Simulation::new`].
    pub fn with_buffers(model: &Model, options: &SimOptions, buffers: RecordBuffers) -> Result<Self> {
        positive("dt", options.dt)?;
        crate::error::finite("t_end", options.t_end)?;
        if options.t_end < 0.0 {
            return Err(Error::invalid("t_end", options.t_end, "an end time >= 0"));
        }
        let q = model.offsets.len();
        if q == 0 {
            return Err(Error::invalid("followers", "[] (0 followers)", "at least one follower"));
        }
        model.check_safety_level()?;
        if model.initial_states.len() != q {
            return Err(Error::invalid(
                "initial_states",
                format!("{} states", model.initial_states.len()),
                format!("one initial state per follower ({q})"),
            ));
        }
        // (`dt` and `t_end` are valid here: only the step count can be out of range.)
        let Some((n_steps, n_records)) = options.steps_and_records() else {
            let steps = (options.t_end / options.dt).round();
            return Err(Error::invalid("t_end / dt", crate::error::num(steps), "at most 1e12 steps"));
        };
        let mut avoidance = model.avoidance;
        if let Some(p) = options.policy {
            avoidance.policy = p;
        }
        let params = SupervisorParams::new(avoidance, options.dt)?;
        model.obstacles.check_rk4_cycles(options.dt)?;
        let field = model.obstacles.clone();
        // (Only packs wider than `PER_LANE_MAX` batch their levels, which request the plans.)
        let q = model.offsets.len();
        let plans_ahead = if field.is_empty() || q <= PER_LANE_MAX {
            None
        } else {
            PlanAhead::new(params.dt, params.in_steps).map(Box::new)
        };
        // (Lanes are gathered only from packs wider than `PER_LANE_MAX`, busy near an obstacle.)
        let gathers = !field.is_empty() && q > PER_LANE_MAX;
        for (i, (off, x)) in model.offsets.iter().zip(&model.initial_states).enumerate() {
            // (The names are formatted only for an error: at q = 100,000 formatting them all
            // took 4.4 ms, 29 % of a zero-step `simulate` from Python.)
            if !off.iter().chain(x.iter()).all(|v| v.is_finite()) {
                crate::error::finite_all(&format!("followers[{i}].offset"), off.as_slice())?;
                crate::error::finite_all(&format!("followers[{i}].initial_state"), x.as_slice())?;
            }
        }
        let m = field.len();
        let cols = if options.pair_levels.per_pair(q, m) { m } else { m.min(1) };
        // Every entry starts at the safety level `k` ([`Metrics::min_level`] is `min(k, ·)`:
        // the steps the broad phase skips are all above `k`, so below it the minimum is exact).
        let mut min_level = vec![params.cfg.safety_level; (q + 1) * cols];
        // The start levels, checked as `check_start` does (the same first vehicle and obstacle
        // in the same order) in the same pass: every pair when the table has a column per
        // obstacle, else the lowest level only, from the broad phase.
        for (v, p) in Self::start_positions(model)?.enumerate() {
            let row = &mut min_level[v * cols..(v + 1) * cols];
            if cols == m {
                for (j, o) in field.obstacles().iter().enumerate() {
                    let l = o.ellipse().level(&p);
                    if l <= 0.0 {
                        return Err(Self::starts_inside(v, j, l));
                    }
                    fold_level(row, j, l);
                }
            } else {
                // (The row starts at the safety level: levels above it fold to nothing.)
                let lowest = field.lowest_level_below(&p, params.cfg.safety_level);
                if let Some((j, l)) = lowest.first_inside {
                    return Err(Self::starts_inside(v, j, l));
                }
                fold_level(row, 0, lowest.level);
            }
        }
        // Slots for steps `n − 1` to `n + horizon` (a step whose switching rules run) and to
        // `n + b` (a block of `b <= BLOCK_STEPS` steps from `n`, planned through its end).
        let ring_len = params.horizon_steps.max(BLOCK_STEPS as usize) + 2;
        // (Planned through the start; each step plans on as it needs.)
        let leader = Leader::new(model.path.clone(), ring_len, 0, &params, &field)?;
        let mut packs = vec![Pack::default(); q.div_ceil(W)];
        for (i, (off, x)) in model.offsets.iter().zip(&model.initial_states).enumerate() {
            let lane = Lane { offset: *off, x: *x, acc: Vector2::zeros(), peak_sq: 0.0, energy: 0.0 };
            packs[i / W].set_lane(i % W, &lane);
            // Nominal and not latched: busy at the first step only near an obstacle (the
            // detection's query with no previous step).
            if field.any_near(&Vector2::new(x[0], x[1]), 0.0) {
                packs[i / W].busy |= 1 << (i % W);
            }
        }
        let cold = vec![
            Cold {
                prev: None,
                sup: Supervisor::new(),
                events: [(EventKind::Detected, 0); 4],
                n_events: 0,
                diverged: None,
            };
            q
        ];
        let record_every = options.record_every as u64;
        let n_records = n_records as usize;
        // The recording buffers, allocated fallibly: a huge `t_end / dt` with recording on is
        // an error naming the run's size, not an abort.
        let rec = |per_record: usize| RecordingSize {
            n_records,
            per_record,
            steps: n_steps as f64,
            record_every: options.record_every,
        };
        let result = SimResult {
            q,
            m,
            dt: options.dt,
            policy: params.cfg.policy,
            t: rec(1).buffer(buffers.t)?,
            states: rec(q * 4).buffer(buffers.states)?,
            leader: rec(6).buffer(buffers.leader)?,
            controls: rec(q * 2).buffer(buffers.controls)?,
            modes: rec(q + 1).buffer(buffers.modes)?,
            mode_obstacles: rec(q + 1).buffer(buffers.mode_obstacles)?,
            formation_error: rec(1).buffer(buffers.formation_error)?,
            events: Vec::with_capacity(8 * (q + 1) + 256),
            metrics: Metrics {
                min_level,
                min_level_columns: cols,
                peak_control: vec![0.0; q],
                control_energy: vec![0.0; q],
                switches: vec![0; q + 1],
                blocked: vec![false; q + 1],
                final_formation_error: f64::NAN,
            },
        };
        let mut sim = Simulation {
            params,
            controller: model.controller,
            field,
            leader,
            packs,
            cold,
            n: 0,
            n_steps,
            record_every,
            parallel: options.parallel,
            result,
            n_records,
            errors: vec![0.0; q],
            // (Plans integrated ahead only among obstacles, and only when the plan's lengths fit.)
            scratch: Scratch { plans: plans_ahead, ..Scratch::new(gathers) },
            #[cfg(feature = "parallel")]
            threads: if options.parallel && q >= PARALLEL_MIN_FOLLOWERS {
                ThreadScratch::for_pool(gathers)
            } else {
                ThreadScratch::default()
            },
            failed: None,
        };
        // Start rayon's pool now, and wait until every worker runs, rather than in the first
        // step (which must not allocate).
        #[cfg(feature = "parallel")]
        if options.parallel && q >= PARALLEL_MIN_FOLLOWERS {
            rayon::broadcast(|_| ());
        }
        // Initial accelerations: the control the nominal reference asks for at t = 0.
        let s0 = sim.leader.ring[0].stages[0];
        for i in 0..q {
            let pack = &mut sim.packs[i / W];
            let mut f = pack.lane(i % W);
            // A start beyond the divergence limit is a divergence at t = 0, as a step's.
            if let Some((name, value)) = state_divergence(&f.x) {
                return Err(Error::Diverged { t: 0.0, vehicle: VehicleId::Follower(i), quantity: name.into(), value });
            }
            let kin = Kinematics { pos: s0.pos + f.offset, ..s0 };
            // So is a formation target beyond it (a huge offset): the formation error would
            // not be finite.
            if !reference_ok(&kin) {
                return Err(diverged(0.0, VehicleId::Follower(i), "reference", &kin));
            }
            let (p, pd, ue) = reference_terms(&kin);
            f.acc = sim.controller.control(&f.x, &p, &pd, &ue);
            // As in a step: a non-finite control is a divergence (a run of zero steps would
            // otherwise record it).
            if let Some(&v) = f.acc.iter().find(|v| !v.is_finite()) {
                return Err(Error::Diverged {
                    t: 0.0,
                    vehicle: VehicleId::Follower(i),
                    quantity: "control".into(),
                    value: v,
                });
            }
            pack.set_lane(i % W, &f);
        }
        Ok(sim)
    }

    fn start_positions(model: &Model) -> Result<impl Iterator<Item = Vector2<f64>> + '_> {
        let start = model.path.sample(0.0);
        if !reference_ok(&start) {
            return Err(diverged(0.0, VehicleId::Leader, "reference", &start));
        }
        Ok(std::iter::once(start.pos).chain(model.initial_states.iter().map(|x| Vector2::new(x[0], x[1]))))
    }

    /// Checks that no vehicle (the leader at `t = 0`, each follower's initial position) starts
    /// inside or on an avoidance ellipse.
    ///
    /// # Errors
    /// [`Error::StartsInsideObstacle`] naming the vehicle, the obstacle and the level.
    pub fn check_start(model: &Model) -> Result<()> {
        for (v, p) in Self::start_positions(model)?.enumerate() {
            if let Some((j, l)) = model.obstacles.lowest_level(&p).first_inside {
                return Err(Self::starts_inside(v, j, l));
            }
        }
        Ok(())
    }

    /// The error of vehicle `v` (0 the leader, `i + 1` follower `i`) starting at level `l` of
    /// obstacle `j`.
    fn starts_inside(v: usize, j: usize, level: f64) -> Error {
        let vehicle = if v == 0 { VehicleId::Leader } else { VehicleId::Follower(v - 1) };
        Error::StartsInsideObstacle { vehicle, obstacle: j, level }
    }

    /// Current time `n·dt`.
    pub fn t(&self) -> f64 {
        self.n as f64 * self.params.dt
    }
    /// Steps taken.
    pub fn steps_taken(&self) -> u64 {
        self.n
    }
    /// Total steps to `t_end`.
    pub fn total_steps(&self) -> u64 {
        self.n_steps
    }
    /// Whether `t_end` has been reached.
    pub fn finished(&self) -> bool {
        self.n >= self.n_steps
    }
    /// Follower `i`'s current state.
    ///
    /// # Panics
    /// If `i` is not a follower's index (`i >= q`), as every per-follower accessor.
    #[track_caller]
    pub fn state(&self, i: usize) -> Vector4<f64> {
        self.follower_index(i);
        self.packs[i / W].lane(i % W).x
    }
    /// Follower `i`'s acceleration estimate at the current time: the control of the last
    /// step's fourth RK4 stage (at its end), or at `t = 0` the control its nominal target asks
    /// for. The supervisor's detection reads it ([`crate::onboard::Onboard::control`] takes the
    /// same estimate from a vehicle).
    ///
    /// # Panics
    /// If `i >= q`.
    #[track_caller]
    pub fn acceleration(&self, i: usize) -> Vector2<f64> {
        self.follower_index(i);
        self.packs[i / W].lane(i % W).acc
    }
    /// Follower `i`'s current mode.
    ///
    /// # Panics
    /// If `i >= q`.
    #[track_caller]
    pub fn follower_mode(&self, i: usize) -> ModeKind {
        self.follower_index(i);
        self.cold[i].sup.mode()
    }
    /// Panics unless `i` is a follower's index (the packs hold padding lanes past the last
    /// follower, which must not read as followers).
    #[track_caller]
    fn follower_index(&self, i: usize) {
        let q = self.result.q;
        assert!(i < q, "follower index {i} out of range: the simulation has {q} followers");
    }
    /// The leader's mode at the current step.
    pub fn leader_mode(&self) -> ModeKind {
        self.leader.ring[self.ring_index(self.n)].mode
    }
    /// The leader's reference kinematics at the current step.
    pub fn leader_kinematics(&self) -> Kinematics {
        self.leader.ring[self.ring_index(self.n)].stages[0]
    }
    /// The event log so far.
    pub fn events(&self) -> &[Event] {
        &self.result.events
    }
    /// The result as it stands: the rows recorded so far (one per recorded step taken, a step
    /// that diverged included), the event log and the minimum levels ([`Metrics::min_level`])
    /// so far. The other metrics (`peak_control`, `control_energy`, `switches`, `blocked`,
    /// `final_formation_error`) are filled in by [`Simulation::finish`] and hold their
    /// initial values here. After a divergence, which [`Simulation::finish`] reports again,
    /// this is what the run recorded up to it.
    pub fn result_so_far(&self) -> &SimResult {
        &self.result
    }
    /// The supervisor parameters in force.
    pub fn params(&self) -> &SupervisorParams {
        &self.params
    }

    #[inline]
    fn ring_index(&self, n: u64) -> usize {
        self.leader.ring.slot(n)
    }

    fn should_record(&self, n: u64) -> bool {
        self.record_every != 0 && (n.is_multiple_of(self.record_every) || n == self.n_steps)
    }

    /// Advances one step of `dt`. No heap allocation.
    ///
    /// # Errors
    /// [`Error::Diverged`] naming the time, the vehicle and the value when a state or control
    /// becomes non-finite or exceeds [`DIVERGENCE_LIMIT`]; the simulation then stays at the last
    /// good state, and every later call returns the same error, recording nothing.
    pub fn step(&mut self) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if self.finished() {
            return Ok(());
        }
        let r = self.advance(true, self.any_busy());
        self.keep_failure(r)
    }

    /// Keeps the error of a step that failed ([`Simulation::failed`]).
    fn keep_failure(&mut self, r: Result<()>) -> Result<()> {
        if let Err(e) = &r {
            self.failed = Some(e.clone());
        }
        r
    }

    /// Whether some follower runs its switching rules at the current step (its busy bit).
    fn any_busy(&self) -> bool {
        self.packs.iter().any(|p| p.busy != 0)
    }

    /// The current step (recording only, without `integrate`); `busy`: [`Simulation::any_busy`].
    fn advance(&mut self, integrate: bool, busy: bool) -> Result<()> {
        let n = self.n;
        let t = n as f64 * self.params.dt;
        // The leader planned as far as this step reads it: `horizon` ahead when a follower runs
        // its switching rules (busy: they read its virtual future), else through the step's
        // end (the followers' last stage and the leader's levels along the step), or for the
        // final record only through `n`.
        let through = if busy { n + self.params.horizon_steps as u64 } else { n + u64::from(integrate) };
        while self.leader.next <= through {
            self.leader.plan::<true>(&self.params, &self.field)?;
        }
        let q = self.result.q;
        let cols = self.result.metrics.min_level_columns;
        let record = self.should_record(n);
        let li = self.ring_index(n);
        // Leader bookkeeping: events, metrics, recording.
        push_leader_events(&mut self.result.events, &self.leader.ring[li], t);
        if integrate {
            self.fold_leader_levels(li);
        }
        let ls = &self.leader.ring[li];
        let r = self.n_records;
        let rec_index = if record { Some(self.result.t.len()) } else { None };
        if let Some(ri) = rec_index {
            debug_assert!(ri < r);
            let res = &mut self.result;
            push_leader_row([&mut res.t, &mut res.leader], &mut res.modes, &mut res.mode_obstacles, t, ls);
        }
        let parallel = self.steps_in_parallel();
        let cx = StepContext {
            params: &self.params,
            field: &self.field,
            controller: &self.controller,
            ring: &self.leader.ring,
            planned: self.leader.next,
            ls,
            n,
            t,
            integrate,
        };
        {
            let res = &mut self.result;
            let rec = rec_index.map(|ri| {
                let rows = if parallel {
                    // The threads write their followers' slots of a row added here.
                    let (s, c, m) = (ri * q * 4, ri * q * 2, ri * (q + 1) + 1);
                    res.states.resize(s + q * 4, 0.0);
                    res.controls.resize(c + q * 2, 0.0);
                    res.modes.resize(m + q, 0);
                    res.mode_obstacles.resize(m + q, -1);
                    Rows::Slots {
                        states: &mut res.states[s..],
                        controls: &mut res.controls[c..],
                        modes: &mut res.modes[m..],
                        obstacles: &mut res.mode_obstacles[m..],
                    }
                } else {
                    Rows::Push {
                        states: &mut res.states,
                        controls: &mut res.controls,
                        modes: &mut res.modes,
                        obstacles: &mut res.mode_obstacles,
                    }
                };
                RecBlock { rows, errors: &mut self.errors[..] }
            });
            let block = Block {
                packs: &mut self.packs,
                cold: &mut self.cold,
                min_level: &mut res.metrics.min_level[cols..],
                rec,
            };
            // The leader's path at the next step it plans, sampled inside the followers' step.
            let (dt, tn) = (self.params.dt, self.leader.next as f64 * self.params.dt);
            let mut ahead =
                PathAhead { path: &self.leader.path, slots: &mut self.leader.ahead, times: [tn + 0.5 * dt, tn + dt] };
            let scratch = Scratches {
                main: &mut self.scratch,
                #[cfg(feature = "parallel")]
                threads: &self.threads,
            };
            run_followers(parallel, block, &cx, cols, scratch, Some(&mut ahead));
            if record {
                // The formation error: a maximum reduced in index order, whatever the threads did.
                res.formation_error.push(formation_error(&self.errors));
            }
        }
        // Follower events in index order (deterministic), then the first divergence.
        let mut diverged = None;
        // Only followers stepped one at a time (or gathered) can have either.
        for (p, pack) in self.packs.iter().enumerate() {
            let mut slow = pack.slow;
            while slow != 0 {
                let i = p * W + slow.trailing_zeros() as usize;
                slow &= slow - 1;
                let Some(f) = self.cold.get(i) else { break };
                for &(kind, j) in &f.events[..f.n_events as usize] {
                    self.result.events.push(Event { t, vehicle: VehicleId::Follower(i), kind, obstacle: j });
                }
                if diverged.is_none() {
                    if let Some(d) = f.diverged {
                        diverged = Some((i, d));
                    }
                }
            }
        }
        if let Some((i, (t, quantity, value))) = diverged {
            return Err(Error::Diverged { t, vehicle: VehicleId::Follower(i), quantity: quantity.to_string(), value });
        }
        if integrate {
            self.n += 1;
        }
        Ok(())
    }

    /// Folds the leader's levels along its step from ring slot `li` to the next into the
    /// metrics' leader row (each obstacle near the step, [`hermite_min_level`]).
    fn fold_leader_levels(&mut self, li: usize) {
        if self.field.is_empty() {
            return;
        }
        // `(n + 1) % len` from `n % len`, without a second division.
        let next_li = if li + 1 == self.leader.ring.len() { 0 } else { li + 1 };
        let (a, next) = (self.leader.ring[li].stages[0], self.leader.ring[next_li].stages[0]);
        let len = (next.pos - a.pos).norm();
        let cols = self.result.metrics.min_level_columns;
        let row = &mut self.result.metrics.min_level[..cols];
        let dt = self.params.dt;
        self.field.for_each_near(&a.pos, len, |j, obs| {
            fold_level(row, j, hermite_min_level(obs.ellipse(), &a, &next, dt));
        });
    }

    /// Whether this step runs the followers in parallel ([`run_followers`]): with
    /// [`SimOptions::parallel`], at least [`PARALLEL_MIN_FOLLOWERS`] followers, on a rayon
    /// worker thread.
    fn steps_in_parallel(&self) -> bool {
        #[cfg(feature = "parallel")]
        {
            self.parallel && self.result.q >= PARALLEL_MIN_FOLLOWERS && rayon::current_thread_index().is_some()
        }
        #[cfg(not(feature = "parallel"))]
        {
            let _ = self.parallel;
            false
        }
    }

    /// Runs to `t_end` and returns the result.
    ///
    /// # Errors
    /// As [`Simulation::step`].
    pub fn run(mut self) -> Result<SimResult> {
        self.step_to_end()?;
        self.finish()
    }

    /// Steps to `t_end` ([`Simulation::step`] until [`Simulation::finished`], with the same
    /// results bit for bit). While every follower is idle, with no obstacle in the field or
    /// with at most 24 followers (one pack) among obstacles, the followers are stepped up to
    /// [`BLOCK_STEPS`] steps at a time, each one's steps in a row (among obstacles up to the
    /// first step that brings one near an obstacle: its switching rules, and their events,
    /// come at the next step, taken alone; recorded steps inside a block record their rows
    /// there, except in parallel stepping, whose blocks end at the next recorded step); when one of them then
    /// diverges, the error is the one
    /// [`Simulation::step`] would return (the first divergence by time, then by follower),
    /// [`Simulation::steps_taken`] is the step of the divergence and the diverged follower is
    /// at its last good state, but other followers may have been stepped up to
    /// `BLOCK_STEPS − 1` steps past it. With parallel
    /// stepping, called from outside rayon's pools, the loop is moved onto a thread of rayon's
    /// global pool (one hand-over for the whole loop), where each step's work reaches the other
    /// threads through the worker's own deque without allocating. [`Simulation::step`] called
    /// from a plain thread steps sequentially (bit-identical results); call it inside
    /// `rayon::ThreadPool::install` (or use this method) for parallel steps.
    ///
    /// # Errors
    /// As [`Simulation::step`].
    pub fn step_to_end(&mut self) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        #[cfg(feature = "parallel")]
        if self.parallel && self.result.q >= PARALLEL_MIN_FOLLOWERS && rayon::current_thread_index().is_none() {
            let r = rayon::scope(|_| self.step_loop());
            return self.keep_failure(r);
        }
        let r = self.step_loop();
        self.keep_failure(r)
    }

    fn step_loop(&mut self) -> Result<()> {
        while !self.finished() {
            // (The busy bits read once a step, for the block and for the leader's planning.)
            let busy = self.any_busy();
            match self.block_len(busy) {
                b if b >= 2 => self.advance_block(b)?,
                _ => self.advance(true, busy)?,
            }
        }
        Ok(())
    }

    /// How many steps from the current one [`Simulation::advance_block`] may take: up to
    /// [`BLOCK_STEPS`], and only while every follower is idle, so that the followers are
    /// independent of one another and of everything but the leader's planned steps: with no
    /// obstacle in the field, or with obstacles in a single pack (at most `W` followers),
    /// whose block ends after the first step that brings a follower near one (its switching
    /// rules run at the next step, which logs their events). Several packs' block holds no
    /// recorded step when stepped in parallel; in sequence a single pack records inside its
    /// block ([`BlockRecording`]), and so do several ([`BlockRows`]). 0 otherwise. `busy`:
    /// [`Simulation::any_busy`].
    fn block_len(&self, busy: bool) -> u64 {
        if (!self.field.is_empty() && self.packs.len() > 1) || busy {
            return 0;
        }
        let mut b = BLOCK_STEPS.min(self.n_steps - self.n);
        if self.record_every != 0 && self.packs.len() > 1 && self.steps_in_parallel() {
            // Stepped in parallel, several packs end the block at the next recorded step (`n`
            // itself: no block). (One pack records its rows as it goes, step by step:
            // `BlockRecording`; several packs stepped in sequence write their slots of rows
            // appended before the block: `BlockRows`.)
            b = b.min(self.n.next_multiple_of(self.record_every) - self.n);
        }
        b
    }

    /// Takes `b` steps (`2 ≤ b ≤` [`Simulation::block_len`]) pack by pack: each pack its `b`
    /// steps in a row while it is in the first-level cache, instead of every pack once per
    /// step (at q = 100,000 the packs are 16 MB, and a step streams them from memory). Each
    /// pack's step is [`step_pack`]'s, the same as [`Simulation::step`] takes, so the states,
    /// recorded rows, metrics and event log are the same bit for bit; so is the error of a divergence (the
    /// first by step, then by follower index), with one difference, documented at
    /// [`Simulation::step_to_end`]: other followers may then have been stepped further.
    fn advance_block(&mut self, b: u64) -> Result<()> {
        let n = self.n;
        // The leader planned through the block's last step's end, as step-by-step stepping has
        // it at that step (every follower is idle in a block: one that comes near an obstacle
        // ends it, and the next step, taken alone, plans the horizon); where its planning
        // fails, the block stops short of the step that would meet the failure, and that step
        // (stepped alone) reports it.
        let mut b = b;
        while self.leader.next <= n + b {
            if self.leader.generate(&self.params, &self.field).is_err() {
                b = (self.leader.next - 1).saturating_sub(n);
                break;
            }
        }
        if b < 2 {
            return self.step();
        }
        let parallel = self.steps_in_parallel();
        let dt = self.params.dt;
        let cols = self.result.metrics.min_level_columns;
        let steps = BlockSteps {
            params: &self.params,
            field: &self.field,
            controller: &self.controller,
            ring: &self.leader.ring,
            planned: self.leader.next,
            n,
            b,
        };
        // Only a sequential block holds recorded steps (`Simulation::block_len`).
        let one_pack = self.packs.len() == 1;
        let rows_from = self.result.t.len();
        let every = self.record_every;
        let first_record = if every == 0 { n + b } else { n.next_multiple_of(every) };
        // (A parallel block holds no recorded step: `block_len` cuts it there, on this thread.)
        assert!(!parallel || first_record >= n + b, "a parallel block holds a recorded step");
        let several = every != 0 && !one_pack && !parallel && first_record < n + b;
        if several {
            // The block's rows, appended as `Simulation::advance` writes them but for the
            // followers' columns (each pack writes its slots of them; filled here with values
            // no slot holds, so that one left unwritten shows), and their formation errors
            // from 0.
            let q = self.result.q;
            let res = &mut self.result;
            for k in (first_record..n + b).step_by(every as usize) {
                let ls = self.leader.ring.at(k);
                push_leader_row(
                    [&mut res.t, &mut res.leader],
                    &mut res.modes,
                    &mut res.mode_obstacles,
                    k as f64 * dt,
                    ls,
                );
                res.states.resize(res.states.len() + 4 * q, f64::NAN);
                res.controls.resize(res.controls.len() + 2 * q, f64::NAN);
                res.modes.resize(res.modes.len() + q, u8::MAX);
                res.mode_obstacles.resize(res.mode_obstacles.len() + q, i32::MIN);
                res.formation_error.push(0.0);
            }
        }
        let res = &mut self.result;
        let block = Block {
            packs: &mut self.packs,
            cold: &mut self.cold,
            min_level: &mut res.metrics.min_level[cols..],
            rec: None,
        };
        let q = res.q;
        let (rec, rows) = if several {
            let rows = BlockRows {
                every,
                first: first_record,
                q,
                states: &mut res.states[rows_from * 4 * q..],
                controls: &mut res.controls[rows_from * 2 * q..],
                modes: &mut res.modes[rows_from * (q + 1)..],
                obstacles: &mut res.mode_obstacles[rows_from * (q + 1)..],
                formation_error: &mut res.formation_error[rows_from..],
                errors: &mut self.errors[..],
            };
            (None, Some(rows))
        } else if every != 0 && one_pack {
            let rec = BlockRecording {
                every,
                times: &mut res.t,
                leader: &mut res.leader,
                states: &mut res.states,
                controls: &mut res.controls,
                modes: &mut res.modes,
                obstacles: &mut res.mode_obstacles,
                formation_error: &mut res.formation_error,
                errors: &mut self.errors[..],
            };
            (Some(rec), None)
        } else {
            (None, None)
        };
        let scratch = Scratches {
            main: &mut self.scratch,
            #[cfg(feature = "parallel")]
            threads: &self.threads,
        };
        let (first, taken) = run_block(parallel, block, &steps, cols, scratch, rec, rows);
        // The steps taken: `taken` (all `b`, or fewer where a follower came near an obstacle),
        // or up to the first divergence (whose step reports it, with the leader's events and
        // levels of that step, as `Simulation::advance` has them before the followers' step).
        let (done, last) = match first {
            Some(d) => (d.step, n + d.step),
            None => (taken, n + taken - 1),
        };
        if several {
            // The rows of the steps taken (through a divergence's: `Simulation::advance`
            // records that step's row before it reports the error).
            let kept = rows_from + if last < first_record { 0 } else { ((last - first_record) / every + 1) as usize };
            self.result.truncate_records(kept);
        }
        for k in n..=last {
            let li = self.ring_index(k);
            push_leader_events(&mut self.result.events, &self.leader.ring[li], k as f64 * dt);
            self.fold_leader_levels(li);
        }
        self.n = n + done;
        match first {
            Some(BlockDivergence { follower, diverged: (t, quantity, value), .. }) => Err(Error::Diverged {
                t,
                vehicle: VehicleId::Follower(follower),
                quantity: quantity.to_string(),
                value,
            }),
            None => Ok(()),
        }
    }

    /// Closes the run at the current time (records the final state) and returns the result.
    ///
    /// # Errors
    /// After a divergence, that error again (with every recording: before, it returned the
    /// partial result when the run recorded nothing, and else recorded the failed step's row a
    /// second time); [`Simulation::result_so_far`] holds what the run recorded up to it, where
    /// after an error from [`Simulation::step_to_end`] followers other than the diverged one
    /// may be up to `BLOCK_STEPS − 1` steps past it (see there).
    pub fn finish(mut self) -> Result<SimResult> {
        if let Some(e) = self.failed.take() {
            return Err(e);
        }
        if self.record_every != 0 {
            // Record the final time (also when finishing early).
            self.n_steps = self.n;
            self.advance(false, self.any_busy())?;
        }
        let ls = self.leader.ring[self.ring_index(self.n)].stages[0];
        // The leader's last step whose events are in the log (the final record's, or the last
        // one integrated), for its switches and blocked flag.
        let logged = if self.record_every != 0 { Some(self.n) } else { self.n.checked_sub(1) };
        let (leader_switches, leader_blocked) = logged.map_or((0, false), |k| {
            let st = &self.leader.ring[self.ring_index(k)];
            (st.switches, st.blocked)
        });
        let mut err = 0.0f64;
        let q = self.result.q;
        let lanes: Vec<Lane> = (0..q).map(|i| self.packs[i / W].lane(i % W)).collect();
        for f in &lanes {
            let p = Vector4::new(ls.pos.x + f.offset.x, ls.pos.y + f.offset.y, ls.vel.x, ls.vel.y);
            err = err.max((f.x - p).norm());
        }
        let mut res = self.result;
        res.truncate_records(res.t.len());
        res.metrics.final_formation_error = err;
        res.metrics.peak_control = lanes.iter().map(|f| f.peak_sq.sqrt()).collect();
        res.metrics.control_energy = lanes.iter().map(|f| f.energy).collect();
        // The leader's as of the last step, not of its supervisor (planned up to `horizon` steps
        // past it): they agree with the event log.
        res.metrics.switches =
            std::iter::once(leader_switches).chain(self.cold.iter().map(|f| f.sup.switches())).collect();
        res.metrics.blocked =
            std::iter::once(leader_blocked).chain(self.cold.iter().map(|f| f.sup.blocked())).collect();
        Ok(res)
    }
}

/// Appends the time `t` and the leader's columns of a recorded row (its kinematics, mode
/// and obstacle at step `ls`) to the recording buffers `[t, leader]`, `modes` and `obstacles`
/// (the followers' columns of the row come next, in index order).
#[inline]
fn push_leader_row(
    [times, leader]: [&mut Vec<f64>; 2],
    modes: &mut Vec<u8>,
    obstacles: &mut Vec<i32>,
    t: f64,
    ls: &LeaderStep,
) {
    times.push(t);
    let k = ls.stages[0];
    leader.extend_from_slice(&[k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y]);
    modes.push(ls.mode as u8);
    obstacles.push(ls.obstacle);
}

/// The recording of a block of steps of one pack of followers ([`Simulation::advance_block`]):
/// at each recorded step, the buffers that [`Simulation::advance`] appends to, appended to in
/// the same order (the time and the leader's columns, then the followers' in index order, then
/// the formation error, reduced over `errors` in index order), so the same rows bit for bit.
struct BlockRecording<'a> {
    /// [`SimOptions::record_every`] (not 0).
    every: u64,
    times: &'a mut Vec<f64>,
    leader: &'a mut Vec<f64>,
    states: &'a mut Vec<f64>,
    controls: &'a mut Vec<f64>,
    modes: &'a mut Vec<u8>,
    obstacles: &'a mut Vec<i32>,
    formation_error: &'a mut Vec<f64>,
    errors: &'a mut [f64],
}

/// The recording of a block of steps of several packs ([`Simulation::advance_block`],
/// stepped in sequence, with no obstacle): the block's recorded rows are in the buffers
/// already, the time and the leader's columns as [`Simulation::advance`] writes them and the
/// followers' filled with values no slot holds; each pack writes its followers' slots of each row ([`Rows::Slots`]) and
/// folds their errors into the row's formation error, a maximum: exact, so the same bits in
/// any order as [`formation_error`] over every follower in index order.
struct BlockRows<'a> {
    /// [`SimOptions::record_every`] (not 0).
    every: u64,
    /// The block's first recorded step (the rows' first).
    first: u64,
    q: usize,
    /// The rows from the block's first on, `4q`, `2q`, `q + 1`, `q + 1` and 1 a row.
    states: &'a mut [f64],
    controls: &'a mut [f64],
    modes: &'a mut [u8],
    obstacles: &'a mut [i32],
    formation_error: &'a mut [f64],
    /// A pack's followers' errors at a recorded step (scratch).
    errors: &'a mut [f64],
}

impl BlockRows<'_> {
    /// The row of step `n`, if it is recorded.
    #[inline]
    fn row_of(&self, n: u64) -> Option<usize> {
        (n >= self.first && (n - self.first).is_multiple_of(self.every))
            .then(|| ((n - self.first) / self.every) as usize)
    }

    /// Pack `p`'s slots (its `live` followers) of row `row`.
    #[inline]
    fn pack_slots(&mut self, row: usize, p: usize, live: usize) -> RecBlock<'_> {
        let (q, lo, hi) = (self.q, p * W, p * W + live);
        let rows = Rows::Slots {
            states: &mut self.states[row * 4 * q + 4 * lo..row * 4 * q + 4 * hi],
            controls: &mut self.controls[row * 2 * q + 2 * lo..row * 2 * q + 2 * hi],
            modes: &mut self.modes[row * (q + 1) + 1 + lo..row * (q + 1) + 1 + hi],
            obstacles: &mut self.obstacles[row * (q + 1) + 1 + lo..row * (q + 1) + 1 + hi],
        };
        RecBlock { rows, errors: &mut self.errors[..live] }
    }

    /// Folds the errors pack slots wrote (`live` of them) into row `row`'s formation error.
    #[inline]
    fn fold_errors(&mut self, row: usize, live: usize) {
        let e = &mut self.formation_error[row];
        *e = self.errors[..live].iter().fold(*e, |acc, &x| acc.max(x));
    }
}

/// Appends the leader's events of step `ls` (at time `t`) to the log.
pub(crate) fn push_leader_events(events: &mut Vec<Event>, ls: &LeaderStep, t: f64) {
    for &(kind, j) in &ls.events[..ls.n_events as usize] {
        events.push(Event { t, vehicle: VehicleId::Leader, kind, obstacle: j });
    }
}

/// The most steps [`Simulation::step_to_end`] takes at a time, each pack of followers its
/// steps in a row. At q = 100,000 with no obstacle, a pack's steps then run from the
/// first-level cache rather than from memory.
pub const BLOCK_STEPS: u64 = 32;

/// The steps `n..n + b` of a block ([`Simulation::advance_block`]), for [`run_block`].
struct BlockSteps<'a> {
    params: &'a SupervisorParams,
    field: &'a ObstacleField,
    controller: &'a FormationController,
    ring: &'a Ring,
    /// The leader's steps planned ([`Leader::next`]).
    planned: u64,
    n: u64,
    b: u64,
}

/// The first divergence of a block: its step (from the block's first, 0-based), the
/// follower, and what diverged (as [`Cold::diverged`]).
#[derive(Debug, Clone, Copy)]
struct BlockDivergence {
    step: u64,
    follower: usize,
    diverged: (f64, &'static str, f64),
}

impl BlockDivergence {
    /// The earlier of two (by step, then by follower).
    fn first(a: Option<Self>, b: Option<Self>) -> Option<Self> {
        match (a, b) {
            (Some(x), Some(y)) => Some(if (y.step, y.follower) < (x.step, x.follower) { y } else { x }),
            (x, None) => x,
            (None, y) => y,
        }
    }
}

/// Steps every pack of `block` through the steps of `steps`, sequentially or (with
/// `parallel`, as [`run_followers`]) with rayon, and returns the first divergence (the
/// block's follower indices) and the steps taken: all of them, or, among obstacles (one
/// pack), up to the first that leaves a follower busy. A pack stops at its first divergence.
fn run_block(
    parallel: bool,
    block: Block<'_>,
    steps: &BlockSteps<'_>,
    m: usize,
    scratch: Scratches<'_>,
    rec: Option<BlockRecording<'_>>,
    rows: Option<BlockRows<'_>>,
) -> (Option<BlockDivergence>, u64) {
    #[cfg(feature = "parallel")]
    if parallel {
        // (A parallel block has at least `PARALLEL_MIN_FOLLOWERS` followers, several packs:
        // it records nothing.)
        debug_assert!(rec.is_none() && rows.is_none());
        return run_block_parallel(block, steps, m, scratch.threads);
    }
    let _ = parallel;
    run_block_sequential(block, steps, m, scratch.main, rec, rows)
}

#[cfg(feature = "parallel")]
fn run_block_parallel(
    block: Block<'_>,
    steps: &BlockSteps<'_>,
    m: usize,
    threads: &ThreadScratch,
) -> (Option<BlockDivergence>, u64) {
    split_join(
        block,
        m,
        &|b| threads.with(|s| run_block_sequential(b, steps, m, s, None, None)),
        &|(da, ta), (db, tb), k| {
            let db = db.map(|d| BlockDivergence { follower: d.follower + k, ..d });
            (BlockDivergence::first(da, db), ta.min(tb))
        },
    )
}

/// [`run_block`] on one thread: pack after pack, each through its steps; with `rec` (a block
/// of one pack) each recorded step's row as [`Simulation::advance`] records it, with `rows`
/// (several packs) each pack's slots of the rows appended before the block.
fn run_block_sequential(
    block: Block<'_>,
    steps: &BlockSteps<'_>,
    m: usize,
    scratch: &mut Scratch,
    mut rec: Option<BlockRecording<'_>>,
    mut rows: Option<BlockRows<'_>>,
) -> (Option<BlockDivergence>, u64) {
    let Block { packs, cold, min_level, .. } = block;
    let len = steps.ring.len();
    let first_slot = steps.ring.slot(steps.n);
    let mut first = None;
    // Among obstacles (a block of one pack, `Simulation::block_len`) the block ends after the
    // first step that leaves a follower busy: its switching rules, and their events, belong
    // to the next step, taken by `Simulation::step`.
    debug_assert!(steps.field.is_empty() || packs.len() == 1);
    debug_assert!(rec.is_none() || packs.len() == 1);
    debug_assert!(rows.is_none() || rec.is_none());
    let mut taken = steps.b;
    for (p, cold) in cold.chunks_mut(W).enumerate() {
        if let Some(next) = packs.get(p + 1) {
            prefetch(next);
        }
        let pack = &mut packs[p];
        let min_level = &mut min_level[p * W * m..(p * W + cold.len()) * m];
        let mut slot = first_slot;
        for j in 0..steps.b {
            let n = steps.n + j;
            let cx = StepContext {
                params: steps.params,
                field: steps.field,
                controller: steps.controller,
                ring: steps.ring,
                planned: steps.planned,
                ls: &steps.ring[slot],
                n,
                t: n as f64 * steps.params.dt,
                integrate: true,
            };
            match rec.as_mut().filter(|r| n.is_multiple_of(r.every)) {
                // A recorded step: its row, as `Simulation::advance` writes it.
                Some(r) => {
                    push_leader_row([&mut *r.times, &mut *r.leader], r.modes, r.obstacles, cx.t, cx.ls);
                    let rows =
                        Rows::Push { states: r.states, controls: r.controls, modes: r.modes, obstacles: r.obstacles };
                    let mut block_rec = Some(RecBlock { rows, errors: &mut r.errors[..] });
                    step_pack::<false>(pack, cold, &cx, &mut block_rec, 0, min_level, m, scratch, None);
                    r.formation_error.push(formation_error(r.errors));
                }
                None => match rows.as_mut().and_then(|r| r.row_of(n).map(|row| (r, row))) {
                    // A recorded step of several packs: this pack's slots of its row.
                    Some((r, row)) => {
                        let mut block_rec = Some(r.pack_slots(row, p, cold.len()));
                        step_pack::<false>(pack, cold, &cx, &mut block_rec, 0, min_level, m, scratch, None);
                        r.fold_errors(row, cold.len());
                    }
                    None => step_pack::<false>(pack, cold, &cx, &mut None, 0, min_level, m, scratch, None),
                },
            }
            slot = if slot + 1 == len { 0 } else { slot + 1 };
            // Only lanes stepped one at a time can diverge (idle followers have no events to
            // report: `Lane::step_idle`).
            let mut slow = pack.slow;
            let mut diverged = None;
            while slow != 0 {
                let l = slow.trailing_zeros() as usize;
                slow &= slow - 1;
                debug_assert_eq!(cold[l].n_events, 0);
                if let Some(d) = cold[l].diverged {
                    diverged = Some(BlockDivergence { step: j, follower: p * W + l, diverged: d });
                    break;
                }
            }
            if diverged.is_some() {
                first = BlockDivergence::first(first, diverged);
                break;
            }
            if pack.busy != 0 {
                taken = j + 1;
                break;
            }
        }
        // The levels still batched (slots in this pack's rows).
        scratch.levels.flush(steps.params, steps.field, min_level, None);
    }
    (first, taken)
}

/// With [`SimOptions::parallel`], followers are stepped with rayon only from this many on:
/// below it a step is a few microseconds, about what handing work to another thread and
/// waiting for it costs.
pub const PARALLEL_MIN_FOLLOWERS: usize = 256;

/// Followers per rayon task (the recursive halving stops at this size).
#[cfg(feature = "parallel")]
const PARALLEL_GRAIN: usize = 256;

/// Steps every follower of `block`, sequentially or (with `parallel`:
/// [`Simulation::steps_in_parallel`], at least [`PARALLEL_MIN_FOLLOWERS`] followers on a rayon
/// worker thread, and the block's recording in [`Rows::Slots`]) with rayon, halving the
/// block recursively with `rayon::join` (stack-allocated jobs on the worker's own deque, no
/// heap allocation). Each follower's step reads only shared data and writes only its own state
/// and slots, so the result is the same bit for bit either way.
///
/// From a thread outside every rayon pool the step stays sequential: handing work to a pool
/// from outside goes through rayon's global injector, which allocates a block every 63
/// hand-offs, and [`Simulation::step`] must not allocate. [`Simulation::run`] and
/// [`Simulation::step_to_end`] move their loop onto a pool thread.
fn run_followers(
    parallel: bool,
    block: Block<'_>,
    cx: &StepContext<'_>,
    m: usize,
    scratch: Scratches<'_>,
    ahead: Option<&mut PathAhead<'_>>,
) {
    #[cfg(feature = "parallel")]
    if parallel {
        run_parallel(block, cx, m, scratch.threads);
        return;
    }
    let _ = parallel;
    run_sequential(block, cx, m, scratch.main, ahead);
}

#[cfg(feature = "parallel")]
fn run_parallel(block: Block<'_>, cx: &StepContext<'_>, m: usize, threads: &ThreadScratch) {
    split_join(block, m, &|b| threads.with(|s| run_sequential(b, cx, m, s, None)), &|(), (), _| ());
}

/// The scratch of a step: the sequential step's, and the parallel step's threads'.
struct Scratches<'a> {
    main: &'a mut Scratch,
    #[cfg(feature = "parallel")]
    threads: &'a ThreadScratch,
}

/// Halves `block` recursively with `rayon::join` (stack-allocated jobs on the worker's own
/// deque) down to [`PARALLEL_GRAIN`] followers, runs `leaf` on each part, and combines the two
/// halves' results with `join(first, second, k)`, `k` the second half's first follower in the
/// block.
#[cfg(feature = "parallel")]
fn split_join<R: Send>(
    block: Block<'_>,
    m: usize,
    leaf: &(impl Fn(Block<'_>) -> R + Sync),
    join: &(impl Fn(R, R, usize) -> R + Sync),
) -> R {
    if block.cold.len() <= PARALLEL_GRAIN {
        return leaf(block);
    }
    let half = block.packs.len() / 2;
    let (a, b) = block.split_at(half, m);
    let (ra, rb) = rayon::join(|| split_join(a, m, leaf, join), || split_join(b, m, leaf, join));
    join(ra, rb, half * W)
}

/// Steps (or, at the final record, records) every follower of `block` in index order (the
/// gathered ones, [`Gather`], a dense pack at a time once a pack's worth is held, the rest at
/// the end); `scratch` is [`step_pack`]'s, and `ahead` goes to the first pack's step.
fn run_sequential(
    block: Block<'_>,
    cx: &StepContext<'_>,
    m: usize,
    scratch: &mut Scratch,
    mut ahead: Option<&mut PathAhead<'_>>,
) {
    let Block { packs, cold, min_level, mut rec } = block;
    if let Some(g) = scratch.gather.as_mut() {
        // (Empty after every step; a step that unwound part-way leaves nothing behind.)
        (g.start, g.n) = (0, 0);
    }
    let q = cold.len();
    for p in 0..q.div_ceil(W) {
        if let Some(next) = packs.get(p + PREFETCH_AHEAD) {
            prefetch(next);
        }
        let (pack, lanes) = (&mut packs[p], &mut cold[p * W..((p + 1) * W).min(q)]);
        if cx.integrate {
            step_pack::<true>(pack, lanes, cx, &mut rec, p * W, min_level, m, scratch, ahead.take());
            // A dense pack's worth of gathered lanes: their step.
            if let Some(g) = scratch.gather.as_mut().filter(|g| g.n >= W) {
                g.step_oldest(
                    packs,
                    cold,
                    &mut Levels::batched(&mut scratch.levels, min_level, m, &mut scratch.plans),
                    cx,
                );
            }
        } else {
            record_pack(pack, lanes, cx, &mut rec, p * W);
        }
    }
    // The lanes still gathered.
    if let Some(g) = scratch.gather.as_mut() {
        while g.n > 0 {
            g.step_oldest(packs, cold, &mut Levels::batched(&mut scratch.levels, min_level, m, &mut scratch.plans), cx);
        }
    }
    // The levels still batched, and the plans they requested.
    scratch.levels.flush(cx.params, cx.field, min_level, scratch.plans.as_deref_mut());
    if let Some(p) = scratch.plans.as_deref_mut() {
        p.end_step();
    }
}

/// How many packs ahead of the one being stepped [`run_sequential`] prefetches: at
/// q = 100,000 (16 MB of packs, beyond the caches) one step of the idle followers ran at
/// 31–33 M follower-steps/s without prefetching and 35.6–36 M with it, 2 or 4 packs ahead
/// alike (34 M at 1), alternating binaries on the AVX-512 path.
const PREFETCH_AHEAD: usize = 2;

/// Asks the processor to bring `pack` into the first-level cache ahead of its step (a hint:
/// nothing else happens, on any processor).
#[inline(always)]
fn prefetch(pack: &Pack) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let base = (pack as *const Pack).cast::<i8>();
        for off in (0..std::mem::size_of::<Pack>()).step_by(64) {
            // SAFETY: `_mm_prefetch` needs SSE, which every x86-64 processor has; a prefetch
            // reads and writes nothing architecturally and never faults, and `base + off` lies
            // inside `pack`.
            #[allow(unsafe_code)]
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(base.wrapping_add(off))
            };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = pack;
}

/// Builds and runs a simulation of a scenario with `options`, which are the run's options
/// whatever the scenario's own `simulation` section says: `simulate(&s, &s.simulation.options())`
/// runs it as its file asks (as the Python `tvset.simulate` does by default).
///
/// # Errors
/// Validation errors of the scenario and of [`Simulation::new`]; [`Error::Diverged`].
pub fn simulate(scenario: &crate::scenario::Scenario, options: &SimOptions) -> Result<SimResult> {
    simulate_with_buffers(scenario, options, RecordBuffers::default())
}

/// [`simulate`], recording into `buffers` ([`Simulation::with_buffers`]): the same result,
/// bit for bit. A loop of runs can pass each result's buffers to the next.
///
/// ```
/// use tvset_core::scenario::Scenario;
/// use tvset_core::sim::{simulate, simulate_with_buffers, RecordBuffers, SimOptions};
///
/// let opts = SimOptions { t_end: 2.0, ..SimOptions::default() };
/// let mut buffers = RecordBuffers::default();
/// for c0 in [0.1, 0.2, 0.4] {
///     let mut s = Scenario::paper();
///     s.controller.c0 = c0;
///     let r = simulate_with_buffers(&s, &opts, buffers)?;
///     assert_eq!(r, simulate(&s, &opts)?);
///     buffers = r.into_buffers();
/// }
/// # Ok::<(), tvset_core::Error>(())
/// ```
///
/// # Errors
/// As [`simulate`].
pub fn simulate_with_buffers(
    scenario: &crate::scenario::Scenario,
    options: &SimOptions,
    buffers: RecordBuffers,
) -> Result<SimResult> {
    let model = scenario.model()?;
    Simulation::with_buffers(&model, options, buffers)?.run()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// `Scenario::grid(600, 60)` run for 3 s.
    fn grid_run(record_every: usize, parallel: bool) -> Simulation {
        let opts = SimOptions { t_end: 3.0, dt: 0.01, record_every, parallel, ..Default::default() };
        let mut sim = Simulation::new(&Scenario::grid(600, 60).model().unwrap(), &opts).unwrap();
        while !sim.finished() {
            sim.step().unwrap();
        }
        sim
    }

    /// Among obstacles a single pack of followers takes blocks of steps wherever every
    /// follower is idle, each cut at the first step that brings one near an obstacle, and
    /// ends as step-by-step stepping does, bit for bit: the paper preset (two followers,
    /// levels folded directly) most of its steps, and grids of 7 and 24 followers (levels
    /// batched, plans integrated ahead) among obstacles, recording nothing or every step
    /// (one pack records its rows inside its blocks: as many steps in blocks either way).
    /// (More cases, and both policies, in `tests/block_steps.rs`.)
    #[test]
    fn one_pack_takes_blocks_among_obstacles() {
        // The preset with the two obstacles by the followers' starts moved 55 m on, beyond the
        // third: the followers start idle, away from every obstacle, and blocks are cut on
        // each approach.
        let mut later = Scenario::paper();
        later.obstacles[..2].iter_mut().for_each(|o| o.center[0] += 55.0);
        for (case, record_every) in [
            ("paper", Scenario::paper(), 80.0, 4000, 1),
            ("paper, obstacles moved on", later, 80.0, 5000, 3),
            ("grid(7, 3)", Scenario::grid(7, 3), 30.0, 1000, 1),
            ("grid(24, 6)", Scenario::grid(24, 6), 30.0, 400, 1),
        ]
        .into_iter()
        .flat_map(|case| [0, 1].map(|record_every| (case.clone(), record_every)))
        {
            let ((name, scenario, t_end, min_blocked, min_cut), record_every) = (case, record_every);
            let name = format!("{name}, record_every = {record_every}");
            let opts = SimOptions { t_end, dt: 0.01, record_every, ..Default::default() };
            let model = scenario.model().unwrap();
            let mut sim = Simulation::new(&model, &opts).unwrap();
            let (mut blocked, mut cut) = (0, 0);
            while !sim.finished() {
                match sim.block_len(sim.any_busy()) {
                    b if b >= 2 => {
                        let n = sim.n;
                        sim.advance_block(b).unwrap();
                        let taken = sim.n - n;
                        assert!((1..=b).contains(&taken), "{name}");
                        // A block cut short ends with a follower near an obstacle.
                        if taken < b {
                            cut += 1;
                            assert!(sim.packs[0].busy != 0, "{name}: block cut at step {} all idle", sim.n);
                        }
                        blocked += taken;
                    }
                    _ => sim.step().unwrap(),
                }
            }
            assert!(blocked >= min_blocked && cut >= min_cut, "{name}: {blocked} steps in blocks, {cut} cut short");
            let mut alone = Simulation::new(&model, &opts).unwrap();
            while !alone.finished() {
                alone.step().unwrap();
            }
            let (a, b) = (sim.finish().unwrap(), alone.finish().unwrap());
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{name}: blocks against steps");
        }
    }

    /// Several packs with no obstacle record inside their blocks ([`BlockRows`]): recording
    /// every step or every third, a run takes every step but the last in full blocks of
    /// [`BLOCK_STEPS`] (as recording nothing), and equals the run stepped alone by Debug bits.
    #[test]
    fn several_packs_record_inside_their_blocks() {
        for (q, record_every) in [(25, 1), (60, 3), (100, 1), (49, 0)] {
            let opts = SimOptions { t_end: 3.21, dt: 0.01, record_every, ..Default::default() };
            let model = Scenario::grid(q, 0).model().unwrap();
            let mut sim = Simulation::new(&model, &opts).unwrap();
            let mut blocks = Vec::new();
            while !sim.finished() {
                match sim.block_len(sim.any_busy()) {
                    b if b >= 2 => {
                        let n = sim.n;
                        sim.advance_block(b).unwrap();
                        blocks.push(sim.n - n);
                    }
                    _ => sim.step().unwrap(),
                }
            }
            // 321 steps: ten blocks of 32, the last step alone.
            assert_eq!(blocks, vec![BLOCK_STEPS; 10], "q = {q}, record_every = {record_every}");
            let mut alone = Simulation::new(&model, &opts).unwrap();
            while !alone.finished() {
                alone.step().unwrap();
            }
            let (a, b) = (sim.finish().unwrap(), alone.finish().unwrap());
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "q = {q}: blocks against steps");
        }
    }

    /// Plans integrated ahead ([`PlanAhead`]) are what the switching rules plan with: in a
    /// grid of 600 followers among 60 obstacles every transition in takes its cycle solution
    /// from them, one request each (the results are the same bits either way:
    /// `tests/determinism.rs` compares with parallel stepping, whose steps integrate every
    /// plan themselves).
    #[test]
    fn plans_integrated_ahead_are_taken() {
        let sim = grid_run(0, false);
        let detected = sim.events().iter().filter(|e| e.kind == EventKind::Detected).count() as u64;
        let hits = sim.scratch.plans.as_ref().map_or(0, |p| p.hits);
        let requests = sim.scratch.plans.as_ref().map_or(0, |p| p.requests);
        // (Every detection here is of an obstacle below the safety level along the step, the
        // level that requested it.)
        assert!(
            detected >= 60 && hits == detected && requests == detected,
            "{detected} detected, {hits} plans taken, {requests} requested"
        );
    }

    /// The detection takes the levels along the step just taken from those its end computed
    /// (`PlanAhead::keep_level`, the same bits: `tests/follower_alone.rs` compares with
    /// followers stepped alone, whose detection computes its own), all but a few.
    #[test]
    fn detections_take_the_levels_of_the_step_s_end() {
        let sim = grid_run(0, false);
        let p = sim.scratch.plans.as_ref().expect("a wide formation among obstacles plans ahead");
        let (asks, hits) = (p.level_asks.get(), p.level_hits.get());
        assert!(asks >= 1000 && hits * 100 >= asks * 95, "{hits} of {asks} levels taken");
    }

    /// The lanes gathered over a run of `Scenario::grid(600, 60)`.
    fn gathered(record_every: usize, parallel: bool) -> u64 {
        grid_run(record_every, parallel).scratch.gather.map_or(0, |g| g.pushed)
    }

    /// The gathered cycle lanes' stage kinematics ([`CycleLanes::fill_stages`], vectorized) and
    /// [`reference_stages`]' for [`Reference::Cycle`] (both [`CycleParts::rk4_stages`]) are
    /// RK4 of eq 34 with nalgebra's matrix arithmetic
    /// ([`LimitCycle::velocity_and_acceleration`]), bit for bit, on every instruction set this processor has, for cycles of every shape, size,
    /// rotation and direction and states near and far (to level 100) from them; lanes not on
    /// a cycle keep their targets.
    #[test]
    fn cycle_lanes_are_reference_stages_bit_for_bit() {
        use crate::ellipse::Ellipse;

        let mut state = 3u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut isas = vec![Isa::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                isas.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                isas.push(Isa::Avx512);
            }
        }
        for n in 0..300 {
            let dt = [0.001, 0.01, 0.05][n % 3];
            let mut cy = CycleLanes::default();
            let mut want = Vec::new();
            for g in 0..W {
                let e = Ellipse::new(
                    Vector2::new(40.0 * next() - 20.0, 40.0 * next() - 20.0),
                    0.1 + 5.0 * next(),
                    0.1 + 5.0 * next(),
                    6.3 * next(),
                )
                .unwrap();
                let cycle = LimitCycle::new(e, if next() < 0.5 { 0.5 + next() } else { -0.5 - next() }).unwrap();
                // A point at level l ∈ (−1, 100).
                let (r, phi) = ((next() * 101.0).sqrt(), 6.3 * next());
                let z = e.from_unit(&Vector2::new(r * phi.cos(), r * phi.sin()));
                if g % 5 != 3 {
                    cy.set(g, z, &cycle);
                }
                // RK4 of eq 34 with nalgebra's arithmetic (`LimitCycle::velocity_and_acceleration`).
                let at = |p: Vector2<f64>| {
                    let (f, a) = cycle.velocity_and_acceleration(&p);
                    Kinematics::new(p, f, a)
                };
                let c1 = at(z);
                let c2 = at(z + 0.5 * dt * c1.vel);
                let c3 = at(z + 0.5 * dt * c2.vel);
                let c4 = at(z + dt * c3.vel);
                let z_next = z + (dt / 6.0) * (c1.vel + 2.0 * c2.vel + 2.0 * c3.vel + c4.vel);
                // `reference_stages` (the scalar path) gives the same.
                let (kins, z1) = reference_stages(&Reference::Cycle { z, cycle }, 0.0, dt, |_| unreachable!());
                let bits = |k: &Kinematics| [k.pos, k.vel, k.acc].map(|v| [v.x.to_bits(), v.y.to_bits()]);
                assert_eq!(kins.map(|k| bits(&k)), [c1, c2, c3, c4].map(|k| bits(&k)), "case {n}, lane {g}");
                assert_eq!(z1.map(|v| [v.x.to_bits(), v.y.to_bits()]), Some([z_next.x.to_bits(), z_next.y.to_bits()]));
                want.push(([c1, c2, c3, c4], Some(z_next)));
            }
            for &isa in &isas {
                let mut targets = LaneTargets::<W>::default();
                targets.stages[2][4][3] = 7.0;
                let c = cy;
                // SAFETY: each instruction set is run only where it is detected.
                #[allow(unsafe_code)]
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => unsafe { cycle_stages_avx512(&c, dt, &mut targets) },
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => unsafe { cycle_stages_avx2(&c, dt, &mut targets) },
                    _ => cycle_stages(&c, dt, &mut targets),
                }
                for (g, (kins, z_next)) in want.iter().enumerate() {
                    if g % 5 == 3 {
                        assert_eq!(targets.z_next[g], None, "{isa:?}: lane {g} not on a cycle");
                        let kept = if g == 3 { 7.0f64 } else { 0.0 };
                        assert_eq!(targets.stages[2][4][g].to_bits(), kept.to_bits(), "{isa:?}: lane {g}'s targets");
                        continue;
                    }
                    let z = targets.z_next[g].unwrap();
                    assert_eq!(
                        [z.x.to_bits(), z.y.to_bits()],
                        [z_next.unwrap().x.to_bits(), z_next.unwrap().y.to_bits()],
                        "{isa:?}, case {n}, lane {g}: next state"
                    );
                    for (k, kin) in kins.iter().enumerate() {
                        let w = [kin.pos.x, kin.pos.y, kin.vel.x, kin.vel.y, kin.acc.x, kin.acc.y];
                        for (i, v) in w.iter().enumerate() {
                            assert_eq!(
                                targets.stages[k][i][g].to_bits(),
                                v.to_bits(),
                                "{isa:?}, case {n}, lane {g}, stage {k}, component {i}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// A run recording nothing gathers its avoiding followers (many: 60 of them circle their
    /// obstacles for seconds), a run recording every step gathers none: so
    /// `tests/gathered_step.rs`, which compares the two bit for bit, compares the gathered
    /// step with the scalar one.
    #[test]
    fn only_unrecorded_steps_gather() {
        assert!(gathered(0, false) > 60 * 100, "{} lanes gathered", gathered(0, false));
        assert_eq!(gathered(1, false), 0);
    }
}
