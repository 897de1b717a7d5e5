//! The avoidance supervisor: which reference each vehicle tracks, and when it switches.
//!
//! Every vehicle — the virtual leader and each follower — has one [`Supervisor`] that runs
//! through the modes of the paper (Section IV):
//!
//! ```text
//! Nominal ──detect j──▶ TransitionIn(j) ──T_in──▶ OnCycle(j) ──exit──▶ TransitionOut(j) ──T_out──▶ Nominal
//! ```
//!
//! * **Nominal**: the leader follows its path; a follower tracks its formation target `p_i`
//!   (eq 28).
//! * **TransitionIn(j)**: a quintic (eq 35) from the vehicle's state to a solution of the
//!   limit-cycle ODE (eq 34) around obstacle `j`.
//! * **OnCycle(j)**: the reference is that ODE solution `x̃(t)`, tracked as the target set of
//!   eqs 36–37: `p̃ = [x̃ + x_c, ẋ̃]`, with rate `[ẋ̃, ẍ̃] = [f, J f]` and feed-forward `J f`.
//! * **TransitionOut(j)**: a quintic from the vehicle's state to its nominal reference `T_out`
//!   later.
//!
//! A vehicle's *virtual* reference is where it would be had there been no obstacle: the
//! leader's nominal path; a follower's formation target `p_i` (leader's reference + offset).
//!
//! # Policies
//!
//! ## `Paper` — the literal rules, for reproduction
//! * Detection: the vehicle is inside the safety region `l < k` of an obstacle (the paper
//!   prints `l > k`; the region meant is `l < k`), checked in nominal mode at each step and
//!   over each step's interpolant.
//! * Leader: a quintic of duration `T_in` onto the cycle solution started where it is; on the
//!   cycle it leaves as soon as the segment from its position to its virtual position does not
//!   pass through the ellipse (SPEC §5), by a quintic of duration `T_out` to its nominal path.
//!   Nothing is checked.
//! * Follower: its target set switches at once to the cycle solution started at its position
//!   (eqs 36–38), and back to `p_i` as soon as the same segment test passes.
//!
//! SPEC §6 documents how this fails: premature exits and chattering, followers overshooting
//! into the ellipse, unchecked transition curves, unbounded orbiting.
//!
//! ## `Guarded` — the default, with guarantees
//! * **Detection**: inside the safety region `l < k` (at the step's end or anywhere on its
//!   cubic interpolant), approaching (`l̇ = ∇l·v < 0`) and *on its way*: the ray along the
//!   vehicle's velocity, or the parabola `p + v τ + a τ²/2` over 3 s, passes through the
//!   avoidance ellipse. An obstacle the vehicle has just left is not re-detected until the
//!   vehicle has left its safety region, unless the ray meets the ellipse within
//!   `emergency_time`. Up to four detected obstacles are considered, most urgent first.
//!   Where the next step would cross more than half the band (the level at
//!   `p + v dt + a dt²/2` below `k/2`), the region counts as reached a step early: detected
//!   deep inside it, a vehicle on a thin ellipse at speed, or with a small `k`, was left a
//!   two-step transition in and ended inside (min `l` = −0.12 and −0.074 in a stress search;
//!   both stay out now). Ordinary runs, whose steps cross a small part of the band, are
//!   unchanged.
//! * **Transition in**: a quintic (eq 35) from the vehicle's *actual* position, velocity and
//!   acceleration to the cycle solution that starts at its position (so a follower tracks it
//!   with `V = 0`). The plan — the quintic and the cycle solution's approach to the ellipse
//!   after it, until its level is below `1e-3` — is checked at every simulation step against
//!   every obstacle (the level along each step's cubic interpolant, SPEC §8), and its cycle
//!   solution must keep eq 16's level identity under RK4 ([`keeps_level_identity`]: from far
//!   outside an ellipse, at a large `dt`, RK4's step of eq 16 is unstable); if it would enter
//!   an ellipse, shorter durations `T_in/2, T_in/4, …` (down to two steps) are tried, and the
//!   next detected obstacle. With no clear plan the vehicle keeps its current reference and
//!   plans again at the next step while that is safe to wait for (a transition out verified
//!   clear for now; or, in nominal mode, no ellipse within 0.25 s along the velocity ray); a
//!   vehicle leaving a cycle may also go back onto it (a *return*, see **Returns**). Only when
//!   it cannot wait does it take the best plan found.
//! * **Exit** (only once on the cycle, tried every 0.05 s): (i) the segment from the vehicle
//!   to its virtual position does not pass through the ellipse (beyond `1e-6`: RK4's invariant
//!   cycle sits within `O(dt⁴)` of the ellipse), (ii) the virtual reference's future over the
//!   look-ahead horizon does not pass through it either (the virtual position is *past* the
//!   obstacle — this is what stops premature exits and chattering), and (iii) a quintic
//!   *blend* ([`blend`]) from the cycle solution, which keeps being integrated, to the virtual
//!   reference over `T_out` (else `2T_out`, `3T_out`, `T_out/2`, within the horizon) stays out of
//!   this ellipse, and out of every other one until it first enters that one's safety region
//!   (after at least `T_in`), and is not much faster than the motions it joins (peak speed at
//!   most twice the larger of the vehicle's and the virtual reference's, plus 1).
//!   (iv) **Handover**: where the blend first enters another obstacle's safety region, the
//!   transition in that detection will plan there — from the blend's kinematics at that step,
//!   onto that obstacle's cycle on the side detection would choose, `T_in` first, then
//!   `T_in/2, …` — must be clear with a duration of at least `T_in/2` (a *gentle* handover).
//!   A clear but shorter plan is too violent to track: a blend that catches up with a virtual
//!   reference that has run far ahead (speeds of 10–20) reaches the next safety region with no
//!   room to slow down, and the only clear plan then sheds that speed in a few steps (seed 1860:
//!   six steps, `|u| ≈ 300`); the follower's RK4 step lags such a quintic by about `1e-5`, and
//!   the cycle solution after it approaches the ellipse with no margin, so the lag ends up
//!   inside it (min `l` = −4.9e-6). The blend taken is the first calm one with a gentle
//!   handover; failing that the slowest clear one with a gentle handover; failing that (no
//!   blend has one) the first calm clear blend, else the slowest clear blend, as without the
//!   handover rule (staying on the cycle until a gentle one appears lets the virtual reference
//!   run further ahead, which makes every later exit faster, and in the random suite did more
//!   harm than good).
//! * **Returns** (guarded): an *encounter* of obstacle `j` begins with a detection of `j` and
//!   ends when the vehicle detects another obstacle, or has rejoined and left `j`'s safety
//!   region. Within it, a *return* is a detection of `j` again: going back onto its cycle during
//!   the transition out, or an emergency re-detection before the vehicle has left its safety
//!   region. Returns are bounded:
//!   - after a first return, when the transition out fails again (no clear plan onto the newly
//!     detected obstacles with their own directions), the obstacles whose direction the file
//!     fixed are tried reversed (as in the emergency rule below) *before* going back: the same
//!     exit failing twice is a livelock (the virtual reference runs further ahead at each try, so
//!     it does not get better), not something to wait out;
//!   - after [`MAX_RETURNS`] returns the vehicle *holds* on the cycle: it leaves only by a blend
//!     clear of every other obstacle's safety region all along, one that needs no further switch
//!     before it rejoins; failing that it keeps circulating, and the liveness rule flags it.
//!
//!   So an encounter has at most `1 + MAX_RETURNS` detections of its obstacle, unless going back
//!   is the only clear plan left (safety before the bound).
//! * **Liveness**: the angle travelled on the cycle is accumulated in the ellipse's unit-circle
//!   frame over the whole encounter — every stint on the cycle, returns included (a return does
//!   not reset it); past `max_revolutions` full turns a [`EventKind::Blocked`] event is emitted
//!   once and the vehicle is flagged ([`Supervisor::blocked`]). It keeps circulating safely and
//!   keeps trying to exit (by the hold rule's blend once its returns are used up), from then on
//!   only by a *calm* blend (see **Exit** (iii)): its virtual reference has run far ahead while
//!   it circled, so a blend catching up with it is fast (the candidates of flagged vehicles in
//!   the digest's random runs peaked at 25 m/s at the median, up to 228), and in a stress search
//!   such exits (43 and 410 m/s) carried a leader's followers through safety bands within a
//!   step. So a flagged vehicle usually circles to the end of the run: safety before liveness.
//! * **Direction** ([`Rotation::Auto`] obstacles): at detection the supervisor picks the side
//!   whose detour deviates less from the nominal path ([`preferred_side`]): for each direction
//!   it integrates the cycle solution from the vehicle's position against the virtual
//!   reference's future until the exit's line-of-sight tests would pass, and compares
//!   `∫ |x − v| dt` ([`detour_cost`]). It plans onto the cheaper cycle; if no clear plan exists on
//!   that side, it tries the other. The side is stored with the encounter and used by the cycle,
//!   the exit checks and the transition out until the vehicle rejoins (going back onto a cycle
//!   being left keeps it too, and so does meeting the same obstacle again within the look-ahead
//!   horizon after rejoining): no flip-flopping. Both policies choose the side this way.
//! * **Emergency reversal** (guarded): when no plan onto any detected obstacle is clear with the
//!   obstacles' own directions (nor, while leaving a cycle, back onto it) and waiting is not
//!   safe (or, after a return, before going back: see **Returns**), an obstacle whose direction
//!   the file fixed is tried turning the other way. Safety comes before the direction asked for;
//!   the reversal is kept for the encounter.
//! * Detection of *another* obstacle is active in nominal mode and during a transition out
//!   (which it then replaces); the transitions in and the cycle are clear of all other
//!   obstacles by the checks above and because avoidance ellipses do not overlap.
//!
//! Each encounter is one entry and one exit; every reference is continuous in position and
//! velocity at every switch (the transition in starts at the vehicle's own state, the blend at
//! the cycle solution it was tracking). The random-scenario suite (`tests/random_scenarios.rs`)
//! measures how far this holds: its 500 default seeds all pass, with fixed directions and with
//! [`Rotation::Auto`]. Before the return rules, a vehicle whose exit ran into a second obstacle
//! it could not plan round went back onto the first again and again (39 detections in seed 172),
//! and, the angle being reset at each return, was never flagged blocked.

use std::f64::consts::TAU;

use nalgebra::Vector2;

use crate::ellipse::Ellipse;
use crate::error::{finite, positive, Error, Result, VehicleId};
use crate::kinematics::Kinematics;
use crate::level_batch::{LevelBatch, BATCH};
use crate::limit_cycle::LimitCycle;
use crate::obstacle::{ObstacleField, Rotation};
use crate::quintic::Quintic;

/// Which switching rules the supervisor applies (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// The paper's rules, literally.
    Paper,
    /// The guarded rules (default).
    #[default]
    Guarded,
}

impl Policy {
    /// `"paper"` or `"guarded"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Policy::Paper => "paper",
            Policy::Guarded => "guarded",
        }
    }
    /// Parses `"paper"` or `"guarded"`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `policy`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Policy::Paper),
            "guarded" => Ok(Policy::Guarded),
            other => Err(Error::invalid("policy", format!("{other:?}"), "\"guarded\" or \"paper\"")),
        }
    }
}

/// [`Policy::as_str`].
impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// [`Policy::parse`].
impl std::str::FromStr for Policy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Policy::parse(s)
    }
}

/// The supervisor's parameters. The paper gives none of these values; the defaults are the
/// ones SPEC §6's reference implementation used (`k = 1`, 1 s in, 2 s out).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceConfig {
    /// The switching rules. Default [`Policy::Guarded`].
    pub policy: Policy,
    /// The safety level `k > 0`: detection happens inside `l < k`. Default 1.
    pub safety_level: f64,
    /// Duration `T_in` of the quintic onto the cycle, seconds. Default 1.
    pub transition_in: f64,
    /// Duration `T_out` of the quintic back to the nominal reference, seconds. Default 2.
    pub transition_out: f64,
    /// Full turns on a cycle, over one encounter (returns onto it included), after which a
    /// vehicle is reported blocked; from then on it leaves the cycle only by a calm blend, so it
    /// usually circles to the end of the run (module docs, **Liveness**). Default 2.
    pub max_revolutions: f64,
    /// Look-ahead horizon over which the virtual reference must be past an obstacle before a
    /// guarded exit, seconds; at least `transition_out`. Default 6.
    pub lookahead: f64,
    /// A just-left obstacle is re-detected only if the velocity ray meets it within this
    /// time, seconds. Default 1.
    pub emergency_time: f64,
}

impl Default for AvoidanceConfig {
    fn default() -> Self {
        AvoidanceConfig {
            policy: Policy::Guarded,
            safety_level: 1.0,
            transition_in: 1.0,
            transition_out: 2.0,
            max_revolutions: 2.0,
            lookahead: 6.0,
            emergency_time: 1.0,
        }
    }
}

impl AvoidanceConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] / [`Error::NonFinite`] naming `avoidance.<field>`.
    pub fn validate(&self) -> Result<()> {
        positive("avoidance.safety_level", self.safety_level)?;
        positive("avoidance.transition_in", self.transition_in)?;
        positive("avoidance.transition_out", self.transition_out)?;
        positive("avoidance.max_revolutions", self.max_revolutions)?;
        positive("avoidance.lookahead", self.lookahead)?;
        finite("avoidance.emergency_time", self.emergency_time)?;
        if self.emergency_time < 0.0 {
            return Err(Error::invalid("avoidance.emergency_time", self.emergency_time, "a time >= 0"));
        }
        if self.lookahead < self.transition_out {
            return Err(Error::invalid(
                "avoidance.lookahead",
                self.lookahead,
                format!("a horizon >= avoidance.transition_out ({})", self.transition_out),
            ));
        }
        Ok(())
    }
}

