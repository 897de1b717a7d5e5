//! The bad-input table of `docs/bad_inputs.md`, Rust side: one test per row. Each test feeds one
//! class of bad input to the public API and asserts the error variant, the field path and the
//! offending value in the message (and that nothing panics).

mod common;

use serde_json::json;
use tvset::error::{Error, VehicleId};
use tvset::scenario::{PathSpec, Scenario};
use tvset::sim::{simulate, SimOptions};

/// A small valid scenario: a line leader, one follower, one obstacle far from everyone.
const BASE: &str = common::SMALL_SCENARIO;

/// `BASE` with the first occurrence of `from` replaced by `to` (which must occur).
fn base_with(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "BASE has no {from:?}");
    BASE.replacen(from, to, 1)
}

/// The message of a scenario error; panics unless `err` is [`Error::Scenario`] at exactly `path`.
fn scenario_error_at(err: &Error, path: &str) -> String {
    match err {
        Error::Scenario { path: p, .. } => assert_eq!(p, path, "wrong path in {err}"),
        other => panic!("expected Error::Scenario at `{path}`, got {other:?}"),
    }
    err.to_string()
}

/// `BASE` with the value at the JSON pointer `pointer` set to `value` (objects on the way are
/// created).
fn base_set(pointer: &str, value: serde_json::Value) -> String {
    let mut doc: serde_json::Value = serde_json::from_str(BASE).unwrap();
    let mut at = &mut doc;
    for key in pointer.trim_start_matches('/').split('/') {
        at = match at {
            serde_json::Value::Array(a) => &mut a[key.parse::<usize>().unwrap()],
            other => other.as_object_mut().unwrap().entry(key).or_insert_with(|| json!({})),
        };
    }
    *at = value;
    doc.to_string()
}

/// Asserts that `msg` contains every needle.
fn assert_mentions(msg: &str, needles: &[&str]) {
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} does not mention {n:?}");
    }
}

#[test]
fn base_scenario_is_valid() {
    // The rows below change one thing each; the base itself must pass in JSON and TOML.
    let s = Scenario::from_json(BASE).unwrap();
    Scenario::from_toml(&s.to_toml().unwrap()).unwrap();
    simulate(&s, &SimOptions { t_end: 0.5, ..s.simulation.options() }).unwrap();
}

#[test]
fn malformed_json_names_line_and_column() {
    let err = Scenario::from_json(&base_with("\"followers\":", "\"followers\" ")).unwrap_err();
    let msg = scenario_error_at(&err, "<root>");
    assert_mentions(&msg, &["expected `:`", "line 3 column"]);
}

#[test]
fn truncated_json_says_eof() {
    // The path is where the text stops (here inside the follower's initial state).
    let cut = BASE.find("[0, 1, 0, 0]").unwrap() + 3;
    let err = Scenario::from_json(&BASE[..cut]).unwrap_err();
    let msg = scenario_error_at(&err, "followers[0].initial_state");
    assert_mentions(&msg, &["EOF while parsing", "line 3 column"]);
    let err = Scenario::from_json("").unwrap_err();
    assert_mentions(&scenario_error_at(&err, "<root>"), &["EOF"]);
}

#[test]
fn trailing_garbage_after_json_is_rejected() {
    let err = Scenario::from_json(&format!("{BASE} {{}}")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "<root>"), &["trailing characters", "line 6"]);
}

#[test]
fn malformed_toml_names_line_and_column() {
    let err = Scenario::from_toml("[leader\npath = 3\n").unwrap_err();
    let msg = scenario_error_at(&err, "<root>");
    assert_mentions(&msg, &["line 1"]);
    let err = Scenario::from_toml("[simulation]\ndt = = 3\n").unwrap_err();
    assert_mentions(&scenario_error_at(&err, "<root>"), &["line 2"]);
}

#[test]
fn truncated_toml_names_the_missing_field() {
    let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap();
    // Cut right after the leader's table: followers are missing.
    let cut = toml.find("[[followers]]").expect("followers table in TOML");
    let err = Scenario::from_toml(&toml[..cut]).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "<root>"), &["missing field `followers`"]);
    // Cut in the middle of a value.
    let mid = toml.find("velocity = [").unwrap() + "velocity = [1".len();
    let err = Scenario::from_toml(&toml[..mid]).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "<root>"), &["line"]);
}

