//! The broad phase's searches against the full scans they replace, for fields large enough to
//! use the grid: `ObstacleField::lowest_level` (the lowest level of eq 14 over every obstacle
//! and the first obstacle, by index, containing the point, bit for bit; capped,
//! `lowest_level_below`, the same below the cap) and
//! `ObstacleField::any_other_near` (the disc test of `for_each_near` at any distance).

use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use tvset::ellipse::Ellipse;
use tvset::obstacle::{Obstacle, ObstacleField};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/lowest_level.txt"))),
        ..ProptestConfig::default()
    }
}

/// The full scan in index order: `(min level, first (j, l) with l <= 0)`.
fn scan(field: &ObstacleField, p: &Vector2<f64>) -> (f64, Option<(usize, f64)>) {
    let mut min = f64::INFINITY;
    let mut inside = None;
    for (j, o) in field.obstacles().iter().enumerate() {
        let l = o.ellipse().level(p);
        min = min.min(l);
        if l <= 0.0 && inside.is_none() {
            inside = Some((j, l));
        }
    }
    (min, inside)
}

/// A field of `cols × rows` obstacles on a jittered lattice of spacing `s` (semi-axes below
/// `s/2.2`, so no two overlap), in a shuffled index order, some of them missing.
fn field() -> impl Strategy<Value = ObstacleField> {
    (3usize..14, 3usize..14, 1.0..30.0f64, 0.1..6.0f64, any::<u64>()).prop_map(|(cols, rows, s, k, seed)| {
        let mut state = seed | 1;
        let mut rand = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut obstacles = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                if rand() < 0.2 {
                    continue;
                }
                let (a, b) = (s * (0.02 + 0.43 * rand()), s * (0.02 + 0.43 * rand()));
                let centre = Vector2::new(c as f64 * s + 0.05 * s * rand(), r as f64 * s * 1.3 + 0.05 * s * rand());
                let e = Ellipse::new(centre, a, b, 6.0 * rand() - 3.0).unwrap();
                obstacles.push(Obstacle::new(e, 0.5).unwrap());
            }
        }
        // Reverse every other pair, so that index order and position order differ.
        for pair in obstacles.chunks_mut(2) {
            pair.reverse();
        }
        ObstacleField::new(obstacles, k).unwrap()
    })
}

proptest! {
    #![proptest_config(config(300))]

    /// Points anywhere from inside an obstacle to far outside the field.
    #[test]
    fn lowest_level_is_the_full_scan(
        field in field(),
        picks in prop::collection::vec((any::<prop::sample::Index>(), 0.0..1.6f64, -4.0..4.0f64), 1..20),
        (scale, x, y) in (prop::sample::select(vec![1.0, 10.0, 1e3, 1e7]), -1.0..1.0f64, -1.0..1.0f64),
    ) {
        // Points near obstacles (unit-frame radius `rho`: inside below 1), and one anywhere.
        let mut points: Vec<Vector2<f64>> = picks
            .iter()
            .map(|(i, rho, th)| {
                let e = field.obstacles()[i.index(field.len())].ellipse();
                e.from_unit(&Vector2::new(rho * th.cos(), rho * th.sin()))
            })
            .collect();
        let far = field.obstacles()[0].ellipse().center() + scale * Vector2::new(40.0 * x, 40.0 * y);
        points.push(far);
        for p in &points {
            let got = field.lowest_level(p);
            let (min, inside) = scan(&field, p);
            prop_assert_eq!(got.level.to_bits(), min.to_bits(), "p = {:?}", p);
            prop_assert_eq!(got.first_inside.map(|(j, l)| (j, l.to_bits())), inside.map(|(j, l)| (j, l.to_bits())));
            // Capped: the same below the cap (caps from inside the nearest ellipse to far out).
            for cap in [-0.5, 0.0, 0.3, 1.0, 4.0, 100.0, f64::INFINITY] {
                let capped = field.lowest_level_below(p, cap);
                prop_assert_eq!(capped.level.min(cap).to_bits(), min.min(cap).to_bits(), "p = {:?}, cap {}", p, cap);
                prop_assert_eq!(capped.first_inside.map(|(j, l)| (j, l.to_bits())), inside.map(|(j, l)| (j, l.to_bits())));
            }
        }
    }
}