/// The four modes of a vehicle (recorded as their `u8` codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ModeKind {
    /// Tracking the nominal reference (code 0).
    Nominal = 0,
    /// On the quintic onto a cycle (code 1).
    TransitionIn = 1,
    /// On the limit-cycle solution (code 2).
    OnCycle = 2,
    /// On the quintic back to the nominal reference (code 3).
    TransitionOut = 3,
}

impl ModeKind {
    /// Every mode, in the order of their codes.
    pub const ALL: [ModeKind; 4] =
        [ModeKind::Nominal, ModeKind::TransitionIn, ModeKind::OnCycle, ModeKind::TransitionOut];

    /// `"nominal"`, `"transition_in"`, `"on_cycle"` or `"transition_out"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            ModeKind::Nominal => "nominal",
            ModeKind::TransitionIn => "transition_in",
            ModeKind::OnCycle => "on_cycle",
            ModeKind::TransitionOut => "transition_out",
        }
    }
}

/// [`ModeKind::as_str`].
impl std::fmt::Display for ModeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The mode of [`ModeKind::as_str`]'s name.
impl std::str::FromStr for ModeKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        ModeKind::ALL.into_iter().find(|m| m.as_str() == s).ok_or_else(|| {
            Error::invalid(
                "mode",
                format!("{s:?}"),
                "\"nominal\", \"transition_in\", \"on_cycle\" or \"transition_out\"",
            )
        })
    }
}

/// The mode of a recorded code ([`crate::sim::SimResult::modes`]: `mode as u8`).
impl TryFrom<u8> for ModeKind {
    type Error = Error;
    fn try_from(code: u8) -> Result<Self> {
        ModeKind::ALL.get(usize::from(code)).copied().ok_or_else(|| Error::invalid("mode", code, "a mode code 0..=3"))
    }
}

/// What happened to a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// An obstacle was detected; the transition in (or, for a paper follower, the cycle) starts.
    Detected,
    /// The reference is now the limit-cycle solution.
    ReachedCycle,
    /// The exit test passed; the transition out (or the nominal reference) starts.
    Leaving,
    /// The transition out ended; the vehicle tracks its nominal reference again.
    Rejoined,
    /// The vehicle has circled more than `max_revolutions` turns in one encounter (returns onto
    /// the cycle included) without rejoining.
    Blocked,
}

impl EventKind {
    /// Every kind of event, in the order a vehicle meets them.
    pub const ALL: [EventKind; 5] =
        [EventKind::Detected, EventKind::ReachedCycle, EventKind::Leaving, EventKind::Rejoined, EventKind::Blocked];

    /// `"detected"`, `"reached_cycle"`, `"leaving"`, `"rejoined"` or `"blocked"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            EventKind::Detected => "detected",
            EventKind::ReachedCycle => "reached_cycle",
            EventKind::Leaving => "leaving",
            EventKind::Rejoined => "rejoined",
            EventKind::Blocked => "blocked",
        }
    }
}

/// [`EventKind::as_str`].
impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The kind of [`EventKind::as_str`]'s name.
impl std::str::FromStr for EventKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| {
            Error::invalid(
                "event kind",
                format!("{s:?}"),
                "\"detected\", \"reached_cycle\", \"leaving\", \"rejoined\" or \"blocked\"",
            )
        })
    }
}

/// One entry of the event log.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Event {
    /// Simulation time.
    pub t: f64,
    /// The vehicle.
    pub vehicle: VehicleId,
    /// What happened.
    pub kind: EventKind,
    /// The obstacle concerned.
    pub obstacle: usize,
}

/// Whose supervisor this is: the leader plans on its own reference, followers track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The virtual leader.
    Leader,
    /// A follower.
    Follower,
}

/// The virtual reference's future, sampled on the simulation grid.
pub trait VirtualFuture {
    /// Kinematics `k` steps after now (`k = 0` is now; `k <=` the horizon in steps).
    fn at_step(&self, k: usize) -> Kinematics;
}

/// Returns per encounter: how many times a vehicle may go back onto the cycle of the obstacle it
/// is leaving (or re-detect it in an emergency before it has left its safety region) before it
/// *holds* on that cycle, leaving it only by a transition out that needs no further switch (see
/// the [module docs](self), **Liveness**).
pub const MAX_RETURNS: u8 = 2;

/// Bound on each of the supervisor's durations (transitions, look-ahead) in steps of `dt`.
pub const MAX_PLAN_STEPS: usize = 1_000_000;

/// The fixed numbers a supervisor needs, derived once from the configuration and `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorParams {
    /// The configuration.
    pub cfg: AvoidanceConfig,
    /// The step `dt`.
    pub dt: f64,
    /// `T_in` in steps (≥ 1).
    pub in_steps: usize,
    /// `T_out` in steps (≥ 1).
    pub out_steps: usize,
    /// The look-ahead horizon in steps (≥ `out_steps`).
    pub horizon_steps: usize,
    /// Stride, in steps, of the samples of the virtual future checked before an exit.
    pub future_stride: usize,
}

impl SupervisorParams {
    /// Derives the step counts.
    ///
    /// # Errors
    /// As [`AvoidanceConfig::validate`]; [`Error::InvalidParameter`] naming `dt` unless it is
    /// finite and > 0, or naming the `avoidance.*` duration that is more than
    /// [`MAX_PLAN_STEPS`] steps of `dt` (the leader's look-ahead is a buffer of that many
    /// planned steps, computed up front).
    pub fn new(cfg: AvoidanceConfig, dt: f64) -> Result<Self> {
        cfg.validate()?;
        positive("dt", dt)?;
        let steps = |name: &str, t: f64| {
            let n = (t / dt).round();
            if n <= MAX_PLAN_STEPS as f64 {
                Ok((n as usize).max(1))
            } else {
                Err(Error::invalid(
                    name,
                    crate::error::num(t),
                    format!(
                        "at most {MAX_PLAN_STEPS} steps of dt = {} (this is {} steps)",
                        crate::error::num(dt),
                        crate::error::num(n)
                    ),
                ))
            }
        };
        let horizon_steps = steps("avoidance.lookahead", cfg.lookahead)?;
        let out_steps = steps("avoidance.transition_out", cfg.transition_out)?;
        let in_steps = steps("avoidance.transition_in", cfg.transition_in)?;
        let horizon_steps = horizon_steps.max(out_steps);
        let future_stride = steps("dt", 0.05)?;
        Ok(SupervisorParams { cfg, dt, in_steps, out_steps, horizon_steps, future_stride })
    }
}

/// Level tolerance of a planned transition: the plan may touch, not enter, an ellipse. RK4's
/// invariant cycle lies within about `1e-8` of the ellipse (it sits slightly inside or outside,
/// by `O(dt⁴)`), so a plan that starts on the cycle may begin a hair inside; the library's
/// safety bound is `l ≥ −1e-6`.
const PLAN_TOLERANCE: f64 = 1e-7;

/// Whether the segment `p0 → p1` passes through the interior of `e` along more than
/// `1e-6` (in the ellipse's unit-circle frame): the exit tests' line of sight, which must not
/// fail because a vehicle on the cycle sits a rounding error inside the ellipse.
#[inline]
fn blocks_line_of_sight(e: &Ellipse, p0: &Vector2<f64>, p1: &Vector2<f64>) -> bool {
    let len = (e.to_unit(p1) - e.to_unit(p0)).norm();
    match e.line_interior_interval(p0, p1) {
        Some((lo, hi)) => (hi.min(1.0) - lo.max(0.0)) * len > 1e-6,
        None => len == 0.0 && e.level(p0) < -1e-6,
    }
}

/// One vehicle's supervisor state. `Copy`, fixed-size: no heap allocation, ever.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor {
    kind: ModeKind,
    obstacle: usize,
    quintic: Option<Quintic>,
    end_step: u64,
    /// The cycle state `x` (absolute) while on the cycle; the state to start from while
    /// transitioning in.
    z: Vector2<f64>,
    angle: f64,
    last_angle: f64,
    blocked: bool,
    last_cleared: Option<usize>,
    switches: u32,
    blend_t0: f64,
    blend_duration: f64,
    verified_until: u64,
    /// Whether the current encounter turns against the obstacle's cycle as given (for
    /// [`Rotation::Auto`] obstacles: clockwise; for the others: an emergency reversal).
    reversed: bool,
    /// Returns onto the obstacle of the current encounter (see [`MAX_RETURNS`]).
    returns: u8,
}

impl Default for Supervisor {
    fn default() -> Self {
        Supervisor {
            kind: ModeKind::Nominal,
            obstacle: usize::MAX,
            quintic: None,
            end_step: 0,
            z: Vector2::zeros(),
            angle: 0.0,
            last_angle: 0.0,
            blocked: false,
            last_cleared: None,
            switches: 0,
            blend_t0: 0.0,
            blend_duration: 1.0,
            verified_until: 0,
            reversed: false,
            returns: 0,
        }
    }
}

/// What the reference of a vehicle is over the next step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference {
    /// The nominal reference (path or formation target).
    Nominal,
    /// A quintic transition.
    Quintic(Quintic),
    /// The limit-cycle solution, state `z` (absolute position), around `cycle`.
    Cycle {
        /// The ODE state.
        z: Vector2<f64>,
        /// The limit cycle.
        cycle: LimitCycle,
    },
    /// The guarded transition out: the quintic blend ([`blend`]) from the limit-cycle solution
    /// (which keeps being integrated) to the nominal reference over `[t0, t0 + duration]`.
    Blend {
        /// The ODE state of the cycle solution being left.
        z: Vector2<f64>,
        /// The limit cycle.
        cycle: LimitCycle,
        /// Start of the blend.
        t0: f64,
        /// Its duration.
        duration: f64,
    },
}

impl Supervisor {
    /// A supervisor in nominal mode.
    pub fn new() -> Self {
        Supervisor::default()
    }
    /// Whether the switching rules of the next step may detect an obstacle (and plan a
    /// transition in): in nominal mode, or leaving a cycle under the guarded policy.
    #[inline]
    pub(crate) fn may_detect(&self, guarded: bool) -> bool {
        self.kind == ModeKind::Nominal || (guarded && self.kind == ModeKind::TransitionOut)
    }

    /// The current mode.
    #[inline]
    pub fn mode(&self) -> ModeKind {
        self.kind
    }
    /// The obstacle of the current encounter (`None` in nominal mode).
    #[inline]
    pub fn obstacle(&self) -> Option<usize> {
        (self.kind != ModeKind::Nominal).then_some(self.obstacle)
    }
    /// Whether the vehicle was ever reported blocked.
    #[inline]
    pub fn blocked(&self) -> bool {
        self.blocked
    }
    /// Number of mode switches so far.
    #[inline]
    pub fn switches(&self) -> u32 {
        self.switches
    }
    /// The direction of the current encounter (`None` in nominal mode): for an obstacle with
    /// [`Rotation::Auto`], the side chosen at detection, kept until the vehicle rejoins.
    #[inline]
    pub fn rotation(&self, field: &ObstacleField) -> Option<Rotation> {
        // (An emergency reversal of a fixed obstacle shows here as the other direction.)
        (self.kind != ModeKind::Nominal).then(|| {
            if field.get(self.obstacle).cycle_of(self.reversed).omega() > 0.0 {
                Rotation::CounterClockwise
            } else {
                Rotation::Clockwise
            }
        })
    }
    /// Whether [`Supervisor::supervise`] can only detect: nominal mode, and no latch on a
    /// just-cleared obstacle to release. It then does nothing at all — no switch, no event, no
    /// change of state — unless the broad phase ([`ObstacleField::for_each_near`], queried at
    /// the vehicle's position with the last step's length) finds an obstacle; so a simulator
    /// may skip it for such a vehicle when [`ObstacleField::any_near`] says there is none.
    #[inline]
    pub fn is_quiescent(&self) -> bool {
        self.kind == ModeKind::Nominal && self.last_cleared.is_none()
    }
    /// The quintic of the current transition, if any.
    #[inline]
    pub fn quintic(&self) -> Option<&Quintic> {
        self.quintic.as_ref()
    }

    /// Whether [`Supervisor::reference`] is a reference of the vehicle's own (not
    /// [`Reference::Nominal`]), without building it (a cycle's or a blend's copies its
    /// [`LimitCycle`]).
    #[inline]
    pub(crate) fn tracks_own_reference(&self) -> bool {
        match self.kind {
            ModeKind::Nominal => false,
            ModeKind::TransitionIn => self.quintic.is_some(),
            ModeKind::TransitionOut | ModeKind::OnCycle => true,
        }
    }