#[test]
fn unknown_field_is_named_with_its_path() {
    let err = Scenario::from_json(&base_with("\"dt\": 0.01", "\"dt\": 0.01, \"d_t\": 1")).unwrap_err();
    let msg = scenario_error_at(&err, "simulation.d_t");
    assert_mentions(&msg, &["unknown field `d_t`", "expected one of", "`dt`"]);
    let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap().replace("omega =", "omegaa =");
    let err = Scenario::from_toml(&toml).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "obstacles[0].omegaa"), &["unknown field `omegaa`"]);
}

#[test]
fn wrong_type_is_named_with_its_path_and_value() {
    let err = Scenario::from_json(&base_with("\"t_end\": 2.0", "\"t_end\": \"two\"")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "simulation.t_end"), &["invalid type: string \"two\"", "f64"]);
    let err = Scenario::from_json(&base_with("\"offset\": [-2, 0]", "\"offset\": [-2, 0, 5]")).unwrap_err();
    // serde's fixed-size arrays report an extra element as trailing characters, at the field.
    assert_mentions(&scenario_error_at(&err, "followers[0].offset"), &["trailing characters", "line 3 column"]);
    let err = Scenario::from_json(&base_with("\"kind\": \"line\"", "\"kind\": \"spiral\"")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.kind"), &["unknown variant `spiral`"]);
}

#[test]
fn missing_field_is_named_with_its_path() {
    let err = Scenario::from_json(&base_with("\"a\": 2, ", "")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "obstacles[0]"), &["missing field `a`"]);
    let err = Scenario::from_json(&base_with(", \"velocity\": [1, 0]", "")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path"), &["missing field `velocity`"]);
}

#[test]
fn out_of_range_numbers_name_field_and_value() {
    let cases = [
        ("/controller/gamma", json!(-0.5), "controller.gamma", "-0.5"),
        ("/controller/gamma", json!(1.5), "controller.gamma", "1.5"),
        ("/controller/c0", json!(0), "controller.c0", "0"),
        ("/obstacles/0/a", json!(0), "obstacles[0].a", "0"),
        ("/obstacles/0/b", json!(-2), "obstacles[0].b", "-2"),
        ("/obstacles/0/omega", json!(0), "obstacles[0].omega", "0"),
        ("/avoidance/safety_level", json!(-1), "avoidance.safety_level", "-1"),
        ("/avoidance/lookahead", json!(1), "avoidance.lookahead", "1"),
    ];
    for (pointer, value, path, shown) in cases {
        let err = match Scenario::from_json(&base_set(pointer, value)) {
            Err(e) => e,
            Ok(_) => panic!("{path} = {shown} accepted"),
        };
        let msg = scenario_error_at(&err, path);
        assert_mentions(&msg, &[&format!("invalid value {shown}"), "expected"]);
    }
}

#[test]
fn json_cannot_hold_nan_and_overflowing_literals_are_rejected() {
    // JSON has no NaN: the string "NaN" is a type error. Inside the tagged `leader.path` the
    // path stops at the tagged object (serde buffers its content), the line and column point
    // at the value.
    let err = Scenario::from_json(&base_with("\"velocity\": [1, 0]", "\"velocity\": [\"NaN\", 0]")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path"), &["invalid type: string \"NaN\", expected f64", "line 2"]);
    let err = Scenario::from_json(&base_with("\"t_end\": 2.0", "\"t_end\": \"NaN\"")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "simulation.t_end"), &["invalid type: string \"NaN\""]);
    // A literal beyond f64's range is a parse error, not infinity.
    let err = Scenario::from_json(&base_with("\"velocity\": [1, 0]", "\"velocity\": [1e999, 0]")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.velocity[0]"), &["number out of range", "line 2"]);
    let err = Scenario::from_json(&base_with("\"t_end\": 2.0", "\"t_end\": -1e999")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "simulation.t_end"), &["number out of range"]);
    // Bare NaN / Infinity tokens are syntax errors.
    let err = Scenario::from_json(&base_with("\"velocity\": [1, 0]", "\"velocity\": [NaN, 0]")).unwrap_err();
    assert!(matches!(err, Error::Scenario { .. }), "{err:?}");
}

#[test]
fn toml_nan_and_inf_are_rejected_naming_the_field() {
    let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap();
    let nan = toml.replacen("velocity = [1.0, 0.0]", "velocity = [nan, 0.0]", 1);
    assert_ne!(nan, toml, "TOML layout changed: {toml}");
    let err = Scenario::from_toml(&nan).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.velocity[0]"), &["non-finite value NaN"]);
    let inf = toml.replacen("initial_state = [0.0, 1.0, 0.0, 0.0]", "initial_state = [0.0, -inf, 0.0, 0.0]", 1);
    assert_ne!(inf, toml, "TOML layout changed: {toml}");
    let err = Scenario::from_toml(&inf).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "followers[0].initial_state[1]"), &["non-finite value -inf"]);
    let inf = toml.replacen("dt = 0.01", "dt = +inf", 1);
    assert_ne!(inf, toml, "TOML layout changed: {toml}");
    let err = Scenario::from_toml(&inf).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "simulation.dt"), &["non-finite value inf"]);
}

