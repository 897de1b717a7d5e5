//! Scenario files (JSON and TOML) and the paper's scenario as a preset.
//!
//! The schema (unknown fields are rejected; errors name the field's path):
//!
//! ```json
//! {
//!   "leader": {"path": {"kind": "sinusoid", "speed": 1.0, "amplitude": 2.0, "frequency": 0.3}},
//!   "followers": [{"offset": [-5, 7], "initial_state": [-20, -2, -1, -2]}],
//!   "controller": {"gamma": 0.2, "c0": 0.2},
//!   "obstacles": [{"center": [-15, 0], "a": 2, "b": 4, "phi": -0.8, "omega": -0.75}],
//!   "avoidance": {"policy": "guarded"},
//!   "simulation": {"t_end": 80.0, "dt": 0.01, "record_every": 1}
//! }
//! ```
//!
//! * `leader.path.kind`: `"sinusoid"` (`origin` = `[0, 0]`, `speed` = 1, `amplitude` = 2,
//!   `frequency` = 0.3 by default: `x = x0 + speed·t`, `y = y0 + amplitude·sin(frequency·t)`),
//!   `"line"` (`start`, `velocity`), `"waypoints"` (`times`, `points`: a natural cubic spline).
//! * `controller`: `gamma ∈ (0, 1]` (default 0.2), `c0 > 0` (default 0.2).
//! * `obstacles[i]`: `center`, `a`, `b` (> 0), `phi` (default 0), and the rotation: `omega`
//!   (≠ 0, rad/s, `> 0` counter-clockwise), or a magnitude (`omega > 0` or a mean `speed`
//!   along the cycle) with `"direction"`: `"ccw"`, `"cw"` or `"auto"` (the supervisor picks
//!   the side per vehicle and encounter); `speed` alone means `"auto"` ([`ObstacleSpec`]).
//! * `avoidance`: the fields of [`AvoidanceConfig`], each optional.
//! * `simulation`: `t_end` (default 80), `dt` (default 0.01), `record_every` (default 1).
//!
//! ```
//! use tvset_core::scenario::Scenario;
//! let s = Scenario::from_json(r#"{"leader": {"path": {"kind": "line", "start": [0, 0], "velocity": [1, 0]}},
//!                                 "followers": [{"offset": [-2, 0], "initial_state": [0, 1, 0, 0]}]}"#)?;
//! assert_eq!(s.followers.len(), 1);
//! let err = Scenario::from_json(r#"{"leader": {"path": {"kind": "line", "start": [0, 0], "velocity": [1, 0]}},
//!                                   "followers": [{"offset": [-2, 0], "initial_state": [0, 1, 0]}]}"#).unwrap_err();
//! assert!(err.to_string().contains("followers[0].initial_state"), "{err}");
//! # Ok::<(), tvset_core::Error>(())
//! ```

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::control::FormationController;
use crate::ellipse::Ellipse;
use crate::error::{num, Error, Result};
use crate::obstacle::{Obstacle, ObstacleField, Rotation};
use crate::path::{LeaderPath, Line, Path, Sinusoid, Waypoints};
use crate::sim::{Model, SimOptions, DIVERGENCE_LIMIT};
use crate::supervisor::AvoidanceConfig;

/// A whole scenario, as read from a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// An optional name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The virtual leader.
    pub leader: LeaderSpec,
    /// The followers.
    pub followers: Vec<FollowerSpec>,
    /// The formation controller's gains.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// The obstacles (a shared field: every vehicle sees every obstacle).
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// The supervisor's configuration.
    #[serde(default)]
    pub avoidance: AvoidanceConfig,
    /// Default run options.
    #[serde(default)]
    pub simulation: SimulationSpec,
}

/// The leader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderSpec {
    /// Its nominal path.
    pub path: PathSpec,
}

fn one() -> f64 {
    1.0
}
fn two() -> f64 {
    2.0
}
fn point_three() -> f64 {
    0.3
}