    /// On a cycle: the cycle solution's state and the cycle ([`Reference::Cycle`] without
    /// copying the cycle).
    #[inline]
    pub(crate) fn cycle_reference<'f>(&self, field: &'f ObstacleField) -> Option<(Vector2<f64>, &'f LimitCycle)> {
        (self.kind == ModeKind::OnCycle).then(|| (self.z, field.get(self.obstacle).cycle_of(self.reversed)))
    }

    /// The reference for the next step.
    #[inline]
    pub fn reference(&self, field: &ObstacleField) -> Reference {
        match self.kind {
            ModeKind::Nominal => Reference::Nominal,
            ModeKind::TransitionIn => match self.quintic {
                Some(q) => Reference::Quintic(q),
                None => Reference::Nominal,
            },
            ModeKind::TransitionOut => match self.quintic {
                Some(q) => Reference::Quintic(q),
                None => Reference::Blend {
                    z: self.z,
                    cycle: *field.get(self.obstacle).cycle_of(self.reversed),
                    t0: self.blend_t0,
                    duration: self.blend_duration,
                },
            },
            ModeKind::OnCycle => {
                Reference::Cycle { z: self.z, cycle: *field.get(self.obstacle).cycle_of(self.reversed) }
            }
        }
    }

    /// Stores the cycle state after a step was integrated.
    #[inline]
    pub fn set_cycle_state(&mut self, z: Vector2<f64>) {
        self.z = z;
    }

    /// Runs the switching rules at step `step` (time `t`), for a vehicle whose kinematics are
    /// `now` and were `prev` one step earlier (`None` at the first step). Events are reported
    /// through `emit(kind, obstacle)`. No heap allocation.
    #[allow(clippy::too_many_arguments)]
    pub fn supervise<V: VirtualFuture + ?Sized>(
        &mut self,
        params: &SupervisorParams,
        field: &ObstacleField,
        role: Role,
        step: u64,
        t: f64,
        now: &Kinematics,
        prev: Option<&Kinematics>,
        virt: &V,
        emit: &mut impl FnMut(EventKind, usize),
    ) {
        self.supervise_planned(params, field, role, step, t, now, prev, virt, emit, &());
    }

    /// [`Supervisor::supervise`], with the cycle solutions of transitions in that were
    /// integrated ahead (`planned`, [`PlannedEnds`]): the same switching, the same bits.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn supervise_planned<V: VirtualFuture + ?Sized>(
        &mut self,
        params: &SupervisorParams,
        field: &ObstacleField,
        role: Role,
        step: u64,
        t: f64,
        now: &Kinematics,
        prev: Option<&Kinematics>,
        virt: &V,
        emit: &mut impl FnMut(EventKind, usize),
        planned: &impl PlannedEnds,
    ) {
        let guarded = params.cfg.policy == Policy::Guarded;
        // 1. Transitions that end now.
        match self.kind {
            ModeKind::TransitionIn if step >= self.end_step => {
                self.kind = ModeKind::OnCycle;
                self.quintic = None;
                self.start_cycle(field);
                self.switches += 1;
                emit(EventKind::ReachedCycle, self.obstacle);
            }
            ModeKind::TransitionOut if step >= self.end_step => {
                self.kind = ModeKind::Nominal;
                self.quintic = None;
                self.switches += 1;
                emit(EventKind::Rejoined, self.obstacle);
            }
            _ => {}
        }
        // Release the latch on the last cleared obstacle once out of its safety region.
        if let Some(j) = self.last_cleared {
            if field.get(j).ellipse().level(&now.pos) >= params.cfg.safety_level {
                self.last_cleared = None;
            }
        }
        // 2. On the cycle: liveness, then the exit test.
        if self.kind == ModeKind::OnCycle {
            let j = self.obstacle;
            let ellipse = field.get(j).ellipse();
            let u = ellipse.to_unit(&self.z);
            let a = u.y.atan2(u.x);
            let mut d = a - self.last_angle;
            if d > std::f64::consts::PI {
                d -= TAU;
            } else if d < -std::f64::consts::PI {
                d += TAU;
            }
            // The turns of every stint on this encounter's cycle add up (a return does not reset
            // them), whatever the direction of each stint.
            self.angle += d.abs();
            self.last_angle = a;
            if !self.blocked && self.past_max_revolutions(params) {
                self.blocked = true;
                emit(EventKind::Blocked, j);
            }
            // The guarded exit plans (and checks) quintics: try it every `future_stride` steps.
            let exit = if guarded {
                if !step.is_multiple_of(params.future_stride as u64) {
                    return;
                }
                self.guarded_exit(params, field, t, now, virt)
            } else {
                self.paper_exit(params, field, role, t, now, virt)
            };
            if let Some(plan) = exit {
                self.switches += 1;
                self.last_cleared = Some(j);
                emit(EventKind::Leaving, j);
                match plan {
                    ExitPlan::Direct => {
                        self.kind = ModeKind::Nominal;
                        self.quintic = None;
                        self.end_step = step;
                    }
                    ExitPlan::Quintic(q, n) => {
                        self.kind = ModeKind::TransitionOut;
                        self.quintic = Some(q);
                        self.end_step = step + n as u64;
                    }
                    ExitPlan::Blend(n, verified) => {
                        self.kind = ModeKind::TransitionOut;
                        self.quintic = None;
                        self.blend_t0 = t;
                        self.blend_duration = n as f64 * params.dt;
                        self.end_step = step + n as u64;
                        self.verified_until = step + verified as u64;
                    }
                }
            }
            return;
        }
        // 3. Detection.
        if !self.may_detect(guarded) {
            return;
        }
        let current = (self.kind == ModeKind::TransitionOut).then_some(self.obstacle);
        let k = params.cfg.safety_level;
        let step_len = prev.map_or(0.0, |p| (now.pos - p.pos).norm());
        // Up to four detected obstacles, most urgent (lowest level) first.
        let mut found = [(usize::MAX, f64::INFINITY); 4];
        field.for_each_near(&now.pos, step_len, |j, obs| {
            if Some(j) == current {
                return;
            }
            let e = obs.ellipse();
            let mut l = match prev {
                Some(p) => planned.step_level(j, p, now).unwrap_or_else(|| hermite_min_level(e, p, now, params.dt)),
                None => e.level(&now.pos),
            };
            if l >= k {
                if !guarded {
                    return;
                }
                let dt = params.dt;
                let next = now.pos + now.vel * dt + now.acc * (0.5 * dt * dt);
                let ln = e.level(&next);
                if ln.is_nan() || ln >= 0.5 * k {
                    return;
                }
                l = ln;
            }
            if guarded {
                if self.last_cleared == Some(j) {
                    // Just left: only an imminent collision re-detects it.
                    match ray_entry_time(e, &now.pos, &now.vel) {
                        Some(entry) if entry <= params.cfg.emergency_time => {}
                        _ => return,
                    }
                } else if e.gradient(&now.pos).dot(&now.vel) >= 0.0 || !on_its_way(e, now) {
                    // Not approaching (l̇ = ∇l·v ≥ 0), or passing by.
                    return;
                }
            }
            if l < found[3].1 {
                let mut i = 3;
                while i > 0 && l < found[i - 1].1 {
                    found[i] = found[i - 1];
                    i -= 1;
                }
                found[i] = (j, l);
            }
        });
        if found[0].0 == usize::MAX {
            return;
        }
        let entered = if guarded || role == Role::Leader {
            // The first detected obstacle with a clear plan; else the best plan of all.
            let mut best: Option<(usize, InPlan)> = None;
            // While leaving a cycle, going back onto it is the last resort when no plan onto the
            // newly detected obstacles is clear.
            // An `auto` obstacle is tried on its preferred side first ([`preferred_side`]), then
            // on the other; the current one (going back) only on the side it was left by.
            let back = current.map(|j| (j, self.reversed));
            // A transition out that already failed once, sending the vehicle back onto the cycle,
            // is failing again: going back a second time would be a livelock, not a wait. The
            // obstacles whose direction the file fixed are then tried reversed before going back.
            let returned = guarded && current.is_some() && self.returns > 0;
            let candidates = found
                .iter()
                .take_while(|c| c.0 != usize::MAX)
                .flat_map(|&(j, _)| {
                    let obs = field.get(j);
                    let first = obs.is_auto() && self.side_for(params, step, field, j, &now.pos, virt);
                    let sides = if obs.is_auto() { 2 } else { 1 };
                    [(j, first), (j, !first)].into_iter().take(sides)
                })
                .chain(back.filter(|_| !returned));
            let try_plan = |best: &mut Option<(usize, InPlan)>, j: usize, reversed: bool| {
                let ends = planned.ends(j, reversed, &now.pos);
                let Some(plan) = self.plan_in_with(params, field, t, now, j, reversed, ends) else { return false };
                let clear = plan.clear >= -PLAN_TOLERANCE || !guarded;
                if best.as_ref().is_none_or(|b| plan.clear > b.1.clear) {
                    *best = Some((j, plan));
                }
                clear
            };
            for (j, reversed) in candidates {
                if try_plan(&mut best, j, reversed) {
                    break;
                }
            }
            let unclear = |best: &Option<(usize, InPlan)>| best.as_ref().is_some_and(|b| b.1.clear < -PLAN_TOLERANCE);
            let settled = |best: &Option<(usize, InPlan)>| best.as_ref().is_some_and(|b| b.1.clear >= -PLAN_TOLERANCE);
            if returned && !settled(&best) {
                let reversed_clear = found
                    .iter()
                    .take_while(|c| c.0 != usize::MAX)
                    .any(|&(j, _)| !field.get(j).is_auto() && try_plan(&mut best, j, true));
                if !reversed_clear {
                    if let Some((j, r)) = back {
                        try_plan(&mut best, j, r);
                    }
                }
            }
            let can_wait = (self.kind == ModeKind::TransitionOut && step < self.verified_until)
                || (self.kind == ModeKind::Nominal
                    && found.iter().take_while(|c| c.0 != usize::MAX).all(|&(j, _)| {
                        ray_entry_time(field.get(j).ellipse(), &now.pos, &now.vel)
                            .is_none_or(|te| te > (0.25f64).max(4.0 * params.dt))
                    }));
            if guarded && !returned && unclear(&best) && !can_wait {
                // Emergency: no clear plan with the obstacles' own directions and no time to
                // wait. Safety comes first: the obstacles whose direction the file fixed are
                // tried turning the other way.
                for &(j, _) in found.iter().take_while(|c| c.0 != usize::MAX) {
                    if !field.get(j).is_auto() && try_plan(&mut best, j, true) {
                        break;
                    }
                }
            }
            match best {
                Some((_, plan)) if guarded && plan.clear < -PLAN_TOLERANCE && can_wait => {
                    // No clear plan yet, and no hurry: the transition out in progress is verified
                    // clear for now, or (nominal) no ellipse is less than 0.25 s ahead on the
                    // velocity ray. Keep the current reference and plan again next step (the
                    // geometry changes as the vehicle moves).
                    None
                }
                Some((j, plan)) => {
                    self.begin_encounter(guarded, j);
                    self.obstacle = j;
                    self.reversed = plan.reversed;
                    self.switches += 1;
                    self.kind = ModeKind::TransitionIn;
                    self.quintic = Some(plan.quintic);
                    self.z = plan.z_end;
                    self.end_step = step + plan.steps as u64;
                    Some(j)
                }
                None if guarded && field.get(found[0].0).ellipse().level(&now.pos) >= k => {
                    // No plan at all while the vehicle is still outside the most urgent
                    // obstacle's band at the step's end (detected a step early, or by a dip of
                    // the step's interpolant): its cycle solutions cannot be integrated from where it is
                    // ([`keeps_level_identity`]: a thin ellipse's bounding disc reaches levels
                    // of 50 and more, where RK4's step of eq 16 is unstable at a large `dt`).
                    // Entering the cycle directly there would diverge; keep the current
                    // reference, and detection runs again at the next step, as it would have
                    // without the early rule.
                    None
                }
                None => {
                    // Non-finite data, or (inside the band) no cycle solution that RK4
                    // integrates stably from here: nothing can be planned; fall back on the
                    // cycle itself.
                    let j = found[0].0;
                    let reversed = field.get(j).is_auto() && self.side_for(params, step, field, j, &now.pos, virt);
                    self.enter_cycle_directly(field, now, j, reversed, guarded);
                    Some(j)
                }
            }
        } else {
            // Eqs 36–38 literally: the target set becomes the cycle solution through the
            // follower's position, whatever its velocity.
            let j = found[0].0;
            let reversed = field.get(j).is_auto() && self.side_for(params, step, field, j, &now.pos, virt);
            self.enter_cycle_directly(field, now, j, reversed, guarded);
            Some(j)
        };
        if let Some(j) = entered {
            emit(EventKind::Detected, j);
            if self.kind == ModeKind::OnCycle {
                emit(EventKind::ReachedCycle, j);
            }
        }
    }

    /// The side to go round the [`Rotation::Auto`] obstacle `j`, as "reversed" (clockwise): the
    /// side of the previous encounter when `j` is its obstacle and the vehicle rejoined less
    /// than the look-ahead horizon ago (or has not yet), else [`preferred_side`].
    fn side_for<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        step: u64,
        field: &ObstacleField,
        j: usize,
        p: &Vector2<f64>,
        virt: &V,
    ) -> bool {
        let recent = self.kind != ModeKind::Nominal || step <= self.end_step + params.horizon_steps as u64;
        if self.obstacle == j && recent {
            self.reversed
        } else {
            !preferred_side(params, field.get(j), p, virt)
        }
    }

    fn enter_cycle_directly(
        &mut self,
        field: &ObstacleField,
        now: &Kinematics,
        j: usize,
        reversed: bool,
        guarded: bool,
    ) {
        self.begin_encounter(guarded, j);
        self.obstacle = j;
        self.reversed = reversed;
        self.switches += 1;
        self.kind = ModeKind::OnCycle;
        self.quintic = None;
        self.z = now.pos;
        self.start_cycle(field);
    }

    /// Starts measuring the angle on the cycle from the current cycle state. The angle already
    /// travelled in this encounter is kept (it is reset when an encounter begins, in
    /// [`Supervisor::begin_encounter`]).
    fn start_cycle(&mut self, field: &ObstacleField) {
        let u = field.get(self.obstacle).ellipse().to_unit(&self.z);
        self.last_angle = u.y.atan2(u.x);
    }

    /// Whether detecting obstacle `j` now is a *return* onto the current encounter's obstacle
    /// (guarded policy): going back onto the cycle being left, during the transition out, or an
    /// emergency re-detection of it while the vehicle is still inside its safety region.
    fn is_return(&self, guarded: bool, j: usize) -> bool {
        guarded && j == self.obstacle && (self.kind == ModeKind::TransitionOut || self.last_cleared == Some(j))
    }

    /// Book-keeping of a detection of obstacle `j`: a return counts against [`MAX_RETURNS`] and
    /// keeps the angle travelled so far; anything else begins a new encounter.
    fn begin_encounter(&mut self, guarded: bool, j: usize) {
        if self.is_return(guarded, j) {
            self.returns = self.returns.saturating_add(1);
        } else {
            self.returns = 0;
            self.angle = 0.0;
        }
    }

    /// Whether the turns on this encounter's cycle have reached `max_revolutions` (the
    /// liveness rule's bound: the vehicle is flagged blocked there, and from then on leaves only
    /// by a calm blend).
    #[inline]
    fn past_max_revolutions(&self, params: &SupervisorParams) -> bool {
        self.angle.abs() >= TAU * params.cfg.max_revolutions
    }

    /// Plans the transition onto obstacle `j`'s cycle: the quintic from the vehicle's state to
    /// the cycle solution through its position, `T_in` long or (guarded, when that one would
    /// enter an ellipse) `T_in/2, T_in/4, …` down to two steps; the plan's clearance covers the
    /// quintic and the cycle solution's approach to the ellipse after it (skipped when that
    /// solution meets no other obstacle, [`settles_alone`]: the clearance of a plan judged
    /// clear is then the quintic's alone, and only whether a plan is clear, and the order of
    /// the clearances of plans that are not, decide anything).
    fn plan_in(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        j: usize,
        reversed: bool,
    ) -> Option<InPlan> {
        self.plan_in_with(params, field, t, now, j, reversed, None)
    }

    /// [`Supervisor::plan_in`] from the cycle solution's states at the lengths it tries,
    /// `planned`, when they were integrated ahead ([`CycleEnds::ends`]'s values), else
    /// integrated here.
    #[allow(clippy::too_many_arguments)]
    fn plan_in_with(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        j: usize,
        reversed: bool,
        planned: Option<&[(usize, Vector2<f64>)]>,
    ) -> Option<InPlan> {
        let cycle = field.get(j).cycle_of(reversed);
        let guarded = params.cfg.policy == Policy::Guarded;
        let dt = params.dt;
        // l decays as K e^{-2t}: about 0.5 ln(1 + k) + 3.5 s from l = k to below 1e-3.
        let settle_steps = ((0.5 * (1.0 + params.cfg.safety_level).ln() + 3.5) / dt).ceil() as usize;
        let integrated;
        let ends = match planned {
            Some(ends) => ends,
            None => {
                integrated = CycleEnds::new(cycle, now.pos, dt, params.in_steps);
                integrated.ends()
            }
        };
        let l_start = cycle.ellipse().level(&now.pos);
        let quintic = |n: usize, z_end: &Vector2<f64>| {
            let (f, a) = cycle.velocity_and_acceleration(z_end);
            Quintic::new(t, t + n as f64 * dt, now, &Kinematics::new(*z_end, f, a)).ok()
        };
        let samples = |q: Quintic| move |i: usize| q.eval(t + i as f64 * dt);
        // The check of the cycle solution after the quintic, from `z_end` (see `settles_alone`).
        let settle = |z_end: Vector2<f64>, stop_below: f64| {
            let mut z = z_end;
            let mut last = 0;
            plan_min_level_from(field, dt, None, settle_steps, stop_below, |i| {
                while last < i {
                    z = rk4_cycle_step(cycle, &z, dt);
                    last += 1;
                }
                let (f, a) = cycle.velocity_and_acceleration(&z);
                Kinematics::new(z, f, a)
            })
        };
        // Each plan's check stops at its first level below `−PLAN_TOLERANCE`: the longest clear
        // plan is then found at the cost of the checks it needs. Only when no plan is clear does
        // the order of their clearances decide; the stopped checks are then completed.
        let mut checked = [Checked::Unstable; usize::BITS as usize];
        for (k, &(n, z_end)) in ends.iter().enumerate() {
            // (Guarded) a cycle solution that RK4 does not integrate stably at this `dt` is no
            // plan at all: its checks would judge positions that run off to infinity.
            if guarded && !keeps_level_identity(cycle.ellipse(), l_start, &z_end) {
                continue;
            }
            let Some(q) = quintic(n, &z_end) else { continue };
            if !guarded {
                return Some(InPlan { clear: 0.0, quintic: q, z_end, steps: n, reversed });
            }
            let (clear, stopped) = plan_min_level_from(field, dt, None, n, -PLAN_TOLERANCE, samples(q));
            if let Some(i) = stopped {
                checked[k] = Checked::Stopped { quintic_min: clear, at: i };
                continue;
            }
            // The cycle solution after the quintic matters only if it comes near another
            // obstacle (see `settles_alone`); its approach to obstacle `j` itself never lowers a
            // clear plan's verdict.
            if settles_alone(field, j, cycle, &z_end, dt) {
                return Some(InPlan { clear, quintic: q, z_end, steps: n, reversed });
            }
            let (after, stopped) = settle(z_end, -PLAN_TOLERANCE);
            if stopped.is_none() {
                return Some(InPlan { clear: clear.min(after), quintic: q, z_end, steps: n, reversed });
            }
            checked[k] = Checked::SettleStopped { quintic_min: clear };
        }
        // No plan is clear: the best is the first of the largest clearance, each now whole (a
        // minimum over the same levels as the stopped check and the rest of them).
        let mut best: Option<InPlan> = None;
        for (k, &(n, z_end)) in ends.iter().enumerate() {
            // (The same quintic as the first pass built: the same call.)
            let Some(q) = (!matches!(checked[k], Checked::Unstable)).then(|| quintic(n, &z_end)).flatten() else {
                continue;
            };
            let clear = match checked[k] {
                Checked::Stopped { quintic_min, at } => {
                    quintic_min.min(plan_min_level_from(field, dt, Some(at), n, f64::NEG_INFINITY, samples(q)).0)
                }
                Checked::SettleStopped { quintic_min } => quintic_min.min(settle(z_end, f64::NEG_INFINITY).0),
                Checked::Unstable => continue,
            };
            if best.as_ref().is_none_or(|b| clear > b.clear) {
                best = Some(InPlan { clear, quintic: q, z_end, steps: n, reversed });
            }
        }
        best
    }

    /// The paper's exit: the segment to the virtual position misses the ellipse.
    fn paper_exit<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        role: Role,
        t: f64,
        now: &Kinematics,
        virt: &V,
    ) -> Option<ExitPlan> {
        let e = field.get(self.obstacle).ellipse();
        if e.segment_hits_interior(&now.pos, &virt.at_step(0).pos) {
            return None;
        }
        if role == Role::Follower {
            return Some(ExitPlan::Direct);
        }
        let n = params.out_steps;
        let end = virt.at_step(n);
        Quintic::new(t, t + n as f64 * params.dt, now, &end).ok().map(|q| ExitPlan::Quintic(q, n))
    }

    /// Whether a vehicle with kinematics `at` (time `t`, `ahead` steps from now, where an exit
    /// blend first enters obstacle `m`'s safety region) can be planned onto `m`'s cycle by a
    /// clear transition in of at least `T_in/2`: the plan detection would make there, on the
    /// side it would choose ([`preferred_side`] for a [`Rotation::Auto`] obstacle, judged
    /// against the virtual future from then on), `T_in` tried first as detection does. A
    /// shorter plan (down to two steps) is clear on the reference but too violent to be tracked
    /// to `1e-6`: a follower's RK4 step lags a quintic that sheds a speed of 10 in 0.1 s by
    /// about `1e-5`, and the cycle solution after it approaches the ellipse with no margin, so
    /// that lag ends up inside.
    #[allow(clippy::too_many_arguments)]
    fn gentle_handover<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        at: &Kinematics,
        m: usize,
        ahead: usize,
        virt: &V,
    ) -> bool {
        let obs = field.get(m);
        let reversed = obs.is_auto() && {
            let later = Ahead { virt, ahead, horizon: params.horizon_steps, dt: params.dt };
            !preferred_side(params, obs, &at.pos, &later)
        };
        self.plan_in(params, field, t, at, m, reversed)
            .is_some_and(|p| p.clear >= -PLAN_TOLERANCE && 2 * p.steps >= params.in_steps)
    }

    /// The guarded exit: line of sight, virtual reference past the obstacle, clear blend.
    fn guarded_exit<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        virt: &V,
    ) -> Option<ExitPlan> {
        let e = field.get(self.obstacle).ellipse();
        let v0 = virt.at_step(0);
        if e.contains(&v0.pos) || blocks_line_of_sight(e, &now.pos, &v0.pos) {
            return None;
        }
        let stride = params.future_stride;
        let mut prev = v0.pos;
        let mut k = stride;
        while k <= params.horizon_steps {
            let p = virt.at_step(k).pos;
            if e.segment_hits_interior(&prev, &p) {
                return None;
            }
            prev = p;
            k += stride;
        }
        self.exit_blend(params, field, t, now, virt)
    }

    /// The guarded exit's blend, its line-of-sight tests passed: the first calm clear blend
    /// with a gentle handover, of `T_out` first, then longer (gentler, and catching up with a
    /// virtual reference that has run ahead while the vehicle circled) and shorter ones within
    /// the horizon; failing that, the slowest clear one (below).
    fn exit_blend<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        virt: &V,
    ) -> Option<ExitPlan> {
        let cycle = field.get(self.obstacle).cycle_of(self.reversed);
        let dt = params.dt;
        let out = params.out_steps;
        // A blend is accepted when it is clear of every obstacle and not much faster than the
        // motions it joins (peak speed at most twice the larger of the vehicle's and the virtual
        // reference's, plus 1); failing that, the slowest clear blend.
        let j = self.obstacle;
        let hold = self.returns >= MAX_RETURNS;
        // Past `max_revolutions` in this encounter (flagged blocked), only a calm blend: the
        // virtual reference has run far ahead while the vehicle circled, and a blend that
        // catches up with it (at tens or hundreds of m/s after a block of tens of seconds)
        // carries a leader's followers through safety bands in a step. A flagged vehicle keeps
        // circulating safely instead (safety before liveness).
        let over = self.past_max_revolutions(params);
        let ctx = BlendContext { cycle, field, virt, obstacle: j, dt, safety_level: params.cfg.safety_level };
        let lengths = [out, 2 * out, 3 * out, (out / 2).max(1)];
        // A blend faster than `calm` (its peak speed above it) cannot be taken outright, only
        // ranked as the slowest should no calm one be taken. So each candidate is sampled
        // while it is calm; one whose peak passes `calm` is paused there, its state kept.
        // `ranked[c]`: candidate `c`'s `(peak, gentle, verified)` once sampled whole (none if
        // it failed a test); `calm[c]`: it was sampled whole within `calm`.
        let mut paused: [Option<ExitBlend>; 4] = [None; 4];
        let mut ranked: [Option<(f64, bool, usize)>; 4] = [None; 4];
        let mut calm = [false; 4];
        for (c, &n) in lengths.iter().enumerate() {
            if n > params.horizon_steps {
                continue;
            }
            let bound = 2.0 * now.vel.norm().max(virt.at_step(n).vel.norm()) + 1.0;
            let mut b = ExitBlend::new(&ctx, self.z, n);
            if b.run(&ctx, bound) {
                ranked[c] = self.rank_blend(params, &ctx, t, hold, &b);
                calm[c] = true;
                if let Some((_, true, verified)) = ranked[c] {
                    return Some(ExitPlan::Blend(n, verified));
                }
            } else if !over {
                // (Past `max_revolutions` a blend faster than `calm` is out altogether.)
                paused[c] = Some(b);
            }
        }
        // None taken outright: the paused candidates are sampled on as far as they may still
        // rank first (rank `(!gentle, peak)`, the first of equals in order). Once a gentle
        // candidate is ranked, one whose peak exceeds its peak cannot (gentle or not: its peak
        // only grows); before that, all are sampled whole. Each candidate's numbers are the
        // same whenever they are computed, so the choice is the one of the candidates sampled
        // whole one after the other, in whatever order they are taken up: those sampled whole
        // first (nothing left to sample), then the longest (a blend's speed goes roughly as
        // the distance it closes over its duration: the longest is the likeliest to rank
        // first, which bounds the others soonest).
        while let Some((c, _)) = paused
            .iter()
            .enumerate()
            .filter_map(|(c, p)| p.map(|p| (c, (p.i < p.n, std::cmp::Reverse(p.n)))))
            .min_by_key(|&(_, key)| key)
        {
            let Some(mut b) = paused[c].take() else { break };
            let bound = ranked.iter().flatten().filter(|r| r.1).map(|r| r.0).fold(f64::INFINITY, f64::min);
            if b.run(&ctx, bound) {
                ranked[c] = self.rank_blend(params, &ctx, t, hold, &b);
            }
        }
        // No calm blend with a gentle handover: the slowest with one; else, as before, the first
        // calm blend, or the slowest of all.
        let mut slowest: Option<(f64, bool, usize, usize)> = None;
        let mut first_calm: Option<(usize, usize)> = None;
        for (c, &n) in lengths.iter().enumerate() {
            let Some((peak, gentle, verified)) = ranked[c] else { continue };
            let rank = |p: f64, g: bool| (!g, p);
            if slowest.is_none_or(|(p, g, _, _)| rank(peak, gentle) < rank(p, g)) {
                slowest = Some((peak, gentle, n, verified));
            }
            if calm[c] && first_calm.is_none() {
                first_calm = Some((n, verified));
            }
        }
        match slowest {
            Some((_, true, n, v)) => Some(ExitPlan::Blend(n, v)),
            _ => first_calm.or(slowest.map(|(_, _, n, v)| (n, v))).map(|(n, v)| ExitPlan::Blend(n, v)),
        }
    }

    /// An exit blend sampled whole, as the guarded exit ranks it: `(peak, gentle, verified)`,
    /// or none if it fails a test. It must stay clear of its own obstacle all along and run
    /// clear of the others for at least `T_in` (entering another obstacle's safety region right
    /// away leaves no room to plan onto its cycle); holding (the returns are used up), clear
    /// of every other obstacle's safety region all along (no further switch before it
    /// rejoins). `gentle`: where it enters another obstacle's safety region, detection should
    /// find a gentle clear plan onto that obstacle's cycle (module docs, **Exit**).
    fn rank_blend<V: VirtualFuture + ?Sized>(
        &self,
        params: &SupervisorParams,
        ctx: &BlendContext<'_, V>,
        t: f64,
        hold: bool,
        b: &ExitBlend,
    ) -> Option<(f64, bool, usize)> {
        let (n, verified) = (b.n, b.verified);
        if b.clear < -PLAN_TOLERANCE || verified < n.min(params.in_steps) || (hold && verified < n) {
            return None;
        }
        let gentle = b.handover.is_none_or(|(m, at)| {
            self.gentle_handover(params, ctx.field, t + verified as f64 * ctx.dt, &at, m, verified, ctx.virt)
        });
        Some((b.peak(), gentle, verified))
    }
}