#[test]
fn degenerate_ellipses_name_field_and_value() {
    use nalgebra::Vector2;
    use tvset::ellipse::Ellipse;
    let e = Ellipse::new(Vector2::zeros(), 0.0, 1.0, 0.0).unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter { name, value, .. } if name == "a" && value == "0"), "{e:?}");
    let e = Ellipse::new(Vector2::zeros(), 1.0, -3.0, 0.0).unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter { name, value, .. } if name == "b" && value == "-3"), "{e:?}");
    let e = Ellipse::new(Vector2::zeros(), 1.0, 1.0, f64::NAN).unwrap_err();
    assert!(matches!(&e, Error::NonFinite { name, value } if name == "phi" && value.is_nan()), "{e:?}");
    let e = Ellipse::new(Vector2::zeros(), 1e-200, 1.0, 0.0).unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter { name, value, .. } if name == "a" && value == "1e-200"), "{e:?}");
    // The same through a scenario (TOML can hold inf).
    let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap().replacen("phi = 0.3", "phi = inf", 1);
    let err = Scenario::from_toml(&toml).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "obstacles[0].phi"), &["non-finite value inf"]);
}

#[test]
fn degenerate_waypoint_paths_name_field_and_value() {
    let with_path = |path: &str| base_with("{\"kind\": \"line\", \"start\": [0, 0], \"velocity\": [1, 0]}", path);
    let err =
        Scenario::from_json(&with_path(r#"{"kind": "waypoints", "times": [0], "points": [[0, 0]]}"#)).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.points"), &["invalid value 1 points", "at least 2"]);
    let err = Scenario::from_json(&with_path(
        r#"{"kind": "waypoints", "times": [0, 2, 1], "points": [[0, 0], [1, 1], [2, 0]]}"#,
    ))
    .unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.times[2]"), &["invalid value 1", "times[1] = 2"]);
    let err = Scenario::from_json(&with_path(
        r#"{"kind": "waypoints", "times": [0, 1, 1], "points": [[0, 0], [1, 1], [2, 0]]}"#,
    ))
    .unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.times[2]"), &["invalid value 1", "strictly increasing"]);
    let err = Scenario::from_json(&with_path(
        r#"{"kind": "waypoints", "times": [0, 1], "points": [[0, 0], [1, 1], [2, 0]]}"#,
    ))
    .unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.times"), &["2 entries", "as many times as points (3)"]);
    // Non-finite waypoints (through TOML, which can hold them).
    let mut s = Scenario::from_json(BASE).unwrap();
    s.leader.path = PathSpec::Waypoints { times: vec![0.0, 1.0], points: vec![[0.0, 0.0], [1.0, 1.0]] };
    let toml = s.to_toml().unwrap().replacen("[1.0, 1.0]", "[1.0, nan]", 1);
    let err = Scenario::from_toml(&toml).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "leader.path.points[1][1]"), &["non-finite value NaN"]);
}

#[test]
fn overlapping_obstacles_name_both() {
    let text = base_with(
        r#"[{"center": [40, 10], "a": 2, "b": 1, "phi": 0.3, "omega": 0.5}]"#,
        r#"[{"center": [40, 10], "a": 2, "b": 1, "omega": 0.5}, {"center": [60, 0], "a": 1, "b": 1, "omega": 1},
            {"center": [41.5, 10.5], "a": 1, "b": 1, "omega": 0.5}]"#,
    );
    let err = Scenario::from_json(&text).unwrap_err();
    assert_eq!(err, Error::OverlappingObstacles { first: 0, second: 2 });
    assert_mentions(&err.to_string(), &["obstacles 0 and 2 overlap"]);
}

