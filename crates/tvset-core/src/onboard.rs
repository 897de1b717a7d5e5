//! The supervised formation controller for real vehicles: the simulator's switching rules and
//! eq 11's control, fed with measured states instead of integrating a model.
//!
//! A control loop on board (or at a ground station) calls [`Onboard::control`] once per
//! control period `dt`, the `n`-th call at `t = n·dt`, with every follower's measured state
//! `[x, y, ẋ, ẏ]`. Each call runs exactly what [`Simulation::step`](crate::sim::Simulation::step)
//! runs at step `n` before it integrates: the virtual leader's reference, planned ahead over
//! the look-ahead horizon with its own avoidance; for each follower the [`Supervisor`]'s
//! switching rules at its measured kinematics (detection, transitions in and out, the cycles
//! of eqs 36–38), then its reference (eq 28 around the leader, a quintic of eq 35, or the
//! limit-cycle solution of eq 34, whose own state is advanced by one RK4 step of eq 16) and
//! the control of eq 11 (eqs 30–33). The vehicle applies the returned `u` until the next call
//! (a zero-order hold), which [`Hold`] chooses:
//!
//! * [`Hold::Mean`] (the default): the mean over the period of eq 11's continuous control
//!   along the model's own prediction, RK4's `(u₁ + 2u₂ + 2u₃ + u₄)/6` (the simulator's step
//!   from the measured state). Held constant, it gives the double integrator the velocity the
//!   simulator's step ends with, and its position to `O(dt³)`: the vehicle tracks its
//!   reference as a simulated one does. Under an exact zero-order hold a follower on a cycle
//!   rides its ellipse (level 0) to within that `O(dt³)`: on the paper preset the lowest level
//!   any follower reaches is −1.8e-6 at `dt = 0.02` (−2.9e-7 at 0.01), and over 200 random
//!   scenarios at most `28·dt³` below 0 (`tests/onboard.rs` checks `50·dt³`).
//! * [`Hold::Sample`]: eq 11 at the measured state, `u₁`, the continuous law sampled. Held
//!   for a period it lags a fast-changing reference (a short transition's quintic): on the
//!   paper preset at `dt = 0.02` a follower dips to level −0.013, inside its avoidance ellipse
//!   (at `dt = 0.01` it stays out). Fed the states and acceleration estimates of a
//!   [`Simulation`](crate::sim::Simulation), it returns that simulation's recorded controls,
//!   modes and events bit for bit until either reports a divergence (`tests/onboard.rs`).
//!
//! The acceleration in the supervisor's kinematics (its parabola test and step interpolants)
//! is the vehicle's own estimate when given, else the control of the previous call (what a
//! zero-order hold applies), and at the first call the control the nominal target asks for
//! (as the simulator starts).
//!
//! ```
//! use nalgebra::{Vector2, Vector4};
//! use tvset_core::onboard::{Onboard, OnboardOptions};
//! use tvset_core::scenario::Scenario;
//!
//! let model = Scenario::paper().model()?;
//! let dt = 0.01;
//! let mut ctrl = Onboard::new(&model, &OnboardOptions { dt, ..Default::default() })?;
//! // The "vehicles": double integrators under a zero-order hold, integrated exactly.
//! let mut x: Vec<Vector4<f64>> = model.initial_states.clone();
//! let mut u = vec![Vector2::zeros(); x.len()];
//! for _ in 0..2000 {
//!     ctrl.control(&x, None, &mut u)?;
//!     for (xi, ui) in x.iter_mut().zip(&u) {
//!         let (p, v) = (Vector2::new(xi[0], xi[1]), Vector2::new(xi[2], xi[3]));
//!         let (p, v) = (p + v * dt + 0.5 * ui * dt * dt, v + ui * dt);
//!         *xi = Vector4::new(p.x, p.y, v.x, v.y);
//!     }
//! }
//! // By t = 20 both followers have gone round their obstacles and hold the formation.
//! for (i, xi) in x.iter().enumerate() {
//!     let target = ctrl.target(i);
//!     assert!((Vector2::new(xi[0], xi[1]) - target.pos).norm() < 0.05);
//! }
//! # Ok::<(), tvset_core::Error>(())
//! ```