/// What the samples of the guarded exit's blends depend on, besides each blend's own state.
struct BlendContext<'a, V: ?Sized> {
    /// The cycle the vehicle leaves.
    cycle: &'a LimitCycle,
    field: &'a ObstacleField,
    virt: &'a V,
    /// The obstacle of that cycle.
    obstacle: usize,
    dt: f64,
    safety_level: f64,
}

/// One candidate blend of the guarded exit ([`blend`] of `n` steps from the cycle solution to
/// the virtual reference), sampled step by step: its state after sample `i`, so that sampling
/// can pause and go on later with the same numbers.
#[derive(Debug, Clone, Copy)]
struct ExitBlend {
    n: usize,
    i: usize,
    /// The cycle solution at sample `i`.
    z: Vector2<f64>,
    /// Sample `i`.
    prev: Kinematics,
    /// The largest speed of the samples so far.
    speed_peak: f64,
    /// The largest chord speed (chord length over `dt`) so far: the blend's speed within a step
    /// is at least its chord's, and the samples alone would call a blend of one step that
    /// jumps metres calm (both its ends are slow).
    chord_peak: f64,
    /// The least level along the steps so far, of obstacle `j` and, until `verified`, of the
    /// others.
    clear: f64,
    /// `n`, or the sample where the blend first entered another obstacle's safety region.
    verified: usize,
    /// The obstacle whose safety region the blend enters first (the most deeply, if several at
    /// once), and the blend's kinematics there: the handover to detection.
    handover: Option<(usize, Kinematics)>,
}