#[test]
fn start_inside_an_obstacle_names_the_vehicle() {
    // The follower starts at (0, 1), 0.2 from the centre of a disk of radius 0.5; the leader at
    // (0, 0) is outside.
    let err =
        Scenario::from_json(&base_set("/obstacles/0", json!({"center": [0, 1.2], "a": 0.5, "b": 0.5, "omega": 1})))
            .unwrap_err();
    match &err {
        Error::StartsInsideObstacle { vehicle, obstacle, level } => {
            assert_eq!((*vehicle, *obstacle), (VehicleId::Follower(0), 0));
            assert!(*level < 0.0, "{level}");
        }
        other => panic!("expected StartsInsideObstacle, got {other:?}"),
    }
    assert_mentions(&err.to_string(), &["follower 0 starts inside", "obstacle 0", "level l = -"]);
    // The leader is checked too (it starts at the path's t = 0 position).
    let err = Scenario::from_json(&base_with("\"center\": [40, 10]", "\"center\": [0, 0.5]")).unwrap_err();
    assert!(matches!(err, Error::StartsInsideObstacle { vehicle: VehicleId::Leader, obstacle: 0, .. }), "{err:?}");
}

#[test]
fn empty_formation_is_an_error_naming_followers() {
    // A formation needs at least one follower: the leader is virtual, so with none there is
    // nothing to simulate.
    let err =
        Scenario::from_json(&base_with(r#"[{"offset": [-2, 0], "initial_state": [0, 1, 0, 0]}]"#, "[]")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "followers"), &["at least one follower", "0 followers"]);
}

#[test]
fn huge_initial_state_is_refused_by_name_and_diverges_at_the_start_of_a_model() {
    // A scenario whose state starts beyond the simulator's range (`DIVERGENCE_LIMIT` = 1e100) is
    // a bad scenario, refused at construction by field and value; a `Model` built with one
    // directly (no scenario) diverges at t = 0 naming the component, also for a run of zero
    // steps (which used to return a recording of it; its control, once NaN from an overflow,
    // is now finite: eq 11 is evaluated rescaled at such magnitudes).
    for (t_end, state, k, quantity, value) in [
        (2.0, "[1e300, 1, 0, 0]", 0, "state[0] (x)", 1e300),
        (0.0, "[1e300, 1, 0, 0]", 0, "state[0] (x)", 1e300),
        (2.0, "[0, 1, 0, -1.5e100]", 3, "state[3] (vy)", -1.5e100),
    ] {
        let err =
            Scenario::from_json(&base_with("\"initial_state\": [0, 1, 0, 0]", &format!("\"initial_state\": {state}")))
                .unwrap_err();
        let msg = scenario_error_at(&err, &format!("followers[0].initial_state[{k}]"));
        assert_mentions(&msg, &[&format!("invalid value {value:e}"), "within ±1e100"]);
        let mut s = Scenario::from_json(BASE).unwrap();
        s.simulation.t_end = t_end;
        let mut model = s.model().unwrap();
        model.initial_states[0][k] = value;
        let err = tvset::sim::Simulation::new(&model, &s.simulation.options()).and_then(|sim| sim.run()).unwrap_err();
        assert!(
            matches!(&err, Error::Diverged { t, vehicle: VehicleId::Follower(0), quantity: q, value: v }
                if *t == 0.0 && q == quantity && *v == value),
            "{err:?}"
        );
        assert_mentions(&err.to_string(), &[&format!("diverged at t = 0: follower 0 has {quantity} = {value:e}")]);
    }
    // 9e99 is within the limit, and a gain of 1e4 takes the velocity past it in the first step.
    let mut doc: serde_json::Value =
        serde_json::from_str(&base_with("\"initial_state\": [0, 1, 0, 0]", "\"initial_state\": [0, 1, 9e99, 0]"))
            .unwrap();
    doc["controller"] = json!({"gamma": 1, "c0": 1e4});
    let s = Scenario::from_json(&doc.to_string()).unwrap();
    let err = simulate(&s, &s.simulation.options()).unwrap_err();
    assert!(
        matches!(&err, Error::Diverged { t, vehicle: VehicleId::Follower(0), quantity, value }
            if *t == 0.01 && quantity.starts_with("state[") && value.abs() > tvset::sim::DIVERGENCE_LIMIT),
        "{err:?}"
    );
}

#[test]
fn huge_offset_is_refused_by_name_and_diverges_at_the_start_of_a_model() {
    // A formation target beyond the simulator's range: a bad scenario, refused by field and
    // value (the offset alone, or with the leader's start); in a `Model` built directly, an
    // error at t = 0, also for a run of zero steps (whose formation error would otherwise be
    // +inf: |η − p| overflows).
    let err = Scenario::from_json(&base_with("\"offset\": [-2, 0]", "\"offset\": [1e200, 0]")).unwrap_err();
    let msg = scenario_error_at(&err, "followers[0].offset[0]");
    assert_mentions(&msg, &["invalid value 1e200", "within ±1e100"]);
    let near = base_with("\"start\": [0, 0]", "\"start\": [0, 6e99]").replacen(
        "\"offset\": [-2, 0]",
        "\"offset\": [0, 5e99]",
        1,
    );
    let msg = scenario_error_at(&Scenario::from_json(&near).unwrap_err(), "followers[0].offset[1]");
    assert_mentions(&msg, &["invalid value 5e99", "the leader starts at 6e99"]);
    for t_end in [2.0, 0.0] {
        let mut s = Scenario::from_json(BASE).unwrap();
        s.simulation.t_end = t_end;
        let mut model = s.model().unwrap();
        model.offsets[0].x = 1e200;
        let err = tvset::sim::Simulation::new(&model, &s.simulation.options()).and_then(|sim| sim.run()).unwrap_err();
        assert!(
            matches!(&err, Error::Diverged { t, vehicle: VehicleId::Follower(0), quantity, value }
                if *t == 0.0 && quantity == "reference" && *value == 1e200),
            "{err:?}"
        );
        assert_mentions(&err.to_string(), &["diverged at t = 0: follower 0 has reference = 1e200"]);
    }
}

#[test]
fn huge_gain_diverges_with_time_vehicle_quantity_and_value() {
    let s = Scenario::from_json(&base_set("/controller", json!({"gamma": 1, "c0": 1e300}))).unwrap();
    let err = simulate(&s, &s.simulation.options()).unwrap_err();
    match &err {
        Error::Diverged { t, vehicle, quantity, value } => {
            assert_eq!(*vehicle, VehicleId::Follower(0));
            assert!((0.0..=2.0).contains(t), "t = {t}");
            assert!(!quantity.is_empty());
            assert!(!value.is_finite() || value.abs() > tvset::sim::DIVERGENCE_LIMIT, "{value}");
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
    assert_mentions(&err.to_string(), &["diverged at t = ", "follower 0 has"]);
}

#[test]
fn huge_leader_speed_is_refused_by_name_and_caught_at_the_start_of_a_model() {
    let err = Scenario::from_json(&base_with("\"velocity\": [1, 0]", "\"velocity\": [1e300, 0]")).unwrap_err();
    let msg = scenario_error_at(&err, "leader.path");
    assert_mentions(&msg, &["velocity[0] at t = 0 is 1e300", "within ±1e100"]);
    // A `Model` built directly with such a path: the simulator checks the leader at t = 0.
    let s = Scenario::from_json(BASE).unwrap();
    let mut model = s.model().unwrap();
    let line = tvset::path::Line::new(nalgebra::Vector2::zeros(), nalgebra::Vector2::new(1e300, 0.0)).unwrap();
    model.path = tvset::path::LeaderPath::Line(line);
    let err = tvset::sim::Simulation::new(&model, &s.simulation.options()).unwrap_err();
    assert!(
        matches!(&err, Error::Diverged { t, vehicle: VehicleId::Leader, quantity, value }
            if *t == 0.0 && quantity == "reference" && *value == 1e300),
        "{err:?}"
    );
    assert_mentions(&err.to_string(), &["diverged at t = 0: leader has reference = 1e300"]);
}

#[test]
fn zero_or_negative_dt_names_the_field() {
    for (dt, shown) in [("0", "0"), ("-0.01", "-0.01")] {
        let err = Scenario::from_json(&base_with("\"dt\": 0.01", &format!("\"dt\": {dt}"))).unwrap_err();
        assert_mentions(&scenario_error_at(&err, "simulation.dt"), &[&format!("invalid value {shown}"), "> 0"]);
    }
    // Options passed directly are checked the same way.
    let s = Scenario::from_json(BASE).unwrap();
    let err = simulate(&s, &SimOptions { dt: 0.0, ..Default::default() }).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { name, value, .. } if name == "dt" && value == "0"), "{err:?}");
}

#[test]
fn negative_t_end_names_the_field() {
    let err = Scenario::from_json(&base_with("\"t_end\": 2.0", "\"t_end\": -3")).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "simulation.t_end"), &["invalid value -3", ">= 0"]);
    let s = Scenario::from_json(BASE).unwrap();
    let err = simulate(&s, &SimOptions { t_end: -1.0, ..Default::default() }).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { name, value, .. } if name == "t_end" && value == "-1"), "{err:?}");
}