/// A path, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathSpec {
    /// `x = x0 + speed·t`, `y = y0 + amplitude·sin(frequency·t)`.
    Sinusoid {
        /// `(x0, y0)`, default `[0, 0]`.
        #[serde(default)]
        origin: [f64; 2],
        /// Default 1.
        #[serde(default = "one")]
        speed: f64,
        /// Default 2.
        #[serde(default = "two")]
        amplitude: f64,
        /// Default 0.3 rad/s.
        #[serde(default = "point_three")]
        frequency: f64,
    },
    /// `p = start + velocity·t`.
    Line {
        /// Position at `t = 0`.
        start: [f64; 2],
        /// Constant velocity.
        velocity: [f64; 2],
    },
    /// Natural cubic spline through timed points.
    Waypoints {
        /// Strictly increasing times.
        times: Vec<f64>,
        /// One point per time.
        points: Vec<[f64; 2]>,
    },
}

/// A follower.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerSpec {
    /// Offset `(l_x, l_y)` from the leader (eq 28).
    pub offset: [f64; 2],
    /// Initial state `[x, y, ẋ, ẏ]`.
    pub initial_state: [f64; 4],
}

/// The formation controller's gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    /// `γ ∈ (0, 1]` (eqs 32–33). Default 0.2.
    pub gamma: f64,
    /// `c0 > 0` (eq 11). Default 0.2.
    pub c0: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec { gamma: 0.2, c0: 0.2 }
    }
}

/// An obstacle: its avoidance ellipse (eq 14) and the rotation of its limit cycle (eq 20).
///
/// The rotation is given by exactly one of `omega` (an angular rate, rad/s) and `speed` (the
/// mean speed along the cycle, [`Obstacle::rate_for_speed`]), and optionally `direction`:
///
/// * no `direction`: `omega` is signed (`> 0` counter-clockwise, `< 0` clockwise); `speed`
///   alone means `"direction": "auto"`;
/// * `"direction": "ccw"`, `"cw"` or `"auto"`: `omega` (or `speed`) is a magnitude, `> 0`; with
///   `"auto"` the supervisor chooses the side per vehicle and encounter
///   ([`crate::supervisor`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Centre `(x_c, y_c)`.
    pub center: [f64; 2],
    /// Semi-axis along `phi`.
    pub a: f64,
    /// The other semi-axis.
    pub b: f64,
    /// Orientation, radians. Default 0.
    #[serde(default)]
    pub phi: f64,
    /// Angular rate on the cycle, rad/s: signed (`> 0` counter-clockwise) without
    /// `direction`, a magnitude `> 0` with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// Mean speed along the cycle (perimeter over period), instead of `omega`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// The direction of rotation; see the type's docs for the default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Rotation>,
}

impl ObstacleSpec {
    /// An obstacle with the signed angular rate `omega` (no `speed`, no `direction`).
    pub fn new(center: [f64; 2], a: f64, b: f64, phi: f64, omega: f64) -> Self {
        ObstacleSpec { center, a, b, phi, omega: Some(omega), speed: None, direction: None }
    }

    /// The same obstacle, its direction chosen by the supervisor (`"direction": "auto"`, the
    /// magnitude of its rate or speed kept).
    pub fn auto(self) -> Self {
        ObstacleSpec { omega: self.omega.map(f64::abs), direction: Some(Rotation::Auto), ..self }
    }