use nalgebra::{Vector2, Vector4};

use crate::control::FormationController;
use crate::error::{positive, Error, Result, VehicleId};
use crate::kinematics::Kinematics;
use crate::obstacle::ObstacleField;
use crate::path::Path;
use crate::sim::{
    control_for, diverged, push_leader_events, reference_ok, reference_stages, rk4_stages, supervision_is_idle,
    FormationFuture, Leader, Model, DIVERGENCE_LIMIT,
};
use crate::supervisor::{Event, EventKind, ModeKind, Policy, Role, Supervisor, SupervisorParams};

/// What [`Onboard::control`] returns for the vehicle to hold over the period.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hold {
    /// The mean of eq 11's control over the period along the model's RK4 prediction from the
    /// measured state, `(u₁ + 2u₂ + 2u₃ + u₄)/6`: held constant, the velocity change of the
    /// simulator's step.
    #[default]
    Mean,
    /// Eq 11 at the measured state (`u₁`), the continuous law sampled: the control a
    /// simulation records.
    Sample,
}

impl Hold {
    /// `"mean"` or `"sample"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Hold::Mean => "mean",
            Hold::Sample => "sample",
        }
    }

    /// Parses [`Hold::as_str`]'s names.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `hold` for any other string.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "mean" => Ok(Hold::Mean),
            "sample" => Ok(Hold::Sample),
            _ => Err(Error::invalid("hold", format!("{s:?}"), "\"mean\" or \"sample\"")),
        }
    }
}

/// [`Hold::as_str`].
impl std::fmt::Display for Hold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// [`Hold::parse`].
impl std::str::FromStr for Hold {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Hold::parse(s)
    }
}

/// The options of [`Onboard::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnboardOptions {
    /// The control period: the `n`-th call of [`Onboard::control`] is at `t = n·dt`. Default
    /// 0.01 (the simulator's default step; the guarded policy's guarantees are tested for
    /// 0.005 to 0.02).
    pub dt: f64,
    /// Override the model's policy.
    pub policy: Option<Policy>,
    /// What the returned control is. Default [`Hold::Mean`].
    pub hold: Hold,
}

impl Default for OnboardOptions {
    fn default() -> Self {
        OnboardOptions { dt: 0.01, policy: None, hold: Hold::Mean }
    }
}

/// One follower's supervisor and what the next call needs of this one.
#[derive(Debug, Clone, Copy)]
struct Follower {
    offset: Vector2<f64>,
    sup: Supervisor,
    /// The kinematics at the last call (its measured state and the control returned: held
    /// over the period, its acceleration), which the switching rules read as the start of the
    /// last period.
    prev: Option<Kinematics>,
    /// The reference tracked at the last call.
    target: Kinematics,
}

/// The supervised formation controller of a [`Model`] for vehicles whose states are measured:
/// see the [module documentation](self).
///
/// No heap allocation after [`Onboard::new`] (the event list of a call is sized for it, in a
/// clone as well).
#[derive(Debug)]
pub struct Onboard {
    params: SupervisorParams,
    controller: FormationController,
    field: ObstacleField,
    leader: Leader,
    followers: Vec<Follower>,
    hold: Hold,
    n: u64,
    events: Vec<Event>,
    /// The error that stopped a call part-way (the controller's state is then inconsistent:
    /// every later call returns it again).
    failed: Option<Error>,
}

impl Clone for Onboard {
    fn clone(&self) -> Self {
        // (A derived clone of `events` would keep its length, not the capacity a call needs.)
        let mut events = Vec::with_capacity(self.events.capacity());
        events.extend_from_slice(&self.events);
        Onboard {
            params: self.params,
            controller: self.controller,
            field: self.field.clone(),
            leader: self.leader.clone(),
            followers: self.followers.clone(),
            hold: self.hold,
            n: self.n,
            events,
            failed: self.failed.clone(),
        }
    }
}