#[test]
fn too_many_steps_are_rejected_before_allocating() {
    let err = Scenario::from_json(&base_with("\"t_end\": 2.0", "\"t_end\": 1e9")).unwrap();
    let err = simulate(&err, &err.simulation.options()).unwrap_err();
    assert_mentions(&err.to_string(), &["t_end / dt", "100000000000", "record_every"]);
    // A look-ahead of 1e12 steps would need a planning buffer of that many steps.
    let err = Scenario::from_json(&base_set("/avoidance/lookahead", json!(1e10))).unwrap_err();
    assert_mentions(&scenario_error_at(&err, "avoidance.lookahead"), &["10000000000", "at most 1000000 steps"]);
}

#[test]
fn a_diverging_simulation_names_time_vehicle_quantity_and_value() {
    // A leader at the divergence limit's speed passes it after 1 s: its planned reference (at
    // the latest planned by the step that ends then) is an error naming that time.
    let s = Scenario::from_json(&base_with("\"velocity\": [1, 0]", "\"velocity\": [1e100, 0]")).unwrap();
    let err = simulate(&s, &s.simulation.options()).unwrap_err();
    match &err {
        Error::Diverged { t, vehicle, quantity, value } => {
            assert_eq!(*vehicle, VehicleId::Leader);
            assert!((1.0..=1.02).contains(t), "t = {t}");
            assert_eq!(quantity, "reference");
            assert!(*value > tvset::sim::DIVERGENCE_LIMIT, "{value}");
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
    assert_mentions(&err.to_string(), &["diverged at t = 1.01: leader has reference = 1.01e100"]);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]
    /// A [`tvset::sim::Model`] built by hand (past the scenario's validation) with non-finite
    /// numbers in followers' offsets or initial states is refused by `Simulation::new` with
    /// [`Error::NonFinite`] naming exactly the first of them in the order followers are listed,
    /// each follower's offset before its initial state (`followers[i].offset[k]`,
    /// `followers[i].initial_state[k]`), and carrying its value.
    #[test]
    fn a_hand_built_model_names_its_first_non_finite_follower_number(
        q in 1usize..60,
        first in 0usize..360,
        // Mostly within the same or the next follower, where the order within one matters.
        later in proptest::option::of(proptest::prop_oneof![1usize..8, 1usize..360]),
        which in 0usize..3,
        which_later in 0usize..3,
    ) {
        let mut model = Scenario::grid(q, 0).model().unwrap();
        // Position `6·i + c` is follower i's number c: offset[0..2], then initial_state[0..4].
        let n = 6 * q;
        let a = first % n;
        let name = |pos: usize| {
            let (i, c) = (pos / 6, pos % 6);
            if c < 2 { format!("followers[{i}].offset[{c}]") } else { format!("followers[{i}].initial_state[{}]", c - 2) }
        };
        let values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let mut set = |pos: usize, v: f64| {
            let (i, c) = (pos / 6, pos % 6);
            if c < 2 { model.offsets[i][c] = v } else { model.initial_states[i][c - 2] = v }
        };
        set(a, values[which]);
        // A second one after it (when there is room) must not be the one reported.
        if let Some(b) = later.map(|d| a + d).filter(|&b| b < n) {
            set(b, values[which_later]);
        }
        let opts = SimOptions { t_end: 0.1, ..Default::default() };
        match tvset::sim::Simulation::new(&model, &opts) {
            Err(Error::NonFinite { name: got, value }) => {
                proptest::prop_assert_eq!(got, name(a));
                proptest::prop_assert_eq!(value.to_bits(), values[which].to_bits());
            }
            Err(e) => proptest::prop_assert!(false, "expected NonFinite at {}, got {:?}", name(a), e),
            Ok(_) => proptest::prop_assert!(false, "a non-finite {} was accepted", name(a)),
        }
    }
}

#[test]
fn toml_in_a_file_not_named_toml_is_read_as_json_and_says_so() {
    let dir = std::env::temp_dir().join(format!("tvset-bad-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let toml = Scenario::from_json(BASE).unwrap().to_toml().unwrap();
    for (name, hint) in [("s.tml", true), ("s", true), ("s.json", false)] {
        let path = dir.join(name);
        std::fs::write(&path, &toml).unwrap();
        // (The parser stops at the first `[` of `[leader.path]`, an array's first element.)
        let msg = scenario_error_at(&Scenario::load(&path).unwrap_err(), "[0]");
        assert_eq!(msg.contains("(read as JSON: only a file whose name ends in .toml is read as TOML)"), hint, "{msg}");
    }
    let path = dir.join("s.toml");
    std::fs::write(&path, &toml).unwrap();
    assert_eq!(Scenario::load(&path).unwrap(), Scenario::from_json(BASE).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_step_after_a_divergence_returns_it_again_recording_nothing() {
    // (A retry recorded the failed step's row again, each time: 1,000 retries left 1,066 rows
    // in a run sized for 501, reallocating inside `step`, and a debug build's assertion fired.)
    let mut s = Scenario::paper();
    s.controller.c0 = 300.0;
    let opts = SimOptions { t_end: 5.0, ..Default::default() };
    for record_every in [1, 0] {
        let opts = SimOptions { record_every, ..opts };
        let mut sim = tvset::sim::Simulation::new(&s.model().unwrap(), &opts).unwrap();
        let first = loop {
            if let Err(e) = sim.step() {
                break e;
            }
            assert!(!sim.finished(), "the run was meant to diverge");
        };
        assert!(matches!(first, Error::Diverged { .. }), "{first:?}");
        let (rows, events, n) = (sim.result_so_far().t.len(), sim.result_so_far().events.len(), sim.steps_taken());
        for _ in 0..1000 {
            assert_eq!(sim.step().unwrap_err(), first);
        }
        assert_eq!(sim.step_to_end().unwrap_err(), first);
        let r = sim.result_so_far();
        assert_eq!((r.t.len(), r.events.len(), sim.steps_taken()), (rows, events, n));
        assert!(r.t.capacity() <= 501, "{}", r.t.capacity());
        assert_eq!(sim.finish().unwrap_err(), first);
    }
    // The same through `step_to_end` (blocks), then `step`.
    let mut sim = tvset::sim::Simulation::new(&s.model().unwrap(), &opts).unwrap();
    let first = sim.step_to_end().unwrap_err();
    assert_eq!(sim.step().unwrap_err(), first);
    assert_eq!(sim.finish().unwrap_err(), first);
}

#[test]
fn an_obstacle_field_built_for_another_safety_level_is_refused_by_name() {
    // The field's broad phase covers the safety regions of its own k: with another in the
    // supervisor, detection silently came late (t = 20.60 against 19.91 for k = 3).
    let mut model = Scenario::paper().model().unwrap();
    model.avoidance.safety_level = 3.0;
    let opts = SimOptions { t_end: 1.0, ..Default::default() };
    let err = tvset::sim::Simulation::new(&model, &opts).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { name, .. } if name == "avoidance.safety_level"), "{err:?}");
    assert_mentions(&err.to_string(), &["`avoidance.safety_level` = 3", "built with, 1"]);
    let err = tvset::onboard::Onboard::new(&model, &tvset::onboard::OnboardOptions::default()).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { name, .. } if name == "avoidance.safety_level"), "{err:?}");
    // A level that is no level is named as such, not as a mismatch.
    for bad in [f64::NAN, 0.0, -1.0] {
        let mut m = Scenario::paper().model().unwrap();
        m.avoidance.safety_level = bad;
        let msg = tvset::sim::Simulation::new(&m, &opts).unwrap_err().to_string();
        assert!(msg.contains("avoidance.safety_level") && !msg.contains("built with"), "{msg}");
    }
    // A field built for that level runs as the scenario with it does.
    let mut s = Scenario::paper();
    s.avoidance.safety_level = 3.0;
    let obstacles = model.obstacles.obstacles().to_vec();
    model.obstacles = tvset::obstacle::ObstacleField::new(obstacles, 3.0).unwrap();
    let a = tvset::sim::Simulation::new(&model, &opts).unwrap().run().unwrap();
    assert_eq!(a, simulate(&s, &opts).unwrap());
}

#[test]
fn per_follower_accessors_panic_past_the_last_follower() {
    // The packs hold padding lanes past the last follower: they read as zeros, not as an error.
    let sim = tvset::sim::Simulation::new(&Scenario::paper().model().unwrap(), &SimOptions::default()).unwrap();
    assert_eq!(sim.state(1), Scenario::paper().model().unwrap().initial_states[1]);
    for i in [2, 23, 24] {
        for f in [
            Box::new(|s: &tvset::sim::Simulation| {
                let _ = s.state(i);
            }) as Box<dyn Fn(&tvset::sim::Simulation)>,
            Box::new(|s: &tvset::sim::Simulation| {
                let _ = s.acceleration(i);
            }),
            Box::new(|s: &tvset::sim::Simulation| {
                let _ = s.follower_mode(i);
            }),
        ] {
            let msg = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&sim))).unwrap_err();
            let msg = msg.downcast_ref::<String>().cloned().unwrap_or_default();
            assert!(msg.contains(&format!("follower index {i} out of range: the simulation has 2 followers")), "{msg}");
        }
    }
}