    /// The validated obstacle. Errors name the field (`center`, `a`, `omega`, `speed`, …)
    /// without the `obstacles[i]` prefix.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] / [`Error::NonFinite`].
    pub fn obstacle(&self) -> Result<Obstacle> {
        crate::error::finite_all("center", &self.center)?;
        let e = Ellipse::new(Vector2::from(self.center), self.a, self.b, self.phi)?;
        let rate = match (self.omega, self.speed) {
            (Some(_), Some(s)) => return Err(Error::invalid("speed", s, "either omega or speed, not both")),
            (None, None) => return Err(Error::invalid("omega", "missing", "an angular rate omega (rad/s) or a speed")),
            (Some(w), None) => w,
            (None, Some(s)) => Obstacle::rate_for_speed(&e, s)?,
        };
        match (self.direction, self.speed.is_some()) {
            (None, false) => Obstacle::new(e, rate),
            (None, true) => Obstacle::with_rotation(e, rate, Rotation::Auto),
            (Some(d), _) => {
                crate::error::finite("omega", rate)?;
                if rate <= 0.0 {
                    return Err(Error::invalid("omega", rate, "a rate magnitude > 0 (direction gives the sign)"));
                }
                Obstacle::with_rotation(e, rate, d)
            }
        }
    }
}

/// Default run options of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// End time. Default 80.
    pub t_end: f64,
    /// Step. Default 0.01.
    pub dt: f64,
    /// Recording stride (0: nothing). Default 1.
    pub record_every: usize,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec { t_end: 80.0, dt: 0.01, record_every: 1 }
    }
}

impl SimulationSpec {
    /// These options as [`SimOptions`].
    pub fn options(&self) -> SimOptions {
        SimOptions { t_end: self.t_end, dt: self.dt, record_every: self.record_every, ..Default::default() }
    }
}

/// Whether `v` is outside the simulator's range (`|v| > DIVERGENCE_LIMIT`, or NaN: an overflow
/// times zero).
fn beyond_range(v: f64) -> bool {
    v.is_nan() || v.abs() > DIVERGENCE_LIMIT
}

/// Prefixes the parameter name of a validation error with a field path.
fn at(prefix: &str, e: Error) -> Error {
    let join = |name: String| if name.is_empty() { prefix.to_string() } else { format!("{prefix}.{name}") };
    match e {
        Error::InvalidParameter { name, value, expected } => {
            Error::Scenario { path: join(name), message: format!("invalid value {value}: expected {expected}") }
        }
        Error::NonFinite { name, value } => {
            Error::Scenario { path: join(name), message: format!("non-finite value {value}") }
        }
        other => other,
    }
}

/// [`at`] for errors whose name already is the full field path (`avoidance.lookahead`).
fn at_own_path(e: Error) -> Error {
    match e {
        Error::InvalidParameter { name, value, expected } => {
            Error::Scenario { path: name, message: format!("invalid value {value}: expected {expected}") }
        }
        Error::NonFinite { name, value } => {
            Error::Scenario { path: name, message: format!("non-finite value {value}") }
        }
        other => other,
    }
}

impl Scenario {
    /// The paper's scenario (SPEC §7, the paper's Section IV).
    ///
    /// Two followers with offsets `(−5, 7)` and `(−12, 0)`, `c0 = 0.2`, `γ = 1/5`,
    /// `η10 = [−20, −2, −1, −2]`, `η20 = [−1, −10, 3, −2]`; the leader on `x_L = t`,
    /// `y_L = 2 sin(0.3 t)`; obstacles `(−15, 0, 2, 4, −0.8, −0.75)`, `(−4, −6, 2, 4, 1.2, −0.32)`,
    /// `(26, 1.5, 2, 4, −0.8, −0.22)` as `(x_c, y_c, a, b, φ, ω)`.
    ///
    /// Choices for what the paper leaves open: the obstacles form one shared field (the paper
    /// assigns the first two to the followers and the third to the leader; here every vehicle
    /// sees all three, so the formation also meets the third after the leader); the supervisor
    /// uses the [`AvoidanceConfig`] defaults (safety level `k = 1`, transitions of 1 s in and 2 s
    /// out, 6 s look-ahead, blocked after 2 turns); the run covers `t ∈ [0, 80]` at `dt = 0.01`.
    pub fn paper() -> Self {
        let obstacle = |x: f64, y: f64, phi: f64, omega: f64| ObstacleSpec::new([x, y], 2.0, 4.0, phi, omega);
        Scenario {
            name: Some("paper".to_string()),
            leader: LeaderSpec {
                path: PathSpec::Sinusoid { origin: [0.0, 0.0], speed: 1.0, amplitude: 2.0, frequency: 0.3 },
            },
            followers: vec![
                FollowerSpec { offset: [-5.0, 7.0], initial_state: [-20.0, -2.0, -1.0, -2.0] },
                FollowerSpec { offset: [-12.0, 0.0], initial_state: [-1.0, -10.0, 3.0, -2.0] },
            ],
            controller: ControllerSpec { gamma: 0.2, c0: 0.2 },
            obstacles: vec![
                obstacle(-15.0, 0.0, -0.8, -0.75),
                obstacle(-4.0, -6.0, 1.2, -0.32),
                obstacle(26.0, 1.5, -0.8, -0.22),
            ],
            avoidance: AvoidanceConfig::default(),
            simulation: SimulationSpec::default(),
        }
    }