impl Onboard {
    /// The controller of `model` with `options` (the control period, the policy, the hold).
    /// The model's initial states are not used: the first call's states are.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `dt <= 0` (or a `dt` the supervisor rejects), no
    /// followers, an obstacle field built for another safety level than `model.avoidance`'s
    /// ([`Model::check_safety_level`]), or an obstacle whose cycle RK4 steps of `dt` would draw
    /// inside its ellipse
    /// (`obstacles[j].omega`, [`crate::obstacle::ObstacleField::check_rk4_cycles`]);
    /// [`Error::NonFinite`] for a non-finite offset; [`Error::StartsInsideObstacle`] when the
    /// leader's reference starts inside (or on) an avoidance ellipse; [`Error::Diverged`] when
    /// it is not finite over the look-ahead horizon.
    pub fn new(model: &Model, options: &OnboardOptions) -> Result<Self> {
        let OnboardOptions { dt, policy, hold } = *options;
        positive("dt", dt)?;
        let q = model.offsets.len();
        if q == 0 {
            return Err(Error::invalid("followers", "[] (0 followers)", "at least one follower"));
        }
        for (i, off) in model.offsets.iter().enumerate() {
            crate::error::finite_all(&format!("followers[{i}].offset"), off.as_slice())?;
        }
        model.check_safety_level()?;
        let mut avoidance = model.avoidance;
        if let Some(p) = policy {
            avoidance.policy = p;
        }
        let params = SupervisorParams::new(avoidance, dt)?;
        model.obstacles.check_rk4_cycles(dt)?;
        let field = model.obstacles.clone();
        let start = model.path.sample(0.0);
        if !reference_ok(&start) {
            return Err(diverged(0.0, VehicleId::Leader, "reference", &start));
        }
        if let Some((j, level)) = field.lowest_level(&start.pos).first_inside {
            return Err(Error::StartsInsideObstacle { vehicle: VehicleId::Leader, obstacle: j, level });
        }
        // A formation target beyond the divergence limit (a huge offset), as the simulator
        // refuses it.
        for (i, off) in model.offsets.iter().enumerate() {
            let target = Kinematics { pos: start.pos + off, ..start };
            if !reference_ok(&target) {
                return Err(diverged(0.0, VehicleId::Follower(i), "reference", &target));
            }
        }
        // Steps `n − 1` (the last step's start) to `n + horizon`.
        let leader = Leader::new(model.path.clone(), params.horizon_steps + 2, params.horizon_steps, &params, &field)?;
        let followers = model
            .offsets
            .iter()
            .map(|&offset| Follower { offset, sup: Supervisor::new(), prev: None, target: Kinematics::default() })
            .collect();
        Ok(Onboard {
            params,
            controller: model.controller,
            field,
            leader,
            followers,
            hold,
            n: 0,
            // A call reports at most three events of the leader and four of each follower.
            events: Vec::with_capacity(3 + 4 * q),
            failed: None,
        })
    }

