//! `supervisor::settles_alone`: when it says a plan's cycle solution (eq 16) settles alone, the
//! check it lets the planner skip would have visited no obstacle but its own.
//!
//! The property is checked against the check itself: the RK4 solution (the simulator's steps,
//! `rk4_cycle_step`) is run for 40 s, far past the planner's settling window, and every step is
//! queried exactly as `plan_min_level` queries it (`for_each_near` at the step's start, with
//! the step's length).

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::ellipse::Ellipse;
use tvset::obstacle::{Obstacle, ObstacleField};
use tvset::supervisor::{rk4_cycle_step, settles_alone};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/settle.txt"))),
        ..ProptestConfig::default()
    }
}

/// The obstacles other than `j` that the check of the solution from `z` visits over `secs`.
fn others_visited(field: &ObstacleField, j: usize, reversed: bool, z: Vector2<f64>, dt: f64, secs: f64) -> usize {
    let cycle = field.get(j).cycle_of(reversed);
    let mut prev = z;
    let mut others = 0;
    for _ in 0..(secs / dt).ceil() as usize {
        let cur = rk4_cycle_step(cycle, &prev, dt);
        field.for_each_near(&prev, (cur - prev).norm(), |k, _| others += usize::from(k != j));
        prev = cur;
    }
    others
}

/// The point at unit-frame radius `rho` and angle `theta` of `e` (level `rho² − 1`).
fn point_at(e: &Ellipse, rho: f64, theta: f64) -> Vector2<f64> {
    e.from_unit(&Vector2::new(rho * theta.cos(), rho * theta.sin()))
}

proptest! {
    #![proptest_config(config(400))]

    /// Two obstacles at any distance (the second may or may not be in the way) and a start at
    /// any level from inside the first's ellipse (−0.96) to far outside (24): a `true` is never
    /// wrong.
    #[test]
    fn settles_alone_is_never_wrong(
        (x, y, a, b, phi) in (-5.0..5.0f64, -5.0..5.0f64, 0.3..4.0f64, 0.3..4.0f64, -4.0..4.0f64),
        (a2, b2, phi2) in (0.3..4.0f64, 0.3..4.0f64, -4.0..4.0f64),
        (dist, dir) in (0.0..40.0f64, -4.0..4.0f64),
        omega in 0.05..3.0f64,
        reversed in any::<bool>(),
        safety_level in 0.5..8.0f64,
        (rho, theta) in (0.2..5.0f64, -4.0..4.0f64),
        dt in 0.005..0.05f64,
    ) {
        let e1 = Ellipse::new(Vector2::new(x, y), a, b, phi).unwrap();
        let c2 = Vector2::new(x, y) + dist * Vector2::new(dir.cos(), dir.sin());
        let e2 = Ellipse::new(c2, a2, b2, phi2).unwrap();
        let obstacles = vec![Obstacle::new(e1, omega).unwrap(), Obstacle::new(e2, -omega).unwrap()];
        let Ok(field) = ObstacleField::new(obstacles, safety_level) else {
            return Err(TestCaseError::reject("overlapping ellipses"));
        };
        let z = point_at(&e1, rho, theta);
        if settles_alone(&field, 0, field.get(0).cycle_of(reversed), &z, dt) {
            prop_assert_eq!(others_visited(&field, 0, reversed, z, dt, 40.0), 0);
        }
    }
}

/// Both answers occur: alone far from the other obstacle; not alone when the other one lies
/// next to the path round the first (its solution visits it, and the answer must then be
/// `false`, which the property above requires).
#[test]
fn settles_alone_tells_near_from_far() {
    let e1 = Ellipse::new(Vector2::new(0.0, 0.0), 1.0, 0.6, 0.3).unwrap();
    let dt = 0.01;
    for (dist, want) in [(30.0, true), (3.2, false)] {
        let e2 = Ellipse::new(Vector2::new(dist, 0.0), 0.6, 0.9, 0.0).unwrap();
        let field =
            ObstacleField::new(vec![Obstacle::new(e1, 0.5).unwrap(), Obstacle::new(e2, 0.5).unwrap()], 3.0).unwrap();
        let z = point_at(&e1, 1.8, 0.0);
        assert_eq!(settles_alone(&field, 0, field.get(0).cycle(), &z, dt), want, "dist {dist}");
        if !want {
            assert!(others_visited(&field, 0, false, z, dt, 40.0) > 0, "dist {dist}: the check visits the other");
        }
    }
}