impl ExitBlend {
    /// Sample 0.
    fn new<V: VirtualFuture + ?Sized>(ctx: &BlendContext<'_, V>, z: Vector2<f64>, n: usize) -> Self {
        let mut b = ExitBlend {
            n,
            i: 0,
            z,
            prev: Kinematics::default(),
            speed_peak: 0.0,
            chord_peak: 0.0,
            clear: f64::INFINITY,
            verified: n,
            handover: None,
        };
        b.prev = b.sample(ctx, 0);
        b
    }

    /// The blend's peak speed so far: of its samples and its chords.
    fn peak(&self) -> f64 {
        self.speed_peak.max(self.chord_peak)
    }

    /// Sample `i` (the cycle solution stepped once more for `i > 0`).
    fn sample<V: VirtualFuture + ?Sized>(&mut self, ctx: &BlendContext<'_, V>, i: usize) -> Kinematics {
        if i > 0 {
            self.z = rk4_cycle_step(ctx.cycle, &self.z, ctx.dt);
        }
        let (f, a) = ctx.cycle.velocity_and_acceleration(&self.z);
        let duration = self.n as f64 * ctx.dt;
        let r = blend(&Kinematics::new(self.z, f, a), &ctx.virt.at_step(i), i as f64 / self.n as f64, duration);
        self.speed_peak = self.speed_peak.max(r.vel.norm());
        r
    }

    /// Samples on while the peak speed is at most `bound`: whether the blend is then sampled
    /// whole within it (false: paused where the peak passed `bound`, or whole above it).
    fn run<V: VirtualFuture + ?Sized>(&mut self, ctx: &BlendContext<'_, V>, bound: f64) -> bool {
        let (j, k) = (ctx.obstacle, ctx.safety_level);
        while self.i < self.n && self.peak() <= bound {
            let i = self.i + 1;
            let cur = self.sample(ctx, i);
            let prev = self.prev;
            let len = (cur.pos - prev.pos).norm();
            self.chord_peak = self.chord_peak.max(len / ctx.dt);
            // The blend must stay out of obstacle j all along, and out of every other obstacle
            // until it first enters that obstacle's safety region: from there on, detection of
            // that obstacle takes over (it is active during a transition out).
            let others = self.verified == self.n;
            let mut entered: Option<(usize, f64)> = None;
            let mut clear = self.clear;
            ctx.field.for_each_near(&prev.pos, len, |m, obs| {
                if m == j || others {
                    let l = hermite_min_level(obs.ellipse(), &prev, &cur, ctx.dt);
                    clear = clear.min(l);
                    if m != j && l < k && entered.is_none_or(|(_, le)| l < le) {
                        entered = Some((m, l));
                    }
                }
            });
            self.clear = clear;
            if let (true, Some((m, _))) = (others, entered) {
                self.verified = i;
                self.handover = Some((m, cur));
            }
            self.prev = cur;
            self.i = i;
        }
        self.i == self.n && self.peak() <= bound
    }
}

/// A virtual future seen `ahead` steps later; beyond the horizon it is extrapolated along its
/// last velocity (as [`detour_cost`] does).
struct Ahead<'a, V: ?Sized> {
    virt: &'a V,
    ahead: usize,
    horizon: usize,
    dt: f64,
}

impl<V: VirtualFuture + ?Sized> VirtualFuture for Ahead<'_, V> {
    fn at_step(&self, k: usize) -> Kinematics {
        let k = self.ahead + k;
        if k <= self.horizon {
            return self.virt.at_step(k);
        }
        let last = self.virt.at_step(self.horizon);
        let pos = last.pos + last.vel * ((k - self.horizon) as f64 * self.dt);
        Kinematics::new(pos, last.vel, Vector2::zeros())
    }
}

/// Cycle solutions of transitions in integrated ahead of the switching rules that plan them
/// ([`Supervisor::supervise_planned`]).
pub(crate) trait PlannedEnds {
    /// The states `(n, z_n)` at the lengths [`plan_lengths`] gives (longest first) of the RK4
    /// solution of obstacle `j`'s cycle (turning the other way when `reversed`) from `z0`,
    /// if they were integrated: the same bits as [`CycleEnds::new`].
    fn ends(&self, j: usize, reversed: bool, z0: &Vector2<f64>) -> Option<&[(usize, Vector2<f64>)]>;

    /// [`hermite_min_level`] of obstacle `j` along the step from `a` to `b` that the vehicle
    /// just took, if it was computed at that step's end: the same bits.
    fn step_level(&self, _j: usize, _a: &Kinematics, _b: &Kinematics) -> Option<f64> {
        None
    }
}

/// None integrated ahead.
impl PlannedEnds for () {
    #[inline]
    fn ends(&self, _: usize, _: bool, _: &Vector2<f64>) -> Option<&[(usize, Vector2<f64>)]> {
        None
    }
}

/// A planned transition onto a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct InPlan {
    /// Minimum level over the plan (every obstacle).
    clear: f64,
    quintic: Quintic,
    z_end: Vector2<f64>,
    steps: usize,
    /// Whether the cycle planned onto turns against the obstacle's as given.
    reversed: bool,
}

/// How far [`Supervisor::plan_in`] checked one plan of its first pass.
#[derive(Debug, Clone, Copy)]
enum Checked {
    /// No plan of this length: its cycle solution is unstable or its quintic degenerate.
    Unstable,
    /// The quintic's check stopped after step `at`, its minimum so far `quintic_min`.
    Stopped { quintic_min: f64, at: usize },
    /// The quintic's check ran whole (`quintic_min`), the settling check's stopped.
    SettleStopped { quintic_min: f64 },
}

/// How a vehicle leaves a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ExitPlan {
    /// Straight back to the nominal reference (the paper's follower rule).
    Direct,
    /// A quintic of `n` steps to the nominal reference (the paper's leader rule).
    Quintic(Quintic, usize),
    /// A quintic blend of `n` steps from the cycle solution to the nominal reference, checked
    /// clear of every obstacle for its first `verified` steps (and of its own all along).
    Blend(usize, usize),
}

/// The quintic blend of the guarded transition out: with the smoothstep
/// `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (the quintic of eq 35 from 0 to 1 with zero end derivatives),
/// `τ = (t − t0)/T ∈ [0, 1]`, the reference is `r = c + s (p − c)` between the cycle solution
/// `c(t)` and the nominal reference `p(t)`, with
/// `ṙ = ċ + ṡ (p − c) + s (ṗ − ċ)` and `r̈ = c̈ + s̈ (p − c) + 2 ṡ (ṗ − ċ) + s (p̈ − c̈)`.
///
/// It equals `c` to second order at `τ = 0` and `p` at `τ = 1` (position, velocity and
/// acceleration), and it leaves the ellipse outwards: where the segment from `c` to `p` does
/// not enter the ellipse, `p − c` points out of it.
#[inline]
pub fn blend(c: &Kinematics, p: &Kinematics, tau: f64, duration: f64) -> Kinematics {
    let tau = tau.clamp(0.0, 1.0);
    let t2 = tau * tau;
    let s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
    let ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) / duration;
    let dds = 60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau)) / (duration * duration);
    let d = p.pos - c.pos;
    let dv = p.vel - c.vel;
    let da = p.acc - c.acc;
    Kinematics { pos: c.pos + s * d, vel: c.vel + ds * d + s * dv, acc: c.acc + dds * d + 2.0 * ds * dv + s * da }
}

/// The cost of going round obstacle `obstacle`'s `cycle` from `p`, for a vehicle whose virtual
/// reference's future is `virt`: `∫ |x(τ) − v(τ)| dτ` between the cycle solution `x` started at
/// `p` (integrated by RK4 with steps of the exit-check stride) and the virtual position `v`,
/// until the guarded exit's first two tests would pass (the segment from `x` to `v` clear of
/// the ellipse, and `v`'s velocity ray over the look-ahead horizon clear of it), plus
/// `T_out |x − v| / 2` for the transition out. Beyond the look-ahead horizon `v` is
/// extrapolated along its last velocity. Gives up after two revolutions plus the horizon, or
/// after [`DETOUR_MAX_STEPS`] RK4 steps, whichever comes first (the cost so far: both sides of
/// an obstacle are cut at the same step, so [`preferred_side`] still compares like with like).
pub fn detour_cost<V: VirtualFuture + ?Sized>(
    params: &SupervisorParams,
    cycle: &LimitCycle,
    p: &Vector2<f64>,
    virt: &V,
) -> f64 {
    let e = cycle.ellipse();
    let stride = params.future_stride;
    let h = stride as f64 * params.dt;
    let horizon = params.horizon_steps;
    let last = virt.at_step(horizon);
    let virtual_at = |k: usize| {
        if k <= horizon {
            let v = virt.at_step(k);
            (v.pos, v.vel)
        } else {
            (last.pos + last.vel * ((k - horizon) as f64 * params.dt), last.vel)
        }
    };
    // (A float-to-int cast saturates: an ellipse of semi-axis 1e90 has a period of ~1e90 s.)
    let max_k = (((2.0 * cycle.period() + params.cfg.lookahead) / params.dt).ceil() as usize)
        .min(DETOUR_MAX_STEPS.saturating_mul(stride));
    let mut z = *p;
    let mut cost = 0.0;
    let mut k = 0;
    loop {
        let (v, vel) = virtual_at(k);
        let gap = (z - v).norm();
        // The coarse steps leave the solution a little inside the cycle (O(h⁴)): judge the line
        // of sight from its radial projection onto the ellipse, as the simulation's own
        // solution lies there to rounding.
        let l = e.level(&z);
        let zc = if l < 0.0 { e.center() + (z - e.center()) / (1.0 + l).sqrt() } else { z };
        let clear = !e.contains(&v)
            && !blocks_line_of_sight(e, &zc, &v)
            && !e.segment_hits_interior(&v, &(v + vel * params.cfg.lookahead));
        if clear || k >= max_k || !gap.is_finite() {
            return cost + 0.5 * params.cfg.transition_out * gap;
        }
        cost += gap * h;
        z = rk4_cycle_step(cycle, &z, h);
        k += stride;
    }
}