    /// A square grid formation for benchmarks and scaling studies: `q` followers behind a
    /// leader on the line `x_L = t`, `y_L = 0`, and `m` obstacles in their rows.
    ///
    /// The grid has `⌈√q⌉` columns at spacing 4; follower `i` (row `r = i / ⌈√q⌉`, column
    /// `c = i mod ⌈√q⌉`) has the offset `(−(5 + 4c), 4(r − (⌈√q⌉ − 1)/2))` and starts near it,
    /// with a deterministic jitter of at most ±0.15 in position and ±0.1 in velocity around
    /// `(1, 0)`. Obstacle `j` (semi-axes 0.6 and 0.9, tilt `0.3 sin j`, `ω = ±0.5` alternating)
    /// sits 2 ahead of follower `j·⌊q/m⌋`, so the rows behind it meet it as the formation moves.
    /// The controller and the supervisor are [`Scenario::paper`]'s. `q ≥ 1`; `m ≤ q` keeps the
    /// obstacles apart.
    ///
    /// ```
    /// use tvset_core::scenario::Scenario;
    /// let s = Scenario::grid(100, 10);
    /// assert_eq!((s.followers.len(), s.obstacles.len()), (100, 10));
    /// assert!(s.validate().is_ok());
    /// ```
    pub fn grid(q: usize, m: usize) -> Self {
        let side = ((q as f64).sqrt().ceil() as usize).max(1);
        let spacing = 4.0;
        let slot = |i: usize| {
            let (r, c) = (i / side, i % side);
            [-(5.0 + c as f64 * spacing), (r as f64 - (side as f64 - 1.0) / 2.0) * spacing]
        };
        // A 64-bit LCG (Knuth's MMIX constants): the same jitter on every platform.
        let mut state = 0x5eed_u64;
        let mut jitter = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let followers = (0..q)
            .map(|i| {
                let o = slot(i);
                FollowerSpec {
                    offset: o,
                    initial_state: [o[0] + 0.3 * jitter(), o[1] + 0.3 * jitter(), 1.0 + 0.2 * jitter(), 0.2 * jitter()],
                }
            })
            .collect();
        let stride = (q / m.max(1)).max(1);
        let obstacles = (0..m)
            .map(|j| {
                let p = slot((j * stride) % q.max(1));
                ObstacleSpec::new(
                    [p[0] + spacing / 2.0, p[1]],
                    0.6,
                    0.9,
                    0.3 * (j as f64).sin(),
                    if j % 2 == 0 { 0.5 } else { -0.5 },
                )
            })
            .collect();
        Scenario {
            name: Some(format!("grid formation, q = {q}, m = {m}")),
            leader: LeaderSpec { path: PathSpec::Line { start: [0.0, 0.0], velocity: [1.0, 0.0] } },
            followers,
            obstacles,
            ..Scenario::paper()
        }
    }