    /// The controls for the current period, `t = n·dt` at the `n`-th call (from 0): `states[i]`
    /// is follower `i`'s measured `[x, y, ẋ, ẏ]`, `accelerations` (optional) its measured or
    /// estimated acceleration, and `out[i]` receives its control `u` (eq 11) to apply until the
    /// next call. Then the controller moves on to the next period.
    ///
    /// Without `accelerations`, each follower's acceleration is taken to be the control of the
    /// previous call (at the first call, the control its nominal target asks for).
    ///
    /// # Errors
    /// Checked before anything changes, so that a rejected call can be repeated with good
    /// data: [`Error::InvalidParameter`] naming `states`, `accelerations` or `out` when its
    /// length is not the number of followers, or naming `states[i][k]` (or
    /// `accelerations[i][k]`) when a value is beyond `1e100` in magnitude;
    /// [`Error::NonFinite`] naming the same for NaN or infinite values;
    /// [`Error::StartsInsideObstacle`] at the first call, for a follower measured inside (or
    /// on) an avoidance ellipse. After the checks: [`Error::Diverged`] when the leader's or a
    /// follower's reference leaves the finite range, or a control is not finite (beyond
    /// `1e100` in magnitude, [`DIVERGENCE_LIMIT`], for both); the controller is then left as it
    /// stopped, and every later call returns the same error.
    pub fn control(
        &mut self,
        states: &[Vector4<f64>],
        accelerations: Option<&[Vector2<f64>]>,
        out: &mut [Vector2<f64>],
    ) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        self.check(states, accelerations, out)?;
        let result = self.advance(states, accelerations, out);
        if let Err(e) = &result {
            self.failed = Some(e.clone());
        }
        result
    }

    /// The checks of [`Onboard::control`] that precede any change.
    fn check(
        &self,
        states: &[Vector4<f64>],
        accelerations: Option<&[Vector2<f64>]>,
        out: &[Vector2<f64>],
    ) -> Result<()> {
        let q = self.followers.len();
        let rows = |name: &str, len: usize| {
            if len == q {
                Ok(())
            } else {
                Err(Error::invalid(name, format!("{len} rows"), format!("one row per follower ({q})")))
            }
        };
        rows("states", states.len())?;
        rows("out", out.len())?;
        let values = |name: &str, i: usize, v: &[f64]| -> Result<()> {
            for (k, &x) in v.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Error::NonFinite { name: format!("{name}[{i}][{k}]"), value: x });
                }
                if x.abs() > DIVERGENCE_LIMIT {
                    return Err(Error::invalid(format!("{name}[{i}][{k}]"), x, "a magnitude of at most 1e100"));
                }
            }
            Ok(())
        };
        for (i, x) in states.iter().enumerate() {
            values("states", i, x.as_slice())?;
        }
        if let Some(a) = accelerations {
            rows("accelerations", a.len())?;
            for (i, x) in a.iter().enumerate() {
                values("accelerations", i, x.as_slice())?;
            }
        }
        if self.n == 0 {
            for (i, x) in states.iter().enumerate() {
                if let Some((j, level)) = self.field.lowest_level(&Vector2::new(x[0], x[1])).first_inside {
                    return Err(Error::StartsInsideObstacle { vehicle: VehicleId::Follower(i), obstacle: j, level });
                }
            }
        }
        Ok(())
    }

    /// [`Onboard::control`] after its checks.
    fn advance(
        &mut self,
        states: &[Vector4<f64>],
        accelerations: Option<&[Vector2<f64>]>,
        out: &mut [Vector2<f64>],
    ) -> Result<()> {
        let n = self.n;
        let dt = self.params.dt;
        let t = n as f64 * dt;
        while self.leader.next <= n + self.params.horizon_steps as u64 {
            self.leader.generate(&self.params, &self.field)?;
        }
        let Onboard { params, controller, field, leader, followers, events, hold, .. } = self;
        let ring = &leader.ring;
        let ls = ring.at(n);
        events.clear();
        push_leader_events(events, ls, t);
        for (i, f) in followers.iter_mut().enumerate() {
            let x = states[i];
            let offset = f.offset;
            let nominal = |k: usize| ls.target(k, offset);
            let (pos, vel) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
            let acc = match (accelerations, f.prev) {
                (Some(a), _) => a[i],
                (None, Some(prev)) => prev.acc,
                (None, None) => control_for(controller, &x, &nominal(0)),
            };
            let now = Kinematics::new(pos, vel, acc);
            let mut emitted = [(EventKind::Detected, 0); 4];
            let mut count = 0;
            let mut emit = |k: EventKind, j: usize| {
                if count < emitted.len() {
                    emitted[count] = (k, j);
                    count += 1;
                }
            };
            // Skipped where it can do nothing, as the simulator skips an idle follower's.
            if !supervision_is_idle(&f.sup, field, f.prev.as_ref(), &pos) {
                let fut = FormationFuture { ring, base: n, offset, planned: leader.next };
                f.sup.supervise(params, field, Role::Follower, n, t, &now, f.prev.as_ref(), &fut, &mut emit);
            }
            for &(kind, obstacle) in &emitted[..count] {
                events.push(Event { t, vehicle: VehicleId::Follower(i), kind, obstacle });
            }
            let (kins, z_next) = reference_stages(&f.sup.reference(field), t, dt, nominal);
            // A reference that left the finite range (the paper policy's cycle entered far
            // outside its ellipse at a large `dt`: RK4 of eq 16 is unstable there, SPEC §6) is
            // reported as such, before the vehicle it drives does.
            if !reference_ok(&kins[0]) {
                return Err(diverged(t, VehicleId::Follower(i), "reference", &kins[0]));
            }
            let u = match hold {
                Hold::Sample => control_for(controller, &x, &kins[0]),
                Hold::Mean => {
                    // The simulator's RK4 step from `x`, its stage controls weighted as RK4
                    // weights its velocity change.
                    let ([u1, u2, u3, u4], _) = rk4_stages(controller, &x, &kins, dt);
                    (u1 + 2.0 * u2 + 2.0 * u3 + u4) / 6.0
                }
            };
            // (Beyond `1e100`, as the simulator's divergence limit on states: the next call's
            // measured state would be refused as beyond it.)
            if let Some(&v) = u.iter().find(|v| v.is_nan() || v.abs() > DIVERGENCE_LIMIT) {
                return Err(Error::Diverged {
                    t,
                    vehicle: VehicleId::Follower(i),
                    quantity: "control".into(),
                    value: v,
                });
            }
            if let Some(z) = z_next {
                f.sup.set_cycle_state(z);
            }
            f.prev = Some(Kinematics::new(pos, vel, u));
            f.target = kins[0];
            out[i] = u;
        }
        self.n += 1;
        Ok(())
    }

    /// The error that stopped a call part-way, which every later call returns, if any.
    pub fn error(&self) -> Option<&Error> {
        self.failed.as_ref()
    }

    /// The number of followers.
    pub fn n_followers(&self) -> usize {
        self.followers.len()
    }

    /// The control period.
    pub fn dt(&self) -> f64 {
        self.params.dt
    }

    /// The calls made so far: the next call is at `t = ticks()·dt`.
    pub fn ticks(&self) -> u64 {
        self.n
    }

    /// The time of the next call, `ticks()·dt`.
    pub fn t(&self) -> f64 {
        self.n as f64 * self.params.dt
    }

    /// The policy the supervisors follow.
    pub fn policy(&self) -> Policy {
        self.params.cfg.policy
    }

    /// What [`Onboard::control`] returns ([`OnboardOptions::hold`]).
    pub fn hold(&self) -> Hold {
        self.hold
    }

    /// The supervisor's parameters (the configuration with `dt`'s step counts).
    pub fn params(&self) -> &SupervisorParams {
        &self.params
    }

    /// The last call's events, leader first, then the followers in index order.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Follower `i`'s mode after the last call (its supervisor's: the reference it tracked).
    pub fn follower_mode(&self, i: usize) -> ModeKind {
        self.followers[i].sup.mode()
    }

    /// The obstacle of follower `i`'s mode after the last call, if any.
    pub fn follower_obstacle(&self, i: usize) -> Option<usize> {
        self.followers[i].sup.obstacle()
    }

    /// The reference follower `i` tracked at the last call (position, velocity and
    /// acceleration: eq 28's target, a quintic or the cycle solution), or the default (zero)
    /// kinematics before the first call.
    pub fn target(&self, i: usize) -> Kinematics {
        self.followers[i].target
    }

    /// The leader's mode at the last call (before the first call, at `t = 0`).
    pub fn leader_mode(&self) -> ModeKind {
        self.last_leader_step().mode
    }

    /// The obstacle of the leader's mode at the last call, if any.
    pub fn leader_obstacle(&self) -> Option<usize> {
        usize::try_from(self.last_leader_step().obstacle).ok()
    }

    /// The virtual leader's reference kinematics at the last call (before the first call, at
    /// `t = 0`).
    pub fn leader(&self) -> Kinematics {
        self.last_leader_step().stages[0]
    }

    /// The leader's mode switches so far (through the last call; 0 before the first).
    pub fn leader_switches(&self) -> u32 {
        if self.n == 0 {
            0
        } else {
            self.last_leader_step().switches
        }
    }

    /// Whether the leader has been reported blocked (by the last call).
    pub fn leader_blocked(&self) -> bool {
        self.n > 0 && self.last_leader_step().blocked
    }

    /// Mode switches of follower `i` so far.
    pub fn follower_switches(&self, i: usize) -> u32 {
        self.followers[i].sup.switches()
    }

    /// Whether follower `i` has been reported blocked.
    pub fn follower_blocked(&self, i: usize) -> bool {
        self.followers[i].sup.blocked()
    }

    fn last_leader_step(&self) -> &crate::sim::LeaderStep {
        self.leader.ring.at(self.n.saturating_sub(1))
    }
}