/// The most RK4 steps [`detour_cost`] takes along a cycle (of the exit-check stride each):
/// two revolutions of an ordinary obstacle take a few thousand; an enormous one (a semi-axis
/// of 1e90, which a scenario file may hold) would take longer than the age of the universe.
pub const DETOUR_MAX_STEPS: usize = 1 << 16;

/// The side of a [`Rotation::Auto`] obstacle that a vehicle at `p` goes round (`true`:
/// counter-clockwise): the one with the smaller [`detour_cost`], the detour that deviates less
/// from the nominal path. A tie (within `1e-9` relative) goes counter-clockwise.
pub fn preferred_side<V: VirtualFuture + ?Sized>(
    params: &SupervisorParams,
    obstacle: &crate::obstacle::Obstacle,
    p: &Vector2<f64>,
    virt: &V,
) -> bool {
    // An `Auto` obstacle's cycle as given turns counter-clockwise; reversed, clockwise.
    let ccw = detour_cost(params, obstacle.cycle_of(false), p, virt);
    let cw = detour_cost(params, obstacle.cycle_of(true), p, virt);
    !(ccw.is_finite() && cw.is_finite()) || ccw <= cw * (1.0 + 1e-9)
}

/// Whether the cycle solution from `z` (obstacle `j`'s field `cycle`, RK4 steps of `dt`)
/// stays where [`plan_min_level`] would visit no obstacle but `j`, however long it runs, so
/// that a plan's check of its approach to the cycle (eq 16) can be skipped.
///
/// Along every solution `l̇ = −2 l (l + 1)` ([`crate::limit_cycle`]): `l` moves monotonically
/// from `l(z)` towards 0, so the solution stays in the level set `l ≤ l⁺ = max(l(z), 0)`, inside
/// the disc of radius `R = r (1 + l⁺)^{1/2}` about the centre (`r` the larger semi-axis), and
/// moves at most `L = dt (‖H‖ + |l(z)| + 1) R` per step. Every sample and query of the check then
/// lies within `R + L` of the centre, so each obstacle it visits comes within `R + 2L` of the
/// centre: if [`ObstacleField::for_each_near`] finds none but `j` there, the check would see
/// `j` alone. For `j` itself the check only confirms what the identity says: its level never
/// goes below `min(l(z), 0)`, and `l(z)` is already the quintic part's last sample. The bounds
/// carry 10⁻⁶ relative and a doubled step length of slack for RK4's departure from the exact
/// solution, which is `O(dt⁴)` per step and contracting.
pub fn settles_alone(field: &ObstacleField, j: usize, cycle: &LimitCycle, z: &Vector2<f64>, dt: f64) -> bool {
    let e = cycle.ellipse();
    let l = e.level(z);
    if !l.is_finite() {
        return false;
    }
    let radius = e.bounding_radius() * (1.0 + l.max(0.0)).sqrt() * (1.0 + 1e-6);
    let step = 2.0 * dt * (cycle.h_matrix().norm() + l.abs() + 1.0) * radius;
    !field.any_other_near(&e.center(), radius + 2.0 * step, j)
}

/// Whether `z`, reached by RK4 steps of the cycle ODE from a point at level `l0`, is where the
/// exact solution could be: along it `l̇ = −2 l (l + 1)` ([`crate::limit_cycle`]), so `l` moves
/// monotonically from `l0` toward 0 and never exceeds `max(l0, 0)` (checked with `10⁻³`
/// relative slack for RK4's error: where `ω dt` is 0.05–0.3, RK4's own invariant cycle lies
/// outside the ellipse, at levels up to about `2·10⁻⁵`, and a solution started on the ellipse
/// climbs to it). Far outside the ellipse the field is stiff: along `x̃` its
/// Jacobian `J = H − l I − x̃ ∇lᵀ` has `x̃·∇l = 2(l + 1)`, an eigenvalue near `−(3l + 2)`, and
/// RK4's step is unstable once `dt·(3l + 2)` leaves RK4's stability interval (about 2.8). The
/// integrated level then grows instead of decaying (from `l0 ≈ 59` at `dt = 0.047`, the
/// solution was at 10¹⁶ after two steps), which this rejects.
pub fn keeps_level_identity(ellipse: &Ellipse, l0: f64, z: &Vector2<f64>) -> bool {
    let l = ellipse.level(z);
    l <= l0.max(0.0) + 1e-3 * (1.0 + l0.abs())
}

/// The states of the cycle ODE's RK4 solution from one point at the lengths a transition in is
/// tried with: `n₀ = T_in/dt` steps, then `n_{k+1} = max(⌊n_k/2⌋, 2)` down to two
/// ([`Supervisor::plan_in`]). One integration of `n₀` steps passes through all of them, the same
/// steps from the same start as [`integrate_cycle`] for each length, so the same bits.
pub(crate) struct CycleEnds {
    ends: [(usize, Vector2<f64>); usize::BITS as usize],
    len: usize,
}

/// The lengths of the transitions in that [`Supervisor::plan_in`] tries, longest first, into
/// `lengths` (as many as fit); returns how many there are.
pub(crate) fn plan_lengths(n0: usize, lengths: &mut [usize]) -> usize {
    // At most one per bit of `n₀`, plus the final 2.
    let mut len = 0;
    let mut n = n0;
    loop {
        if let Some(slot) = lengths.get_mut(len) {
            *slot = n;
        }
        len += 1;
        if n <= 2 {
            return len;
        }
        n = (n / 2).max(2);
    }
}

impl CycleEnds {
    pub(crate) fn new(cycle: &LimitCycle, z0: Vector2<f64>, dt: f64, n0: usize) -> Self {
        let mut ends = [(0, z0); usize::BITS as usize];
        let mut lengths = [0; usize::BITS as usize];
        let len = plan_lengths(n0, &mut lengths).min(ends.len());
        for (e, &n) in ends.iter_mut().zip(&lengths[..len]) {
            e.0 = n;
        }
        let mut z = z0;
        let mut done = 0;
        for k in (0..len).rev() {
            while done < ends[k].0 {
                z = rk4_cycle_step(cycle, &z, dt);
                done += 1;
            }
            ends[k].1 = z;
        }
        CycleEnds { ends, len }
    }

    /// `(n, z_n)`, longest first.
    pub(crate) fn ends(&self) -> &[(usize, Vector2<f64>)] {
        &self.ends[..self.len]
    }
}

/// RK4 integration of the cycle ODE from `z0` over `n` steps of `dt` (the same scheme and
/// steps as the simulator, so the result is the state the simulator would reach).
pub fn integrate_cycle(cycle: &LimitCycle, z0: Vector2<f64>, dt: f64, n: usize) -> Vector2<f64> {
    let mut z = z0;
    for _ in 0..n {
        z = rk4_cycle_step(cycle, &z, dt);
    }
    z
}

/// One RK4 step of the cycle ODE (eq 34).
#[inline]
pub fn rk4_cycle_step(cycle: &LimitCycle, z: &Vector2<f64>, dt: f64) -> Vector2<f64> {
    let (x, y) = crate::limit_cycle::rk4_step_of(&cycle.field_parts(), z.x, z.y, dt);
    Vector2::new(x, y)
}

/// Whether the obstacle lies on the vehicle's way: the ray along its velocity, or the parabola
/// `p + v τ + a τ²/2` over `τ ∈ [0, 3 s]` (which follows a curving path), passes through the
/// ellipse's interior.
#[inline]
pub fn on_its_way(e: &Ellipse, now: &Kinematics) -> bool {
    if ray_entry_time(e, &now.pos, &now.vel).is_some() {
        return true;
    }
    const HORIZON: f64 = 3.0;
    const PIECES: usize = 12;
    let at = |tau: f64| now.pos + now.vel * tau + now.acc * (0.5 * tau * tau);
    let mut prev = now.pos;
    for k in 1..=PIECES {
        let p = at(HORIZON * k as f64 / PIECES as f64);
        if e.segment_hits_interior(&prev, &p) {
            return true;
        }
        prev = p;
    }
    false
}

/// The time at which the ray `p + s v`, `s ≥ 0`, enters the ellipse's interior (0 if it starts
/// inside), or `None` if it never does.
#[inline]
pub fn ray_entry_time(e: &Ellipse, p: &Vector2<f64>, v: &Vector2<f64>) -> Option<f64> {
    let (lo, hi) = e.line_interior_interval(p, &(p + v))?;
    (hi > 0.0).then_some(lo.max(0.0))
}

/// The minimum of the level along one step, from the cubic Hermite interpolant of `l` built
/// from `l` and `dl/dt = ∇l·v` at both ends (accurate to `O(dt⁴)` along a smooth motion;
/// catches a graze between two steps whose ends are both outside).
///
/// A step whose displacement its end velocities do not explain — `|Δp − (v_a + v_b) dt/2|`
/// more than half of `|Δp|`, where a smooth motion leaves `O(jerk·dt³)` — is no smooth motion
/// that such a cubic follows: a reference that jumps (an exit blend of one step onto a virtual
/// reference that ran metres ahead while the vehicle circled) would be judged by its slow
/// ends alone and pass through an ellipse unseen. Such a step is judged by its chord too
/// ([`Ellipse::segment_min_level`], SPEC §8). (An ordinary step never qualifies: a motion
/// of constant acceleration leaves no residual at all.)
#[inline]
pub fn hermite_min_level(e: &Ellipse, a: &Kinematics, b: &Kinematics, dt: f64) -> f64 {
    let (l0, g0) = e.level_and_gradient(&a.pos);
    let (l1, g1) = e.level_and_gradient(&b.pos);
    let d0 = g0.dot(&a.vel) * dt;
    let d1 = g1.dot(&b.vel) * dt;
    let cubic = cubic_min_on_unit(l0, d0, l1, d1);
    let dp = b.pos - a.pos;
    let residual = dp - (0.5 * dt) * (a.vel + b.vel);
    if residual.norm_squared() > 0.25 * dp.norm_squared() {
        cubic.min(e.segment_min_level(&a.pos, &b.pos))
    } else {
        cubic
    }
}

/// Minimum over `s ∈ [0, 1]` of the cubic Hermite polynomial with values `y0, y1` and slopes
/// `d0, d1` at the ends.
#[inline]
pub fn cubic_min_on_unit(y0: f64, d0: f64, y1: f64, d1: f64) -> f64 {
    let mut m = y0.min(y1);
    if d0 >= 0.0 && d1 <= 0.0 {
        // The quadratic c' goes from >= 0 to <= 0: at most one interior critical point, a
        // maximum, so the minimum is at an end.
        return m;
    }
    // c(s) = y0 + d0 s + b s² + c s³
    let b = 3.0 * (y1 - y0) - 2.0 * d0 - d1;
    let c = 2.0 * (y0 - y1) + d0 + d1;
    // c'(s) = d0 + 2 b s + 3 c s² = 0
    let eval = |s: f64| y0 + s * (d0 + s * (b + s * c));
    let qa = 3.0 * c;
    let qb = 2.0 * b;
    let qc = d0;
    if qa.abs() < 1e-300 {
        if qb != 0.0 {
            let s = -qc / qb;
            if s > 0.0 && s < 1.0 {
                m = m.min(eval(s));
            }
        }
        return m;
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return m;
    }
    let sq = disc.sqrt();
    let q = -0.5 * (qb + qb.signum() * sq);
    for s in [if q != 0.0 { qc / q } else { f64::NAN }, q / qa] {
        if s > 0.0 && s < 1.0 {
            m = m.min(eval(s));
        }
    }
    m
}

/// The minimum level, over every obstacle and every simulation step of a planned reference
/// sampled on the grid (`sample(i)`, `i = 0..=n`, is its kinematics `i` steps on), each step
/// judged by [`hermite_min_level`].
pub fn plan_min_level(field: &ObstacleField, dt: f64, n: usize, sample: impl FnMut(usize) -> Kinematics) -> f64 {
    plan_min_level_from(field, dt, None, n, f64::NEG_INFINITY, sample).0
}