    /// Parses JSON.
    ///
    /// # Errors
    /// [`Error::Scenario`] naming the field's path (`followers[0].offset`) or the line and
    /// column of a syntax error; then the validation errors of [`Scenario::validate`].
    pub fn from_json(text: &str) -> Result<Self> {
        let mut de = serde_json::Deserializer::from_str(text);
        let s: Scenario =
            serde_path_to_error::deserialize(&mut de).map_err(|e| at_path(e.path(), e.inner().to_string()))?;
        de.end().map_err(|e| Error::Scenario { path: "<root>".into(), message: e.to_string() })?;
        s.validate()?;
        Ok(s)
    }

    /// Parses JSON that a program wrote from in-memory data (the Python binding's
    /// `Scenario.from_dict`): as [`Scenario::from_json`], but an error names the field's path
    /// without a line and column of a text the user never saw. (Non-finite numbers cannot be
    /// written as JSON: the writer reports them itself, by path, as [`Error::Scenario`] with
    /// the message `non-finite value NaN` that [`Scenario::validate`] gives for TOML.)
    ///
    /// # Errors
    /// As [`Scenario::from_json`], without positions.
    pub fn from_json_data(text: &str) -> Result<Self> {
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| Error::Scenario { path: "<root>".into(), message: e.to_string() })?;
        let s: Scenario =
            serde_path_to_error::deserialize(value).map_err(|e| at_path(e.path(), e.inner().to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Parses TOML.
    ///
    /// # Errors
    /// As [`Scenario::from_json`].
    pub fn from_toml(text: &str) -> Result<Self> {
        let de = toml::de::Deserializer::parse(text)
            .map_err(|e| Error::Scenario { path: "<root>".into(), message: e.to_string().trim().to_string() })?;
        let s: Scenario =
            serde_path_to_error::deserialize(de).map_err(|e| at_path(e.path(), e.inner().message().to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Reads a file: `.toml` as TOML, anything else as JSON.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read; otherwise as [`Scenario::from_json`].
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_file_text(path, &text)
    }

    /// Parses the text of the file at `path` as [`Scenario::load`] does: TOML when the name ends
    /// in `.toml`, else JSON; the error of a text that is no JSON, in a file whose name ends in
    /// neither `.json` nor `.toml`, says that it was read as JSON (a `.tml` TOML file gives
    /// `expected value`).
    ///
    /// # Errors
    /// As [`Scenario::from_json`].
    pub fn from_file_text(path: &std::path::Path, text: &str) -> Result<Self> {
        let is = |ext: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext));
        if is("toml") {
            return Self::from_toml(text);
        }
        Self::from_json(text).map_err(|e| {
            // (A syntax error: the text is no JSON at all, whatever field the parser was at.)
            let not_json = || serde_json::from_str::<serde::de::IgnoredAny>(text).is_err();
            match e {
                Error::Scenario { path: at, message } if !is("json") && not_json() => Error::Scenario {
                    path: at,
                    message: format!("{message} (read as JSON: only a file whose name ends in .toml is read as TOML)"),
                },
                other => other,
            }
        })
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scenario always serialises")
    }

    /// TOML.
    ///
    /// # Errors
    /// [`Error::Scenario`] if a value cannot be represented in TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Scenario { path: "<root>".into(), message: e.to_string() })
    }

    /// Validates everything that can be checked without simulating (it builds the model).
    ///
    /// # Errors
    /// [`Error::Scenario`] naming the field's path, [`Error::OverlappingObstacles`],
    /// [`Error::StartsInsideObstacle`]. (What depends on the step size a run is given, such as
    /// [`crate::obstacle::ObstacleField::check_rk4_cycles`], is checked by
    /// [`crate::sim::Simulation::new`] with that step.)
    pub fn validate(&self) -> Result<()> {
        let model = self.model()?;
        let opts = self.simulation.options();
        crate::sim::Simulation::check_start(&model).map_err(|e| at("simulation", e))?;
        crate::error::positive("dt", opts.dt).map_err(|e| at("simulation", e))?;
        crate::error::finite("t_end", opts.t_end).map_err(|e| at("simulation", e))?;
        if opts.t_end < 0.0 {
            return Err(at("simulation", Error::invalid("t_end", crate::error::num(opts.t_end), "an end time >= 0")));
        }
        // The supervisor's durations in steps of this `dt` (bounded: the look-ahead is a buffer).
        crate::supervisor::SupervisorParams::new(self.avoidance, opts.dt).map_err(|e| {
            if matches!(&e, Error::InvalidParameter { name, .. } if name == "dt") {
                at("simulation", e)
            } else {
                at_own_path(e)
            }
        })?;
        Ok(())
    }

    /// The validated [`Model`].
    ///
    /// # Errors
    /// As [`Scenario::validate`], without the start-position check.
    pub fn model(&self) -> Result<Model> {
        let path = match &self.leader.path {
            PathSpec::Sinusoid { origin, speed, amplitude, frequency } => LeaderPath::Sinusoid(
                Sinusoid::new(Vector2::from(*origin), *speed, *amplitude, *frequency)
                    .map_err(|e| at("leader.path", e))?,
            ),
            PathSpec::Line { start, velocity } => LeaderPath::Line(
                Line::new(Vector2::from(*start), Vector2::from(*velocity)).map_err(|e| at("leader.path", e))?,
            ),
            PathSpec::Waypoints { times, points } => LeaderPath::Waypoints(
                Waypoints::new(times.clone(), points.iter().map(|p| Vector2::from(*p)).collect())
                    .map_err(|e| at("leader.path", e))?,
            ),
        };
        // Within the simulator's range (`DIVERGENCE_LIMIT`): a scenario whose references or
        // states start beyond it is a bad scenario, not a run that diverges at `t = 0`.
        let start = path.sample(0.0);
        let kinds = [("position", start.pos), ("velocity", start.vel), ("acceleration", start.acc)];
        for (what, v) in kinds {
            if let Some(k) = (0..2).find(|&k| beyond_range(v[k])) {
                return Err(Error::Scenario {
                    path: "leader.path".into(),
                    message: format!(
                        "invalid value: the reference's {what}[{k}] at t = 0 is {}: expected every component \
                         of its position, velocity and acceleration within ±1e100 (the simulator's range)",
                        num(v[k])
                    ),
                });
            }
        }
        if self.followers.is_empty() {
            return Err(Error::Scenario {
                path: "followers".into(),
                message: "invalid value [] (0 followers): expected at least one follower (the leader is virtual; \
                          with no follower there is nothing to simulate)"
                    .into(),
            });
        }
        let mut offsets = Vec::with_capacity(self.followers.len());
        let mut states = Vec::with_capacity(self.followers.len());
        for (i, f) in self.followers.iter().enumerate() {
            crate::error::finite_all("offset", &f.offset).map_err(|e| at(&format!("followers[{i}]"), e))?;
            crate::error::finite_all("initial_state", &f.initial_state)
                .map_err(|e| at(&format!("followers[{i}]"), e))?;
            // (The follower's reference at `t = 0` is the leader's position plus the offset.)
            for k in 0..2 {
                let v = f.offset[k];
                if beyond_range(v) || beyond_range(start.pos[k] + v) {
                    let expected = format!(
                        "an offset that keeps the formation target within ±1e100 (the simulator's range; \
                         the leader starts at {})",
                        num(start.pos[k])
                    );
                    return Err(at(
                        &format!("followers[{i}]"),
                        Error::invalid(format!("offset[{k}]"), num(v), expected),
                    ));
                }
            }
            if let Some(k) = (0..4).find(|&k| beyond_range(f.initial_state[k])) {
                let e = Error::invalid(
                    format!("initial_state[{k}]"),
                    num(f.initial_state[k]),
                    "a state within ±1e100 (the simulator's range)",
                );
                return Err(at(&format!("followers[{i}]"), e));
            }
            offsets.push(Vector2::from(f.offset));
            states.push(Vector4::from(f.initial_state));
        }
        let controller =
            FormationController::new(self.controller.gamma, self.controller.c0).map_err(|e| at("controller", e))?;
        self.avoidance.validate().map_err(at_own_path)?;
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (j, o) in self.obstacles.iter().enumerate() {
            let prefix = format!("obstacles[{j}]");
            obstacles.push(o.obstacle().map_err(|e| at(&prefix, e))?);
        }
        let field = ObstacleField::new(obstacles, self.avoidance.safety_level)?;
        Ok(Model { path, offsets, initial_states: states, controller, obstacles: field, avoidance: self.avoidance })
    }
}

/// The scenario error at a deserializer's field path (`followers[1].offset`; `<root>` for the
/// top level), for the parsers of [`Scenario`].
fn at_path(path: &serde_path_to_error::Path, message: String) -> Error {
    let path = path.to_string();
    let path = if path == "." || path.is_empty() { "<root>".to_string() } else { path };
    Error::Scenario { path, message }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"{"leader": {"path": {"kind": "sinusoid", "speed": 1.0, "amplitude": 2.0, "frequency": 0.3}},
        "followers": [{"offset": [-5, 7], "initial_state": [-20, -2, -1, -2]}],
        "controller": {"gamma": 0.2, "c0": 0.2},
        "obstacles": [{"center": [-15, 0], "a": 2, "b": 4, "phi": -0.8, "omega": -0.75}],
        "avoidance": {"policy": "guarded"}}"#;