#[test]
fn huge_and_tiny_values_are_shown_in_scientific_notation_in_every_message() {
    // (`Error::invalid` given the f64 itself spelt out its 301 digits.)
    let cases: Vec<(Error, &str)> = vec![
        (tvset::control::FormationController::new(1e300, 0.2).unwrap_err(), "`gamma` = 1e300"),
        (
            tvset::sim::Simulation::new(
                &Scenario::paper().model().unwrap(),
                &SimOptions { t_end: -1e300, ..Default::default() },
            )
            .unwrap_err(),
            "`t_end` = -1e300",
        ),
    ];
    for (err, needle) in cases {
        let msg = err.to_string();
        assert!(msg.len() < 200, "{msg}");
        assert_mentions(&msg, &[needle]);
    }
    let e = Error::Diverged { t: 5e24, vehicle: VehicleId::Follower(0), quantity: "state[0] (x)".into(), value: 1e101 };
    assert_eq!(e.to_string(), "simulation diverged at t = 5e24: follower 0 has state[0] (x) = 1e101");
    let e = Error::StartsInsideObstacle { vehicle: VehicleId::Leader, obstacle: 2, level: -2.220446049250313e-16 };
    assert_mentions(&e.to_string(), &["(level l = -2.220446049250313e-16)"]);
    let e = Error::invalid("v", 1e-300_f64, "x");
    assert_eq!(e.to_string(), "invalid parameter `v` = 1e-300: x");
    // Short values are as given.
    assert_eq!(
        Error::invalid("n", 12345678901234567890u64, "x").to_string(),
        "invalid parameter `n` = 12345678901234567890: x"
    );
}