/// [`plan_min_level`] over the steps after `from` (`from` = `None`: all of them, from sample
/// 0; `Some(i)`: from sample `i` on), stopped after the first step that brings the minimum
/// below `stop_below`: then that minimum (of the steps so far, below `stop_below`) and the
/// step's end sample `Some(i)`, from which the rest of the minimum can be taken (the minimum of
/// both parts is the whole one's); else the minimum and `None`.
///
/// The levels are computed [`BATCH`] pairs (a step, a nearby obstacle) at a time
/// ([`LevelBatch`], the same bits as [`hermite_min_level`]) and folded in the order of the
/// steps; a stopped check has sampled at most a batch's worth of steps past its stop.
fn plan_min_level_from(
    field: &ObstacleField,
    dt: f64,
    from: Option<usize>,
    n: usize,
    stop_below: f64,
    mut sample: impl FnMut(usize) -> Kinematics,
) -> (f64, Option<usize>) {
    let mut batch = LevelBatch::default();
    // The minimum so far, and the step of the last level folded into it (whose check waits
    // until its step's levels are all in).
    let mut min = f64::INFINITY;
    let mut pending: Option<usize> = None;
    let mut stopped: Option<usize> = None;
    // Folds the batch's levels in order; a step whose levels are all in is checked.
    let fold = |batch: &mut LevelBatch, min: &mut f64, pending: &mut Option<usize>, stopped: &mut Option<usize>| {
        let mut out = [0.0; BATCH];
        batch.hermite_levels(dt, field, &mut out);
        for (g, &l) in out.iter().enumerate().take(batch.held()) {
            let step = batch.slot(g);
            if let Some(p) = *pending {
                if p != step && *min < stop_below {
                    *stopped = Some(p);
                    break;
                }
            }
            *min = min.min(l);
            *pending = Some(step);
        }
        batch.clear();
    };
    let start = from.unwrap_or(0);
    let mut prev = sample(start);
    for i in start + 1..=n {
        let cur = sample(i);
        let len = (cur.pos - prev.pos).norm();
        field.for_each_near(&prev.pos, len, |j, obs| {
            if stopped.is_none() && batch.push(j, obs.ellipse(), &prev, &cur, i, None) {
                fold(&mut batch, &mut min, &mut pending, &mut stopped);
            }
        });
        if stopped.is_some() {
            break;
        }
        prev = cur;
    }
    if stopped.is_none() {
        fold(&mut batch, &mut min, &mut pending, &mut stopped);
    }
    match (stopped, pending) {
        (Some(p), _) => (min, Some(p)),
        (None, Some(p)) if min < stop_below => (min, Some(p)),
        _ => (min, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::Obstacle;

    #[test]
    fn cubic_min_matches_dense_sampling() {
        let cases = [(1.0, -3.0, 1.0, 3.0), (0.5, -0.1, 0.2, 0.4), (0.0, 1.0, 1.0, 1.0), (2.0, -1.0, -1.0, -1.0)];
        for (y0, d0, y1, d1) in cases {
            let b = 3.0 * (y1 - y0) - 2.0 * d0 - d1;
            let c = 2.0 * (y0 - y1) + d0 + d1;
            let dense = (0..=100_000)
                .map(|i| {
                    let s = i as f64 / 100_000.0;
                    y0 + s * (d0 + s * (b + s * c))
                })
                .fold(f64::INFINITY, f64::min);
            let m = cubic_min_on_unit(y0, d0, y1, d1);
            assert!((m - dense).abs() < 1e-9, "{y0} {d0} {y1} {d1}: {m} vs {dense}");
        }
    }

    /// [`plan_min_level_from`] from sample 0 written out with the scalar
    /// [`hermite_min_level`], one step at a time.
    fn scalar_min_level(
        field: &ObstacleField,
        dt: f64,
        n: usize,
        stop_below: f64,
        mut sample: impl FnMut(usize) -> Kinematics,
    ) -> (f64, Option<usize>) {
        let mut prev = sample(0);
        let mut min = f64::INFINITY;
        for i in 1..=n {
            let cur = sample(i);
            let len = (cur.pos - prev.pos).norm();
            field.for_each_near(&prev.pos, len, |_, obs| {
                min = min.min(hermite_min_level(obs.ellipse(), &prev, &cur, dt));
            });
            if min < stop_below {
                return (min, Some(i));
            }
            prev = cur;
        }
        (min, None)
    }

    /// `plan_min_level_from` (levels in batches folded in order, stopped after the first step
    /// below the threshold) against [`scalar_min_level`], to the bit: random quintics among
    /// up to four nearby obstacles (steps with several levels, batches that fill in the middle
    /// of a step), for thresholds at every step's running minimum and just above it (a stop at
    /// every step that lowers the minimum) and at ±∞, and resumed from each stop.
    #[test]
    fn batched_plan_levels_are_the_scalar_ones() {
        let mut uniform = crate::lcg::uniform_in(0x3c6e_f372_fe94_f82b_u64);
        let (mut stops, mut multi) = (0, 0);
        let mut cases = 0;
        while cases < 300 {
            let m = 1 + (uniform(0.0, 4.0) as usize).min(3);
            let obstacles: Vec<Obstacle> = (0..m)
                .map(|k| {
                    let c = Vector2::new(k as f64, uniform(-0.3, 0.3));
                    Obstacle::new(
                        Ellipse::new(c, uniform(0.2, 0.45), uniform(0.15, 0.4), uniform(-3.0, 3.0)).unwrap(),
                        0.5,
                    )
                    .unwrap()
                })
                .collect();
            // (Safety regions of level 3: each obstacle's reaches past its neighbours' centres.)
            let Ok(field) = ObstacleField::new(obstacles, 3.0) else { continue };
            let dt = [0.01, 0.05][cases % 2];
            let n = 5 + uniform(0.0, 150.0) as usize;
            // Through the cluster of obstacles at x = 0, 1, 2, 3.
            let now = Kinematics::new(
                Vector2::new(uniform(-1.0, 0.0), uniform(-0.7, 0.7)),
                Vector2::new(uniform(-1.0, 3.0), uniform(-1.0, 1.0)),
                Vector2::new(uniform(-1.0, 1.0), uniform(-1.0, 1.0)),
            );
            let end = Kinematics::new(
                Vector2::new(uniform(2.5, 4.0), uniform(-0.7, 0.7)),
                Vector2::new(uniform(-1.0, 3.0), uniform(-1.0, 1.0)),
                Vector2::zeros(),
            );
            let Ok(q) = Quintic::new(0.0, n as f64 * dt, &now, &end) else { continue };
            let sample = |i: usize| q.eval(i as f64 * dt);
            // Every step's running minimum (the thresholds) and how many levels it has.
            let mut prefix = Vec::new();
            let mut min = f64::INFINITY;
            for i in 1..=n {
                let (a, b) = (sample(i - 1), sample(i));
                let mut levels = 0;
                field.for_each_near(&a.pos, (b.pos - a.pos).norm(), |_, obs| {
                    min = min.min(hermite_min_level(obs.ellipse(), &a, &b, dt));
                    levels += 1;
                });
                multi += usize::from(levels > 1);
                prefix.push(min);
            }
            let mut thresholds = vec![f64::NEG_INFINITY, f64::INFINITY];
            for &p in &prefix {
                thresholds.extend([p, p.next_up()]);
            }
            for stop_below in thresholds {
                let want = scalar_min_level(&field, dt, n, stop_below, sample);
                let got = plan_min_level_from(&field, dt, None, n, stop_below, sample);
                assert_eq!(
                    (got.0.to_bits(), got.1),
                    (want.0.to_bits(), want.1),
                    "case {cases}, stop below {stop_below}"
                );
                if let Some(at) = got.1 {
                    stops += 1;
                    let rest = plan_min_level_from(&field, dt, Some(at), n, f64::NEG_INFINITY, sample);
                    let whole = scalar_min_level(&field, dt, n, f64::NEG_INFINITY, sample).0;
                    assert_eq!(got.0.min(rest.0).to_bits(), whole.to_bits(), "case {cases}, resumed at {at}");
                }
            }
            cases += 1;
        }
        assert!(stops > 3000 && multi > 1000, "{stops} stops, {multi} steps with several levels");
    }

    /// The search of [`Supervisor::plan_in`] as first written: each length's cycle solution
    /// integrated from the start, each plan's check whole, the best kept as it goes.
    /// Also returns whether the settling check turned some plan's clear quintic unclear.
    fn plan_in_whole(
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        j: usize,
        reversed: bool,
    ) -> (Option<InPlan>, bool) {
        let mut settle_decided = false;
        let cycle = field.get(j).cycle_of(reversed);
        let guarded = params.cfg.policy == Policy::Guarded;
        let dt = params.dt;
        let settle_steps = ((0.5 * (1.0 + params.cfg.safety_level).ln() + 3.5) / dt).ceil() as usize;
        let mut n = params.in_steps;
        let mut best: Option<InPlan> = None;
        let l_start = cycle.ellipse().level(&now.pos);
        loop {
            let z_end = integrate_cycle(cycle, now.pos, dt, n);
            let stable = !guarded || keeps_level_identity(cycle.ellipse(), l_start, &z_end);
            let quintic = stable.then(|| {
                let (f, a) = cycle.velocity_and_acceleration(&z_end);
                Quintic::new(t, t + n as f64 * dt, now, &Kinematics::new(z_end, f, a))
            });
            if let Some(Ok(q)) = quintic {
                if !guarded {
                    return (Some(InPlan { clear: 0.0, quintic: q, z_end, steps: n, reversed }), false);
                }
                let mut clear = scalar_min_level(field, dt, n, f64::NEG_INFINITY, |i| q.eval(t + i as f64 * dt)).0;
                if clear >= -PLAN_TOLERANCE && !settles_alone(field, j, cycle, &z_end, dt) {
                    let mut z = z_end;
                    clear = clear.min(
                        scalar_min_level(field, dt, settle_steps, f64::NEG_INFINITY, |i| {
                            if i > 0 {
                                z = rk4_cycle_step(cycle, &z, dt);
                            }
                            let (f, a) = cycle.velocity_and_acceleration(&z);
                            Kinematics::new(z, f, a)
                        })
                        .0,
                    );
                    settle_decided |= clear < -PLAN_TOLERANCE;
                }
                if best.as_ref().is_none_or(|b| clear > b.clear) {
                    best = Some(InPlan { clear, quintic: q, z_end, steps: n, reversed });
                }
                if clear >= -PLAN_TOLERANCE {
                    break;
                }
            }
            if n <= 2 {
                break;
            }
            n = (n / 2).max(2);
        }
        (best, settle_decided)
    }

    /// `plan_in` (one integration through every length, checks stopped at the first level
    /// below the tolerance and completed only when no plan is clear) returns the same plan, to
    /// the bit, as the search written out whole, on random fields of up to four obstacles and
    /// vehicles at random states near one of them: plans clear at the first length, at a later
    /// one and at none, with and without the settling check, each seen many times.
    #[test]
    fn plan_in_is_the_whole_search_bit_for_bit() {
        let mut uniform = crate::lcg::uniform_in(0x9e37_79b9_7f4a_7c15_u64);
        let (mut first, mut later, mut none, mut settled, mut paper) = (0, 0, 0, 0, 0);
        // Plans found unclear by the settling check, where no plan is clear.
        let mut settle_stopped = 0;
        let mut cases = 0;
        while cases < 3000 {
            let m = 1 + (uniform(0.0, 4.0) as usize).min(3);
            // Half the fields put their second obstacle just beside the first (gaps of 0.05–0.6
            // between the discs about them), where a cycle solution settling onto one passes
            // the other.
            let beside = uniform(0.0, 1.0) < 0.5;
            let obstacles = random_obstacles(&mut uniform, m, beside, (-0.5, 0.3), 3.0);
            let policy = if uniform(0.0, 1.0) < 0.9 { Policy::Guarded } else { Policy::Paper };
            let cfg = AvoidanceConfig { policy, transition_in: uniform(0.05, 1.5), ..Default::default() };
            let dt = [0.01, 0.02, 0.05][(uniform(0.0, 3.0) as usize).min(2)];
            let (Ok(field), Ok(params)) =
                (ObstacleField::new(obstacles.clone(), cfg.safety_level), SupervisorParams::new(cfg, dt))
            else {
                continue;
            };
            let j = (uniform(0.0, m as f64) as usize).min(m - 1);
            let e = *field.get(j).ellipse();
            // A point at level 0.05–1.5 about obstacle `j`, outside every ellipse.
            let (angle, level) = (uniform(-3.2, 3.2), uniform(0.05, 1.5));
            let pos = e.from_unit(&(Vector2::new(angle.cos(), angle.sin()) * (1.0 + level).sqrt()));
            if (0..m).any(|i| field.get(i).ellipse().level(&pos) <= 0.0) {
                continue;
            }
            let (speed, heading) = (uniform(0.0, 12.0), uniform(-3.2, 3.2));
            let toward = (e.center() - pos).normalize();
            let vel = (0.7 * toward + 0.3 * Vector2::new(heading.cos(), heading.sin())) * speed;
            let now = Kinematics::new(pos, vel, Vector2::new(uniform(-3.0, 3.0), uniform(-3.0, 3.0)));
            let reversed = uniform(0.0, 1.0) < 0.5;
            let t = uniform(0.0, 10.0);
            // A third of the fields get one more, small obstacle on the cycle solution a little
            // after the longest plan's end, which only the settling checks meet (each length's
            // cycle solution goes on through it).
            let mut field = field;
            if uniform(0.0, 1.0) < 0.3 {
                let after = params.in_steps + 3 + uniform(0.0, 40.0) as usize;
                let p = integrate_cycle(field.get(j).cycle_of(reversed), pos, dt, after);
                let r = 0.5 * ((1.0 + e.level(&p)).sqrt() - 1.0) * e.a().min(e.b());
                if r.is_finite() && r > 0.01 {
                    let mut more = obstacles.clone();
                    more.push(Obstacle::new(Ellipse::new(p, r, 0.7 * r, 0.3).unwrap(), 0.5).unwrap());
                    let Ok(f) = ObstacleField::new(more, cfg.safety_level) else { continue };
                    field = f;
                }
            }
            let m = field.len();
            if (0..m).any(|i| field.get(i).ellipse().level(&pos) <= 0.0) {
                continue;
            }
            let sup = Supervisor::new();
            let got = sup.plan_in(&params, &field, t, &now, j, reversed);
            let (want, settle_decided) = plan_in_whole(&params, &field, t, &now, j, reversed);
            assert_eq!(format!("{got:?}"), format!("{want:?}"), "case {cases}: {now:?} j = {j}");
            cases += 1;
            let cycle = field.get(j).cycle_of(reversed);
            match want {
                _ if policy == Policy::Paper => paper += 1,
                Some(p) if p.clear >= -PLAN_TOLERANCE && p.steps == params.in_steps => first += 1,
                Some(p) if p.clear >= -PLAN_TOLERANCE => later += 1,
                Some(_) => {
                    none += 1;
                    settle_stopped += usize::from(settle_decided);
                }
                None => {}
            }
            if want.is_some_and(|p| !settles_alone(&field, j, cycle, &p.z_end, dt)) {
                settled += 1;
            }
        }
        assert!(
            first > 100 && later > 100 && none > 100 && settled > 100 && paper > 50 && settle_stopped > 20,
            "{first} {later} {none} {settled} {paper} {settle_stopped}"
        );
    }

    /// `tracks_own_reference` is whether `reference` is not the nominal one, and
    /// `cycle_reference` its cycle's, in every mode, with and without a quintic.
    #[test]
    fn tracks_own_reference_is_reference_not_nominal() {
        let e = Ellipse::new(Vector2::new(0.0, 0.0), 1.0, 0.5, 0.3).unwrap();
        let field = ObstacleField::new(vec![Obstacle::new(e, 0.5).unwrap()], 1.0).unwrap();
        let k = |x: f64| Kinematics::new(Vector2::new(x, 0.0), Vector2::zeros(), Vector2::zeros());
        let q = Quintic::new(0.0, 1.0, &k(3.0), &k(2.0)).unwrap();
        for kind in ModeKind::ALL {
            for quintic in [None, Some(q)] {
                let sup = Supervisor { kind, quintic, obstacle: 0, ..Supervisor::new() };
                let own = !matches!(sup.reference(&field), Reference::Nominal);
                assert_eq!(sup.tracks_own_reference(), own, "{kind:?}, quintic {}", quintic.is_some());
                let cycle = match sup.reference(&field) {
                    Reference::Cycle { z, cycle } => Some((z, cycle)),
                    _ => None,
                };
                assert_eq!(sup.cycle_reference(&field).map(|(z, c)| (z, *c)), cycle, "{kind:?}");
            }
        }
    }

    /// `m` random obstacles (semi-axes 0.4–1.4 and 0.3–1.0, any orientation, turning either
    /// way), centred within `spread` of the origin; with `beside`, the second one beside the
    /// first, the gap between the discs about them drawn from `gap`.
    fn random_obstacles(
        uniform: &mut impl FnMut(f64, f64) -> f64,
        m: usize,
        beside: bool,
        gap: (f64, f64),
        spread: f64,
    ) -> Vec<Obstacle> {
        let mut ellipses: Vec<Ellipse> = Vec::new();
        for i in 0..m {
            let (a, b, phi) = (uniform(0.4, 1.4), uniform(0.3, 1.0), uniform(-3.0, 3.0));
            let center = match ellipses.first() {
                Some(e0) if beside && i == 1 => {
                    let d = e0.bounding_radius() + a + uniform(gap.0, gap.1);
                    let w = uniform(-3.2, 3.2);
                    e0.center() + d * Vector2::new(w.cos(), w.sin())
                }
                _ => Vector2::new(uniform(-spread, spread), uniform(-spread, spread)),
            };
            ellipses.push(Ellipse::new(center, a, b, phi).unwrap());
        }
        ellipses
            .into_iter()
            .map(|e| Obstacle::new(e, if uniform(0.0, 1.0) < 0.5 { 0.5 } else { -0.7 }).unwrap())
            .collect()
    }

    /// A virtual reference at constant acceleration.
    struct Drift {
        p0: Vector2<f64>,
        v0: Vector2<f64>,
        a: Vector2<f64>,
        dt: f64,
    }

    impl VirtualFuture for Drift {
        fn at_step(&self, k: usize) -> Kinematics {
            let t = k as f64 * self.dt;
            Kinematics::new(self.p0 + self.v0 * t + self.a * (0.5 * t * t), self.v0 + self.a * t, self.a)
        }
    }

    /// How the whole ranking chose.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    enum Chosen {
        /// Candidate `c` (0: `T_out`, 1: `2 T_out`, 2: `3 T_out`, 3: `T_out/2`) taken outright,
        /// calm and gentle.
        Outright(usize),
        /// The slowest gentle one, none calm and gentle.
        SlowestGentle,
        /// The first calm one, none gentle.
        FirstCalm,
        /// The slowest of all, none gentle nor calm.
        Slowest,
        /// None clear.
        None,
    }

    /// [`Supervisor::exit_blend`] as written before candidates were paused: each candidate
    /// sampled whole, one after the other, and ranked in that order.
    fn exit_blend_whole<V: VirtualFuture>(
        sup: &Supervisor,
        params: &SupervisorParams,
        field: &ObstacleField,
        t: f64,
        now: &Kinematics,
        virt: &V,
    ) -> (Option<ExitPlan>, Chosen) {
        let cycle = field.get(sup.obstacle).cycle_of(sup.reversed);
        let ctx = BlendContext {
            cycle,
            field,
            virt,
            obstacle: sup.obstacle,
            dt: params.dt,
            safety_level: params.cfg.safety_level,
        };
        let (hold, over, out) = (sup.returns >= MAX_RETURNS, sup.past_max_revolutions(params), params.out_steps);
        let mut slowest: Option<(f64, bool, usize, usize)> = None;
        let mut first_calm: Option<(usize, usize)> = None;
        for (c, n) in [out, 2 * out, 3 * out, (out / 2).max(1)].into_iter().enumerate() {
            if n > params.horizon_steps {
                continue;
            }
            let mut b = ExitBlend::new(&ctx, sup.z, n);
            assert!(b.run(&ctx, f64::INFINITY));
            let Some((peak, gentle, verified)) = sup.rank_blend(params, &ctx, t, hold, &b) else { continue };
            let calm = 2.0 * now.vel.norm().max(virt.at_step(n).vel.norm()) + 1.0;
            if over && peak > calm {
                continue;
            }
            if peak <= calm && gentle {
                return (Some(ExitPlan::Blend(n, verified)), Chosen::Outright(c));
            }
            let rank = |p: f64, g: bool| (!g, p);
            if slowest.is_none_or(|(p, g, _, _)| rank(peak, gentle) < rank(p, g)) {
                slowest = Some((peak, gentle, n, verified));
            }
            if peak <= calm && first_calm.is_none() {
                first_calm = Some((n, verified));
            }
        }
        match (slowest, first_calm) {
            (Some((_, true, n, v)), _) => (Some(ExitPlan::Blend(n, v)), Chosen::SlowestGentle),
            (_, Some((n, v))) => (Some(ExitPlan::Blend(n, v)), Chosen::FirstCalm),
            (Some((_, _, n, v)), None) => (Some(ExitPlan::Blend(n, v)), Chosen::Slowest),
            (None, None) => (None, Chosen::None),
        }
    }

    /// [`Supervisor::exit_blend`], which pauses a candidate once its peak speed passes `calm`
    /// and samples it on only while it may still rank first, chooses as
    /// [`exit_blend_whole`] (every candidate sampled whole, in order) does, bit for bit (the
    /// sampling itself is checked against an independent implementation, bit for bit, by
    /// `tests/python/guarded_policy_reference.py`, through whole runs): over
    /// random fields (an obstacle beside the cycle's in most of them, for handovers), states
    /// on the cycle, virtual references near and far, slow and fast, with and without hold
    /// and past `max_revolutions`. Every way of choosing is seen many times. And a blend
    /// paused at random bounds, then sampled on, ends in the state of one sampled whole.
    #[test]
    fn exit_blend_is_the_whole_ranking_bit_for_bit() {
        let mut uniform = crate::lcg::uniform_in(0x2545_f491_4f6c_dd1d_u64);
        let mut seen: std::collections::HashMap<Chosen, usize> = std::collections::HashMap::new();
        let (mut cases, mut paused, mut singles) = (0, 0, 0);
        while cases < 8000 {
            let m = 1 + (uniform(0.0, 3.0) as usize).min(2);
            let beside = uniform(0.0, 1.0) < 0.7;
            let obstacles = random_obstacles(&mut uniform, m, beside, (-0.3, 0.4), 4.0);
            let dt = [0.01, 0.02, 0.05][(uniform(0.0, 3.0) as usize).min(2)];
            // One case in ten with `T_out` a single step: the lengths are then 1, 2, 3 and 1.
            let single = uniform(0.0, 1.0) < 0.1;
            let cfg = AvoidanceConfig {
                transition_in: uniform(0.1, 1.5),
                transition_out: if single { dt } else { uniform(0.1, 2.5) },
                lookahead: uniform(1.0, 8.0),
                ..Default::default()
            };
            let (Ok(field), Ok(params)) =
                (ObstacleField::new(obstacles, cfg.safety_level), SupervisorParams::new(cfg, dt))
            else {
                continue;
            };
            let j = (uniform(0.0, m as f64) as usize).min(m - 1);
            let e = *field.get(j).ellipse();
            let reversed = uniform(0.0, 1.0) < 0.5;
            let w = uniform(-3.2, 3.2);
            let z = e.from_unit(&Vector2::new(w.cos(), w.sin()));
            if (0..m).any(|i| i != j && field.get(i).ellipse().level(&z) <= 0.0) {
                continue;
            }
            let (f, a) = field.get(j).cycle_of(reversed).velocity_and_acceleration(&z);
            let now = Kinematics::new(z, f * uniform(0.5, 1.5), a);
            // The virtual reference 0.5–15 away, at 0–8 m/s, accelerating a little.
            let (r, wr, speed, heading) =
                (uniform(0.5, 15.0), uniform(-3.2, 3.2), uniform(0.0, 8.0), uniform(-3.2, 3.2));
            let virt = Drift {
                p0: z + r * Vector2::new(wr.cos(), wr.sin()),
                v0: speed * Vector2::new(heading.cos(), heading.sin()),
                a: Vector2::new(uniform(-0.5, 0.5), uniform(-0.5, 0.5)),
                dt,
            };
            // (As the guarded exit's first test: the virtual reference in sight.)
            if e.contains(&virt.p0) || blocks_line_of_sight(&e, &z, &virt.p0) {
                continue;
            }
            let sup = Supervisor {
                kind: ModeKind::OnCycle,
                obstacle: j,
                z,
                reversed,
                returns: if uniform(0.0, 1.0) < 0.2 { MAX_RETURNS } else { 0 },
                angle: if uniform(0.0, 1.0) < 0.2 { TAU * params.cfg.max_revolutions } else { 1.0 },
                ..Supervisor::new()
            };
            let t = uniform(0.0, 10.0);
            let got = sup.exit_blend(&params, &field, t, &now, &virt);
            let (want, chosen) = exit_blend_whole(&sup, &params, &field, t, &now, &virt);
            assert_eq!(got, want, "case {cases}: {chosen:?}, {now:?}, j = {j}");
            // A blend paused at any bounds and sampled on ends as one sampled whole, by bits.
            let ctx = BlendContext {
                cycle: field.get(j).cycle_of(reversed),
                field: &field,
                virt: &virt,
                obstacle: j,
                dt,
                safety_level: params.cfg.safety_level,
            };
            let n = 1 + uniform(0.0, params.horizon_steps as f64) as usize;
            let mut whole = ExitBlend::new(&ctx, z, n);
            assert!(whole.run(&ctx, f64::INFINITY));
            let mut bounds = [0.0; 3].map(|_| whole.peak() * uniform(0.0, 1.1));
            bounds.sort_by(f64::total_cmp);
            let mut parts = ExitBlend::new(&ctx, z, n);
            for bound in bounds {
                let done = parts.run(&ctx, bound);
                assert_eq!(done, parts.i == n && parts.peak() <= bound);
                paused += usize::from(parts.i < n);
            }
            parts.run(&ctx, f64::INFINITY);
            assert_eq!(format!("{parts:?}"), format!("{whole:?}"), "case {cases}: n = {n}");
            *seen.entry(chosen).or_default() += 1;
            singles += usize::from(params.out_steps == 1);
            cases += 1;
        }
        for c in [
            Chosen::Outright(0),
            Chosen::Outright(1),
            Chosen::Outright(2),
            Chosen::Outright(3),
            Chosen::SlowestGentle,
            Chosen::FirstCalm,
            Chosen::Slowest,
            Chosen::None,
        ] {
            assert!(seen.get(&c).copied().unwrap_or(0) >= 15, "{c:?} seen too rarely: {seen:?}");
        }
        assert!(paused > 8000 && singles > 400, "{paused} pauses, {singles} cases of T_out = dt");
    }

    #[test]
    fn config_validation_names_fields() {
        let c = AvoidanceConfig { safety_level: -1.0, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("avoidance.safety_level"));
        let c = AvoidanceConfig { lookahead: 1.0, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("avoidance.lookahead"));
        assert!(Policy::parse("fast").unwrap_err().to_string().contains("policy"));
    }
}