    #[test]
    fn issue_schema_parses() {
        let s = Scenario::from_json(MIN).unwrap();
        assert_eq!(s.obstacles.len(), 1);
        assert_eq!(s.avoidance.policy, crate::supervisor::Policy::Guarded);
    }

    #[test]
    fn unknown_fields_are_rejected_with_their_path() {
        let bad = MIN.replace("\"c0\": 0.2", "\"c0\": 0.2, \"c1\": 3");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("controller") && e.contains("c1"), "{e}");
        let bad = MIN.replace("\"speed\": 1.0", "\"sped\": 1.0");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("sped"), "{e}");
    }

    #[test]
    fn type_errors_name_the_path() {
        let bad = MIN.replace("\"a\": 2", "\"a\": \"two\"");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("obstacles[0].a"), "{e}");
    }

    #[test]
    fn validation_errors_name_the_path() {
        let bad = MIN.replace("\"b\": 4", "\"b\": -4");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("obstacles[0].b") && e.contains("-4"), "{e}");
        let bad = MIN.replace("\"gamma\": 0.2", "\"gamma\": 2.0");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("controller.gamma"), "{e}");
    }

    #[test]
    fn json_and_toml_round_trip() {
        let s = Scenario::paper();
        assert_eq!(Scenario::from_json(&s.to_json()).unwrap(), s);
        assert_eq!(Scenario::from_toml(&s.to_toml().unwrap()).unwrap(), s);
    }

    #[test]
    fn json_round_trip_is_bit_exact() {
        let mut s = Scenario::paper();
        s.obstacles[0].center = [-15.0 + 1.0 / 3.0, 0.1 + 0.2];
        s.followers[0].offset = [1e-300, -2.0 / 7.0];
        s.followers[0].initial_state[2] = 123456.789e-5;
        s.followers[0].initial_state[3] = f64::MIN_POSITIVE;
        let back = Scenario::from_json(&s.to_json()).unwrap();
        assert_eq!(back.obstacles[0].center.map(f64::to_bits), s.obstacles[0].center.map(f64::to_bits));
        assert_eq!(back.followers[0].offset.map(f64::to_bits), s.followers[0].offset.map(f64::to_bits));
        assert_eq!(back.followers[0].initial_state.map(f64::to_bits), s.followers[0].initial_state.map(f64::to_bits));
    }

    #[test]
    fn toml_errors_name_the_path() {
        let t = Scenario::paper().to_toml().unwrap().replace("omega = -0.75", "omega = \"fast\"");
        let e = Scenario::from_toml(&t).unwrap_err().to_string();
        assert!(e.contains("obstacles[0].omega"), "{e}");
    }
}
