//! # tvset-core
//!
//! Multi-vehicle formation control with obstacle avoidance via stabilization of time-varying
//! sets, after Ghorbanian, Nersesov & Ashrafiuon, *Obstacle Avoidance in Multi-Vehicle
//! Coordinated Motion via Stabilization of Time-Varying Sets*. Equation numbers in the
//! documentation are the paper's; where the paper is wrong (eq 18's sign, the eigenvalue claim
//! after eq 31, the safety region after eq 34) the documentation says so.
//!
//! * [`ellipse`]: the level function `l` of eq 14 and the segment–interior ("line-drawing") test.
//! * [`limit_cycle`]: the planar field of eqs 16/20 whose stable limit cycle is the ellipse.
//! * [`quintic`]: the quintic transition curves of eq 35.
//! * [`control`]: the universal formula of eq 11 and the double-integrator formation controller
//!   of eqs 27–33.
//! * [`path`]: the leader's nominal path.
//! * [`obstacle`]: the obstacles (an ellipse and its cycle's rotation each) and the shared
//!   field with its broad phase; [`enclosing`]: minimum-area ellipses around points, circles,
//!   polygons.
//! * [`supervisor`]: the avoidance supervisor that switches each vehicle's target set (the
//!   paper's literal rules and the guarded default, with its safety, no-chattering and
//!   liveness guarantees).
//! * [`scenario`]: scenario files (JSON, TOML) and the paper's scenario as a preset.
//! * [`sim`]: the simulator; [`batch`]: many scenarios on all cores.
//! * [`onboard`]: the same supervised controller for real vehicles, fed measured states.
//! * [`error`]: the one error type, [`Error`]; [`kinematics`]: a point's position, velocity
//!   and acceleration; [`lanes`]: the instruction set the vector paths use.
//!
//! Every public signature uses [`nalgebra`]'s fixed-size types; the crate re-exports the
//! version it is built with (`tvset_core::nalgebra`), so a dependent needs no second, matching
//! `nalgebra` dependency.
//!
//! A scenario from a file, run to its end (its own `simulation` options), its events and
//! minimum levels:
//!
//! ```
//! use tvset_core::scenario::Scenario;
//! use tvset_core::sim::simulate;
//!
//! let s = Scenario::paper(); // or Scenario::load("my.toml")?
//! let r = simulate(&s, &s.simulation.options())?;
//! assert_eq!(r.t.len(), 8001); // t = 0, 0.01, ..., 80
//! assert!(r.metrics.min_level.iter().all(|&l| l >= -1e-6)); // the guarded policy's guarantee
//! assert!(!r.events.is_empty());
//! # Ok::<(), tvset_core::Error>(())
//! ```
//!
//! The controller and the limit cycle on their own:
//!
//! ```
//! use nalgebra::{Vector2, Vector4};
//! use tvset_core::control::FormationController;
//! use tvset_core::ellipse::Ellipse;
//! use tvset_core::limit_cycle::LimitCycle;
//!
//! // The controller of eq 11 for a double integrator (eqs 30–33), gamma = c0 = 0.2.
//! let ctrl = FormationController::new(0.2, 0.2)?;
//! let state = Vector4::new(-20.0, -2.0, -1.0, -2.0);
//! let target = Vector4::new(-5.0, 7.0, 1.0, 0.6);
//! let target_rate = Vector4::new(1.0, 0.6, 0.0, 0.0);
//! let u = ctrl.control(&state, &target, &target_rate, &Vector2::zeros());
//! assert!(u.iter().all(|c| c.is_finite()));
//!
//! // The limit cycle around the paper's first obstacle (eqs 14, 16, 20).
//! let cycle = LimitCycle::new(Ellipse::new(Vector2::new(-15.0, 0.0), 2.0, 4.0, -0.8)?, -0.75)?;
//! let p = Vector2::new(-10.0, 3.0);
//! let (f, j) = cycle.field_and_jacobian(&p);
//! assert!(f.norm() > 0.0 && j.determinant().is_finite());
//! # Ok::<(), tvset_core::Error>(())
//! ```
#![warn(missing_docs)]

pub mod batch;
pub mod control;
pub mod ellipse;
pub mod enclosing;
pub mod error;
pub mod kinematics;
pub mod lanes;
#[cfg(test)]
mod lcg;
mod level_batch;
pub mod limit_cycle;
pub mod obstacle;
pub mod onboard;
pub mod path;
mod plan_ahead;
pub mod quintic;
pub mod scenario;
pub mod sim;
pub mod supervisor;
#[cfg(target_arch = "x86_64")]
mod zmm;

pub use error::{Error, Result, VehicleId};
/// The `nalgebra` every public signature uses (its fixed-size vectors and matrices).
pub use nalgebra;