#[test]
fn a_grid_of_no_followers_is_a_scenario_error_not_a_panic() {
    // (`grid(0, m)` with obstacles divided by zero placing them.)
    for m in [0, 1, 5] {
        let s = Scenario::grid(0, m);
        assert_eq!((s.followers.len(), s.obstacles.len()), (0, m));
        scenario_error_at(&s.validate().unwrap_err(), "followers");
    }
}

/// `Simulation` moves between threads (and so behind a `Mutex`); `Onboard` and the result are
/// shared too. (Checked at compile time.)
#[test]
fn simulations_are_send_and_results_send_and_sync() {
    fn send<T: Send>() {}
    fn sync<T: Send + Sync>() {}
    send::<tvset::sim::Simulation>();
    sync::<std::sync::Mutex<tvset::sim::Simulation>>();
    sync::<tvset::onboard::Onboard>();
    sync::<tvset::sim::SimResult>();
    sync::<Error>();
}

#[test]
fn the_small_enums_print_and_parse_their_names_and_modes_decode_their_codes() {
    use tvset::onboard::Hold;
    use tvset::supervisor::{EventKind, ModeKind, Policy};
    for m in ModeKind::ALL {
        assert_eq!(m.to_string(), m.as_str());
        assert_eq!(m.as_str().parse::<ModeKind>(), Ok(m));
        assert_eq!(ModeKind::try_from(m as u8), Ok(m));
    }
    assert_eq!(ModeKind::ALL.map(|m| m as u8), [0, 1, 2, 3]);
    for k in EventKind::ALL {
        assert_eq!((k.to_string(), k.as_str().parse::<EventKind>()), (k.as_str().to_string(), Ok(k)));
    }
    for p in [Policy::Paper, Policy::Guarded] {
        assert_eq!((p.to_string().parse::<Policy>(), p.to_string()), (Ok(p), p.as_str().to_string()));
    }
    for h in [Hold::Mean, Hold::Sample] {
        assert_eq!((h.to_string().parse::<Hold>(), h.to_string()), (Ok(h), h.as_str().to_string()));
    }
    // A recorded run's modes decode; anything else is named.
    let r = simulate(&Scenario::paper(), &SimOptions { t_end: 20.0, ..Default::default() }).unwrap();
    assert!(r.modes.iter().all(|&c| ModeKind::try_from(c).is_ok()));
    assert_mentions(&ModeKind::try_from(4).unwrap_err().to_string(), &["`mode` = 4", "0..=3"]);
    assert_mentions(&"spiral".parse::<ModeKind>().unwrap_err().to_string(), &["`mode` = \"spiral\""]);
    assert_mentions(&"nope".parse::<EventKind>().unwrap_err().to_string(), &["\"nope\"", "\"blocked\""]);
    assert_mentions(&"x".parse::<Policy>().unwrap_err().to_string(), &["`policy` = \"x\""]);
    assert_mentions(&"x".parse::<Hold>().unwrap_err().to_string(), &["`hold` = \"x\""]);
}