proptest! {
    #![proptest_config(config(300))]

    /// Distances from within one cell's padding to the whole field, points inside and far out.
    #[test]
    fn any_other_near_is_the_full_scan(
        field in field(),
        queries in prop::collection::vec(
            (any::<prop::sample::Index>(), any::<prop::sample::Index>(), -2.0..2.0f64, -2.0..2.0f64, 0.0..1.0f64),
            1..20,
        ),
    ) {
        for (i, j, x, y, e) in queries {
            let (i, j) = (i.index(field.len()), j.index(field.len()));
            let reach = field.reach(i);
            let p = field.obstacles()[i].ellipse().center() + 3.0 * reach * Vector2::new(x, y);
            // From a tenth of the padding to about the field's size (an exponential spread).
            let extra = 0.1 * field.pad() * (1e4f64).powf(e);
            let mut want = false;
            field.for_each_near(&p, extra, |k, _| want |= k != j);
            prop_assert_eq!(field.any_other_near(&p, extra, j), want, "p = {:?}, extra = {}, j = {}", p, extra, j);
        }
    }
}

#[test]
fn empty_and_small_fields() {
    let p = Vector2::new(1.0, 2.0);
    let empty = ObstacleField::empty().lowest_level(&p);
    assert_eq!(empty.level, f64::INFINITY);
    assert_eq!(empty.first_inside, None);
    assert!(!ObstacleField::empty().any_other_near(&p, 1e9, 0));
    // Two obstacles, the point inside the second only: its index and level.
    let e0 = Ellipse::new(Vector2::new(10.0, 0.0), 1.0, 1.0, 0.0).unwrap();
    let e1 = Ellipse::new(Vector2::new(1.0, 2.5), 1.0, 2.0, 0.0).unwrap();
    let field =
        ObstacleField::new(vec![Obstacle::new(e0, 1.0).unwrap(), Obstacle::new(e1, 1.0).unwrap()], 1.0).unwrap();
    let got = field.lowest_level(&p);
    assert_eq!(got.first_inside, Some((1, e1.level(&p))));
    assert_eq!(got.level, e1.level(&p));
}

/// The obstacles whose reach disc, widened by `extra`, holds `p`: the disc test of
/// `for_each_near` over every obstacle, in index order.
fn near_scan(field: &ObstacleField, p: &Vector2<f64>, extra: f64) -> Vec<usize> {
    (0..field.len())
        .filter(|&j| {
            let r = field.reach(j) + extra;
            (p - field.obstacles()[j].ellipse().center()).norm_squared() <= r * r
        })
        .collect()
}

proptest! {
    #![proptest_config(config(300))]

    /// The grid's one-cell queries (`extra` up to the padding; a step no longer than that)
    /// visit exactly the obstacles of the full disc test: the grid never misses one, however
    /// fine its cells.
    #[test]
    fn one_cell_queries_are_the_full_scan(
        field in field(),
        queries in prop::collection::vec(
            (any::<prop::sample::Index>(), -2.0..2.0f64, -2.0..2.0f64, 0.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            1..20,
        ),
    ) {
        for (i, x, y, e, dx, dy) in queries {
            let i = i.index(field.len());
            let p = field.obstacles()[i].ellipse().center() + 2.0 * field.reach(i) * Vector2::new(x, y);
            let extra = field.pad() * e;
            let mut got = Vec::new();
            field.for_each_near(&p, extra, |j, _| got.push(j));
            got.sort_unstable();
            prop_assert_eq!(&got, &near_scan(&field, &p, extra), "p = {:?}, extra = {}", p, extra);
            // A step of length up to a third of the padding from `p`.
            let b = p + (field.pad() / 3.0) * Vector2::new(dx, dy) * std::f64::consts::FRAC_1_SQRT_2;
            let len = (b - p).norm();
            let mut got = Vec::new();
            let near_b = field.for_each_near_step(&p, &b, len, |j, _| got.push(j));
            got.sort_unstable();
            prop_assert_eq!(&got, &near_scan(&field, &p, len), "p = {:?}, b = {:?}", p, b);
            prop_assert_eq!(near_b, !near_scan(&field, &b, len).is_empty(), "p = {:?}, b = {:?}", p, b);
        }
    }
}
